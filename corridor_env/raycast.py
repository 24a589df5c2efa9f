"""Exact ray casting against line segments: the laser's hot path.

Static walls live in a uniform grid (`SegmentGrid`); each ray walks the grid cells it
crosses (Amanatides-Woo DDA) and tests only the segments registered in them, stopping as
soon as the nearest hit lies before the exit of the current cell. A handful of moving
segments (people, doors) are tested against every ray. The intersection is the exact
float64 ray/segment solution, so results match pymunk's ``segment_query_first`` to
round-off. Written by hand in numba because profiling showed shapely/pymunk queries are
~30x too slow for the 20 us per 181-beam scan target (design section 8).

One kernel, `cast_rays`, serves single scans, motion-distorted scans (one origin per
beam) and the vector env's batch (all robots' beams flattened).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

__all__ = ["SegmentGrid", "cast_rays", "NO_SEGMENT"]

NO_SEGMENT = -1
_PAD = 1e-6  # [m] cells are widened by this when segments are registered (round-off guard)


@njit(cache=True)
def _ray_segment(ox, oy, dx, dy, ax, ay, bx, by):
    """Distance along the unit ray (ox, oy) + t (dx, dy) to segment a-b, or inf."""
    ex = bx - ax
    ey = by - ay
    denom = dx * ey - dy * ex
    if denom == 0.0:
        return math.inf
    wx = ax - ox
    wy = ay - oy
    t = (wx * ey - wy * ex) / denom
    u = (wx * dy - wy * dx) / denom
    if t >= 0.0 and 0.0 <= u <= 1.0:
        return t
    return math.inf


@njit(cache=True)
def _cast_one(ox, oy, dx, dy, max_range, segs, x0, y0, cell, nx, ny, cell_start, cell_items,
              moving):
    best = max_range
    best_i = -1
    # moving segments: few, tested against every ray
    for j in range(moving.shape[0]):
        t = _ray_segment(ox, oy, dx, dy, moving[j, 0], moving[j, 1], moving[j, 2], moving[j, 3])
        if t < best:
            best = t
            best_i = segs.shape[0] + j
    if segs.shape[0] == 0:
        return best, best_i
    # clip the ray to the grid box [x0, x0 + nx cell] x [y0, y0 + ny cell]
    x1 = x0 + nx * cell
    y1 = y0 + ny * cell
    t_in = 0.0
    t_out = best
    if dx != 0.0:
        ta = (x0 - ox) / dx
        tb = (x1 - ox) / dx
        t_in = max(t_in, min(ta, tb))
        t_out = min(t_out, max(ta, tb))
    elif not x0 <= ox <= x1:
        return best, best_i
    if dy != 0.0:
        ta = (y0 - oy) / dy
        tb = (y1 - oy) / dy
        t_in = max(t_in, min(ta, tb))
        t_out = min(t_out, max(ta, tb))
    elif not y0 <= oy <= y1:
        return best, best_i
    if t_in > t_out:
        return best, best_i
    px = ox + t_in * dx
    py = oy + t_in * dy
    cx = min(max(int(math.floor((px - x0) / cell)), 0), nx - 1)
    cy = min(max(int(math.floor((py - y0) / cell)), 0), ny - 1)
    step_x = 1 if dx > 0.0 else -1
    step_y = 1 if dy > 0.0 else -1
    if dx != 0.0:
        nxt = x0 + (cx + (1 if dx > 0.0 else 0)) * cell
        t_max_x = (nxt - ox) / dx
        t_delta_x = cell / abs(dx)
    else:
        t_max_x = math.inf
        t_delta_x = math.inf
    if dy != 0.0:
        nxt = y0 + (cy + (1 if dy > 0.0 else 0)) * cell
        t_max_y = (nxt - oy) / dy
        t_delta_y = cell / abs(dy)
    else:
        t_max_y = math.inf
        t_delta_y = math.inf
    while True:
        c = cy * nx + cx
        for k in range(cell_start[c], cell_start[c + 1]):
            s = cell_items[k]
            t = _ray_segment(ox, oy, dx, dy, segs[s, 0], segs[s, 1], segs[s, 2], segs[s, 3])
            if t < best:
                best = t
                best_i = s
        t_exit = min(t_max_x, t_max_y)
        if best <= t_exit or t_exit > t_out:
            break
        if t_max_x < t_max_y:
            cx += step_x
            t_max_x += t_delta_x
            if cx < 0 or cx >= nx:
                break
        else:
            cy += step_y
            t_max_y += t_delta_y
            if cy < 0 or cy >= ny:
                break
    return best, best_i


@njit(cache=True)
def _cast_all(ox, oy, angles, max_range, segs, x0, y0, cell, nx, ny, cell_start, cell_items,
              moving, out_range, out_index):
    for r in range(angles.shape[0]):
        t, i = _cast_one(ox[r], oy[r], math.cos(angles[r]), math.sin(angles[r]), max_range,
                         segs, x0, y0, cell, nx, ny, cell_start, cell_items, moving)
        if i < 0:
            out_range[r] = math.inf
        else:
            out_range[r] = t
        out_index[r] = i


@njit(cache=True)
def _register(segs, x0, y0, cell, nx, ny):
    """Cells each segment touches (conservatively, cells padded by _PAD), as CSR arrays."""
    counts = np.zeros(nx * ny + 1, dtype=np.int64)
    pairs_cell = []
    pairs_seg = []
    for s in range(segs.shape[0]):
        ax, ay, bx, by = segs[s, 0], segs[s, 1], segs[s, 2], segs[s, 3]
        i0 = max(int(math.floor((min(ax, bx) - x0 - _PAD) / cell)), 0)
        i1 = min(int(math.floor((max(ax, bx) - x0 + _PAD) / cell)), nx - 1)
        j0 = max(int(math.floor((min(ay, by) - y0 - _PAD) / cell)), 0)
        j1 = min(int(math.floor((max(ay, by) - y0 + _PAD) / cell)), ny - 1)
        ex, ey = bx - ax, by - ay
        for j in range(j0, j1 + 1):
            for i in range(i0, i1 + 1):
                # separating axis along the segment normal: do the padded cell's corners
                # lie on both sides of (or on) the segment's line?
                lo = x0 + i * cell - _PAD
                hi = lo + cell + 2 * _PAD
                blo = y0 + j * cell - _PAD
                bhi = blo + cell + 2 * _PAD
                s1 = ex * (blo - ay) - ey * (lo - ax)
                s2 = ex * (blo - ay) - ey * (hi - ax)
                s3 = ex * (bhi - ay) - ey * (lo - ax)
                s4 = ex * (bhi - ay) - ey * (hi - ax)
                if min(min(s1, s2), min(s3, s4)) <= 0.0 <= max(max(s1, s2), max(s3, s4)):
                    pairs_cell.append(j * nx + i)
                    pairs_seg.append(s)
                    counts[j * nx + i + 1] += 1
    start = np.cumsum(counts)
    items = np.empty(len(pairs_seg), dtype=np.int64)
    fill = start[:-1].copy()
    for k in range(len(pairs_seg)):
        c = pairs_cell[k]
        items[fill[c]] = pairs_seg[k]
        fill[c] += 1
    return start, items


def _as_segments(segments: ArrayLike, name: str) -> NDArray[np.float64]:
    segs = np.ascontiguousarray(segments, dtype=np.float64)
    if segs.size == 0:
        return np.zeros((0, 4))
    if segs.ndim != 2 or segs.shape[1] != 4:
        raise ValueError(f"{name} must have shape (M, 4) rows [ax, ay, bx, by], got {segs.shape}")
    if not np.all(np.isfinite(segs)):
        raise ValueError(f"{name} contains non-finite coordinates")
    return segs


class SegmentGrid:
    """Static segments (M, 4) [m] binned into square cells for fast exact ray casting.

    ``cell`` [m] defaults to a size that puts about one to two segments in each occupied
    cell: the bounding box's longer side over ``sqrt(M)``, at least 0.5 m.
    """

    def __init__(self, segments: ArrayLike, cell: float | None = None) -> None:
        self.segments = _as_segments(segments, "segments")
        self.segments.flags.writeable = False
        m = self.segments.shape[0]
        if m:
            pts = self.segments.reshape(-1, 2)
            lo, hi = pts.min(axis=0) - 0.5, pts.max(axis=0) + 0.5
        else:
            lo, hi = np.zeros(2), np.ones(2)
        extent = float(max(hi - lo))
        if cell is None:
            cell = max(extent / max(math.sqrt(m), 1.0), 0.5)
        if not (math.isfinite(cell) and cell > 0.0):
            raise ValueError(f"SegmentGrid cell must be a positive size in metres, got {cell!r}")
        self.cell = float(cell)
        self.x0, self.y0 = float(lo[0]), float(lo[1])
        self.nx = max(int(math.ceil((hi[0] - lo[0]) / self.cell)), 1)
        self.ny = max(int(math.ceil((hi[1] - lo[1]) / self.cell)), 1)
        self.cell_start, self.cell_items = _register(
            self.segments, self.x0, self.y0, self.cell, self.nx, self.ny
        )

    def cast(
        self,
        ox: ArrayLike,
        oy: ArrayLike,
        angles: ArrayLike,
        max_range: float,
        moving: ArrayLike | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Cast rays from (ox[i], oy[i]) [m] at world angles[i] [rad] up to ``max_range`` [m].

        ``ox``/``oy`` broadcast against ``angles``. Returns the hit distances [m] (``inf``
        where nothing is hit within ``max_range``) and the hit segment indices (static
        segment ``s`` or ``M + j`` for moving segment ``j``; ``NO_SEGMENT`` for none).
        """
        ang = np.ascontiguousarray(angles, dtype=np.float64).ravel()
        ox_a = np.ascontiguousarray(np.broadcast_to(np.asarray(ox, np.float64), ang.shape))
        oy_a = np.ascontiguousarray(np.broadcast_to(np.asarray(oy, np.float64), ang.shape))
        mov = _as_segments(moving, "moving") if moving is not None else _NO_MOVING
        out_r = np.empty(ang.shape[0])
        out_i = np.empty(ang.shape[0], dtype=np.int64)
        cast_rays(ox_a, oy_a, ang, float(max_range), self, mov, out_r, out_i)
        return out_r, out_i


_NO_MOVING = np.zeros((0, 4))
_NO_MOVING.flags.writeable = False


def cast_rays(
    ox: NDArray[np.float64],
    oy: NDArray[np.float64],
    angles: NDArray[np.float64],
    max_range: float,
    grid: SegmentGrid,
    moving: NDArray[np.float64],
    out_range: NDArray[np.float64],
    out_index: NDArray[np.int64],
) -> None:
    """Low-level form of `SegmentGrid.cast` writing into preallocated contiguous arrays
    (all float64, ``moving`` (K, 4)); used on the hot paths to skip argument checks."""
    _cast_all(ox, oy, angles, max_range, grid.segments, grid.x0, grid.y0, grid.cell, grid.nx,
              grid.ny, grid.cell_start, grid.cell_items, moving, out_range, out_index)
