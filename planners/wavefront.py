"""A planner without local minima: a wavefront navigation function on an occupancy grid.

The robot's scans (and, when the caller gives one, the scenario's wall segments) build an
occupancy grid (`planners.occupancy`). Cells closer than ``robot_radius`` to an occupied
cell are impassable; cells within ``clearance`` cost more, so paths keep off the walls.
A Dijkstra wavefront from the goal over the 8-connected free cells gives every cell its
cost-to-go: a navigation function whose only minimum is the goal, so following it
downhill cannot get trapped the way the potential field does in a dead end. The path is
the steepest descent from the robot's cell; the command steers toward the path point
``lookahead`` ahead (pure pursuit). Unseen cells count as free, so the plan is
optimistic and is recomputed as the scans reveal more. The wavefront and the descent are
the project's own numba kernels (Dijkstra with an indexed binary heap over the grid).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.ndimage import distance_transform_edt

from corridor_env.config import require_non_negative, require_positive, require_range
from corridor_env.geometry import Pose2D, Scan
from planners.base import Command, Planner, PlannerParams, require_count
from planners.occupancy import OccupancyGrid, as_segments
from planners.progress import ProgressMonitor
from planners.scan_points import ScanProjector

__all__ = ["WavefrontParams", "WavefrontPlanner", "navigation_function", "descend"]

_SLACK_M = 3.0  # [m] the wavefront runs this far (in free-cell cost) past the robot's cell
_DR = np.array([-1, -1, -1, 0, 0, 1, 1, 1])
_DC = np.array([-1, 0, 1, -1, 1, -1, 0, 1])


@njit(cache=True)
def _sift_up(keys, heap, where, i):
    item = heap[i]
    while i > 0:
        parent = (i - 1) // 2
        if keys[heap[parent]] <= keys[item]:
            break
        heap[i] = heap[parent]
        where[heap[i]] = i
        i = parent
    heap[i] = item
    where[item] = i


@njit(cache=True)
def _pop_min(keys, heap, where, n):
    top = heap[0]
    where[top] = -2  # settled
    n -= 1
    if n > 0:
        item, i = heap[n], 0
        while True:
            child = 2 * i + 1
            if child >= n:
                break
            if child + 1 < n and keys[heap[child + 1]] < keys[heap[child]]:
                child += 1
            if keys[heap[child]] >= keys[item]:
                break
            heap[i] = heap[child]
            where[heap[i]] = i
            i = child
        heap[i] = item
        where[item] = i
    return top, n


@njit(cache=True)
def navigation_function(cost, blocked, goal_row, goal_col, stop_row=-1, stop_col=-1, slack=0.0):
    """Cost-to-go [cells] from every cell to the goal over 8-connected unblocked cells
    (no corner cutting); a step costs its length times the mean cost of its two cells.
    Unreachable cells are ``inf``.

    With a stop cell (the robot's), the wavefront ends once every cell up to the stop
    cell's cost plus ``slack`` is final: the descent from there only visits cheaper cells,
    so it is the same, and far-away parts of the grid are not expanded. Dijkstra with an
    indexed binary heap (decrease-key), one entry per cell."""
    ny, nx = cost.shape
    dist = np.full(ny * nx, np.inf)
    heap = np.empty(ny * nx, dtype=np.int64)
    where = np.full(ny * nx, -1, dtype=np.int64)  # heap slot, -1 never queued, -2 settled
    flat_cost, flat_blocked = cost.ravel(), blocked.ravel()
    goal = goal_row * nx + goal_col
    dist[goal] = 0.0
    heap[0], where[goal], n = goal, 0, 1
    stop = stop_row * nx + stop_col if stop_row >= 0 else -1
    bound = np.inf
    while n > 0:
        index, n = _pop_min(dist, heap, where, n)
        d = dist[index]
        if d > bound:
            break
        if index == stop:
            bound = d + slack
        row, col = index // nx, index % nx
        for k in range(8):
            r, c = row + _DR[k], col + _DC[k]
            if r < 0 or c < 0 or r >= ny or c >= nx:
                continue
            j = r * nx + c
            if flat_blocked[j] or where[j] == -2:
                continue
            diagonal = _DR[k] != 0 and _DC[k] != 0
            if diagonal and (flat_blocked[row * nx + c] or flat_blocked[r * nx + col]):
                continue
            nd = d + (math.sqrt(2.0) if diagonal else 1.0) * 0.5 * (flat_cost[index] + flat_cost[j])
            if nd < dist[j]:
                dist[j] = nd
                if where[j] == -1:
                    heap[n], where[j] = j, n
                    n += 1
                _sift_up(dist, heap, where, where[j])
    return dist.reshape(ny, nx)


@njit(cache=True)
def descend(dist, row, col):
    """The cells (K, 2) of the steepest descent of ``dist`` from (row, col) to its minimum."""
    ny, nx = dist.shape
    out = np.empty((ny * nx, 2), dtype=np.int64)
    n = 0
    while True:
        out[n, 0], out[n, 1] = row, col
        n += 1
        best, best_r, best_c = dist[row, col], -1, -1
        for k in range(8):
            r, c = row + _DR[k], col + _DC[k]
            if 0 <= r < ny and 0 <= c < nx and dist[r, c] < best:
                if _DR[k] != 0 and _DC[k] != 0 and (
                    math.isinf(dist[row, c]) or math.isinf(dist[r, col])
                ):
                    continue
                best, best_r, best_c = dist[r, c], r, c
        if best_r < 0 or n == ny * nx:
            return out[:n]
        row, col = best_r, best_c


@dataclass(frozen=True)
class WavefrontParams(PlannerParams):
    """Wavefront planner parameters (SI units).

    ``resolution`` [m]: grid cell size; cells nearer than ``robot_radius`` [m] to an
    obstacle are impassable. ``max_range`` [m]: returns farther than this only clear
    cells. ``clearance`` [m] and ``clearance_weight``: within ``clearance`` of an
    obstacle a cell costs up to ``1 + clearance_weight`` times a free one, and the
    commanded speed falls linearly from ``max_speed`` at ``clearance`` to
    ``min_speed_ratio * max_speed`` at ``robot_radius``. ``lookahead`` [m]: distance
    along the path to the steering target. ``margin`` [m]: the grid covers the start, the goal and the map plus this much, unless
    ``extent`` ``(xmin, ymin, xmax, ymax)`` [m] is given. ``walls``: known wall segments
    ``((x0, y0), (x1, y1))`` [m] (the scenario map), optional. ``use_scans``: update the
    grid from the scans. ``replan_every`` [plan calls]: how often the wavefront is
    recomputed (also whenever the robot's cell is unreachable). ``progress_window``,
    ``min_progress``, ``max_reversals``: the `ProgressMonitor` tests.
    """

    resolution: float = 0.1
    max_range: float = 8.0
    clearance: float = 0.7
    clearance_weight: float = 4.0
    min_speed_ratio: float = 0.4
    lookahead: float = 0.6
    margin: float = 4.0
    extent: tuple[float, float, float, float] | None = None
    walls: tuple = ()
    use_scans: bool = True
    replan_every: int = 5
    progress_window: int = 250
    min_progress: float = 0.1
    max_reversals: int = 40

    def __post_init__(self) -> None:
        super().__post_init__()
        require_positive(self, "resolution", "max_range", "lookahead", "margin", "min_progress")
        require_range(self, "min_speed_ratio", 0.0, 1.0)
        require_non_negative(self, "clearance", "clearance_weight")
        require_count(self, "replan_every", "progress_window", "max_reversals")
        segments = as_segments(self.walls, "WavefrontParams.walls")
        object.__setattr__(self, "walls", tuple(tuple(map(tuple, s)) for s in segments.tolist()))
        if self.extent is not None:
            ext = tuple(float(v) for v in self.extent)
            if len(ext) != 4 or not (ext[2] > ext[0] and ext[3] > ext[1]):
                raise ValueError(
                    f"WavefrontParams.extent must be (xmin, ymin, xmax, ymax) with max > min, "
                    f"got {self.extent!r}"
                )
            object.__setattr__(self, "extent", ext)
        if not self.use_scans and len(self.walls) == 0:
            raise ValueError("WavefrontParams: use_scans=False needs walls (a map to plan on)")


class WavefrontPlanner(Planner):
    """Follows the steepest descent of a wavefront navigation function (no local minima)."""

    name = "wavefront"
    Params = WavefrontParams

    def __init__(self, **params: object) -> None:
        super().__init__(**params)
        p = self.params
        self._walls = as_segments(p.walls)
        self._project = ScanProjector()
        self._monitor = ProgressMonitor(p.progress_window, p.min_progress, p.max_reversals)
        self.grid: OccupancyGrid | None = None
        self._dist: np.ndarray | None = None
        self._free_distance: np.ndarray | None = None
        self._since_plan = 0

    def _reset(self) -> None:
        self.grid, self._dist, self._since_plan = None, None, 0
        self._monitor.reset()

    def _make_grid(self, pose: Pose2D) -> OccupancyGrid:
        p = self.params
        if p.extent is not None:
            extent = p.extent
        else:
            pts = np.vstack([[pose.x, pose.y], self._goal, self._walls.reshape(-1, 2)])
            low, high = pts.min(axis=0) - p.margin, pts.max(axis=0) + p.margin
            extent = (low[0], low[1], high[0], high[1])
        grid = OccupancyGrid(extent, p.resolution)
        grid.add_walls(self._walls)
        return grid

    def _replan(self, goal_cell: tuple[int, int], cell: tuple[int, int]) -> None:
        p, grid = self.params, self.grid
        free_distance = distance_transform_edt(~grid.occupied()) * grid.resolution
        self._free_distance = free_distance
        blocked = free_distance <= p.robot_radius
        band = np.clip((p.clearance - free_distance) / max(p.clearance, 1e-9), 0.0, 1.0)
        cost = 1.0 + p.clearance_weight * band
        blocked[goal_cell] = False
        slack = _SLACK_M / grid.resolution * (1.0 + p.clearance_weight)
        self._dist = navigation_function(cost, blocked, goal_cell[0], goal_cell[1], cell[0],
                                         cell[1], slack)
        self._since_plan = 0

    def _start_cell(self, cell: tuple[int, int]) -> tuple[int, int] | None:
        """The robot's cell, or the nearest reachable one when it lies in the inflation."""
        if math.isfinite(self._dist[cell]):
            return cell
        reach = math.ceil(self.params.robot_radius / self.grid.resolution) + 2
        r0, c0 = max(0, cell[0] - reach), max(0, cell[1] - reach)
        window = self._dist[r0:cell[0] + reach + 1, c0:cell[1] + reach + 1]
        rows, cols = np.nonzero(np.isfinite(window))
        if rows.size == 0:
            return None
        score = window[rows, cols] + np.hypot(rows + r0 - cell[0], cols + c0 - cell[1])
        k = int(np.argmin(score))
        return int(rows[k] + r0), int(cols[k] + c0)

    def _plan(self, pose: Pose2D, scan: Scan) -> Command:
        p = self.params
        if self.grid is None:
            self.grid = self._make_grid(pose)
        grid = self.grid
        if p.use_scans:
            self._insert(scan, pose)
        cell, goal_cell = grid.cell(pose.x, pose.y), grid.cell(*self._goal)
        if cell is None or goal_cell is None:
            which = "robot" if cell is None else "goal"
            return Command(stuck=True, reason=f"the {which} is outside the planning grid")
        self._since_plan += 1
        if self._dist is None or self._since_plan >= p.replan_every or not math.isfinite(
            self._dist[cell]
        ):
            self._replan(goal_cell, cell)
        start = self._start_cell(cell)
        if start is None and p.use_scans:
            # The map may have closed the way through a wrong pose estimate: rebuild it from
            # the current scan alone before giving up.
            grid.forget_scans()
            self._insert(scan, pose)
            self._replan(goal_cell, cell)
            start = self._start_cell(cell)
        if start is None:
            return Command(stuck=True, reason="no path to the goal on the occupancy grid")
        cells = descend(self._dist, start[0], start[1])
        path = [(pose.x, pose.y)] + [grid.center(r, c) for r, c in cells[1:-1].tolist()]
        path.append((float(self._goal[0]), float(self._goal[1])))
        target = self._lookahead_point(path)
        dx, dy = target[0] - pose.x, target[1] - pose.y
        norm = math.hypot(dx, dy)
        speed = p.max_speed * self._slow_down(cell)
        velocity = (speed * dx / norm, speed * dy / norm) if norm > 0 else (0.0, 0.0)
        distance = math.hypot(self._goal[0] - pose.x, self._goal[1] - pose.y)
        reason = self._monitor.update(distance, (dx / norm, dy / norm) if norm > 0 else (0, 0))
        return Command(velocity=velocity, target=target, path=tuple(path), stuck=bool(reason),
                       reason=reason)

    def _slow_down(self, cell: tuple[int, int]) -> float:
        """Speed factor: 1 in the open, down to ``min_speed_ratio`` at the impassable
        band, so the robot has time to react to what moves near it."""
        p = self.params
        if p.clearance <= p.robot_radius:
            return 1.0
        room = (self._free_distance[cell] - p.robot_radius) / (p.clearance - p.robot_radius)
        return min(1.0, max(p.min_speed_ratio, room))

    def _insert(self, scan: Scan, pose: Pose2D) -> None:
        self.grid.insert_scan(scan, self.sensor_pose(pose), *self._project.trig(scan),
                              max_range=self.params.max_range)

    def _lookahead_point(self, path: list[tuple[float, float]]) -> tuple[float, float]:
        travelled = 0.0
        for (x0, y0), (x1, y1) in zip(path, path[1:], strict=False):
            travelled += math.hypot(x1 - x0, y1 - y0)
            if travelled >= self.params.lookahead:
                return (x1, y1)
        return path[-1]
