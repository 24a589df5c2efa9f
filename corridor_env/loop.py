"""The closed loop: localize -> plan -> control -> env.step, until the goal is reached.

The thesis's three stages run in order every control step (thesis section 6: "this
localization, path planning and path tracking algorithm should run in this order until
the robot reaches the goal position"). The planner sees the localizer's estimate, never
the ground truth; the truth is recorded beside it. (Only the explicit oracle
``localizer="ground_truth"`` hands the planner the true pose, to compare planners free
of localization error.) The localizer starts from the true
start pose (the robot knows where it starts; the goal is given relative to it), so the
estimate, the goal and the scenario map share the world frame.

`run_episode` returns an `EpisodeResult` (frozen): success, time to goal, path length,
collisions, minimum clearance, localization error, median time per stage and the
per-step `Trace`. It saves as JSON, as a CARMEN log (odometry and laser, the estimate as
the laser pose) and as TUM trajectory files (``timestamp x y z qx qy qz qw``, readable by
evo). ``python -m corridor_env.loop --help`` runs one episode from the terminal.

Planners and localizers are imported here only when an episode runs, so importing
``corridor_env`` never imports them (nor ``hardware``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from numpy.typing import NDArray

from corridor_env.config import build, require_non_negative
from corridor_env.geometry import Pose2D, Scan

__all__ = ["GROUND_TRUTH", "LoopConfig", "Trace", "EpisodeResult", "run_episode", "plot_episode",
           "animate_episode", "main", "STAGES"]

STAGES = ("localize", "plan", "control", "step")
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


@dataclass(frozen=True, eq=False)
class Trace:
    """Per-step record of an episode; row ``k`` is the state after ``k`` env steps.

    ``time`` (N,) [s] sim time; ``true_pose``, ``estimate``, ``odometry`` (N, 3)
    [m, m, rad]; ``localizer_ok`` (N,); ``ranges`` (N, beams) [m] (REP-117);
    ``command`` (N, 2) [m/s] the planner's world velocity, ``stuck`` (N,) its stuck flag
    and ``wheels`` (N, 2) [m/s] the commanded left/right speeds of the step that led to
    row k (zeros in row 0); ``collision`` (N,); ``clearance`` (N,) [m] from the robot's
    footprint to the nearest wall or mover; ``stage_time`` (N, 4) [s] wall time of
    localize, plan, control and env.step of that step (zeros in row 0).
    """

    time: NDArray[np.float64]
    true_pose: NDArray[np.float64]
    estimate: NDArray[np.float64]
    odometry: NDArray[np.float64]
    localizer_ok: NDArray[np.bool_]
    ranges: NDArray[np.float64]
    command: NDArray[np.float64]
    stuck: NDArray[np.bool_]
    wheels: NDArray[np.float64]
    collision: NDArray[np.bool_]
    clearance: NDArray[np.float64]
    stage_time: NDArray[np.float64]
    scan_geometry: tuple[float, float, float, float]  # angle_min, increment, range_min, range_max

    def scan(self, k: int) -> Scan:
        """The scan of row ``k``."""
        amin, inc, rmin, rmax = self.scan_geometry
        return Scan(ranges=self.ranges[k], angle_min=amin, angle_increment=inc, range_min=rmin,
                    range_max=rmax, stamp=float(self.time[k]))

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready lists; non-finite ranges (REP-117 codes) become ``null``."""
        out: dict[str, Any] = {}
        for name in ("time", "true_pose", "estimate", "odometry", "localizer_ok", "command",
                     "stuck", "wheels", "collision", "clearance", "stage_time"):
            out[name] = np.asarray(getattr(self, name)).tolist()
        out["ranges"] = np.where(np.isfinite(self.ranges), self.ranges, None).tolist()
        out["scan_geometry"] = list(self.scan_geometry)
        return out


