"""Exact ray casting against line segments: the laser's hot path.

Static walls live in a uniform grid (`SegmentGrid`); each ray walks the grid cells it
crosses (Amanatides-Woo DDA) and tests only the segments registered in them, stopping as
soon as the nearest hit lies before the exit of the current cell. A handful of moving
segments (people, doors) are tested against every ray. The intersection is the exact
float64 ray/segment solution, so results match pymunk's ``segment_query_first`` to
round-off. Written by hand in numba because profiling showed shapely/pymunk queries are
~30x too slow for the 20 us per 181-beam scan target (design section 8).

`cast_rays` serves any number of scans (one per robot, each robot in its own world with
its own moving segments, sharing the static grid), each from one pose or, with motion
during the sweep, from one pose per beam. Scans from one pose in a world with few
segments per beam go through a second exact kernel instead, the angular sweep
(`_sweep_source`): per pose and segment it tests only the beams inside the angle the
segment subtends (plus one beam each side), with the same float64 formula, so it returns
the same bits as the grid walk (tested); profiling showed it 3-5x faster there. The
choice depends on the world and the beams only, never on how many scans are cast, so a
robot's scan is the same alone and in a batch.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

__all__ = ["SegmentGrid", "cast_rays", "uniform_beams", "to_point_direction", "NO_SEGMENT",
           "scan_grid", "scan_sweep", "SWEEP_SEGMENTS_PER_BEAM"]

NO_SEGMENT = -1
_NO_IDS = np.zeros(0, dtype=np.int64)
_PAD = 1e-6  # [m] cells are widened by this when segments are registered (round-off guard)


@njit(cache=True, error_model="numpy", inline="always")
def _hit(ox, oy, dx, dy, ax, ay, ex, ey, best):
    """(t, True) when the unit ray (ox, oy) + t (dx, dy) meets segment a + u e (u in [0, 1])
    at 0 <= t < ``best``, else (best, False): the exact float64 ``t = cross(a - o, e) /
    cross(d, e)``. Branch-free; a parallel segment gives a non-finite t or u and fails."""
    wx = ax - ox
    wy = ay - oy
    den = dx * ey - dy * ex
    t = (wx * ey - wy * ex) / den
    u = (wx * dy - wy * dx) / den
    hit = (t >= 0.0) & (t < best) & (u >= 0.0) & (u <= 1.0)
    return (t if hit else best), hit


@njit(cache=True, error_model="numpy", inline="always")
def _nearest(ox, oy, dx, dy, segs, lo, hi, best, best_i, ids, id_offset):
    """Nearest hit closer than ``best`` of the unit ray (ox, oy) + t (dx, dy) among
    ``segs[lo:hi]`` (point-direction form, see `_hit`), so the loop vectorizes. Returns
    (best, id), the id from ``ids[k]``, or ``k + id_offset`` when ``ids`` is empty."""
    for k in range(lo, hi):
        best, hit = _hit(ox, oy, dx, dy, segs[k, 0], segs[k, 1], segs[k, 2], segs[k, 3], best)
        if ids.shape[0]:
            best_i = ids[k] if hit else best_i
        else:
            best_i = k + id_offset if hit else best_i
    return best, best_i


@njit(cache=True, error_model="numpy", inline="always")
def _slab(o, d, inv, g, lo, n, cell, t_in, t_out):
    """``[t_in, t_out]`` clipped to the ray's stretch inside the grid's slab along one axis
    (origin ``o``, direction ``d``, ``inv = 1/d``, origin ``g`` in cells, slab ``lo`` to
    ``lo + n cell``); ``t_in > t_out`` when the ray misses the slab."""
    if d != 0.0:
        ta = (lo - o) * inv
        tb = (lo + n * cell - o) * inv
        return max(t_in, min(ta, tb)), min(t_out, max(ta, tb))
    if not 0.0 <= g <= n:
        return math.inf, -math.inf  # parallel to the slab and outside it
    return t_in, t_out


@njit(cache=True, error_model="numpy", inline="always")
def _dda_axis(o, d, inv, c, lo, cell):
    """Amanatides-Woo set-up along one axis from cell ``c``: (step, t of the first cell
    boundary, t between boundaries); (0, inf, inf) when the ray is parallel to the axis."""
    if d > 0.0:
        return 1, (lo + (c + 1) * cell - o) * inv, cell * inv
    if d < 0.0:
        return -1, (lo + c * cell - o) * inv, -cell * inv
    return 0, math.inf, math.inf


@njit(cache=True, error_model="numpy", inline="always")
def _origin_cell(ox, oy, x0, y0, cell, nx, ny):
    """The origin (ox, oy) in cell units (gx, gy) and the index of its cell, -1 when it
    lies outside the grid."""
    inv_cell = 1.0 / cell
    gx = (ox - x0) * inv_cell
    gy = (oy - y0) * inv_cell
    if not (0.0 <= gx < nx and 0.0 <= gy < ny):
        return gx, gy, -1
    return gx, gy, min(max(int(gy), 0), ny - 1) * nx + min(max(int(gx), 0), nx - 1)


@njit(cache=True, error_model="numpy", inline="always")
def _walk(ox, oy, dx, dy, best, best_i, x0, y0, cell, nx, ny, cell_start, cell_items,
          cell_segs, first_tested):
    """Nearest hit (distance, segment index) of one unit ray among the static segments
    closer than ``best`` (the nearest moving hit, index ``best_i``; -1 when none): the
    grid walk. ``first_tested``: the origin's cell (inside the grid) was tested already
    (`scan_grid`), the walk goes on from there."""
    if cell_start[-1] == 0:
        return best, best_i
    inv_cell = 1.0 / cell
    gx, gy, origin = _origin_cell(ox, oy, x0, y0, cell, nx, ny)
    inv_x = 1.0 / dx if dx != 0.0 else math.inf
    inv_y = 1.0 / dy if dy != 0.0 else math.inf
    t_out = best
    if origin < 0:
        # origin outside the grid: start where the ray enters the grid box
        t_in, t_out = _slab(ox, dx, inv_x, gx, x0, nx, cell, 0.0, t_out)
        t_in, t_out = _slab(oy, dy, inv_y, gy, y0, ny, cell, t_in, t_out)
        if t_in > t_out:
            return best, best_i
        gx = (ox + t_in * dx - x0) * inv_cell
        gy = (oy + t_in * dy - y0) * inv_cell
    cx = min(max(int(gx), 0), nx - 1)  # gx >= 0 here (up to round-off): int() floors
    cy = min(max(int(gy), 0), ny - 1)
    step_x, t_max_x, t_delta_x = _dda_axis(ox, dx, inv_x, cx, x0, cell)
    step_y, t_max_y, t_delta_y = _dda_axis(oy, dy, inv_y, cy, y0, cell)
    tested = first_tested
    while True:
        if not tested:
            c = cy * nx + cx
            best, best_i = _nearest(ox, oy, dx, dy, cell_segs, cell_start[c],
                                    cell_start[c + 1], best, best_i, cell_items, 0)
        tested = False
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


@njit(cache=True, error_model="numpy")
def scan_grid(px, py, pc, ps, g, per_beam, beam_c, beam_s, a0, inv_inc, max_range, n_static,
              x0, y0, cell, nx, ny, cell_start, cell_items, cell_segs, moving, lo, hi,
              out_range, out_index, work):
    """Scan g by the grid walk into ``out_*[g * B:(g + 1) * B]``: every beam b from sensor
    pose g (px, py, cos pc, sin ps), or with ``per_beam`` from pose g * B + b; the scan's
    world has the moving segments ``moving[lo:hi]`` (indices from n_static). Those are
    tested first: from one pose with evenly spaced beams (``inv_inc`` > 0, beams at
    a0 + b / inv_inc) by the angular sweep, each only against the beams in its sector
    (profiled: testing every person's edges against every beam was half of a university
    scan), else against every beam; the nearest of them bounds the walk. From one pose,
    the segments of the origin's cell, where every beam's walk begins, are tested against
    all beams in one loop over the beams (it vectorises; profiled: a university scan
    5.5 -> 4 us), and each beam walks on from there. Every way gives the same bits: each
    beam meets the same `_hit` tests in the same order. ``work`` (2, >= B): space for the
    beams' world directions (the caller's, so no scan allocates)."""
    n_beams = beam_c.shape[0]
    base = g * n_beams
    best = out_range[base:base + n_beams]
    best_i = out_index[base:base + n_beams]
    if per_beam:  # every beam from a pose of its own
        for b in range(n_beams):
            p = base + b
            c, s = pc[p], ps[p]
            dx = beam_c[b] * c - beam_s[b] * s
            dy = beam_s[b] * c + beam_c[b] * s
            t, i = _nearest(px[p], py[p], dx, dy, moving, lo, hi, max_range, -1, _NO_IDS,
                            n_static - lo)
            t, i = _walk(px[p], py[p], dx, dy, t, i, x0, y0, cell, nx, ny, cell_start,
                         cell_items, cell_segs, False)
            best[b] = t if i >= 0 else math.inf
            best_i[b] = i
        return
    ox, oy, c, s = px[g], py[g], pc[g], ps[g]
    dxs = work[0, :n_beams]
    dys = work[1, :n_beams]
    for b in range(n_beams):
        dxs[b] = beam_c[b] * c - beam_s[b] * s
        dys[b] = beam_s[b] * c + beam_c[b] * s
    if inv_inc > 0.0:
        best[:] = max_range
        best_i[:] = NO_SEGMENT
        if hi > lo:
            theta = _atan2(s, c)
            for k in range(lo, hi):
                _sweep_segment(ox, oy, theta, moving[k, 0], moving[k, 1], moving[k, 2],
                               moving[k, 3], dxs, dys, a0, inv_inc, best, best_i,
                               n_static + k - lo)
    else:
        for b in range(n_beams):
            best[b], best_i[b] = _nearest(ox, oy, dxs[b], dys[b], moving, lo, hi, max_range,
                                          -1, _NO_IDS, n_static - lo)
    _, _, origin = _origin_cell(ox, oy, x0, y0, cell, nx, ny)
    first = origin >= 0 and cell_start[-1] != 0
    if first:
        for k in range(cell_start[origin], cell_start[origin + 1]):
            ax, ay = cell_segs[k, 0], cell_segs[k, 1]
            ex, ey = cell_segs[k, 2], cell_segs[k, 3]
            seg = cell_items[k]
            for b in range(n_beams):
                best[b], hit = _hit(ox, oy, dxs[b], dys[b], ax, ay, ex, ey, best[b])
                best_i[b] = seg if hit else best_i[b]
    for b in range(n_beams):
        t, i = _walk(ox, oy, dxs[b], dys[b], best[b], best_i[b], x0, y0, cell, nx, ny,
                     cell_start, cell_items, cell_segs, first)
        best[b] = t if i >= 0 else math.inf
        best_i[b] = i


def _cast_all_source(px, py, pc, ps, beam_c, beam_s, per_beam, max_range, n_static, x0, y0,
                     cell, nx, ny, cell_start, cell_items, cell_segs, moving, m_lo, m_hi,
                     out_range, out_index, a0, inv_inc):
    """`scan_grid` for ``len(m_lo)`` scans, scan g's world with the moving segments
    ``moving[m_lo[g]:m_hi[g]]``; ``inv_inc`` 0: the beams are not evenly spaced."""
    work = np.empty((2, beam_c.shape[0]))
    for g in range(m_lo.shape[0]):
        scan_grid(px, py, pc, ps, g, per_beam, beam_c, beam_s, a0, inv_inc, max_range,
                  n_static, x0, y0, cell, nx, ny, cell_start, cell_items, cell_segs, moving,
                  m_lo[g], m_hi[g], out_range, out_index, work)


# Serial builds only: numba's threaded builds (parallel=True) measured bimodal on the shared
# 2-core machine (28 us or 1-2 ms per 64-robot batch, when the partner thread is descheduled),
# and pytest -n 2 keeps both cores busy anyway.
_cast_all = njit(cache=True, error_model="numpy")(_cast_all_source)

_SECTOR_GUARD = 0.01  # [rad] a segment subtending within this of a half turn: test every beam
SWEEP_SEGMENTS_PER_BEAM = 0.75  # the sweep beats the grid below this many segments per beam


_ANGLE_ERROR = 1e-4  # [rad] > the error of a sector's ends from `_atan2` (2 x 2e-5)


@njit(cache=True, error_model="numpy", inline="always")
def _atan2(y, x):
    """atan2(y, x) within 2e-5 rad (Abramowitz & Stegun 4.4.47 on the octant; measured
    1.15e-5), for the sweep's sectors only: a sector widened by `_ANGLE_ERROR` holds every beam the exact
    one holds, and the hits are tested exactly, so the results do not change. Profiled:
    libm's atan2 was most of the sweep of a person's four edges."""
    ax, ay = abs(x), abs(y)
    hi = max(ax, ay)
    if hi == 0.0:
        return 0.0
    q = min(ax, ay) / hi
    q2 = q * q
    r = ((((0.0208351 * q2 - 0.0851330) * q2 + 0.1801410) * q2 - 0.3302995) * q2
         + 0.9998660) * q
    if ay > ax:
        r = 0.5 * math.pi - r
    if x < 0.0:
        r = math.pi - r
    return -r if y < 0.0 else r


@njit(cache=True, error_model="numpy", inline="always")
def _beam_span(start, width, a0, inv_inc, n_beams):
    """Indices (lo, hi) of the beams at angles a0 + b inc within [start, start + width]
    [rad] (`_atan2`'s ends, widened by `_ANGLE_ERROR`), widened by one beam each side
    (round-off guard), clipped to the beams."""
    lo = max(int(math.floor((start - _ANGLE_ERROR - a0) * inv_inc)) - 1, 0)
    hi = min(int(math.ceil((start + width + _ANGLE_ERROR - a0) * inv_inc)) + 1, n_beams - 1)
    return lo, hi


@njit(cache=True, error_model="numpy", inline="always")
def _sweep_segment(ox, oy, theta, ax, ay, ex, ey, dxs, dys, a0, inv_inc, best, best_i, seg_id):
    """Test segment a + u e against the beams (dxs, dys) from (ox, oy) that lie in the
    angle it subtends (sensor heading ``theta``): the exact test of `_nearest`."""
    n_beams = dxs.shape[0]
    ux, uy = ax - ox, ay - oy
    vx, vy = ux + ex, uy + ey
    alpha = _atan2(uy, ux) - theta
    delta = _atan2(vy, vx) - theta - alpha
    delta = delta - 2.0 * math.pi if delta > math.pi else delta
    delta = delta + 2.0 * math.pi if delta <= -math.pi else delta
    start = alpha if delta >= 0.0 else alpha + delta
    width = abs(delta)
    start = start - 2.0 * math.pi if start > math.pi else start
    start = start + 2.0 * math.pi if start <= -math.pi else start
    if width > math.pi - _SECTOR_GUARD or min(ux * ux + uy * uy, vx * vx + vy * vy) < 1e-18:
        spans = ((0, n_beams - 1), (0, -1), (0, -1))  # origin on or near the segment's line
    else:  # the sector and its copies a turn lower and higher (it may straddle +/- pi)
        spans = (_beam_span(start, width, a0, inv_inc, n_beams),
                 _beam_span(start - 2.0 * math.pi, width, a0, inv_inc, n_beams),
                 _beam_span(start + 2.0 * math.pi, width, a0, inv_inc, n_beams))
    for lo, hi in spans:
        for b in range(lo, hi + 1):  # branch-free: it vectorises
            best[b], hit = _hit(ox, oy, dxs[b], dys[b], ax, ay, ex, ey, best[b])
            best_i[b] = seg_id if hit else best_i[b]


@njit(cache=True, error_model="numpy")
def scan_sweep(ox, oy, c, s, beam_c, beam_s, a0, inv_inc, max_range, segs, moving, lo, hi,
               best, best_i, work):
    """One scan from (ox, oy) with heading cos ``c``, sin ``s`` into ``best``/``best_i``
    (B,), segment by segment (the moving segments ``moving[lo:hi]`` first, as
    `scan_grid`); beams at angles a0 + b / inv_inc [rad]; ``work`` as `scan_grid`'s."""
    n_beams = beam_c.shape[0]
    n_static = segs.shape[0]
    dxs = work[0, :n_beams]
    dys = work[1, :n_beams]
    theta = _atan2(s, c)
    for b in range(n_beams):  # as in `scan_grid`
        dxs[b] = beam_c[b] * c - beam_s[b] * s
        dys[b] = beam_s[b] * c + beam_c[b] * s
    best[:] = max_range
    best_i[:] = NO_SEGMENT
    for k in range(lo, hi):
        _sweep_segment(ox, oy, theta, moving[k, 0], moving[k, 1], moving[k, 2], moving[k, 3],
                       dxs, dys, a0, inv_inc, best, best_i, n_static + k - lo)
    for k in range(n_static):
        _sweep_segment(ox, oy, theta, segs[k, 0], segs[k, 1], segs[k, 2], segs[k, 3],
                       dxs, dys, a0, inv_inc, best, best_i, k)
    for b in range(n_beams):
        if best_i[b] < 0:
            best[b] = math.inf


def _sweep_source(px, py, pc, ps, beam_c, beam_s, a0, inv_inc, max_range, segs, moving, m_lo,
                  m_hi, out_range, out_index):
    """`scan_sweep` for every pose g (rays g * B + b), pose g's world with the moving
    segments ``moving[m_lo[g]:m_hi[g]]``."""
    n_beams = beam_c.shape[0]
    work = np.empty((2, n_beams))
    for g in range(px.shape[0]):
        scan_sweep(px[g], py[g], pc[g], ps[g], beam_c, beam_s, a0, inv_inc, max_range, segs,
                   moving, m_lo[g], m_hi[g], out_range[g * n_beams:(g + 1) * n_beams],
                   out_index[g * n_beams:(g + 1) * n_beams], work)


_sweep = njit(cache=True, error_model="numpy")(_sweep_source)


@njit(cache=True, error_model="numpy")
def _uniform_beams(beam_c, beam_s):
    """(a0, 1 / increment) [rad] when the beams' angles step evenly (within a quarter step)
    and increase over less than a full turn; (0, 0) otherwise."""
    n = beam_c.shape[0]
    if n < 2:
        return 0.0, 0.0
    a0 = math.atan2(beam_s[0], beam_c[0])
    inc = (math.atan2(beam_s[n - 1], beam_c[n - 1]) - a0) / (n - 1)
    if not 0.0 < inc * (n - 1) < 2.0 * math.pi:
        return 0.0, 0.0
    for b in range(n):
        if abs(math.atan2(beam_s[b], beam_c[b]) - (a0 + b * inc)) > 0.25 * inc:
            return 0.0, 0.0
    return a0, 1.0 / inc


@njit(cache=True, error_model="numpy")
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


def to_point_direction(segments: NDArray[np.float64], out: NDArray[np.float64] | None = None
                       ) -> NDArray[np.float64]:
    """Rows [ax, ay, bx, by] -> [ax, ay, bx - ax, by - ay], the kernels' segment form."""
    if out is None:
        out = np.empty_like(segments)
    out[:, :2] = segments[:, :2]
    np.subtract(segments[:, 2:], segments[:, :2], out=out[:, 2:])
    return out


class SegmentGrid:
    """Static segments (M, 4) [m] binned into square cells for fast exact ray casting.

    ``cell`` [m] defaults to 0.6 times the square root of the bounding-box area per
    segment (at least 0.25 m), the best trade of DDA steps against segment tests measured
    on corridors of 20 and 500 segments.
    """

    def __init__(self, segments: ArrayLike, cell: float | None = None) -> None:
        self.segments = _as_segments(segments, "segments")
        self.segments.flags.writeable = False
        self.point_direction = to_point_direction(self.segments)
        m = self.segments.shape[0]
        if m:
            pts = self.segments.reshape(-1, 2)
            lo, hi = pts.min(axis=0) - 0.5, pts.max(axis=0) + 0.5
        else:
            lo, hi = np.zeros(2), np.ones(2)
        if cell is None:
            # measured on corridors with 20 and 500 segments: about 0.6 sqrt(area per segment)
            cell = max(0.6 * math.sqrt(float(np.prod(hi - lo)) / max(m, 1)), 0.25)
        if not (math.isfinite(cell) and cell > 0.0):
            raise ValueError(f"SegmentGrid cell must be a positive size in metres, got {cell!r}")
        self.cell = float(cell)
        self.x0, self.y0 = float(lo[0]), float(lo[1])
        self.nx = max(int(math.ceil((hi[0] - lo[0]) / self.cell)), 1)
        self.ny = max(int(math.ceil((hi[1] - lo[1]) / self.cell)), 1)
        self.cell_start, self.cell_items = _register(
            self.segments, self.x0, self.y0, self.cell, self.nx, self.ny
        )
        # each cell's segments copied contiguously (point-direction form): no indirection
        self.cell_segments = np.ascontiguousarray(self.point_direction[self.cell_items])
        # the grid's numbers in one array, for kernels: x0, y0, cell, nx, ny, segments
        self.frame = np.array([self.x0, self.y0, self.cell, self.nx, self.ny, m], dtype=np.float64)
        self.frame.flags.writeable = False

    def cast(
        self,
        ox: ArrayLike,
        oy: ArrayLike,
        angles: ArrayLike,
        max_range: float,
        moving: ArrayLike | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Cast rays from (ox[i], oy[i]) [m] at world angles[i] [rad] up to ``max_range`` [m].

        ``ox``/``oy`` broadcast against ``angles``; ``moving`` (K, 4) are extra segments
        [ax, ay, bx, by] tested against every ray. Returns the hit distances [m] (``inf``
        where nothing is hit within ``max_range``) and the hit segment indices (static
        segment ``s`` or ``M + j`` for moving segment ``j``; ``NO_SEGMENT`` for none).
        """
        ang = np.ascontiguousarray(angles, dtype=np.float64).ravel()
        n = ang.shape[0]
        ox_a = np.ascontiguousarray(np.broadcast_to(np.asarray(ox, np.float64), ang.shape))
        oy_a = np.ascontiguousarray(np.broadcast_to(np.asarray(oy, np.float64), ang.shape))
        mov = to_point_direction(_as_segments(moving, "moving")) if moving is not None else _NO_MOVING
        out_r = np.empty(n)
        out_i = np.empty(n, dtype=np.int64)
        cast_rays(ox_a, oy_a, np.cos(ang), np.sin(ang), np.ones(n), np.zeros(n), True,
                  float(max_range), self, mov, np.zeros(1, np.int64),
                  np.full(1, mov.shape[0], np.int64), out_r, out_i)
        return out_r, out_i


_NO_MOVING = np.zeros((0, 4))
_NO_MOVING.flags.writeable = False


def cast_rays(
    px: NDArray[np.float64],
    py: NDArray[np.float64],
    pc: NDArray[np.float64],
    ps: NDArray[np.float64],
    beam_c: NDArray[np.float64],
    beam_s: NDArray[np.float64],
    per_beam: bool,
    max_range: float,
    grid: SegmentGrid,
    moving: NDArray[np.float64],
    m_lo: NDArray[np.int64],
    m_hi: NDArray[np.int64],
    out_range: NDArray[np.float64],
    out_index: NDArray[np.int64],
    sweep: tuple[float, float] | None = None,
    max_moving: int | None = None,
) -> None:
    """The hot path, on preallocated contiguous arrays without checks.

    ``G = len(m_lo)`` scans of the beams with direction cosines/sines (beam_c, beam_s),
    shape (B,), in the sensor frame, from sensor poses: positions (px, py) [m] and heading
    cosines/sines (pc, ps), shape (G,), or with ``per_beam`` shape (G * B,) (beam b of scan
    g fires from pose g * B + b). Scan g's world holds ``grid``'s static segments and the
    moving segments ``moving[m_lo[g]:m_hi[g]]`` (point-direction form, `to_point_direction`;
    hit indices ``len(grid.segments) + j`` for its j-th). Results go to ``out_*[g * B + b]``.
    ``sweep`` = (a0, 1 / increment) of evenly spaced beams (`uniform_beams`): then scans
    from one pose each in a world of at most 0.75 segments per beam take the angular sweep
    (same results), whatever G is; everything else walks the grid. ``max_moving``: the
    most moving segments of a scan's world (default: counted from ``m_lo``, ``m_hi``).
    """
    n_beams = beam_c.shape[0]
    if sweep is not None and not per_beam and m_lo.shape[0]:
        n_moving = int((m_hi - m_lo).max()) if max_moving is None else max_moving
        if grid.segments.shape[0] + n_moving <= SWEEP_SEGMENTS_PER_BEAM * n_beams:
            _sweep(px, py, pc, ps, beam_c, beam_s, sweep[0], sweep[1], max_range,
                   grid.point_direction, moving, m_lo, m_hi, out_range, out_index)
            return
    a0, inv_inc = sweep if sweep is not None else (0.0, 0.0)
    _cast_all(px, py, pc, ps, beam_c, beam_s, per_beam, max_range, grid.segments.shape[0],
              grid.x0, grid.y0, grid.cell, grid.nx, grid.ny, grid.cell_start, grid.cell_items,
              grid.cell_segments, moving, m_lo, m_hi, out_range, out_index, a0, inv_inc)


def uniform_beams(beam_c: NDArray[np.float64], beam_s: NDArray[np.float64]
                  ) -> tuple[float, float] | None:
    """(a0, 1 / increment) [rad] of evenly spaced beams for `cast_rays`' sweep; None when
    the beams are not evenly spaced."""
    a0, inv_inc = _uniform_beams(beam_c, beam_s)
    return (a0, inv_inc) if inv_inc > 0.0 else None
