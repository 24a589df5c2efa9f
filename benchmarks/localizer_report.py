"""The report of a localizer suite: tables per scenario and overall, update times beside
the targets of design section 8, paired comparisons, ``summary.json`` and PNG plots."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks import plots
from benchmarks.localizer_specs import LASER_ONLY, base_name
from benchmarks.metrics import distance_travelled, timing_stats
from benchmarks.records import jsonable, write_json_atomic
from benchmarks.report import (
    Column,
    ReferenceClock,
    format_table,
    paired_comparisons,
    summarize,
)
from benchmarks.trajectories import Trajectory
from corridor_env import scenarios

__all__ = ["METRICS", "UPDATE_TARGETS_S", "P99_TARGET_S", "write_report"]

METRICS = ("drift_percent", "ate_rmse_m", "ate_max_m", "rpe_m_per_m", "ok_false_share",
           "update_median_s", "update_p99_s", "success")
"""Summarized per group; ``success`` (goal reached without collision) exists in the closed
loop only."""

UPDATE_TARGETS_S = {"split_merge": 0.5e-3, "wall_distance": 0.5e-3, "ransac_ga": 2e-3,
                    "icp": 0.3e-3}
"""Median update time targets on a 181-beam scan (design section 8) [s]."""
P99_TARGET_S = 13.3e-3
"""Every localizer's p99 update time target: the LMS 200's 75 Hz [s]."""

COMPARED = ("ate_rmse_m", "drift_percent")
"""Metrics compared pairwise in ``summary.json``; the first is also printed."""


def _mean_std(key: str, scale: float = 1.0, digits: int = 3):
    def cell(row: Mapping[str, Any]) -> str | None:
        if row.get(key) is None:
            return None
        std = row.get(f"{key}_std") or 0.0
        return f"{row[key] * scale:.{digits}f} ± {std * scale:.{digits}f}"
    return cell


def _number(scale: float = 1.0, digits: int = 3):
    return lambda v: f"{v * scale:.{digits}f}"


def _run_rows(summary_rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    for row in summary_rows:
        for key, fn in (("drift", _mean_std("drift_percent", 1.0, 2)),
                        ("ate", _mean_std("ate_rmse_m"))):
            row[key] = fn(row)
    return summary_rows


RUN_COLUMNS = [
    Column("mode", "mode"),
    Column("localizer", "localizer"),
    Column("n", "n"),
    Column("drift [%]", "drift"),
    Column("ATE RMSE [m]", "ate"),
    Column("ATE max [m]", "ate_max_m", _number()),
    Column("RPE [m/m]", "rpe_m_per_m", _number(1.0, 4)),
    Column("ok=False [%]", "ok_false_share", _number(100.0, 1)),
    Column("median [ms]", "update_median_s", _number(1e3, 3)),
    Column("p99 [ms]", "update_p99_s", _number(1e3, 3)),
    Column("success [%]", "success", _number(100.0, 0)),
]

TIMING_COLUMNS = [
    Column("localizer", "localizer"),
    Column("updates", "updates"),
    Column("median [ms]", "update_median_s", _number(1e3, 3)),
    Column("p99 [ms]", "update_p99_s", _number(1e3, 3)),
    Column("median / ref", "ratio", _number(1.0, 2)),
    Column("load-free median [ms]", "free_median_s", _number(1e3, 3)),
    Column("target [ms]", "target_s", _number(1e3, 1)),
    Column("load-free p99 [ms]", "free_p99_s", _number(1e3, 3)),
    Column("p99 target [ms]", "p99_target_s", _number(1e3, 1)),
    Column("meets", "meets"),
]

COMPARISON_COLUMNS = [
    Column("mode", "mode"),
    Column("metric", "metric"),
    Column("a", "a"),
    Column("b", "b"),
    Column("pairs", "n"),
    Column("median a-b", "median_diff", _number(1.0, 4)),
    Column("a better", "a_better"),
    Column("b better", "b_better"),
    Column("Wilcoxon p", "p_value", "{:.3g}".format),
]


def _ordered(rows: list[dict[str, Any]], order: Sequence[str]) -> list[dict[str, Any]]:
    rank = {name: i for i, name in enumerate(order)}
    return sorted(rows, key=lambda r: (r.get("mode", ""), rank.get(r.get("localizer"), len(rank))))


def update_target(entry: str) -> float | None:
    """The median update target of a row [s]: its method's (`UPDATE_TARGETS_S`), none for a
    thesis profile (the thesis's own settings, e.g. Matlab's GA, are timed, not held to it)."""
    if entry.endswith(LASER_ONLY):
        return None
    return UPDATE_TARGETS_S.get(base_name(entry))


def timing_rows(runs: Sequence[Mapping[str, Any]], order: Sequence[str],
                clock: ReferenceClock | None = None) -> list[dict[str, Any]]:
    """Update times pooled over every run of each localizer, beside the targets.

    With a `ReferenceClock` timed during the sweep, each median is also given as a ratio
    to the reference's (both wall times under the same load), and the verdict compares
    the load-free times (the median and p99 over the reference's load factors for them)
    with the targets, so it does not flip with the machine's load; without one, the raw
    times."""
    factor = 1.0 if clock is None else clock.contention
    factor_p99 = 1.0 if clock is None else clock.contention_p99
    rows = []
    for name in order:
        times = [np.asarray(r["timing"]["update_s"]) for r in runs
                 if r["config"]["localizer"] == name]
        if not times:
            continue
        stats = timing_stats(np.concatenate(times))
        target = update_target(name)
        free_median = stats["update_median_s"] / factor
        free_p99 = stats["update_p99_s"] / factor_p99
        meets = free_p99 <= P99_TARGET_S and (target is None or free_median <= target)
        rows.append({"localizer": name, "updates": int(sum(t.size for t in times)), **stats,
                     "ratio": None if clock is None else stats["update_median_s"] / clock.wall_s,
                     "free_median_s": None if clock is None else free_median,
                     "free_p99_s": None if clock is None else free_p99,
                     "target_s": target, "p99_target_s": P99_TARGET_S,
                     "meets": "yes" if meets else "NO"})
    return rows


def outcome_counts(runs: Sequence[Mapping[str, Any]]) -> dict[str, int]:
    """How the closed-loop episodes ended: outcome -> count."""
    counts: dict[str, int] = {}
    for r in runs:
        if r["config"]["mode"] == "closed_loop":
            counts[r["result"]["outcome"]] = counts.get(r["result"]["outcome"], 0) + 1
    return dict(sorted(counts.items()))


def _load_note() -> str:
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (f"(wall-clock times measured inside the sweep workers, load average {load:.1f} on "
            f"{os.cpu_count()} CPUs: noisy on a busy machine; `python -m benchmarks speed` "
            f"measures them in isolation)")


def _clock_note(clock: ReferenceClock) -> str:
    return (f"({clock.note()}; load-free = wall time / the reference's load factor; "
            f"records reused from an "
            f"earlier run keep that run's times; `python -m benchmarks speed` measures in "
            f"isolation)")


def comparison_rows(runs: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Paired comparisons per mode and compared metric, on the same scenario and seed."""
    rows = []
    for mode in dict.fromkeys(r["config"]["mode"] for r in runs):
        of_mode = [r for r in runs if r["config"]["mode"] == mode]
        for metric in COMPARED:
            rows += [{"mode": mode, **row} for row in paired_comparisons(of_mode, metric)]
    return rows


def _plots(runs: Sequence[Mapping[str, Any]], out: Path) -> list[Path]:
    made: list[Path] = []
    first = {}
    for r in runs:
        c = r["config"]
        first.setdefault((c["mode"], c["scenario"]), c["seed"])
    for (mode, scenario), seed in first.items():
        chosen = [r for r in runs if r["config"]["mode"] == mode
                  and r["config"]["scenario"] == scenario and r["config"]["seed"] == seed]
        if mode == "replay":
            traj = Trajectory.load(out / chosen[0]["config"]["trajectory"])
            walls, truth = traj.walls, traj.truth
            truths = {r["config"]["localizer"]: truth for r in chosen}
        else:
            walls, truth = scenarios.load(scenario).segments(), None
            truths = {r["config"]["localizer"]: np.asarray(r["result"]["truth"]) for r in chosen}
        estimates = {r["config"]["localizer"]: np.asarray(r["result"]["estimate"]) for r in chosen}
        stem = f"{Path(scenario).stem}-{mode}-seed{seed}"
        title = f"{scenario}, {mode.replace('_', ' ')}, seed {seed}"
        if truth is not None:
            shown, path_title = estimates, title
        else:  # closed loop: where each localizer actually drove the robot
            shown = {f"{n} (true path)": t for n, t in truths.items()}
            path_title = f"{title}: true paths driven by each localizer"
        made.append(plots.plot_trajectories(out / "plots" / f"{stem}-trajectories.png", walls,
                                            truth, shown, title=path_title,
                                            goal=chosen[0]["result"].get("goal")))
        dist = {n: distance_travelled(t) for n, t in truths.items()}
        err = {n: np.hypot(*(estimates[n][:, :2] - truths[n][:, :2]).T) for n in estimates}
        made.append(plots.plot_error_vs_distance(out / "plots" / f"{stem}-error.png", dist, err,
                                                 title=title))
    times = {}
    for r in runs:
        times.setdefault(r["config"]["localizer"], []).append(np.asarray(r["timing"]["update_s"]))
    made.append(plots.plot_update_times(out / "plots" / "update-times.png",
                                        {n: np.concatenate(t) for n, t in times.items()},
                                        title="time per update, all runs",
                                        median_targets_s={n: update_target(n) for n in times
                                                          if update_target(n) is not None},
                                        p99_target_s=P99_TARGET_S))
    return made


def write_report(runs: Sequence[Mapping[str, Any]], out: str | Path,
                 order: Sequence[str], clock: ReferenceClock | None = None) -> str:
    """Write ``summary.json`` and the plots under ``out``; return the tables as text.
    ``clock``: the `benchmarks.report.reference_clock` timed during the sweep (the timing
    verdicts then come as ratios to it, free of the machine's load)."""
    out = Path(out)
    runs = list(runs)
    parts = []
    per_scenario = {}
    for scenario in dict.fromkeys(r["config"]["scenario"] for r in runs):
        rows = summarize([r for r in runs if r["config"]["scenario"] == scenario],
                         ["mode", "localizer"], METRICS)
        per_scenario[scenario] = _ordered(_run_rows(rows), order)
        parts.append(format_table(per_scenario[scenario], RUN_COLUMNS,
                                  title=f"scenario {scenario} (mean ± std over seeds)"))
    overall = _ordered(_run_rows(summarize(runs, ["mode", "localizer"], METRICS)), order)
    parts.append(format_table(overall, RUN_COLUMNS, title="all scenarios"))
    outcomes = outcome_counts(runs)
    if outcomes:
        parts.append("closed-loop outcomes: " + ", ".join(f"{k} {v}" for k, v in outcomes.items())
                     + " (success: goal reached without collision; an episode stopped by "
                       "--max-steps counts as 'time limit')")
    timing = timing_rows(runs, order, clock)
    parts.append(format_table(timing, TIMING_COLUMNS,
                              title="update time, all updates pooled, beside design section 8")
                 + "\n" + (_load_note() if clock is None else _clock_note(clock)))
    comparisons = comparison_rows(runs)
    printed = [row for row in comparisons if row["metric"] == COMPARED[0]]
    parts.append(format_table(printed, COMPARISON_COLUMNS,
                              title=f"paired comparisons of {COMPARED[0]} on the same scenario and "
                                    f"seed (all in summary.json)"))
    made = _plots(runs, out)
    summary = {
        "per_scenario": per_scenario,
        "overall": overall,
        "timing": timing,
        "timing_reference": None if clock is None else {
            "wall_s": clock.wall_s, "wall_p99_s": clock.wall_p99_s, "cpu_s": clock.cpu_s,
            "cpu_p99_s": clock.cpu_p99_s, "factor": clock.contention,
            "factor_p99": clock.contention_p99, "runs": clock.samples,
            "load_average": clock.load, "cpus": clock.cpus},
        "closed_loop_outcomes": outcomes,
        "comparisons": comparisons,
        "records": [r["key"] for r in runs],
        "plots": [str(p.relative_to(out)) for p in made],
    }
    path = write_json_atomic(out / "summary.json", jsonable(summary))
    parts.append(f"records: {out / 'records'} ({len(runs)} runs); summary: {path}; "
                 f"plots: {out / 'plots'} ({len(made)} PNG)")
    return "\n\n".join(parts)
