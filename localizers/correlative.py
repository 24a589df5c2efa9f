"""Global scan-to-submap matching with no initial guess: a correlative search with branch
and bound over a precomputed max-pooled pyramid (Olson 2009; Hess et al. 2016,
Cartographer's loop-closure search).

The submap's points become a likelihood grid at ``resolution`` [m]: each cell holds
``exp(-d^2 / 2 sigma^2)`` of its distance ``d`` to the nearest submap point (0 beyond
``3 sigma``). A pose's score is the mean grid value under the scan's points (0 outside
the grid), in [0, 1]. `Search` searches every pose in a window (translations on the grid's
cells, rotations at the step that moves the farthest point by one cell) and finds the
best one exactly (`Search`), without scoring every pose: level ``h`` of the pyramid holds, in cell
``(i, j)``, the maximum of the grid over cells ``i..i + 2^h - 1``, ``j..j + 2^h - 1``, so
scoring a block of ``2^h x 2^h`` translations on level ``h`` bounds every score in it
from above; blocks that cannot beat the best score found so far are never refined.

Also returned: the best score among the poses at least ``exclusion_m`` from the winner
(the runner-up peak), which tells an unambiguous match (a junction, a room) from one
that repeated structure could have given (identical corridors, a corridor's length).

Kernels written with numba (``@njit(cache=True)``): the search runs inside a localizer's
update, which must stay within a few milliseconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from localizers.icp_core import first_in_cell

__all__ = ["LikelihoodPyramid", "MatchResult", "Search", "likelihood_grid", "likelihood_pyramid",
           "max_pyramid", "thin_points"]


@dataclass(frozen=True)
class LikelihoodPyramid:
    """Levels (L, H, W) float32 of max-pooled likelihood grids; cell ``(row, col)`` of
    level 0 covers ``origin + (col, row) * resolution`` [m]."""

    levels: np.ndarray
    origin: np.ndarray
    resolution: float


@dataclass(frozen=True)
class MatchResult:
    """Best pose ``(x, y, theta)`` in the submap frame, its ``score`` and the best
    ``runner_up`` score at least the exclusion distance from it (0 when none)."""

    pose: np.ndarray
    score: float
    runner_up: float


def thin_points(points: np.ndarray, cell: float) -> np.ndarray:
    """The first point of ``points`` (N, 2) in each ``cell`` [m] square, in input order
    (a voxel filter that keeps the scan's beam order)."""
    return points[first_in_cell(points, cell)]


@njit(cache=True)
def _rasterize(points: np.ndarray, min_x: float, min_y: float, resolution: float,
               rows: int, cols: int, sigma: float) -> np.ndarray:
    grid = np.zeros((rows, cols), dtype=np.float32)
    reach = int(math.ceil(3.0 * sigma / resolution))
    inv = 1.0 / (2.0 * sigma * sigma)
    for k in range(points.shape[0]):
        fc = (points[k, 0] - min_x) / resolution
        fr = (points[k, 1] - min_y) / resolution
        c0 = int(math.floor(fc))
        r0 = int(math.floor(fr))
        for r in range(max(r0 - reach, 0), min(r0 + reach + 1, rows)):
            dy = (r + 0.5 - fr) * resolution
            for c in range(max(c0 - reach, 0), min(c0 + reach + 1, cols)):
                dx = (c + 0.5 - fc) * resolution
                v = math.exp(-(dx * dx + dy * dy) * inv)
                if v > grid[r, c]:
                    grid[r, c] = v
    return grid


@njit(cache=True)
def _pyramid(grid: np.ndarray, depth: int) -> np.ndarray:
    rows, cols = grid.shape
    out = np.zeros((depth + 1, rows, cols), dtype=np.float32)
    out[0] = grid
    for h in range(1, depth + 1):
        w = 1 << (h - 1)
        prev = out[h - 1]
        cur = out[h]
        for r in range(rows):
            for c in range(cols):
                v = prev[r, c]
                if c + w < cols and prev[r, c + w] > v:
                    v = prev[r, c + w]
                if r + w < rows:
                    if prev[r + w, c] > v:
                        v = prev[r + w, c]
                    if c + w < cols and prev[r + w, c + w] > v:
                        v = prev[r + w, c + w]
                cur[r, c] = v
    return out


def likelihood_grid(points: np.ndarray, resolution: float, sigma: float,
                    bounds: tuple[float, float, float, float] | None = None,
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The likelihood grid (H, W) float32 over ``points`` (M >= 1, 2) [m] and its origin
    [m]: it covers the points' extent plus ``3 sigma``, cut to ``bounds`` (min_x, min_y,
    max_x, max_y) [m] when given (where the scan's points can land)."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    pad = 3.0 * sigma
    lo = pts.min(axis=0) - pad
    hi = pts.max(axis=0) + pad
    if bounds is not None:
        lo = np.maximum(lo, bounds[:2])
        hi = np.maximum(np.minimum(hi, bounds[2:]), lo)
    cols = int(math.ceil((hi[0] - lo[0]) / resolution)) + 1
    rows = int(math.ceil((hi[1] - lo[1]) / resolution)) + 1
    return _rasterize(pts, lo[0], lo[1], resolution, rows, cols, sigma), lo


def max_pyramid(grid: np.ndarray, depth: int) -> np.ndarray:
    """Levels (depth + 1, H, W) of ``grid``: level h holds in (row, col) the maximum over
    rows row..row + 2^h - 1 and cols col..col + 2^h - 1 of the grid."""
    return _pyramid(grid, depth)


def likelihood_pyramid(points: np.ndarray, resolution: float, sigma: float, depth: int,
                       bounds: tuple[float, float, float, float] | None = None,
                       ) -> LikelihoodPyramid:
    """`likelihood_grid` and its `max_pyramid` of ``depth`` + 1 levels."""
    grid, origin = likelihood_grid(points, resolution, sigma, bounds)
    return LikelihoodPyramid(max_pyramid(grid, depth), origin, resolution)


@njit(cache=True)
def _score(level: np.ndarray, size: int, cells: np.ndarray, a: int, dc: int, dr: int) -> float:
    """Mean of ``level`` (blocks of ``size`` cells) under the points of rotation ``a``
    shifted by (dc, dr) cells. A block reaching into the grid from below or the left is
    read at the grid's first row or column, which covers its part inside the grid, so
    the bound holds without padding."""
    rows, cols = level.shape
    total = 0.0
    n = cells.shape[1]
    for k in range(n):
        c = cells[a, k, 0] + dc
        r = cells[a, k, 1] + dr
        if -size < c < 0:
            c = 0
        if -size < r < 0:
            r = 0
        if 0 <= r < rows and 0 <= c < cols:
            total += level[r, c]
    return total / n


@njit(cache=True)
def _search(levels: np.ndarray, cells: np.ndarray, reach: int, min_score: float,
            exclude_cells: float, best_a: int, best_c: int, best_r: int,
            ) -> tuple[float, int, int, int]:
    """Branch and bound over rotations x translations (-reach..reach cells); with
    ``best_a >= 0`` only poses at least ``exclude_cells`` (translation) from that winner
    count (the runner-up search). Returns (score, rotation, dc, dr)."""
    depth = levels.shape[0] - 1
    top = 1 << depth
    n_rot = cells.shape[0]
    # a stack of (score, level, rotation, dc, dr); children pushed worst first
    cap = 64 + n_rot * ((2 * reach) // top + 2) ** 2 + 4 * depth * 64
    st_s = np.empty(cap)
    st_i = np.empty((cap, 4), dtype=np.int64)
    n_top = 0
    for a in range(n_rot):
        dc = -reach
        while dc <= reach:
            dr = -reach
            while dr <= reach:
                st_s[n_top] = _score(levels[depth], top, cells, a, dc, dr)
                st_i[n_top, 0] = depth
                st_i[n_top, 1] = a
                st_i[n_top, 2] = dc
                st_i[n_top, 3] = dr
                n_top += 1
                dr += top
            dc += top
    order = np.argsort(st_s[:n_top])  # ascending: the best is popped first
    s_sorted = st_s[:n_top][order].copy()
    i_sorted = st_i[:n_top][order].copy()
    sp = n_top
    st_s[:n_top] = s_sorted
    st_i[:n_top] = i_sorted
    best = min_score
    out_a, out_c, out_r = -1, 0, 0
    ex2 = exclude_cells * exclude_cells
    child_s = np.empty(4)
    child_i = np.empty((4, 4), dtype=np.int64)
    while sp > 0:
        sp -= 1
        s = st_s[sp]
        if s <= best:
            continue
        h, a, dc, dr = st_i[sp, 0], st_i[sp, 1], st_i[sp, 2], st_i[sp, 3]
        size = 1 << h
        if best_a >= 0:  # skip blocks entirely inside the winner's exclusion disc
            fx = max(abs(best_c - dc), abs(best_c - (dc + size - 1)))
            fy = max(abs(best_r - dr), abs(best_r - (dr + size - 1)))
            if fx * fx + fy * fy < ex2:
                continue
        if h == 0:
            if best_a >= 0:
                ddc, ddr = dc - best_c, dr - best_r
                if ddc * ddc + ddr * ddr < ex2:
                    continue
            best = s
            out_a, out_c, out_r = a, dc, dr
            continue
        half = size >> 1
        m = 0
        for oc in (0, half):
            for orr in (0, half):
                if dc + oc > reach or dr + orr > reach:
                    continue
                cs = _score(levels[h - 1], half, cells, a, dc + oc, dr + orr)
                if cs > best:
                    child_s[m] = cs
                    child_i[m, 0] = h - 1
                    child_i[m, 1] = a
                    child_i[m, 2] = dc + oc
                    child_i[m, 3] = dr + orr
                    m += 1
        idx = np.argsort(child_s[:m])
        for q in range(m):
            if sp >= cap:
                break
            st_s[sp] = child_s[idx[q]]
            st_i[sp] = child_i[idx[q]]
            sp += 1
    return best, out_a, out_c, out_r


@njit(cache=True)
def _cells(points: np.ndarray, angles: np.ndarray, cx: float, cy: float, min_x: float,
           min_y: float, resolution: float) -> np.ndarray:
    """Cell (col, row) of every point rotated by each angle and placed at (cx, cy)."""
    out = np.empty((angles.size, points.shape[0], 2), dtype=np.int64)
    for a in range(angles.size):
        c = math.cos(angles[a])
        s = math.sin(angles[a])
        for k in range(points.shape[0]):
            x = c * points[k, 0] - s * points[k, 1] + cx
            y = s * points[k, 0] + c * points[k, 1] + cy
            out[a, k, 0] = int(math.floor((x - min_x) / resolution))
            out[a, k, 1] = int(math.floor((y - min_y) / resolution))
    return out


class Search:
    """The best pose of the scan ``points`` (N >= 1, 2, its own frame) on ``pyramid``
    within ``linear_window_m`` [m] (each axis) and ``angular_window_rad`` [rad] of
    ``center`` (x, y, theta), scoring above ``min_score``, then the runner-up at least
    ``exclusion_m`` [m] from it, looked for only above ``runner_up_floor`` times the best
    score (``runner_up`` stays 0 when none is that good); `step` searches ``rotations_per_step`` rotations at a
    time, so the work can be spread over several calls (the result is the same however
    it is split). The pyramid's margin must cover the window."""

    def __init__(self, pyramid: LikelihoodPyramid, points: np.ndarray, center: np.ndarray,
                 linear_window_m: float, angular_window_rad: float, min_score: float,
                 exclusion_m: float, rotations_per_step: int,
                 runner_up_floor: float = 0.0) -> None:
        res = pyramid.resolution
        self._pyramid = pyramid
        self._points = np.ascontiguousarray(points, dtype=np.float64)
        self._center = np.asarray(center, dtype=np.float64)
        self._reach = int(math.ceil(linear_window_m / res))
        far = float(np.max(np.hypot(self._points[:, 0], self._points[:, 1])))
        step = math.acos(max(-1.0, 1.0 - res * res / (2.0 * max(far, res) ** 2)))
        n_half = int(math.ceil(min(angular_window_rad, math.pi) / step))
        angles = self._center[2] + step * np.arange(-n_half, n_half + 1)
        self._angles = angles[angles < self._center[2] + math.pi]
        self._exclusion = exclusion_m / res
        self._per_step = rotations_per_step
        self._next = 0
        self._runner_phase = False
        self.best = (min_score, -1, 0, 0)  # score, rotation, dc, dr
        self.runner_up = 0.0
        self._floor = runner_up_floor

    @property
    def angles(self) -> np.ndarray:
        """The rotations searched [rad]."""
        return self._angles

    @property
    def done(self) -> bool:
        """Whether both searches are complete."""
        return self._runner_phase and self._next >= self._angles.size

    def step(self) -> bool:
        """Search the next rotations; True once `done`."""
        if self.done:
            return True
        lo, hi = self._next, min(self._next + self._per_step, self._angles.size)
        pyr = self._pyramid
        cells = _cells(self._points, self._angles[lo:hi], float(self._center[0]),
                       float(self._center[1]), float(pyr.origin[0]), float(pyr.origin[1]),
                       pyr.resolution)
        if not self._runner_phase:
            score, a, dc, dr = _search(pyr.levels, cells, self._reach, self.best[0], 0.0,
                                       -1, 0, 0)
            if a >= 0:
                self.best = (score, lo + a, dc, dr)
        else:
            _, a_best, c_best, r_best = self.best
            floor = max(self.runner_up, self._floor * self.best[0])
            score, a, *_ = _search(pyr.levels, cells, self._reach, floor, self._exclusion,
                                   a_best, c_best, r_best)
            if a >= 0:
                self.runner_up = score
        self._next = hi
        if self._next >= self._angles.size and not self._runner_phase:
            self._next = 0
            self._runner_phase = True
            if self.best[1] < 0:  # nothing above min_score: no runner-up to look for
                self._next = self._angles.size
        return self.done

    def result(self) -> MatchResult | None:
        """The match once `done`; None when no pose scored above ``min_score``."""
        if not self.done:
            raise RuntimeError("Search.result called before the search finished")
        score, a, dc, dr = self.best
        if a < 0:
            return None
        res = self._pyramid.resolution
        theta = float(self._angles[a])
        pose = np.array([self._center[0] + dc * res, self._center[1] + dr * res,
                         math.atan2(math.sin(theta), math.cos(theta))])
        return MatchResult(pose=pose, score=float(score), runner_up=float(self.runner_up))
