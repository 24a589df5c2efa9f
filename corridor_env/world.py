"""The simulated world: static walls as pymunk segments, people as kinematic boxes.

A `World` is built from one episode's `Layout` (shapely walls, start, goal, movers). It
owns the pymunk space the robot drives in and the `SegmentGrid` the lasers ray-cast
against (`cast`, `cast_pose`, and the hot-path `cast_beams`); the robot itself is not
among the segments, so a laser never sees its own robot. The hardware emulator uses
this class too, without a robot.
"""

from __future__ import annotations

import numpy as np
import pymunk
import shapely
from numpy.typing import ArrayLike, NDArray

from corridor_env.geometry import Pose2D
from corridor_env.raycast import SegmentGrid, cast_rays, to_point_direction
from corridor_env.scenarios import Layout, MoverSpec, Scenario

__all__ = ["World", "WALL_COLLISION_TYPE", "ROBOT_COLLISION_TYPE", "MOVER_COLLISION_TYPE"]

WALL_COLLISION_TYPE = 1
ROBOT_COLLISION_TYPE = 2
MOVER_COLLISION_TYPE = 3
_BOX_CORNERS = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])


class _Mover:
    """A kinematic pymunk box walking a `MoverSpec` path."""

    def __init__(self, spec: MoverSpec, space: pymunk.Space) -> None:
        self.spec = spec
        self.walked = float(spec.phase or 0.0)
        self.body = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self.body.position = spec.position(self.walked)
        shape = pymunk.Poly.create_box(self.body, (spec.size, spec.size))
        shape.collision_type = MOVER_COLLISION_TYPE
        space.add(self.body, shape)
        self.corners = _BOX_CORNERS * spec.size

    def aim(self, dt: float) -> tuple[float, float]:
        """Set the velocity that brings the box to its next path point in ``dt`` [s]."""
        self.walked += self.spec.speed * dt
        tx, ty = self.spec.position(self.walked)
        px, py = self.body.position
        self.body.velocity = ((tx - px) / dt, (ty - py) / dt)
        return tx, ty


class World:
    """Walls, obstacles and movers of one episode, in pymunk and as ray-cast segments.

    ``segments`` (M, 4) [m] are the static walls; ``moving_segments()`` the current edges
    of the movers. ``time`` [s] is the sim time; ``robot`` is set by the robot that drives
    here (None for a bare world, e.g. in the hardware emulator).
    """

    def __init__(self, layout: Layout | Scenario, grid_cell: float | None = None) -> None:
        if isinstance(layout, Scenario):
            layout = layout.sample(None)
        self.layout = layout
        shapely.prepare(layout.free_space)  # fast repeated contains() for start draws
        self.segments = layout.segments()
        self.grid = SegmentGrid(self.segments, cell=grid_cell)
        self.space = pymunk.Space()
        self.space.iterations = 5
        for ax, ay, bx, by in self.segments:
            seg = pymunk.Segment(self.space.static_body, (ax, ay), (bx, by), 0.0)
            seg.collision_type = WALL_COLLISION_TYPE
            self.space.add(seg)
        self.movers = [_Mover(m, self.space) for m in layout.movers]
        self._moving = np.zeros((4 * len(self.movers), 4))
        self._moving_pd = np.zeros_like(self._moving)  # point-direction form for the kernel
        self._update_moving_segments()
        self.time = 0.0
        self.robot = None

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

    def _update_moving_segments(self) -> None:
        for k, m in enumerate(self.movers):
            x, y = m.body.position
            c = m.corners + (x, y)
            rows = self._moving[4 * k: 4 * k + 4]
            rows[:, :2] = c
            rows[:, 2:] = np.roll(c, -1, axis=0)
        to_point_direction(self._moving, out=self._moving_pd)

    def moving_segments(self) -> NDArray[np.float64]:
        """Current edges of the movers, (4 K, 4) [m]; read-only view."""
        view = self._moving.view()
        view.flags.writeable = False
        return view

    def aim_movers(self, dt: float) -> list[tuple[float, float]]:
        """Give every mover the velocity that walks it to its next path point in ``dt``
        [s]; returns those points for `place_movers`."""
        return [m.aim(dt) for m in self.movers]

    def place_movers(self, targets: list[tuple[float, float]]) -> None:
        """Put the movers exactly on their path points after a step (no drift) and
        refresh their ray-cast segments."""
        for m, t in zip(self.movers, targets, strict=True):
            m.body.position = t
            self.space.reindex_shapes_for_body(m.body)
        if self.movers:
            self._update_moving_segments()

    def step(self, dt: float, substeps: int) -> None:
        """Advance physics by ``dt`` [s] in ``substeps`` pymunk steps; the robot (if any)
        sets its own velocities through ``robot.before_substep``."""
        targets = self.aim_movers(dt)
        h = dt / substeps
        robot = self.robot
        for _ in range(substeps):
            if robot is not None:
                robot.before_substep(h)
            self.space.step(h)
        self.place_movers(targets)
        self.time += dt

    def cast(
        self, ox: ArrayLike, oy: ArrayLike, angles: ArrayLike, max_range: float
    ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Rays from (ox, oy) [m] at world ``angles`` [rad] against walls and movers.

        Returns distances [m] (``inf``: nothing within ``max_range``) and hit indices
        (static segment ``s``, ``len(segments) + j`` for moving segment ``j``, -1 none).
        """
        return self.grid.cast(ox, oy, angles, max_range, self._moving)

    def cast_beams(self, px, py, pc, ps, beam_c, beam_s, diagonal, max_range, out_range,
                   out_index) -> None:
        """The hot path: `corridor_env.raycast.cast_rays` against this world's walls and
        movers, from sensor poses (px, py, cos, sin) along sensor-frame beams."""
        cast_rays(px, py, pc, ps, beam_c, beam_s, diagonal, max_range, self.grid,
                  self._moving_pd, out_range, out_index)

    def cast_pose(self, pose: Pose2D, angles: ArrayLike, max_range: float) -> NDArray[np.float64]:
        """Ranges [m] of beams at ``angles`` [rad] in the frame of sensor pose ``pose``."""
        a = np.asarray(angles, dtype=np.float64) + pose.theta
        return self.cast(pose.x, pose.y, a, max_range)[0]

    def segment_direction(self, index: NDArray[np.int64]) -> NDArray[np.float64]:
        """Unit direction vectors (N, 2) of the segments with the given hit indices
        (rows for -1 are zero)."""
        allsegs = np.vstack([self.segments, self._moving]) if len(self._moving) else self.segments
        d = np.zeros((len(index), 2))
        hit = index >= 0
        s = allsegs[index[hit]]
        v = s[:, 2:] - s[:, :2]
        d[hit] = v / np.hypot(v[:, 0], v[:, 1])[:, None]
        return d

    def robot_velocity(self) -> tuple[float, float, float]:
        """The robot's world-frame velocity (vx, vy [m/s], omega [rad/s]); zeros when no
        robot drives in this world."""
        if self.robot is None:
            return 0.0, 0.0, 0.0
        vx, vy = self.robot.body.velocity
        return float(vx), float(vy), float(self.robot.body.angular_velocity)
