"""`CorridorVectorEnv`: N robots stepped in one process with one batched ray cast.

Made by ``gymnasium.make_vec("corridor_env/Corridor-v0", num_envs=N)`` (the registration's
``vector_entry_point``). The sub-environments share one world: the walls, the random
obstacles and the walking people are drawn at ``reset(seed=...)`` and stay for every
sub-episode until the next full reset; each robot has its own start, goal, wheel errors,
odometry and laser noise, and the robots neither see nor touch each other. Robot motion
is the same as in `CorridorEnv` (pymunk boxes driven by their wheels, set and read in bulk
through ``pymunk.batch``); all scans are one call of the ray-cast kernel.

Autoreset follows Gymnasium's ``AutoresetMode.NEXT_STEP``: the step after a sub-env
terminates or truncates resets it, ignores its action and returns its first observation
with reward 0. ``max_episode_steps`` (from the registration: 1000) truncates.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pymunk
import pymunk.batch as pb
import shapely
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from corridor_env.config import build
from corridor_env.env import POSITION_BOUND, START_TRIES, RewardConfig, single_spaces
from corridor_env.geometry import wrap_angle
from corridor_env.lms200_model import LMS200Config, SimulatedLMS200
from corridor_env.odometry import BatchOdometry, OdometryConfig
from corridor_env.robot import RobotConfig, fits
from corridor_env.scenarios import Scenario, load
from corridor_env.world import ROBOT_COLLISION_TYPE, World

__all__ = ["CorridorVectorEnv"]

_SET_FIELDS = pb.BodyFields.VELOCITY | pb.BodyFields.ANGULAR_VELOCITY
_GET_FIELDS = pb.BodyFields.POSITION | pb.BodyFields.ANGLE | pb.BodyFields.VELOCITY
_ARBITER_FIELDS = pb.ArbiterFields.BODY_A_ID | pb.ArbiterFields.BODY_B_ID
_INFO_MASKS = tuple(f"_{k}" for k in ("pose", "odom_pose", "start_pose", "collision",
                                      "goal_reached", "distance_to_goal", "sim_time"))


class CorridorVectorEnv(VectorEnv):
    """``num_envs`` robots in one shared corridor world (see the module docstring).

    Spaces, reward and termination are those of `CorridorEnv`, batched. ``info`` holds
    arrays: ``pose`` (N, 3) true world poses, ``odom_pose`` (N, 3) odometry-frame
    poses, ``start_pose`` (N, 3), ``collision``, ``goal_reached`` (N,) bool,
    ``distance_to_goal`` [m], ``sim_time`` [s] (N,), each with its ``_key`` mask.
    ``reset(options=)`` takes ``scenario`` (switch scenario for all sub-envs).
    Only the simulated LMS 200 is supported (``laser_config``).
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 8,
        scenario: str | Path | Scenario = "straight",
        *,
        laser_config: LMS200Config | Mapping[str, Any] | None = None,
        robot_config: RobotConfig | Mapping[str, Any] | None = None,
        odometry_config: OdometryConfig | Mapping[str, Any] | None = None,
        reward_config: RewardConfig | Mapping[str, Any] | None = None,
        dt: float = 0.1,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if render_mode is not None:
            raise ValueError("CorridorVectorEnv does not render; use CorridorEnv for render_mode")
        if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        if max_episode_steps is not None and (not isinstance(max_episode_steps, int)
                                              or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps must be a positive integer or None, "
                             f"got {max_episode_steps!r}")
        self.num_envs = num_envs
        self.render_mode = None
        self.dt = float(dt)
        self.max_episode_steps = max_episode_steps
        self.scenario = load(scenario)
        self.robot_config = build(RobotConfig, robot_config)
        self.odometry_config = build(OdometryConfig, odometry_config)
        self.reward_config = build(RewardConfig, reward_config)
        self.laser = SimulatedLMS200(build(LMS200Config, laser_config))
        self.scan_geometry = self.laser.geometry
        self.single_action_space, self.single_observation_space = single_spaces(
            self.robot_config, [self.laser])
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        n = num_envs
        self.odometry = BatchOdometry(self.odometry_config, self.robot_config.wheel_radius,
                                      self.robot_config.track_width, n)
        self.world: World | None = None
        self._wheels = np.zeros((n, 2))
        self._scale = np.ones((n, 2))  # true/nominal wheel diameters
        self._track = np.full(n, self.robot_config.track_width)  # true track widths
        self._bias = np.zeros((n, self.laser.config.n_beams))
        self._start = np.zeros((n, 3))
        self._goal = np.zeros((n, 2))
        self._goal_odom = np.zeros((n, 2), dtype=np.float32)
        self._distance = np.zeros(n)
        self._steps = np.zeros(n, dtype=np.int64)
        self._time = np.zeros(n)
        self._pending_reset = np.zeros(n, dtype=bool)
        self._pose = np.zeros((n, 3))
        self._velocity = np.zeros((n, 3))

    # -- world and robots ---------------------------------------------------------------
    def _build_world(self) -> None:
        layout = self.scenario.sample(self.np_random)
        world = World(layout)
        c = self.robot_config
        moment = pymunk.moment_for_box(c.mass, (c.length, c.width))
        self._bodies = []
        for _ in range(self.num_envs):
            body = pymunk.Body(c.mass, moment)
            shape = pymunk.Poly.create_box(body, (c.length, c.width))
            shape.collision_type = ROBOT_COLLISION_TYPE
            shape.filter = pymunk.ShapeFilter(group=1)  # robots pass through each other
            shape.friction = 0.5
            world.space.add(body, shape)
            self._bodies.append(body)
        ids = pb.Buffer()
        pb.get_space_bodies(world.space, pb.BodyFields.BODY_ID, ids)
        order = list(memoryview(ids.int_buf()).cast("P"))
        rows = np.array([order.index(b.id) for b in self._bodies])
        first = int(rows[0])
        contiguous = np.array_equal(rows, np.arange(first, first + len(rows)))
        # the robots' rows in pymunk's body order; a slice (a view, faster) when contiguous
        self._robot_rows = slice(first, first + len(rows)) if contiguous else rows
        self._mover_rows = [(order.index(m.body.id), m) for m in world.movers]
        self._robot_of_id = {b.id: k for k, b in enumerate(self._bodies)}
        self._n_bodies = len(order)
        # velocities to set, one row per body in pymunk's order; the set-buffer wraps this
        # array once (pymunk must never grow it), reads go through their own buffer
        layout = pb.get_body_layout(_SET_FIELDS)
        self._vel_col = layout[pb.BodyFields.VELOCITY][0]
        self._ang_col = layout[pb.BodyFields.ANGULAR_VELOCITY][0]
        self._set_buf = np.zeros((self._n_bodies, layout.float_stride))
        get = pb.get_body_layout(_GET_FIELDS)  # columns of the state read after a step
        self._get_cols = (get[pb.BodyFields.POSITION][0], get[pb.BodyFields.ANGLE][0],
                          get[pb.BodyFields.VELOCITY][0])
        self._setter = pb.Buffer()
        self._setter.set_float_buf(self._set_buf)
        self._buffer = pb.Buffer()
        self.world = world

    def _reset_robots(self, which: np.ndarray) -> None:
        """New start, goal, wheel errors and laser offsets for the sub-envs in ``which``."""
        rng = self.np_random
        layout = self.world.layout
        cfg = self.odometry_config
        amplitude = self.laser.config.systematic_amplitude
        for k in which:
            for _ in range(START_TRIES):
                start = self.scenario.draw_start(rng)
                if fits(self.robot_config, layout.free_space, start):
                    break
            else:
                raise ValueError(f"scenario {self.scenario.name!r}: no start pose in {START_TRIES} "
                                 "draws leaves the robot clear of the walls")
            for _ in range(START_TRIES):
                goal = self.scenario.draw_goal(rng)
                if shapely.contains_xy(layout.free_space, goal[0], goal[1]):
                    break
            else:
                raise ValueError(f"scenario {self.scenario.name!r}: no goal in {START_TRIES} draws "
                                 "lies in free space")
            body = self._bodies[k]
            body.position = (start.x, start.y)
            body.angle = start.theta
            body.velocity = (0.0, 0.0)
            body.angular_velocity = 0.0
            self._start[k] = self._pose[k] = (start.x, start.y, start.theta)
            self._goal[k] = goal
            # the goal in the odometry frame: `Pose2D.relative_to`'s arithmetic, without
            # building two poses per robot
            c, s = math.cos(start.theta), math.sin(start.theta)
            dx, dy = goal[0] - start.x, goal[1] - start.y
            gx, gy = c * dx + s * dy, -s * dx + c * dy
            b = POSITION_BOUND
            self._goal_odom[k] = (min(max(gx, -b), b), min(max(gy, -b), b))
            d0, d1, d2 = rng.standard_normal(3).tolist()
            self._scale[k] = (1.0 + cfg.wheel_diameter_error * d0,
                              1.0 + cfg.wheel_diameter_error * d1)
            self._track[k] = self.robot_config.track_width * (1.0 + cfg.track_width_error * d2)
            if amplitude > 0:
                self._bias[k] = rng.uniform(-amplitude, amplitude, self._bias.shape[1])
            else:
                self._bias[k] = 0.0
            self._distance[k] = math.hypot(goal[0] - start.x, goal[1] - start.y)
        for k in which:
            self.world.space.reindex_shapes_for_body(self._bodies[k])
        self._wheels[which] = 0.0
        self._velocity[which] = 0.0
        self._steps[which] = 0
        self._time[which] = 0.0
        self.odometry.reset(which)

    # -- gymnasium API ------------------------------------------------------------------
    def reset(self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None):
        if isinstance(seed, list | tuple):
            seed = int(np.random.SeedSequence(list(seed)).generate_state(1)[0])
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - {"scenario"})
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; valid: ['scenario']")
        if "scenario" in options:
            self.scenario = load(options["scenario"])
        self._build_world()
        everyone = np.arange(self.num_envs)
        self._reset_robots(everyone)
        self._pending_reset[:] = False
        obs, info = self._observe(np.zeros(self.num_envs, dtype=bool))
        return obs, info

    def _check_actions(self, actions: Any) -> np.ndarray:
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"actions must be ({self.num_envs}, 2) wheel speeds [m/s]") from None
        if a.shape != (self.num_envs, 2):
            raise ValueError(f"actions must have shape ({self.num_envs}, 2), got {a.shape}")
        if not np.all(np.isfinite(a)):
            bad = sorted({int(i) for i in np.argwhere(~np.isfinite(a))[:, 0]})
            raise ValueError(f"actions must be finite wheel speeds [m/s]; sub-env(s) {bad} are not")
        return a

    def step(self, actions: Any):
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        a = self._check_actions(actions)
        rng = self.np_random
        c = self.robot_config
        n = self.num_envs
        restarting = np.flatnonzero(self._pending_reset)
        if restarting.size:
            self._reset_robots(restarting)
        # wheels: motor limit, then acceleration limit (as `Robot.command`)
        dv = c.max_wheel_accel * self.dt
        # np.minimum/np.maximum: np.clip's own arithmetic without its Python wrapper
        target = np.minimum(np.maximum(a, -c.max_wheel_speed), c.max_wheel_speed)
        self._wheels = np.minimum(np.maximum(target, self._wheels - dv), self._wheels + dv)
        if restarting.size:
            self._wheels[restarting] = 0.0
        slip = self.odometry.slip_factors(rng)
        ground = self._wheels * self._scale * slip
        v = (ground[:, 0] + ground[:, 1]) / 2.0  # the mean, as np.mean computes it
        w = (ground[:, 1] - ground[:, 0]) / self._track
        collided = self._physics(v, w)
        self.odometry.advance(self._wheels, self.dt)
        self._time += self.dt
        self._steps += 1
        if restarting.size:  # a restarted robot stood still: its episode begins now
            self._time[restarting] = 0.0
            self._steps[restarting] = 0
        prev = self._distance  # `_observe` binds a new array
        obs, info = self._observe(collided)
        rc = self.reward_config
        reward = rc.progress_weight * (prev - self._distance) - rc.time_cost
        reward -= rc.collision_penalty * collided
        terminated = collided | info["goal_reached"]
        if self.max_episode_steps is not None:
            truncated = (self._steps >= self.max_episode_steps) & ~terminated
        else:
            truncated = np.zeros(n, dtype=bool)
        if restarting.size:  # the first observation of a new episode
            reward[restarting] = 0.0
            terminated[restarting] = False
            truncated[restarting] = False
            info["collision"][restarting] = False
        self._pending_reset = terminated | truncated
        return obs, reward, terminated, truncated, info

    def _physics(self, v: np.ndarray, w: np.ndarray) -> np.ndarray:
        """Drive all robots through the pymunk substeps; returns who touched anything."""
        world = self.world
        space = world.space
        substeps = self.robot_config.substeps
        h = self.dt / substeps
        targets = world.aim_movers(self.dt)
        collided = np.zeros(self.num_envs, dtype=bool)
        rows = self._robot_rows
        buf = self._set_buf
        vc, ac = self._vel_col, self._ang_col
        for row, m in self._mover_rows:
            buf[row, vc:vc + 2] = m.body.velocity
        theta = self._pose[:, 2]
        half_turn = 0.5 * w * h
        buf[rows, ac] = w
        for substep in range(substeps):
            a = theta + half_turn  # heading at mid-step, as `Robot.before_substep`
            buf[rows, vc] = v * np.cos(a)
            buf[rows, vc + 1] = v * np.sin(a)
            pb.set_space_bodies(space, _SET_FIELDS, self._setter)
            space.step(h)
            self._buffer.clear()
            pb.get_space_arbiters(space, _ARBITER_FIELDS, self._buffer)
            for body_id in memoryview(self._buffer.int_buf()).cast("P"):
                k = self._robot_of_id.get(body_id)
                if k is not None:
                    collided[k] = True
            if substep + 1 < substeps:  # the next substep's heading
                self._buffer.clear()
                pb.get_space_bodies(space, pb.BodyFields.ANGLE, self._buffer)
                # a copy: with `rows` a slice this would view the buffer that is reused
                theta = np.frombuffer(self._buffer.float_buf(), dtype=np.float64)[rows].copy()
        world.place_movers(targets)
        self._buffer.clear()
        pb.get_space_bodies(space, _GET_FIELDS, self._buffer)
        state = np.frombuffer(self._buffer.float_buf(), dtype=np.float64).reshape(self._n_bodies, -1)
        pp, pa, pv = self._get_cols
        self._pose[:, 0] = state[rows, pp]
        self._pose[:, 1] = state[rows, pp + 1]
        self._pose[:, 2] = wrap_angle(state[rows, pa])
        self._velocity[:, 0] = state[rows, pv]
        self._velocity[:, 1] = state[rows, pv + 1]
        self._velocity[:, 2] = w
        world.time += self.dt
        return collided

    def _observe(self, collided: np.ndarray):
        laser = self.laser
        lc = laser.config
        mount = laser.mount
        pose = self._pose
        n, b = self.num_envs, lc.n_beams
        c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
        ranges = np.empty(n * b)
        index = np.empty(n * b, dtype=np.int64)
        if lc.motion_distortion:
            t = lc.beam_times()[None, :]
            th = pose[:, 2:3] + self._velocity[:, 2:3] * t
            ct, st = np.cos(th), np.sin(th)
            px = pose[:, 0:1] + self._velocity[:, 0:1] * t + ct * mount.x - st * mount.y
            py = pose[:, 1:2] + self._velocity[:, 1:2] * t + st * mount.x + ct * mount.y
            heading = th + mount.theta
            self.world.cast_beams(px.ravel(), py.ravel(), np.cos(heading).ravel(),
                                  np.sin(heading).ravel(), np.tile(laser.beam_cos, n),
                                  np.tile(laser.beam_sin, n), True, laser.cast_range, ranges,
                                  index)
        else:
            px = pose[:, 0] + c * mount.x - s * mount.y
            py = pose[:, 1] + s * mount.x + c * mount.y
            heading = (pose[:, 2] + mount.theta)[:, None]
            self.world.cast_beams(px, py, np.cos(heading[:, 0]), np.sin(heading[:, 0]),
                                  laser.beam_cos, laser.beam_sin, False, laser.cast_range,
                                  ranges, index)
        _, scan_obs = laser.readings(ranges.reshape(n, b), index.reshape(n, b), heading, self.world,
                                     self.np_random, bias=self._bias)
        odo = self.odometry
        bound = POSITION_BOUND
        self._distance = np.hypot(self._goal[:, 0] - pose[:, 0], self._goal[:, 1] - pose[:, 1])
        obs = {
            "scan": scan_obs,
            "odometry": np.column_stack([np.minimum(np.maximum(odo.x, -bound), bound),
                                         np.minimum(np.maximum(odo.y, -bound), bound),
                                         odo.theta]).astype(np.float32),
            "goal": self._goal_odom.copy(),
        }
        info = {
            "pose": pose.copy(),
            "odom_pose": np.column_stack([odo.x, odo.y, odo.theta]),
            "start_pose": self._start.copy(),
            "collision": collided.copy(),
            "goal_reached": self._distance <= self.reward_config.goal_tolerance,
            "distance_to_goal": self._distance.copy(),
            "sim_time": self._time.copy(),
        }
        everyone = np.ones(n, dtype=bool)
        info.update(dict.fromkeys(_INFO_MASKS, everyone))
        return obs, info

    def close_extras(self, **kwargs: Any) -> None:
        self.laser.close()

