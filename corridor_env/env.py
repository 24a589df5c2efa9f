"""`CorridorEnv`: the Gymnasium environment (registered as ``corridor_env/Corridor-v0``), the
one-robot view of the simulation core (`corridor_env.core`)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from corridor_env.config import OdometryConfig, RewardConfig, RobotConfig, build
from corridor_env.core import POSITION_BOUND, START_TRIES, Core
from corridor_env.geometry import Pose2D, Scan
from corridor_env.laser_source import LaserSource, ScanGeometry, resolve_laser
from corridor_env.lms200_model import LMS200Config, SimulatedLMS200
from corridor_env.odometry import WheelErrors
from corridor_env.scenarios import DEFAULT_LASERS, Scenario, load, with_start_goal
from corridor_env.tick import (
    AT_COLLISION,
    AT_DISTANCE,
    AT_GOAL_OBS,
    AT_ODOM_OBS,
    AT_POSE,
    AT_REACHED,
    AT_REWARD,
    AT_TIME,
)
from corridor_env.world import World

__all__ = ["CorridorEnv", "RewardConfig", "RESET_OPTIONS", "POSITION_BOUND", "START_TRIES",
           "single_spaces", "make_lasers", "check_dt", "reset_pose"]

RESET_OPTIONS = ("scenario", "start", "goal")
_FIRST = np.zeros(1, dtype=np.int64)
_MOVE = np.ones(1, dtype=bool)
_STAY = np.zeros(1, dtype=bool)
_STILL = np.zeros((1, 2))


def reset_pose(value: Any, what: str) -> Pose2D:
    """A reset option's pose: a `Pose2D` or (x, y, theta)."""
    if isinstance(value, Pose2D):
        return value
    try:
        return Pose2D.from_array(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"reset option {what!r} must be a Pose2D or (x, y, theta): {exc}") from None


def check_dt(dt: Any) -> float:
    """The control step [s], validated."""
    if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
    return float(dt)


