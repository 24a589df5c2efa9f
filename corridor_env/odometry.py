"""Wheel encoders and dead reckoning with the error sources of the thesis's section 2.1.

The motors turn the wheels at the commanded nominal surface speed; the encoders count
whole ticks of that rotation (``encoder_ticks`` per wheel revolution). The true ground
speed differs: each wheel's true diameter is off by a relative error drawn once per
episode, the true track width likewise, and every control step each wheel slips by a
random fraction. Dead reckoning integrates the tick counts with the *nominal* wheel
radius and track width, so all of these errors show up as drift. All draws come from
the generator passed in (the env's ``np_random``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from corridor_env.config import OdometryConfig
from corridor_env.geometry import Pose2D

__all__ = ["OdometryConfig", "WheelErrors", "Odometry", "BatchOdometry"]


@dataclass(frozen=True)
class WheelErrors:
    """One episode's true-vs-nominal factors: ``left_scale``/``right_scale`` = true/nominal
    wheel diameter, ``track_scale`` = true/nominal track width."""

    left_scale: float = 1.0
    right_scale: float = 1.0
    track_scale: float = 1.0

    @classmethod
    def draw(cls, config: OdometryConfig, rng: np.random.Generator) -> WheelErrors:
        """Draw the per-episode errors of ``config`` with ``rng``."""
        d = rng.standard_normal(3)
        return cls(
            1.0 + config.wheel_diameter_error * float(d[0]),
            1.0 + config.wheel_diameter_error * float(d[1]),
            1.0 + config.track_width_error * float(d[2]),
        )


class Odometry:
    """Encoder tick counters and the dead-reckoned pose in the odometry frame.

    The odometry frame is the robot's start pose: `pose` starts at (0, 0, 0).
    """

    def __init__(self, config: OdometryConfig, wheel_radius: float, track_width: float) -> None:
        self.config = config
        self.wheel_radius = wheel_radius
        self.track_width = track_width
        self._rad_per_tick = 2.0 * math.pi / config.encoder_ticks
        self._metres_per_tick = self._rad_per_tick * wheel_radius
        self.reset()

    def reset(self) -> None:
        """Zero the wheel angles, the tick counts and the pose."""
        self.wheel_ticks_exact = [0.0, 0.0]  # true wheel rotation, in ticks
        self.ticks = [0, 0]
        self.x = self.y = self.theta = 0.0

    @property
    def pose(self) -> Pose2D:
        """Dead-reckoned pose in the odometry frame."""
        return Pose2D(self.x, self.y, self.theta)

    def slip_factors(self, rng: np.random.Generator) -> tuple[float, float]:
        """This step's ground-speed factors (left, right) in [0, 1] from wheel slip."""
        if self.config.slip == 0.0:
            return 1.0, 1.0
        slip = self.config.slip
        left, right = rng.standard_normal(2).tolist()  # the same draws as two scalar ones
        return max(1.0 - abs(left) * slip, 0.0), max(1.0 - abs(right) * slip, 0.0)

    def advance(self, left_speed: float, right_speed: float, dt: float) -> None:
        """Turn the wheels at nominal surface speeds [m/s] for ``dt`` [s], count the ticks
        and integrate the pose from them (midpoint rule on the arc)."""
        k = dt / (self.wheel_radius * self._rad_per_tick)  # ticks per (m/s)
        self.wheel_ticks_exact[0] += left_speed * k
        self.wheel_ticks_exact[1] += right_speed * k
        tl = math.floor(self.wheel_ticks_exact[0])
        tr = math.floor(self.wheel_ticks_exact[1])
        dl = (tl - self.ticks[0]) * self._metres_per_tick
        dr = (tr - self.ticks[1]) * self._metres_per_tick
        self.ticks[0] = tl
        self.ticks[1] = tr
        ds = 0.5 * (dl + dr)
        dth = (dr - dl) / self.track_width
        mid = self.theta + 0.5 * dth
        self.x += ds * math.cos(mid)
        self.y += ds * math.sin(mid)
        self.theta = math.remainder(self.theta + dth, 2.0 * math.pi)


class BatchOdometry:
    """`Odometry` for ``n`` robots at once (the vector env): the same tick counting and
    midpoint integration on arrays (x, y, theta of shape (n,))."""

    def __init__(self, config: OdometryConfig, wheel_radius: float, track_width: float,
                 n: int) -> None:
        self.config = config
        self.track_width = track_width
        rad_per_tick = 2.0 * math.pi / config.encoder_ticks
        self._ticks_per_metre = 1.0 / (wheel_radius * rad_per_tick)
        self._metres_per_tick = rad_per_tick * wheel_radius
        self.wheel_ticks_exact = np.zeros((n, 2))
        self.ticks = np.zeros((n, 2))
        self.x = np.zeros(n)
        self.y = np.zeros(n)
        self.theta = np.zeros(n)

    def reset(self, which: np.ndarray) -> None:
        """Zero the robots with indices ``which``."""
        for a in (self.wheel_ticks_exact, self.ticks, self.x, self.y, self.theta):
            a[which] = 0.0

    def slip_factors(self, rng: np.random.Generator) -> np.ndarray:
        """This step's (n, 2) ground-speed factors in [0, 1] (see `Odometry.slip_factors`)."""
        n = self.x.shape[0]
        if self.config.slip == 0.0:
            return np.ones((n, 2))
        return np.maximum(1.0 - np.abs(rng.standard_normal((n, 2))) * self.config.slip, 0.0)

    def advance(self, speeds: np.ndarray, dt: float) -> None:
        """Turn the wheels at nominal surface speeds (n, 2) [m/s] for ``dt`` [s]."""
        self.wheel_ticks_exact += speeds * (dt * self._ticks_per_metre)
        ticks = np.floor(self.wheel_ticks_exact)
        d = (ticks - self.ticks) * self._metres_per_tick
        self.ticks = ticks
        ds = 0.5 * (d[:, 0] + d[:, 1])
        dth = (d[:, 1] - d[:, 0]) / self.track_width
        mid = self.theta + 0.5 * dth
        self.x += ds * np.cos(mid)
        self.y += ds * np.sin(mid)
        self.theta = np.remainder(self.theta + dth + math.pi, 2.0 * math.pi) - math.pi
