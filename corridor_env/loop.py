"""The closed loop: localize -> plan -> control -> platform step, until the goal is reached.

The thesis's three stages run in order every control step (thesis section 6: "this
localization, path planning and path tracking algorithm should run in this order until
the robot reaches the goal position"). The loop drives a `corridor_env.platform.Platform`
(the simulation by default; a log, the real robot or the digital twin by name, see
``LoopConfig.platform``) and sees only what it reports: scans, odometry, a clock, and
ground truth where the platform has it. The planner sees the localizer's estimate, never
the ground truth; the truth is recorded beside it. (Only the explicit oracle
``localizer="ground_truth"`` hands the planner the true pose, to compare planners free
of localization error.) The localizer starts from the platform's start pose (the robot
knows where it starts; the goal is given relative to it), so the estimate, the goal and
the map share the world frame.

One mount convention: the localizer and the planner get the platform's first laser's
mount as ``laser_mount`` and work in robot poses; scans stay in the sensor frame. A
planner with a ``laser_mounts`` parameter gets every laser's mount and, each step, every
laser's scan; one with a ``body`` parameter gets the platform's `Body` (the limits the
controller applies).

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
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from corridor_env.config import build, require_non_negative
from corridor_env.episode import STAGES, EpisodeResult, Trace
from corridor_env.episode_plots import animate_episode, plot_episode
from corridor_env.geometry import Pose2D
from corridor_env.loop_cli import build_parser, main
from corridor_env.platform import Body, Platform, PlatformFault, Reading, Task, make_platform
from corridor_env.recorder import Recorder

__all__ = ["GROUND_TRUTH", "LoopConfig", "Step", "Trace", "EpisodeResult", "run_episode",
           "run_on", "plot_episode", "animate_episode", "main", "build_parser", "STAGES"]

GROUND_TRUTH = "ground_truth"
"""The oracle localizer name: the planner is given the true pose (planner comparisons)."""


@dataclass(frozen=True, eq=False)
class Step:
    """What an ``observer`` of `run_episode` is called with after every reading (the
    first one after reset too): the episode's `Task`, the lasers' ``mounts``, the
    platform's `Reading`, the localizer's ``estimate`` and the planner's ``command``
    (`planners.Command`) that led to the reading (None at the start and in open loop)."""

    task: Task
    mounts: tuple[Pose2D, ...]
    reading: Reading
    estimate: Pose2D
    command: Any = None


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
    ``gymnasium.make``. ``platform``: what the loop drives, by name (``"sim"``, the
    Gymnasium env; ``"log"``, ``"robot"``, ``"twin"`` from ``hardware``; see
    `corridor_env.platform.PLATFORMS`), made with ``platform_params``. ``planner=None``
    runs open loop (no goal: a log replay). ``record``: a CARMEN log path written as the
    episode runs (flushed after every step; an interrupted run keeps what it recorded),
    refused if it exists unless ``record_overwrite``.
    """

    scenario: str = "straight"
    localizer: str = "split_merge"
    planner: str | None = "potential_field"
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
    platform: str = "sim"
    platform_params: Mapping[str, Any] = field(default_factory=dict)
    record: str | None = None
    record_overwrite: bool = False

    def __post_init__(self) -> None:
        for name in ("localizer_params", "planner_params", "controller_params", "env_kwargs",
                     "platform_params"):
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


def run_episode(config: LoopConfig | Mapping[str, Any] | None = None, *, env: Any = None,
                observer: Callable[[Step], None] | None = None, **overrides: Any
                ) -> EpisodeResult:
    """Run one closed-loop episode and return its `EpisodeResult`.

    ``config`` (a `LoopConfig` or a mapping) and keyword ``overrides`` set the episode,
    e.g. ``run_episode(scenario="u_trap", planner="wavefront", seed=3)``. The platform
    ``config.platform`` names is made and closed here; for the ``sim`` platform ``env``
    may be an existing ``corridor_env/Corridor-v0`` env to reuse (its scenario is then
    switched to ``config.scenario`` at reset). ``observer``: called with a `Step` after
    every reading (a live view, `corridor_env.live.LiveView`).
    """
    cfg = build(LoopConfig, config, **overrides)
    platform = make_platform(cfg, env=env)
    try:
        return _run(cfg, platform, None, observer)
    finally:
        platform.close()  # on the hardware platforms this also stops the robot


