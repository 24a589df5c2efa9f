"""Compare the localizers on simulated suites: scenarios x seeds x localizers.

Two modes. **replay**: each (scenario, seed) is driven once by a planner that knows the
true pose and recorded (scans, wheel odometry, true poses) under
``OUT/trajectories/``; every localizer then replays the same scans, so their figures
differ only by the method. **closed_loop**: each localizer's estimate drives the robot
(localize -> plan -> control -> step, `corridor_env.loop`), so errors feed back into
the path. ``--replay`` runs the replay mode only.

Named SLAM scenarios (`SLAM_SCENARIOS`: ``university_laps``, ``aliased_corridors``) are
recorded along their scripted routes (`benchmarks.routes`: laps that come back where they
have been) instead of start-to-goal; they run only when named (``--scenarios
university_laps aliased_corridors --replay``). A localizer that revises its past
(``revises_past``) is scored on its final trajectory, with its online estimates' ATE
beside it, the final trajectory's ATE after rigid alignment (`benchmarks.metrics.
aligned_ate_rmse`, the usual SLAM figure: the map's shape, not its orientation about the
start), its accepted loop closures and how many of them are false (their measured
relative pose more than `FALSE_LOOP_M` or `FALSE_LOOP_RAD` from the true one).

Scored per run (design section 7): drift in % of the distance travelled, ATE RMSE and
max, RPE per metre, share of ``ok=False`` updates, update time median and p99; tables
per scenario and overall, paired comparisons between localizers on the same seeds
(Wilcoxon signed-rank), one JSON record per run under ``OUT/records``, ``summary.json``
and PNG plots under ``OUT/plots``. Poses are scored as robot poses in the world frame;
every localizer starts at the true start pose. A rerun resumes where an interrupted one
stopped; ``--check DIR`` re-runs a sample of DIR's records and confirms them bit for bit.
"""

from __future__ import annotations

import argparse
import math
from collections import Counter
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

import localizers
from benchmarks.localizer_specs import base_name, resolve, with_profiles
from benchmarks.metrics import aligned_ate_rmse, timing_stats, trajectory_metrics
from benchmarks.options import CommonOptions, add_common_arguments, common_options
from benchmarks.routes import ROUTES, record_route
from benchmarks.sweep import run_check, run_sweep
from benchmarks.trajectories import (
    Trajectory,
    recording_result,
    recording_task,
    require_same_scenario,
    scenario_hash,
)
from corridor_env import scenarios
from corridor_env.geometry import relative_arrays

__all__ = [
    "MODES",
    "SuiteConfig",
    "add_arguments",
    "closed_loop_config",
    "closed_loop_task",
    "default_localizers",
    "default_suite",
    "replay_task",
    "run",
    "run_suite",
]

MODES = ("replay", "closed_loop")
SLAM_SCENARIOS = tuple(ROUTES)
"""The named SLAM scenarios, recorded along `benchmarks.routes.ROUTES`."""
FALSE_LOOP_M = 0.2
FALSE_LOOP_RAD = 0.05
"""A loop closure whose relative pose is off the truth by more than these [m, rad] is
false (a correct one is off by a few cm at most)."""
QUICK_SCENARIOS = ("straight", "l_turn")
QUICK_MAX_STEPS = 700
"""Enough for the L-turn's corner (about 17 m in) and some metres past it."""
QUICK_SEEDS = 2
THESIS_FIRST = ("split_merge", "ransac_ga", "wall_distance", "odometry", "icp")
"""Table order: the thesis's three methods, then the baselines, then any plug-ins."""


def default_localizers() -> tuple[str, ...]:
    """Every available localizer, the thesis's methods first, each of them twice: "NAME
    thesis (laser only)" and "NAME fused" (`benchmarks.localizer_specs`)."""
    names = localizers.available()
    return with_profiles([n for n in THESIS_FIRST if n in names]
                         + [n for n in names if n not in THESIS_FIRST])
REASONS_KEPT = 5


