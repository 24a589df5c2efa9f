"""A log-odds occupancy grid built from laser scans, optionally seeded with a known map.

Each valid return within ``max_range`` marks its end cell occupied and the cells its beam
crossed free *now* (log-odds at most the miss value, whatever they held), so the cells a
walking person left are freed by the first beam that sees through them. A ``sticky``
grid keeps walls: the cells hit in several steps that nothing moved into fade instead,
and a beam clears none of the cells within 1.5 cells (perpendicular) of the surface it
hits, whose incidence the neighbouring returns give, since a beam at a grazing angle
runs through the free part of that surface's cells; a beam with no
return (or a farther one) clears the cells along it up to ``max_range`` (clipped to the
grid). Far returns are left out because a small heading error of the pose moves them most.
A hit on a cell that had been seen free at least twice, with no unseen neighbour and no
occupied neighbour other than moving ones, is something that moved in (a wall cell that a
grazing beam cleared has unseen cells behind it; a walking person's next cell has seen-free
or moving neighbours; log-odds are exactly 0 only where no beam ever came): the grid remembers the
scan that flagged it, and `OccupancyGrid.moving` gives the occupied cells flagged within
the last ``moving_memory`` scans (the people, where they are now). Cells of a known
map (wall segments) are a static layer that stays occupied. Unseen cells count as free
(optimistic planning). The ray traversal is a numba kernel: it runs once per scan over
every beam.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from corridor_env.geometry import Pose2D, Scan

__all__ = ["OccupancyGrid", "as_segments"]

_HIT, _MISS, _LOW, _HIGH = 0.9, -0.4, -2.0, 3.5  # log-odds update and clamp
_SEEN_FREE = 2.0 * _MISS  # a cell at or below this log-odds was seen free at least twice
_STICKY_HITS = 4  # [steps] a cell hit in this many steps is a wall to a sticky grid
_SURFACE_CELLS = 1.5  # [cells] a beam clears nothing this near (perpendicular) to the surface it hits
_SURFACE_GAP = 0.35  # [m per m of range] neighbouring returns this near lie on one surface
# (down to ~3 deg of incidence at 1 deg beams)


@njit(cache=True)
def _moved_in(logodds, flagged_at, recent, row, col):
    """Whether a hit on (row, col) is something that moved in: the cell was seen free, no
    neighbour is unseen (a wall or box has unseen cells behind or inside it; a person walks
    into space seen free all round), and every occupied neighbour is itself moving."""
    if logodds[row, col] > _SEEN_FREE:
        return False
    ny, nx = logodds.shape
    for r in range(max(0, row - 1), min(ny, row + 2)):
        for c in range(max(0, col - 1), min(nx, col + 2)):
            value = logodds[r, c]
            if value == 0.0 or (value > 0.0 and flagged_at[r, c] <= recent):
                return False
    return True


@njit(cache=True)
def _surface_margin(ranges, cos_a, sin_a, i, range_min, range_max, resolution):
    """The length [m] at the end of beam ``i`` that runs within ``_SURFACE_CELLS`` cells of
    the surface it hits: ``_SURFACE_CELLS * resolution / sin(incidence)``, the incidence
    the angle between the beam and the line through its neighbours' returns (on the same
    surface: within ``_SURFACE_GAP`` times the range of the return); capped at the range. Without a
    neighbour on the surface, a head-on hit (one cell)."""
    n = ranges.shape[0]
    r = ranges[i]
    px, py = r * cos_a[i], r * sin_a[i]
    ax, ay, bx, by = px, py, px, py
    found = 0
    for j in (i - 1, i + 1):
        if j < 0 or j >= n:
            continue
        q = ranges[j]
        if not (q >= range_min and q <= range_max):
            continue
        qx, qy = q * cos_a[j], q * sin_a[j]
        if math.hypot(qx - px, qy - py) > _SURFACE_GAP * r:
            continue
        if j < i:
            ax, ay = qx, qy
        else:
            bx, by = qx, qy
        found += 1
    tx, ty = bx - ax, by - ay
    norm = math.hypot(tx, ty)
    if found == 0 or norm <= 0.0:
        return _SURFACE_CELLS * resolution
    # |sin| of the angle between the beam (cos_a, sin_a) and the surface tangent
    sine = abs(cos_a[i] * ty - sin_a[i] * tx) / norm
    return min(r, _SURFACE_CELLS * resolution / max(sine, 1e-3))


@njit(cache=True)
def _insert_rays(logodds, flagged_at, streak, last_hit, last_miss, hits, sticky, stamp, scan_index,
                 memory, origin_x, origin_y, resolution, x, y, theta, ranges, cos_a, sin_a,
                 range_min, range_max, max_range):
    """One scan into the grid in three passes over the beams: flag the hit cells where
    something moved in (`_moved_in`), clear the cells the beams crossed (they are free
    now, whatever they held), then mark the hit cells occupied (a hit wins over a grazing
    beam of the same scan)."""
    ny, nx = logodds.shape
    c, s = math.cos(theta), math.sin(theta)
    step = 0.5 * resolution
    n = ranges.shape[0]
    end_row = np.full(n, -1, dtype=np.int64)
    end_col = np.full(n, -1, dtype=np.int64)
    for stage in range(3):
        for i in range(n):
            r = ranges[i]
            valid = r >= range_min and r <= range_max
            if not valid and not r > range_max:  # nan and too-close readings say nothing
                continue
            hit = valid and r <= max_range
            dx, dy = c * cos_a[i] - s * sin_a[i], s * cos_a[i] + c * sin_a[i]
            if stage == 0:
                if hit:
                    col = int(math.floor((x + r * dx - origin_x) / resolution))
                    row = int(math.floor((y + r * dy - origin_y) / resolution))
                    if 0 <= col < nx and 0 <= row < ny:
                        end_row[i], end_col[i] = row, col
                        if _moved_in(logodds, flagged_at, scan_index - memory, row, col):
                            flagged_at[row, col] = scan_index
            elif stage == 1:
                # a return on a surface seen at a grazing angle: the beam runs within a
                # cell of that surface over its last res / sin(incidence), through the
                # free sliver of the surface's own cells; it clears none of them there
                keep = _surface_margin(ranges, cos_a, sin_a, i, range_min, range_max,
                                       resolution) if valid and sticky else 0.0
                length = r - keep if hit else min(range_max, max_range, r - keep)
                last = -1
                for k in range(int(length / step)):
                    col = int(math.floor((x + k * step * dx - origin_x) / resolution))
                    row = int(math.floor((y + k * step * dy - origin_y) / resolution))
                    if col < 0 or row < 0 or col >= nx or row >= ny:
                        break
                    if (col == end_col[i] and row == end_row[i]) or row * nx + col == last:
                        continue
                    last = row * nx + col
                    value = logodds[row, col]
                    if sticky and value > 0.0 and hits[row, col] >= _STICKY_HITS \
                            and flagged_at[row, col] <= scan_index - memory:
                        if last_miss[row, col] != scan_index:  # a wall fades, once a scan
                            last_miss[row, col] = scan_index
                            logodds[row, col] = max(_LOW, value + _MISS)
                    else:
                        logodds[row, col] = max(_LOW, min(value + _MISS, _MISS))
                    if not hit or k * step < r - 2.0 * resolution:
                        streak[row, col] = 0  # seen through, not just grazed near the end
            elif end_row[i] >= 0:
                row, col = end_row[i], end_col[i]
                logodds[row, col] = min(_HIGH, max(logodds[row, col], 0.0) + _HIT)
                if last_hit[row, col] != stamp:  # once per step, however many beams
                    last_hit[row, col] = stamp
                    streak[row, col] += 1
                    hits[row, col] += 1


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
    ``resolution`` [m]; row index follows y, column index follows x. ``moving_memory``
    [scans]: how long a cell flagged as moved-in counts as moving. ``sticky``: a beam
    clears no cell near the surface it hits (see the module docstring), and an
    occupied cell hit in ``_STICKY_HITS`` steps or more that nothing moved into (a wall,
    a box) is not freed at once by a beam through it but fades by the miss value, once
    a step (a beam past a corner or along a wall crosses the free part of the wall's
    cells); moving cells and those hit a step or two (a person's trail) are freed at
    once."""

    def __init__(self, extent: tuple[float, float, float, float], resolution: float,
                 moving_memory: int = 10, sticky: bool = False) -> None:
        xmin, ymin, xmax, ymax = (float(v) for v in extent)
        if not (resolution > 0 and xmax > xmin and ymax > ymin):
            raise ValueError(f"an occupancy grid needs xmax > xmin, ymax > ymin and a positive "
                             f"resolution, got extent {extent}, resolution {resolution}")
        self.origin = (xmin, ymin)
        self.resolution = float(resolution)
        shape = (math.ceil((ymax - ymin) / resolution), math.ceil((xmax - xmin) / resolution))
        self.logodds = np.zeros(shape)
        self.static = np.zeros(shape, dtype=bool)
        self.flagged_at = np.full(shape, -(2**62), dtype=np.int64)  # scan that saw it move in
        self.streak = np.zeros(shape, dtype=np.int64)  # steps hit since last seen through
        self._last_hit = np.full(shape, -1, dtype=np.int64)  # step of the latest hit
        self._last_miss = np.full(shape, -1, dtype=np.int64)  # step of the latest fade
        self.hits = np.zeros(shape, dtype=np.int64)  # steps in which the cell was hit
        self.sticky = bool(sticky)
        self._steps = 0  # steps begun (the scans of one step share one)
        self.scans = 0  # scans inserted so far
        self.moving_memory = int(moving_memory)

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
                    max_range: float = math.inf, new_step: bool = True) -> None:
        """Update the grid with ``scan`` taken from world pose ``sensor``; ``cos_a``/``sin_a``
        are the cosines/sines of the scan's beam angles; returns beyond ``max_range`` [m]
        only clear. ``new_step``: this scan starts a new step of the memory (False for
        the other scanners of the same step, so ``moving_memory`` counts steps)."""
        self.scans += bool(new_step)
        self._steps += bool(new_step)
        _insert_rays(self.logodds, self.flagged_at, self.streak, self._last_hit, self._last_miss,
                     self.hits, self.sticky, self._steps,
                     self.scans, self.moving_memory,
                     self.origin[0], self.origin[1],
                     self.resolution, sensor.x, sensor.y, sensor.theta, scan.ranges, cos_a, sin_a,
                     scan.range_min, scan.range_max, float(max_range))

    def forget_scans(self) -> None:
        """Drop everything learnt from scans (the known walls stay)."""
        self.logodds[:] = 0.0
        self.flagged_at[:] = -(2**62)
        self.streak[:] = 0
        self.hits[:] = 0

    def occupied(self) -> NDArray[np.bool_]:
        """Cells believed occupied (seen as hits more than as misses, or a known wall)."""
        return self.static | (self.logodds > 0.0)

    def moving(self, window: tuple[slice, slice] = (slice(None), slice(None))
               ) -> NDArray[np.bool_]:
        """Occupied cells where something moved in within the last ``moving_memory`` scans
        (in the ``window`` (rows, columns) of the grid)."""
        recent = self.flagged_at[window] > self.scans - self.moving_memory
        return (self.logodds[window] > 0.0) & recent

    def cells_of(self, points: NDArray[np.float64]
                 ) -> tuple[NDArray[np.bool_], NDArray[np.int64], NDArray[np.int64]]:
        """For world points (M, 2) [m]: whether each lies in the grid, and the rows and
        columns of those that do."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        cols = np.floor((pts[:, 0] - self.origin[0]) / self.resolution).astype(np.int64)
        rows = np.floor((pts[:, 1] - self.origin[1]) / self.resolution).astype(np.int64)
        inside = (rows >= 0) & (rows < self.shape[0]) & (cols >= 0) & (cols < self.shape[1])
        return inside, rows[inside], cols[inside]

    def settled_at(self, points: NDArray[np.float64], steps: int = 3) -> NDArray[np.bool_]:
        """Whether each world point (M, 2) [m] lies on a known wall cell or on one hit in
        at least ``steps`` steps since a beam last saw through it: something that has
        stood there a while (a walking person's cells are hit a step or two, then seen
        through or left behind). Points outside the grid are not settled."""
        inside, r, c = self.cells_of(points)
        out = np.zeros(inside.size, dtype=bool)
        out[inside] = self.static[r, c] | (self.streak[r, c] >= steps)
        return out

    def release(self, points: NDArray[np.float64]) -> None:
        """Forget the hits on the cells of world points (M, 2) [m] (a walking person's
        returns, someone else's business than the grid's): the cells are no longer
        occupied, and their hit counts start again, so they neither become walls nor
        stay behind where no beam sees them again."""
        inside, r, c = self.cells_of(points)
        self.logodds[r, c] = np.minimum(self.logodds[r, c], 0.0)
        self.streak[r, c] = 0
        self.hits[r, c] = 0

    def occupied_at(self, points: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Whether each world point (M, 2) [m] lies on an occupied cell (`occupied`);
        points outside the grid are not."""
        inside, r, c = self.cells_of(points)
        out = np.zeros(inside.size, dtype=bool)
        out[inside] = self.static[r, c] | (self.logodds[r, c] > 0.0)
        return out

    def static_cells(self, x: float, y: float, reach: float) -> NDArray[np.float64]:
        """Centres (K, 2) [m] of the occupied, not moving cells within the square of half
        side ``reach`` [m] around (x, y): what the grid remembers of the walls nearby."""
        res, (ny, nx) = self.resolution, self.shape
        row0 = max(0, math.floor((y - reach - self.origin[1]) / res))
        col0 = max(0, math.floor((x - reach - self.origin[0]) / res))
        row1 = min(ny, math.floor((y + reach - self.origin[1]) / res) + 1)
        col1 = min(nx, math.floor((x + reach - self.origin[0]) / res) + 1)
        if row1 <= row0 or col1 <= col0:
            return np.zeros((0, 2))
        window = (slice(row0, row1), slice(col0, col1))
        keep = (self.static[window] | (self.logodds[window] > 0.0)) & ~self.moving(window)
        rows, cols = np.nonzero(keep)
        return np.column_stack([self.origin[0] + (cols + col0 + 0.5) * res,
                                self.origin[1] + (rows + row0 + 0.5) * res])
