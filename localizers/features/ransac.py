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
   of tries per line is fixed (``max_tries``) rather than estimated. ``pick="first"`` is the
   thesis's step 6: the first try that passes is the feature, represented by the line
   through its two random points; ``pick="best"`` makes all the tries and keeps the passing
   line with the largest ``Pc``, as in Fischler and Bolles's RANSAC. When no try passes the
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

from corridor_env.config import require_in, require_positive
from localizers.features.neighbours import neighbour_counts
from localizers.features.segment import LineSegment, fit_line, fitted_segment

__all__ = ["RansacParams", "ransac_lines"]


@dataclass(frozen=True)
class RansacParams:
    """RANSAC settings. ``threshold`` [m]: inlier distance (thesis 0.05 m).
    ``min_points``: inliers a line needs (thesis 20). ``min_density`` [points/m]: the
    density a line needs (eq. 4.1). ``max_tries``: random lines tried per feature.
    ``min_remaining``: stop when fewer points are left (0: use ``min_points``).
    ``outlier_radius`` [m] and ``outlier_neighbours``: step 1's outlier test.
    ``max_gap`` [m]: ``Pc`` is cut where consecutive points along the line are farther apart
    and its most populated stretch is the feature, so collinear walls on both sides of an
    opening are two features (inf: the thesis's single line).
    ``refit``: take ``Pc`` again as the points near its total least squares line and
    represent it by that line, instead of by the line through the two random points.
    ``pick``: ``"first"`` passing try (the thesis) or the ``"best"`` of all tries."""

    threshold: float = 0.05
    min_points: int = 20
    min_density: float = 2.0
    max_tries: int = 100
    min_remaining: int = 0
    outlier_radius: float = 0.3
    outlier_neighbours: int = 1
    max_gap: float = 1.0
    refit: bool = True
    pick: str = "best"

    def __post_init__(self) -> None:
        require_in(self, "pick", ("first", "best"))
        require_positive(self, "threshold", "min_density", "outlier_radius")
        if not self.max_gap > 0.0:
            raise ValueError(
                f"RansacParams.max_gap must be > 0 (inf: no cut), got {self.max_gap!r}")
        for name in ("min_points", "max_tries", "min_remaining", "outlier_neighbours"):
            value = getattr(self, name)
            if not isinstance(value, int | np.integer) or isinstance(value, bool) or value < 0:
                raise ValueError(f"RansacParams.{name} must be an integer >= 0, got {value!r}")
        if self.min_points < 2:
            raise ValueError(f"RansacParams.min_points must be >= 2, got {self.min_points!r}")
        if self.max_tries < 1:
            raise ValueError(f"RansacParams.max_tries must be >= 1, got {self.max_tries!r}")


# Hand-written kernel: every try counts its inliers and extent over all points; in numpy
# that is a (tries, points) temporary per feature, about 10x slower in profiling.
@numba.njit(cache=True)
def _best_line(
    x: NDArray[np.float64],
    y: NDArray[np.float64],
    pairs: NDArray[np.intp],
    threshold: float,
    min_points: int,
    min_density: float,
    first: bool,
) -> int:
    n = x.size
    best, best_count = -1, 0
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
        if (count >= min_points and count / max(hi - lo, 1e-12) >= min_density
                and count > best_count):
            best, best_count = t, count
            if first:
                return best
    return best


def _largest_run(points: NDArray[np.float64], inliers: NDArray[np.bool_], max_gap: float
                 ) -> NDArray[np.bool_]:
    """The inliers of the longest-populated stretch of the line without a gap > max_gap."""
    idx = np.flatnonzero(inliers)
    centre, u = fit_line(points[idx])
    s = (points[idx] - centre) @ u
    order = np.argsort(s, kind="stable")
    cuts = np.flatnonzero(np.diff(s[order]) > max_gap) + 1
    runs = np.split(order, cuts)
    best = max(runs, key=len)
    out = np.zeros_like(inliers)
    out[idx[best]] = True
    return out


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
    rejected = 0
    while len(pn) >= stop_below:
        n = len(pn)
        first = rng.integers(0, n, size=params.max_tries)
        second = (first + rng.integers(1, n, size=params.max_tries)) % n  # a different point
        pairs = np.column_stack((first, second))
        x, y = np.ascontiguousarray(pn[:, 0]), np.ascontiguousarray(pn[:, 1])
        t = _best_line(x, y, pairs, params.threshold, params.min_points, params.min_density,
                       params.pick == "first")
        if t < 0:
            break
        a, b = pn[pairs[t, 0]], pn[pairs[t, 1]]
        u = (b - a) / math.hypot(*(b - a))
        rel = pn - a
        inliers = np.abs(u[0] * rel[:, 1] - u[1] * rel[:, 0]) < params.threshold
        if params.refit:  # Pc taken again around its own least squares line
            centre, v = fit_line(pn[inliers])
            rel_fit = pn - centre
            again = np.abs(v[0] * rel_fit[:, 1] - v[1] * rel_fit[:, 0]) < params.threshold
            if again.sum() >= params.min_points:
                inliers = again
        if math.isfinite(params.max_gap):
            inliers = _largest_run(pn, inliers, params.max_gap)
            if inliers.sum() < params.min_points:
                rejected += 1
                if rejected > params.max_tries:
                    break
                continue
        pc, bc = pn[inliers], bn[inliers]
        order = np.argsort(bc, kind="stable")
        pc, bc = pc[order], bc[order]
        if params.refit:
            # the line through the points nearest it: a corner's points of the next wall
            # lie within the threshold near the ends and would tilt a short line
            centre, v = fit_line(pc)
            rel_fit = pc - centre
            core = np.abs(v[0] * rel_fit[:, 1] - v[1] * rel_fit[:, 0]) < 0.5 * params.threshold
            fit = pc[core] if core.sum() >= 2 else None
            segments.append(fitted_segment(pc, int(bc[0]), int(bc[-1]), fit))
        else:
            if (pc[-1] - pc[0]) @ u < 0.0:  # directed in beam order
                u = -u
            s = (pc - a) @ u
            lo, hi = a + s.min() * u, a + s.max() * u
            segments.append(LineSegment(lo[0], lo[1], hi[0], hi[1], len(pc), int(bc[0]),
                                        int(bc[-1])))
        pn, bn = pn[~inliers], bn[~inliers]
    return tuple(segments)
