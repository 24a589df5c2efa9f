"""The closed loop: localize -> plan -> control -> env.step, until the goal is reached.

The thesis's three stages run in order every control step (thesis section 6: "this
localization, path planning and path tracking algorithm should run in this order until
the robot reaches the goal position"). The planner sees the localizer's estimate, never
the ground truth; the truth is recorded beside it. (Only the explicit oracle
``localizer="ground_truth"`` hands the planner the true pose, to compare planners free
of localization error.) The localizer starts from the true
start pose (the robot knows where it starts; the goal is given relative to it), so the
estimate, the goal and the scenario map share the world frame.

`run_episode` returns an `EpisodeResult` (`corridor_env.episode`: the per-step `Trace`,
the scores and the JSON / CARMEN / TUM files); `corridor_env.episode_plots` draws it and
`corridor_env.loop_cli` is the command line (``python -m corridor_env.loop --help``).
Those names are re-exported here.

Planners and localizers are imported here only when an episode runs, so importing
``corridor_env`` never imports them (nor ``hardware``).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from corridor_env.config import build, require_non_negative
from corridor_env.episode import STAGES, EpisodeResult, Trace
from corridor_env.episode_plots import animate_episode, plot_episode
from corridor_env.geometry import Pose2D
from corridor_env.loop_cli import build_parser, main

__all__ = ["GROUND_TRUTH", "LoopConfig", "Trace", "EpisodeResult", "run_episode", "plot_episode",
           "animate_episode", "main", "build_parser", "STAGES"]

GROUND_TRUTH = "ground_truth"
"""The oracle localizer name: the planner is given the true pose (planner comparisons)."""

@dataclass(frozen=True)
class LoopConfig:
    """One closed-loop episode.

    ``scenario``: a built-in scenario name or a TOML path. ``localizer`` / ``planner``:
    registry names, built with ``localizer_params`` / ``planner_params``; the localizer
    `GROUND_TRUTH` is the oracle that passes the true pose on.
    ``controller_params``: overrides of `planners.ControllerParams` (track width, wheel
    limits and dt default to the env's robot). ``seed``: the env's seed. ``start``
    (x, y, theta) / ``goal`` (x, y): world-frame overrides of the scenario's draws.
    The planner's ``laser_mount``, ``robot_radius`` (half the footprint's diagonal) and
    ``goal_tolerance`` default to the env's laser, robot and goal tolerance, and so does a
    localizer's ``laser_mount``. ``use_map``: give the scenario's walls to the planner as ``walls`` (for planners that
    take a map). ``max_steps``: the episode's step limit (None: the env's TimeLimit; an
    env made here gets ``max_episode_steps=max_steps``). ``stop_on_stuck``: end the episode when the planner reports stuck.
    ``success_radius`` [m]: the true final distance to the goal that counts as success
    (None: the planner's goal tolerance plus 0.25 m of localization slack).
    ``render_mode``: None, ``"human"`` or ``"rgb_array"``. ``env_kwargs``: passed to
    ``gymnasium.make``.
    """

    scenario: str = "straight"
    localizer: str = "split_merge"
    planner: str = "potential_field"
    seed: int = 0
    start: tuple[float, float, float] | None = None
    goal: tuple[float, float] | None = None
    localizer_params: Mapping[str, Any] = field(default_factory=dict)
    planner_params: Mapping[str, Any] = field(default_factory=dict)
    controller_params: Mapping[str, Any] = field(default_factory=dict)
    use_map: bool = False
    max_steps: int | None = None
    stop_on_stuck: bool = True
    success_radius: float | None = None
    render_mode: str | None = None
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("localizer_params", "planner_params", "controller_params", "env_kwargs"):
            if not isinstance(getattr(self, name), Mapping):
                raise ValueError(f"LoopConfig.{name} must be a mapping, got {getattr(self, name)!r}")
        if isinstance(self.seed, bool) or int(self.seed) != self.seed:
            raise ValueError(f"LoopConfig.seed must be an integer, got {self.seed!r}")
        if self.max_steps is not None and (int(self.max_steps) != self.max_steps or self.max_steps < 1):
            raise ValueError(f"LoopConfig.max_steps must be a positive integer, got {self.max_steps!r}")
        if self.success_radius is not None:
            require_non_negative(self, "success_radius")
        for name, size in (("start", 3), ("goal", 2)):
            value = getattr(self, name)
            if value is None:
                continue
            try:
                point = tuple(float(v) for v in value)
            except (TypeError, ValueError):
                raise ValueError(f"LoopConfig.{name} must be {size} numbers, got {value!r}") from None
            if len(point) != size or not all(map(math.isfinite, point)):
                raise ValueError(f"LoopConfig.{name} must be {size} finite numbers, got {value!r}")
            object.__setattr__(self, name, point)
        if self.render_mode not in (None, "human", "rgb_array"):
            raise ValueError(
                f"LoopConfig.render_mode must be None, 'human' or 'rgb_array', got {self.render_mode!r}"
            )


def _footprint(length: float, width: float) -> NDArray[np.float64]:
    hx, hy = 0.5 * length, 0.5 * width
    return np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])


def _clearance(world: Any, corners: NDArray[np.float64], pose: Pose2D) -> float:
    """Distance [m] from the robot's footprint at ``pose`` to the walls and the movers."""
    body = shapely.Polygon(pose.transform_points(corners))
    d = float(shapely.distance(world.walls, body))
    moving = world.moving_segments()
    if len(moving):
        d = min(d, float(shapely.distance(shapely.multilinestrings(moving.reshape(-1, 2, 2)), body)))
    return d


def _default_controller_params(u: Any) -> dict[str, float]:
    rc = u.robot_config
    return {"track_width": rc.track_width, "max_wheel_speed": rc.max_wheel_speed,
            "max_wheel_accel": rc.max_wheel_accel, "dt": u.dt}


def run_episode(config: LoopConfig | Mapping[str, Any] | None = None, *, env: Any = None,
                **overrides: Any) -> EpisodeResult:
    """Run one closed-loop episode and return its `EpisodeResult`.

    ``config`` (a `LoopConfig` or a mapping) and keyword ``overrides`` set the episode,
    e.g. ``run_episode(scenario="u_trap", planner="wavefront", seed=3)``. ``env``: an
    existing ``corridor_env/Corridor-v0`` env to reuse (its scenario is then switched to
    ``config.scenario`` at reset); otherwise one is made and closed here.
    """
    import gymnasium

    import localizers
    import planners
    from corridor_env import ENV_ID

    cfg = build(LoopConfig, config, **overrides)
    own_env = env is None
    if own_env:
        kwargs = dict(cfg.env_kwargs)
        if cfg.max_steps is not None:
            kwargs.setdefault("max_episode_steps", cfg.max_steps)  # the loop's limit rules
        env = gymnasium.make(ENV_ID, scenario=cfg.scenario, render_mode=cfg.render_mode, **kwargs)
    try:
        options: dict[str, Any] = {} if own_env else {"scenario": cfg.scenario}
        if cfg.start is not None:
            options["start"] = cfg.start
        if cfg.goal is not None:
            options["goal"] = cfg.goal
        _, info = env.reset(seed=cfg.seed, options=options or None)
        return _run(cfg, env, info, localizers, planners)
    finally:
        if own_env:
            env.close()


def _make_localizer(cfg: LoopConfig, u: Any, localizers: Any) -> Any:
    """The configured localizer (its ``laser_mount`` from the env if it has one), or None
    for the `GROUND_TRUTH` oracle."""
    if cfg.localizer == GROUND_TRUTH:
        if cfg.localizer_params:
            raise ValueError(f"the {GROUND_TRUTH!r} oracle takes no localizer_params")
        return None
    params = dict(cfg.localizer_params)
    cls = localizers.registry.get(cfg.localizer)
    if dataclasses.is_dataclass(cls.Params) and "laser_mount" in {
        f.name for f in dataclasses.fields(cls.Params)
    }:
        params.setdefault("laser_mount", u.laser.mount)
    return localizers.make(cfg.localizer, **params)


def _run(cfg: LoopConfig, env: Any, info: dict[str, Any], localizers: Any, planners: Any
         ) -> EpisodeResult:
    u = env.unwrapped
    world = u.world
    start, goal = info["pose"], tuple(float(g) for g in world.goal)
    rc = u.robot_config
    planner_params = dict(cfg.planner_params)
    planner_params.setdefault("laser_mount", u.laser.mount)
    planner_params.setdefault("robot_radius", math.hypot(rc.length, rc.width) / 2)  # turns clear
    planner_params.setdefault("goal_tolerance", u.reward_config.goal_tolerance)
    if cfg.use_map:
        planner_params.setdefault("walls", world.segments.reshape(-1, 2, 2))
    planner = planners.make(cfg.planner, **planner_params)
    localizer = _make_localizer(cfg, u, localizers)
    controller = planners.Controller(**{**_default_controller_params(u), **cfg.controller_params})
    corners = _footprint(rc.length, rc.width)
    success_radius = (cfg.success_radius if cfg.success_radius is not None
                      else u.reward_config.goal_tolerance + 0.2)

    scan, odom = info["scan"], info["odom_pose"]
    if localizer is not None:
        localizer.reset(scan, pose=start)
    planner.reset(goal)
    estimate, ok = start, True
    rows: list[tuple] = []
    zero_times = (0.0, 0.0, 0.0, 0.0)

    def record(command: tuple[float, float], stuck: bool, wheels: tuple[float, float],
               times: tuple[float, float, float, float]) -> None:
        rows.append((info["sim_time"], info["pose"].as_array(), estimate.as_array(),
                     info["odom_pose"].as_array(), ok, np.asarray(info["scan"].ranges),
                     command, stuck, wheels, bool(info["collision"]),
                     _clearance(world, corners, info["pose"]), times))

    record((0.0, 0.0), False, (0.0, 0.0), zero_times)
    limit = cfg.max_steps if cfg.max_steps is not None else 10**9
    outcome, stuck_reason, reached_at = "time limit", "", None
    for _ in range(limit):
        t0 = time.perf_counter()
        cmd = planner.plan(estimate, scan)
        t1 = time.perf_counter()
        if cmd.reached:
            outcome, reached_at = "reached", info["sim_time"]
            break
        if cmd.stuck and cfg.stop_on_stuck:
            outcome, stuck_reason = "stuck", cmd.reason
            break
        left, right = controller.command(estimate, cmd)
        t2 = time.perf_counter()
        _, _, terminated, truncated, info = env.step(np.array([left, right], dtype=np.float32))
        t3 = time.perf_counter()
        scan, previous_odom, odom = info["scan"], odom, info["odom_pose"]
        if localizer is None:
            estimate, ok = info["pose"], True
        else:
            est = localizer.update(scan, odom=odom.relative_to(previous_odom))
            estimate, ok = est.pose, est.ok
        t4 = time.perf_counter()
        record(cmd.velocity, cmd.stuck, (left, right), (t4 - t3, t1 - t0, t2 - t1, t3 - t2))
        if info["collision"]:
            outcome = "collision"
            break
        if info["goal_reached"]:
            outcome, reached_at = "reached", info["sim_time"]
            break
        if terminated or truncated:
            break
    mount = u.laser.mount
    return EpisodeResult.from_trace(
        cfg, Trace.from_rows(rows, scan), outcome=outcome, stuck_reason=stuck_reason,
        reached_at=reached_at, start=start, goal=goal, success_radius=success_radius,
        laser_mount=(mount.x, mount.y, mount.theta))


if __name__ == "__main__":
    sys.exit(main())
