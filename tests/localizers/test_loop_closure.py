"""The correlative branch-and-bound matcher and the loop-closure search windows and jobs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from localizers.correlative import Search, likelihood_pyramid, thin_points
from localizers.icp_core import scan_normals
from localizers.loop_closure import LoopJob, LoopSettings, path_lengths, search_window


def _outline(segments: list[tuple[tuple[float, float], tuple[float, float]]],
             spacing: float = 0.02) -> np.ndarray:
    pts = []
    for a, b in segments:
        n = max(2, int(math.dist(a, b) / spacing))
        t = np.linspace(0.0, 1.0, n)[:, None]
        pts.append((1 - t) * np.array(a) + t * np.array(b))
    return np.concatenate(pts)


ROOM = [((0, 0), (10, 0)), ((10, 0), (10, 6)), ((10, 6), (4, 6)), ((4, 6), (4, 3)),
        ((4, 3), (0, 3)), ((0, 3), (0, 0)), ((7, 2), (8, 2)), ((7, 2), (7, 3))]


def _seen_from(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """``points`` (world) in the frame of ``pose``."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return (points - pose[:2]) @ np.array([[c, -s], [s, c]])


def _exhaustive(pyr, points: np.ndarray, center: np.ndarray, window: float,
                angles: np.ndarray) -> float:
    """The best score by scoring every pose of the window at level 0."""
    level, res, (min_x, min_y) = pyr.levels[0], pyr.resolution, pyr.origin
    reach = int(math.ceil(window / res))
    best = 0.0
    for theta in angles:
        c, s = math.cos(theta), math.sin(theta)
        p = points @ np.array([[c, s], [-s, c]]) + center[:2]
        col = np.floor((p[:, 0] - min_x) / res).astype(int)
        row = np.floor((p[:, 1] - min_y) / res).astype(int)
        for dc in range(-reach, reach + 1):
            for dr in range(-reach, reach + 1):
                r, q = row + dr, col + dc
                inside = (r >= 0) & (r < level.shape[0]) & (q >= 0) & (q < level.shape[1])
                score = level[r[inside], q[inside]].sum() / len(points)
                best = max(best, score)
    return best


def test_branch_and_bound_finds_the_pose_with_no_initial_guess():
    rng = np.random.default_rng(0)
    world = _outline(ROOM)
    truth = np.array([2.0, 1.5, 0.3])
    scan = thin_points(_seen_from(world, truth) + rng.normal(0, 0.01, world.shape), 0.1)
    pyr = likelihood_pyramid(world, 0.1, 0.1, 5)
    far = np.array([0.5, 0.5, -0.4])  # 2 m and 0.7 rad from the truth
    search = Search(pyr, scan, far, 3.0, 1.0, 0.3, 1.0, 1 << 30)
    steps = 0
    while not search.step():
        steps += 1
    found = search.result()
    assert found is not None and steps == 1
    assert np.hypot(*(found.pose[:2] - truth[:2])) <= 0.1 and abs(found.pose[2] - 0.3) < 0.02
    assert found.score > 0.7 and found.runner_up < 0.8 * found.score  # a distinct place
    # the same answer however the rotations are split over steps
    split = Search(pyr, scan, far, 3.0, 1.0, 0.3, 1.0, 7)
    n = 0
    while not split.step():
        n += 1
    again = split.result()
    assert n > 10 and again.score == found.score and again.runner_up == found.runner_up
    np.testing.assert_array_equal(again.pose, found.pose)
    with pytest.raises(RuntimeError, match="before the search finished"):
        Search(pyr, scan, far, 3.0, 1.0, 0.3, 1.0, 7).result()


def test_branch_and_bound_is_exact():
    """The pruned search returns the best score of an exhaustive search of the window."""
    world = _outline(ROOM)
    scan = thin_points(_seen_from(world, np.array([6.0, 2.5, -0.2])), 0.1)[::3]
    pyr = likelihood_pyramid(world, 0.1, 0.1, 3)
    center = np.array([5.6, 2.9, 0.0])
    search = Search(pyr, scan, center, 0.8, 0.3, 0.0, 1.0, 1 << 30)
    search.step()
    search.step()
    got = search.result()
    best = _exhaustive(pyr, scan, center, 0.8, search.angles)
    assert got.score == pytest.approx(best, abs=1e-6)


def test_a_repeated_corridor_is_ambiguous():
    """Two identical rooms side by side: the runner-up scores as well as the winner."""
    left = _outline([((0, 0), (4, 0)), ((4, 0), (4, 3)), ((4, 3), (0, 3)), ((0, 3), (0, 0)),
                     ((1, 1), (2, 1))])
    world = np.concatenate([left, left + [6.0, 0.0]])
    scan = thin_points(_seen_from(left, np.array([2.0, 1.5, 0.0])), 0.1)
    pyr = likelihood_pyramid(world, 0.1, 0.1, 6)
    search = Search(pyr, scan, np.array([5.0, 1.5, 0.0]), 4.5, 0.2, 0.3, 1.0, 1 << 30)
    search.step()
    search.step()
    found = search.result()
    assert found.runner_up > 0.95 * found.score


