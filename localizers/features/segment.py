"""The line segment feature shared by the split & merge and RANSAC localizers.

A `LineSegment` is directed: it runs from ``(x0, y0)`` to ``(x1, y1)`` in the order the scanner
sweeps its beams (counter-clockwise, REP-103 frame, x forward, y left). The
direction is a property of the wall and the side it is seen from, not of the robot's
pose, so the same wall gives segments of the same direction in consecutive scans and the
difference of their directions is the robot's rotation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from corridor_env.geometry import Pose2D, Scan

__all__ = ["LineSegment", "fit_line", "fitted_segment", "scan_points", "segments_array"]


@dataclass(frozen=True, slots=True)
class LineSegment:
    """A directed segment from ``(x0, y0)`` to ``(x1, y1)`` [m] in the scan frame.

    ``n_points`` is the number of scan points it represents; ``first`` and ``last`` are
    the beam indices of its first and last point (in beam order).
    """

    x0: float
    y0: float
    x1: float
    y1: float
    n_points: int = 0
    first: int = -1
    last: int = -1

    @property
    def length(self) -> float:
        """Length [m]."""
        return math.hypot(self.x1 - self.x0, self.y1 - self.y0)

    @property
    def angle(self) -> float:
        """Direction from start to end [rad], in (-pi, pi]."""
        return math.atan2(self.y1 - self.y0, self.x1 - self.x0)

    @property
    def normal_offset(self) -> float:
        """Signed distance [m] of the sensor origin's foot on the line, along the left
        normal ``(-sin a, cos a)``: the ``rho`` of the line's normal form."""
        a = self.angle
        return -math.sin(a) * self.x0 + math.cos(a) * self.y0

    def distances(self, points: ArrayLike) -> NDArray[np.float64]:
        """Perpendicular distances [m] of (N, 2) points to the segment's infinite line."""
        p = np.asarray(points, dtype=np.float64)
        dx, dy = self.x1 - self.x0, self.y1 - self.y0
        norm = math.hypot(dx, dy)
        if norm == 0.0:
            return np.hypot(p[:, 0] - self.x0, p[:, 1] - self.y0)
        return np.abs(dx * (p[:, 1] - self.y0) - dy * (p[:, 0] - self.x0)) / norm

    def transformed(self, pose: Pose2D) -> LineSegment:
        """The segment mapped from ``pose``'s frame into the parent frame."""
        (a, b) = pose.transform_points([[self.x0, self.y0], [self.x1, self.y1]])
        return LineSegment(a[0], a[1], b[0], b[1], self.n_points, self.first, self.last)


def fit_line(points: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Total least squares line through (N, 2) points: (centroid, unit direction)."""
    centre = points.mean(axis=0)
    d = points - centre
    sxx, syy, sxy = float(d[:, 0] @ d[:, 0]), float(d[:, 1] @ d[:, 1]), float(d[:, 0] @ d[:, 1])
    phi = 0.5 * math.atan2(2.0 * sxy, sxx - syy)
    return centre, np.array([math.cos(phi), math.sin(phi)])


def fitted_segment(points: NDArray[np.float64], first: int, last: int,
                   fit: NDArray[np.float64] | None = None) -> LineSegment:
    """The segment that best fits ``points`` (in beam order): the total least squares line
    through ``fit`` (default: all of ``points``), cut at the projections of the extreme
    points and directed in beam order (from the first point's end to the last's)."""
    centre, u = fit_line(points if fit is None else fit)
    if (points[-1] - points[0]) @ u < 0.0:
        u = -u
    s = (points - centre) @ u
    a, b = centre + s.min() * u, centre + s.max() * u
    return LineSegment(a[0], a[1], b[0], b[1], len(points), first, last)


def segments_array(segments: tuple[LineSegment, ...] | list[LineSegment]) -> NDArray[np.float64]:
    """(N, 4) array of ``x0, y0, x1, y1`` rows."""
    if not segments:
        return np.empty((0, 4))
    return np.array([[s.x0, s.y0, s.x1, s.y1] for s in segments], dtype=np.float64)


def scan_points(scan: Scan) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """The valid end points (N, 2) [m] of ``scan`` in beam order, and their beam indices."""
    beams = np.flatnonzero(scan.valid)
    a = scan.angle_min + scan.angle_increment * beams
    r = scan.ranges[beams]
    return np.column_stack((r * np.cos(a), r * np.sin(a))), beams
