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
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from itertools import combinations
from typing import Any

import numpy as np
from scipy import stats

__all__ = [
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