@dataclass(frozen=True)
class SuiteConfig:
    """What a localizer suite runs.

    ``scenarios``: built-in names or TOML paths; ``seeds``: seeds 0 ... seeds-1 per
    scenario; ``localizers``: registry names; ``modes``: subset of `MODES`;
    ``max_steps``: control steps per episode (0.1 s each); ``planner``: the closed
    loop's planner.
    """

    scenarios: tuple[str, ...]
    seeds: int = 10
    localizers: tuple[str, ...] = ()
    modes: tuple[str, ...] = MODES
    max_steps: int = 1000
    planner: str = "wavefront"

    def __post_init__(self) -> None:
        if not self.scenarios:
            raise ValueError("SuiteConfig.scenarios is empty")
        for s in self.scenarios:
            scenarios.load(s)  # unknown names and broken files fail here, named
        if self.seeds < 1:
            raise ValueError(f"SuiteConfig.seeds must be >= 1, got {self.seeds}")
        if not self.localizers:
            raise ValueError("SuiteConfig.localizers is empty")
        unknown = sorted({base_name(n) for n in self.localizers} - set(localizers.available()))
        if unknown:
            raise ValueError(f"unknown localizer(s) {unknown}; available: {localizers.available()}")
        if not self.modes or set(self.modes) - set(MODES):
            raise ValueError(f"SuiteConfig.modes must be a non-empty subset of {MODES}, "
                             f"got {self.modes}")
        if self.max_steps < 2:
            raise ValueError(f"SuiteConfig.max_steps must be >= 2, got {self.max_steps}")


def localizer_params(entry: str, seed: int) -> dict[str, Any]:
    """Overrides of the defaults of the row ``entry`` (a name, a thesis profile or a
    spec, `benchmarks.localizer_specs.resolve`): its parameters and its ``seed`` field
    (if any) set to ``seed``. (The loop gives every localizer the platform's laser mount,
    in replays and closed loops.)"""
    name, params = resolve(entry)
    params_cls = localizers.registry.get(name).Params
    names = {f.name for f in fields(params_cls)} if params_cls is not type(None) else set()
    return {**params, "seed": int(seed)} if "seed" in names else params


def recording_configs(suite: SuiteConfig) -> list[dict[str, Any]]:
    """One recording per (scenario, seed)."""
    return [
        {"scenario": s, "scenario_hash": scenario_hash(s), "seed": seed,
         "max_steps": suite.max_steps}
        for s in suite.scenarios for seed in range(suite.seeds)
    ]


def route_recording_task(config: dict[str, Any], root: str) -> dict[str, Any]:
    """`recording_task` for a named SLAM scenario: its scripted route (the route, not
    ``max_steps``, sets its length)."""
    require_same_scenario(config)
    traj, outcome = record_route(config["scenario"], config["seed"])
    return recording_result(config, traj, outcome)