@dataclass(frozen=True, eq=False)
class EpisodeResult:
    """Outcome of one closed-loop episode.

    ``success``: the true final position is within ``success_radius`` of the goal and
    nothing was hit. ``outcome``: ``"reached"``, ``"stuck"``, ``"collision"`` or
    ``"time limit"``. ``time_to_goal_s`` [s] (None unless reached), ``path_length_m``
    [m] travelled (true), ``collisions``: steps in contact, ``min_clearance_m`` [m],
    ``loc_error_rmse_m`` / ``loc_error_max_m`` / ``loc_error_final_m`` [m] position
    error of the estimate, ``heading_error_rmse_rad``, ``stage_time_s`` median wall time
    per stage [s], ``planner_step_p99_s``. ``start`` / ``goal`` in the world frame;
    ``laser_mount`` the scanner's pose on the robot (the frame of the trace's ranges).
    """

    config: LoopConfig
    success: bool
    outcome: str
    stuck: bool
    stuck_reason: str
    steps: int
    sim_time_s: float
    time_to_goal_s: float | None
    path_length_m: float
    collisions: int
    min_clearance_m: float
    final_distance_m: float
    loc_error_rmse_m: float
    loc_error_max_m: float
    loc_error_final_m: float
    heading_error_rmse_rad: float
    localizer_ok_share: float
    stage_time_s: dict[str, float]
    planner_step_p99_s: float
    start: tuple[float, float, float]
    goal: tuple[float, float]
    laser_mount: tuple[float, float, float]
    trace: Trace

    def summary(self) -> dict[str, Any]:
        """Every figure except the trace, JSON-ready."""
        out = {k: v for k, v in self.__dict__.items() if k not in ("trace", "config")}
        out["config"] = json.loads(json.dumps(asdict(self.config), default=str))
        return out

    def save_json(self, path: str | os.PathLike[str], with_trace: bool = True) -> Path:
        """Write the summary (and the trace) as JSON; refuses to overwrite an existing file."""
        data = self.summary()
        if with_trace:
            data["trace"] = self.trace.as_dict()
        return _write_new(path, json.dumps(data, indent=1, allow_nan=False) + "\n")

    def save_tum(self, path: str | os.PathLike[str], which: str = "estimate") -> Path:
        """A TUM trajectory file (``timestamp x y z qx qy qz qw`` per line) of the
        ``"estimate"``, ``"true"`` pose or ``"odometry"``; readable by ``evo_ape tum``."""
        poses = {"estimate": self.trace.estimate, "true": self.trace.true_pose,
                 "odometry": self.trace.odometry}.get(which)
        if poses is None:
            raise ValueError(f"save_tum which must be 'estimate', 'true' or 'odometry', got {which!r}")
        lines = [
            f"{t:.6f} {x:.6f} {y:.6f} 0.000000 0.000000 0.000000 {math.sin(th / 2):.9f} "
            f"{math.cos(th / 2):.9f}"
            for t, (x, y, th) in zip(self.trace.time, poses, strict=True)
        ]
        return _write_new(path, "\n".join(lines) + "\n")

    def save_carmen(self, path: str | os.PathLike[str]) -> Path:
        """A CARMEN log: an ODOM and a FLASER line per step (the odometry pose as the
        odometry fields, the localizer's estimate as the laser pose)."""
        from hardware.logs import CarmenWriter  # lazy: corridor_env never imports hardware

        tr = self.trace
        with CarmenWriter(path, host="corridor_env", start_stamp=float(tr.time[0])) as writer:
            writer.write_comment(
                f"corridor_env.loop scenario={self.config.scenario} localizer="
                f"{self.config.localizer} planner={self.config.planner} seed={self.config.seed}"
            )
            for k in range(len(tr.time)):
                odom = Pose2D.from_array(tr.odometry[k])
                writer.write_odom(odom, float(tr.time[k]))
                writer.write_laser(tr.scan(k), odom, laser_pose=Pose2D.from_array(tr.estimate[k]))
        return Path(path)

    def save_all(self, folder: str | os.PathLike[str], stem: str = "episode") -> list[Path]:
        """JSON, CARMEN log and TUM files (estimate, truth) into ``folder``."""
        out = Path(folder)
        out.mkdir(parents=True, exist_ok=True)
        return [
            self.save_json(out / f"{stem}.json"),
            self.save_carmen(out / f"{stem}.clf"),
            self.save_tum(out / f"{stem}_estimate.tum", "estimate"),
            self.save_tum(out / f"{stem}_true.tum", "true"),
        ]


def _write_new(path: str | os.PathLike[str], text: str) -> Path:
    p = Path(path)
    if p.exists():
        raise ValueError(f"{p} exists; refusing to overwrite it")
    tmp = p.with_name(p.name + ".part")
    tmp.write_text(text)
    os.replace(tmp, p)
    return p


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
        params.setdefault("laser_mount", getattr(u.laser, "mount", Pose2D()))
    return localizers.make(cfg.localizer, **params)


