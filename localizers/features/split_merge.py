"""Split & merge line extraction, exactly as thesis section 3.1.

Split (3.1.1): a line joins the first and the last point of the ordered points; while a
point between them lies farther than the threshold from it, the farthest point becomes
the new end and the test repeats (step 4); once no point exceeds the threshold the end
becomes the new first point and the search restarts toward the last point (step 5).
Merge (3.1.2): the same split run once more over the vertices the split found.

The one option beyond the thesis is ``break_distance``: the ordered points are first cut
into runs where consecutive points are farther apart than it (a range discontinuity: a
door, an obstacle's edge), and each run is split and merged on its own. With the default
``inf`` the points form one run and the segments are connected, as in the thesis (3.3).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from localizers.features.segment import LineSegment, fitted_segment

__all__ = ["split_vertices", "split_merge_vertices", "split_and_merge"]


# Hand-written kernel: the split's inner loop restarts after every new end point, which is
# O(N^2) Python-level numpy calls per scan; profiling put it at ~1 ms for 181 points in
# numpy, so it runs in numba.
@numba.njit(cache=True)
def _split(x: NDArray[np.float64], y: NDArray[np.float64], threshold: float) -> NDArray[np.intp]:
    n = x.size
    out = np.empty(n, dtype=np.intp)
    out[0] = 0
    count = 1
    first = 0
    while first < n - 1:
        end = n - 1
        while True:
            dx = x[end] - x[first]
            dy = y[end] - y[first]
            norm = math.sqrt(dx * dx + dy * dy)
            worst = -1.0
            worst_k = -1
            for k in range(first + 1, end):
                if norm > 0.0:
                    d = abs(dx * (y[k] - y[first]) - dy * (x[k] - x[first])) / norm
                else:
                    d = math.sqrt((x[k] - x[first]) ** 2 + (y[k] - y[first]) ** 2)
                if d > worst:
                    worst = d
                    worst_k = k
            if worst > threshold:
                end = worst_k
            else:
                break
        out[count] = end
        count += 1
        first = end
    return out[:count]


def split_vertices(points: NDArray[np.float64], threshold: float) -> NDArray[np.intp]:
    """Indices of the polyline-split vertices (thesis 3.1.1) of ordered (N, 2) points;
    always includes the first and the last point. ``threshold`` [m]."""
    p = np.ascontiguousarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points must have shape (N, 2), got {p.shape}")
    if not threshold > 0.0:
        raise ValueError(f"split threshold must be > 0 m, got {threshold!r}")
    if len(p) == 0:
        return np.empty(0, dtype=np.intp)
    if len(p) == 1:
        return np.zeros(1, dtype=np.intp)
    return _split(p[:, 0].copy(), p[:, 1].copy(), float(threshold))


def _runs(points: NDArray[np.float64], break_distance: float) -> list[tuple[int, int]]:
    """[start, stop) index ranges of the runs between range discontinuities."""
    if len(points) == 0:
        return []
    if not math.isfinite(break_distance):
        return [(0, len(points))]
    gaps = np.hypot(*np.diff(points, axis=0).T) > break_distance
    cuts = np.flatnonzero(gaps) + 1
    bounds = np.concatenate(([0], cuts, [len(points)]))
    return [(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def split_merge_vertices(
    points: NDArray[np.float64], threshold: float, break_distance: float = math.inf
) -> list[NDArray[np.intp]]:
    """The split & merge vertices (indices into ``points``) of each run.

    Each run's vertices come from the split (3.1.1) followed by the merge (3.1.2): the
    same split over the split's vertices.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points must have shape (N, 2), got {p.shape}")
    if not break_distance > 0.0:
        raise ValueError(f"break_distance must be > 0 m (inf: no breaks), got {break_distance!r}")
    out = []
    for a, b in _runs(p, break_distance):
        split = split_vertices(p[a:b], threshold) + a
        merged = split[split_vertices(p[split], threshold)]
        out.append(merged)
    return out


def split_and_merge(
    points: NDArray[np.float64],
    threshold: float,
    *,
    beams: NDArray[np.intp] | None = None,
    break_distance: float = math.inf,
    refit: bool = False,
    min_points: int = 2,
) -> tuple[LineSegment, ...]:
    """Line segments of ordered (N, 2) scan points [m] by split & merge (thesis 3.1).

    ``threshold`` [m]: the split distance threshold (thesis: 0.20 m and 0.10 m).
    ``beams``: beam index of each point (default ``0..N-1``), stored in the segments.
    ``break_distance`` [m]: cut at gaps between consecutive points larger than this.
    ``refit``: replace each segment's vertex end points by the total least squares line
    through its points between the two vertices (a vertex at a corner may belong to the
    next wall; with fewer than 3 such points all are used; the thesis keeps the
    vertices). ``min_points``: drop segments that represent fewer points.
    """
    p = np.asarray(points, dtype=np.float64)
    idx = np.arange(len(p)) if beams is None else np.asarray(beams)
    if idx.shape != (len(p),):
        raise ValueError(f"beams must have shape ({len(p)},), got {idx.shape}")
    if min_points < 2:
        raise ValueError(f"min_points must be >= 2, got {min_points!r}")
    segments = []
    for vertices in split_merge_vertices(p, threshold, break_distance):
        for i, j in zip(vertices[:-1], vertices[1:], strict=True):
            if j - i + 1 < min_points:
                continue
            if refit:
                inner = p[i + 1 : j] if j - i - 1 >= 3 else None
                segments.append(fitted_segment(p[i : j + 1], int(idx[i]), int(idx[j]), inner))
            else:
                segments.append(
                    LineSegment(p[i, 0], p[i, 1], p[j, 0], p[j, 1], int(j - i + 1),
                                int(idx[i]), int(idx[j]))
                )
    return tuple(segments)
