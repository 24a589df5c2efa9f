"""The closed loop: localize -> plan -> control -> step, with every localizer, the trap
and the escape, and the saved formats read back."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import localizers
import planners
from corridor_env.loop import LoopConfig, main, run_episode
from planners.potential_field import PotentialFieldPlanner


def _installed_localizers() -> list[str]:
    """Every name in localizers.available() whose module exists in this tree."""
    names = []
    for name in localizers.available():
        try:
            localizers.registry.get(name)
        except ModuleNotFoundError:
            continue
        names.append(name)
    return names


SHORT = dict(scenario="straight", start=(1.5, 0.0, 0.0), goal=(9.0, 0.0))


@pytest.mark.parametrize("localizer", _installed_localizers())
def test_reaches_the_goal_of_the_straight_corridor(localizer):
    result = run_episode(localizer=localizer, planner="potential_field", seed=3, **SHORT)
    assert result.outcome == "reached", result.stuck_reason
    assert result.collisions == 0 and result.min_clearance_m > 0.2
    # the loop stops when the estimate (or the truth) is within the 0.3 m goal tolerance,
    # so the truth is within it plus the estimate's error (triangle inequality)
    assert result.final_distance_m <= 0.3 + result.loc_error_final_m + 1e-9
    assert result.loc_error_final_m < 1.0  # the localizer is not lost over 7.5 m
    assert result.success == (result.final_distance_m <= 0.5)
    assert 6.5 < result.path_length_m < 9.0
    assert result.time_to_goal_s == pytest.approx(result.sim_time_s)


class _Spy(PotentialFieldPlanner):
    """The potential field, remembering the poses it was given."""

    def _reset(self):
        super()._reset()
        self.seen = []

    def _plan(self, pose, scan):
        self.seen.append(pose)
        return super()._plan(pose, scan)


def test_the_planner_sees_the_estimate_not_the_truth(monkeypatch):
    spies = []

    def make(name, **params):
        spies.append(_Spy(**params))
        return spies[-1]

    monkeypatch.setattr(planners, "make", make)
    result = run_episode(localizer="odometry", seed=1, **SHORT)
    seen = np.array([p.as_array() for p in spies[0].seen])
    tr = result.trace
    np.testing.assert_array_equal(seen, tr.estimate[: len(seen)])
    assert np.abs(tr.estimate - tr.true_pose)[:, :2].max() > 1e-3  # they differ
    assert result.loc_error_max_m == pytest.approx(
        np.hypot(*(tr.estimate[:, :2] - tr.true_pose[:, :2]).T).max())


def test_the_potential_field_is_trapped_in_the_u_and_the_wavefront_escapes():
    trapped = run_episode(scenario="u_trap", localizer="split_merge", planner="potential_field",
                          seed=0)
    assert trapped.outcome == "stuck" and trapped.stuck and not trapped.success
    assert any(w in trapped.stuck_reason for w in ("vanishing force", "oscillation", "no progress"))
    assert trapped.trace.true_pose[-1, 0] > 7.5  # it went into the U (arms from x = 8.5)
    # the escape is the planner's doing: judged with the true pose, free of localizer drift
    escaped = run_episode(scenario="u_trap", localizer="ground_truth", planner="wavefront", seed=0)
    assert escaped.outcome == "reached" and escaped.success and escaped.collisions == 0
    assert escaped.path_length_m > 15.0 - 2.0  # around the U, not through it


def test_saved_files_read_back(tmp_path):
    from hardware.logs import read_carmen

    result = run_episode(localizer="odometry", planner="potential_field", seed=0, max_steps=30,
                         **SHORT)
    assert result.outcome == "time limit" and result.steps == 30
    paths = result.save_all(tmp_path)
    data = json.loads(paths[0].read_text())
    assert data["steps"] == 30 and data["config"]["planner"] == "potential_field"
    np.testing.assert_allclose(data["trace"]["true_pose"], result.trace.true_pose)
    log = read_carmen(paths[1])
    assert len(log.laser) == len(log.odom) == 31
    np.testing.assert_allclose(log.odom.pose, result.trace.odometry, atol=1e-6)
    np.testing.assert_allclose(log.laser.laser_pose, result.trace.estimate, atol=1e-6)
    for tum, poses in ((paths[2], result.trace.estimate), (paths[3], result.trace.true_pose)):
        rows = np.loadtxt(tum)
        assert rows.shape == (31, 8)
        np.testing.assert_allclose(rows[:, 0], result.trace.time, atol=1e-6)
        np.testing.assert_allclose(rows[:, 1:3], poses[:, :2], atol=1e-6)
        theta = 2 * np.arctan2(rows[:, 6], rows[:, 7])
        np.testing.assert_allclose(np.angle(np.exp(1j * (theta - poses[:, 2]))), 0, atol=1e-6)
        np.testing.assert_allclose(np.hypot(rows[:, 6], rows[:, 7]), 1.0, atol=1e-8)
    with pytest.raises(ValueError, match="refusing to overwrite"):
        result.save_json(paths[0])
    with pytest.raises(ValueError, match="which must be"):
        result.save_tum(tmp_path / "x.tum", which="wheels")


def test_stage_times_and_trace_are_recorded():
    result = run_episode(localizer="odometry", seed=0, max_steps=10, **SHORT)
    tr = result.trace
    assert tr.stage_time.shape == (11, 4) and np.all(tr.stage_time[0] == 0)
    assert np.all(tr.stage_time[1:] > 0)
    assert set(result.stage_time_s) == {"localize", "plan", "control", "step"}
    assert tr.ranges.shape == (11, 181) and tr.command.shape == (11, 2)
    assert np.all(np.abs(tr.wheels) <= 1.0)
    np.testing.assert_allclose(np.diff(tr.time), 0.1)


def test_same_seed_same_episode():
    a = run_episode(localizer="odometry", seed=5, max_steps=40, **SHORT)
    b = run_episode(localizer="odometry", seed=5, max_steps=40, **SHORT)
    np.testing.assert_array_equal(a.trace.true_pose, b.trace.true_pose)
    np.testing.assert_array_equal(a.trace.estimate, b.trace.estimate)


@pytest.mark.parametrize("overrides, message", [
    (dict(seed=1.5), "seed must be an integer"),
    (dict(max_steps=0), "max_steps must be a positive integer"),
    (dict(goal=(1.0, math.nan)), "goal must be 2 finite numbers"),
    (dict(start=(1.0, 0.0)), "start must be 3 finite numbers"),
    (dict(render_mode="window"), "render_mode must be"),
    (dict(planner_params=[1]), "planner_params must be a mapping"),
    (dict(speed=1.0), "has no field"),
])
def test_bad_configuration_is_rejected(overrides, message):
    with pytest.raises(ValueError, match=message):
        LoopConfig(**overrides) if "speed" not in overrides else run_episode(**overrides)


def test_command_line_runs_an_episode_and_saves_it(tmp_path, capsys):
    out, png = tmp_path / "run", tmp_path / "paths.png"
    status = main(["--localizer", "odometry", "--goal", "6", "0", "--out", str(out),
                   "--plot", str(png), "--planner-param", "max_speed=0.4"])
    printed = capsys.readouterr().out
    assert status == 0 and "outcome: reached" in printed
    assert png.stat().st_size > 1000 and (out / "episode.clf").exists()
    assert main(["--planner-param", "nonsense"]) == 2


def test_human_rendering_runs_headless():
    result = run_episode(localizer="odometry", seed=0, max_steps=3, render_mode="human", **SHORT)
    assert result.steps == 3


def test_animation_has_one_frame_per_every_steps(tmp_path):
    from PIL import Image

    from corridor_env.loop import animate_episode

    result = run_episode(localizer="odometry", seed=0, max_steps=10, **SHORT)
    gif = animate_episode(result, tmp_path / "run.gif", every=5)
    with Image.open(gif) as image:
        assert image.n_frames == 3  # steps 0, 5, 10
    with pytest.raises(ValueError, match="refusing to overwrite"):
        animate_episode(result, gif)


def test_the_ground_truth_oracle_hands_the_planner_the_true_pose():
    result = run_episode(localizer="ground_truth", seed=2, max_steps=40, **SHORT)
    np.testing.assert_array_equal(result.trace.estimate, result.trace.true_pose)
    assert result.loc_error_max_m == 0.0 and result.steps == 40
    with pytest.raises(ValueError, match="takes no localizer_params"):
        run_episode(localizer="ground_truth", localizer_params={"x": 1}, max_steps=2, **SHORT)


def test_max_steps_above_the_env_time_limit_is_honoured():
    result = run_episode(localizer="ground_truth", seed=0, max_steps=1005,
                         scenario="u_trap", planner="potential_field", stop_on_stuck=False)
    assert result.outcome == "time limit" and result.steps == 1005
    assert result.trace.stuck[1:].any()  # it kept reporting the trap, and was not stopped
