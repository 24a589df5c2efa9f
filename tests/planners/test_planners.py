"""Planner contract, the potential field's force and trap detection, the wavefront's escape."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

import planners
from corridor_env.geometry import Pose2D, Scan
from planners.base import Command, Planner
from planners.wavefront import descend, navigation_function

EMPTY = Scan(ranges=np.full(181, np.inf), angle_min=-math.pi / 2,
             angle_increment=math.pi / 180, range_max=8.0)


def test_registry_lists_and_makes_the_built_ins():
    assert {"potential_field", "wavefront"} <= set(planners.available())
    assert type(planners.make("potential_field")).__name__ == "PotentialFieldPlanner"
    with pytest.raises(ValueError, match="unknown planner 'nope'.*potential_field"):
        planners.make("nope")


def test_a_registered_planner_is_made_by_name():
    class Still(Planner):
        def _reset(self):
            pass

        def _plan(self, pose, scan):
            return Command()

    registry = planners.registry
    name = "still_test_planner"
    registry.register(name, Still)
    try:
        planner = planners.make(name, goal_tolerance=0.5)
        planner.reset((1.0, 0.0))
        assert planner.plan(Pose2D(0.6, 0, 0), EMPTY).reached
        assert not planner.plan(Pose2D(), EMPTY).reached
    finally:
        registry._classes.pop(name)


@pytest.mark.parametrize("name", ["potential_field", "wavefront"])
def test_contract_errors_name_the_problem(name):
    planner = planners.make(name)
    with pytest.raises(RuntimeError, match="before reset"):
        planner.plan(Pose2D(), EMPTY)
    with pytest.raises(ValueError, match="finite"):
        planner.reset((math.nan, 0.0))
    with pytest.raises(ValueError, match=r"\(x, y\)"):
        planner.reset((1.0, 2.0, 3.0))
    planner.reset(Pose2D(3.0, 0.0, 1.0))
    with pytest.raises(ValueError, match="Pose2D"):
        planner.plan((0.0, 0.0, 0.0), EMPTY)
    with pytest.raises(ValueError, match="Scan"):
        planner.plan(Pose2D(), np.ones(181))
    with pytest.raises(ValueError, match="has no field.*bogus"):
        planners.make(name, bogus=1)
    with pytest.raises(ValueError, match="max_speed must be > 0"):
        planners.make(name, max_speed=0.0)


@pytest.mark.parametrize("field, value, message", [
    ("attraction", "cubic", "attraction must be one of"),
    ("q_star", -1.0, "q_star must be > 0"),
    ("eta", -0.1, "eta must be >= 0"),
    ("progress_window", 1.5, "progress_window must be an integer"),
    ("laser_mount", (1.0, 2.0), "laser_mount must be a Pose2D"),
])
def test_potential_field_rejects_bad_parameters(field, value, message):
    with pytest.raises(ValueError, match=message):
        planners.make("potential_field", **{field: value})


@pytest.mark.parametrize("field, value, message", [
    ("walls", [[0.0, 0.0, 1.0, 1.0]], r"walls must be segments of shape \(N, 2, 2\)"),
    ("extent", (0.0, 0.0, -1.0, 1.0), "extent must be"),
    ("use_scans", False, "needs walls"),
])
def test_wavefront_rejects_bad_parameters(field, value, message):
    with pytest.raises(ValueError, match=message):
        planners.make("wavefront", **{field: value})


@given(st.floats(-8, 8), st.floats(-8, 8), st.floats(-8, 8), st.floats(-8, 8),
       st.sampled_from(["combined", "conical", "quadratic"]))
def test_force_in_free_space_points_at_the_goal_and_vanishes_only_there(x, y, gx, gy, kind):
    planner = planners.make("potential_field", attraction=kind)
    planner.reset((gx, gy))
    force = planner.force(Pose2D(x, y), EMPTY)
    d = math.hypot(gx - x, gy - y)
    if d == 0.0:
        assert np.all(force == 0.0)
        return
    assume(d > 1e-6)
    magnitude = np.linalg.norm(force)
    assert magnitude > 0.0
    np.testing.assert_allclose(force / magnitude, [(gx - x) / d, (gy - y) / d], atol=1e-9)
    planner.reset((x, y))
    assert np.all(planner.force(Pose2D(x, y), EMPTY) == 0.0)


def test_step_speed_is_the_force_capped_at_max_speed():
    planner = planners.make("potential_field", zeta=1.0, d_star=1.0, max_speed=0.5)
    planner.reset((0.4, 0.0))
    near = planner.plan(Pose2D(0.0, 0.0), EMPTY)  # quadratic region: |F| = zeta d = 0.4
    assert near.velocity == pytest.approx((0.4, 0.0))
    planner.reset((5.0, 0.0))
    assert planner.plan(Pose2D(), EMPTY).speed == pytest.approx(0.5)


def test_force_is_recomputed_from_each_scan(world):
    """A (moving) obstacle that appears ahead turns the step away from it at the same pose."""
    planner = planners.make("potential_field", eta=0.01)
    planner.reset((5.0, 0.0))
    clear = planner.plan(Pose2D(), EMPTY)
    box = np.array([[[0.6, 0.1], [0.6, 0.4]], [[0.6, 0.4], [0.8, 0.4]]])
    blocked = planner.plan(Pose2D(), world.cast(box, Pose2D()))
    assert clear.direction[1] == pytest.approx(0.0)
    assert blocked.direction[1] < -0.02  # swerves right, away from the box's lower corner
    assert blocked.velocity[0] < clear.velocity[0]


def test_potential_field_steps_around_a_crossing_obstacle(world):
    """A box walking across the robot's way: the field, rebuilt from every scan, keeps
    the robot off it, and the robot still gets to the goal."""

    def box_at(t):
        y = 5.0 - 0.8 * t  # crosses y = 0 at t = 6.25 s, when the robot gets there
        c = np.array([[4.0, y - 0.3], [4.6, y - 0.3], [4.6, y + 0.3], [4.0, y + 0.3]])
        return np.stack([c, np.roll(c, -1, axis=0)], axis=1)

    planner = planners.make("potential_field", max_speed=0.5)
    planner.reset((9.0, 0.0))
    commands, poses = world.drive(planner, box_at, steps=400)
    assert commands[-1].reached
    gaps = [world.clearance(box_at(0.1 * k), p.x, p.y) for k, p in enumerate(poses)]
    assert min(gaps) > planner.params.robot_radius * 0.5
    assert min(gaps) < 1.0  # it did meet the box


def test_laser_mount_moves_the_obstacle_points():
    scan = Scan(ranges=np.where(np.arange(181) == 90, 0.5, np.inf), angle_min=-math.pi / 2,
                angle_increment=math.pi / 180, range_max=8.0)
    centred = planners.make("potential_field", eta=0.01, zeta=1e-3, robot_radius=0.0,
                            q_star=1.0)
    mounted = planners.make("potential_field", eta=0.01, zeta=1e-3, robot_radius=0.0, q_star=1.0,
                            laser_mount=(0.2, 0.0, 0.0))
    for p in (centred, mounted):
        p.reset((5.0, 0.0))
    f_centred, f_mounted = centred.force(Pose2D(), scan), mounted.force(Pose2D(), scan)
    # F_x = d* zeta + eta (1/Q* - 1/D) / D^2 with the return at D = 0.5 m, mounted 0.7 m
    for force, d in ((f_centred, 0.5), (f_mounted, 0.7)):
        assert force[0] == pytest.approx(1e-3 + 0.01 * (1.0 - 1.0 / d) / d**2)
        assert force[1] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("start_y", [0.0, 0.3])
def test_potential_field_is_trapped_in_the_dead_end_and_says_so(world, start_y):
    planner = planners.make("potential_field")
    planner.reset(world.U_GOAL)
    commands, poses = world.drive(planner, world.U_TRAP, start=Pose2D(0.0, start_y, 0.0))
    last = commands[-1]
    assert last.stuck and not last.reached
    assert any(word in last.reason for word in ("vanishing force", "oscillation", "no progress"))
    assert len(commands) < 600  # detected, not run out
    assert poses[-1].x > 1.5  # it went into the U


def test_potential_field_crosses_an_open_corridor(world):
    walls = np.array([[[-1, -1], [12, -1]], [[-1, 1], [12, 1]]], dtype=float)
    planner = planners.make("potential_field")
    planner.reset((10.0, 0.0))
    commands, poses = world.drive(planner, walls, start=Pose2D(0.0, 0.5, 0.0))
    assert commands[-1].reached
    assert min(world.clearance(walls, p.x, p.y) for p in poses) > 0.45


@pytest.mark.parametrize("use_map", [False, True])
def test_wavefront_escapes_the_dead_end(world, use_map):
    walls = world.U_TRAP if use_map else ()
    planner = planners.make("wavefront", walls=walls)
    planner.reset(world.U_GOAL)
    commands, poses = world.drive(planner, world.U_TRAP)
    assert commands[-1].reached, commands[-1].reason
    assert min(world.clearance(world.U_TRAP, p.x, p.y) for p in poses) > 0.25
    assert commands[0].path[0] == (0.0, 0.0) and commands[0].path[-1] == world.U_GOAL


def test_wavefront_reports_an_enclosed_goal_as_stuck():
    box = [((4, -1), (6, -1)), ((6, -1), (6, 1)), ((6, 1), (4, 1)), ((4, 1), (4, -1))]
    planner = planners.make("wavefront", walls=box, use_scans=False)
    planner.reset((5.0, 0.0))
    cmd = planner.plan(Pose2D(), EMPTY)
    assert cmd.stuck and "no path" in cmd.reason and cmd.speed == 0.0


def test_navigation_function_on_an_empty_grid_is_the_octile_distance():
    cost = np.ones((7, 9))
    dist = navigation_function(cost, np.zeros((7, 9), dtype=bool), 3, 4)
    rows, cols = np.indices(cost.shape)
    dr, dc = np.abs(rows - 3), np.abs(cols - 4)
    octile = np.maximum(dr, dc) + (math.sqrt(2) - 1) * np.minimum(dr, dc)
    np.testing.assert_allclose(dist, octile)
    path = descend(dist, 0, 0)
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (3, 4)
    assert np.all(np.diff(dist[path[:, 0], path[:, 1]]) < 0)  # strictly downhill


def test_navigation_function_goes_around_a_wall_without_cutting_corners():
    blocked = np.zeros((5, 5), dtype=bool)
    blocked[1:5, 2] = True  # a wall with a gap at the top row
    dist = navigation_function(np.ones((5, 5)), blocked, 4, 4)
    assert math.isinf(dist[2, 2])
    path = descend(dist, 4, 0)
    assert (0, 2) in {tuple(c) for c in path}  # through the gap
    assert not blocked[path[:, 0], path[:, 1]].any()


def test_progress_monitor_names_each_symptom():
    from planners.progress import ProgressMonitor

    steady = ProgressMonitor(window=10, min_progress=0.1, max_reversals=4)
    assert all(steady.update(10.0 - 0.05 * k, (1.0, 0.0)) == "" for k in range(100))
    stalled = ProgressMonitor(window=10, min_progress=0.1, max_reversals=4)
    reasons = [stalled.update(5.0 + 0.01 * (k % 2), (1.0, 0.0)) for k in range(11)]
    assert reasons[:10] == [""] * 10 and reasons[10].startswith("no progress")
    shaking = ProgressMonitor(window=10, min_progress=0.1, max_reversals=4)
    reasons = [shaking.update(5.0 - 0.2 * k, (1.0 if k % 2 else -1.0, 0.0)) for k in range(5)]
    assert reasons[:4] == [""] * 4 and reasons[4].startswith("oscillation: 4 direction reversals")
    # reversals that fall out of the window are forgotten
    sparse = ProgressMonitor(window=4, min_progress=0.1, max_reversals=3)
    dirs = [(1.0, 0.0), (-1.0, 0.0), (-1.0, 0.0), (-1.0, 0.0), (-1.0, 0.0), (1.0, 0.0)]
    assert all(sparse.update(9.0 - k, d) == "" for k, d in enumerate(dirs * 3))
