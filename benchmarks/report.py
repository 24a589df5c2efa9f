"""Reports of a sweep: terminal tables, summary JSON and paired comparisons.

Records (see `benchmarks.records`) are grouped by configuration entries (scenario, mode,
localizer...) and each metric is summarized over the seeds as mean and standard
deviation. Paired comparisons put two methods side by side on the same pairing keys
(scenario, mode, seed): the median of the differences, how often each one was better,
and the two-sided Wilcoxon signed-rank p-value (``scipy.stats.wilcoxon``; exact for
small samples; ``nan`` when every difference is zero or there are none).
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from itertools import combinations
from typing import Any

import numpy as np
from scipy import stats

__all__ = [
    "ReferenceClock",
    "reference_clock",
    "reference_work",
    "Column",
    "format_table",
    "paired_comparisons",
    "record_value",
    "summarize",
]


def record_value(record: Mapping[str, Any], name: str) -> Any:
    """``name`` from a record's result, else its timing, else its config (``None`` if absent)."""
    for part in ("result", "timing", "config"):
        section = record.get(part) or {}
        if name in section:
            return section[name]
    return None


@dataclass(frozen=True)
class Column:
    """A table column: ``header``, the row ``key`` and how to print a value."""

    header: str
    key: str
    fmt: Callable[[Any], str] = str


def format_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[Column], title: str = "") -> str:
    """A plain-text table with aligned columns (text left, numbers right)."""
    cells = [[c.header for c in columns]]
    for row in rows:
        cells.append([("-" if row.get(c.key) is None else c.fmt(row[c.key])) for c in columns])
    widths = [max(len(r[i]) for r in cells) for i in range(len(columns))]
    numeric = [all(_looks_numeric(r[i]) for r in cells[1:]) for i in range(len(columns))]

    def line(r: list[str]) -> str:
        return "  ".join(v.rjust(w) if num else v.ljust(w) for v, w, num in zip(r, widths, numeric, strict=True)).rstrip()

    rule = "  ".join("-" * w for w in widths)
    body = [line(cells[0]), rule, *(line(r) for r in cells[1:])]
    return "\n".join(([title] if title else []) + body)


def _looks_numeric(text: str) -> bool:
    head = text.split(" ")[0].rstrip("%")
    try:
        float(head)
    except ValueError:
        return head == "-"
    return True


def _finite(values: Iterable[Any]) -> np.ndarray:
    arr = np.array([v for v in values if v is not None], dtype=np.float64)
    return arr[np.isfinite(arr)]


def summarize(
    records: Iterable[Mapping[str, Any]], group_by: Sequence[str], metrics: Sequence[str]
) -> list[dict[str, Any]]:
    """One row per group: its keys, ``n`` runs, and ``<metric>`` mean and ``<metric>_std``.

    Groups keep the order in which they first appear; non-finite values are left out of
    the mean (``<metric>_n`` counts the finite ones).
    """
    groups: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    for r in records:
        groups.setdefault(tuple(record_value(r, k) for k in group_by), []).append(r)
    rows = []
    for key, members in groups.items():
        row: dict[str, Any] = dict(zip(group_by, key, strict=True))
        row["n"] = len(members)
        for m in metrics:
            vals = _finite(record_value(r, m) for r in members)
            row[m] = float(np.mean(vals)) if vals.size else None
            row[f"{m}_std"] = float(np.std(vals)) if vals.size else None
            row[f"{m}_n"] = int(vals.size)
        rows.append(row)
    return rows


def paired_comparisons(
    records: Iterable[Mapping[str, Any]],
    metric: str,
    by: str = "localizer",
    pair_on: Sequence[str] = ("scenario", "mode", "seed"),
) -> list[dict[str, Any]]:
    """Compare every two values of ``by`` on the runs they share (same ``pair_on`` keys).

    Row: ``a``, ``b``, ``n`` pairs, ``median_diff`` (a - b, lower ``metric`` is better
    for ``a`` when negative), ``a_better``, ``b_better``, ``p_value`` (Wilcoxon).
    """
    table: dict[Any, dict[tuple[Any, ...], float]] = {}
    for r in records:
        value = record_value(r, metric)
        if value is None or not math.isfinite(float(value)):
            continue
        pair_key = tuple(record_value(r, k) for k in pair_on)
        table.setdefault(record_value(r, by), {})[pair_key] = float(value)
    rows = []
    for a, b in combinations(table, 2):
        shared = sorted(set(table[a]) & set(table[b]), key=repr)
        diff = np.array([table[a][k] - table[b][k] for k in shared])
        rows.append({
            "a": a,
            "b": b,
            "metric": metric,
            "n": int(diff.size),
            "median_diff": float(np.median(diff)) if diff.size else None,
            "a_better": int(np.sum(diff < 0)),
            "b_better": int(np.sum(diff > 0)),
            "p_value": _wilcoxon_p(diff),
        })
    return rows


