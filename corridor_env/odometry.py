"""Wheel encoders and dead reckoning with the error sources of the thesis's section 2.1.

The motors turn the wheels at the commanded nominal surface speed; the encoders count
whole ticks of that rotation (``encoder_ticks`` per wheel revolution). The true ground
speed differs: each wheel's true diameter is off by a relative error drawn once per
episode, the true track width likewise, and every control step each wheel slips by a
random fraction. Dead reckoning integrates the tick counts with the *nominal* wheel
radius and track width, so all of these errors show up as drift. `reckon` is one
robot's step of it (the simulation core's `corridor_env.tick` runs it on its packed
state); `Odometry` keeps the counters of ``n`` robots as arrays and steps them with the
same `reckon`. All draws come from the generator passed in (a robot's own).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import NDArray

from corridor_env.config import OdometryConfig
from corridor_env.geometry import Pose2D

__all__ = ["OdometryConfig", "WheelErrors", "Odometry", "reckon", "wrap"]


@dataclass(frozen=True)
class WheelErrors:
    """One episode's true-vs-nominal factors: ``left_scale``/``right_scale`` = true/nominal
    wheel diameter, ``track_scale`` = true/nominal track width."""

    left_scale: float = 1.0
    right_scale: float = 1.0
    track_scale: float = 1.0

    @classmethod
    def draw(cls, config: OdometryConfig, rng: np.random.Generator) -> WheelErrors:
        """Draw the per-episode errors of ``config`` with ``rng`` (three normals)."""
        d0, d1, d2 = rng.standard_normal(3).tolist()
        return cls(1.0 + config.wheel_diameter_error * d0,
                   1.0 + config.wheel_diameter_error * d1,
                   1.0 + config.track_width_error * d2)


class Odometry:
    """Encoder tick counters and dead-reckoned poses of ``n`` robots, each in its own
    odometry frame (the robot's start pose: a reset robot is at (0, 0, 0))."""

    def __init__(self, config: OdometryConfig, wheel_radius: float, track_width: float,
                 n: int = 1) -> None:
        self.config = config
        self.wheel_radius = wheel_radius
        self.track_width = track_width
        rad_per_tick = 2.0 * math.pi / config.encoder_ticks
        self._ticks_per_metre = 1.0 / (wheel_radius * rad_per_tick)
        self._metres_per_tick = rad_per_tick * wheel_radius
        self.wheel_ticks_exact = np.zeros((n, 2))  # true wheel rotation, in ticks
        self.ticks = np.zeros((n, 2))
        self.x = np.zeros(n)
        self.y = np.zeros(n)
        self.theta = np.zeros(n)

    def reset(self, rows: NDArray[np.int64] | slice | int = slice(None)) -> None:
        """Zero the wheel angles, tick counts and poses of the robots ``rows``."""
        for a in (self.wheel_ticks_exact, self.ticks, self.x, self.y, self.theta):
            a[rows] = 0.0

    def pose(self, k: int = 0) -> Pose2D:
        """Dead-reckoned pose of robot ``k`` in its odometry frame."""
        return Pose2D(self.x[k], self.y[k], self.theta[k])

    def advance(self, speeds: NDArray[np.float64], dt: float,
                rows: NDArray[np.int64] | None = None) -> None:
        """Turn the wheels at nominal surface speeds [m/s] for ``dt`` [s], count the whole
        ticks and integrate the poses from them (midpoint rule on the arc). ``rows``: the
        robots that move (default all), ``speeds`` (n, 2) indexed by robot."""
        if rows is None:
            rows = np.arange(self.x.shape[0])
        _dead_reckon(rows, speeds, dt * self._ticks_per_metre, self._metres_per_tick,
                     self.track_width, self.wheel_ticks_exact, self.ticks, self.x, self.y,
                     self.theta)


@njit(cache=True, error_model="numpy")
def _dead_reckon(rows, speeds, ticks_per_speed, metres_per_tick, track, exact, ticks, x, y,
                 theta):
    for j in range(rows.shape[0]):
        r = rows[j]
        (exact[r, 0], exact[r, 1], ticks[r, 0], ticks[r, 1], x[r], y[r], theta[r]) = reckon(
            speeds[r, 0], speeds[r, 1], exact[r, 0], exact[r, 1], ticks[r, 0], ticks[r, 1], x[r],
            y[r], theta[r], ticks_per_speed, metres_per_tick, track)


@njit(cache=True, error_model="numpy", inline="always")
def reckon(left, right, exact_l, exact_r, tick_l, tick_r, x, y, theta, ticks_per_speed,
           metres_per_tick, track):
    """One robot's encoders and dead reckoning over one step at nominal wheel speeds
    ``left``, ``right`` [m/s]: the new (exact wheel angles, whole tick counts [ticks], x, y
    [m], theta [rad])."""
    exact_l += left * ticks_per_speed
    exact_r += right * ticks_per_speed
    t_l = math.floor(exact_l)
    t_r = math.floor(exact_r)
    d0 = (t_l - tick_l) * metres_per_tick
    d1 = (t_r - tick_r) * metres_per_tick
    ds = 0.5 * (d0 + d1)
    dth = (d1 - d0) / track
    mid = theta + 0.5 * dth
    x += ds * math.cos(mid)
    y += ds * math.sin(mid)
    a = theta + dth  # wrapped to (-pi, pi]
    return exact_l, exact_r, t_l, t_r, x, y, (a if -math.pi < a <= math.pi else wrap(a))


@njit(cache=True, error_model="numpy")
def wrap(a: float) -> float:
    """``a`` [rad] shifted by whole turns into (-pi, pi] (numba; for values outside it)."""
    r = a - 2.0 * math.pi * math.floor((a + math.pi) / (2.0 * math.pi))
    return r + 2.0 * math.pi if r <= -math.pi else (r - 2.0 * math.pi if r > math.pi else r)
