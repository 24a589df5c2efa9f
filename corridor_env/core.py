"""The simulation core: N robots, each in a world of its own, stepped together.

`CorridorEnv` is its N = 1 view and `CorridorVectorEnv` its N-robot view; everything
that happens to a robot happens here, once, for all of them: the per-episode draws
(layout, wheel errors, laser offsets), the wheel limits, the physics and its contacts
(`corridor_env.physics`), the encoders and dead reckoning (`corridor_env.odometry`), the
lasers (`corridor_env.lms200_model` and any other `LaserSource`), reward, termination and
the observation.

Robot k draws every random number from its own generator ``rngs[k]`` in a fixed order,
whatever N is: on reset the layout (`Scenario.sample`, redrawn until the robot's box is
clear of the walls), the wheel errors, each simulated laser's offsets and the seed of its
noise stream (`corridor_env.noise`); on each step, from that stream, the standard normals
(two for wheel slip, then each laser's beam noise) and the uniforms (each laser's mixed
pixels, weak echoes, dazzle); then the other lasers' ``measure`` draw from ``rngs[k]``.
The per-step numbers come from the stream, not from ``rngs[k]``, for speed (one numba
call per block of robots instead of a numpy call per robot; profiled, see
`corridor_env.noise`). Every stage computes robot k's numbers element by element from
robot k's inputs (numba kernels over the robots), so robot k of N is the same, bit for
bit, as a robot alone with the same generator (tested). Worlds may share their static grid (same
scenario, no random obstacles); people, layouts and generators are never shared.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit
from numpy.typing import NDArray

from corridor_env.config import OdometryConfig, RewardConfig, RobotConfig
from corridor_env.geometry import Pose2D, Scan
from corridor_env.laser_source import LaserSource
from corridor_env.lms200_model import SimulatedLMS200
from corridor_env.noise import fill, stream_seed
from corridor_env.odometry import Odometry, WheelErrors, wrap
from corridor_env.physics import box_touches, drive, wheel_speeds
from corridor_env.raycast import SegmentGrid, cast_rays
from corridor_env.scenarios import Layout, Scenario
from corridor_env.world import World

__all__ = ["Core", "POSITION_BOUND", "START_TRIES", "BLOCK"]

POSITION_BOUND = 1000.0
"""[m] bound of the odometry and goal observations (values are clipped to it)."""
START_TRIES = 100
BLOCK = 64
"""Robots per block: `Core.draw`, `Core.step` and `Core.observe` work on one block of
robots ``lo:lo + BLOCK`` at a time, so its random numbers and scans stay in cache."""
_NO_BOXES = (np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0))


class Core:
    """``n`` robots with the given lasers (one set, the same for every robot), configs and
    control step ``dt`` [s]. State arrays have one row per robot; `reset_robot` starts a
    robot's episode, `draw` and `step` move robots, `observe` senses everyone."""

    def __init__(self, n: int, lasers: list[LaserSource], robot_config: RobotConfig,
                 odometry_config: OdometryConfig, reward_config: RewardConfig,
                 dt: float) -> None:
        self.n = n
        self.lasers = lasers
        self.robot_config = robot_config
        self.odometry_config = odometry_config
        self.reward_config = reward_config
        self.dt = dt
        self.everyone = np.arange(n, dtype=np.int64)
        self.rngs: list[np.random.Generator | None] = [None] * n
        self.streams = np.zeros(n, dtype=np.uint64)  # per-step noise (`corridor_env.noise`)
        self.scenarios: list[Scenario | None] = [None] * n
        self.worlds: list[World | None] = [None] * n
        self.layouts: list[Layout | None] = [None] * n
        self.errors: list[WheelErrors] = [WheelErrors()] * n
        rc = robot_config
        self.wheels = np.zeros((n, 2))  # nominal wheel surface speeds [m/s]
        self.scale = np.ones((n, 2))  # true/nominal wheel diameters
        self.track = np.full(n, rc.track_width)  # true track widths [m]
        self.x = np.zeros(n)
        self.y = np.zeros(n)
        self.angle = np.zeros(n)  # unwrapped heading [rad]
        self.velocity = np.zeros((n, 3))  # world vx, vy [m/s], omega [rad/s] of the last substep
        self.start = np.zeros((n, 3))
        self.goal = np.zeros((n, 2))
        self.goal_odom = np.zeros((n, 2), dtype=np.float32)
        self.distance = np.zeros(n)
        self.time = np.zeros(n)
        self.collided = np.zeros(n, dtype=bool)
        self.certified = np.zeros(n, dtype=bool)
        self.redraws = np.zeros(n, dtype=np.int64)
        self._v = np.zeros(n)
        self._w = np.zeros(n)
        self.odometry = Odometry(odometry_config, rc.wheel_radius, rc.track_width, n)
        self._sim = [(j, las) for j, las in enumerate(lasers) if isinstance(las, SimulatedLMS200)]
        self.bias = {j: np.zeros((n, las.n_beams)) for j, las in self._sim}
        self._slip = 2 if odometry_config.slip > 0.0 else 0
        offset, self._normal_at = self._slip, {}
        uoffset, self._uniform_at = 0, {}
        for j, las in self._sim:
            self._normal_at[j] = offset
            self._uniform_at[j] = slice(uoffset, uoffset + las.n_uniforms)
            offset += las.n_normals
            uoffset += las.n_uniforms
        # one block of robots at a time: drawn, moved and observed while its numbers are hot
        self.block = min(n, BLOCK)
        self.normals = np.zeros((self.block, offset))
        self.uniforms = np.zeros((self.block, uoffset))
        self.readings: list[NDArray[np.float64]] = [np.zeros((n, las.geometry.n_beams))
                                                    for las in lasers]
        self._other_scans: dict[tuple[int, int], Scan] = {}
        self._grids: dict[int, tuple[Scenario, SegmentGrid]] = {}
        self._groups: list[tuple[SegmentGrid, NDArray[np.int64]]] | None = None
        self._people: set[int] = set()  # robots whose world has people
        self._no_people: dict[int, tuple[NDArray[Any], ...]] = {}  # no moving segments
        self._scratch: dict[tuple[int, int], tuple[NDArray[Any], ...]] = {}  # cast buffers

    # -- episodes ----------------------------------------------------------------------
    def _layout(self, k: int, scenario: Scenario, start: Pose2D | None, goal: Any
                ) -> tuple[Layout, World]:
        """Draw robot k's layout and build its world: redrawn until the robot's box at the
        start is clear of every wall and obstacle."""
        rc = self.robot_config
        for _ in range(START_TRIES):
            layout = scenario.sample(self.rngs[k], start=start, goal=goal)
            shared = self._grids.get(id(scenario))
            if layout.obstacles or shared is None or shared[0] is not scenario:
                world = World(layout)
                if not layout.obstacles:  # the nominal walls: this scenario's worlds share them
                    self._grids[id(scenario)] = (scenario, world.grid)
            else:
                world = World(layout, grid=shared[1])
            s = layout.start
            if not box_touches(world.grid, s.x, s.y, s.theta, 0.5 * rc.length, 0.5 * rc.width):
                return layout, world
            if start is not None:
                raise ValueError(f"reset option 'start' {start} puts the robot's box into a wall "
                                 f"in scenario {scenario.name!r}")
        raise ValueError(f"scenario {scenario.name!r}: no start pose in {START_TRIES} draws "
                         "leaves the robot clear of the walls; reduce the start jitter")

    def reset_robot(self, k: int, scenario: Scenario, start: Pose2D | None = None,
                    goal: Any = None) -> None:
        """Begin robot ``k``'s episode in ``scenario`` (its generator ``rngs[k]`` is set):
        draw its layout (``start``/``goal`` override the drawn ones), wheel errors and laser
        offsets, and zero its wheels, clock and odometry."""
        rng = self.rngs[k]
        layout, world = self._layout(k, scenario, start, goal)
        old = self.worlds[k]
        if old is None or old.grid is not world.grid:
            self._groups = None  # regrouped on the next step
        self.scenarios[k], self.layouts[k], self.worlds[k] = scenario, layout, world
        if world.n_movers:
            self._people.add(k)
        else:
            self._people.discard(k)
        errors = self.errors[k] = WheelErrors.draw(self.odometry_config, rng)
        self.scale[k] = (errors.left_scale, errors.right_scale)
        self.track[k] = self.robot_config.track_width * errors.track_scale
        for j, las in self._sim:
            self.bias[j][k] = las.draw_bias(rng)
        self.streams[k] = stream_seed(rng)
        s = layout.start
        self.x[k], self.y[k], self.angle[k] = s.x, s.y, s.theta
        self.start[k] = (s.x, s.y, s.theta)
        self.goal[k] = layout.goal
        g = Pose2D(layout.goal[0], layout.goal[1], 0.0).relative_to(s)
        b = POSITION_BOUND
        self.goal_odom[k] = (min(max(g.x, -b), b), min(max(g.y, -b), b))
        self.certified[k] = layout.certified
        self.redraws[k] = layout.redraws
        self.velocity[k] = 0.0
        self.wheels[k] = 0.0
        self.time[k] = 0.0
        self.collided[k] = False
        self.odometry.reset(k)

    def _grid_groups(self) -> list[tuple[SegmentGrid, NDArray[np.int64]]]:
        """Robots grouped by the static grid of their world (one group when they share)."""
        if self._groups is None:
            groups: dict[int, tuple[SegmentGrid, list[int]]] = {}
            for k, world in enumerate(self.worlds):
                groups.setdefault(id(world.grid), (world.grid, []))[1].append(k)
            self._groups = [(g, np.array(ks, dtype=np.int64)) for g, ks in groups.values()]
        return self._groups

    # -- stepping ----------------------------------------------------------------------
    def draw(self, stepping: NDArray[np.int64], resetting: NDArray[np.int64],
             lo: int = 0) -> None:
        """Each robot's random numbers of this step from its own noise stream, for the
        block of robots from ``lo``: the robots ``stepping`` draw wheel slip and their
        lasers' numbers, those just reset (``resetting``) only their lasers' numbers."""
        if self.normals.shape[1] or self.uniforms.shape[1]:
            if stepping.size:
                fill(self.streams, stepping, lo, self.normals, 0, self.uniforms)
            if resetting.size:
                fill(self.streams, resetting, lo, self.normals, self._slip, self.uniforms)

    def step(self, actions: NDArray[np.float64], rows: NDArray[np.int64], lo: int = 0) -> None:
        """Move robots ``rows`` (of the block from ``lo``) for one control step with wheel
        commands ``actions`` (len(rows), 2) [m/s] (clipped to the motor limit, then the
        acceleration limit), and count their odometry. Their draws come first (`draw`)."""
        c = self.robot_config
        wheel_speeds(rows, actions, self.wheels, self.scale, self.normals, lo,
                     self.odometry_config.slip, c.max_wheel_speed, c.max_wheel_accel * self.dt,
                     self.track, self._v, self._w)
        people = [k for k in rows.tolist() if k in self._people] if self._people else []
        before = {k: self.worlds[k].mover_centers.copy() for k in people}
        for k in people:
            self.worlds[k].advance_movers(self.dt)
        groups = self._grid_groups()
        for grid, group in groups:
            mine = rows if len(groups) == 1 else np.intersect1d(group, rows, assume_unique=True)
            if not mine.size:
                continue
            boxes, m_lo, m_hi = self._boxes(mine, before)
            drive(mine, self.x, self.y, self.angle, self._v, self._w, self.dt, c.substeps,
                  0.5 * c.length, 0.5 * c.width, grid, *boxes, m_lo, m_hi, self.velocity,
                  self.collided)
        self.odometry.advance(self.wheels, self.dt, rows)
        self.time[rows] += self.dt

    def _boxes(self, rows: NDArray[np.int64], before: dict[int, NDArray[np.float64]]
               ) -> tuple[tuple[NDArray[np.float64], ...], NDArray[np.int64], NDArray[np.int64]]:
        """People's squares of robots ``rows`` at the start and the end of the step and
        their half sides, and each robot's range in them (indexed by robot)."""
        lo = np.zeros(self.n, dtype=np.int64)
        hi = np.zeros(self.n, dtype=np.int64)
        if not before:
            return _NO_BOXES, lo, hi
        frm, to, half = [], [], []
        at = 0
        for k in rows.tolist():
            if k in before:
                world = self.worlds[k]
                frm.append(before[k])
                to.append(world.mover_centers)
                half.append(0.5 * world.mover_sizes)
                lo[k], hi[k] = at, at + world.n_movers
                at += world.n_movers
        if not frm:
            return _NO_BOXES, lo, hi
        return (np.concatenate(frm), np.concatenate(to), np.concatenate(half)), lo, hi

    # -- sensing -----------------------------------------------------------------------
    def outputs(self) -> tuple[dict[str, NDArray[Any]], dict[str, Any], NDArray[np.float64]]:
        """Fresh observation, info and reward arrays for every robot, for `observe`."""
        n = self.n
        obs: dict[str, NDArray[Any]] = {
            ("scan" if j == 0 else f"scan_{j}"): np.empty((n, las.geometry.n_beams), np.float32)
            for j, las in enumerate(self.lasers)}
        obs["odometry"] = np.empty((n, 3), dtype=np.float32)
        obs["goal"] = self.goal_odom.copy()
        info = {
            "pose": np.empty((n, 3)),
            "odom_pose": np.empty((n, 3)),
            "start_pose": self.start.copy(),
            "collision": np.empty(n, dtype=bool),
            "goal_reached": np.empty(n, dtype=bool),
            "distance_to_goal": np.empty(n),
            "sim_time": np.empty(n),
            "certified": self.certified.copy(),
            "redraws": self.redraws.copy(),
        }
        self.readings = [np.empty((n, las.geometry.n_beams)) for las in self.lasers]
        return obs, info, np.empty(n)

    def observe(self, out: tuple[dict[str, NDArray[Any]], dict[str, Any], NDArray[np.float64]],
                lo: int = 0, hi: int | None = None) -> None:
        """Observe the block of robots ``lo:hi`` (at most `block`) after their step or reset
        into rows ``lo:hi`` of the `outputs` ``out``: observations, info and the reward of the
        step (see `CorridorEnv`; meaningless for robots just reset). The readings go to
        ``readings``."""
        hi = self.n if hi is None else hi
        obs, info, reward = out
        odo = self.odometry
        rc = self.reward_config
        span = slice(lo, hi)
        whole = lo == 0 and hi == self.n  # the single env and small batches: no slicing

        def part(a: NDArray[Any]) -> NDArray[Any]:
            return a if whole else a[span]

        pose = part(info["pose"])
        distance = part(info["distance_to_goal"])
        _state(part(self.x), part(self.y), part(self.angle), part(self.goal), part(odo.x),
               part(odo.y), part(odo.theta), POSITION_BOUND, rc.goal_tolerance,
               part(self.distance), part(self.collided), rc.progress_weight, rc.time_cost,
               rc.collision_penalty, pose, part(info["odom_pose"]), part(obs["odometry"]),
               distance, part(info["goal_reached"]), part(reward))
        part(self.distance)[:] = distance
        for j, las in enumerate(self.lasers):
            scan_obs = part(obs["scan" if j == 0 else f"scan_{j}"])
            if isinstance(las, SimulatedLMS200):
                self._simulated(j, las, pose, lo, hi, scan_obs)
            else:
                for k in range(lo, hi):
                    scan = las.measure(self.worlds[k], Pose2D(*pose[k - lo]),
                                       float(self.time[k]), self.rngs[k])
                    self._other_scans[(j, k)] = scan
                    self.readings[j][k] = scan.ranges
                    scan_obs[k - lo] = scan.to_observation()
        part(info["collision"])[:] = part(self.collided)
        part(info["sim_time"])[:] = part(self.time)

    def _simulated(self, j: int, las: SimulatedLMS200, pose: NDArray[np.float64], lo: int,
                   hi: int, scan_obs: NDArray[np.float32]) -> None:
        n, b = hi - lo, las.n_beams
        per_beam = las.config.motion_distortion
        scratch = self._scratch.get((j, n))
        if scratch is None:  # buffers for blocks of n robots, reused step after step
            times = b if per_beam else 1
            scratch = self._scratch[(j, n)] = (*(np.empty(n * times) for _ in range(4)),
                                               np.empty((n, times)), np.empty((n, b)),
                                               np.empty((n, b), dtype=np.int64))
        px, py, pc, ps, heading, ranges, index = scratch
        las.sensor_poses(pose, self.velocity if n == self.n else self.velocity[lo:hi],
                         scratch[:5])
        groups = self._grid_groups()
        for grid, group in groups:
            if len(groups) == 1 and group.size == n:  # everyone shares the walls
                rows = group
            else:
                rows = group[np.searchsorted(group, lo):np.searchsorted(group, hi)]
            if not rows.size:
                continue
            moving, m_lo, m_hi = self._moving_segments(rows)
            if rows.size == n:
                args = (px, py, pc, ps)
            else:
                local = rows - lo
                sel = (local[:, None] * b + np.arange(b)).ravel() if per_beam else local
                args = (px[sel], py[sel], pc[sel], ps[sel])
            r = ranges if rows.size == n else np.empty((rows.size, b))
            i = index if rows.size == n else np.empty((rows.size, b), dtype=np.int64)
            cast_rays(*args, las.beam_cos, las.beam_sin, per_beam, las.cast_range, grid, moving,
                      m_lo, m_hi, r.reshape(-1), i.reshape(-1), las.sweep,
                      int((m_hi - m_lo).max()) if self._people else 0)
            if rows.size != n:
                ranges[rows - lo], index[rows - lo] = r, i
        worlds = self.worlds

        def directions(idx: NDArray[np.int64]) -> NDArray[np.float64]:
            return np.stack([worlds[lo + k].segment_direction(idx[k]) for k in range(n)])

        las.readings(ranges, index, heading, directions, self.normals[:n],
                     self.uniforms[:n, self._uniform_at[j]], self.bias[j][lo:hi],
                     self._normal_at[j], out=(self.readings[j][lo:hi], scan_obs))

    def _moving_segments(self, rows: NDArray[np.int64]
                         ) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.int64]]:
        """The people's edges of robots ``rows`` (point-direction form) and each one's range."""
        if not self._people:
            none = self._no_people.get(rows.size)
            if none is None:
                zeros = np.zeros(rows.size, dtype=np.int64)
                none = self._no_people[rows.size] = (np.zeros((0, 4)), zeros, zeros)
            return none
        parts = [self.worlds[k].moving_pd for k in rows.tolist()]
        counts = np.array([p.shape[0] for p in parts], dtype=np.int64)
        hi = np.cumsum(counts)
        lo = hi - counts
        if len(parts) == 1:
            return parts[0], lo, hi
        return (np.concatenate(parts) if hi[-1] else np.zeros((0, 4))), lo, hi

    def scan(self, j: int, k: int) -> Scan:
        """Laser ``j``'s latest scan of robot ``k`` as a REP-117 `Scan`."""
        las = self.lasers[j]
        if isinstance(las, SimulatedLMS200):
            return las.scan(self.readings[j][k], float(self.time[k]))
        return self._other_scans[(j, k)]

    def pose(self, k: int) -> Pose2D:
        """Robot ``k``'s true pose (world frame)."""
        a = float(self.angle[k])
        return Pose2D.checked(float(self.x[k]), float(self.y[k]),
                              a if -math.pi < a <= math.pi else wrap(a))

    def __repr__(self) -> str:
        return f"Core(n={self.n}, lasers={len(self.lasers)})"