def make_lasers(laser: Any, laser_config: LMS200Config, scenario: Scenario) -> list[LaserSource]:
    """The lasers of a robot. ``laser`` None: a simulated LMS 200 at each of the scenario's
    laser mounts (``Scenario.lasers``; when the scenario declares none of its own, one at
    ``laser_config.mount``); else a laser spec or a sequence of them, where None is a
    simulated LMS 200 and a ``"<name>:<target>"`` string is mounted, like it, at the
    scenario's k-th declared mount (or ``laser_config.mount``)."""
    declared = () if scenario.lasers == DEFAULT_LASERS else tuple(scenario.lasers)
    if laser is None:
        specs: list[Any] = [None] * max(len(declared), 1)
    elif isinstance(laser, Sequence) and not isinstance(laser, str):
        specs = list(laser)
        if not specs:
            raise ValueError("laser sequence is empty: give at least one laser")
    else:
        specs = [laser]
    lasers: list[LaserSource] = []
    for k, spec in enumerate(specs):
        mount = declared[k] if k < len(declared) else laser_config.mount_pose
        if spec is None:
            cfg = build(LMS200Config, laser_config, mount=(mount.x, mount.y, mount.theta))
            lasers.append(SimulatedLMS200(cfg))
        else:
            lasers.append(resolve_laser(spec, mount))
    return lasers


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
    goal position in the odometry frame [m]; positions are clipped to +/-`POSITION_BOUND`.
    With several lasers, the extra ones appear as ``scan_1``, ``scan_2``, ...

    **Reward** ``progress_weight * (d_prev - d) - time_cost - collision_penalty *
    collision``, with ``d`` the true distance [m] from the robot's centre to the goal
    (see `RewardConfig`). **terminated** when ``d <= goal_tolerance`` or on collision
    (the robot's box touching a wall, obstacle or person: the move into the contact is
    not made, `corridor_env.physics`); **truncated** by the registration's TimeLimit
    (1000 steps).

    **info**: ``pose`` (true `Pose2D`, world frame), ``odom_pose`` (`Pose2D`, odometry
    frame), ``start_pose`` (world frame pose of the odometry frame), ``scan`` (the REP-117
    `Scan` of the first laser), ``scans`` (all lasers), ``collision`` (bool),
    ``goal_reached`` (bool), ``distance_to_goal`` [m], ``sim_time`` [s], ``certified`` and
    ``redraws`` (of the episode's layout, `corridor_env.scenarios.Layout`).

    **reset(seed=, options=)** options: ``scenario`` (name, path or `Scenario`: switch
    scenario; the lasers stay those made at construction), ``start`` (`Pose2D` or
    (x, y, theta), world frame), ``goal`` ((x, y), world frame). Without them start and
    goal are drawn from the scenario's jitter.

    Constructor: ``scenario`` (built-in name, TOML path, ROS map_server YAML path or
    `Scenario`); ``start``/``goal`` fix the scenario's start pose and goal (world frame,
    no jitter; `corridor_env.scenarios.with_start_goal`); ``laser`` (None:
    a `SimulatedLMS200` with ``laser_config`` at each of the scenario's laser mounts; a
    `LaserSource` with its own ``mount``; ``"<name>:<target>"`` from the
    `corridor_env.laser_source.LASERS` registry, e.g. ``"lms200:<url>"`` for the real
    device, mounted where the simulated laser would be; or a sequence of these, see
    `make_lasers`); ``laser_config``, ``robot_config``, ``odometry_config``,
    ``reward_config`` (dataclasses or dicts of overrides); ``dt`` [s] control step;
    ``render_mode`` ``"human"`` or ``"rgb_array"``.

    Attributes: ``scenario``, ``world`` (with ``world.walls``, ``world.start``,
    ``world.goal`` of the current episode), ``laser``/``lasers``, ``scan_geometry``,
    ``core`` (the simulation core, one robot).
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
        start: Any = None,
        goal: Any = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, "
                             f"got {render_mode!r}")
        self.render_mode = render_mode
        self.dt = check_dt(dt)
        self.scenario = with_start_goal(load(scenario), start, goal)
        self.robot_config = build(RobotConfig, robot_config)
        self.odometry_config = build(OdometryConfig, odometry_config)
        self.reward_config = build(RewardConfig, reward_config)
        self.laser_config = build(LMS200Config, laser_config)
        self.lasers = make_lasers(laser, self.laser_config, self.scenario)
        self.laser = self.lasers[0]
        self.scan_geometry: ScanGeometry = self.laser.geometry
        self.action_space, self.observation_space = single_spaces(self.robot_config, self.lasers)
        self.core = Core(1, self.lasers, self.robot_config, self.odometry_config,
                         self.reward_config, self.dt)
        at = self.core.at  # one robot: the observation's parts in the float32 buffer
        self._obs_slices = [
            ("scan" if j == 0 else f"scan_{j}", a, las.geometry.n_beams)
            for j, (las, a) in enumerate(zip(self.lasers, self.core.scan_at, strict=True))]
        self._obs_slices += [("odometry", int(at[AT_ODOM_OBS]), 3),
                             ("goal", int(at[AT_GOAL_OBS]), 2)]
        # info's offsets as Python ints, read with ndarray.item (Python bool, float, int:
        # the values bool()/float()/int() give; measured: 0.4 us an env.step less)
        self._info_at = tuple(int(at[i]) for i in (AT_POSE, AT_COLLISION, AT_REACHED,
                                                   AT_DISTANCE, AT_TIME))
        self._reward_at = int(at[AT_REWARD])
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
        start = reset_pose(options["start"], "start") if "start" in options else None
        core = self.core
        core.rngs[0] = self.np_random
        core.reset_robot(0, self.scenario, start, options.get("goal"))
        core.draw(_FIRST, _STAY)
        core.outputs()
        core.tick(_FIRST, _STAY, _STILL)
        obs, info = self._one()
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _check_action(self, action: Any) -> np.ndarray:
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"action must be two wheel speeds [m/s], got {action!r}") from None
        if a.shape != (2,):
            raise ValueError(f"action must have shape (2,) (left, right wheel speed), got {a.shape}")
        if not (math.isfinite(a[0]) and math.isfinite(a[1])):
            raise ValueError(f"action must be finite wheel speeds [m/s], got {action!r}")
        return a.reshape(1, 2)

    def step(self, action: Any):
        if self.core.worlds[0] is None:
            raise RuntimeError("call reset() before step()")
        a = self._check_action(action)
        core = self.core
        core.rngs[0] = self.np_random
        core.draw(_FIRST, _MOVE)
        core.outputs()
        core.tick(_FIRST, _MOVE, a)
        obs, info = self._one()
        reward = core.out[0].item(self._reward_at)
        terminated = info["collision"] or info["goal_reached"]
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, False, info

    def _one(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """The core's latest outputs (one robot) as this env's observation and info: views
        of the fresh buffers, built by hand (profiled: half of the old step's Python)."""
        core = self.core
        out64, out32, outb = core.out
        obs = {key: out32[a:a + b] for key, a, b in self._obs_slices}
        scans = core.scans(0)
        p, c, r, d, t = self._info_at
        pose = out64[p:p + 6].tolist()  # the pose, then the odometry pose
        return obs, {
            "pose": Pose2D.checked(pose[0], pose[1], pose[2]),
            "odom_pose": Pose2D.checked(pose[3], pose[4], pose[5]),
            "start_pose": core.layouts[0].start,
            "scan": scans[0],
            "scans": scans,
            "collision": outb.item(c),
            "goal_reached": outb.item(r),
            "distance_to_goal": out64.item(d),
            "sim_time": out64.item(t),
            "certified": core.certified.item(0),
            "redraws": core.redraws.item(0),
        }

    # -- state ---------------------------------------------------------------------------
    @property
    def world(self) -> World | None:
        """The current episode's world (None before the first reset)."""
        return self.core.worlds[0]

    @property
    def wheel_speeds(self) -> tuple[float, float]:
        """The wheels' nominal surface speeds (left, right) [m/s] now."""
        left, right = self.core.wheels[0]
        return float(left), float(right)

    @property
    def wheel_errors(self) -> WheelErrors:
        """This episode's drawn wheel-diameter and track-width errors."""
        return self.core.errors[0]

    @property
    def last_scans(self) -> list[Scan]:
        """The scans of the latest step or reset, one per laser."""
        return list(self.core.scans(0))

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
        return self._renderer.show(self._renderer.draw(self.core, 0))

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        for las in self.lasers:
            las.close()
