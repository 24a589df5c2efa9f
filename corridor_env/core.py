"""The simulation core: N robots, each in a world of its own, stepped together.

`CorridorEnv` is its N = 1 view and `CorridorVectorEnv` its N-robot view; everything
that happens to a robot happens here, once, for all of them: the per-episode draws
(layout, wheel errors, laser offsets), the wheel limits, the physics and its contacts
(`corridor_env.physics`), the encoders and dead reckoning (`corridor_env.odometry`), the
lasers (`corridor_env.lms200_model` and any other `LaserSource`), reward, termination and
the observation. A step is one call of the `corridor_env.tick` kernel per static grid
(all stages fused, on packed arrays: profiled, numba's per-argument cost of a chain of
stage kernels was a third of an env.step), plus any non-simulated laser's ``measure``.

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
from numpy.typing import NDArray

from corridor_env import tick as t
from corridor_env.config import OdometryConfig, RewardConfig, RobotConfig
from corridor_env.geometry import Pose2D, Scan
from corridor_env.laser_source import LaserSource
from corridor_env.lms200_model import SimulatedLMS200
from corridor_env.noise import fill, stream_seed
from corridor_env.odometry import WheelErrors, wrap
from corridor_env.physics import box_touches
from corridor_env.raycast import SegmentGrid
from corridor_env.scenarios import Layout, Scenario
from corridor_env.world import W_END, World

__all__ = ["Core", "Outputs", "POSITION_BOUND", "START_TRIES", "BLOCK"]

POSITION_BOUND = 1000.0
"""[m] bound of the odometry and goal observations (values are clipped to it)."""
START_TRIES = 100
BLOCK = 64
"""Robots per block: `Core.draw` and `Core.tick` work on one block of robots
``lo:lo + BLOCK`` at a time, so its random numbers and scans stay in cache."""
_ZERO_TO_GOAL = (0.0,) * (t.GOAL - t.VEL)  # a reset robot's velocity, clock, distance
_ZERO_FROM_COLLIDED = (0.0,) * (t.N_BODY - t.COLLIDED)  # ... contact flag and odometry
_NO_PEOPLE = np.zeros((0, 5))
_NO_MOVING = np.zeros((0, 4))
_NO_WALKERS = np.zeros((0, W_END + 1))
_NO_ROUTE = np.zeros((0, 3))

Outputs = tuple[NDArray[np.float64], NDArray[np.float32], NDArray[np.bool_]]
"""A step's outputs for every robot: float64, float32 and bool buffers (`Core.outputs`)."""


