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

from localizers.features.segment import LineSegment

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


# Hand-written kernel: a total least squares fit per segment, ~7 segments per scan, was
# ~50 us of numpy calls each; in one compiled loop the whole scan's fits cost a few us.
@numba.njit(cache=True)
def _fitted_ends(x: NDArray[np.float64], y: NDArray[np.float64], vertices: NDArray[np.intp],
                 min_points: int) -> NDArray[np.float64]:
    """Per consecutive vertex pair ``(i, j)`` with at least ``min_points`` points: the
    ``fitted_segment`` of points ``i..j`` fitted to the points strictly between them
    (all of ``i..j`` with fewer than 3), as rows ``(x0, y0, x1, y1, i, j)``."""
    out = np.empty((max(vertices.size - 1, 0), 6))
    count = 0
    for v in range(vertices.size - 1):
        i, j = vertices[v], vertices[v + 1]
        if j - i + 1 < min_points:
            continue
        lo, hi = (i + 1, j) if j - i - 1 >= 3 else (i, j + 1)
        n = hi - lo
        cx, cy = 0.0, 0.0
        for k in range(lo, hi):
            cx += x[k]
            cy += y[k]
        cx /= n
        cy /= n
        sxx, syy, sxy = 0.0, 0.0, 0.0
        for k in range(lo, hi):
            dx, dy = x[k] - cx, y[k] - cy
            sxx += dx * dx
            syy += dy * dy
            sxy += dx * dy
        phi = 0.5 * math.atan2(2.0 * sxy, sxx - syy)
        ux, uy = math.cos(phi), math.sin(phi)
        if (x[j] - x[i]) * ux + (y[j] - y[i]) * uy < 0.0:
            ux, uy = -ux, -uy
        s_min, s_max = math.inf, -math.inf
        for k in range(i, j + 1):
            s = (x[k] - cx) * ux + (y[k] - cy) * uy
            s_min = min(s_min, s)
            s_max = max(s_max, s)
        out[count, 0] = cx + s_min * ux
        out[count, 1] = cy + s_min * uy
        out[count, 2] = cx + s_max * ux
        out[count, 3] = cy + s_max * uy
        out[count, 4] = i
        out[count, 5] = j
        count += 1
    return out[:count]


@numba.njit(cache=True)
def _segment_rows(x: NDArray[np.float64], y: NDArray[np.float64], threshold: float,
                  break_distance: float, min_points: int, refit: bool) -> NDArray[np.float64]:
    """`split_and_merge` in one compiled pass (a scan has ~16 runs; a numpy and numba call
    per run cost ~15 us each): rows ``(x0, y0, x1, y1, i, j)`` of the segments."""
    n = x.size
    rows = np.empty((max(n - 1, 0), 6))
    count = 0
    start = 0
    for stop in range(1, n + 1):
        if stop < n and math.hypot(x[stop] - x[stop - 1], y[stop] - y[stop - 1]) <= break_distance:
            continue
        if stop - start >= 2:
            xs, ys = x[start:stop].copy(), y[start:stop].copy()
            split = _split(xs, ys, threshold)
            vertices = split[_split(xs[split], ys[split], threshold)] + start
            if refit:
                found = _fitted_ends(x, y, vertices, min_points)
                rows[count : count + found.shape[0]] = found
                count += found.shape[0]
            else:
                for v in range(vertices.size - 1):
                    i, j = vertices[v], vertices[v + 1]
                    if j - i + 1 >= min_points:
                        rows[count, 0], rows[count, 1] = x[i], y[i]
                        rows[count, 2], rows[count, 3] = x[j], y[j]
                        rows[count, 4], rows[count, 5] = i, j
                        count += 1
        start = stop
    return rows[:count]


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
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points must have shape (N, 2), got {p.shape}")
    idx = np.arange(len(p)) if beams is None else np.asarray(beams)
    if idx.shape != (len(p),):
        raise ValueError(f"beams must have shape ({len(p)},), got {idx.shape}")
    if min_points < 2:
        raise ValueError(f"min_points must be >= 2, got {min_points!r}")
    if not threshold > 0.0:
        raise ValueError(f"split threshold must be > 0 m, got {threshold!r}")
    if not break_distance > 0.0:
        raise ValueError(f"break_distance must be > 0 m (inf: no breaks), got {break_distance!r}")
    rows = _segment_rows(np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1]),
                         float(threshold), float(break_distance), int(min_points), bool(refit))
    beam = idx.tolist()
    return tuple(LineSegment(x0, y0, x1, y1, int(j - i + 1), beam[int(i)], beam[int(j)])
                 for x0, y0, x1, y1, i, j in rows.tolist())
