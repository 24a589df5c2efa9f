"""Laser returns as world-frame obstacle points, with the beam trigonometry cached."""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from corridor_env.geometry import Pose2D, Scan

__all__ = ["ScanProjector", "world_points"]


@njit(cache=True)
def world_points(ranges, cos_a, sin_a, range_min, range_max, x, y, theta):
    """End points (M, 2) [m] of the valid beams (finite, within [range_min, range_max]),
    seen from a scanner at world pose ``(x, y, theta)``; REP-117 invalid readings drop out."""
    c, s = math.cos(theta), math.sin(theta)
    out = np.empty((ranges.shape[0], 2))
    m = 0
    for i in range(ranges.shape[0]):
        r = ranges[i]
        if r >= range_min and r <= range_max:  # False for nan and +-inf beyond the limits
            px, py = r * cos_a[i], r * sin_a[i]
            out[m, 0] = x + c * px - s * py
            out[m, 1] = y + s * px + c * py
            m += 1
    return out[:m]


class ScanProjector:
    """Projects scans into the world, reusing the cosines/sines while the beam layout holds."""

    def __init__(self) -> None:
        self._layout: tuple[int, float, float] | None = None
        self._cos = np.empty(0)
        self._sin = np.empty(0)

    def trig(self, scan: Scan) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Cosines and sines of the scan's beam angles (recomputed when the layout changes)."""
        layout = (scan.n_beams, scan.angle_min, scan.angle_increment)
        if layout != self._layout:
            angles = scan.angles
            self._cos, self._sin, self._layout = np.cos(angles), np.sin(angles), layout
        return self._cos, self._sin

    def __call__(self, scan: Scan, sensor: Pose2D) -> NDArray[np.float64]:
        """World points (M, 2) [m] of the scan's valid returns from scanner pose ``sensor``."""
        cos_a, sin_a = self.trig(scan)
        return world_points(scan.ranges, cos_a, sin_a, scan.range_min, scan.range_max,
                            sensor.x, sensor.y, sensor.theta)
