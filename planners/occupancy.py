"""A log-odds occupancy grid built from laser scans, optionally seeded with a known map.

Each valid return within ``max_range`` marks its end cell occupied and the cells its beam
crossed free; a beam with no return (or a farther one) clears the cells along it up to
``max_range`` (clipped to the grid). Far returns are left out because a small heading
error of the pose moves them most.
So obstacles that move away are forgotten after a few scans. Cells of a known map
(wall segments) stay occupied. Unseen cells count as free (optimistic planning).
The ray traversal is a numba kernel: it runs once per scan over every beam.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from corridor_env.geometry import Pose2D, Scan

__all__ = ["OccupancyGrid", "as_segments"]

_HIT, _MISS, _LOW, _HIGH = 0.9, -0.4, -2.0, 3.5  # log-odds update and clamp


@njit(cache=True)
def _insert_rays(logodds, origin_x, origin_y, resolution, x, y, theta, ranges, cos_a, sin_a,
                 range_min, range_max, max_range):
    ny, nx = logodds.shape
    c, s = math.cos(theta), math.sin(theta)
    step = 0.5 * resolution
    for i in range(ranges.shape[0]):
        r = ranges[i]
        valid = r >= range_min and r <= range_max
        if not valid and not r > range_max:  # nan and too-close readings say nothing
            continue
        hit = valid and r <= max_range
        length = r if hit else min(range_max, max_range)
        dx, dy = c * cos_a[i] - s * sin_a[i], s * cos_a[i] + c * sin_a[i]
        end_col = int(math.floor((x + length * dx - origin_x) / resolution))
        end_row = int(math.floor((y + length * dy - origin_y) / resolution))
        last = -1
        for k in range(int(length / step)):
            col = int(math.floor((x + k * step * dx - origin_x) / resolution))
            row = int(math.floor((y + k * step * dy - origin_y) / resolution))
            if col < 0 or row < 0 or col >= nx or row >= ny:
                break
            if (col == end_col and row == end_row) or row * nx + col == last:
                continue
            last = row * nx + col
            logodds[row, col] = max(_LOW, logodds[row, col] + _MISS)
        if hit and 0 <= end_col < nx and 0 <= end_row < ny:
            logodds[end_row, end_col] = min(_HIGH, logodds[end_row, end_col] + _HIT)


def as_segments(walls: ArrayLike, name: str = "walls") -> NDArray[np.float64]:
    """Wall segments as a finite (N, 2, 2) array ``[[x0, y0], [x1, y1]]`` [m]."""
    seg = np.asarray(walls, dtype=np.float64)
    if seg.size == 0:
        return np.zeros((0, 2, 2))
    if seg.ndim != 3 or seg.shape[1:] != (2, 2):
        raise ValueError(f"{name} must be segments of shape (N, 2, 2), got {seg.shape}")
    if not np.all(np.isfinite(seg)):
        raise ValueError(f"{name} must be finite")
    return seg


class OccupancyGrid:
    """A square-cell grid over ``extent = (xmin, ymin, xmax, ymax)`` [m] with cells of
    ``resolution`` [m]; row index follows y, column index follows x."""

    def __init__(self, extent: tuple[float, float, float, float], resolution: float) -> None:
        xmin, ymin, xmax, ymax = (float(v) for v in extent)
        if not (resolution > 0 and xmax > xmin and ymax > ymin):
            raise ValueError(f"an occupancy grid needs xmax > xmin, ymax > ymin and a positive "
                             f"resolution, got extent {extent}, resolution {resolution}")
        self.origin = (xmin, ymin)
        self.resolution = float(resolution)
        shape = (math.ceil((ymax - ymin) / resolution), math.ceil((xmax - xmin) / resolution))
        self.logodds = np.zeros(shape)
        self.static = np.zeros(shape, dtype=bool)

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns)."""
        return self.logodds.shape

    def cell(self, x: float, y: float) -> tuple[int, int] | None:
        """The (row, column) holding world point (x, y), or None outside the grid."""
        col = math.floor((x - self.origin[0]) / self.resolution)
        row = math.floor((y - self.origin[1]) / self.resolution)
        if 0 <= row < self.shape[0] and 0 <= col < self.shape[1]:
            return row, col
        return None

    def center(self, row: int, col: int) -> tuple[float, float]:
        """World coordinates [m] of a cell's centre."""
        return (self.origin[0] + (col + 0.5) * self.resolution,
                self.origin[1] + (row + 0.5) * self.resolution)

    def add_walls(self, segments: NDArray[np.float64]) -> None:
        """Mark the cells under wall segments (N, 2, 2) [m] as permanently occupied."""
        for (x0, y0), (x1, y1) in segments:
            n = max(2, math.ceil(2.0 * math.hypot(x1 - x0, y1 - y0) / self.resolution) + 1)
            t = np.linspace(0.0, 1.0, n)
            cols = np.floor((x0 + t * (x1 - x0) - self.origin[0]) / self.resolution).astype(int)
            rows = np.floor((y0 + t * (y1 - y0) - self.origin[1]) / self.resolution).astype(int)
            inside = (rows >= 0) & (rows < self.shape[0]) & (cols >= 0) & (cols < self.shape[1])
            self.static[rows[inside], cols[inside]] = True

    def insert_scan(self, scan: Scan, sensor: Pose2D, cos_a: NDArray, sin_a: NDArray,
                    max_range: float = math.inf) -> None:
        """Update the grid with ``scan`` taken from world pose ``sensor``; ``cos_a``/``sin_a``
        are the cosines/sines of the scan's beam angles; returns beyond ``max_range`` [m]
        only clear."""
        _insert_rays(self.logodds, self.origin[0], self.origin[1], self.resolution,
                     sensor.x, sensor.y, sensor.theta, scan.ranges, cos_a, sin_a,
                     scan.range_min, scan.range_max, float(max_range))

    def forget_scans(self) -> None:
        """Drop everything learnt from scans (the known walls stay)."""
        self.logodds[:] = 0.0

    def occupied(self) -> NDArray[np.bool_]:
        """Cells believed occupied (seen as hits more than as misses, or a known wall)."""
        return self.static | (self.logodds > 0.0)
