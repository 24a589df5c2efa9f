"""PNG plots of benchmark runs: trajectories over the map, the error along the path, error
against distance, time per update.

Figures are built with `matplotlib.figure.Figure` and saved through its Agg canvas, so no
pyplot state or display is involved (safe in worker processes and on headless machines).
Each function writes one PNG and returns its path. Maps are drawn to scale (equal aspect)
in a figure shaped like the map, framed tightly on the walls and paths; the true path is
drawn on top of the estimates, with the start (green circle), the goal (red star, where
known) and the end of the true path (black square) marked.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from numpy.typing import ArrayLike, NDArray

__all__ = ["plot_error_along_path", "plot_error_vs_distance", "plot_trajectories",
           "plot_update_times", "map_figure", "mark_start_goal"]

DPI = 120
MARGIN_M = 0.5
"""Space [m] left around the walls and paths of a map plot."""
Z_WALLS, Z_ESTIMATES, Z_TRUTH, Z_MARKERS = 1, 2, 3, 4
"""Drawing order: the truth above the estimates, the markers above everything."""


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, bbox_inches="tight", pad_inches=0.08)
    return path


def _bounds(segs: NDArray[np.float64], paths: list[NDArray[np.float64]]
            ) -> tuple[float, float, float, float]:
    """(xmin, xmax, ymin, ymax) [m] of the walls and the finite path points, plus a margin."""
    pts = [segs.reshape(-1, 2)] + [p[:, :2] for p in paths]
    xy = np.concatenate([p for p in pts if p.size])
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    if not xy.size:
        return -1.0, 1.0, -1.0, 1.0
    lo, hi = xy.min(axis=0) - MARGIN_M, xy.max(axis=0) + MARGIN_M
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


THIN = 0.35
"""A map whose height is under this share of its width gets its legend (and colour bar)
below it, where they hide no path."""


def _is_thin(ax: Axes) -> bool:
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    return (y1 - y0) < THIN * (x1 - x0)


def map_figure(walls: ArrayLike, paths: list[NDArray[np.float64]], width_in: float = 9.0,
               colorbar: bool = False) -> tuple[Figure, Axes]:
    """A figure shaped like the map (equal aspect, framed on ``walls`` (M, 4) and
    ``paths``), with the walls drawn and the axes labelled in metres; room is left for a
    legend (and a ``colorbar``) beside a roomy map or below a thin one."""
    segs = np.asarray(walls, dtype=np.float64).reshape(-1, 2, 2)
    x0, x1, y0, y1 = _bounds(segs, paths)
    aspect = (y1 - y0) / max(x1 - x0, 1e-9)
    thin = aspect < THIN
    plot_w = width_in - (1.6 if colorbar and not thin else 0.8)
    extra = 1.0 + (0.8 if thin else 0.0) + (0.9 if colorbar and thin else 0.0)
    height = float(np.clip(plot_w * aspect + extra, 2.8, 10.0))
    fig = Figure(figsize=(width_in, height), layout="constrained")
    ax = fig.add_subplot()
    ax.add_collection(LineCollection(segs, colors="0.3", linewidths=1.5, label="walls",
                                     zorder=Z_WALLS))
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    return fig, ax


def _legend(fig: Figure, ax: Axes) -> None:
    """The legend inside a roomy map, below a long thin one (where it would hide paths)."""
    if _is_thin(ax):
        handles, labels = ax.get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 5),
                   fontsize="small")
    else:
        ax.legend(loc="best", fontsize="small")


def mark_start_goal(ax: Axes, start: ArrayLike, goal: ArrayLike | None = None,
                    end: ArrayLike | None = None) -> None:
    """Mark the ``start`` (x, y, ...) (green circle), the ``goal`` (x, y) (red star) and
    the ``end`` of the true path (black square), above every line."""
    s = np.asarray(start, dtype=np.float64)
    ax.plot(s[0], s[1], "o", color="tab:green", ms=9, mec="black", label="start",
            zorder=Z_MARKERS)
    if goal is not None:
        g = np.asarray(goal, dtype=np.float64)
        ax.plot(g[0], g[1], "*", color="tab:red", ms=16, mec="black", label="goal",
                zorder=Z_MARKERS)
    if end is not None and np.all(np.isfinite(np.asarray(end, dtype=np.float64)[:2])):
        e = np.asarray(end, dtype=np.float64)
        ax.plot(e[0], e[1], "s", color="black", ms=6, label="end (true)", zorder=Z_MARKERS)


def plot_trajectories(
    path: str | Path,
    walls: ArrayLike,
    truth: ArrayLike | None,
    estimates: Mapping[str, ArrayLike],
    title: str = "",
    goal: ArrayLike | None = None,
) -> Path:
    """The walls ``(M, 4)`` [ax, ay, bx, by], the true path (None: none shared, e.g. in the
    closed loop, where each path in ``estimates`` may be a true one), each path ``(N, 3)``
    and the start, end and ``goal`` (x, y) [m] (None: not marked)."""
    paths = {name: np.asarray(p, dtype=np.float64) for name, p in estimates.items()}
    true = None if truth is None else np.asarray(truth, dtype=np.float64)
    shown = list(paths.values()) + ([] if true is None else [true])
    fig, ax = map_figure(walls, shown)
    for name, p in paths.items():
        ax.plot(p[:, 0], p[:, 1], linewidth=1.6, alpha=0.85, label=name, zorder=Z_ESTIMATES)
    if true is not None:
        ax.plot(true[:, 0], true[:, 1], color="black", linewidth=1.2, label="true path",
                zorder=Z_TRUTH)
    first = true if true is not None else next(iter(paths.values()))
    mark_start_goal(ax, first[0], goal, None if true is None else true[-1])
    ax.set_title(title or "trajectories")
    _legend(fig, ax)
    return _save(fig, path)


def plot_error_along_path(
    path: str | Path,
    walls: ArrayLike,
    truth: ArrayLike,
    estimate: ArrayLike,
    title: str = "",
    goal: ArrayLike | None = None,
) -> Path:
    """The estimated path coloured by its position error [m] (colour bar), the true path
    on top, start, end and ``goal`` marked, over the walls ``(M, 4)``."""
    true = np.asarray(truth, dtype=np.float64)
    est = np.asarray(estimate, dtype=np.float64)
    error = np.hypot(*(est[:, :2] - true[:, :2]).T)
    fig, ax = map_figure(walls, [true, est], colorbar=True)
    segments = np.stack([est[:-1, :2], est[1:, :2]], axis=1)
    coloured = LineCollection(segments, array=0.5 * (error[:-1] + error[1:]), cmap="viridis",
                              linewidths=3.0, zorder=Z_ESTIMATES)
    coloured.set_clim(0.0, max(float(np.nanmax(error)), 1e-3))
    ax.add_collection(coloured)
    ax.plot([], [], color="tab:olive", linewidth=3.0, label="estimate (colour: error)")
    ax.plot(true[:, 0], true[:, 1], color="black", linewidth=1.0, label="true path",
            zorder=Z_TRUTH)
    mark_start_goal(ax, true[0], goal, true[-1])
    if _is_thin(ax):
        fig.colorbar(coloured, ax=ax, label="position error [m]", location="bottom",
                     shrink=0.5, aspect=40)
    else:
        fig.colorbar(coloured, ax=ax, label="position error [m]", shrink=0.9)
    ax.set_title(title or "estimate coloured by its error")
    _legend(fig, ax)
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
    ax.set_xlim(left=0.0)
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel("distance travelled [m]")
    ax.set_ylabel("position error [m]")
    ax.set_title(title or "error against distance")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    return _save(fig, path)


def plot_update_times(path: str | Path, update_s: Mapping[str, ArrayLike], title: str = "",
                      median_targets_s: Mapping[str, float] | None = None,
                      p99_target_s: float | None = None) -> Path:
    """Distribution of the update times per name, in ms on a log axis (box plot), with
    each name's median target (red tick) and the common p99 target (dashed line) [s]."""
    names = list(update_s)
    data = [np.asarray(update_s[n], dtype=np.float64) * 1e3 for n in names]
    fig = Figure(figsize=(max(8.0, 1.2 * len(names) + 2.0), 4.5), layout="constrained")
    ax = fig.add_subplot()
    ax.boxplot(data, tick_labels=names, whis=(1, 99), showfliers=False)
    targets = median_targets_s or {}
    marked = [(i + 1, targets[n] * 1e3) for i, n in enumerate(names) if n in targets]
    if marked:
        xs, ys = zip(*marked, strict=True)
        ax.plot(xs, ys, "_", color="tab:red", ms=30, mew=2, label="median target")
    if p99_target_s is not None:
        ax.axhline(p99_target_s * 1e3, color="tab:red", ls="--", lw=1,
                   label=f"p99 target ({p99_target_s * 1e3:.1f} ms)")
    ax.set_yscale("log")
    ax.set_xlabel("localizer")
    ax.set_ylabel("time per update [ms] (box: quartiles, whiskers: p1, p99)")
    ax.set_title(title or "time per update")
    ax.grid(True, axis="y", alpha=0.3)
    if marked or p99_target_s is not None:
        ax.legend(loc="best", fontsize="small")
    return _save(fig, path)