def _wilcoxon_p(diff: np.ndarray) -> float | None:
    if diff.size == 0 or not np.any(diff != 0.0):
        return None
    return float(stats.wilcoxon(diff, zero_method="wilcox", alternative="two-sided").pvalue)


# -- the in-run timing reference ------------------------------------------------------------


def reference_work(beams: int = 181) -> float:
    """A fixed numpy job about the size of one localizer update: a ``beams``-beam scan to
    points and a total-least-squares line fit of every 10-beam window. Returns a checksum
    (so nothing is optimized away)."""
    angles = np.linspace(-math.pi / 2, math.pi / 2, beams)
    ranges = 2.0 + 0.5 * np.cos(3.0 * angles)
    pts = np.column_stack([ranges * np.cos(angles), ranges * np.sin(angles)])
    total = 0.0
    for start in range(0, beams - 10, 10):
        window = pts[start:start + 10]
        centred = window - window.mean(axis=0)
        total += float(np.linalg.svd(centred, compute_uv=False)[-1])
    return total


@dataclass
class ReferenceClock:
    """`reference_work` timed run by run, in bursts, in a thread while a sweep runs, so it
    meets the same load as the sweep's workers (which also run short jobs back to back).
    ``wall_s`` / ``wall_p99_s``: the median and p99 of its wall times [s]; ``cpu_s`` /
    ``cpu_p99_s``: of its thread's CPU times; the load factor of a statistic is its wall
    over its CPU value (1 on an idle machine; the p99's grows first, when jobs get
    preempted); ``load``: the 1-minute load average at the end, ``cpus``: the CPUs."""

    wall_s: float = math.nan
    wall_p99_s: float = math.nan
    cpu_s: float = math.nan
    cpu_p99_s: float = math.nan
    samples: int = 0
    load: float = math.nan
    cpus: int = os.cpu_count() or 1

    @property
    def contention(self) -> float:
        """How much longer the median job takes than its CPU time (>= 1)."""
        return max(self.wall_s / self.cpu_s, 1.0) if self.samples else math.nan

    @property
    def contention_p99(self) -> float:
        """The same for the p99 (>= 1)."""
        return max(self.wall_p99_s / self.cpu_p99_s, 1.0) if self.samples else math.nan

    def note(self) -> str:
        """One line: the reference, its load factors and the load."""
        return (f"in-run reference (numpy, one update's size): median {self.wall_s * 1e3:.3f} ms "
                f"wall / {self.cpu_s * 1e3:.3f} ms CPU (x{self.contention:.2f}), p99 "
                f"{self.wall_p99_s * 1e3:.3f} / {self.cpu_p99_s * 1e3:.3f} ms "
                f"(x{self.contention_p99:.2f}), {self.samples} runs; load average "
                f"{self.load:.1f} on {self.cpus} CPUs")


REFERENCE_BATCH = 50
"""`reference_work` runs per burst, back to back like a worker's updates."""


@contextmanager
def reference_clock(period_s: float = 0.5, min_bursts: int = 3) -> Iterator[ReferenceClock]:
    """Time bursts of `REFERENCE_BATCH` `reference_work` runs every ``period_s`` [s] in a
    background thread for the duration of the ``with`` block (at least ``min_bursts``;
    some 5 % of one CPU), then fill the clock from the single runs' times."""
    clock = ReferenceClock()
    walls: list[float] = []
    cpus: list[float] = []
    stop = threading.Event()

    def sample() -> None:
        bursts = 0
        while not stop.is_set() or bursts < min_bursts:
            for _ in range(REFERENCE_BATCH):
                w0, c0 = time.perf_counter(), time.thread_time()
                reference_work()
                cpus.append(time.thread_time() - c0)
                walls.append(time.perf_counter() - w0)
            bursts += 1
            stop.wait(period_s)

    thread = threading.Thread(target=sample, name="reference-clock", daemon=True)
    thread.start()
    try:
        yield clock
    finally:
        stop.set()
        thread.join()
        clock.wall_s, clock.wall_p99_s = (float(v) for v in np.percentile(walls, [50, 99]))
        clock.cpu_s, clock.cpu_p99_s = (float(v) for v in np.percentile(cpus, [50, 99]))
        clock.samples = len(walls)
        clock.load = os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan
