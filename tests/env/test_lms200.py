"""The simulated LMS 200: variants, range modes, quantization, errors and special values."""

import math

import numpy as np
import pytest

from corridor_env import scenarios
from corridor_env.geometry import Pose2D
from corridor_env.laser_source import LaserSource
from corridor_env.lms200_model import REVOLUTION_S, LMS200Config, SimulatedLMS200
from corridor_env.world import World

EXACT = {"sigma": 0.0, "systematic_error": 0.0}


def corridor_world():
    return World(scenarios.load("straight"))


@pytest.mark.parametrize(
    ("fov", "res", "n"), [(180, 1.0, 181), (180, 0.5, 361), (100, 1.0, 101), (100, 0.5, 201),
                          (100, 0.25, 401)])
def test_variants_have_the_beam_layout_of_the_device(fov, res, n):
    laser = SimulatedLMS200(LMS200Config(fov_deg=fov, resolution_deg=res))
    g = laser.geometry
    assert g.n_beams == n
    assert g.angle_min == pytest.approx(-math.radians(fov) / 2)
    assert g.angle_min + (n - 1) * g.angle_increment == pytest.approx(math.radians(fov) / 2)
    assert isinstance(laser, LaserSource)


def test_default_is_181_beams_in_the_80m_cm_mode():
    c = LMS200Config()
    assert c.n_beams == 181 and c.range_mode == "80m"
    assert c.range_step == 0.01 and c.geometry.range_max == pytest.approx(81.82)


@pytest.mark.parametrize("kwargs", [{"fov_deg": 180, "resolution_deg": 0.25}, {"fov_deg": 90},
                                    {"range_mode": "16m"}, {"sigma": -1.0},
                                    {"dazzle_probability": 2.0}, {"mount": (0, 0)}])
def test_invalid_configs_raise(kwargs):
    with pytest.raises(ValueError, match="LMS200Config"):
        LMS200Config(**kwargs)


@pytest.mark.parametrize(("mode", "step"), [("80m", 0.01), ("8m", 0.001)])
def test_readings_are_quantized_to_the_mode_step(mode, step):
    laser = SimulatedLMS200(LMS200Config(range_mode=mode, **EXACT))
    scan = laser.measure(corridor_world(), Pose2D(3.0, 0.123, 0.05), 0.0, np.random.default_rng(0))
    r = scan.ranges[np.isfinite(scan.ranges)]
    np.testing.assert_allclose(r / step, np.round(r / step), atol=1e-6)
    truth, _ = laser.true_ranges(corridor_world(), Pose2D(3.0, 0.123, 0.05))
    ok = np.isfinite(scan.ranges)
    assert np.all(np.abs(scan.ranges[ok] - truth[ok]) <= step / 2 + 1e-12)


def test_beyond_range_in_the_8m_mode_reads_plus_inf():
    laser = SimulatedLMS200(LMS200Config(range_mode="8m", **EXACT))
    scan = laser.measure(corridor_world(), Pose2D(3.0, 0.0, 0.0), 0.0, np.random.default_rng(0))
    assert scan.ranges[90] == math.inf  # the end wall is 26.75 m away
    assert scan.ranges[0] == pytest.approx(1.0, abs=1e-3)  # the right wall
    assert scan.range_max == pytest.approx(8.182)


def test_no_echo_reads_plus_inf_when_nothing_is_hit():
    world = World(scenarios.from_mapping({
        "corridor": [{"path": [[0, 0], [10, 0]], "width": 2}],
        "start": {"pose": [1, 0, 0]}, "goal": {"position": [9, 0]}}))
    laser = SimulatedLMS200(LMS200Config(**EXACT, mount=(0.0, 0.0, 0.0)))
    # outside the corridor, looking away from it: every beam misses
    scan = laser.measure(world, Pose2D(20.0, 0.0, 0.0), 0.0, np.random.default_rng(0))
    assert np.all(scan.ranges == math.inf)


def test_statistical_error_has_the_configured_sigma():
    laser = SimulatedLMS200(LMS200Config(range_mode="8m", sigma=0.005, systematic_error=0.0))
    world = corridor_world()
    rng = np.random.default_rng(1)
    pose = Pose2D(5.0, 0.0, 0.0)
    truth, _ = laser.true_ranges(world, pose)
    near = np.isfinite(truth) & (truth < 7.0)
    errors = np.array([laser.measure(world, pose, 0.0, rng).ranges[near] - truth[near]
                       for _ in range(200)])
    assert np.isfinite(errors).all()
    near = slice(None)
    assert errors[:, near].std() == pytest.approx(0.005, rel=0.1)
    assert abs(errors[:, near].mean()) < 5e-4


