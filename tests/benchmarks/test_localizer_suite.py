"""The localizer suite on a short straight-corridor run: recording, replay, closed loop,
resume, --check and the report."""

import json

import numpy as np
import pytest

from benchmarks import demo, localizer_suite
from benchmarks.localizer_report import write_report
from benchmarks.localizer_suite import SuiteConfig, run_suite
from benchmarks.options import CommonOptions
from benchmarks.records import RecordStore, canonical_json
from benchmarks.sweep import check_records
from benchmarks.trajectories import Trajectory, record_trajectory
from corridor_env.geometry import Pose2D

LOCALIZERS = ("split_merge", "odometry")


@pytest.fixture(scope="module")
def suite_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("suite")
    suite = SuiteConfig(scenarios=("straight",), seeds=2, localizers=LOCALIZERS, max_steps=40)
    runs = run_suite(suite, CommonOptions(out=out, jobs=1))
    return suite, out, runs


def test_every_localizer_replays_the_same_recording(suite_run):
    _, out, runs = suite_run
    replays = [r for r in runs if r["config"]["mode"] == "replay"]
    assert len(replays) == 2 * len(LOCALIZERS)
    for seed in (0, 1):
        same = {(r["config"]["trajectory"], r["config"]["trajectory_sha256"])
                for r in replays if r["seed"] == seed}
        assert len(same) == 1
        (path, sha), = same
        assert Trajectory.load(out / path).content_hash() == sha


def test_odometry_replay_is_dead_reckoning_in_the_robot_frame(suite_run):
    _, out, runs = suite_run
    run = next(r for r in runs if r["config"]["mode"] == "replay"
               and r["config"]["localizer"] == "odometry" and r["seed"] == 0)
    traj = Trajectory.load(out / run["config"]["trajectory"])
    start, odom0 = Pose2D.from_array(traj.truth[0]), Pose2D.from_array(traj.odom[0])
    expected = np.array([start.compose(Pose2D.from_array(o).relative_to(odom0)).as_array()
                         for o in traj.odom])
    np.testing.assert_allclose(np.asarray(run["result"]["estimate"]), expected, atol=1e-9)
    assert run["result"]["ok_false_share"] == 0.0
    assert run["result"]["distance_m"] > 0.5


def test_records_carry_provenance(suite_run):
    _, _, runs = suite_run
    for r in runs:
        assert r["seed"] == r["config"]["seed"]
        assert len(r["scenario_hash"]) == 64
        assert r["version"]
    loops = [r for r in runs if r["config"]["mode"] == "closed_loop"]
    assert len(loops) == 2 * len(LOCALIZERS)
    assert all(len(r["result"]["truth"]) == len(r["result"]["estimate"]) for r in loops)


def test_rerun_resumes_without_recomputing(suite_run):
    suite, out, runs = suite_run
    store = RecordStore(out)
    before = {k: store.path(k).stat().st_mtime_ns for k in store.keys()}
    again = run_suite(suite, CommonOptions(out=out, jobs=1))
    assert [r["key"] for r in again] == [r["key"] for r in runs]
    assert {k: store.path(k).stat().st_mtime_ns for k in store.keys()} == before


def test_check_reruns_recordings_replays_and_episodes(suite_run):
    _, out, _ = suite_run
    outcomes = check_records(out, 0)
    tasks = {o.task.split(":")[1] for o in outcomes}
    assert tasks == {"recording_task", "replay_task", "closed_loop_task"}
    assert all(o.status == "identical" for o in outcomes), outcomes


def test_report_tables_summary_and_plots(suite_run):
    suite, out, runs = suite_run
    text = write_report(runs, out, suite.localizers)
    assert "scenario straight" in text and "all scenarios" in text
    assert "paired comparisons" in text and "Wilcoxon" in text
    assert "closed-loop outcomes: time limit 4" in text  # 40 steps: none reaches the goal
    summary = json.loads((out / "summary.json").read_text())
    assert {r["localizer"] for r in summary["overall"]} == set(LOCALIZERS)
    assert {r["mode"] for r in summary["overall"]} == {"replay", "closed_loop"}
    assert all((out / p).is_file() for p in summary["plots"])
    assert len(summary["plots"]) == 2 * 2 + 1


