"""What the closed loop drives: a `Platform` (the simulation, a log, a robot, a twin).

A platform gives time-stamped scans (one per laser, each laser at its ``mount`` on the
robot), the wheel-odometry pose and a clock, takes left/right wheel speeds, and may give
ground truth. The one loop (`corridor_env.loop`) sees nothing else, so it runs the same
on `SimPlatform` (the Gymnasium env, with truth), `ReplayPlatform` (recorded scans and
odometry, open loop, truth if recorded) and the hardware platforms (``hardware.platforms``:
``log``, ``robot``, ``twin``), which `make_platform` finds by name, importing them only
then (``corridor_env`` never imports ``hardware`` at import time).

This module imports neither gymnasium nor pymunk; `SimPlatform` makes its env lazily.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from corridor_env.config import require_non_negative, require_positive
from corridor_env.geometry import Pose2D, Scan
from corridor_env.registry import Registry

__all__ = ["Body", "Task", "Truth", "Reading", "Platform", "PlatformFault", "SimPlatform",
           "ReplayPlatform", "PLATFORMS", "make_platform", "footprint"]


class PlatformFault(RuntimeError):
    """The platform cannot go on (a drive fault, a lost laser, a bus off); the robot has
    been stopped. The message names the part and the problem in one line."""


@dataclass(frozen=True)
class Body:
    """The robot as the controller and planner need it: ``track_width`` [m] between the
    wheels, ``max_wheel_speed`` [m/s], ``max_wheel_accel`` [m/s^2], the footprint's
    ``length`` and ``width`` [m] (centred on the robot frame), ``dt`` [s] the control
    period."""

    track_width: float = 0.5
    max_wheel_speed: float = 1.0
    max_wheel_accel: float = 2.0
    length: float = 0.6
    width: float = 0.5
    dt: float = 0.1

    def __post_init__(self) -> None:
        require_positive(self, "track_width", "max_wheel_speed", "max_wheel_accel", "length",
                         "width", "dt")

    @property
    def radius(self) -> float:
        """Half the footprint's diagonal [m]: the circle the robot turns in."""
        return math.hypot(self.length, self.width) / 2


@dataclass(frozen=True, eq=False)
class Task:
    """What an episode is for, fixed at reset: ``start`` the robot's pose in the world
    (map) frame, where the localizer starts; ``goal`` (x, y) [m] in that frame, or None
    (open loop: nothing to reach); ``goal_tolerance`` [m]; ``walls`` (M, 2, 2) map
    segments [m], or None when the platform has no map."""

    start: Pose2D
    goal: tuple[float, float] | None
    goal_tolerance: float = 0.3
    walls: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        require_non_negative(self, "goal_tolerance")


@dataclass(frozen=True)
class Truth:
    """Ground truth of one reading: the true ``pose`` (world frame), ``collision`` (the
    body touched something during the step), ``goal_reached`` (the truth is within the goal
    tolerance), ``clearance`` [m] from the footprint to the nearest wall or mover."""

    pose: Pose2D
    collision: bool = False
    goal_reached: bool = False
    clearance: float = math.inf


@dataclass(frozen=True, eq=False)
class Reading:
    """What the platform reports after a reset or a step.

    ``time`` [s] the platform's clock (sim time, log time, host time); ``scans`` one
    time-stamped `Scan` per laser, in the order of `Platform.mounts`; ``odom`` the wheel-
    odometry pose in the odometry frame; ``truth`` or None where the platform has none;
    ``ended`` why the platform can go no further (``"time limit"``, ``"end of log"``), or
    empty; ``timing`` wall time [s] the platform spent per stage of its own (for example
    ``serial`` and ``can`` on the hardware platforms).
    """

    time: float
    scans: tuple[Scan, ...]
    odom: Pose2D
    truth: Truth | None = None
    ended: str = ""
    timing: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.scans:
            raise ValueError("a Reading needs at least one scan")