def run_on(platform: Platform, config: LoopConfig | Mapping[str, Any] | None = None, /, *,
           localizer_object: Any = None, observer: Callable[[Step], None] | None = None,
           **overrides: Any) -> EpisodeResult:
    """`run_episode` on an open ``platform`` (not closed here). ``localizer_object``: a
    localizer to use instead of the one the config names (a replay of a given object)."""
    return _run(build(LoopConfig, config, **overrides), platform, localizer_object, observer)


def _make_localizer(cfg: LoopConfig, mount: Pose2D, platform: Platform) -> Any:
    """The configured localizer (its ``laser_mount`` the platform's first laser mount if it
    has that field), or None for the `GROUND_TRUTH` oracle."""
    import localizers

    if cfg.localizer == GROUND_TRUTH:
        if cfg.localizer_params:
            raise ValueError(f"the {GROUND_TRUTH!r} oracle takes no localizer_params")
        if not platform.has_truth:
            raise ValueError(f"the {GROUND_TRUTH!r} oracle needs ground truth; the "
                             f"{cfg.platform!r} platform has none")
        return None
    params = dict(cfg.localizer_params)
    cls = localizers.registry.get(cfg.localizer)
    if dataclasses.is_dataclass(cls.Params) and "laser_mount" in {
        f.name for f in dataclasses.fields(cls.Params)
    }:
        params.setdefault("laser_mount", mount)
    return localizers.make(cfg.localizer, **params)


def _make_planner(cfg: LoopConfig, task: Task, platform: Platform, mount: Pose2D) -> Any:
    """The configured planner with the platform's defaults, or None without a goal."""
    import planners

    if task.goal is None:
        if cfg.planner is not None:
            raise ValueError(f"the {cfg.platform!r} platform gives no goal: run it with "
                             "planner=None (open loop)")
        return None
    if cfg.planner is None:
        raise ValueError("a planner is needed to reach the goal; planner=None is for open "
                         "loop platforms (logs)")
    params = dict(cfg.planner_params)
    params.setdefault("laser_mount", mount)
    fields = _param_fields(planners.registry.get(cfg.planner))
    if "laser_mounts" in fields:  # a planner that takes every scanner's scan
        params.setdefault("laser_mounts", platform.mounts)
    if "body" in fields:  # a planner that chooses wheel speeds within the body's limits
        params.setdefault("body", platform.body)
    params.setdefault("robot_radius", platform.body.radius)  # turns clear
    params.setdefault("goal_tolerance", task.goal_tolerance)
    if cfg.use_map:
        if task.walls is None:
            raise ValueError(f"use_map: the {cfg.platform!r} platform has no map")
        params.setdefault("walls", task.walls)
    return planners.make(cfg.planner, **params)


def _param_fields(cls: Any) -> set[str]:
    """The parameter names of a planner or localizer class (empty if it has no dataclass)."""
    params = getattr(cls, "Params", None)
    return {f.name for f in dataclasses.fields(params)} if dataclasses.is_dataclass(params) else set()


def _controller(cfg: LoopConfig, body: Body) -> Any:
    import planners

    defaults = {"track_width": body.track_width, "max_wheel_speed": body.max_wheel_speed,
                "max_wheel_accel": body.max_wheel_accel, "dt": body.dt}
    return planners.Controller(**{**defaults, **cfg.controller_params})