@njit(cache=True, error_model="numpy")
def _state(x, y, angle, goal, ox, oy, otheta, bound, tolerance, previous, collided, progress,
           time_cost, penalty, pose, odom_pose, odom_obs, distance, reached, reward):
    """The robots' true poses (headings wrapped), odometry poses and observations (positions
    clipped to +/- ``bound``), distances to the goal, whether it is reached, and the reward
    ``progress * (previous - distance) - time_cost - penalty * collided``."""
    for k in range(x.shape[0]):
        a = angle[k]
        pose[k, 0] = x[k]
        pose[k, 1] = y[k]
        pose[k, 2] = a if -math.pi < a <= math.pi else wrap(a)
        odom_pose[k, 0] = ox[k]
        odom_pose[k, 1] = oy[k]
        odom_pose[k, 2] = otheta[k]
        odom_obs[k, 0] = min(max(ox[k], -bound), bound)
        odom_obs[k, 1] = min(max(oy[k], -bound), bound)
        odom_obs[k, 2] = otheta[k]
        d = math.hypot(goal[k, 0] - x[k], goal[k, 1] - y[k])
        distance[k] = d
        reached[k] = d <= tolerance
        reward[k] = progress * (previous[k] - d) - time_cost - (penalty if collided[k] else 0.0)
