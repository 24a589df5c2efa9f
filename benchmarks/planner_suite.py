"""Compare the planners in the closed loop: scenarios x seeds x planners.

Every run is one `corridor_env.loop` episode (localize -> plan -> control -> step) with
the same localizer for every planner, by default the ``ground_truth`` oracle, so the
figures differ by the planner alone (``--localizer split_merge`` puts a real localizer's
errors into the loop). The robot carries ``--scanners`` LMS 200: 1 (facing forward) or 2
(and one facing backward, as on the thesis's robot); every planner gets every scan.

Every episode is certified solvable before it runs (`corridor_env.certify`: a path with
the robot's turning radius of clearance exists, and no person blocks the only passage
for good; unsolvable draws are redrawn, their count recorded), and success is counted
over the certified episodes only. Scored per run (design section 7): success,
collisions with walls and with people, path length over the shortest collision-free
path (a visibility graph on the episode's free space shrunk by half the robot's width,
shapely + scipy's Dijkstra; for a successful run, to where the robot stopped, within the
goal tolerance), time to goal, whether the planner got stuck, and the planner step time
(median and p99, against the LMS's 13.3 ms; measured on a shared machine, so noisy).
Every failed run is named with its cause and a picture (``OUT/plots/failures``). One
JSON record per run under ``OUT/records``, a table per scenario and overall,
``summary.json`` and PNG plots under ``OUT/plots``. A rerun resumes where an interrupted
one stopped.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

import planners
from benchmarks.options import add_common_arguments, common_options
from benchmarks.records import write_json_atomic
from benchmarks.report import Column, format_table, record_value, reference_clock, summarize
from benchmarks.sweep import run_check, run_sweep
from benchmarks.trajectories import scenario_hash
from corridor_env import scenarios
from corridor_env.loop import GROUND_TRUTH

__all__ = ["add_arguments", "run", "planner_task", "shortest_path_length", "suite_configs",
           "failures"]

QUICK_SCENARIOS = ("straight", "u_trap")
PATH_EVERY = 5  # keep every 5th true pose of a run for the plots
METRICS = ("success", "collisions", "wall_collisions", "person_collisions", "stuck",
           "path_ratio", "time_to_goal_s", "min_clearance_m", "loc_error_rmse_m", "redraws")
SCANNER_MOUNTS = ((0.25, 0.0, 0.0), (-0.25, 0.0, math.pi))
"""The LMS 200 mounts [m, m, rad] of ``--scanners 1`` (the first) and ``2`` (both)."""
LMS_PERIOD_MS = 13.3  # [ms] one LMS 200 sweep: the planner step's budget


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


def _lasers(scanners: int) -> list[Any]:
    from corridor_env.lms200_model import LMS200Config, SimulatedLMS200

    return [SimulatedLMS200(LMS200Config(mount=m)) for m in SCANNER_MOUNTS[:scanners]]


def _cause(res: Any, world: Any, corners: np.ndarray) -> str:
    """Why a run failed, in words (empty for a success)."""
    from corridor_env.geometry import Pose2D

    if res.success:
        return ""
    if res.outcome == "collision":
        body = shapely.Polygon(Pose2D(*res.trace.true_pose[-1]).transform_points(corners))
        wall = float(shapely.distance(world.walls, body))
        moving = world.moving_segments()
        person = (float(shapely.distance(shapely.multilinestrings(moving.reshape(-1, 2, 2)), body))
                  if len(moving) else math.inf)
        return "collision with a person" if person < wall else "collision with a wall"
    if res.outcome == "stuck":
        return f"stuck: {res.stuck_reason}"
    return res.outcome if res.outcome != "reached" else (
        f"stopped {res.final_distance_m:.2f} m from the goal")


def planner_task(config: dict[str, Any], root: str) -> dict[str, Any]:
    """One episode. Config: ``scenario``, ``scenario_hash``, ``seed``, ``planner``,
    ``localizer``, ``use_map``, ``max_steps``, ``scanners``."""
    import gymnasium

    from corridor_env import ENV_ID
    from corridor_env.loop import run_episode

    if scenario_hash(config["scenario"]) != config["scenario_hash"]:
        raise ValueError(f"scenario {config['scenario']!r} changed since this config was made")
    env = gymnasium.make(ENV_ID, scenario=config["scenario"], max_episode_steps=config["max_steps"],
                         laser=_lasers(config["scanners"]))
    try:
        res = run_episode(env=env, scenario=config["scenario"], localizer=config["localizer"],
                          planner=config["planner"], use_map=config["use_map"],
                          seed=config["seed"], max_steps=config["max_steps"])
        u = env.unwrapped
        layout, rc = u.world.layout, u.robot_config
        free, margin = layout.free_space, 0.5 * rc.width
        shortest = shortest_path_length(free, res.start[:2], res.goal, margin)
        end = tuple(res.trace.true_pose[-1, :2])
        to_end = shortest_path_length(free, res.start[:2], end, margin) if res.success else None
        hx, hy = 0.5 * rc.length, 0.5 * rc.width
        cause = _cause(res, u.world, np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]]))
        movers = np.asarray(u.world.mover_centers).tolist()
        obstacles = [np.asarray(o.exterior.coords).tolist() for o in layout.obstacles]
    finally:
        env.close()
    reached = res.outcome == "reached"
    plan_s = res.trace.stage_time[1:, 1]
    return {
        "success": bool(res.success),
        "certified": bool(layout.certified),
        "redraws": int(layout.redraws),
        "outcome": res.outcome,
        "cause": cause,
        "stuck": bool(res.stuck),
        "stuck_reason": res.stuck_reason,
        "collisions": int(res.collisions),
        "wall_collisions": int(cause == "collision with a wall"),
        "person_collisions": int(cause == "collision with a person"),
        "path_length_m": res.path_length_m,
        "shortest_path_m": shortest,
        "path_ratio": res.path_length_m / to_end if to_end else None,
        "time_to_goal_s": res.time_to_goal_s if reached else None,
        "min_clearance_m": res.min_clearance_m,
        "final_distance_m": res.final_distance_m,
        "loc_error_rmse_m": res.loc_error_rmse_m,
        "steps": res.steps,
        "start": list(res.start),
        "goal": list(res.goal),
        "movers_at_end": movers,
        "obstacles": obstacles,
        "path": res.trace.true_pose[::PATH_EVERY, :2],
        "end_pose": res.trace.true_pose[-1].tolist(),
        "timing": {
            "plan_median_s": float(np.median(plan_s)) if plan_s.size else None,
            "plan_p99_s": float(np.percentile(plan_s, 99)) if plan_s.size else None,
        },
    }


def suite_configs(scenario_names: list[str], seeds: int, planner_names: list[str],
                  localizer: str, use_map: bool, max_steps: int, scanners: int = 2,
                  first_seed: int = 0) -> list[dict[str, Any]]:
    """Every (scenario, seed, planner) run, scenario-major; the seeds are
    ``first_seed, ..., first_seed + seeds - 1``."""
    if scanners not in (1, 2):
        raise ValueError(f"--scanners must be 1 or 2, got {scanners}")
    if seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {seeds}")
    if first_seed < 0:
        raise ValueError(f"--first-seed must be >= 0, got {first_seed}")
    if max_steps < 1:
        raise ValueError(f"--max-steps must be >= 1, got {max_steps}")
    known = planners.available()
    for name in planner_names:
        if name not in known:
            raise ValueError(f"unknown planner {name!r}; available: {', '.join(known)}")
    return [
        {"scenario": s, "scenario_hash": scenario_hash(s), "seed": seed, "planner": p,
         "localizer": localizer, "use_map": use_map, "max_steps": max_steps,
         "scanners": scanners}
        for s in scenario_names for seed in range(first_seed, first_seed + seeds)
        for p in planner_names
    ]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser, "planners")
    parser.add_argument("--scenarios", nargs="+", default=None, metavar="NAME",
                        help="built-in names or TOML paths (default: every built-in; "
                             f"--quick: {', '.join(QUICK_SCENARIOS)})")
    parser.add_argument("--seeds", type=int, default=None, metavar="N",
                        help="seeds per scenario (default 10; --quick: 3)")
    parser.add_argument("--first-seed", type=int, default=0, metavar="K",
                        help="the first seed: runs seeds K to K + N - 1 (default: %(default)s), "
                             "to check other draws than the usual ones")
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
    parser.add_argument("--scanners", type=int, choices=(1, 2), default=2,
                        help="LMS 200 scanners on the robot: 1 facing forward, or 2, one "
                             "facing backward too as on the thesis's robot (default: %(default)s)")


def _rows(records: list[dict[str, Any]], group_by: list[str]) -> list[dict[str, Any]]:
    """Summary rows over the certified (solvable) episodes; ``uncertified`` counts the
    others, left out."""
    kept = [r for r in records if r["result"].get("certified", False)]
    rows = summarize(kept, group_by, METRICS + ("plan_median_s", "plan_p99_s"))
    for row in rows:
        members = [r for r in kept if all(record_value(r, k) == row[k] for k in group_by)]
        row["success_pct"] = 100.0 * (row["success"] or 0.0)
        row["stuck_count"] = round((row["stuck"] or 0.0) * row["stuck_n"])
        row["wall_hits"] = sum(record_value(r, "wall_collisions") for r in members)
        row["person_hits_per_run"] = row["person_collisions"] or 0.0
        row["redraws_total"] = sum(record_value(r, "redraws") for r in members)
        row["plan_us"] = None if row["plan_median_s"] is None else 1e6 * row["plan_median_s"]
        row["plan_p99_ms"] = None if row["plan_p99_s"] is None else 1e3 * row["plan_p99_s"]
        worst = [record_value(r, "plan_p99_s") for r in members]
        worst = [w for w in worst if w is not None]
        row["plan_p99_worst_ms"] = 1e3 * max(worst) if worst else None
        row["uncertified"] = sum(
            1 for r in records if not r["result"].get("certified", False)
            and all(record_value(r, k) == row[k] for k in group_by))
    return rows


COLUMNS = [
    Column("runs", "n"),
    Column("success %", "success_pct", lambda v: f"{v:.0f}"),
    Column("wall hits", "wall_hits"),
    Column("person hits/run", "person_hits_per_run", lambda v: f"{v:.2f}"),
    Column("stuck", "stuck_count"),
    Column("path/shortest", "path_ratio", lambda v: f"{v:.3f}"),
    Column("time to goal [s]", "time_to_goal_s", lambda v: f"{v:.1f}"),
    Column("min clearance [m]", "min_clearance_m", lambda v: f"{v:.3f}"),
    Column("plan step [us]", "plan_us", lambda v: f"{v:.1f}"),
    Column("plan p99 [ms]", "plan_p99_ms", lambda v: f"{v:.1f}"),
    Column("redraws", "redraws_total"),
]
FAILURE_COLUMNS = [Column("scenario", "scenario"), Column("seed", "seed"),
                   Column("planner", "planner"), Column("cause", "cause"),
                   Column("picture", "picture")]


def failures(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per failed certified run: scenario, seed, planner and cause."""
    return [{"scenario": Path(r["config"]["scenario"]).stem, "seed": r["config"]["seed"],
             "planner": r["config"]["planner"], "cause": r["result"]["cause"]}
            for r in records if r["result"].get("certified", False) and not r["result"]["success"]]


