"""Wheel odometry from the drives' encoder counts (position actual, 0x6064)."""

from __future__ import annotations

import math

from corridor_env.geometry import Pose2D
from hardware.drives.config import DrivesConfig

__all__ = ["WheelOdometry", "count_delta"]


def count_delta(now: int, before: int) -> int:
    """``now - before`` for signed 32-bit counters, across a wrap."""
    return ((now - before + 2**31) % 2**32) - 2**31


class WheelOdometry:
    """Dead reckoning of a differential drive from its two encoders: the pose [m, m,
    rad] in the odometry frame (the pose at the first sample is the origin)."""

    def __init__(self, config: DrivesConfig) -> None:
        self._per_count = config.wheel.metres_per_count
        self._signs = (-1.0 if config.left.invert else 1.0, -1.0 if config.right.invert else 1.0)
        self._track = config.track_width
        self._counts: tuple[int, int] | None = None
        self.pose = Pose2D()

    def update(self, left_counts: int, right_counts: int) -> Pose2D:
        """Advance by the counts since the previous sample; returns the new pose."""
        if self._counts is None:
            self._counts = (left_counts, right_counts)
            return self.pose
        dl = count_delta(left_counts, self._counts[0]) * self._per_count * self._signs[0]
        dr = count_delta(right_counts, self._counts[1]) * self._per_count * self._signs[1]
        self._counts = (left_counts, right_counts)
        ds, dtheta = 0.5 * (dl + dr), (dr - dl) / self._track
        mid = self.pose.theta + 0.5 * dtheta
        self.pose = Pose2D(self.pose.x + ds * math.cos(mid), self.pose.y + ds * math.sin(mid),
                           self.pose.theta + dtheta)
        return self.pose