def replay_configs(suite: SuiteConfig, recordings: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One replay per recording and localizer, naming the recording's file and hash."""
    return [
        {"mode": "replay", "scenario": r["config"]["scenario"],
         "scenario_hash": r["config"]["scenario_hash"], "seed": r["config"]["seed"],
         "localizer": name, "params": localizer_params(name, r["config"]["seed"]),
         "trajectory": r["files"][0], "trajectory_sha256": r["result"]["sha256"]}
        for r in recordings for name in suite.localizers
    ]


def closed_loop_config(scenario: str, seed: int, localizer: str, planner: str,
                       max_steps: int) -> dict[str, Any]:
    """The config of one closed-loop episode (the planner gets the scenario's map)."""
    return {"mode": "closed_loop", "scenario": scenario, "scenario_hash": scenario_hash(scenario),
            "seed": seed, "localizer": localizer,
            "params": localizer_params(localizer, seed), "planner": planner,
            "use_map": True, "max_steps": max_steps}


def closed_loop_configs(suite: SuiteConfig) -> list[dict[str, Any]]:
    """One closed-loop episode per scenario, seed and localizer."""
    return [closed_loop_config(s, seed, name, suite.planner, suite.max_steps)
            for s in suite.scenarios for seed in range(suite.seeds) for name in suite.localizers]


def _scored(estimate: np.ndarray, truth: np.ndarray, ok: np.ndarray, update_s: np.ndarray,
            reasons: list[str]) -> dict[str, Any]:
    """A run's output: metrics, the estimated path, ok flags, top reasons, and timing."""
    top = Counter(r for r in reasons if r).most_common(REASONS_KEPT)
    return {
        **trajectory_metrics(estimate, truth, ok),
        "estimate": estimate,
        "ok": ok,
        "reasons": dict(top),
        "timing": {**timing_stats(update_s), "update_s": update_s},
    }


def replay_task(config: dict[str, Any], root: str) -> dict[str, Any]:
    """Replay the recorded trajectory of ``config`` through its localizer and score it.

    The replay is the closed loop (`corridor_env.loop.run_on`) on the recording as an
    open-loop platform (`Trajectory.platform`), so the localizer gets the laser's mount
    and the odometry increments exactly as in a closed-loop episode; its estimates are
    robot poses, scored against the true robot poses.
    """
    from corridor_env.loop import run_on  # imported lazily: it needs the planners

    traj = Trajectory.load(Path(root) / config["trajectory"], config["trajectory_sha256"])
    name = base_name(config["localizer"])
    if not localizers.registry.get(name).revises_past:
        res = run_on(traj.platform(), localizer=name, localizer_params=config["params"],
                     planner=None, seed=config["seed"])
        tr = res.trace
        return _scored(tr.estimate, traj.truth, tr.localizer_ok[1:], tr.stage_time[1:, 0],
                       list(tr.localizer_reason[1:]))
    loc = localizers.make(name, **config["params"],
                          laser_mount=tuple(float(v) for v in traj.mount))
    res = run_on(traj.platform(), localizer_object=loc, planner=None, seed=config["seed"])
    tr = res.trace
    out = _scored(res.refined, traj.truth, tr.localizer_ok[1:], tr.stage_time[1:, 0],
                  list(tr.localizer_reason[1:]))
    closures = loc.loop_closures()
    measured = np.array([c.pose for c in closures]).reshape(-1, 3)
    a = np.array([c.scan_a for c in closures], dtype=int)
    b = np.array([c.scan_b for c in closures], dtype=int)
    error = relative_arrays(measured, relative_arrays(traj.truth[b], traj.truth[a]))
    false = (np.hypot(error[:, 0], error[:, 1]) > FALSE_LOOP_M) | (np.abs(error[:, 2])
                                                                    > FALSE_LOOP_RAD)
    online = trajectory_metrics(tr.estimate, traj.truth, tr.localizer_ok[1:])
    out.update(online_ate_rmse_m=online["ate_rmse_m"], loop_closures=len(closures),
               false_loops=int(false.sum()),
               aligned_ate_rmse_m=aligned_ate_rmse(res.refined, traj.truth))
    return out


def closed_loop_task(config: dict[str, Any], root: str) -> dict[str, Any]:
    """One closed-loop episode with ``config``'s localizer driving; scored like a replay."""
    from corridor_env.loop import run_episode  # imported lazily: it needs the planners

    require_same_scenario(config)
    res = run_episode(scenario=config["scenario"], localizer=base_name(config["localizer"]),
                      planner=config["planner"], use_map=config["use_map"], seed=config["seed"],
                      localizer_params=config["params"], max_steps=config["max_steps"])
    tr = res.trace
    out = _scored(tr.estimate, tr.true_pose, tr.localizer_ok[1:], tr.stage_time[1:, 0],
                  list(tr.localizer_reason[1:]))
    out.update(truth=tr.true_pose, goal=res.goal, outcome=res.outcome, success=bool(res.success),
               collisions=int(res.collisions), steps=int(res.steps))
    return out


def run_suite(suite: SuiteConfig, opts: CommonOptions) -> list[dict[str, Any]]:
    """Record what is missing, then run every replay and closed-loop episode; return the
    run records (replays first)."""
    runs: list[dict[str, Any]] = []
    if "replay" in suite.modes:
        configs = recording_configs(suite)
        recordings = run_sweep(recording_task, [c for c in configs
                                                if c["scenario"] not in ROUTES],
                               opts, desc="recording")
        routes = [c for c in configs if c["scenario"] in ROUTES]
        if routes:
            recordings += run_sweep(route_recording_task, routes, opts, desc="route recording")
        runs += run_sweep(replay_task, replay_configs(suite, recordings), opts, desc="replay")
    if "closed_loop" in suite.modes:
        runs += run_sweep(closed_loop_task, closed_loop_configs(suite), opts, desc="closed loop")
    return runs


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser, "localizers")
    parser.add_argument("--scenarios", nargs="+", default=None, metavar="NAME",
                        help="built-in names or TOML paths (default: every built-in; "
                             f"--quick: {', '.join(QUICK_SCENARIOS)})")
    parser.add_argument("--seeds", type=int, default=None, metavar="N",
                        help=f"seeds per scenario (default 10; --quick: {QUICK_SEEDS})")
    parser.add_argument("--localizers", nargs="+", default=None, metavar="NAME",
                        help="localizers to compare (default: every available one)")
    parser.add_argument("--replay", action="store_true",
                        help="only replay the recorded trajectories (no closed loop)")
    parser.add_argument("--max-steps", type=int, default=None, metavar="N",
                        help="control steps (0.1 s) per episode (default 1000; --quick: "
                             f"{QUICK_MAX_STEPS})")


