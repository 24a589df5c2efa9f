"""The one loop on platforms without ground truth or a goal: a CARMEN log replayed open
loop, a recorded trajectory, and recording any platform's run to a CARMEN log."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from corridor_env.geometry import Pose2D
from corridor_env.loop import main, run_episode, run_on
from corridor_env.platform import PLATFORMS, ReplayPlatform, SimPlatform
from hardware.logs import read_carmen
from hardware.platforms import LogPlatform, log_mount

EXCERPT = Path(__file__).parents[1] / "data" / "intel_excerpt.clf"
SHORT = dict(scenario="straight", start=(1.5, 0.0, 0.0), goal=(9.0, 0.0))


def test_a_log_replays_open_loop_with_the_truth_marked_absent():
    result = run_episode(platform="log", platform_params={"log": str(EXCERPT)}, planner=None,
                         localizer="odometry")
    log = read_carmen(EXCERPT)
    assert result.outcome == "end of log" and result.steps == len(log.laser) - 1
    assert not result.has_truth and result.success  # the whole log was replayed
    for name in ("loc_error_rmse_m", "path_length_m", "collisions", "min_clearance_m",
                 "final_distance_m", "heading_error_rmse_rad"):
        assert getattr(result, name) is None, name
    tr = result.trace
    assert np.isnan(tr.true_pose).all() and not tr.collision.any()
    np.testing.assert_allclose(tr.time, log.laser.stamp)
    np.testing.assert_allclose(tr.odometry, log.laser.odom_pose)
    # dead reckoning from the first odometry pose reproduces the log's odometry
    np.testing.assert_allclose(tr.estimate[:, :2], log.laser.odom_pose[:, :2], atol=1e-9)
    assert np.all(tr.wheels == 0.0)
    json.dumps(result.summary(), allow_nan=False)  # absent figures are null, not NaN


def test_the_log_mount_comes_from_the_carmen_params(tmp_path):
    text = EXCERPT.read_text().replace("PARAM robot_frontlaser_offset 0.0",
                                       "PARAM robot_frontlaser_offset 0.25")
    (tmp_path / "m.clf").write_text(text)
    log = read_carmen(tmp_path / "m.clf")
    assert log_mount(log) == Pose2D(0.25, 0.0, 0.0)
    assert LogPlatform(log).mounts == (Pose2D(0.25, 0.0, 0.0),)
    bad = text.replace("PARAM robot_frontlaser_offset 0.25", "PARAM robot_frontlaser_offset x")
    (tmp_path / "b.clf").write_text(bad)
    with pytest.raises(ValueError, match="robot_frontlaser_offset must be a number"):
        log_mount(read_carmen(tmp_path / "b.clf"))


@pytest.mark.parametrize("overrides, message", [
    (dict(planner="wavefront"), "gives no goal"),
    (dict(planner=None, localizer="ground_truth"), "needs ground truth"),
    (dict(planner=None, platform_params={"lg": "x"}), "takes platform_params log=PATH"),
    (dict(planner=None, platform="nowhere"), "unknown platform 'nowhere'"),
])
def test_open_loop_misuse_is_named(overrides, message):
    kwargs = {"platform": "log", "platform_params": {"log": str(EXCERPT)}, **overrides}
    with pytest.raises(ValueError, match=message):
        run_episode(**kwargs)


def test_a_planner_is_needed_where_there_is_a_goal():
    with pytest.raises(ValueError, match="a planner is needed"):
        run_episode(planner=None, max_steps=2, **SHORT)


def test_the_platforms_are_found_by_name():
    assert {"sim", "log", "robot", "twin"} <= set(PLATFORMS.available())
    assert PLATFORMS.get("log") is LogPlatform


def test_a_recording_replays_through_the_same_loop(tmp_path):
    path = tmp_path / "run.clf"
    sim = run_episode(localizer="odometry", seed=2, max_steps=25, record=str(path), **SHORT)
    log = read_carmen(path)
    assert len(log.laser) == len(log.odom) == 26
    assert log_mount(log) == Pose2D(0.25, 0.0, 0.0)
    np.testing.assert_allclose(log.laser.odom_pose, sim.trace.odometry, atol=1e-6)
    np.testing.assert_allclose(log.laser.stamp, sim.trace.time, atol=1e-6)
    replay = run_episode(platform="log", platform_params={"log": str(path)}, planner=None,
                         localizer="odometry", start=sim.start)
    # the same odometry from the same start gives the same estimates (to the log's 1e-6)
    np.testing.assert_allclose(replay.trace.estimate, sim.trace.estimate, atol=1e-5)
    with pytest.raises(ValueError, match="refusing to overwrite"):
        run_episode(localizer="odometry", max_steps=2, record=str(path), **SHORT)
    assert len(read_carmen(path).laser) == len(sim.trace.estimate)  # the log is untouched
    run_episode(localizer="odometry", max_steps=2, record=str(path), record_overwrite=True,
                **SHORT)
    assert len(read_carmen(path).laser) == 3  # replaced: the reset and two steps


class _Interrupted(SimPlatform):
    """The simulation, interrupted (Ctrl-C) at its sixth step."""

    def step(self, left, right):
        self.steps = getattr(self, "steps", 0) + 1
        if self.steps == 6:
            raise KeyboardInterrupt
        return super().step(left, right)


def test_an_interrupted_run_keeps_every_finished_step(tmp_path):
    path = tmp_path / "cut.clf"
    platform = _Interrupted("straight")
    try:
        with pytest.raises(KeyboardInterrupt):
            run_on(platform, localizer="odometry", record=str(path), **SHORT)
    finally:
        platform.close()
    assert len(read_carmen(path).laser) == 6  # the reset and five steps


def test_a_recorded_trajectory_platform_has_truth():
    scans = [run_episode(localizer="odometry", max_steps=3, **SHORT).trace.scan(k)
             for k in range(4)]
    odom = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.2, 0.0, 0.0], [0.3, 0.0, 0.0]])
    truth = odom + [1.5, 0.0, 0.0]
    platform = ReplayPlatform(scans, odom, np.arange(4) * 0.1, mount=Pose2D(0.25, 0, 0),
                              truth=truth)
    result = run_on(platform, localizer="odometry", planner=None)
    assert result.has_truth and result.outcome == "end of log"
    assert result.loc_error_max_m == pytest.approx(0.0, abs=1e-12)
    assert math.isclose(result.path_length_m, 0.3)
    with pytest.raises(ValueError, match="odom must be"):
        ReplayPlatform(scans, odom[:3], np.arange(4), mount=Pose2D())
    with pytest.raises(ValueError, match="replay mount must be"):
        ReplayPlatform(scans, odom, np.arange(4) * 0.1, mount=(0.25, 0.0, 0.0))
    with pytest.raises(TypeError, match="mount"):
        ReplayPlatform(scans, odom, np.arange(4) * 0.1)  # no silent zero mount


def test_command_line_replays_a_log(capsys):
    status = main(["--platform", "log", "--platform-param", f"log={EXCERPT}",
                   "--planner", "none", "--localizer", "odometry"])
    printed = capsys.readouterr().out
    assert "outcome: end of log" in printed and "median latency [ms]: localize" in printed
    assert status == 0
    assert main(["--platform", "nowhere"]) == 2


def test_benchmarks_real_scores_a_recorded_run(tmp_path):
    from benchmarks.real_data import replay_task

    path = tmp_path / "run.clf"
    sim = run_episode(localizer="odometry", seed=4, max_steps=60, record=str(path), **SHORT)
    tr = sim.trace
    lines = []  # ground-truth relations (Kuemmerle et al. format) from the simulator's truth
    for k in range(0, len(tr.time) - 10, 5):
        d = Pose2D.from_array(tr.true_pose[k + 10]).relative_to(Pose2D.from_array(tr.true_pose[k]))
        lines.append(f"{tr.time[k]:.6f} {tr.time[k + 10]:.6f} {d.x:.6f} {d.y:.6f} 0 0 0 "
                     f"{d.theta:.6f}")
    (tmp_path / "run.relations").write_text("\n".join(lines) + "\n")
    config = {"log": str(path), "relations": str(tmp_path / "run.relations"), "scans": None}
    raw = replay_task({**config, "localizer": "raw odometry"}, str(tmp_path))
    loop = replay_task({**config, "localizer": "odometry"}, str(tmp_path))
    assert raw["relations"] == len(lines) and raw["scans"] == 61
    # the recorded wheel odometry drifts a little from the truth over 1 s, and replaying
    # it through the odometry localizer gives the same figure
    assert 0.0 < raw["score"]["trans_m"]["mean"] < 0.05
    assert loop["score"]["trans_m"]["mean"] == pytest.approx(raw["score"]["trans_m"]["mean"],
                                                             abs=1e-5)


@pytest.mark.parametrize("name", ["run.bag", "run_ros2"])
def test_a_ros_bag_replays_like_its_carmen_log(tmp_path, name):
    from hardware.bags import write_bag

    path = tmp_path / "run.clf"
    run_episode(localizer="odometry", seed=1, max_steps=20, record=str(path), **SHORT)
    bag = write_bag(read_carmen(path), tmp_path / name)
    replays = [run_episode(platform="log", platform_params=params, planner=None,
                           localizer="odometry")
               for params in ({"log": str(path)}, {"bag": str(bag)})]
    assert replays[1].steps == replays[0].steps == 20
    assert replays[1].laser_mount == pytest.approx((0.25, 0.0, 0.0))  # from the bag's TF
    np.testing.assert_allclose(replays[1].trace.odometry, replays[0].trace.odometry, atol=1e-5)
    np.testing.assert_allclose(replays[1].trace.estimate, replays[0].trace.estimate, atol=1e-5)
    with pytest.raises(ValueError, match="log=PATH or bag=PATH"):
        run_episode(platform="log", platform_params={"log": str(path), "bag": str(bag)},
                    planner=None)