def _run(cfg: LoopConfig, platform: Platform, localizer: Any,
         observer: Callable[[Step], None] | None = None) -> EpisodeResult:
    task, reading = platform.reset(cfg.seed, cfg.start, cfg.goal)
    mount = platform.mounts[0]
    start, goal = task.start, task.goal
    planner = _make_planner(cfg, task, platform, mount)
    all_scans = len(getattr(getattr(planner, "params", None), "laser_mounts", ())) > 1
    if localizer is None:
        localizer = _make_localizer(cfg, mount, platform)
    controller = _controller(cfg, platform.body)
    truth_of = _truth_reader(platform.has_truth)
    success_radius = (cfg.success_radius if cfg.success_radius is not None
                      else task.goal_tolerance + 0.2)
    recorder = None if cfg.record is None else Recorder(cfg.record, platform.mounts, cfg,
                                                           overwrite=cfg.record_overwrite)

    scan, odom = reading.scans[0], reading.odom
    if localizer is not None:
        localizer.reset(scan, pose=start)
    if planner is not None:
        planner.reset(goal)
    estimate, ok, reason = start, True, ""
    rows: list[tuple] = []
    zero_times = (0.0, 0.0, 0.0, 0.0)
    extra = platform.stages

    def record(command: tuple[float, float], stuck: bool, wheels: tuple[float, float],
               times: tuple[float, float, float, float], plan: Any = None) -> None:
        pose, collision, clearance = truth_of(reading)
        rows.append((reading.time, pose, estimate.as_array(), reading.odom.as_array(), ok,
                     reason, np.asarray(reading.scans[0].ranges), command, stuck, wheels, collision,
                     clearance, times, tuple(reading.timing.get(s, 0.0) for s in extra)))
        if recorder is not None:
            recorder.write(reading, estimate)
        if observer is not None:
            observer(Step(task, platform.mounts, reading, estimate, plan))

    outcome, stuck_reason, fault, reached_at = "time limit", "", "", None
    try:
        record((0.0, 0.0), False, (0.0, 0.0), zero_times)
        limit = cfg.max_steps if cfg.max_steps is not None else 10**9
        for _ in range(limit):
            if reading.ended:
                outcome = reading.ended
                break
            t0 = time.perf_counter()
            if planner is None:
                cmd, velocity = None, (0.0, 0.0)
            else:
                cmd = planner.plan(estimate, reading.scans if all_scans else scan)
                velocity = cmd.velocity
                if cmd.reached:
                    outcome, reached_at = "reached", reading.time
                    break
                if cmd.stuck and cfg.stop_on_stuck:
                    outcome, stuck_reason = "stuck", cmd.reason
                    break
            t1 = time.perf_counter()
            left, right = (0.0, 0.0) if cmd is None else controller.command(estimate, cmd)
            t2 = time.perf_counter()
            try:
                reading = platform.step(left, right)
            except PlatformFault as err:
                outcome, fault = "fault", str(err)
                break
            t3 = time.perf_counter()
            scan, previous_odom, odom = reading.scans[0], odom, reading.odom
            if localizer is None:
                estimate, ok = reading.truth.pose, True
            else:
                est = localizer.update(scan, odom=odom.relative_to(previous_odom))
                estimate, ok, reason = est.pose, est.ok, est.reason
            t4 = time.perf_counter()
            record(velocity, False if cmd is None else cmd.stuck, (left, right),
                   (t4 - t3, t1 - t0, t2 - t1, t3 - t2), cmd)
            truth = reading.truth
            if truth is not None and truth.collision:
                outcome = "collision"
                break
            if truth is not None and truth.goal_reached:
                outcome, reached_at = "reached", reading.time
                break
        else:
            if reading.ended:
                outcome = reading.ended
    finally:
        if recorder is not None:
            recorder.close()
    refine = getattr(localizer, "refined_trajectory", None)
    return EpisodeResult.from_trace(
        cfg, Trace.from_rows(rows, scan, extra), outcome=outcome, stuck_reason=stuck_reason,
        fault=fault, reached_at=reached_at, start=start, goal=goal,
        success_radius=success_radius, laser_mount=(mount.x, mount.y, mount.theta),
        has_truth=platform.has_truth, walls=task.walls,
        refined=None if refine is None else np.asarray(refine(), dtype=np.float64))


def _truth_reader(has_truth: bool) -> Any:
    """``reading -> (true pose array, collision, clearance)``; NaN poses without truth."""
    if has_truth:
        return lambda r: (r.truth.pose.as_array(), r.truth.collision, r.truth.clearance)
    unknown = np.full(3, np.nan)
    return lambda r: (unknown, False, math.nan)


if __name__ == "__main__":
    sys.exit(main())