def _draw_run(ax: Any, name: str, runs: list[dict[str, Any]]) -> None:
    """Walls, the runs' obstacles, true paths, start and goal markers; axes in metres."""
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Polygon as Patch

    segs = scenarios.load(name).segments().reshape(-1, 2, 2)
    ax.add_collection(LineCollection(segs, colors="0.25", linewidths=1.5))
    for r in runs:
        res = r["result"]
        for poly in res.get("obstacles", []):
            ax.add_patch(Patch(poly, closed=True, facecolor="0.75", edgecolor="0.25"))
        xy = np.asarray(res["path"]).reshape(-1, 2)
        line, = ax.plot(xy[:, 0], xy[:, 1],
                        label=f"{r['config']['planner']} ({res['cause'] or res['outcome']})")
        ax.plot(*res["end_pose"][:2], "x", color=line.get_color(), ms=9)
    res = runs[0]["result"]
    ax.plot(*res["start"][:2], "o", color="tab:green", ms=9, label="start")
    ax.plot(*res["goal"], "*", color="tab:red", ms=14, label="goal")
    for k, (mx, my) in enumerate(res.get("movers_at_end", [])):
        ax.plot(mx, my, "s", color="tab:purple", ms=7, label="person (at the end)" if k == 0 else None)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.legend(loc="best", fontsize="small")