@runtime_checkable
class Platform(Protocol):
    """What the closed loop drives.

    ``mounts``: each laser's pose on the robot, in the order of `Reading.scans`;
    ``body``: the robot's `Body`; ``has_truth``: whether readings carry `Truth`;
    ``stages``: the names of the platform's own timing stages (keys of `Reading.timing`).
    ``reset`` starts an episode (``start`` (x, y, theta) / ``goal`` (x, y): world-frame
    overrides, None for the platform's own) and returns its `Task` and first `Reading`;
    ``step`` sends left/right wheel surface speeds [m/s], waits one control period and
    returns the next `Reading` (a `PlatformFault` when the robot had to be stopped);
    ``close`` stops the robot and releases everything.
    """

    mounts: tuple[Pose2D, ...]
    body: Body
    has_truth: bool
    stages: tuple[str, ...]

    def reset(self, seed: int, start: tuple[float, float, float] | None = None,
              goal: tuple[float, float] | None = None) -> tuple[Task, Reading]: ...

    def step(self, left: float, right: float) -> Reading: ...

    def close(self) -> None: ...


def footprint(length: float, width: float) -> NDArray[np.float64]:
    """The corners (4, 2) [m] of a ``length`` x ``width`` box centred on the robot frame."""
    hx, hy = 0.5 * length, 0.5 * width
    return np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])


def _clearance(world: Any, corners: NDArray[np.float64], pose: Pose2D) -> float:
    """Distance [m] from the robot's footprint at ``pose`` to the walls and the movers."""
    import shapely

    body = shapely.Polygon(pose.transform_points(corners))
    d = float(shapely.distance(world.walls, body))
    moving = world.moving_segments()
    if len(moving):
        d = min(d, float(shapely.distance(shapely.multilinestrings(moving.reshape(-1, 2, 2)), body)))
    return d


class SimPlatform:
    """The Gymnasium env ``corridor_env/Corridor-v0`` as a platform, with ground truth.

    ``scenario`` (name or TOML path) and ``env_kwargs`` make the env (``render_mode``,
    ``max_episode_steps`` and the env's own keywords); or pass an existing ``env`` (not
    closed here), whose scenario is switched to ``scenario`` at each reset.
    """

    stages: tuple[str, ...] = ()
    has_truth = True

    def __init__(self, scenario: str = "straight", *, env: Any = None, **env_kwargs: Any) -> None:
        import gymnasium  # lazy: this module stays free of gymnasium

        from corridor_env import ENV_ID

        self._own_env = env is None
        self._switch = None if self._own_env else scenario
        if self._own_env:
            env = gymnasium.make(ENV_ID, scenario=scenario, **env_kwargs)
        elif env_kwargs:
            raise ValueError(f"SimPlatform with an existing env takes no env keywords, got "
                             f"{sorted(env_kwargs)}")
        self.env = env
        u = env.unwrapped
        rc = u.robot_config
        self.body = Body(track_width=rc.track_width, max_wheel_speed=rc.max_wheel_speed,
                         max_wheel_accel=rc.max_wheel_accel, length=rc.length, width=rc.width,
                         dt=u.dt)
        self.mounts = tuple(las.mount for las in u.lasers)
        self._corners = footprint(rc.length, rc.width)

    @classmethod
    def from_config(cls, cfg: Any, env: Any = None) -> SimPlatform:
        """The platform a `corridor_env.loop.LoopConfig` asks for."""
        if env is not None:
            return cls(cfg.scenario, env=env, **dict(cfg.platform_params))
        kwargs = {**dict(cfg.env_kwargs), **dict(cfg.platform_params)}
        if cfg.max_steps is not None:
            kwargs.setdefault("max_episode_steps", cfg.max_steps)  # the loop's limit rules
        return cls(cfg.scenario, render_mode=cfg.render_mode, **kwargs)

    def reset(self, seed: int, start: tuple[float, float, float] | None = None,
              goal: tuple[float, float] | None = None) -> tuple[Task, Reading]:
        options: dict[str, Any] = {} if self._switch is None else {"scenario": self._switch}
        if start is not None:
            options["start"] = start
        if goal is not None:
            options["goal"] = goal
        _, info = self.env.reset(seed=seed, options=options or None)
        u = self.env.unwrapped
        world = u.world
        task = Task(start=info["pose"], goal=tuple(float(g) for g in world.goal),
                    goal_tolerance=u.reward_config.goal_tolerance,
                    walls=world.segments.reshape(-1, 2, 2))
        return task, self._reading(info, "")

    def step(self, left: float, right: float) -> Reading:
        _, _, terminated, truncated, info = self.env.step(np.array([left, right],
                                                                   dtype=np.float32))
        return self._reading(info, "time limit" if truncated and not terminated else "")

    def _reading(self, info: Mapping[str, Any], ended: str) -> Reading:
        world = self.env.unwrapped.world
        truth = Truth(pose=info["pose"], collision=bool(info["collision"]),
                      goal_reached=bool(info["goal_reached"]),
                      clearance=_clearance(world, self._corners, info["pose"]))
        return Reading(time=info["sim_time"], scans=tuple(info["scans"]), odom=info["odom_pose"],
                       truth=truth, ended=ended)

    def close(self) -> None:
        if self._own_env:
            self.env.close()