def test_systematic_offsets_are_drawn_per_beam_within_the_amplitude():
    laser = SimulatedLMS200(LMS200Config(systematic_error=0.04, sigma=0.0, range_mode="8m"))
    assert np.all(laser.bias == 0.0)
    laser.calibrate(np.random.default_rng(2))
    assert np.all(np.abs(laser.bias) <= 0.04) and laser.bias.std() > 0.01
    world, pose = corridor_world(), Pose2D(5.0, 0.0, 0.0)
    truth, _ = laser.true_ranges(world, pose)
    a = laser.measure(world, pose, 0.0, np.random.default_rng(3)).ranges
    b = laser.measure(world, pose, 0.0, np.random.default_rng(4)).ranges
    np.testing.assert_array_equal(a, b)  # systematic: repeatable from scan to scan
    ok = np.isfinite(a)
    assert np.all(np.abs(a[ok] - truth[ok] - laser.bias[ok]) <= 0.0005 + 1e-12)


def test_dazzle_and_grazing_weak_echoes_read_nan():
    world, pose = corridor_world(), Pose2D(5.0, 0.0, 0.0)
    dazzled = SimulatedLMS200(LMS200Config(**EXACT, dazzle_probability=1.0))
    assert np.all(np.isnan(dazzled.measure(world, pose, 0.0, np.random.default_rng(0)).ranges))
    weak = SimulatedLMS200(LMS200Config(**EXACT, grazing_weak_echo_probability=1.0,
                                        grazing_angle_deg=80.0))
    scan = weak.measure(world, pose, 0.0, np.random.default_rng(0))
    beam = np.degrees(scan.angles)
    # the side walls are hit at grazing incidence by beams within 10 deg of the corridor axis
    grazing = (np.abs(beam) < 9.5) & (np.abs(beam) > 3.0)
    assert np.all(np.isnan(scan.ranges[grazing]))
    assert not np.any(np.isnan(scan.ranges[np.abs(beam) > 11]))


def test_mixed_pixels_lie_between_the_near_and_far_surface():
    world = World(scenarios.load("cluttered").sample(None))
    pose = Pose2D(3.0, 0.0, 0.0)
    plain = SimulatedLMS200(LMS200Config(**EXACT, range_mode="8m"))
    mixed = SimulatedLMS200(LMS200Config(**EXACT, range_mode="8m", mixed_pixel_probability=1.0,
                                         mixed_pixel_edge=0.3))
    a = plain.measure(world, pose, 0.0, np.random.default_rng(0)).ranges
    b = mixed.measure(world, pose, 0.0, np.random.default_rng(0)).ranges
    both = np.isfinite(a) & np.isfinite(b)
    diff = np.zeros_like(a)
    diff[both] = a[both] - b[both]
    changed = np.flatnonzero(np.abs(diff) > 0.002)
    assert changed.size > 0
    for i in changed:
        neighbours = [a[j] for j in (i - 1, i + 1) if 0 <= j < a.size and np.isfinite(a[j])]
        lo, hi = min(neighbours + [a[i]]), max(neighbours + [a[i]])
        assert lo - 0.001 <= b[i] <= hi + 0.001


def test_motion_distortion_casts_each_beam_from_its_firing_pose():
    cfg = LMS200Config(**EXACT, range_mode="8m", motion_distortion=True, mount=(0.0, 0.0, 0.0))
    laser = SimulatedLMS200(cfg)
    times = cfg.beam_times()
    assert times[0] == 0.0 and times[-1] == pytest.approx(180 / 360 * REVOLUTION_S)

    class Turning(World):
        def robot_velocity(self):
            return 0.0, 0.0, 2.0  # rad/s

    world = Turning(scenarios.load("straight"))
    pose = Pose2D(5.0, 0.0, 0.0)
    moving = laser.measure(world, pose, 0.0, np.random.default_rng(0)).ranges
    # beam i fires when the robot has turned 2 rad/s * t_i: cast that by hand
    heading = 2.0 * times
    expected = np.array([world.cast_pose(Pose2D(5.0, 0.0, h), [a], 9.0)[0]
                         for h, a in zip(heading, laser.geometry.angles, strict=True)])
    expected[expected > cfg.range_max] = np.inf
    ok = np.isfinite(expected)
    np.testing.assert_allclose(moving[ok], expected[ok], atol=0.0005 + 1e-12)
    assert not np.allclose(moving[ok], SimulatedLMS200(LMS200Config(**EXACT, range_mode="8m",
        mount=(0.0, 0.0, 0.0))).measure(world, pose, 0.0, np.random.default_rng(0)).ranges[ok])


def test_interlaced_variant_fires_later_revolutions():
    t = LMS200Config(fov_deg=100, resolution_deg=0.25).beam_times()
    assert t[1] == pytest.approx(REVOLUTION_S) and t[3] == pytest.approx(3 * REVOLUTION_S)
    assert t[4] == pytest.approx(REVOLUTION_S / 360)


def test_mount_pose_moves_the_scan_origin():
    world, rng = corridor_world(), np.random.default_rng(0)
    laser = SimulatedLMS200(LMS200Config(**EXACT, range_mode="8m", mount=(0.0, 0.5, 0.0)))
    scan = laser.measure(world, Pose2D(5.0, 0.0, 0.0), 0.0, rng)
    assert scan.ranges[0] == pytest.approx(1.5, abs=1e-3)  # right wall from y = 0.5
    assert scan.ranges[180] == pytest.approx(0.5, abs=1e-3)