def _plot(records: list[dict[str, Any]], out: Path, planner_names: list[str]) -> list[Path]:
    from matplotlib.figure import Figure

    paths = []
    (out / "plots" / "failures").mkdir(parents=True, exist_ok=True)
    first = min((r["config"]["seed"] for r in records), default=0)
    for name in dict.fromkeys(r["config"]["scenario"] for r in records):
        runs = [r for r in records if r["config"]["scenario"] == name and r["config"]["seed"] == first]
        if not runs:
            continue
        fig = Figure(figsize=(9, 5), layout="constrained")
        ax = fig.add_subplot()
        _draw_run(ax, name, runs)
        ax.set_title(f"{Path(name).stem}, seed {first}: true paths")
        path = out / "plots" / f"paths_{Path(name).stem}.png"
        fig.savefig(path, dpi=110)
        paths.append(path)
    for r in records:
        if not r["result"].get("certified", False) or r["result"]["success"]:
            continue
        c = r["config"]
        fig = Figure(figsize=(9, 5), layout="constrained")
        ax = fig.add_subplot()
        _draw_run(ax, c["scenario"], [r])
        ax.set_title(f"{Path(c['scenario']).stem}, seed {c['seed']}, {c['planner']}: "
                     f"{r['result']['cause']}", fontsize="medium")
        path = out / "plots" / "failures" / f"{Path(c['scenario']).stem}_seed{c['seed']}_{c['planner']}.png"
        fig.savefig(path, dpi=90)
        r["picture"] = str(path)
    fig = Figure(figsize=(8, 4), layout="constrained")
    ax = fig.add_subplot()
    rows = _rows(records, ["scenario", "planner"])
    names = list(dict.fromkeys(r["scenario"] for r in rows))
    width = 0.8 / max(1, len(planner_names))
    for k, planner in enumerate(planner_names):
        values = [next((r["success_pct"] for r in rows if r["scenario"] == s and r["planner"] == planner), 0)
                  for s in names]
        x = np.arange(len(names)) + k * width
        bars = ax.bar(x, values, width, label=planner)
        for xi, v in zip(x, values, strict=True):
            if v == 0:  # a visible 0 % instead of no bar at all
                ax.plot(xi, 0.0, "v", color=bars.patches[0].get_facecolor(), ms=6, clip_on=False)
                ax.annotate("0", (xi, 0.0), xytext=(0, 6), textcoords="offset points",
                            ha="center", fontsize="x-small")
    ax.set_xticks(np.arange(len(names)) + 0.4 - width / 2, [Path(s).stem for s in names])
    ax.set_ylim(0, 105)
    ax.set_xlabel("scenario")
    ax.set_ylabel("success over certified episodes [%]")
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
                            max_steps, args.scanners, args.first_seed)
    with reference_clock() as clock:  # times a reference under the sweep's load
        records = run_sweep(planner_task, configs, opts, desc="planners")
    per_scenario = _rows(records, ["scenario", "planner"])
    overall = _rows(records, ["planner"])
    note = (f"success over certified-solvable episodes only ({sum(r['redraws_total'] for r in overall)}"
            " unsolvable draws redrawn; "
            f"{sum(r['uncertified'] for r in overall)} uncertified runs left out)")
    for name in dict.fromkeys(r["scenario"] for r in per_scenario):
        rows = [r for r in per_scenario if r["scenario"] == name]
        print(format_table(rows, [Column("planner", "planner"), *COLUMNS], title=f"\n{name}"))
    print(format_table(overall, [Column("planner", "planner"), *COLUMNS],
                       title=f"\nall scenarios (localizer {args.localizer}, {seeds} seeds from "
                             f"{args.first_seed}, "
                             f"{args.scanners} scanner(s)); {note}"))
    ratios = ", ".join(f"{r['planner']} {r['plan_median_s'] / clock.wall_s:.3f}"
                       for r in overall if r["plan_median_s"] is not None)
    print(f"plan step median / in-run reference: {ratios} ({clock.note()})")
    plots = _plot(records, opts.out, planner_names)
    failed = failures(records)
    pictures = {(Path(r["config"]["scenario"]).stem, r["config"]["seed"], r["config"]["planner"]):
                r.get("picture", "") for r in records}
    for row in failed:
        row["picture"] = pictures.get((row["scenario"], row["seed"], row["planner"]), "")
    if failed:
        print(format_table(failed, FAILURE_COLUMNS, title=f"\nfailed runs ({len(failed)})"))
    write_json_atomic(opts.out / "summary.json",
                      {"per_scenario": per_scenario, "overall": overall, "failures": failed,
                       "note": note, "localizer": args.localizer, "use_map": args.use_map,
                       "scanners": args.scanners, "first_seed": args.first_seed,
                       "plan_budget_ms": LMS_PERIOD_MS,
                       "timing_reference": {"wall_s": clock.wall_s, "cpu_s": clock.cpu_s,
                                            "load_average": clock.load, "cpus": clock.cpus}})
    for path in plots:
        print(f"plot: {path}")
    return 0
