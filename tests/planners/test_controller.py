"""The path-tracking controller: wheel speed and acceleration limits, steering behaviour."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from corridor_env.geometry import Pose2D
from planners import Command, Controller

finite = st.floats(-20.0, 20.0)
commands = st.builds(
    Command,
    velocity=st.tuples(finite, finite),
    target=st.one_of(st.none(), st.tuples(finite, finite)),
    reached=st.booleans(),
)
poses = st.builds(Pose2D, finite, finite, st.floats(-4.0, 4.0))


@given(st.lists(st.tuples(poses, commands), min_size=1, max_size=25),
       st.floats(0.1, 2.0), st.floats(0.1, 3.0), st.floats(0.02, 0.5), st.floats(0.2, 1.0))
def test_wheel_speeds_respect_speed_and_acceleration_limits(steps, vmax, amax, dt, track):
    ctrl = Controller(max_wheel_speed=vmax, max_wheel_accel=amax, dt=dt, track_width=track)
    previous = (0.0, 0.0)
    for pose, cmd in steps:
        left, right = ctrl.command(pose, cmd)
        assert abs(left) <= vmax + 1e-12 and abs(right) <= vmax + 1e-12
        assert abs(left - previous[0]) <= amax * dt + 1e-12
        assert abs(right - previous[1]) <= amax * dt + 1e-12
        previous = (left, right)


def test_straight_ahead_drives_both_wheels_equally_up_to_the_speed():
    ctrl = Controller(max_wheel_speed=1.0, max_wheel_accel=1.0, dt=0.1)
    speeds = [ctrl.command(Pose2D(), Command(velocity=(0.5, 0.0))) for _ in range(10)]
    assert speeds[0] == pytest.approx((0.1, 0.1))  # acceleration-limited start
    assert speeds[-1] == pytest.approx((0.5, 0.5))


def test_target_behind_turns_in_place_toward_it():
    ctrl = Controller(max_wheel_accel=100.0)
    left, right = ctrl.command(Pose2D(), Command(velocity=(0.5, 0.0), target=(-1.0, 0.1)))
    assert left == pytest.approx(-right) and right > 0.0  # forward speed 0, turning left (ccw)


def test_saturation_keeps_the_curvature():
    p = dict(max_wheel_speed=0.4, max_wheel_accel=100.0, heading_gain=3.0, track_width=0.5)
    free = Controller(**{**p, "max_wheel_speed": 100.0})
    limited = Controller(**p)
    cmd = Command(velocity=(2.0, 1.0))
    (fl, fr), (ll, lr) = free.command(Pose2D(), cmd), limited.command(Pose2D(), cmd)
    assert max(abs(ll), abs(lr)) == pytest.approx(0.4)
    assert ll / lr == pytest.approx(fl / fr)


def test_reached_and_near_target_slow_down():
    ctrl = Controller(max_wheel_accel=1.0, dt=0.1)
    ctrl.reset((0.5, 0.5))
    assert ctrl.command(Pose2D(), Command(reached=True)) == pytest.approx((0.4, 0.4))
    near = Controller(max_wheel_accel=100.0, position_gain=1.0)
    left, right = near.command(Pose2D(), Command(velocity=(0.5, 0.0), target=(0.2, 0.0)))
    assert (left, right) == pytest.approx((0.2, 0.2))  # position_gain * distance


def test_bad_inputs_raise_naming_the_problem():
    with pytest.raises(ValueError, match="track_width must be > 0"):
        Controller(track_width=0.0)
    with pytest.raises(ValueError, match="has no field.*speed"):
        Controller(speed=1.0)
    ctrl = Controller()
    with pytest.raises(ValueError, match="within"):
        ctrl.reset((2.0, 0.0))
    with pytest.raises(ValueError, match="Command"):
        ctrl.command(Pose2D(), (0.5, 0.0))
    with pytest.raises(ValueError, match="velocity must be finite"):
        Command(velocity=(math.inf, 0.0))