def test_recording_is_deterministic_and_tamper_evident(tmp_path):
    a, outcome = record_trajectory("straight", 3, 15)
    b, _ = record_trajectory("straight", 3, 15)
    assert outcome == "max steps" and len(a) == 16
    assert a.content_hash() == b.content_hash()
    path = a.save(tmp_path / "t.npz")
    assert Trajectory.load(path, a.content_hash()).content_hash() == a.content_hash()
    other = record_trajectory("straight", 4, 15)[0].save(tmp_path / "u.npz")
    with pytest.raises(ValueError, match="content hash"):
        Trajectory.load(other, a.content_hash())
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="bad.npz"):
        Trajectory.load(tmp_path / "bad.npz")


def test_quick_defaults_and_overrides():
    quick = localizer_suite.default_suite(True)
    assert quick.scenarios == ("straight", "l_turn") and quick.seeds == 2
    assert quick.localizers[:6] == tuple(f"{n} {p}" for n in ("split_merge", "ransac_ga",
                                                               "wall_distance")
                                         for p in ("thesis (laser only)", "fused"))
    assert localizer_suite.localizer_params("ransac_ga thesis (laser only)", 3) == {
        "profile": "thesis", "seed": 3}
    assert localizer_suite.localizer_params("odometry", 3) == {}
    assert quick.modes == ("replay", "closed_loop")
    replay = localizer_suite.default_suite(True, modes=("replay",), seeds=None)
    assert replay.modes == ("replay",) and replay.seeds == 2
    assert localizer_suite.default_suite(False).max_steps > quick.max_steps


def test_suite_config_names_bad_values():
    with pytest.raises(ValueError, match="unknown localizer"):
        SuiteConfig(scenarios=("straight",), localizers=("nope",))
    with pytest.raises(ValueError, match="unknown scenario"):
        SuiteConfig(scenarios=("nowhere",), localizers=LOCALIZERS)
    with pytest.raises(ValueError, match="modes"):
        SuiteConfig(scenarios=("straight",), localizers=LOCALIZERS, modes=("live",))
    with pytest.raises(ValueError, match="seeds"):
        SuiteConfig(scenarios=("straight",), localizers=LOCALIZERS, seeds=0)


def test_demo_runs_end_to_end(tmp_path, monkeypatch, capsys):
    import argparse

    monkeypatch.setattr(localizer_suite, "QUICK_SEEDS", 1)
    monkeypatch.setattr(localizer_suite, "QUICK_MAX_STEPS", 25)
    monkeypatch.setattr(localizer_suite, "QUICK_SCENARIOS", ("straight",))
    monkeypatch.setattr(localizer_suite, "default_localizers", lambda: LOCALIZERS)
    monkeypatch.setattr(demo, "EPISODE_MAX_STEPS", 25)
    parser = argparse.ArgumentParser()
    demo.add_arguments(parser)
    assert demo.run(parser.parse_args(["--out", str(tmp_path), "--jobs", "1",
                                       "--scenario", "straight"])) == 0
    text = capsys.readouterr().out
    assert "one closed-loop episode" in text and "scenario straight" in text
    assert (tmp_path / "plots" / "episode-straight-split_merge-trajectory.png").is_file()


def test_a_deleted_recording_is_recorded_again(tmp_path):
    suite = SuiteConfig(scenarios=("straight",), seeds=1, localizers=("odometry",),
                        modes=("replay",), max_steps=20)
    opts = CommonOptions(out=tmp_path, jobs=1)
    first = run_suite(suite, opts)
    path = tmp_path / first[0]["config"]["trajectory"]
    sha = Trajectory.load(path).content_hash()
    path.unlink()
    again = run_suite(suite, opts)
    assert Trajectory.load(path).content_hash() == sha
    assert canonical_json(again[0]["result"]) == canonical_json(first[0]["result"])  # nan-safe
