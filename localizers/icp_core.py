"""Point-to-line ICP kernels: scan normals, a uniform grid for nearest neighbours, and a
robust Gauss-Newton solve with a Gaussian pose prior.

Written by hand with numba (``@njit(cache=True)``) because the ICP baseline must update
in about 0.3 ms on a 181-beam scan (design section 8): a scipy ``cKDTree`` query plus the
numpy algebra costs ~0.1 ms per iteration in Python overhead alone. One production path.

Conventions: reference points ``ref`` (M, 2) with unit normals ``nrm`` (M, 2) live in
the reference (world) frame; the solve finds the pose ``x = (tx, ty, theta)`` that maps
the scan's points ``src`` (N, 2, sensor frame) onto them, minimizing

    sum_i rho(n_i . (R(theta) p_i + t - q_i)) / sigma^2 + (x - mu)^T P (x - mu)

with ``q_i`` the nearest reference point within the gate, ``rho`` the Cauchy kernel of
scale ``kernel_m``, and ``mu``, ``P`` the prior mean and information (odometry).
A reference point whose normal faces away from the sensor position is never matched (it
is a surface seen from its other side, behind a wall).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["GRID_CELL_OF_GATE", "GRID_MAX_CELLS", "PIN_INFORMATION", "build_grid", "first_in_cell", "icp_solve",
           "nearest_distances", "scan_normals"]

GRID_MAX_CELLS = 1 << 20
"""The grid coarsens its cells rather than allocate more than this many."""

GRID_CELL_OF_GATE = 0.25
"""Grid cell side as a share of the final correspondence gate: with cells of the gate's
size a dense submap (20 overlapping keyframes of a 0.5 deg scanner) puts a hundred points
in each of the 9 cells a query reads; quarter cells let the ring search stop after the
first ring or two (FR079: ICP tracking 35 % cheaper; the same matches)."""

PIN_INFORMATION = 1e12
"""Information [1/m^2 or 1/rad^2] that pins an unobservable direction to the prior."""


@njit(cache=True)
def _far(points: np.ndarray, i: int, j: int, radius: float) -> bool:
    """Whether point ``j`` is farther than ``radius`` [m] from point ``i``."""
    dx = points[j, 0] - points[i, 0]
    dy = points[j, 1] - points[i, 1]
    return dx * dx + dy * dy > radius * radius


@njit(cache=True)
def scan_normals(points: np.ndarray, half_window: int, radius: float, max_gap: float,
                 max_flatness: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals of beam-ordered points from a PCA of each point's neighbours.

    Neighbours are found walking outwards either side, only while consecutive points are
    closer than ``max_gap`` [m], and as long as the neighbour is one of the ``half_window``
    nearest places or lies within ``radius`` [m] of the point. The radius keeps the fit
    at least about ``2 radius`` long where beams are dense (close walls): there the
    range errors (a few cm, partly systematic per beam and so the same in every scan)
    are comparable to the beam spacing, and a few-beam fit gives tilted normals that
    invent information along a wall (a corridor's length). A point gets a normal
    (``ok``) when it has at least 3 points in its neighbourhood and the smaller eigenvalue
    of their covariance is at most ``max_flatness`` times the larger (a locally straight
    surface). Normals point towards the sensor (origin).
    """
    n = points.shape[0]
    normals = np.zeros((n, 2))
    ok = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        lo = i
        while lo > 0:
            dx = points[lo, 0] - points[lo - 1, 0]
            dy = points[lo, 1] - points[lo - 1, 1]
            if dx * dx + dy * dy > max_gap * max_gap or (
                    i - lo >= half_window and _far(points, i, lo - 1, radius)):
                break
            lo -= 1
        hi = i
        while hi < n - 1:
            dx = points[hi + 1, 0] - points[hi, 0]
            dy = points[hi + 1, 1] - points[hi, 1]
            if dx * dx + dy * dy > max_gap * max_gap or (
                    hi - i >= half_window and _far(points, i, hi + 1, radius)):
                break
            hi += 1
        m = hi - lo + 1
        if m < 3:
            continue
        mx = 0.0
        my = 0.0
        for j in range(lo, hi + 1):
            mx += points[j, 0]
            my += points[j, 1]
        mx /= m
        my /= m
        sxx = 0.0
        sxy = 0.0
        syy = 0.0
        for j in range(lo, hi + 1):
            dx = points[j, 0] - mx
            dy = points[j, 1] - my
            sxx += dx * dx
            sxy += dx * dy
            syy += dy * dy
        half_tr = 0.5 * (sxx + syy)
        disc = math.sqrt(max(0.25 * (sxx - syy) ** 2 + sxy * sxy, 0.0))
        big = half_tr + disc
        small = half_tr - disc
        if big <= 0.0 or small > max_flatness * big:
            continue
        # eigenvector of the small eigenvalue
        if abs(sxy) > 1e-15:
            nx = sxy
            ny = small - sxx
        elif sxx <= syy:
            nx = 1.0
            ny = 0.0
        else:
            nx = 0.0
            ny = 1.0
        norm = math.sqrt(nx * nx + ny * ny)
        nx /= norm
        ny /= norm
        if nx * points[i, 0] + ny * points[i, 1] > 0.0:
            nx = -nx
            ny = -ny
        normals[i, 0] = nx
        normals[i, 1] = ny
        ok[i] = True
    return normals, ok


