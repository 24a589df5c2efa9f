"""A planner without local minima: a wavefront navigation function on an occupancy grid.

The robot's scans (and, when the caller gives one, the scenario's wall segments as a static
layer) build an occupancy grid (`planners.occupancy`) whose scan layer is short-lived where
it matters: what the latest beams see through is free now, so a walking person is an
obstacle where it is, not along its trail, and cells where something moved in are flagged
as moving. Cells closer than ``robot_radius`` to an occupied cell (``robot_radius +
moving_margin`` to a moving one) are impassable; cells within ``clearance`` of an obstacle
(``moving_clearance`` of a moving one) cost more, so paths keep off walls and step out of
people's way early. A wavefront from the goal over the 8-connected free cells gives the
cells' cost-to-go: a navigation function whose only minimum is the goal, so following it
downhill cannot get trapped the way the potential field does in a dead end. The search is
an A* toward the robot's cell that stops just past it, so a far goal on a large map does
not expand the whole grid. It is recomputed every ``replan_every`` calls, and at once when
something moving is near, a scan return lies on the path ahead or the robot's cell is
unreachable. The path is the steepest descent from the robot's cell; the command steers
toward the farthest path point within ``lookahead`` whose straight segment cuts no corner,
at a speed the clearance and a governor on the scan returns ahead (stop and yield) limit.
Unseen cells count as free, so the plan is optimistic and is recomputed as the scans reveal
more. The search and the descent are the project's own numba kernels (an indexed binary
heap over the grid).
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

_SLACK_M = 1.0  # [m] the A* runs this far (in free-cell cost) past the robot's cell
_TIE_BREAK = 1.001  # A* heuristic weight: among the many equal-cost octile paths, go deep
# first instead of expanding the whole parallelogram between goal and robot (costs <= 0.1 %)
_MOVING_WATCH_M = 5.0  # [m] something moving this near the robot makes every call replan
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
def navigation_function(cost, blocked, goal_row, goal_col, stop_row=-1, stop_col=-1, slack=0.0,
                        weight=_TIE_BREAK):
    """Cost-to-go [cells] from every cell to the goal over 8-connected unblocked cells
    (no corner cutting); a step costs its length times the mean cost of its two cells.
    Unreachable cells are ``inf``.

    With a stop cell (the robot's), the search is an A* from the goal toward it (keys
    cost-to-go plus the octile distance to the stop cell, a lower bound since no cell
    costs less than 1, weighted by ``_TIE_BREAK``) and ends once every key up to the stop
    cell's cost plus ``slack`` is final: the cells the descent from there visits hold their
    cost-to-go (exact to 0.1 %), and the rest of the grid is not expanded. Dijkstra/A* with an indexed binary heap
    (decrease-key), one entry per cell."""
    ny, nx = cost.shape
    dist = np.full(ny * nx, np.inf)
    keys = np.full(ny * nx, np.inf)
    heap = np.empty(ny * nx, dtype=np.int64)
    where = np.full(ny * nx, -1, dtype=np.int64)  # heap slot, -1 never queued, -2 settled
    flat_cost, flat_blocked = cost.ravel(), blocked.ravel()
    goal = goal_row * nx + goal_col
    dist[goal] = 0.0
    keys[goal] = _octile(goal_row, goal_col, stop_row, stop_col, weight)
    heap[0], where[goal], n = goal, 0, 1
    stop = stop_row * nx + stop_col if stop_row >= 0 else -1
    bound = np.inf
    while n > 0:
        index, n = _pop_min(keys, heap, where, n)
        d = dist[index]
        if keys[index] > bound:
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
                keys[j] = nd + _octile(r, c, stop_row, stop_col, weight)
                if where[j] == -1:
                    heap[n], where[j] = j, n
                    n += 1
                _sift_up(keys, heap, where, where[j])
    return dist.reshape(ny, nx)


@njit(cache=True)
def _octile(row, col, stop_row, stop_col, weight):
    """Octile distance [cells] to the stop cell times ``weight``; 0 without one (plain
    Dijkstra)."""
    if stop_row < 0:
        return 0.0
    dr, dc = abs(row - stop_row), abs(col - stop_col)
    return weight * (max(dr, dc) + (math.sqrt(2.0) - 1.0) * min(dr, dc))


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


def _band(distance: np.ndarray, width: float) -> np.ndarray:
    """1 at an obstacle, falling linearly to 0 at ``width`` [m] from it."""
    return np.clip((width - distance) / max(width, 1e-9), 0.0, 1.0)


@dataclass(frozen=True)
class WavefrontParams(PlannerParams):
    """Wavefront planner parameters (SI units).

    ``resolution`` [m]: grid cell size; cells nearer than ``robot_radius + safety_margin``
    [m] to an obstacle are impassable. ``max_range`` [m]: returns farther than this only clear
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

    Moving obstacles (people: occupied cells seen free before, flagged within the last
    ``moving_memory`` [scans]) are impassable within ``robot_radius + moving_margin`` [m]
    and cost up to ``1 + moving_weight`` times more within ``moving_clearance`` [m], so the
    path steps out of their way early. Speed governor: a scan return ahead of the robot
    (within ``robot_radius`` of its heading line) closer than ``robot_radius +
    slow_distance`` [m] slows the robot linearly, down to a stop at ``robot_radius +
    stop_distance`` [m] (it still turns toward the path, so it yields and goes on).
    The heading line is the commanded direction.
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
    safety_margin: float = 0.05
    moving_memory: int = 10
    moving_margin: float = 0.1
    moving_clearance: float = 1.5
    moving_weight: float = 8.0
    stop_distance: float = 0.1
    slow_distance: float = 0.8

    def __post_init__(self) -> None:
        super().__post_init__()
        require_positive(self, "resolution", "max_range", "lookahead", "margin", "min_progress",
                         "slow_distance")
        require_range(self, "min_speed_ratio", 0.0, 1.0)
        require_non_negative(self, "clearance", "clearance_weight", "safety_margin", "moving_margin",
                             "moving_clearance", "moving_weight", "stop_distance")
        require_count(self, "replan_every", "progress_window", "max_reversals", "moving_memory")
        if self.stop_distance >= self.slow_distance:
            raise ValueError(
                f"WavefrontParams.stop_distance ({self.stop_distance}) must be below "
                f"slow_distance ({self.slow_distance})"
            )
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
        self._projectors = [ScanProjector() for _ in p.laser_mounts]
        self._inflation = p.robot_radius + p.safety_margin  # [m] impassable band of the grid
        self._slack_m, self._weight = _SLACK_M, _TIE_BREAK  # the A*'s stop and heuristic
        self._moving_layer = True  # people impassable and costly on the grid
        self._sticky_walls = False  # every beam frees the cells it crosses at once
        self._monitor = ProgressMonitor(p.progress_window, p.min_progress, p.max_reversals)
        self.grid: OccupancyGrid | None = None
        self._dist: np.ndarray | None = None
        self._free_distance: np.ndarray | None = None
        self._path = np.zeros((0, 2))
        self._since_plan = 0

    def _reset(self) -> None:
        self.grid, self._dist, self._since_plan = None, None, 0
        self._path = np.zeros((0, 2))
        self._monitor.reset()

    def _make_grid(self, pose: Pose2D) -> OccupancyGrid:
        p = self.params
        if p.extent is not None:
            extent = p.extent
        else:
            pts = np.vstack([[pose.x, pose.y], self._goal, self._walls.reshape(-1, 2)])
            low, high = pts.min(axis=0) - p.margin, pts.max(axis=0) + p.margin
            extent = (low[0], low[1], high[0], high[1])
        grid = OccupancyGrid(extent, p.resolution, p.moving_memory, sticky=self._sticky_walls)
        grid.add_walls(self._walls)
        return grid

    def _distance_to(self, mask: np.ndarray, reach: float) -> np.ndarray:
        """Distance [m] of every cell to the nearest cell of ``mask``, exact within
        ``reach`` [m] (the transform runs on the padded box around the mask only)."""
        res = self.grid.resolution
        out = np.full(mask.shape, np.inf)
        rows, cols = np.nonzero(mask)
        if rows.size == 0:
            return out
        pad = math.ceil(reach / res) + 1
        r0, c0 = max(0, rows.min() - pad), max(0, cols.min() - pad)
        r1, c1 = rows.max() + pad + 1, cols.max() + pad + 1
        out[r0:r1, c0:c1] = distance_transform_edt(~mask[r0:r1, c0:c1]) * res
        return out

    def _replan(self, goal_cell: tuple[int, int], cell: tuple[int, int]) -> None:
        p, grid = self.params, self.grid
        free_distance = distance_transform_edt(~grid.occupied()) * grid.resolution
        blocked = free_distance <= self._inflation
        cost = 1.0 + p.clearance_weight * _band(free_distance, p.clearance)
        if self._moving_layer:
            moving_distance = self._distance_to(
                grid.moving(), max(p.moving_clearance, p.robot_radius + p.moving_margin))
            self._free_distance = np.minimum(free_distance, moving_distance)
            blocked |= moving_distance <= p.robot_radius + p.moving_margin
            cost += p.moving_weight * _band(moving_distance, p.moving_clearance)
        else:
            self._free_distance = free_distance
        blocked[goal_cell] = False
        cost = self._adjust_cost(cost)
        slack = self._slack_m / grid.resolution
        stop = self._stop_cell(blocked, cell)
        self._dist = navigation_function(cost, blocked, goal_cell[0], goal_cell[1], stop[0],
                                         stop[1], slack, self._weight)
        self._since_plan = 0

    def _adjust_cost(self, cost: np.ndarray) -> np.ndarray:
        """A hook: the cell costs the navigation function runs on (as built here)."""
        return cost

    def _stop_cell(self, blocked: np.ndarray, cell: tuple[int, int]) -> tuple[int, int]:
        """Where the A* stops: the robot's cell, or, when it lies in the impassable band
        (near a wall or a person), the nearest passable cell within the band's reach
        (`_start_cell` leaves from there); a blocked stop cell is never reached, and
        the search would expand the whole grid."""
        if not blocked[cell]:
            return cell
        p = self.params
        reach = math.ceil((p.robot_radius + p.moving_margin) / self.grid.resolution) + 2
        r0, c0 = max(0, cell[0] - reach), max(0, cell[1] - reach)
        rows, cols = np.nonzero(~blocked[r0:cell[0] + reach + 1, c0:cell[1] + reach + 1])
        if rows.size == 0:
            return cell
        k = int(np.argmin(np.hypot(rows + r0 - cell[0], cols + c0 - cell[1])))
        return int(rows[k] + r0), int(cols[k] + c0)

    def _start_cell(self, cell: tuple[int, int]) -> tuple[int, int] | None:
        """The robot's cell, or the nearest reachable one when it lies in the inflation."""
        if math.isfinite(self._dist[cell]):
            return cell
        p = self.params
        reach = math.ceil((p.robot_radius + p.moving_margin) / self.grid.resolution) + 2
        r0, c0 = max(0, cell[0] - reach), max(0, cell[1] - reach)
        window = self._dist[r0:cell[0] + reach + 1, c0:cell[1] + reach + 1]
        rows, cols = np.nonzero(np.isfinite(window))
        if rows.size == 0:
            return None
        score = window[rows, cols] + np.hypot(rows + r0 - cell[0], cols + c0 - cell[1])
        k = int(np.argmin(score))
        return int(rows[k] + r0), int(cols[k] + c0)

    def _needs_replan(self, cell: tuple[int, int], points: np.ndarray) -> bool:
        """Replan every ``replan_every`` calls, and at once when the robot's cell is
        unreachable, something moving is near, or a scan return lies on the path ahead."""
        p = self.params
        if self._dist is None or self._since_plan >= p.replan_every:
            return True
        if not math.isfinite(self._dist[cell]):
            return True
        reach = math.ceil(_MOVING_WATCH_M / self.grid.resolution)
        r0, c0 = max(0, cell[0] - reach), max(0, cell[1] - reach)
        window = (slice(r0, cell[0] + reach + 1), slice(c0, cell[1] + reach + 1))
        if self.grid.moving(window).any():
            return True
        ahead = self._path[:math.ceil(3.0 / self.grid.resolution)]
        if ahead.size == 0 or points.size == 0:
            return False
        gap = np.hypot(ahead[:, None, 0] - points[None, :, 0], ahead[:, None, 1] - points[None, :, 1])
        return bool(gap.min() <= p.robot_radius - self.grid.resolution)

    def _plan(self, pose: Pose2D, scans: tuple[Scan, ...]) -> Command:
        p = self.params
        points, cell, reason = self._global_plan(pose, scans)
        if reason:
            return Command(stuck=True, reason=reason)
        path = [(pose.x, pose.y)] + [tuple(xy) for xy in self._path.tolist()]
        target = self._lookahead_point(path)
        dx, dy = target[0] - pose.x, target[1] - pose.y
        norm = math.hypot(dx, dy)
        speed = p.max_speed * min(self._slow_down(cell), self._governor(pose, points, dx, dy))
        velocity = (speed * dx / norm, speed * dy / norm) if norm > 0 else (0.0, 0.0)
        distance = math.hypot(self._goal[0] - pose.x, self._goal[1] - pose.y)
        reason = self._monitor.update(distance, (dx / norm, dy / norm) if norm > 0 else (0, 0))
        return Command(velocity=velocity, target=target, path=tuple(path), stuck=bool(reason),
                       reason=reason)

    def _before_insert(self, pose: Pose2D, points: np.ndarray, scans: tuple[Scan, ...],
                       sensors: list[Pose2D]) -> None:
        """A hook: look at the scans' world points (and the scans, from their scanners'
        world poses) before they enter the grid."""

    def _global_plan(self, pose: Pose2D, scans: tuple[Scan, ...]
                     ) -> tuple[np.ndarray, tuple[int, int], str]:
        """Insert the scans, replan when due and descend from the robot's cell into
        ``self._path``. Returns the scans' world points (M, 2) [m], the robot's cell and
        why there is no path (empty when there is one)."""
        p = self.params
        if self.grid is None:
            self.grid = self._make_grid(pose)
        grid = self.grid
        sensors = [self.sensor_pose(pose, k) for k in range(len(scans))]
        points = [self._projectors[k](s, sensors[k]) for k, s in enumerate(scans)]
        points = points[0] if len(points) == 1 else np.vstack(points)
        self._before_insert(pose, points, scans, sensors)
        if p.use_scans:
            self._insert(scans, sensors)
        cell, goal_cell = grid.cell(pose.x, pose.y), grid.cell(*self._goal)
        if cell is None or goal_cell is None:
            which = "robot" if cell is None else "goal"
            return points, (0, 0), f"the {which} is outside the planning grid"
        self._since_plan += 1
        if self._needs_replan(cell, points):
            self._replan(goal_cell, cell)
        start = self._start_cell(cell)
        if start is None and p.use_scans:
            # The map may have closed the way through a wrong pose estimate: rebuild it from
            # the current scans alone before giving up.
            grid.forget_scans()
            self._insert(scans, sensors)
            self._replan(goal_cell, cell)
            start = self._start_cell(cell)
        if start is None:
            return points, cell, "no path to the goal on the occupancy grid"
        cells = descend(self._dist, start[0], start[1])
        centers = np.column_stack(grid.center(cells[1:-1, 0], cells[1:-1, 1]))
        self._path = np.vstack([centers.reshape(-1, 2), self._goal])
        return points, cell, ""

    def _slow_down(self, cell: tuple[int, int]) -> float:
        """Speed factor: 1 in the open, down to ``min_speed_ratio`` at the impassable
        band, so the robot has time to react to what moves near it."""
        p = self.params
        if p.clearance <= p.robot_radius:
            return 1.0
        room = (self._free_distance[cell] - p.robot_radius) / (p.clearance - p.robot_radius)
        return min(1.0, max(p.min_speed_ratio, room))

    def _governor(self, pose: Pose2D, points: np.ndarray, dx: float, dy: float) -> float:
        """Speed factor from the nearest scan return in the swath the robot would sweep
        moving along (dx, dy): 1 beyond ``slow_distance``, 0 (stop; it still turns) within
        ``stop_distance`` of the robot's disc. Along the command, not the heading, so a
        robot stopped in front of a person may still back away from it."""
        p = self.params
        norm = math.hypot(dx, dy)
        if points.size == 0 or norm == 0.0:
            return 1.0
        c, s = dx / norm, dy / norm
        dx, dy = points[:, 0] - pose.x, points[:, 1] - pose.y
        along, across = c * dx + s * dy, -s * dx + c * dy
        ahead = (along > 0.0) & (np.abs(across) <= p.robot_radius)
        if not ahead.any():
            return 1.0
        gap = float(along[ahead].min()) - p.robot_radius
        return min(1.0, max(0.0, (gap - p.stop_distance) / (p.slow_distance - p.stop_distance)))

    def _insert(self, scans: tuple[Scan, ...], sensors: list[Pose2D]) -> None:
        for k, (scan, sensor) in enumerate(zip(scans, sensors, strict=True)):
            self.grid.insert_scan(scan, sensor, *self._projectors[k].trig(scan),
                                  max_range=self.params.max_range, new_step=k == 0)

    def _segment_clear(self, start: tuple[float, float], end: tuple[float, float]) -> bool:
        """Whether the straight segment keeps ``robot_radius`` from the obstacles, or, where
        an end is nearer, gets no nearer than both ends (it cuts no corner)."""
        grid, fd = self.grid, self._free_distance
        n = max(2, math.ceil(2.0 * math.hypot(end[0] - start[0], end[1] - start[1])
                             / grid.resolution) + 1)
        t = np.linspace(0.0, 1.0, n)
        cols = np.floor((start[0] + t * (end[0] - start[0]) - grid.origin[0]) / grid.resolution)
        rows = np.floor((start[1] + t * (end[1] - start[1]) - grid.origin[1]) / grid.resolution)
        rows = np.clip(rows.astype(np.int64), 0, grid.shape[0] - 1)
        cols = np.clip(cols.astype(np.int64), 0, grid.shape[1] - 1)
        along = fd[rows, cols]
        return bool(along.min() >= min(self.params.robot_radius, along[0], along[-1]))

    def _lookahead_point(self, path: list[tuple[float, float]]) -> tuple[float, float]:
        """The farthest path point within ``lookahead`` [m] along the path whose straight
        segment from the robot is clear (no corner cutting); else the next path point."""
        travelled, candidates = 0.0, []
        for (x0, y0), (x1, y1) in zip(path, path[1:], strict=False):
            travelled += math.hypot(x1 - x0, y1 - y0)
            if travelled > self.params.lookahead and candidates:
                break
            candidates.append((x1, y1))
        for point in reversed(candidates):
            if self._segment_clear(path[0], point):
                return point
        return candidates[0] if candidates else path[-1]
