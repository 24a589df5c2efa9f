"""The speed kernels give exact results: the angular-sweep ray cast equals the grid walk bit
for bit, a scan from one pose equals its beams walking the grid one by one, a scan is the same alone and in a batch of robots with their own people, the
quantizer equals the sensor model's formula, and a vector-env robot sees what the single env
sees."""

import math

import numpy as np
import pymunk
import pytest
from hypothesis import given
from hypothesis import strategies as st

from corridor_env import scenarios
from corridor_env.env import CorridorEnv
from corridor_env.geometry import Pose2D
from corridor_env.lms200_model import LMS200Config, SimulatedLMS200
from corridor_env.raycast import (
    _cast_all,
    _sweep,
    _uniform_beams,
    cast_rays,
)
from corridor_env.vector_env import CorridorVectorEnv
from corridor_env.world import World


def sample_poses(world, rng, n):
    """Poses at random in and around the map, on walls and exactly on wall endpoints."""
    segs = world.segments
    lo, hi = segs.reshape(-1, 2).min(axis=0) - 1.0, segs.reshape(-1, 2).max(axis=0) + 1.0
    free = np.column_stack([rng.uniform(lo[0], hi[0], n), rng.uniform(lo[1], hi[1], n)])
    s = segs[rng.integers(0, len(segs), n)]
    f = rng.uniform(0.0, 1.0, n)
    f[: n // 4] = 0.0  # on an endpoint
    on_wall = s[:, :2] + f[:, None] * (s[:, 2:] - s[:, :2])
    xy = np.vstack([free, on_wall])
    return np.column_stack([xy, rng.uniform(-math.pi, math.pi, len(xy))])


def all_movers(n, moving):
    """Every pose's world holds all of ``moving``."""
    return np.zeros(n, np.int64), np.full(n, moving.shape[0], np.int64)


def grid_and_sweep(world, laser, poses):
    n, b = len(poses), laser.config.n_beams
    args = (poses[:, 0].copy(), poses[:, 1].copy(), np.cos(poses[:, 2]), np.sin(poses[:, 2]),
            laser.beam_cos, laser.beam_sin)
    g = world.grid
    lo, hi = all_movers(n, world.moving_pd)
    a0, inv_inc = _uniform_beams(laser.beam_cos, laser.beam_sin)
    assert inv_inc > 0.0
    # the grid walk with its people tested beam by beam, and swept
    grid_r, grid_i = np.empty(n * b), np.empty(n * b, dtype=np.int64)
    _cast_all(*args, False, laser.cast_range, g.segments.shape[0], g.x0, g.y0, g.cell, g.nx,
              g.ny, g.cell_start, g.cell_items, g.cell_segments, world.moving_pd, lo, hi,
              grid_r, grid_i, 0.0, 0.0)
    swept_r, swept_i = np.empty(n * b), np.empty(n * b, dtype=np.int64)
    _cast_all(*args, False, laser.cast_range, g.segments.shape[0], g.x0, g.y0, g.cell, g.nx,
              g.ny, g.cell_start, g.cell_items, g.cell_segments, world.moving_pd, lo, hi,
              swept_r, swept_i, a0, inv_inc)
    np.testing.assert_array_equal(swept_r, grid_r)
    np.testing.assert_array_equal(swept_i, grid_i)
    sweep_r, sweep_i = np.empty(n * b), np.empty(n * b, dtype=np.int64)
    _sweep(*args, a0, inv_inc, laser.cast_range, g.point_direction, world.moving_pd, lo, hi,
           sweep_r, sweep_i)
    return grid_r, grid_i, sweep_r, sweep_i


@pytest.mark.parametrize("name", scenarios.available())
def test_a_scan_from_one_pose_equals_each_beam_walking_alone(name):
    # from one pose the origin's cell meets every beam in one loop, then each beam walks on;
    # given a pose per beam (the same one), every beam walks the whole way by itself
    rng = np.random.default_rng(abs(hash(name)) % 2**32)
    world = World(scenarios.load(name).sample(np.random.default_rng(2)))
    laser = SimulatedLMS200()
    poses = sample_poses(world, rng, 30)
    n, b = len(poses), laser.config.n_beams
    g = world.grid
    lo, hi = all_movers(n, world.moving_pd)
    results = []
    for per_beam in (False, True):
        rep = b if per_beam else 1
        xy_c_s = [np.repeat(v, rep) for v in (poses[:, 0], poses[:, 1], np.cos(poses[:, 2]),
                                               np.sin(poses[:, 2]))]
        r, i = np.empty(n * b), np.empty(n * b, dtype=np.int64)
        _cast_all(*xy_c_s, laser.beam_cos, laser.beam_sin, per_beam, laser.cast_range,
                  g.segments.shape[0], g.x0, g.y0, g.cell, g.nx, g.ny, g.cell_start,
                  g.cell_items, g.cell_segments, world.moving_pd, lo, hi, r, i, 0.0, 0.0)
        results.append((r, i))
    assert np.isfinite(results[0][0]).any()
    np.testing.assert_array_equal(results[0][0], results[1][0])
    np.testing.assert_array_equal(results[0][1], results[1][1])


@pytest.mark.parametrize("name", scenarios.available())
@pytest.mark.parametrize("variant", [(180, 1.0), (100, 0.25)])
def test_sweep_equals_the_grid_walk_bit_for_bit(name, variant):
    rng = np.random.default_rng(abs(hash((name, variant))) % 2**32)
    world = World(scenarios.load(name).sample(np.random.default_rng(1)))
    laser = SimulatedLMS200(LMS200Config(fov_deg=variant[0], resolution_deg=variant[1]))
    grid_r, grid_i, sweep_r, sweep_i = grid_and_sweep(world, laser, sample_poses(world, rng, 40))
    np.testing.assert_array_equal(sweep_r, grid_r)
    np.testing.assert_array_equal(sweep_i, grid_i)


@given(st.floats(0.3, 29.7), st.floats(-0.9, 0.9), st.floats(-math.pi, math.pi))
def test_sweep_matches_pymunk(x, y, theta):
    world = World(scenarios.load("straight"))
    laser = SimulatedLMS200()
    poses = np.array([[x, y, theta], [x, -y, -theta]])
    _, _, ranges, _ = grid_and_sweep(world, laser, poses)
    everything = pymunk.ShapeFilter()
    for k, (px, py, th) in enumerate(poses):
        for b, a in enumerate(laser.geometry.angles[::9]):
            end = (px + 90.0 * math.cos(a + th), py + 90.0 * math.sin(a + th))
            hit = world.space.segment_query_first((px, py), end, 0.0, everything)
            got = ranges[k * 181 + 9 * b]
            expected = hit.alpha * 90.0 if hit is not None else math.inf
            assert got == expected or abs(got - expected) <= 1e-9


@pytest.mark.parametrize("name", ["cluttered", "university"])
def test_a_scan_is_the_same_alone_and_in_a_batch_of_worlds(name):
    # robots in worlds sharing the static grid, each with its own people: casting all of
    # them at once gives each the bits it gets alone (sweep or grid walk alike)
    scenario = scenarios.load(name)
    worlds = [World(scenario.sample(np.random.default_rng(2)))]
    worlds += [World(scenario.sample(np.random.default_rng(2)), grid=worlds[0].grid)
               for _ in range(3)]
    for k, w in enumerate(worlds):
        w.advance_movers(1.7 * k)  # people elsewhere in each world
    laser = SimulatedLMS200()
    poses = sample_poses(worlds[0], np.random.default_rng(5), 4)[:4]
    b = laser.config.n_beams
    moving = np.concatenate([w.moving_pd for w in worlds])
    counts = np.array([w.moving_pd.shape[0] for w in worlds])
    hi = np.cumsum(counts)
    lo = hi - counts
    ranges, index = np.empty(4 * b), np.empty(4 * b, dtype=np.int64)
    cast_rays(poses[:, 0].copy(), poses[:, 1].copy(), np.cos(poses[:, 2]), np.sin(poses[:, 2]),
              laser.beam_cos, laser.beam_sin, False, laser.cast_range, worlds[0].grid, moving,
              lo, hi, ranges, index, laser.sweep)
    for k, (pose, world) in enumerate(zip(poses, worlds, strict=True)):
        one, one_index = np.empty(b), np.empty(b, dtype=np.int64)
        world.cast_beams(pose[:1].copy(), pose[1:2].copy(), np.cos(pose[2:]), np.sin(pose[2:]),
                         laser.beam_cos, laser.beam_sin, False, laser.cast_range, one,
                         one_index, laser.sweep)
        np.testing.assert_array_equal(ranges[k * b:(k + 1) * b], one)
        np.testing.assert_array_equal(index[k * b:(k + 1) * b], one_index)


def test_uneven_beams_are_not_swept():
    angles = np.array([-1.0, -0.2, 0.0, 1.0])
    assert _uniform_beams(np.cos(angles), np.sin(angles)) == (0.0, 0.0)
    angles = np.linspace(-1.0, 1.0, 5)
    a0, inv_inc = _uniform_beams(np.cos(angles), np.sin(angles))
    assert a0 == pytest.approx(-1.0) and inv_inc == pytest.approx(2.0)


def test_quantizer_equals_the_sensor_formula():
    rng = np.random.default_rng(3)
    n_rows, n_beams = 5, 181
    true = rng.uniform(-0.1, 90.0, n_rows * n_beams)
    true[::11] = math.inf
    true[5] = 0.001  # noise pulls it below zero: clamped
    bias = rng.uniform(-0.04, 0.04, n_beams)
    noise = rng.standard_normal(true.shape)
    noise[5] = -5.0
    bias[5] = 0.0
    draws = rng.random(true.shape)
    draws[5] = 0.5
    invalid = draws < 0.1  # dazzled
    step, range_max, sigma = 0.01, 81.82, 0.005
    laser = SimulatedLMS200(LMS200Config(sigma=sigma, dazzle_probability=0.1))
    shape = (n_rows, n_beams)
    r, obs = laser.readings(true.reshape(shape), np.zeros(shape, np.int64), np.zeros((n_rows, 1)),
                            None, noise.reshape(shape), draws.reshape(shape),
                            np.tile(bias, (n_rows, 1)))
    v = np.floor((true + np.tile(bias, n_rows) + sigma * noise) / step + 0.5) * step
    v = np.where(v < 0.0, 0.0, v)
    expected = np.where(np.isfinite(true) & (v <= range_max), v, math.inf)
    expected = np.where(invalid, math.nan, expected)
    np.testing.assert_array_equal(r.ravel(), expected)
    np.testing.assert_array_equal(obs.ravel(), np.where(np.isfinite(expected), expected, range_max)
                                  .astype(np.float32))
    assert r.ravel()[5] == 0.0 and not invalid[5]


FIXED = """
name = "fixed"
[[corridor]]
path = [[0.0, 0.0], [30.0, 0.0]]
width = 3.0
[[obstacle]]
shape = "box"
center = [12.0, 0.9]
size = [0.4, 0.4]
[start]
pose = [2.0, 0.3, 0.05]
[goal]
position = [28.0, 0.0]
"""


def test_vector_robot_sees_what_the_single_env_sees(tmp_path):
    # no random errors: every robot of the vector env drives the single env's path and
    # reads the exact ranges rounded to 1 cm
    exact = {"laser_config": {"sigma": 0.0, "systematic_error": 0.0},
             "odometry_config": {"slip": 0.0, "wheel_diameter_error": 0.0,
                                 "track_width_error": 0.0}}
    path = tmp_path / "fixed.toml"
    path.write_text(FIXED)
    venv = CorridorVectorEnv(3, scenario=path, **exact)
    env = CorridorEnv(scenario=path, **exact)
    vobs, _ = venv.reset(seed=0)
    obs, _ = env.reset(seed=0)
    for a in np.random.default_rng(4).uniform(0.0, 0.8, (25, 2)):
        vobs, _, _, _, vinfo = venv.step(np.tile(a, (3, 1)))
        obs, _, _, _, info = env.step(a)
        for k in range(3):
            np.testing.assert_array_equal(vinfo["pose"][k], info["pose"].as_array())
            np.testing.assert_array_equal(vobs["scan"][k], obs["scan"])
            exact_k, _ = venv.laser.true_ranges(venv.worlds[k], Pose2D(*vinfo["pose"][k]))
            expected = np.where(np.isfinite(exact_k), np.floor(exact_k / 0.01 + 0.5) * 0.01,
                                venv.laser.config.range_max).astype(np.float32)
            np.testing.assert_array_equal(vobs["scan"][k], expected)


@given(st.floats(-50, 50), st.floats(-50, 50), st.floats(-math.pi, math.pi))
def test_footprint_corners_are_the_pose_transform_of_the_box(x, y, theta):
    from corridor_env.robot import RobotConfig, footprint

    config = RobotConfig(length=0.7, width=0.4)
    pose = Pose2D(x, y, theta)
    half = np.array([[-0.35, -0.2], [0.35, -0.2], [0.35, 0.2], [-0.35, 0.2]])
    corners = np.asarray(footprint(config, pose).exterior.coords)[:4]
    np.testing.assert_array_equal(corners, pose.transform_points(half))


@given(st.integers(0, 2**32 - 1), st.integers(1, 40))
def test_sweep_equals_the_grid_walk_on_random_segment_soups(seed, n_segments):
    # arbitrary segments, some of zero length, some through the sensor or along a beam
    from corridor_env.raycast import SegmentGrid, to_point_direction

    rng = np.random.default_rng(seed)
    segs = rng.uniform(-5.0, 5.0, (n_segments, 4))
    segs[0, 2:] = segs[0, :2]  # a point
    poses = np.column_stack([rng.uniform(-6.0, 6.0, 6), rng.uniform(-6.0, 6.0, 6),
                             rng.uniform(-math.pi, math.pi, 6)])
    poses[1, :2] = segs[-1, :2]  # on an endpoint
    poses[2, :2] = 0.5 * (segs[-1, :2] + segs[-1, 2:])  # on a segment
    poses[3, 2] = math.atan2(segs[-1, 1] - poses[3, 1], segs[-1, 0] - poses[3, 0])  # at an end
    grid = SegmentGrid(segs)
    moving = to_point_direction(rng.uniform(-5.0, 5.0, (4, 4)))
    laser = SimulatedLMS200()
    n, b = len(poses), laser.config.n_beams
    args = (poses[:, 0].copy(), poses[:, 1].copy(), np.cos(poses[:, 2]), np.sin(poses[:, 2]),
            laser.beam_cos, laser.beam_sin)
    lo, hi = all_movers(n, moving)
    a0, inv_inc = _uniform_beams(laser.beam_cos, laser.beam_sin)
    for people_swept in ((0.0, 0.0), (a0, inv_inc)):  # people beam by beam, and swept
        grid_r, grid_i = np.empty(n * b), np.empty(n * b, dtype=np.int64)
        _cast_all(*args, False, 20.0, grid.segments.shape[0], grid.x0, grid.y0, grid.cell,
                  grid.nx, grid.ny, grid.cell_start, grid.cell_items, grid.cell_segments,
                  moving, lo, hi, grid_r, grid_i, *people_swept)
        sweep_r, sweep_i = np.empty(n * b), np.empty(n * b, dtype=np.int64)
        _sweep(*args, a0, inv_inc, 20.0, grid.point_direction, moving, lo, hi, sweep_r,
               sweep_i)
        np.testing.assert_array_equal(sweep_r, grid_r)
        np.testing.assert_array_equal(sweep_i, grid_i)