@njit(cache=True)
def build_grid(points: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A uniform grid over ``points`` (M >= 1, 2) for fixed-radius neighbour queries (a
    query searches as many cells as its radius needs, so small cells make the final,
    narrow-gated iterations cheap on a dense submap).

    Returns ``meta = [min_x, min_y, cell, nx, ny]``, ``start`` (nx*ny+1) offsets and
    ``order`` (M): the points of cell ``c`` are ``order[start[c]:start[c+1]]``. Cells are
    at least ``cell`` [m] wide (wider if the extent would need more than GRID_MAX_CELLS).
    """
    min_x = points[:, 0].min()
    min_y = points[:, 1].min()
    span_x = points[:, 0].max() - min_x
    span_y = points[:, 1].max() - min_y
    while (int(span_x / cell) + 1) * (int(span_y / cell) + 1) > GRID_MAX_CELLS:
        cell *= 2.0
    nx = int(span_x / cell) + 1
    ny = int(span_y / cell) + 1
    m = points.shape[0]
    ids = np.empty(m, dtype=np.int64)
    for k in range(m):
        ix = min(int((points[k, 0] - min_x) / cell), nx - 1)
        iy = min(int((points[k, 1] - min_y) / cell), ny - 1)
        ids[k] = ix * ny + iy
    # a counting sort (stable: a cell's points in input order); int32 halves the memory
    # the neighbour queries read
    start = np.zeros(nx * ny + 1, dtype=np.int32)
    for k in range(m):
        start[ids[k]] += 1
    for c in range(1, nx * ny):
        start[c] += start[c - 1]  # now the end of each cell
    start[nx * ny] = m
    order = np.empty(m, dtype=np.int64)
    for k in range(m - 1, -1, -1):
        start[ids[k]] -= 1  # the cell's last free place, filled from its end
        order[start[ids[k]]] = k
    meta = np.array([min_x, min_y, cell, float(nx), float(ny)])
    return meta, start, order


@njit(cache=True)
def _reach(meta: np.ndarray, radius: float) -> int:
    """How many grid cells either side hold every point within ``radius`` [m]."""
    return max(1, int(math.ceil(radius / meta[2])))


@njit(cache=True)
def _nearest(qx: float, qy: float, ordered: np.ndarray, meta: np.ndarray, start: np.ndarray,
             reach: int, limit2: float = np.inf, hint_k: int = -1, hint_ix: int = 0,
             hint_iy: int = 0) -> tuple[int, float, int, int]:
    """The nearest of the reference points ``ordered`` (``ref[order]``: a grid's points
    in cell order, so that a cell's points lie together in memory) among the cells up to
    ``reach`` either side of the one holding (qx, qy): its place ``k`` in ``ordered``
    (the point is ``ref[order[k]]``), squared distance and cell column and row (-1, inf,
    0, 0 when none).
    Of equally near points the first in ``ordered`` wins, which is the result of
    scanning every cell in (column, row, point) order.

    Exact with less work: the cells are searched in rings of growing Chebyshev distance
    from the query's cell, stopping once the best distance is within the next ring's
    nearest possible one, and a cell whose box lies farther than the best point so far
    (or than ``sqrt(limit2)``, beyond which the caller wants no point: then the result
    may be none, or any point beyond it) is skipped. ``hint_k`` in the cell ``hint_ix``,
    ``hint_iy`` (e.g. the previous ICP iteration's match; -1: none) seeds the best point
    when that cell is within reach, so the skipping starts at once."""
    min_x, min_y, cell = meta[0], meta[1], meta[2]
    nx, ny = int(meta[3]), int(meta[4])
    fx = (qx - min_x) / cell
    fy = (qy - min_y) / cell
    best_k = -1
    best_d2 = np.inf
    best_ix = 0
    best_iy = 0
    if fx < -reach or fy < -reach or fx >= nx + reach or fy >= ny + reach:
        return best_k, best_d2, best_ix, best_iy
    cx = int(math.floor(fx))
    cy = int(math.floor(fy))
    if hint_k >= 0 and abs(hint_ix - cx) <= reach and abs(hint_iy - cy) <= reach:
        dx = ordered[hint_k, 0] - qx
        dy = ordered[hint_k, 1] - qy
        best_k, best_d2, best_ix, best_iy = hint_k, dx * dx + dy * dy, hint_ix, hint_iy
    for ring in range(reach + 1):
        if ring >= 2 and best_k >= 0 and best_d2 < ((ring - 1) * cell) ** 2:
            break  # every cell of this ring is at least (ring - 1) cells away
        for ix in range(max(cx - ring, 0), min(cx + ring + 1, nx)):
            edge_x = ix == cx - ring or ix == cx + ring
            # the gaps to the cell's box, less 1 nm (far above the rounding of the cell
            # arithmetic): a cell is skipped only when no point in it can be as near
            gap_x = max(max(ix - fx, fx - (ix + 1)) * cell - 1e-9, 0.0)
            iy = cy - ring
            while iy <= cy + ring:
                if 0 <= iy < ny:
                    gap_y = max(max(iy - fy, fy - (iy + 1)) * cell - 1e-9, 0.0)
                    if gap_x * gap_x + gap_y * gap_y <= min(best_d2, limit2):
                        c = ix * ny + iy
                        for k in range(start[c], start[c + 1]):
                            dx = ordered[k, 0] - qx
                            dy = ordered[k, 1] - qy
                            d2 = dx * dx + dy * dy
                            if d2 < best_d2 or (d2 == best_d2 and k < best_k):
                                best_d2 = d2
                                best_k = k
                                best_ix = ix
                                best_iy = iy
                # interior columns hold only this ring's first and last rows
                iy += 1 if edge_x or iy == cy + ring else 2 * ring
    return best_k, best_d2, best_ix, best_iy


@njit(cache=True)
def nearest_distances(points: np.ndarray, ref: np.ndarray, meta: np.ndarray, start: np.ndarray,
                      order: np.ndarray, radius: float) -> np.ndarray:
    """Distance [m] from each point to its nearest reference point, exact up to ``radius``
    [m] (farther: a larger value or inf)."""
    reach = _reach(meta, radius)
    ordered = ref[order]
    out = np.empty(points.shape[0])
    for i in range(points.shape[0]):
        _, d2, _, _ = _nearest(points[i, 0], points[i, 1], ordered, meta, start, reach)
        out[i] = math.sqrt(d2)
    return out


@njit(cache=True)
def _all_above(h: np.ndarray, floor: float) -> bool:
    """Whether every eigenvalue of the symmetric 3 x 3 ``h`` is proven above ``floor``:
    the LDL^T factorization of ``h - (floor + margin) I`` has positive pivots. The margin
    (1e-9 of the trace) is far above the rounding of this factorization and of
    `np.linalg.eigh`'s eigenvalues (about 1e-15 of the norm), so where this says True
    the eigenvalues `np.linalg.eigh` computes are above ``floor`` too; False where it
    cannot tell."""
    shift = floor + 1e-9 * (abs(h[0, 0]) + abs(h[1, 1]) + abs(h[2, 2]))
    d0 = h[0, 0] - shift
    if not d0 > 0.0:
        return False
    l10 = h[1, 0] / d0
    l20 = h[2, 0] / d0
    d1 = h[1, 1] - shift - l10 * h[1, 0]
    if not d1 > 0.0:
        return False
    l21 = (h[2, 1] - l20 * h[1, 0]) / d1
    d2 = h[2, 2] - shift - l20 * h[2, 0] - l21 * l21 * d1
    return d2 > 0.0


@njit(cache=True)
def icp_solve(src: np.ndarray, ref: np.ndarray, nrm: np.ndarray, meta: np.ndarray,
              start: np.ndarray, order: np.ndarray, x0: np.ndarray, prior_mean: np.ndarray,
              prior_info: np.ndarray, gate_start: float, gate_end: float, gate_decay: float,
              kernel_m: float, sigma_m: float, max_iterations: int, tol_m: float,
              tol_rad: float, min_information: float,
              ) -> tuple[np.ndarray, np.ndarray, int, int, float, np.ndarray, np.ndarray]:
    """Robust point-to-line Gauss-Newton from ``x0``; see the module docstring.

    The correspondence gate shrinks from ``gate_start`` to ``gate_end`` [m] by the factor
    ``gate_decay`` per iteration; the solve stops once the gate is at its end and a step
    is below ``tol_m`` and ``tol_rad``. Degeneracy (solution remapping, Zhang, Kaess &
    Singh 2016): every iteration, along each eigenvector of the scan information whose
    eigenvalue is below ``min_information`` (e.g. a corridor's length, where only noise
    in the normals says anything) the pose is pinned to ``prior_mean``, and the other
    directions are solved given it; 0 turns this off. Returns ``(x, H_data, n_matched,
    iterations, mean_abs_residual, values, vectors)``; ``H_data`` is the information of
    the scan term alone (3 x 3), ``values`` (3,) and ``vectors`` (3 x 3, columns) its
    eigendecomposition (`np.linalg.eigh`; zeros when ``min_information`` is 0).
    """
    x = x0.copy()
    gate = gate_start
    h_data = np.zeros((3, 3))
    values = np.zeros(3)
    vectors = np.zeros((3, 3))
    matched = 0
    mean_abs = np.inf
    inv_s2 = 1.0 / (sigma_m * sigma_m)
    iterations = 0
    decomposed = False
    ordered = ref[order]  # the reference in cell order (see `_nearest`)
    normals = nrm[order]
    hint = np.full((src.shape[0], 3), -1, dtype=np.int64)  # each point's last match:
    # place, cell column and row (see `_nearest`)
    while iterations < max_iterations:
        iterations += 1
        c = math.cos(x[2])
        s = math.sin(x[2])
        h = np.zeros((3, 3))
        g = np.zeros(3)
        matched = 0
        abs_sum = 0.0
        gate2 = gate * gate
        reach = _reach(meta, gate)
        for i in range(src.shape[0]):
            px = c * src[i, 0] - s * src[i, 1]
            py = s * src[i, 0] + c * src[i, 1]
            qx = px + x[0]
            qy = py + x[1]
            k, d2, hint[i, 1], hint[i, 2] = _nearest(qx, qy, ordered, meta, start, reach,
                                                     gate2, hint[i, 0], hint[i, 1], hint[i, 2])
            hint[i, 0] = k
            if k < 0 or d2 > gate2:
                continue
            n0 = normals[k, 0]
            n1 = normals[k, 1]
            if n0 * (x[0] - ordered[k, 0]) + n1 * (x[1] - ordered[k, 1]) <= 0.0:
                continue  # the surface faces away from the sensor: seen from its other side
            r = n0 * (qx - ordered[k, 0]) + n1 * (qy - ordered[k, 1])
            u = r / kernel_m
            w = inv_s2 / (1.0 + u * u)
            j0 = n0
            j1 = n1
            j2 = -n0 * py + n1 * px
            h[0, 0] += w * j0 * j0
            h[0, 1] += w * j0 * j1
            h[0, 2] += w * j0 * j2
            h[1, 1] += w * j1 * j1
            h[1, 2] += w * j1 * j2
            h[2, 2] += w * j2 * j2
            g[0] += w * j0 * r
            g[1] += w * j1 * r
            g[2] += w * j2 * r
            matched += 1
            abs_sum += abs(r)
        h[1, 0] = h[0, 1]
        h[2, 0] = h[0, 2]
        h[2, 1] = h[1, 2]
        h_data = h.copy()
        mean_abs = abs_sum / matched if matched > 0 else np.inf
        d = x - prior_mean
        d[2] = math.atan2(math.sin(d[2]), math.cos(d[2]))
        h += prior_info
        g += prior_info @ d
        decomposed = min_information > 0.0 and not _all_above(h_data, min_information)
        if decomposed:  # (else no direction is below it: nothing to pin)
            values, vectors = np.linalg.eigh(h_data)
            for k in range(3):
                if values[k] < min_information:
                    v = vectors[:, k]
                    h += PIN_INFORMATION * np.outer(v, v)
                    g += PIN_INFORMATION * v * (v @ d)
        if matched < 3 and prior_info[0, 0] <= 0.0:
            break
        damping = 1e-9 * (h[0, 0] + h[1, 1] + h[2, 2] + 1.0)  # keeps a degenerate h invertible
        step = -np.linalg.solve(h + damping * np.eye(3), g)
        x += step
        at_end = gate <= gate_end
        gate = max(gate_end, gate * gate_decay)
        if at_end and math.hypot(step[0], step[1]) < tol_m and abs(step[2]) < tol_rad:
            break
    if min_information > 0.0 and not decomposed:
        values, vectors = np.linalg.eigh(h_data)
    x[2] = math.atan2(math.sin(x[2]), math.cos(x[2]))
    return x, h_data, matched, iterations, mean_abs, values, vectors


@njit(cache=True)
def first_in_cell(points: np.ndarray, cell: float) -> np.ndarray:
    """Mask (N,) of the first point of ``points`` (N, 2) in each ``cell`` [m] square."""
    n = points.shape[0]
    keep = np.zeros(n, dtype=np.bool_)
    seen = dict()
    for i in range(n):
        key = (int(math.floor(points[i, 0] / cell)), int(math.floor(points[i, 1] / cell)))
        if key not in seen:
            seen[key] = 1
            keep[i] = True
    return keep
