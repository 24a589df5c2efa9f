"""Split & merge (thesis 3.1) and RANSAC (thesis 4.1) on known geometry."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from localizer_scenes import cast, corridor

from corridor_env.geometry import Pose2D
from localizers.features import (
    RansacParams,
    fitted_segment,
    ransac_lines,
    scan_points,
    segments_array,
    split_and_merge,
    split_merge_vertices,
    split_vertices,
)


def polyline(corners, per_edge=20):
    """Ordered points along a polyline through ``corners``, corners included once."""
    pts = [np.linspace(a, b, per_edge, endpoint=False)
           for a, b in zip(corners[:-1], corners[1:], strict=True)]
    return np.vstack(pts + [np.asarray(corners[-1:], dtype=float)])


def test_split_finds_the_corners_of_a_polyline():
    corners = [(0.0, 0.0), (2.0, 0.0), (2.0, 1.5), (4.0, 1.5)]
    pts = polyline(corners)
    vertices = split_vertices(pts, 0.05)
    np.testing.assert_allclose(pts[vertices], corners)


def test_split_follows_the_thesis_first_to_farthest_order():
    # a bump: the split's first line (0 -> last) has its farthest point at the bump's top
    pts = np.array([[0, 0], [1, 0], [2, 1], [3, 0], [4, 0]], dtype=float)
    assert split_vertices(pts, 0.5).tolist() == [0, 2, 4]  # 1 and 3 lie 0.447 m off
    assert split_vertices(pts, 0.4).tolist() == [0, 1, 2, 3, 4]
    assert split_vertices(pts, 1.5).tolist() == [0, 4]


def test_merge_removes_vertices_the_split_needed_only_for_other_points():
    # point 4 is a spike: the split must bend toward it (vertices 1 and 3), but over the
    # vertices alone (the merge, 3.1.2) every vertex lies within 0.5 m of the line 0 -> 5
    pts = np.array([[0.3, 1.3], [2.8, 1.3], [3.0, 1.9], [3.6, 1.8], [3.6, 1.1], [3.7, 1.9]])
    assert split_vertices(pts, 0.5).tolist() == [0, 1, 3, 5]
    assert split_merge_vertices(pts, 0.5)[0].tolist() == [0, 5]


@given(st.integers(0, 2**32 - 1), st.floats(0.02, 0.5))
def test_merge_keeps_a_subset_of_the_split_vertices_within_the_threshold(seed, threshold):
    rng = np.random.default_rng(seed)
    a = np.sort(rng.uniform(0, math.pi, 60))
    pts = np.column_stack((4 * np.cos(a), 2 * np.sin(a))) + rng.normal(0, 0.05, (60, 2))
    split = split_vertices(pts, threshold)
    merged = split_merge_vertices(pts, threshold)[0]
    assert set(merged) <= set(split) and merged[0] == 0 and merged[-1] == 59
    for i, j in zip(merged[:-1], merged[1:], strict=True):
        between = split[(split > i) & (split < j)]
        e, rel = pts[j] - pts[i], pts[between] - pts[i]
        d = np.abs(e[0] * rel[:, 1] - e[1] * rel[:, 0]) / np.linalg.norm(e)
        assert np.all(d <= threshold)


def test_break_distance_cuts_at_range_discontinuities():
    left = np.column_stack((np.linspace(0, 2, 21), np.zeros(21)))
    right = np.column_stack((np.linspace(3, 5, 21), np.zeros(21)))
    pts = np.vstack((left, right))
    assert len(split_and_merge(pts, 0.1)) == 1  # the thesis's connected polyline
    segs = split_and_merge(pts, 0.1, break_distance=0.5)
    assert [(s.first, s.last) for s in segs] == [(0, 20), (21, 41)]
    assert [s.length for s in segs] == pytest.approx([2.0, 2.0])


def test_split_and_merge_rejects_bad_input():
    with pytest.raises(ValueError, match="threshold"):
        split_vertices(np.zeros((3, 2)), 0.0)
    with pytest.raises(ValueError, match="shape"):
        split_and_merge(np.zeros((3, 3)), 0.1)
    with pytest.raises(ValueError, match="break_distance"):
        split_and_merge(np.zeros((3, 2)), 0.1, break_distance=-1.0)
    assert split_and_merge(np.zeros((0, 2)), 0.1) == ()


def test_refit_recovers_the_walls_of_a_corridor_scan():
    walls = corridor(length=20.0, width=2.4)
    scan = cast(walls, Pose2D(3.0, 0.2, 0.1))
    pts, beams = scan_points(scan)
    segs = split_and_merge(pts, 0.1, beams=beams, refit=True, min_points=5)
    to_world = Pose2D(3.0, 0.2, 0.1)
    offsets = sorted(round(abs(s.transformed(to_world).y0), 6) for s in segs
                     if abs(math.sin(s.transformed(to_world).angle)) < 1e-6)
    assert offsets and all(o == pytest.approx(1.2, abs=1e-6) for o in offsets)


poses = st.builds(Pose2D, st.floats(-5, 5), st.floats(-5, 5), st.floats(-math.pi, math.pi))


@given(poses)
def test_split_and_merge_is_invariant_to_the_robots_motion(pose):
    walls = corridor(length=15.0, width=2.0, doors=((4.0, "left"), (7.0, "right")))
    # noise breaks the exact distance ties of a symmetric noise-free scan
    pts, beams = scan_points(cast(walls, Pose2D(2.0, 0.1, 0.05), noise=0.003,
                                  rng=np.random.default_rng(5)))
    segs = split_and_merge(pts, 0.1, beams=beams)
    moved = split_and_merge(pose.transform_points(pts), 0.1, beams=beams)
    assert len(moved) == len(segs)
    np.testing.assert_allclose(segments_array(moved),
                               segments_array([s.transformed(pose) for s in segs]), atol=1e-9)


@given(poses, st.integers(0, 2**32 - 1))
def test_ransac_is_invariant_to_the_robots_motion(pose, seed):
    walls = corridor(length=15.0, width=2.0)
    pts, beams = scan_points(cast(walls, Pose2D(2.0, 0.1, 0.05), noise=0.003,
                                  rng=np.random.default_rng(5)))
    params = RansacParams(refit=False)
    segs = ransac_lines(pts, np.random.default_rng(seed), params, beams=beams)
    moved = ransac_lines(pose.transform_points(pts), np.random.default_rng(seed), params,
                         beams=beams)
    members = [(s.first, s.last, s.n_points) for s in segs]
    assert [(s.first, s.last, s.n_points) for s in moved] == members
    np.testing.assert_allclose(segments_array(moved),
                               segments_array([s.transformed(pose) for s in segs]), atol=1e-7)


def test_ransac_finds_the_side_walls_with_the_thesis_settings():
    walls = corridor(length=20.0, width=2.4)
    rng = np.random.default_rng(3)
    scan = cast(walls, Pose2D(2.0, 0.0, 0.0), noise=0.01, rng=rng)
    pts, beams = scan_points(scan)
    segs = ransac_lines(pts, rng, RansacParams(threshold=0.05, min_points=20), beams=beams)
    assert len(segs) >= 2
    for s in segs:
        assert s.n_points >= 20
        assert np.all(s.distances(pts[np.isin(beams, np.arange(s.first, s.last + 1))]).min() < 0.05)
    side = [s for s in segs if abs(math.sin(s.angle)) < 0.05]
    assert sorted(round(abs(s.normal_offset), 1) for s in side)[:2] == [1.2, 1.2]


def test_ransac_is_deterministic_for_a_seed_and_uses_the_callers_generator():
    walls = corridor(length=20.0, width=2.4, doors=((4.0, "left"),))
    pts, beams = scan_points(cast(walls, Pose2D(2.0, 0.0, 0.0), noise=0.01,
                                  rng=np.random.default_rng(0)))
    a = ransac_lines(pts, np.random.default_rng(7), beams=beams)
    b = ransac_lines(pts, np.random.default_rng(7), beams=beams)
    assert a == b
    rng = np.random.default_rng(7)
    state = rng.bit_generator.state
    ransac_lines(pts, rng, beams=beams)
    assert rng.bit_generator.state != state


def test_ransac_stops_when_few_points_remain_and_validates():
    rng = np.random.default_rng(0)
    assert ransac_lines(np.zeros((0, 2)), rng) == ()
    line = np.column_stack((np.linspace(0, 3, 19), np.zeros(19)))
    assert ransac_lines(line, rng) == ()  # 19 < min_points = 20
    assert len(ransac_lines(np.vstack((line, [[3.2, 0.0]])), rng)) == 1
    with pytest.raises(ValueError, match="Generator"):
        ransac_lines(line, 0)
    with pytest.raises(ValueError, match="min_points"):
        RansacParams(min_points=1)
    with pytest.raises(ValueError, match="threshold"):
        RansacParams(threshold=-0.1)


def test_ransac_density_criterion_rejects_sparse_lines():
    sparse = np.column_stack((np.linspace(0, 40, 25), np.zeros(25)))  # 0.6 points per metre
    rng = np.random.default_rng(0)
    assert ransac_lines(sparse, rng, RansacParams(min_density=2.0, outlier_radius=2.0)) == ()
    assert len(ransac_lines(sparse, rng, RansacParams(min_density=0.5, outlier_radius=2.0,
                                                       max_gap=math.inf))) == 1


def test_refit_segments_are_the_total_least_squares_fits_of_their_points():
    pts, beams = scan_points(cast(corridor(doors=((3.0, "left"),)), Pose2D(1.0, 0.2, 0.3),
                                  noise=0.01, rng=np.random.default_rng(2)))
    segs = split_and_merge(pts, 0.1, beams=beams, break_distance=0.5, refit=True, min_points=5)
    vertices = np.concatenate(split_merge_vertices(pts, 0.1, 0.5))
    assert len(segs) >= 4
    for seg in segs:
        i, j = np.searchsorted(beams, seg.first), np.searchsorted(beams, seg.last)
        assert i in vertices and j in vertices and seg.n_points == j - i + 1
        inner = pts[i + 1 : j] if j - i - 1 >= 3 else None
        expected = fitted_segment(pts[i : j + 1], seg.first, seg.last, inner)
        np.testing.assert_allclose([seg.x0, seg.y0, seg.x1, seg.y1],
                                   [expected.x0, expected.y0, expected.x1, expected.y1],
                                   atol=1e-12)