def default_suite(quick: bool, **overrides: Any) -> SuiteConfig:
    """The full suite (every built-in scenario but the named SLAM ones, 10 seeds, 1000
    steps, both modes) or the
    quick one (`QUICK_SCENARIOS`, `QUICK_SEEDS` seeds, `QUICK_MAX_STEPS` steps); any
    `SuiteConfig` field given in ``overrides`` (not None) replaces the default."""
    available = scenarios.available()
    defaults: dict[str, Any] = {
        "scenarios": tuple(s for s in QUICK_SCENARIOS if s in available) if quick
        else tuple(s for s in available if s not in SLAM_SCENARIOS),
        "seeds": QUICK_SEEDS if quick else 10,
        "localizers": default_localizers(),
        "modes": MODES,
        "max_steps": QUICK_MAX_STEPS if quick else 1000,
    }
    if not defaults["scenarios"]:
        defaults["scenarios"] = tuple(available[:1])
    defaults.update({k: v for k, v in overrides.items() if v is not None})
    return SuiteConfig(**defaults)


def suite_from_args(args: argparse.Namespace, quick: bool) -> SuiteConfig:
    """The `SuiteConfig` the command line asks for (``--quick`` changes the defaults)."""
    return default_suite(
        quick,
        scenarios=tuple(args.scenarios) if args.scenarios else None,
        seeds=args.seeds,
        localizers=tuple(args.localizers) if args.localizers else None,
        modes=("replay",) if args.replay else None,
        max_steps=args.max_steps,
    )


def run(args: argparse.Namespace) -> int:
    from benchmarks.localizer_report import write_report
    from benchmarks.report import reference_clock

    opts = common_options(args)
    if opts.check:
        return run_check(opts)
    suite = suite_from_args(args, opts.quick)
    with reference_clock() as clock:  # times a reference under the sweep's load
        runs = run_suite(suite, opts)
    print(write_report(runs, opts.out, suite.localizers, clock))
    slam = [r for r in runs if "false_loops" in r["result"]]
    if slam:
        print("SLAM (final trajectory): scenario, seed, localizer, ATE RMSE final / online / "
              "final rigidly aligned [m], loop closures, false")
    for r in slam:
        c, res = r["config"], r["result"]
        print(f"  {c['scenario']} seed {c['seed']} {c['localizer']}: "
              f"{res['ate_rmse_m']:.4f} / {res['online_ate_rmse_m']:.4f} / "
              f"{res['aligned_ate_rmse_m']:.4f}, "
              f"{res['loop_closures']} loops, {res['false_loops']} false")
    return 0 if all(math.isfinite(r["result"]["ate_rmse_m"]) for r in runs) else 1
