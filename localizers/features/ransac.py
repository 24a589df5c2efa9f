"""RANSAC line extraction, exactly as thesis section 4.1.

1. Outliers are removed from the scan points, giving the set ``Pn`` (here: invalid beams
   are never points, and a point with fewer than ``outlier_neighbours`` other points
   within ``outlier_radius`` is an outlier).
2. Two different random points of ``Pn`` define a line.
3.-4. The points of ``Pn`` closer to it than ``threshold`` form ``Pc``.
5. The line point density (eq. 4.1) is ``|Pc|`` over the length of the line, taken as the
   extent of ``Pc`` along it.
6. If the density and ``|Pc|`` reach ``min_density`` and ``min_points``, ``Pc`` leaves
   ``Pn`` and the line is a feature; otherwise step 2 repeats. As in the thesis the number
   of tries is fixed (``max_tries``) rather than estimated; when every try fails the
   extraction stops.
7. It repeats until fewer than ``min_remaining`` points are left in ``Pn``.

Every random draw comes from the caller's ``numpy.random.Generator``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from corridor_env.config import require_positive
from localizers.features.neighbours import neighbour_counts
from localizers.features.segment import LineSegment, fitted_segment

__all__ = ["RansacParams", "ransac_lines"]


@dataclass(frozen=True)
class RansacParams:
    """RANSAC settings. ``threshold`` [m]: inlier distance (thesis 0.05 m).
    ``min_points``: inliers a line needs (thesis 20). ``min_density`` [points/m]: the
    density a line needs (eq. 4.1). ``max_tries``: random lines tried per feature.
    ``min_remaining``: stop when fewer points are left (0: use ``min_points``).
    ``outlier_radius`` [m] and ``outlier_neighbours``: step 1's outlier test.
    ``refit``: represent ``Pc`` by its total least squares line instead of the line
    through the two random points."""

    threshold: float = 0.05
    min_points: int = 20
    min_density: float = 2.0
    max_tries: int = 100
    min_remaining: int = 0
    outlier_radius: float = 0.3
    outlier_neighbours: int = 1
    refit: bool = True

    def __post_init__(self) -> None:
        require_positive(self, "threshold", "min_density", "outlier_radius")
        for name in ("min_points", "max_tries", "min_remaining", "outlier_neighbours"):
            value = getattr(self, name)
            if not isinstance(value, int | np.integer) or isinstance(value, bool) or value < 0:
                raise ValueError(f"RansacParams.{name} must be an integer >= 0, got {value!r}")
        if self.min_points < 2:
            raise ValueError(f"RansacParams.min_points must be >= 2, got {self.min_points!r}")
        if self.max_tries < 1:
            raise ValueError(f"RansacParams.max_tries must be >= 1, got {self.max_tries!r}")


# Hand-written kernel: the thesis stops at the first random line that passes, so the tries
# run in order with an early exit; numpy would evaluate every try of the batch (~10x slower
# per feature in profiling).
@numba.njit(cache=True)
def _first_passing_line(
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    pairs: NDArray[np.intp],
    threshold: float,
    min_points: int,
    min_density: float,
) -> int:
    n = x.size
    for t in range(pairs.shape[0]):
        i, j = pairs[t, 0], pairs[t, 1]
        dx, dy = x[j] - x[i], y[j] - y[i]
        norm = math.sqrt(dx * dx + dy * dy)
        if norm == 0.0:
            continue
        ux, uy = dx / norm, dy / norm
        count = 0
        lo, hi = math.inf, -math.inf
        for k in range(n):
            px, py = x[k] - x[i], y[k] - y[i]
            if abs(ux * py - uy * px) < threshold:
                count += 1
                s = ux * px + uy * py
                lo = min(lo, s)
                hi = max(hi, s)
        if count >= min_points and count / max(hi - lo, 1e-12) >= min_density:
            return t
    return -1


def ransac_lines(
    points: NDArray[np.float64],
    rng: np.random.Generator,
    params: RansacParams = RansacParams(),
    *,
    beams: NDArray[np.intp] | None = None,
) -> tuple[LineSegment, ...]:
    """Line segments of (N, 2) scan points [m] by RANSAC (thesis 4.1), drawing from
    ``rng``. ``beams``: the beam index of each point (default ``0..N-1``)."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points must have shape (N, 2), got {p.shape}")
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    idx = np.arange(len(p)) if beams is None else np.asarray(beams)
    if idx.shape != (len(p),):
        raise ValueError(f"beams must have shape ({len(p)},), got {idx.shape}")
    keep = neighbour_counts(p, params.outlier_radius) >= params.outlier_neighbours
    pn, bn = p[keep], idx[keep]
    stop_below = max(params.min_remaining or params.min_points, 2)
    segments = []
    while len(pn) >= stop_below:
        n = len(pn)
        first = rng.integers(0, n, size=params.max_tries)
        second = (first + rng.integers(1, n, size=params.max_tries)) % n  # a different point
        pairs = np.column_stack((first, second))
        x, y = np.ascontiguousarray(pn[:, 0]), np.ascontiguousarray(pn[:, 1])
        t = _first_passing_line(x, y, pairs, params.threshold, params.min_points,
                                params.min_density)
        if t < 0:
            break
        a, b = pn[pairs[t, 0]], pn[pairs[t, 1]]
        u = (b - a) / math.hypot(*(b - a))
        rel = pn - a
        inliers = np.abs(u[0] * rel[:, 1] - u[1] * rel[:, 0]) < params.threshold
        pc, bc = pn[inliers], bn[inliers]
        order = np.argsort(bc, kind="stable")
        pc, bc = pc[order], bc[order]
        if params.refit:
            segments.append(fitted_segment(pc, int(bc[0]), int(bc[-1])))
        else:
            s = rel[inliers][order] @ u
            lo, hi = a + s.min() * u, a + s.max() * u
            if lo[0] * hi[1] - lo[1] * hi[0] < 0.0:
                lo, hi = hi, lo
            segments.append(LineSegment(lo[0], lo[1], hi[0], hi[1], len(pc), int(bc[0]),
                                        int(bc[-1])))
        pn, bn = pn[~inliers], bn[~inliers]
    return tuple(segments)
