"""The grid ray cast is exact: it equals pymunk's segment_query_first and a brute-force cast."""

import math

import numpy as np
import pymunk
import pytest
import shapely
from hypothesis import given
from hypothesis import strategies as st

from corridor_env import scenarios
from corridor_env.raycast import NO_SEGMENT, SegmentGrid
from corridor_env.world import World


def brute_force(segs, ox, oy, angles, max_range):
    """All-pairs reference: nearest ray/segment intersection per ray."""
    d = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    a = segs[:, :2]
    e = segs[:, 2:] - a
    den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    w = a - np.array([ox, oy])
    with np.errstate(all="ignore"):
        t = (w[None, :, 0] * e[None, :, 1] - w[None, :, 1] * e[None, :, 0]) / den
        u = (w[None, :, 0] * d[:, None, 1] - w[None, :, 1] * d[:, None, 0]) / den
    t = np.where((den != 0) & (t >= 0) & (u >= 0) & (u <= 1), t, np.inf)
    best = t.min(axis=1)
    best[best >= max_range] = np.inf
    return best


def random_free_points(free, rng, n):
    xmin, ymin, xmax, ymax = free.bounds
    pts = []
    while len(pts) < n:
        x, y = rng.uniform(xmin, xmax), rng.uniform(ymin, ymax)
        if shapely.contains_xy(free, x, y):
            pts.append((x, y))
    return pts


@pytest.mark.parametrize("name", scenarios.available())
def test_ranges_equal_pymunk_segment_query_first(name):
    rng = np.random.default_rng(7)
    world = World(scenarios.load(name).sample(rng))
    max_range = 90.0
    angles = np.linspace(-math.pi, math.pi, 181, endpoint=False)
    everything = pymunk.ShapeFilter()
    for x, y in random_free_points(world.layout.free_space, rng, 12):
        heading = rng.uniform(-math.pi, math.pi)
        got, index = world.cast(x, y, angles + heading, max_range)
        for k, a in enumerate(angles + heading):
            end = (x + max_range * math.cos(a), y + max_range * math.sin(a))
            hit = world.space.segment_query_first((x, y), end, 0.0, everything)
            if hit is None:
                assert got[k] == math.inf and index[k] == NO_SEGMENT
            else:
                assert abs(got[k] - hit.alpha * max_range) <= 1e-9


@given(
    seed=st.integers(0, 2**32 - 1),
    m=st.integers(1, 120),
    ox=st.floats(-15, 35),
    oy=st.floats(-15, 35),
    cell=st.sampled_from([None, 0.3, 2.0, 50.0]),
)
def test_grid_equals_brute_force_on_random_segments(seed, m, ox, oy, cell):
    rng = np.random.default_rng(seed)
    segs = np.empty((m, 4))
    segs[:, :2] = rng.uniform(0, 20, (m, 2))
    segs[:, 2:] = segs[:, :2] + rng.uniform(-4, 4, (m, 2))
    angles = rng.uniform(-math.pi, math.pi, 64)
    got, _ = SegmentGrid(segs, cell=cell).cast(ox, oy, angles, 30.0)
    want = brute_force(segs, ox, oy, angles, 30.0)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_axis_aligned_rays_hit_known_walls():
    segs = np.array([[0, -1, 10, -1], [0, 1, 10, 1], [10, -1, 10, 1]], dtype=float)
    r, i = SegmentGrid(segs).cast(2.0, 0.0, [0.0, math.pi / 2, -math.pi / 2, math.pi], 50.0)
    np.testing.assert_allclose(r[:3], [8.0, 1.0, 1.0], atol=1e-12)
    assert list(i[:3]) == [2, 1, 0]
    assert r[3] == math.inf and i[3] == NO_SEGMENT


def test_moving_segments_are_hit_and_indexed_after_static():
    segs = np.array([[5, -5, 5, 5]], dtype=float)
    moving = np.array([[3, -1, 3, 1]], dtype=float)
    r, i = SegmentGrid(segs).cast(0.0, 0.0, [0.0, 1.2], 50.0, moving)
    assert r[0] == pytest.approx(3.0) and i[0] == 1
    assert i[1] == NO_SEGMENT


def test_bad_segments_raise():
    with pytest.raises(ValueError, match="shape"):
        SegmentGrid(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="non-finite"):
        SegmentGrid(np.array([[0, 0, np.nan, 1.0]]))
    with pytest.raises(ValueError, match="cell"):
        SegmentGrid(np.array([[0, 0, 1.0, 1.0]]), cell=-1.0)


def test_batch_equals_one_scan_at_a_time():
    # university has more segments per beam than the sweep takes: the batch walks the grid
    from corridor_env.lms200_model import SimulatedLMS200

    world = World(scenarios.load("university").sample(np.random.default_rng(3)))
    laser = SimulatedLMS200()
    rng = np.random.default_rng(4)
    points = random_free_points(world.layout.free_space, rng, 24)
    poses = np.array([[x, y, rng.uniform(-math.pi, math.pi)] for x, y in points])
    n, b = len(poses), laser.geometry.n_beams
    ranges, index = np.empty(n * b), np.empty(n * b, dtype=np.int64)
    world.cast_beams(poses[:, 0].copy(), poses[:, 1].copy(), np.cos(poses[:, 2]),
                     np.sin(poses[:, 2]), laser.beam_cos, laser.beam_sin, False, 90.0, ranges,
                     index)
    for k, (x, y, th) in enumerate(poses):
        one, one_index = np.empty(b), np.empty(b, dtype=np.int64)
        world.cast_beams(np.array([x]), np.array([y]), np.array([math.cos(th)]),
                         np.array([math.sin(th)]), laser.beam_cos, laser.beam_sin, False, 90.0,
                         one, one_index)
        np.testing.assert_array_equal(ranges[k * b:(k + 1) * b], one)
        np.testing.assert_array_equal(index[k * b:(k + 1) * b], one_index)
