"""`CorridorEnv`: the Gymnasium environment (registered as ``corridor_env/Corridor-v0``)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from corridor_env.config import RewardConfig, build
from corridor_env.geometry import Pose2D, Scan
from corridor_env.laser_source import LaserSource, ScanGeometry, resolve_laser
from corridor_env.lms200_model import LMS200Config, SimulatedLMS200
from corridor_env.odometry import Odometry, OdometryConfig, WheelErrors
from corridor_env.robot import Robot, RobotConfig, fits
from corridor_env.scenarios import Layout, Scenario, load
from corridor_env.world import World

__all__ = ["CorridorEnv", "RewardConfig", "RESET_OPTIONS", "POSITION_BOUND", "single_spaces"]

RESET_OPTIONS = ("scenario", "start", "goal")
POSITION_BOUND = 1000.0
"""[m] bound of the odometry and goal observations (values are clipped to it)."""
START_TRIES = 100


def _pose(value: Any, what: str) -> Pose2D:
    if isinstance(value, Pose2D):
        return value
    try:
        return Pose2D.from_array(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"reset option {what!r} must be a Pose2D or (x, y, theta): {exc}") from None


def single_spaces(robot_config: RobotConfig, lasers: Sequence[LaserSource]
                  ) -> tuple[spaces.Box, spaces.Dict]:
    """The action and observation spaces of one robot with these lasers."""
    v = robot_config.max_wheel_speed
    b = POSITION_BOUND
    scans = {
        ("scan" if k == 0 else f"scan_{k}"): spaces.Box(
            0.0, las.geometry.range_max, shape=(las.geometry.n_beams,), dtype=np.float32)
        for k, las in enumerate(lasers)
    }
    observation = spaces.Dict({
        **scans,
        "odometry": spaces.Box(np.array([-b, -b, -np.pi], np.float32),
                               np.array([b, b, np.pi], np.float32), dtype=np.float32),
        "goal": spaces.Box(-b, b, shape=(2,), dtype=np.float32),
    })
    return spaces.Box(-v, v, shape=(2,), dtype=np.float32), observation


class CorridorEnv(gymnasium.Env):
    """A differential-drive robot with a SICK LMS 200 in a corridor scenario.

    **Action** ``Box(-v_max, v_max, (2,), float32)``: left and right wheel surface speeds
    [m/s]. Values outside the box are clipped to the motor limit ``v_max`` =
    ``RobotConfig.max_wheel_speed``; the wheels then reach them within the acceleration
    limit. A NaN/inf or wrongly shaped action raises ``ValueError``.

    **Observation** ``Dict``: ``scan`` ``Box(0, range_max, (n_beams,))`` (no return and
    measurement errors read ``range_max``; `Scan.from_observation` restores REP-117
    values), ``odometry`` ``Box(3)`` dead-reckoned pose (x, y [m], theta [rad]) in the
    odometry frame (the robot's start pose, so it starts at 0), ``goal`` ``Box(2)`` the
    goal position in the odometry frame [m]; positions are clipped to +/-`POSITION_BOUND`. With several lasers, the extra ones appear
    as ``scan_1``, ``scan_2``, ...

    **Reward** ``progress_weight * (d_prev - d) - time_cost - collision_penalty *
    collision``, with ``d`` the true distance [m] from the robot's centre to the goal
    (see `RewardConfig`). **terminated** when ``d <= goal_tolerance`` or on collision
    (the robot touching a wall, obstacle or person); **truncated** by the registration's
    TimeLimit (1000 steps).

    **info**: ``pose`` (true `Pose2D`, world frame), ``odom_pose`` (`Pose2D`, odometry
    frame), ``start_pose`` (world frame pose of the odometry frame), ``scan`` (the REP-117
    `Scan` of the first laser), ``scans`` (all lasers), ``collision`` (bool),
    ``goal_reached`` (bool), ``distance_to_goal`` [m], ``sim_time`` [s].

    **reset(seed=, options=)** options: ``scenario`` (name, path or `Scenario`: switch
    scenario), ``start`` (`Pose2D` or (x, y, theta), world frame), ``goal`` ((x, y),
    world frame). Without them start and goal are drawn from the scenario's jitter.

    Constructor: ``scenario`` (built-in name, TOML path or `Scenario`); ``laser`` (None:
    a `SimulatedLMS200` with ``laser_config``; a `LaserSource` with its own ``mount``;
    ``"<name>:<target>"`` from the `corridor_env.laser_source.LASERS` registry, e.g.
    ``"lms200:<url>"`` for the real device, mounted at ``laser_config.mount``; or a
    sequence of these); ``laser_config``, ``robot_config``,
    ``odometry_config``, ``reward_config`` (dataclasses or dicts of overrides); ``dt``
    [s] control step; ``render_mode`` ``"human"`` or ``"rgb_array"``.

    Attributes: ``scenario``, ``world`` (with ``world.walls``, ``world.start``,
    ``world.goal`` of the current episode), ``laser``/``lasers``, ``scan_geometry``.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    def __init__(
        self,
        scenario: str | Path | Scenario = "straight",
        laser: Any = None,
        *,
        laser_config: LMS200Config | Mapping[str, Any] | None = None,
        robot_config: RobotConfig | Mapping[str, Any] | None = None,
        odometry_config: OdometryConfig | Mapping[str, Any] | None = None,
        reward_config: RewardConfig | Mapping[str, Any] | None = None,
        dt: float = 0.1,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, "
                             f"got {render_mode!r}")
        if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
        self.render_mode = render_mode
        self.dt = float(dt)
        self.scenario = load(scenario)
        self.robot_config = build(RobotConfig, robot_config)
        self.odometry_config = build(OdometryConfig, odometry_config)
        self.reward_config = build(RewardConfig, reward_config)
        self.laser_config = build(LMS200Config, laser_config)
        specs = list(laser) if isinstance(laser, Sequence) and not isinstance(laser, str) else [laser]
        if not specs:
            raise ValueError("laser sequence is empty: give at least one laser")
        mount = self.laser_config.mount_pose
        self.lasers: list[LaserSource] = [
            SimulatedLMS200(self.laser_config) if s is None else resolve_laser(s, mount)
            for s in specs
        ]
        self.laser = self.lasers[0]
        self.scan_geometry: ScanGeometry = self.laser.geometry
        self.action_space, self.observation_space = single_spaces(self.robot_config, self.lasers)
        self.world: World | None = None
        self.robot: Robot | None = None
        self.odometry = Odometry(self.odometry_config, self.robot_config.wheel_radius,
                                 self.robot_config.track_width)
        self._renderer = None

    # -- episode -------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - set(RESET_OPTIONS))
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; valid: {list(RESET_OPTIONS)}")
        if "scenario" in options:
            self.scenario = load(options["scenario"])
        start = _pose(options["start"], "start") if "start" in options else None
        goal = options.get("goal")
        layout = self._sample_layout(start, goal)
        rng = self.np_random
        self.world = World(layout)
        self.robot = Robot(self.robot_config, self.world, layout.start)
        errors = WheelErrors.draw(self.odometry_config, rng)
        self._wheel_errors = errors
        self.robot.true_track = self.robot_config.track_width * errors.track_scale
        self.odometry.reset()
        for las in self.lasers:
            if isinstance(las, SimulatedLMS200):
                las.calibrate(rng)
        self.start_pose = layout.start
        g = Pose2D(layout.goal[0], layout.goal[1], 0.0).relative_to(layout.start)
        self._goal_odom = np.clip(np.array([g.x, g.y], dtype=np.float32), -POSITION_BOUND,
                                  POSITION_BOUND)
        self._goal = layout.goal
        self._distance = math.hypot(layout.goal[0] - layout.start.x, layout.goal[1] - layout.start.y)
        obs, info = self._observe(collision=False)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _sample_layout(self, start: Pose2D | None, goal: Any) -> Layout:
        """Draw a layout whose start leaves the robot's box wholly in free space."""
        for _ in range(START_TRIES):
            layout = self.scenario.sample(self.np_random, start=start, goal=goal)
            if fits(self.robot_config, layout.free_space, layout.start):
                return layout
            if start is not None:
                raise ValueError(f"reset option 'start' {start} puts the robot's box into a wall "
                                 f"in scenario {self.scenario.name!r}")
        raise ValueError(f"scenario {self.scenario.name!r}: no start pose in {START_TRIES} draws "
                         "leaves the robot clear of the walls; reduce the start jitter")

    def _check_action(self, action: Any) -> tuple[float, float]:
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"action must be two wheel speeds [m/s], got {action!r}") from None
        if a.shape != (2,):
            raise ValueError(f"action must have shape (2,) (left, right wheel speed), got {a.shape}")
        left, right = float(a[0]), float(a[1])
        if not (math.isfinite(left) and math.isfinite(right)):
            raise ValueError(f"action must be finite wheel speeds [m/s], got {action!r}")
        return left, right

    def step(self, action: Any):
        if self.world is None or self.robot is None:
            raise RuntimeError("call reset() before step()")
        left, right = self._check_action(action)
        rng = self.np_random
        robot = self.robot
        left, right = robot.command(left, right, self.dt)
        gl, gr = self.odometry.slip_factors(rng)
        e = self._wheel_errors
        robot.ground_scale = (e.left_scale * gl, e.right_scale * gr)
        robot.collided = False
        self.world.step(self.dt, self.robot_config.substeps)
        self.odometry.advance(left, right, self.dt)
        collision = robot.collided
        prev = self._distance
        obs, info = self._observe(collision)
        rc = self.reward_config
        reward = rc.progress_weight * (prev - self._distance) - rc.time_cost
        if collision:
            reward -= rc.collision_penalty
        terminated = collision or info["goal_reached"]
        if self.render_mode == "human":
            self.render()
        return obs, float(reward), bool(terminated), False, info

    def _observe(self, collision: bool) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        world = self.world
        pose = self.robot.pose
        stamp = world.time
        rng = self.np_random
        obs = {}
        scans = []
        for k, las in enumerate(self.lasers):
            if isinstance(las, SimulatedLMS200):
                scan, o = las.measure_with_observation(world, pose, stamp, rng)
            else:
                scan = las.measure(world, pose, stamp, rng)
                o = scan.to_observation()
            scans.append(scan)
            obs["scan" if k == 0 else f"scan_{k}"] = o
        odo = self.odometry
        self._distance = d = math.hypot(self._goal[0] - pose.x, self._goal[1] - pose.y)
        obs["odometry"] = np.array([min(max(odo.x, -POSITION_BOUND), POSITION_BOUND),
                                    min(max(odo.y, -POSITION_BOUND), POSITION_BOUND),
                                    odo.theta], dtype=np.float32)
        obs["goal"] = self._goal_odom.copy()
        self._last_scans = scans
        info = {
            "pose": pose,
            "odom_pose": odo.pose,
            "start_pose": self.start_pose,
            "scan": scans[0],
            "scans": tuple(scans),
            "collision": collision,
            "goal_reached": d <= self.reward_config.goal_tolerance,
            "distance_to_goal": d,
            "sim_time": stamp,
        }
        return obs, info

    # -- rendering -----------------------------------------------------------------------
    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; nothing drawn")
            return None
        if self.world is None:
            raise RuntimeError("call reset() before render()")
        if self._renderer is None:
            from corridor_env.render import Renderer  # lazy: pygame is an optional extra

            self._renderer = Renderer(self.render_mode, self.metadata["render_fps"])
        return self._renderer.draw(self)

    @property
    def last_scans(self) -> list[Scan]:
        """The scans of the latest step or reset, one per laser."""
        return list(self._last_scans)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        for las in self.lasers:
            las.close()
