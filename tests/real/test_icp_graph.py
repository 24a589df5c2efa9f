"""The pose graph and the loop-closing ICP localizer."""

from __future__ import annotations

import numpy as np
import pytest

import localizers
from benchmarks.real_data import replay_localizer
from benchmarks.relations import score_relations
from corridor_env.geometry import Pose2D, compose_arrays, relative_arrays, wrap_angle
from hardware.logs import read_carmen, read_relations
from localizers.icp_graph import ICPGraphLocalizer
from localizers.pose_graph import LDLSolver, edge_errors, gauss_newton_step, optimize


def _loop(n: int = 24) -> np.ndarray:
    """Poses around a circle of radius 3 m, heading along it."""
    phi = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.column_stack([3 * np.cos(phi), 3 * np.sin(phi), wrap_angle(phi + np.pi / 2)])


def test_pose_graph_recovers_consistent_poses_from_a_drifted_start():
    truth = _loop()
    n = truth.shape[0]
    a = np.r_[np.arange(n - 1), n - 1, 0]
    b = np.r_[np.arange(1, n), 0, n // 2]
    z = relative_arrays(truth[b], truth[a])
    np.testing.assert_allclose(edge_errors(truth, a, b, z), 0.0, atol=1e-12)
    # dead reckoning with a heading bias, then the loop edges pull it back
    biased = z.copy()
    biased[: n - 1, 2] += 0.03
    start = [truth[0]]
    for d in biased[: n - 1]:
        start.append(compose_arrays(start[-1], d))
    w = np.tile([1e4, 1e4, 1e5], (a.size, 1))
    x = optimize(np.array(start), a, b, z, w, iterations=20)
    np.testing.assert_allclose(x, truth, atol=1e-6)


def test_a_kept_factorization_gives_the_fresh_solution_and_follows_a_new_edge_set():
    truth = _loop()
    n = truth.shape[0]
    a, b = np.r_[np.arange(n - 1), 0], np.r_[np.arange(1, n), n // 2]
    z = relative_arrays(truth[b], truth[a]) + 0.01  # inconsistent: a nonzero step
    w = np.tile([1e4, 1e4, 1e5], (a.size, 1))
    x = truth + 0.05
    kept = LDLSolver()
    first = gauss_newton_step(x, a, b, z, w, solver=kept)
    np.testing.assert_array_equal(first, gauss_newton_step(x, a, b, z, w))
    x2 = x + first  # the next iteration: same pattern, new values (refactorized)
    np.testing.assert_array_equal(gauss_newton_step(x2, a, b, z, w, solver=kept),
                                  gauss_newton_step(x2, a, b, z, w))
    a3, b3 = np.r_[a, 3], np.r_[b, 15]  # one more loop edge: a new pattern, a new ordering
    z3 = np.vstack([z, relative_arrays(truth[15][None], truth[3][None])])
    w3 = np.vstack([w, w[:1]])
    np.testing.assert_array_equal(gauss_newton_step(x2, a3, b3, z3, w3, solver=kept),
                                  gauss_newton_step(x2, a3, b3, z3, w3))


def test_pose_graph_robust_loop_edge_is_down_weighted():
    truth = _loop(12)
    n = truth.shape[0]
    a, b = np.r_[np.arange(n - 1), 0], np.r_[np.arange(1, n), n // 2]
    z = relative_arrays(truth[b], truth[a])
    z[-1] += [2.0, -1.0, 0.5]  # a wrong loop closure
    w = np.tile([1e4, 1e4, 1e5], (a.size, 1))
    robust = np.r_[np.zeros(n - 1), 1.0]
    x = optimize(truth.copy(), a, b, z, w, dcs_phi=robust, iterations=20)
    assert np.abs(x - truth).max() < 0.05


def test_icp_graph_closes_loops_in_a_room(ray_cast, room):
    loc = ICPGraphLocalizer(node_distance_m=0.3, loop_min_age_nodes=7)
    poses = []
    pose = Pose2D(-1.5, -1.5, 0.0)
    loc.reset(ray_cast(room, pose), pose)
    poses.append(pose)
    steps = [Pose2D(0.1, 0.0, 0.0)] * 30 + [Pose2D(0.05, 0.0, np.pi / 20)] * 20
    for _ in range(2):
        for d in steps:
            pose = pose.compose(d)
            poses.append(pose)
            est = loc.update(ray_cast(room, pose), Pose2D(d.x * 1.03, d.y, d.theta + 0.004))
            assert est.ok, est.reason
    refined = loc.refined_trajectory()
    truth = np.array([p.as_array() for p in poses])
    assert refined.shape == truth.shape
    assert np.abs(refined[:, :2] - truth[:, :2]).max() < 0.02
    closures = loc.loop_closures()
    assert loc.revises_past and len(closures) == loc.loops > 0
    for c in closures:  # the older node lies a lap before the newer one
        assert c.a < c.b and c.scan_a < c.scan_b and 0.5 <= c.score <= 1.0
        assert np.hypot(*(truth[c.scan_b, :2] - truth[c.scan_a, :2])) < 1.0
    with pytest.raises(ValueError, match="loop_min_matched"):
        ICPGraphLocalizer(loop_min_matched=2.0)
    with pytest.raises(ValueError, match="loop_min_age_nodes"):
        ICPGraphLocalizer(loop_min_age_nodes=4, loop_window_nodes=2)


def test_icp_graph_closes_a_loop_after_metres_of_drift(ray_cast):
    """Two laps of a ring corridor seen with a 6 m range, odometry 5 % long: plain ICP is
    metres off when it returns, far beyond a fixed search radius, yet the loop closes at
    the first return and the final trajectory is right where the laps meet."""
    outer = [(-2, -2), (22, -2), (22, 14), (-2, 14)]
    inner = [(0, 0), (20, 0), (20, 12), (0, 12)]
    segs = [(*outer[i], *outer[(i + 1) % 4]) for i in range(4)]
    segs += [(*inner[i], *inner[(i + 1) % 4]) for i in range(4)]
    for cx, cy in ((6, -1.6), (14, 13.6), (21.6, 5), (-1.6, 8), (10, -1.6)):  # pillars
        segs += [(cx - .2, cy - .2, cx + .2, cy - .2), (cx + .2, cy - .2, cx + .2, cy + .2),
                 (cx + .2, cy + .2, cx - .2, cy + .2), (cx - .2, cy + .2, cx - .2, cy - .2)]
    world = np.array(segs, dtype=float)
    graph, icp = ICPGraphLocalizer(), localizers.make("icp")
    pose = Pose2D(-1.0, -1.0, 0.0)
    for loc in (graph, icp):
        loc.reset(ray_cast(world, pose, max_range=6.0), pose)
    truth = [pose.as_array()]
    straight, turn = Pose2D(0.2, 0.0, 0.0), Pose2D(0.1, 0.0, np.pi / 20)
    lap = [straight] * 110 + [turn] * 10 + [straight] * 70 + [turn] * 10
    lap = lap * 2
    for d in lap * 2:
        pose = pose.compose(d)
        truth.append(pose.as_array())
        scan = ray_cast(world, pose, max_range=6.0)
        for loc in (graph, icp):
            loc.update(scan, Pose2D(d.x * 1.05, 0.0, d.theta))
    truth = np.array(truth)
    assert icp.pose.distance_to(Pose2D.from_array(truth[-1])) > 2.0
    refined = graph.refined_trajectory()
    error = np.hypot(*(refined[:, :2] - truth[:, :2]).T)
    laps = [c for c in graph.loop_closures() if c.scan_a < 20 and c.scan_b >= len(lap) - 5]
    assert laps and all(error[c.scan_b] < 0.05 for c in laps)
    assert error[-1] < 0.05 and error.mean() < 0.3


def test_icp_graph_on_intel_excerpt(excerpt_log, excerpt_relations):
    log, rel = read_carmen(excerpt_log), read_relations(excerpt_relations)
    assert "icp_graph" in localizers.available()
    online, ok, _, refined = replay_localizer(localizers.make("icp_graph"), log.laser,
                                              log.laser.odom_pose)
    assert ok.all() and refined is not None and refined.shape == online.shape
    score = score_relations(log.laser.stamp, refined, rel)
    assert score.trans.mean < 0.025 and score.rot_deg.mean < 0.4
