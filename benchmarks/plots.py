"""PNG plots of benchmark runs: trajectories over the map, error against distance, time
per update.

Figures are built with `matplotlib.figure.Figure` and saved through its Agg canvas, so no
pyplot state or display is involved (safe in worker processes and on headless machines).
Each function writes one PNG and returns its path.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

__all__ = ["plot_error_vs_distance", "plot_trajectories", "plot_update_times"]

DPI = 120


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path


def plot_trajectories(
    path: str | Path,
    walls: ArrayLike,
    truth: ArrayLike | None,
    estimates: Mapping[str, ArrayLike],
    title: str = "",
) -> Path:
    """The walls ``(M, 4)`` [ax, ay, bx, by], the true path (None: none shared, e.g. in the
    closed loop, where each path in ``estimates`` may be a true one) and each path ``(N, 3)``."""
    segs = np.asarray(walls, dtype=np.float64).reshape(-1, 2, 2)
    paths = {name: np.asarray(p, dtype=np.float64) for name, p in estimates.items()}
    fig = Figure(figsize=(9, 5), layout="constrained")
    ax = fig.add_subplot()
    ax.add_collection(LineCollection(segs, colors="0.25", linewidths=1.5, label="walls"))
    if truth is not None:
        true = np.asarray(truth, dtype=np.float64)
        ax.plot(true[:, 0], true[:, 1], color="black", linewidth=2.2, label="true")
    start = true[0] if truth is not None else next(iter(paths.values()))[0]
    for name, p in paths.items():
        ax.plot(p[:, 0], p[:, 1], linewidth=1.2, label=name)
    ax.plot(start[0], start[1], "o", color="black", label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or "trajectories")
    ax.legend(loc="best", fontsize="small")
    return _save(fig, path)


def plot_error_vs_distance(
    path: str | Path,
    distance: Mapping[str, ArrayLike],
    error: Mapping[str, ArrayLike],
    title: str = "",
) -> Path:
    """Position error [m] against distance travelled [m], one line per name."""
    fig = Figure(figsize=(8, 4.5), layout="constrained")
    ax = fig.add_subplot()
    for name, err in error.items():
        ax.plot(np.asarray(distance[name]), np.asarray(err), linewidth=1.2, label=name)
    ax.set_xlabel("distance travelled [m]")
    ax.set_ylabel("position error [m]")
    ax.set_title(title or "error against distance")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return _save(fig, path)


def plot_update_times(path: str | Path, update_s: Mapping[str, ArrayLike], title: str = "") -> Path:
    """Distribution of the update times per name, in ms on a log axis (box plot)."""
    names = list(update_s)
    data = [np.asarray(update_s[n], dtype=np.float64) * 1e3 for n in names]
    fig = Figure(figsize=(8, 4.5), layout="constrained")
    ax = fig.add_subplot()
    ax.boxplot(data, tick_labels=names, whis=(1, 99), showfliers=False)
    ax.set_yscale("log")
    ax.set_ylabel("time per update [ms] (whiskers: p1, p99)")
    ax.set_title(title or "time per update")
    ax.grid(True, axis="y", alpha=0.3)
    return _save(fig, path)