def _run(cfg: LoopConfig, env: Any, info: dict[str, Any], localizers: Any, planners: Any
         ) -> EpisodeResult:
    u = env.unwrapped
    world = u.world
    start, goal = info["pose"], tuple(float(g) for g in world.goal)
    rc = u.robot_config
    planner_params = dict(cfg.planner_params)
    planner_params.setdefault("laser_mount", getattr(u.laser, "mount", Pose2D()))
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
    trace = _trace(rows, scan)
    mount = getattr(u.laser, "mount", Pose2D())
    return _result(cfg, trace, outcome, stuck_reason, reached_at, start, goal, success_radius,
                   (mount.x, mount.y, mount.theta))


def _trace(rows: list[tuple], scan: Scan) -> Trace:
    cols = list(zip(*rows, strict=True))
    return Trace(
        time=np.array(cols[0], dtype=np.float64),
        true_pose=np.array(cols[1]), estimate=np.array(cols[2]), odometry=np.array(cols[3]),
        localizer_ok=np.array(cols[4], dtype=bool), ranges=np.array(cols[5]),
        command=np.array(cols[6], dtype=np.float64), stuck=np.array(cols[7], dtype=bool),
        wheels=np.array(cols[8], dtype=np.float64), collision=np.array(cols[9], dtype=bool),
        clearance=np.array(cols[10]), stage_time=np.array(cols[11], dtype=np.float64),
        scan_geometry=(scan.angle_min, scan.angle_increment, scan.range_min, scan.range_max),
    )


def _result(cfg: LoopConfig, tr: Trace, outcome: str, stuck_reason: str,
            reached_at: float | None, start: Pose2D, goal: tuple[float, float],
            success_radius: float, laser_mount: tuple[float, float, float]) -> EpisodeResult:
    xy = tr.true_pose[:, :2]
    error = np.hypot(*(tr.estimate[:, :2] - xy).T)
    heading = np.abs(np.angle(np.exp(1j * (tr.estimate[:, 2] - tr.true_pose[:, 2]))))
    final_distance = float(math.hypot(goal[0] - xy[-1, 0], goal[1] - xy[-1, 1]))
    collisions = int(tr.collision.sum())
    stages = tr.stage_time[1:] if len(tr.time) > 1 else np.zeros((1, len(STAGES)))
    return EpisodeResult(
        config=cfg,
        success=bool(final_distance <= success_radius and collisions == 0),
        outcome=outcome,
        stuck=outcome == "stuck",
        stuck_reason=stuck_reason,
        steps=len(tr.time) - 1,
        sim_time_s=float(tr.time[-1] - tr.time[0]),
        time_to_goal_s=None if reached_at is None else float(reached_at - tr.time[0]),
        path_length_m=float(np.hypot(*np.diff(xy, axis=0).T).sum()),
        collisions=collisions,
        min_clearance_m=float(tr.clearance.min()),
        final_distance_m=final_distance,
        loc_error_rmse_m=float(np.sqrt(np.mean(error**2))),
        loc_error_max_m=float(error.max()),
        loc_error_final_m=float(error[-1]),
        heading_error_rmse_rad=float(np.sqrt(np.mean(heading**2))),
        localizer_ok_share=float(tr.localizer_ok.mean()),
        stage_time_s={s: float(np.median(stages[:, k])) for k, s in enumerate(STAGES)},
        planner_step_p99_s=float(np.percentile(stages[:, 1], 99)),
        start=(start.x, start.y, start.theta),
        goal=goal,
        laser_mount=laser_mount,
        trace=tr,
    )


def _episode_axes(result: EpisodeResult) -> tuple[Any, Any]:
    """A figure with the scenario's walls, the true and estimated paths, start and goal."""
    from matplotlib.figure import Figure

    from corridor_env import scenarios

    scenario = scenarios.load(result.config.scenario)
    fig = Figure(figsize=(10, 6), layout="constrained")
    ax = fig.add_subplot()
    for line in scenario.walls.geoms:
        xs, ys = line.xy
        ax.plot(xs, ys, color="black", lw=1.5)
    tr = result.trace
    ax.plot(tr.true_pose[:, 0], tr.true_pose[:, 1], color="tab:blue", label="true path")
    ax.plot(tr.estimate[:, 0], tr.estimate[:, 1], color="tab:orange", ls="--", label="estimate")
    ax.plot(*result.start[:2], "o", color="tab:green", label="start")
    ax.plot(*result.goal, "*", color="tab:red", ms=14, label="goal")
    cfg = result.config
    ax.set_title(f"{cfg.scenario} / {cfg.localizer} / {cfg.planner} / seed {cfg.seed}: "
                 f"{result.outcome} (success {result.success})")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="best")
    return fig, ax


def _new_path(path: str | os.PathLike[str]) -> Path:
    p = Path(path)
    if p.exists():
        raise ValueError(f"{p} exists; refusing to overwrite it")
    return p