class Core:
    """``n`` robots with the given lasers (one set, the same for every robot), configs and
    control step ``dt`` [s]. The robots' state is ``body`` (one row per robot, columns
    `corridor_env.tick`); `reset_robot` starts a robot's episode, `draw` its step's random
    numbers, `tick` steps and observes robots into the buffers of `outputs`."""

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
        rc, oc, wc = robot_config, odometry_config, reward_config
        self.body = np.zeros((n, t.N_BODY))
        self.body[:, t.SCALE:t.SCALE + 2] = 1.0
        self.body[:, t.TRACK] = rc.track_width
        self.wheels = self.body[:, t.WHEEL:t.WHEEL + 2]  # nominal wheel surface speeds [m/s]
        self.start = np.zeros((n, 3))
        self.certified = np.zeros(n, dtype=bool)
        self.redraws = np.zeros(n, dtype=np.int64)
        rad_per_tick = 2.0 * math.pi / oc.encoder_ticks
        self.params = np.zeros(t.N_PARAMS)
        self.params[:] = (oc.slip, rc.max_wheel_speed, rc.max_wheel_accel * dt, dt, rc.substeps,
                          0.5 * rc.length, 0.5 * rc.width,
                          dt * (1.0 / (rc.wheel_radius * rad_per_tick)), rad_per_tick * rc.wheel_radius,
                          rc.track_width, wc.progress_weight, wc.time_cost,
                          wc.collision_penalty, wc.goal_tolerance, POSITION_BOUND)
        self._slip = 2 if oc.slip > 0.0 else 0
        self._sim = [(j, las) for j, las in enumerate(lasers) if isinstance(las, SimulatedLMS200)]
        self._others = [(j, las) for j, las in enumerate(lasers)
                        if not isinstance(las, SimulatedLMS200)]
        self._sim_ids = {j for j, _ in self._sim}
        # the output buffers' layout: every laser's readings (float64) and observation
        # (float32), n rows each, then the state
        beams = [las.geometry.n_beams for las in lasers]
        starts = np.concatenate([[0], np.cumsum(beams)]) * n
        self.scan_at = [int(a) for a in starts[:-1]]
        self._scan_plan: list[tuple[int, LaserSource, bool, int, int]] = [  # for `scans`
            (j, las, j in self._sim_ids, self.scan_at[j], beams[j])
            for j, las in enumerate(lasers)]
        s64 = s32 = int(starts[-1])
        self.at = np.array([s64, s64 + 3 * n, s64 + 6 * n, s64 + 7 * n, s64 + 8 * n, s32,
                            s32 + 3 * n, 0, n], dtype=np.int64)
        self._sizes = (s64 + 9 * n, s32 + 5 * n, 2 * n)
        # the simulated lasers as rows of numbers and beam tables; their random numbers
        self.lasers_table = np.zeros((len(self._sim), t.N_LASER))
        b_max = max([las.n_beams for _, las in self._sim], default=1)
        self.tables = np.zeros((len(self._sim), 4, b_max))
        normal_at, uniform_at, bias_at = self._slip, 0, 0
        for row, (j, las) in enumerate(self._sim):
            m = las.mount
            a0, inv_inc = las.sweep if las.sweep is not None else (0.0, 0.0)
            self.lasers_table[row, :t.L_MODEL] = (
                las.n_beams, normal_at, uniform_at, las.n_uniforms, bias_at, self.scan_at[j],
                self.scan_at[j], m.x, m.y, m.theta, las.config.motion_distortion, a0, inv_inc,
                las.cast_range)
            self.lasers_table[row, t.L_MODEL:] = las.model
            self.tables[row, :, :las.n_beams] = las.table.T
            normal_at += las.n_normals
            uniform_at += las.n_uniforms
            bias_at += las.n_beams
        self.bias = np.zeros((n, bias_at))
        self._bias_at = {j: int(self.lasers_table[row, t.L_BIAS_AT])
                         for row, (j, _) in enumerate(self._sim)}
        self.block = min(n, BLOCK)
        self.normals = np.zeros((self.block, normal_at))
        self.uniforms = np.zeros((self.block, uniform_at))
        self.out: Outputs = self.outputs()
        self._view_plan = self._view_cuts()
        self._scan_keys = [key for key, *_ in self._view_plan[1][6:]]
        self._other_scans: dict[tuple[int, int], Scan] = {}
        self._grids: dict[int, tuple[Scenario, SegmentGrid]] = {}
        self._groups: list[tuple[SegmentGrid, NDArray[np.int64]]] | None = None
        # every robot's people in one set of arrays (`_movers`), their rows in it: people,
        # edges, route
        self._movers: tuple[NDArray[np.float64], ...] | None = None
        self.ranges = np.zeros((n, 5), dtype=np.int64)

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
        draw its layout (``start``/``goal`` override the drawn ones), wheel errors, laser
        offsets and noise stream, and zero its wheels, clock and odometry."""
        rng = self.rngs[k]
        layout, world = self._layout(k, scenario, start, goal)
        old = self.worlds[k]
        if old is None or old.grid is not world.grid:
            self._groups = None  # regrouped on the next tick
        self.scenarios[k], self.layouts[k], self.worlds[k] = scenario, layout, world
        self._seat_movers(k, old, world)
        errors = self.errors[k] = WheelErrors.draw(self.odometry_config, rng)
        for j, las in self._sim:
            at = self._bias_at[j]
            self.bias[k, at:at + las.n_beams] = las.draw_bias(rng)
        self.streams[k] = stream_seed(rng)
        s = layout.start
        gx, gy = float(layout.goal[0]), float(layout.goal[1])
        # the goal in the start's frame, the products of `Pose2D.relative_to` without its
        # two Pose2Ds (measured: 1.5 -> 0.3 us a reset)
        c, sn = math.cos(s.theta), math.sin(s.theta)
        dx, dy = gx - s.x, gy - s.y
        b = POSITION_BOUND
        self.body[k] = (s.x, s.y, s.theta, 0.0, 0.0, errors.left_scale, errors.right_scale,
                        self.robot_config.track_width * errors.track_scale, *_ZERO_TO_GOAL,
                        layout.goal[0], layout.goal[1], min(max(c * dx + sn * dy, -b), b),
                        min(max(-sn * dx + c * dy, -b), b), *_ZERO_FROM_COLLIDED)
        self.start[k] = (s.x, s.y, s.theta)
        self.certified[k] = layout.certified
        self.redraws[k] = layout.redraws

    def _grid_groups(self) -> list[tuple[SegmentGrid, NDArray[np.int64]]]:
        """Robots grouped by the static grid of their world (one group when they share)."""
        if self._groups is None:
            groups: dict[int, tuple[SegmentGrid, list[int]]] = {}
            for k, world in enumerate(self.worlds):
                groups.setdefault(id(world.grid), (world.grid, []))[1].append(k)
            self._groups = [(g, np.array(ks, dtype=np.int64)) for g, ks in groups.values()]
        return self._groups

    # -- stepping ----------------------------------------------------------------------
    def draw(self, rows: NDArray[np.int64], moves: NDArray[np.bool_], lo: int = 0) -> None:
        """The random numbers of this step of robots ``rows`` (of the block of robots from
        ``lo``), each from its own noise stream, in one call: the robots that move
        (``moves``) draw wheel slip and their lasers' numbers, the others (just reset) only
        their lasers' numbers."""
        if rows.size and (self.normals.shape[1] or self.uniforms.shape[1]):
            fill(self.streams, rows, moves, lo, self.normals, self._slip, self.uniforms)

    def outputs(self) -> Outputs:
        """Fresh output buffers for every robot (float64, float32, bool), for `tick`."""
        s64, s32, sb = self._sizes
        self.out = (np.empty(s64), np.empty(s32, dtype=np.float32), np.empty(sb, dtype=bool))
        return self.out

    def tick(self, rows: NDArray[np.int64], moves: NDArray[np.bool_],
             actions: NDArray[np.float64], lo: int = 0) -> None:
        """Step the robots ``rows[moves]`` (of the block from ``lo``; their draws come
        first, `draw`) for one control step with wheel commands ``actions`` (len(rows), 2)
        [m/s] (clipped to the motor limit, then the acceleration limit), and observe every
        robot of ``rows`` into `out` (for robots just reset: their first observation; their
        reward is meaningless)."""
        out64, out32, outb = self.out
        groups = self._grid_groups()
        for grid, group in groups:
            if len(groups) == 1:
                mine, mv, act = rows, moves, actions
            else:
                pick = np.isin(rows, group)
                if not pick.any():
                    continue
                mine, mv, act = rows[pick], moves[pick], actions[pick]
            people, moving, walkers, route = self._gather_movers()
            t.tick(mine, mv, act, lo, self.body, self.params, self.normals, self.uniforms,
                   self.lasers_table, self.tables, self.bias, grid.frame, grid.cell_start,
                   grid.cell_items, grid.cell_segments, grid.segments, grid.point_direction,
                   people, self.ranges, moving, walkers, route, out64, out32, outb, self.at)
        for j, las in self._others:
            b = las.geometry.n_beams
            for k in rows.tolist():
                p = self.at[t.AT_POSE] + 3 * k
                scan = las.measure(self.worlds[k], Pose2D(*out64[p:p + 3].tolist()),
                                   float(self.body[k, t.TIME]), self.rngs[k])
                self._other_scans[(j, k)] = scan
                at = self.scan_at[j] + k * b
                out64[at:at + b] = scan.ranges
                out32[at:at + b] = scan.to_observation()

    def _seat_movers(self, k: int, old: World | None, world: World) -> None:
        """Robot k's new world keeps its movers in the gathered arrays (`_gather_movers`),
        in the rows of the old world's when they fit (the same scenario's people: no
        gathering of every robot's on each reset), else all are gathered on the next tick."""
        if not (world.n_movers or (old is not None and old.n_movers)):
            return
        if (self._movers is None or old is None or old.n_movers != world.n_movers
                or old.route.shape != world.route.shape):
            self._movers = None
            return
        people, moving, walkers, route = self._movers
        a, b, _, _, r = self.ranges[k].tolist()
        old.adopt(old.people.copy(), old.moving_pd.copy(), old.walkers.copy())  # its own again
        world.adopt(people[a:b], moving[4 * a:4 * b], walkers[a:b])
        route[r:r + world.route.shape[0]] = world.route

    def _gather_movers(self) -> tuple[NDArray[np.float64], ...]:
        """Every robot's people (centre before and after the step, half side), their edges,
        walkers and routes (`corridor_env.world.walk`), in one set of arrays that the
        worlds keep their movers in (`World.adopt`) and the step kernel walks them in, and
        each robot's rows in them (`ranges`); gathered again after a reset changed them."""
        if self._movers is None:
            if not any(w.n_movers for w in self.worlds):
                self._movers = (_NO_PEOPLE, _NO_MOVING, _NO_WALKERS, _NO_ROUTE)
                self.ranges[:] = 0
                return self._movers
            counts = np.array([w.n_movers for w in self.worlds], dtype=np.int64)
            hi = np.cumsum(counts)
            route_hi = np.cumsum([w.route.shape[0] for w in self.worlds])
            self.ranges[:, 0], self.ranges[:, 1] = hi - counts, hi
            self.ranges[:, 2], self.ranges[:, 3] = 4 * (hi - counts), 4 * hi
            self.ranges[:, 4] = route_hi - [w.route.shape[0] for w in self.worlds]
            people = np.empty((hi[-1], 5))
            moving = np.empty((4 * hi[-1], 4))
            walkers = np.empty((hi[-1], W_END + 1))
            for k, w in enumerate(self.worlds):
                a, b = self.ranges[k, 0], self.ranges[k, 1]
                w.adopt(people[a:b], moving[4 * a:4 * b], walkers[a:b])
            self._movers = (people, moving, walkers,
                            np.concatenate([w.route for w in self.worlds]))
        return self._movers

    # -- reading the outputs -----------------------------------------------------------
    def readings(self, j: int) -> NDArray[np.float64]:
        """Laser ``j``'s latest REP-117 ranges of every robot, (n, B) [m]."""
        b = self.lasers[j].geometry.n_beams
        at = self.scan_at[j]
        return self.out[0][at:at + self.n * b].reshape(self.n, b)

    def scan(self, j: int, k: int) -> Scan:
        """Laser ``j``'s latest scan of robot ``k`` as a REP-117 `Scan`."""
        las = self.lasers[j]
        if j in self._sim_ids:
            b = las.geometry.n_beams
            at = self.scan_at[j] + k * b
            return las.scan(self.out[0][at:at + b], self.body[k, t.TIME].item())
        return self._other_scans[(j, k)]

    def scans(self, k: int) -> tuple[Scan, ...]:
        """Every laser's latest scan of robot ``k``, as `scan` gives them, in laser order:
        the stamp read once for all (measured: 0.3 us a laser less on an env.step)."""
        stamp = self.body.item(k, t.TIME)  # ndarray.item(i, j): no scalar object between
        out64 = self.out[0]
        return tuple([las.scan(out64[at + k * b:at + (k + 1) * b], stamp) if sim
                       else self._other_scans[(j, k)]
                       for j, las, sim, at, b in self._scan_plan])

    def views(self) -> tuple[dict[str, NDArray[Any]], dict[str, NDArray[Any]], NDArray[np.float64]]:
        """The latest outputs as the vector env's observation dict, info dict (REP-117 scans
        under ``scan``, ``scan_1``, ...) and rewards, (n, ...) arrays each: views of the
        buffers, cut where `_view_cuts` says (Python ints; measured: 7.5 -> 4 us a step
        at 64 robots)."""
        bufs = self.out
        obs_plan, info_plan, reward_at = self._view_plan
        obs = {key: bufs[buf][a:b].reshape(shape) for key, buf, a, b, shape in obs_plan}
        pose, odom, collision, reached, distance, time, *scans = [
            bufs[buf][a:b].reshape(shape) for _, buf, a, b, shape in info_plan]
        info = {"pose": pose, "odom_pose": odom, "start_pose": self.start.copy(),
                "collision": collision, "goal_reached": reached, "distance_to_goal": distance,
                "sim_time": time, "certified": self.certified.copy(),
                "redraws": self.redraws.copy()}
        info.update(zip(self._scan_keys, scans, strict=True))
        return obs, info, bufs[0][reward_at:reward_at + self.n]

    def _view_cuts(self) -> tuple[list[tuple[str, int, int, int, tuple[int, ...]]], ...]:
        """Where `views` cuts the buffers: (key, buffer, start, stop, shape) of each
        observation and info entry, in their order, and the rewards' offset."""
        n, at = self.n, [int(a) for a in self.at]
        scans = [("scan" if j == 0 else f"scan_{j}", self.scan_at[j],
                  las.geometry.n_beams) for j, las in enumerate(self.lasers)]
        obs = [(key, 1, a, a + n * b, (n, b)) for key, a, b in scans]
        obs += [("odometry", 1, at[t.AT_ODOM_OBS], at[t.AT_ODOM_OBS] + 3 * n, (n, 3)),
                ("goal", 1, at[t.AT_GOAL_OBS], at[t.AT_GOAL_OBS] + 2 * n, (n, 2))]
        info = [("pose", 0, at[t.AT_POSE], at[t.AT_POSE] + 3 * n, (n, 3)),
                ("odom_pose", 0, at[t.AT_ODOM], at[t.AT_ODOM] + 3 * n, (n, 3)),
                ("collision", 2, at[t.AT_COLLISION], at[t.AT_COLLISION] + n, (n,)),
                ("goal_reached", 2, at[t.AT_REACHED], at[t.AT_REACHED] + n, (n,)),
                ("distance_to_goal", 0, at[t.AT_DISTANCE], at[t.AT_DISTANCE] + n, (n,)),
                ("sim_time", 0, at[t.AT_TIME], at[t.AT_TIME] + n, (n,))]
        info += [(key, 0, a, a + n * b, (n, b)) for key, a, b in scans]
        return obs, info, at[t.AT_REWARD]

    def pose(self, k: int) -> Pose2D:
        """Robot ``k``'s true pose (world frame)."""
        a = float(self.body[k, t.ANGLE])
        return Pose2D.checked(float(self.body[k, t.X]), float(self.body[k, t.Y]),
                              a if -math.pi < a <= math.pi else wrap(a))

    def __repr__(self) -> str:
        return f"Core(n={self.n}, lasers={len(self.lasers)})"