def test_search_windows_grow_with_the_graph_path_and_shrink_after_a_loop():
    # a chain 0-1-2-3-4 of 2 m steps, then a loop edge 4-0
    a, b = np.array([0, 1, 2, 3]), np.array([1, 2, 3, 4])
    lengths = np.full(4, 2.0)
    path = path_lengths(5, a, b, lengths, 4)
    np.testing.assert_allclose(path, [8.0, 6.0, 4.0, 2.0, 0.0])
    closed = path_lengths(5, np.r_[a, 0], np.r_[b, 4], np.r_[lengths, 0.0], 4)
    np.testing.assert_allclose(closed, [0.0, 2.0, 4.0, 2.0, 0.0], atol=1e-6)
    linear, angular = search_window(np.array([0.0, 10.0, 1000.0]), np.array([0.0, 0.3, 20.0]),
                                    0.5, 3.0, 8.0, 0.1, 0.005)
    np.testing.assert_allclose(linear, [0.5, 1.4, 8.0])
    np.testing.assert_allclose(angular, [0.1, 0.15, math.pi])


def _settings(**changes) -> LoopSettings:
    base = dict(resolution_m=0.1, min_score=0.5, max_ambiguity=0.9, ambiguity_m=1.0,
                search_budget=100_000, max_range_m=20.0, gate_m=0.3, min_matched=0.6,
                max_residual_m=0.04, max_disagreement_m=0.3, max_disagreement_rad=0.1,
                gate_end_m=0.15, gate_decay=0.7, kernel_m=0.05, sigma_m=0.02,
                max_iterations=30, tol_m=1e-5, tol_rad=1e-5, min_information=1e3,
                min_points=20)
    return LoopSettings(**{**base, **changes})


def _with_normals(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    normals, ok = scan_normals(points, 3, 0.15, 0.25, 0.1)
    return points[ok], normals[ok]


def _beam_scan(world_segments, pose: np.ndarray, n: int = 361) -> np.ndarray:
    """Beam-ordered points of a noiseless 360-degree scan from ``pose`` (sensor frame)."""
    seg = np.array([(*p, *q) for p, q in world_segments], dtype=float)
    out = []
    for ang in np.linspace(-math.pi, math.pi, n, endpoint=False):
        d = np.array([math.cos(ang + pose[2]), math.sin(ang + pose[2])])
        best = np.inf
        for ax, ay, bx, by in seg:
            e = np.array([bx - ax, by - ay])
            w = np.array([ax - pose[0], ay - pose[1]])
            den = d[0] * e[1] - d[1] * e[0]
            if abs(den) < 1e-12:
                continue
            t = (w[0] * e[1] - w[1] * e[0]) / den
            u = (w[0] * d[1] - w[1] * d[0]) / den
            if t > 1e-9 and 0 <= u <= 1:
                best = min(best, t)
        if np.isfinite(best):
            out.append((best * math.cos(ang), best * math.sin(ang)))
    return np.array(out)


def _run(job: LoopJob) -> LoopJob:
    steps = 0
    while not job.step():
        steps += 1
        assert steps < 1000
    return job


def test_loop_job_verifies_a_true_loop_and_rejects_a_corridor():
    older, newer = np.array([1.0, 1.0, 0.0]), np.array([2.5, 2.0, 0.4])
    submap = _with_normals(_beam_scan(ROOM, older))
    scan = _beam_scan(ROOM, newer)
    truth = _seen_from(newer[None, :2], older)[0]
    center = np.array([0.8, 1.8, 0.1])  # the graph's drifted guess, 0.9 m off
    job = _run(LoopJob(3, 40, submap, scan, center, 1.5, 0.5, _settings()))
    assert job.match is not None, job.reason
    assert np.hypot(*(job.match.pose[:2] - truth)) < 0.01
    assert abs(job.match.pose[2] - 0.4) < 0.005 and job.match.score > 0.7
    # a long featureless corridor: slid along it the scan fits as well
    corridor = [((-30, 0), (30, 0)), ((-30, 2.5), (30, 2.5))]
    sub = _with_normals(_beam_scan(corridor, np.array([0.0, 1.2, 0.0])))
    job = _run(LoopJob(3, 40, sub, _beam_scan(corridor, np.array([2.0, 1.2, 0.0])),
                       np.array([1.0, 0.0, 0.0]), 3.0, 0.2, _settings()))
    assert job.match is None and "ambiguous" in job.reason
    # nothing there to match
    far = _run(LoopJob(3, 40, submap, scan + [40.0, 0.0], center, 1.0, 0.2, _settings()))
    assert far.match is None and far.reason
