"""Encoders and dead reckoning: resolution, unequal wheels, track-width error, slip."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from corridor_env.env import CorridorEnv
from corridor_env.odometry import Odometry, OdometryConfig, WheelErrors
from corridor_env.physics import wheel_speeds

NO_ERRORS = {"slip": 0.0, "wheel_diameter_error": 0.0, "track_width_error": 0.0}


@given(v=st.floats(-1.0, 1.0), steps=st.integers(1, 50), ticks=st.sampled_from([16, 360, 4096]))
def test_encoder_counts_whole_ticks_of_the_wheel_rotation(v, steps, ticks):
    odo = Odometry(OdometryConfig(encoder_ticks=ticks), wheel_radius=0.1, track_width=0.45)
    for _ in range(steps):
        odo.advance(np.array([[v, v]]), 0.1)
    exact = v * 0.1 * steps / 0.1 / (2 * math.pi / ticks)  # wheel rotation in ticks
    left, right = odo.ticks[0]
    assert left == right
    assert exact - 1 - 1e-6 <= left <= exact + 1e-6  # whole ticks, rounded down
    # straight driving: dead-reckoned distance is the tick count times the tick length
    assert odo.x[0] == pytest.approx(left * 2 * math.pi * 0.1 / ticks, abs=1e-9)
    assert odo.y[0] == pytest.approx(0.0, abs=1e-12) and odo.theta[0] == 0.0


def test_turning_in_place_follows_the_nominal_track_width():
    odo = Odometry(OdometryConfig(encoder_ticks=100000), wheel_radius=0.1, track_width=0.5)
    for _ in range(10):
        odo.advance(np.array([[-0.25, 0.25]]), 0.1)
    assert odo.theta[0] == pytest.approx(0.5 / 0.5 * 1.0, abs=1e-4)
    assert math.hypot(odo.x[0], odo.y[0]) < 2 * math.pi * 0.1 / 100000  # under one tick


def test_robots_count_their_own_ticks():
    odo = Odometry(OdometryConfig(encoder_ticks=360), 0.1, 0.45, n=3)
    speeds = np.array([[0.2, 0.2], [0.0, 0.0], [-0.1, 0.3]])
    for _ in range(5):
        odo.advance(speeds, 0.1)
    odo.advance(np.array([[9.0, 9.0], [1.0, 1.0], [9.0, 9.0]]), 0.1, np.array([1]))  # robot 1 alone
    assert odo.ticks[1, 0] == odo.ticks[1, 1] > 0 and odo.ticks[0, 0] == odo.ticks[0, 1]
    assert odo.theta[2] > 0.0 and odo.theta[0] == 0.0
    odo.reset(np.array([2]))
    assert odo.pose(2) == odo.pose(1).relative_to(odo.pose(1)) and odo.x[0] > 0.0


def test_wheel_errors_are_drawn_from_the_generator_with_the_configured_spread():
    cfg = OdometryConfig(wheel_diameter_error=0.01, track_width_error=0.02)
    draws = [WheelErrors.draw(cfg, np.random.default_rng(s)) for s in range(400)]
    left = np.array([d.left_scale for d in draws])
    track = np.array([d.track_scale for d in draws])
    assert left.std() == pytest.approx(0.01, rel=0.15) and track.std() == pytest.approx(0.02, rel=0.15)
    assert WheelErrors.draw(cfg, np.random.default_rng(5)) == WheelErrors.draw(cfg, np.random.default_rng(5))
    assert WheelErrors.draw(OdometryConfig(**NO_ERRORS), np.random.default_rng(0)) == WheelErrors()


def test_slip_only_loses_ground_speed():
    n = 500
    rows = np.arange(n)
    normals = np.random.default_rng(0).standard_normal((n, 2))
    wheels, v, w = np.zeros((n, 2)), np.zeros(n), np.zeros(n)
    wheel_speeds(rows, np.ones((n, 2)), wheels, np.ones((n, 2)), normals, 0, 0.05, 1.0, 10.0,
                 np.ones(n), v, w)
    f = np.column_stack([v - w / 2, v + w / 2])  # the ground speed of each wheel at 1 m/s
    assert np.all((f >= 0) & (f <= 1)) and f.mean() == pytest.approx(1 - 0.05 * math.sqrt(2 / math.pi), abs=0.005)


def drive_straight(**odometry):
    env = CorridorEnv(odometry_config=odometry, robot_config={"max_wheel_accel": 100.0})
    _, info = env.reset(seed=4, options={"start": (2.0, 0.0, 0.0), "goal": (28.0, 0.0)})
    for _ in range(60):
        _, _, term, _, info = env.step([0.8, 0.8])
        assert not term
    return env, info


def test_without_errors_odometry_tracks_the_true_pose():
    _, info = drive_straight(**NO_ERRORS)
    truth = info["pose"].relative_to(info["start_pose"])
    assert truth.is_close(info["odom_pose"], atol=1e-3)


def test_unequal_wheel_diameters_make_the_true_path_curve_while_odometry_stays_straight():
    env, info = drive_straight(slip=0.0, wheel_diameter_error=0.01, track_width_error=0.0)
    e = env.wheel_errors
    assert info["odom_pose"].y == pytest.approx(0.0, abs=1e-9)
    truth = info["pose"].relative_to(info["start_pose"])
    expected_turn = (e.right_scale - e.left_scale) * 0.8 / 0.45 * 6.0  # rad over 6 s
    assert truth.theta == pytest.approx(expected_turn, abs=2e-3)
    assert abs(truth.theta) > 1e-3


def test_slip_makes_odometry_overestimate_the_distance():
    _, info = drive_straight(slip=0.05, wheel_diameter_error=0.0, track_width_error=0.0)
    truth = info["pose"].relative_to(info["start_pose"])
    assert info["odom_pose"].x > truth.x + 0.1


def test_bad_odometry_config_raises():
    with pytest.raises(ValueError, match="encoder_ticks"):
        OdometryConfig(encoder_ticks=0)
    with pytest.raises(ValueError, match="slip"):
        OdometryConfig(slip=-0.1)
