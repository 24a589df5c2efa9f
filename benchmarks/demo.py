"""The main job in a minute: every localizer compared on recorded corridor runs, then one
closed-loop episode (localize -> plan -> control -> step) driven by the thesis's split &
merge localizer.

Part 1 is the quick localizer comparison (``localizers --quick --replay``, the same
runs): each
scenario and seed is driven once and recorded, and every localizer replays the same
scans; the tables show drift in % of the distance, ATE, RPE, the share of ``ok=False``
updates and the update times beside the targets, plus paired comparisons. Part 2 runs
one episode in the closed loop and prints its outcome. Everything lands under ``--out``
(``make demo``: ``results/demo``): records, ``summary.json``, and PNG plots of the
trajectories over the map, the error against distance and the time per update. A rerun
reuses the finished runs.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks import plots
from benchmarks.localizer_report import write_report
from benchmarks.localizer_suite import (
    closed_loop_config,
    closed_loop_task,
    default_suite,
    run_suite,
)
from benchmarks.metrics import distance_travelled
from benchmarks.options import add_common_arguments, common_options
from benchmarks.report import Column, format_table, reference_clock
from benchmarks.sweep import run_check, run_sweep
from corridor_env import scenarios
from corridor_env.cli import localizer_name, planner_name, scenario_spec

__all__ = ["add_arguments", "run"]

EPISODE_MAX_STEPS = 1000

EPISODE_COLUMNS = [
    Column("scenario", "scenario"),
    Column("localizer", "localizer"),
    Column("planner", "planner"),
    Column("outcome", "outcome"),
    Column("steps", "steps"),
    Column("distance [m]", "distance_m", "{:.2f}".format),
    Column("ATE RMSE [m]", "ate_rmse_m", "{:.3f}".format),
    Column("drift [%]", "drift_percent", "{:.2f}".format),
    Column("ok=False [%]", "ok_false_share", lambda v: f"{100 * v:.1f}"),
    Column("median [ms]", "update_median_s", lambda v: f"{1e3 * v:.3f}"),
]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser, "demo")
    parser.add_argument("--scenario", default="l_turn", metavar="NAME", type=scenario_spec,
                        help="scenario of the closed-loop episode (default: %(default)s)")
    parser.add_argument("--localizer", default="split_merge", metavar="NAME", type=localizer_name,
                        help="localizer driving the episode (default: %(default)s)")
    parser.add_argument("--planner", default="wavefront", metavar="NAME", type=planner_name,
                        help="planner of the episode (default: %(default)s; the thesis's "
                             "potential_field gets stuck at corners)")


def _episode_report(record: dict[str, Any], out: Path) -> str:
    c, r = record["config"], record["result"]
    row = {**c, **r, **record["timing"]}
    truth, est = np.asarray(r["truth"]), np.asarray(r["estimate"])
    walls = scenarios.load(c["scenario"]).segments()
    stem = out / "plots" / f"episode-{Path(c['scenario']).stem}-{c['localizer']}"
    title = f"closed loop: {c['scenario']}, {c['localizer']} + {c['planner']}, seed {c['seed']}"
    made = [
        plots.plot_error_along_path(f"{stem}-trajectory.png", walls, truth, est, title=title,
                                    goal=r.get("goal")),
        plots.plot_error_vs_distance(f"{stem}-error.png", {c["localizer"]: distance_travelled(truth)},
                                     {c["localizer"]: np.hypot(*(est[:, :2] - truth[:, :2]).T)},
                                     title=title),
    ]
    return "\n".join([format_table([row], EPISODE_COLUMNS, title="one closed-loop episode"),
                      f"plots: {', '.join(str(p) for p in made)}"])


def run(args: argparse.Namespace) -> int:
    opts = common_options(args)
    if opts.check:
        return run_check(opts)
    suite = default_suite(quick=True, modes=("replay",))
    print(f"1. localizers {', '.join(suite.localizers)} replayed on {', '.join(suite.scenarios)} "
          f"x {suite.seeds} seeds\n")
    with reference_clock() as clock:
        runs = run_suite(suite, opts)
    print(write_report(runs, opts.out, suite.localizers, clock))
    print(f"\n2. one closed-loop episode: {args.localizer} + {args.planner} on {args.scenario}\n")
    config = closed_loop_config(args.scenario, 0, args.localizer, args.planner, EPISODE_MAX_STEPS)
    (episode,) = run_sweep(closed_loop_task, [config], opts, desc="episode")
    print(_episode_report(episode, opts.out))
    return 0
