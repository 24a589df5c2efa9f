"""The simulated world of one episode: static walls and the people walking in it.

A `World` is built from one episode's `Layout` (shapely walls, start, goal, movers). It
holds the `SegmentGrid` the lasers ray-cast against and the robot's physics tests its box
against (`corridor_env.physics`), and the people: square boxes walking back and forth
along their paths (`walk`: by `advance_movers`, or by the simulation core's step kernel
in the core's arrays, `World.adopt`). A robot is not part of its world, so a laser never
sees its own robot; the simulation core (`corridor_env.core`) keeps the robots. Worlds of
the same scenario without random obstacles share one grid (`grid=`). ``space`` is the
world as a pymunk space (walls as static segments, people as kinematic boxes), built on
first use: the exactness oracle of the fast ray cast and of the collision test. The
hardware emulator uses this class too.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from corridor_env.geometry import Pose2D
from corridor_env.raycast import SegmentGrid, cast_rays
from corridor_env.scenarios import Layout, Scenario

__all__ = ["World"]

_BOX_CORNERS = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])


# walkers columns: how far each mover has walked [m], its speed [m/s], route length [m],
# side [m], first and end rows of its route's vertices (rows of ``route``: x, y, distance
# along the route [m])
W_WALKED, W_SPEED, W_LENGTH, W_SIZE, W_FIRST, W_END = range(6)


@njit(cache=True, error_model="numpy", inline="always")
def square_edge(x, y, h, k):
    """Edge ``k`` (0-3, counter-clockwise from the corner (x - h, y - h)) of the square of
    half side ``h`` [m] centred at (x, y): its start and end corners (ax, ay, bx, by) [m]."""
    cx = (x - h, x + h, x + h, x - h)
    cy = (y - h, y - h, y + h, y + h)
    return cx[k], cy[k], cx[(k + 1) % 4], cy[(k + 1) % 4]


@njit(cache=True, error_model="numpy", inline="always")
def walk(route, at, walkers, dt, people, pd):
    """Every mover m (row of ``walkers``) walks on by its speed * dt along its route (rows
    ``at + walkers[m, W_FIRST]:at + walkers[m, W_END]`` of ``route``; it turns around at
    both ends): ``people[m]`` gets its centre before (0:2) and after (2:4) the walk and its
    half side (4), ``pd`` rows 4m:4m + 4 the edges of its axis-aligned square in
    point-direction form (`edges` gives them as segments). The simulation core's step
    kernel (`corridor_env.tick`) and `World.advance_movers` call this."""
    for m in range(walkers.shape[0]):
        people[m, 0] = people[m, 2]
        people[m, 1] = people[m, 3]
        walkers[m, W_WALKED] += walkers[m, W_SPEED] * dt
        walked = walkers[m, W_WALKED]
        length = walkers[m, W_LENGTH]
        turn = 2.0 * length
        s = walked - turn * math.floor(walked / turn)  # in [0, 2 length)
        if s > length:
            s = 2.0 * length - s
        lo, hi = at + int(walkers[m, W_FIRST]), at + int(walkers[m, W_END])
        i = lo
        while i + 2 < hi and route[i + 1, 2] < s:
            i += 1
        seg = route[i + 1, 2] - route[i, 2]
        f = (s - route[i, 2]) / seg if seg > 0.0 else 0.0
        x = route[i, 0] + f * (route[i + 1, 0] - route[i, 0])
        y = route[i, 1] + f * (route[i + 1, 1] - route[i, 1])
        people[m, 2] = x
        people[m, 3] = y
        h = 0.5 * walkers[m, W_SIZE]
        people[m, 4] = h
        for k in range(4):
            r = 4 * m + k
            ax, ay, bx, by = square_edge(x, y, h, k)
            pd[r, 0] = ax
            pd[r, 1] = ay
            pd[r, 2] = bx - ax
            pd[r, 3] = by - ay


@njit(cache=True, error_model="numpy")
def _walk(route, walkers, dt, people, pd):
    walk(route, 0, walkers, dt, people, pd)


@njit(cache=True, error_model="numpy")
def edges(people, segments):
    """The movers' square edges (4 K, 4) [ax, ay, bx, by] from ``people`` (K, 5), the
    corners as `walk` makes them (the same numbers)."""
    for m in range(people.shape[0]):
        x, y, h = people[m, 2], people[m, 3], people[m, 4]
        for k in range(4):
            r = 4 * m + k
            segments[r, 0], segments[r, 1], segments[r, 2], segments[r, 3] = square_edge(
                x, y, h, k)


@functools.lru_cache(maxsize=64)
def _routes(movers: tuple[tuple[Any, float, float], ...]) -> tuple[NDArray[Any], NDArray[Any]]:
    """The movers' (path, speed, size) as `walk` reads them (read-only, shared by every
    world with these routes: a reset builds them once per scenario, not per episode): the
    route vertices (x, y, distance along the route) and the walkers' columns from
    ``W_SPEED`` on."""
    paths = [np.asarray(path, dtype=np.float64).reshape(-1, 2) for path, _, _ in movers]
    cum = [np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))]) for p in paths]
    route = (np.column_stack([np.vstack(paths), np.concatenate(cum)]) if paths
             else np.zeros((0, 3)))
    ends = np.cumsum([0] + [len(p) for p in paths])
    table = np.array([[speed, c[-1], size, ends[m], ends[m + 1]]
                      for m, ((_, speed, size), c) in enumerate(zip(movers, cum, strict=True))],
                     dtype=np.float64).reshape(-1, W_END)
    for a in (route, table):
        a.flags.writeable = False
    return route, table


class World:
    """Walls, obstacles and movers of one episode.

    ``segments`` (M, 4) [m] are the static walls (``grid.segments``); `moving_segments`
    the current edges of the movers, `mover_centers` and ``mover_sizes`` [m] their boxes.
    ``grid`` may be given to share a static grid among worlds with the same walls. The
    movers' state is ``people``, ``moving_pd`` and ``walkers`` (columns ``W_*``) along
    ``route`` (`walk`); the simulation core may move it into arrays of its own (`adopt`).
    """

    def __init__(self, layout: Layout | Scenario, grid: SegmentGrid | None = None,
                 grid_cell: float | None = None) -> None:
        if isinstance(layout, Scenario):
            layout = layout.sample(None)
        self.layout = layout
        self.grid = grid if grid is not None else SegmentGrid(layout.segments(), cell=grid_cell)
        self.segments = self.grid.segments
        movers = layout.movers
        k = len(movers)
        self.route, table = _routes(tuple((tuple(map(tuple, m.path)), m.speed, m.size)
                                          for m in movers))
        self.walkers = np.empty((k, W_END + 1))
        if k:
            self.walkers[:, W_WALKED] = [float(m.phase or 0.0) for m in movers]
            self.walkers[:, W_SPEED:] = table
        self.mover_sizes = table[:, W_SIZE - W_SPEED]
        self.people = np.zeros((k, 5))  # centres before and after the latest step, half side
        self.moving_pd = np.zeros((4 * k, 4))  # the edges, point-direction form (ray cast)
        self._walk(0.0)
        self._space: Any = None

    @property
    def walls(self):
        """The walls of this episode as shapely geometry (MultiLineString) [m]."""
        return self.layout.walls

    @property
    def start(self) -> Pose2D:
        """The robot's start pose of this episode (world frame)."""
        return self.layout.start

    @property
    def goal(self) -> tuple[float, float]:
        """The goal position of this episode (world frame) [m]."""
        return self.layout.goal

    @property
    def n_movers(self) -> int:
        """Number of people walking in this world."""
        return self.walkers.shape[0]

    def _walk(self, dt: float) -> None:
        if self.n_movers:
            _walk(self.route, self.walkers, dt, self.people, self.moving_pd)

    def moving_segments(self) -> NDArray[np.float64]:
        """Current edges of the movers, (4 K, 4) [m] (a new array)."""
        segments = np.empty((4 * self.n_movers, 4))
        if self.n_movers:
            edges(self.people, segments)
        return segments

    @property
    def mover_centers(self) -> NDArray[np.float64]:
        """Current centres of the movers' boxes, (K, 2) [m]; read-only view."""
        view = self.people[:, 2:4]
        view.flags.writeable = False
        return view

    def advance_movers(self, dt: float) -> None:
        """Walk every mover on by ``speed * dt`` along its path (`walk`). ``people`` then
        holds each one's centre before and after, and its half side."""
        self._walk(dt)

    def adopt(self, people: NDArray[np.float64], moving_pd: NDArray[np.float64],
              walkers: NDArray[np.float64]) -> None:
        """Keep the movers' state in the given arrays from now on (the simulation core's,
        where its step kernel walks them): the current state is copied into them."""
        people[:] = self.people
        moving_pd[:] = self.moving_pd
        walkers[:] = self.walkers
        self.people, self.moving_pd, self.walkers = people, moving_pd, walkers

    @property
    def space(self) -> Any:
        """This world as a pymunk space: static wall segments and the movers as kinematic
        boxes at their current positions (the oracle for tests and the benchmark)."""
        import pymunk  # only the oracle needs pymunk

        if self._space is None:
            space = pymunk.Space()
            for ax, ay, bx, by in self.segments:
                space.add(pymunk.Segment(space.static_body, (ax, ay), (bx, by), 0.0))
            self._bodies = []
            for size in self.mover_sizes:
                body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
                space.add(body, pymunk.Poly.create_box(body, (size, size)))
                self._bodies.append(body)
            self._space = space
        for body, (x, y) in zip(self._bodies, self.people[:, 2:4], strict=True):
            body.position = (float(x), float(y))
            self._space.reindex_shapes_for_body(body)
        return self._space

    def cast(
        self, ox: ArrayLike, oy: ArrayLike, angles: ArrayLike, max_range: float
    ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Rays from (ox, oy) [m] at world ``angles`` [rad] against walls and movers.

        Returns distances [m] (``inf``: nothing within ``max_range``) and hit indices
        (static segment ``s``, ``len(segments) + j`` for moving segment ``j``, -1 none).
        """
        return self.grid.cast(ox, oy, angles, max_range, self.moving_segments())

    def cast_beams(self, px, py, pc, ps, beam_c, beam_s, per_beam, max_range, out_range,
                   out_index, sweep=None) -> None:
        """`corridor_env.raycast.cast_rays` for scans in this world, from sensor poses
        (px, py, cos, sin) along sensor-frame beams."""
        n_scans = px.shape[0] // beam_c.shape[0] if per_beam else px.shape[0]
        cast_rays(px, py, pc, ps, beam_c, beam_s, per_beam, max_range, self.grid,
                  self.moving_pd, np.zeros(n_scans, np.int64),
                  np.full(n_scans, self.moving_pd.shape[0], np.int64), out_range, out_index,
                  sweep)

    def cast_pose(self, pose: Pose2D, angles: ArrayLike, max_range: float) -> NDArray[np.float64]:
        """Ranges [m] of beams at ``angles`` [rad] in the frame of sensor pose ``pose``."""
        a = np.asarray(angles, dtype=np.float64) + pose.theta
        return self.cast(pose.x, pose.y, a, max_range)[0]

    def segment_direction(self, index: NDArray[np.int64]) -> NDArray[np.float64]:
        """Unit direction vectors (N, 2) of the segments with the given hit indices
        (rows for -1 are zero)."""
        allsegs = (np.vstack([self.segments, self.moving_segments()]) if self.n_movers
                   else self.segments)
        d = np.zeros((len(index), 2))
        hit = index >= 0
        s = allsegs[index[hit]]
        v = s[:, 2:] - s[:, :2]
        d[hit] = v / np.hypot(v[:, 0], v[:, 1])[:, None]
        return d

    def robot_velocity(self) -> tuple[float, float, float]:
        """A bare world holds no robot: zero velocity (vx, vy [m/s], omega [rad/s]) for a
        laser measuring in it (the core passes each robot's own velocity)."""
        return 0.0, 0.0, 0.0