def plot_episode(result: EpisodeResult, path: str | os.PathLike[str]) -> Path:
    """Save a PNG of the episode: the walls, the true and estimated paths, start and goal."""
    p = _new_path(path)
    fig, _ = _episode_axes(result)
    fig.savefig(p, dpi=120)
    return p


def animate_episode(result: EpisodeResult, path: str | os.PathLike[str], every: int = 5,
                    fps: int = 10) -> Path:
    """Save an animated GIF (matplotlib + Pillow): the robot's true pose, its estimate and
    the laser returns (drawn from the true pose), one frame per ``every`` steps."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    p = _new_path(path)
    if every < 1:
        raise ValueError(f"animate_episode every must be >= 1, got {every}")
    fig, ax = _episode_axes(result)
    tr = result.trace
    true_dot, = ax.plot([], [], "o", color="tab:blue", ms=8)
    est_dot, = ax.plot([], [], "x", color="tab:orange", ms=8)
    returns, = ax.plot([], [], ".", color="tab:red", ms=2)
    mount = Pose2D(*result.laser_mount)
    frames = list(range(0, len(tr.time), every))

    def draw(k: int) -> tuple[Any, ...]:
        pose = Pose2D.from_array(tr.true_pose[k])
        pts = pose.compose(mount).transform_points(tr.scan(k).points())
        true_dot.set_data([pose.x], [pose.y])
        est_dot.set_data([tr.estimate[k, 0]], [tr.estimate[k, 1]])
        returns.set_data(pts[:, 0], pts[:, 1])
        return true_dot, est_dot, returns

    FuncAnimation(fig, draw, frames=frames, blit=False).save(p, writer=PillowWriter(fps=fps))
    return p


def _parse_params(values: list[str], what: str) -> dict[str, Any]:
    """``name=value`` pairs; values parsed as JSON where possible (numbers, lists), else text."""
    out: dict[str, Any] = {}
    for item in values:
        name, sep, raw = item.partition("=")
        if not sep or not name:
            raise ValueError(f"{what} entries must be name=value, got {item!r}")
        try:
            out[name] = json.loads(raw)
        except json.JSONDecodeError:
            out[name] = raw
    return out


def build_parser() -> argparse.ArgumentParser:
    """The ``python -m corridor_env.loop`` command line."""
    p = argparse.ArgumentParser(prog="python -m corridor_env.loop",
                                description="Run one closed-loop episode (localize, plan, "
                                            "control, step) and report it.")
    p.add_argument("--scenario", default="straight", help="built-in scenario name or TOML path")
    p.add_argument("--localizer", default="split_merge")
    p.add_argument("--planner", default="potential_field")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--goal", type=float, nargs=2, metavar=("X", "Y"), help="world goal [m]")
    p.add_argument("--use-map", action="store_true", help="give the scenario walls to the planner")
    p.add_argument("--max-steps", type=int)
    p.add_argument("--planner-param", action="append", default=[], metavar="NAME=VALUE")
    p.add_argument("--localizer-param", action="append", default=[], metavar="NAME=VALUE")
    p.add_argument("--render", action="store_true", help="show the episode live (pygame window)")
    p.add_argument("--plot", metavar="PNG", help="save a plot of the paths")
    p.add_argument("--animate", metavar="GIF", help="save an animation of the episode")
    p.add_argument("--out", metavar="DIR",
                   help="save episode.json, episode.clf (CARMEN) and TUM files here")
    return p


def main(argv: list[str] | None = None) -> int:
    """Run one episode from the command line; exit status 0 on success, 1 otherwise."""
    args = build_parser().parse_args(argv)
    try:
        result = run_episode(
            scenario=args.scenario, localizer=args.localizer, planner=args.planner,
            seed=args.seed, goal=args.goal, use_map=args.use_map, max_steps=args.max_steps,
            planner_params=_parse_params(args.planner_param, "--planner-param"),
            localizer_params=_parse_params(args.localizer_param, "--localizer-param"),
            render_mode="human" if args.render else None,
        )
        saved = result.save_all(args.out) if args.out else []
        if args.plot:
            saved.append(plot_episode(result, args.plot))
        if args.animate:
            saved.append(animate_episode(result, args.animate))
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    summary = result.summary()
    summary.pop("config")
    for key, value in summary.items():
        print(f"{key:>24}: {value}")
    for path in saved:
        print(f"{'saved':>24}: {path}")
    return 0 if result.success else 1


if __name__ == "__main__":
    sys.exit(main())
