"""Path-tracking control: a planner's `Command` to left/right wheel speeds (the thesis's
"control" stage).

A unicycle feedback controller on the position and heading error: the heading error
``alpha`` is the angle from the robot's heading to the command's target point (or to its
velocity when it has no target); the forward speed is the commanded speed, reduced to
``position_gain`` times the distance to the target and by ``cos(alpha)`` (zero when the
target is behind, so the robot turns in place), and the turn rate is
``heading_gain * alpha``. The pair is turned into differential-drive wheel speeds
``v -/+ omega * track_width / 2``, scaled down together to the wheel speed limit (which
keeps the curvature) and then limited to the wheel acceleration limit per step.

A command that carries its own ``wheels`` (a planner that chose the wheel speeds, such
as the dynamic window) skips the tracking: the same two limits apply to those speeds, so
the robot's limits live here and in the platform's `Body` they come from, nowhere else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from corridor_env.config import build, require_positive
from corridor_env.geometry import Pose2D, wrap_angle
from planners.base import Command

__all__ = ["Controller", "ControllerParams"]


@dataclass(frozen=True)
class ControllerParams:
    """Controller gains and the robot's limits (SI units).

    ``track_width`` [m]: distance between the wheels. ``max_wheel_speed`` [m/s] and
    ``max_wheel_accel`` [m/s^2]: the wheels' limits. ``dt`` [s]: the control period.
    ``heading_gain`` [1/s]: turn rate per radian of heading error. ``position_gain``
    [1/s]: forward speed per metre of distance to the target.
    """

    track_width: float = 0.5
    max_wheel_speed: float = 1.0
    max_wheel_accel: float = 1.0
    dt: float = 0.1
    heading_gain: float = 2.5
    position_gain: float = 1.0

    def __post_init__(self) -> None:
        require_positive(self, "track_width", "max_wheel_speed", "max_wheel_accel", "dt",
                         "heading_gain", "position_gain")


class Controller:
    """Feedback tracking of planner commands within the robot's speed and acceleration
    limits; keeps the last wheel speeds to apply the acceleration limit."""

    def __init__(self, params: ControllerParams | None = None, **overrides: float) -> None:
        self.params = build(ControllerParams, params, **overrides)
        self._wheels = (0.0, 0.0)

    @property
    def wheels(self) -> tuple[float, float]:
        """The last commanded (left, right) wheel speeds [m/s]."""
        return self._wheels

    def reset(self, wheels: tuple[float, float] = (0.0, 0.0)) -> None:
        """Start from the given (left, right) wheel speeds [m/s] (standing still by default)."""
        left, right = (float(w) for w in wheels)
        vmax = self.params.max_wheel_speed
        if not (math.isfinite(left) and math.isfinite(right)) or max(abs(left), abs(right)) > vmax:
            raise ValueError(f"reset wheels must be finite and within +-{vmax} m/s, got {wheels!r}")
        self._wheels = (left, right)

    def unicycle(self, pose: Pose2D, cmd: Command) -> tuple[float, float]:
        """The desired forward speed [m/s] and turn rate [rad/s] before the wheel limits."""
        p = self.params
        if cmd.reached:
            return 0.0, 0.0
        speed = cmd.speed
        if cmd.target is not None:
            ex, ey = cmd.target[0] - pose.x, cmd.target[1] - pose.y
            speed = min(speed, p.position_gain * math.hypot(ex, ey))
        else:
            ex, ey = cmd.velocity
        if ex == 0.0 and ey == 0.0:
            return 0.0, 0.0
        alpha = wrap_angle(math.atan2(ey, ex) - pose.theta)
        return speed * max(0.0, math.cos(alpha)), p.heading_gain * alpha

    def command(self, pose: Pose2D, cmd: Command) -> tuple[float, float]:
        """Left and right wheel speeds [m/s] that track ``cmd`` from ``pose``."""
        if not isinstance(pose, Pose2D):
            raise ValueError(f"command needs a Pose2D pose, got {type(pose).__name__}")
        if not isinstance(cmd, Command):
            raise ValueError(f"command needs a planners.Command, got {type(cmd).__name__}")
        p = self.params
        if cmd.wheels is not None and not cmd.reached:
            left, right = cmd.wheels
        else:
            v, omega = self.unicycle(pose, cmd)
            left, right = v - 0.5 * omega * p.track_width, v + 0.5 * omega * p.track_width
        excess = max(abs(left), abs(right)) / p.max_wheel_speed
        if excess > 1.0:
            left, right = left / excess, right / excess
        step = p.max_wheel_accel * p.dt
        prev_left, prev_right = self._wheels
        left = min(max(left, prev_left - step), prev_left + step)
        right = min(max(right, prev_right - step), prev_right + step)
        self._wheels = (left, right)
        return left, right
