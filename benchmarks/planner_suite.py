"""Compare the planners in the closed loop: scenarios x seeds x planners.

Every run is one `corridor_env.loop` episode (localize -> plan -> control -> step) with
the same localizer for every planner, by default the ``ground_truth`` oracle, so the
figures differ by the planner alone (``--localizer split_merge`` puts a real localizer's
errors into the loop). Scored per
run (design section 7): success, collisions, path length over the shortest
collision-free path (a visibility graph on the episode's free space shrunk by half the
robot's width, shapely + scipy's Dijkstra; for a successful run, to where the robot
stopped, within the goal tolerance), time to goal, whether the planner got stuck
in a local minimum, and the planner step time (median and p99; target <= 20 us for the
potential field step, measured here on a shared machine, so noisy). One JSON record per
run under ``OUT/records``, a table per scenario and overall, ``summary.json`` and PNG
plots under ``OUT/plots``. A rerun resumes where an interrupted one stopped.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

import planners
from benchmarks.options import add_common_arguments, common_options
from benchmarks.records import write_json_atomic
from benchmarks.report import Column, format_table, summarize
from benchmarks.sweep import run_check, run_sweep
from benchmarks.trajectories import scenario_hash
from corridor_env import scenarios
from corridor_env.loop import GROUND_TRUTH

__all__ = ["add_arguments", "run", "planner_task", "shortest_path_length", "suite_configs"]

QUICK_SCENARIOS = ("straight", "u_trap")
PATH_EVERY = 5  # keep every 5th true pose of a run for the plots
METRICS = ("success", "collisions", "stuck", "path_ratio", "time_to_goal_s", "min_clearance_m",
           "loc_error_rmse_m")


def shortest_path_length(free_space: Any, start: tuple[float, float], goal: tuple[float, float],
                         clearance: float = 0.0) -> float:
    """Length [m] of the shortest path from ``start`` to ``goal`` inside ``free_space``
    (shapely polygon) kept ``clearance`` [m] from its boundary; ``inf`` if there is none.

    A visibility graph over the shrunk free space's vertices: an edge wherever the straight
    segment lies inside it, then Dijkstra (scipy). If start or goal lie within the
    clearance of a wall, the unshrunk free space is used.
    """
    region = free_space.buffer(-clearance) if clearance > 0 else free_space
    ends = shapely.points([start, goal])
    if clearance > 0 and not shapely.covers(region, ends).all():
        region = free_space
    if not shapely.covers(region, ends).all():
        raise ValueError(f"start {start} or goal {goal} is not in the free space")
    rings = [g.exterior for g in getattr(region, "geoms", [region])]
    rings += [r for g in getattr(region, "geoms", [region]) for r in g.interiors]
    corners = [np.asarray(r.coords)[:-1] for r in rings]
    nodes = np.vstack([np.array([start, goal]), *corners])
    shapely.prepare(region)
    i, j = np.triu_indices(len(nodes), k=1)
    lines = shapely.linestrings(np.stack([nodes[i], nodes[j]], axis=1))
    visible = shapely.covers(region, lines)
    lengths = np.hypot(*(nodes[i] - nodes[j]).T)[visible]
    n = len(nodes)
    graph = csr_matrix((lengths, (i[visible], j[visible])), shape=(n, n))
    return float(dijkstra(graph, directed=False, indices=0)[1])


def planner_task(config: dict[str, Any], root: str) -> dict[str, Any]:
    """One episode. Config: ``scenario``, ``scenario_hash``, ``seed``, ``planner``,
    ``localizer``, ``use_map``, ``max_steps``."""
    import gymnasium

    from corridor_env import ENV_ID
    from corridor_env.loop import run_episode

    if scenario_hash(config["scenario"]) != config["scenario_hash"]:
        raise ValueError(f"scenario {config['scenario']!r} changed since this config was made")
    env = gymnasium.make(ENV_ID, scenario=config["scenario"], max_episode_steps=config["max_steps"])
    try:
        res = run_episode(env=env, scenario=config["scenario"], localizer=config["localizer"],
                          planner=config["planner"], use_map=config["use_map"],
                          seed=config["seed"], max_steps=config["max_steps"])
        u = env.unwrapped
        free, margin = u.world.layout.free_space, 0.5 * u.robot_config.width
        shortest = shortest_path_length(free, res.start[:2], res.goal, margin)
        end = tuple(res.trace.true_pose[-1, :2])
        to_end = shortest_path_length(free, res.start[:2], end, margin) if res.success else None
    finally:
        env.close()
    reached = res.outcome == "reached"
    plan_s = res.trace.stage_time[1:, 1]
    return {
        "success": bool(res.success),
        "outcome": res.outcome,
        "stuck": bool(res.stuck),
        "stuck_reason": res.stuck_reason,
        "collisions": int(res.collisions),
        "path_length_m": res.path_length_m,
        "shortest_path_m": shortest,
        "path_ratio": res.path_length_m / to_end if to_end else None,
        "time_to_goal_s": res.time_to_goal_s if reached else None,
        "min_clearance_m": res.min_clearance_m,
        "final_distance_m": res.final_distance_m,
        "loc_error_rmse_m": res.loc_error_rmse_m,
        "steps": res.steps,
        "path": res.trace.true_pose[::PATH_EVERY, :2],
        "timing": {
            "plan_median_s": float(np.median(plan_s)) if plan_s.size else None,
            "plan_p99_s": float(np.percentile(plan_s, 99)) if plan_s.size else None,
        },
    }


def suite_configs(scenario_names: list[str], seeds: int, planner_names: list[str],
                  localizer: str, use_map: bool, max_steps: int) -> list[dict[str, Any]]:
    """Every (scenario, seed, planner) run, scenario-major."""
    if seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {seeds}")
    if max_steps < 1:
        raise ValueError(f"--max-steps must be >= 1, got {max_steps}")
    known = planners.available()
    for name in planner_names:
        if name not in known:
            raise ValueError(f"unknown planner {name!r}; available: {', '.join(known)}")
    return [
        {"scenario": s, "scenario_hash": scenario_hash(s), "seed": seed, "planner": p,
         "localizer": localizer, "use_map": use_map, "max_steps": max_steps}
        for s in scenario_names for seed in range(seeds) for p in planner_names
    ]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser, "planners")
    parser.add_argument("--scenarios", nargs="+", default=None, metavar="NAME",
                        help="built-in names or TOML paths (default: every built-in; "
                             f"--quick: {', '.join(QUICK_SCENARIOS)})")
    parser.add_argument("--seeds", type=int, default=None, metavar="N",
                        help="seeds per scenario (default 10; --quick: 3)")
    parser.add_argument("--planners", nargs="+", default=None, metavar="NAME",
                        help="planners to compare (default: every available one)")
    parser.add_argument("--localizer", default=GROUND_TRUTH,
                        help="the localizer every planner runs with (default: %(default)s, the "
                             "oracle that hands the planner the true pose; any localizer name "
                             "puts its errors into the loop)")
    parser.add_argument("--use-map", action="store_true",
                        help="give the scenario's walls to the planners that take a map")
    parser.add_argument("--max-steps", type=int, default=None, metavar="N",
                        help="control steps (0.1 s) per episode (default 2000; --quick: 600)")


def _rows(records: list[dict[str, Any]], group_by: list[str]) -> list[dict[str, Any]]:
    rows = summarize(records, group_by, METRICS + ("plan_median_s",))
    for row in rows:
        row["success_pct"] = 100.0 * (row["success"] or 0.0)
        row["stuck_count"] = round((row["stuck"] or 0.0) * row["stuck_n"])
        row["plan_us"] = None if row["plan_median_s"] is None else 1e6 * row["plan_median_s"]
    return rows


COLUMNS = [
    Column("runs", "n"),
    Column("success %", "success_pct", lambda v: f"{v:.0f}"),
    Column("collisions", "collisions", lambda v: f"{v:.2f}"),
    Column("stuck", "stuck_count"),
    Column("path/shortest", "path_ratio", lambda v: f"{v:.3f}"),
    Column("time to goal [s]", "time_to_goal_s", lambda v: f"{v:.1f}"),
    Column("min clearance [m]", "min_clearance_m", lambda v: f"{v:.3f}"),
    Column("plan step [us]", "plan_us", lambda v: f"{v:.1f}"),
]


def _plot(records: list[dict[str, Any]], out: Path, planner_names: list[str]) -> list[Path]:
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    paths = []
    (out / "plots").mkdir(parents=True, exist_ok=True)
    for name in dict.fromkeys(r["config"]["scenario"] for r in records):
        runs = [r for r in records if r["config"]["scenario"] == name and r["config"]["seed"] == 0]
        fig = Figure(figsize=(9, 5), layout="constrained")
        ax = fig.add_subplot()
        segs = scenarios.load(name).segments().reshape(-1, 2, 2)
        ax.add_collection(LineCollection(segs, colors="0.25", linewidths=1.5))
        for r in runs:
            xy = np.asarray(r["result"]["path"])
            ax.plot(xy[:, 0], xy[:, 1], label=f"{r['config']['planner']} ({r['result']['outcome']})")
        ax.set_aspect("equal", adjustable="datalim")
        ax.autoscale_view()
        ax.set_title(f"{Path(name).stem}, seed 0: true paths")
        ax.legend(loc="best", fontsize="small")
        path = out / "plots" / f"paths_{Path(name).stem}.png"
        fig.savefig(path, dpi=110)
        paths.append(path)
    fig = Figure(figsize=(8, 4), layout="constrained")
    ax = fig.add_subplot()
    rows = _rows(records, ["scenario", "planner"])
    names = list(dict.fromkeys(r["scenario"] for r in rows))
    width = 0.8 / max(1, len(planner_names))
    for k, planner in enumerate(planner_names):
        values = [next((r["success_pct"] for r in rows if r["scenario"] == s and r["planner"] == planner), 0)
                  for s in names]
        ax.bar(np.arange(len(names)) + k * width, values, width, label=planner)
    ax.set_xticks(np.arange(len(names)) + 0.4 - width / 2, [Path(s).stem for s in names])
    ax.set_ylabel("success [%]")
    ax.legend(fontsize="small")
    path = out / "plots" / "success.png"
    fig.savefig(path, dpi=110)
    return [*paths, path]


def run(args: argparse.Namespace) -> int:
    opts = common_options(args)
    if opts.check:
        return run_check(opts)
    scenario_names = args.scenarios or (list(QUICK_SCENARIOS) if opts.quick else scenarios.available())
    planner_names = args.planners or planners.available()
    seeds = args.seeds if args.seeds is not None else (3 if opts.quick else 10)
    max_steps = args.max_steps if args.max_steps is not None else (600 if opts.quick else 2000)
    configs = suite_configs(scenario_names, seeds, planner_names, args.localizer, args.use_map,
                            max_steps)
    records = run_sweep(planner_task, configs, opts, desc="planners")
    per_scenario = _rows(records, ["scenario", "planner"])
    overall = _rows(records, ["planner"])
    for name in dict.fromkeys(r["scenario"] for r in per_scenario):
        rows = [r for r in per_scenario if r["scenario"] == name]
        print(format_table(rows, [Column("planner", "planner"), *COLUMNS], title=f"\n{name}"))
    print(format_table(overall, [Column("planner", "planner"), *COLUMNS],
                       title=f"\nall scenarios (localizer {args.localizer}, {seeds} seeds)"))
    write_json_atomic(opts.out / "summary.json",
                      {"per_scenario": per_scenario, "overall": overall,
                       "localizer": args.localizer, "use_map": args.use_map})
    for path in _plot(records, opts.out, planner_names):
        print(f"plot: {path}")
    return 0