class ReplayPlatform:
    """Recorded scans and odometry replayed open loop (wheel commands are ignored).

    ``scans`` one `Scan` per step (a single laser at ``mount``); ``odom`` (N, 3) the
    odometry poses at them; ``stamps`` (N,) [s] the clock; ``truth`` (N, 3) true world
    poses, or None; ``start`` the world pose the localizer starts from (default: the
    first true pose, else the first odometry pose); ``body`` the robot's `Body`.
    """

    stages: tuple[str, ...] = ()

    def __init__(self, scans: Sequence[Scan], odom: NDArray[np.float64],
                 stamps: NDArray[np.float64], *, mount: Pose2D,
                 truth: NDArray[np.float64] | None = None, start: Pose2D | None = None,
                 walls: NDArray[np.float64] | None = None, body: Body | None = None) -> None:
        if not isinstance(mount, Pose2D):
            raise ValueError(f"replay mount must be the laser's Pose2D on the robot, got {mount!r}")
        n = len(scans)
        if n < 2:
            raise ValueError(f"a replay needs at least 2 scans, got {n}")
        odom = np.asarray(odom, dtype=np.float64)
        stamps = np.asarray(stamps, dtype=np.float64)
        if odom.shape != (n, 3) or stamps.shape != (n,):
            raise ValueError(f"replay odom must be ({n}, 3) and stamps ({n},), got "
                             f"{odom.shape} and {stamps.shape}")
        if truth is not None and np.shape(truth) != (n, 3):
            raise ValueError(f"replay truth must be ({n}, 3), got {np.shape(truth)}")
        self._scans, self._odom, self._stamps = list(scans), odom, stamps
        self._truth = None if truth is None else np.asarray(truth, dtype=np.float64)
        self.has_truth = truth is not None
        self.mounts = (mount,)
        self.body = body or Body()
        self._start = start
        self._walls = walls
        self._k = 0

    def __len__(self) -> int:
        return len(self._scans)

    def reset(self, seed: int, start: tuple[float, float, float] | None = None,
              goal: tuple[float, float] | None = None) -> tuple[Task, Reading]:
        self._k = 0
        if start is not None:
            origin = Pose2D(*start)
        elif self._start is not None:
            origin = self._start
        else:
            origin = Pose2D.from_array(self._truth[0] if self._truth is not None else self._odom[0])
        return Task(start=origin, goal=goal, walls=self._walls), self._reading()

    def step(self, left: float, right: float) -> Reading:
        if self._k + 1 >= len(self._scans):
            raise RuntimeError("step() after the end of the replay")
        self._k += 1
        return self._reading()

    def _reading(self) -> Reading:
        k = self._k
        truth = None if self._truth is None else Truth(pose=Pose2D.from_array(self._truth[k]))
        return Reading(time=float(self._stamps[k]), scans=(self._scans[k],),
                       odom=Pose2D.from_array(self._odom[k]), truth=truth,
                       ended="end of log" if k + 1 == len(self._scans) else "")

    def close(self) -> None:
        """Nothing to release."""


PLATFORMS: Registry[Any] = Registry("platform", "corridor_env.platforms", {
    "sim": "corridor_env.platform:SimPlatform",
    "log": "hardware.platforms:LogPlatform",
    "robot": "hardware.platforms:RobotPlatform",
    "twin": "hardware.twin:TwinPlatform",
})
"""Platforms by name; each class has ``from_config(loop_config)``. Third-party platforms
plug in through the entry-point group ``corridor_env.platforms``."""


def make_platform(cfg: Any, env: Any = None) -> Platform:
    """The platform ``cfg.platform`` names, built from a `corridor_env.loop.LoopConfig`
    (``env``: an existing env, for the ``sim`` platform only)."""
    cls = PLATFORMS.get(cfg.platform)
    if env is not None:
        if cls is not SimPlatform:
            raise ValueError(f"an env can only be given to the 'sim' platform, not {cfg.platform!r}")
        return cls.from_config(cfg, env=env)
    return cls.from_config(cfg)
