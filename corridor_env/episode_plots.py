"""Pictures of an `EpisodeResult`: a PNG of the paths and an animated GIF of the run,
to scale (equal aspect), framed on the map, the truth drawn over the estimate.

matplotlib (and Pillow, for the GIF) is imported only when a picture is drawn.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from corridor_env.episode import EpisodeResult, new_path
from corridor_env.geometry import Pose2D

__all__ = ["plot_episode", "animate_episode"]


MARGIN_M = 0.5
"""Space [m] around the walls and paths."""


def _walls(result: EpisodeResult) -> np.ndarray:
    """The episode's map segments (M, 2, 2) [m]: the platform's, else the scenario's."""
    if result.walls is not None:
        return np.asarray(result.walls, dtype=np.float64).reshape(-1, 2, 2)
    from corridor_env import scenarios

    return scenarios.load(result.config.scenario).segments().reshape(-1, 2, 2)


def _episode_axes(result: EpisodeResult) -> tuple[Any, Any]:
    """A figure of the episode to scale: the walls, the estimate coloured by its position
    error (colour bar; plain without ground truth), the true path on top, the start, the
    goal and the true end."""
    from matplotlib.collections import LineCollection
    from matplotlib.figure import Figure

    tr = result.trace
    walls = _walls(result)
    est = tr.estimate[:, :2]
    truth = tr.true_pose[:, :2] if result.has_truth else None
    xy = np.concatenate([walls.reshape(-1, 2), est] + ([] if truth is None else [truth]))
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    (x0, y0), (x1, y1) = xy.min(axis=0) - MARGIN_M, xy.max(axis=0) + MARGIN_M
    thin = (y1 - y0) < 0.35 * (x1 - x0)
    height = float(np.clip(8.4 * (y1 - y0) / (x1 - x0) + (2.6 if thin else 1.2), 3.0, 10.0))
    fig = Figure(figsize=(10, height), layout="constrained")
    ax = fig.add_subplot()
    ax.add_collection(LineCollection(walls, colors="0.3", linewidths=1.5, label="walls", zorder=1))
    if truth is not None:
        error = np.hypot(*(est - truth).T)
        line = LineCollection(np.stack([est[:-1], est[1:]], axis=1), cmap="viridis",
                              array=0.5 * (error[:-1] + error[1:]), linewidths=3.0, zorder=2)
        line.set_clim(0.0, max(float(np.max(error)), 1e-3))
        ax.add_collection(line)
        ax.plot([], [], color="tab:olive", lw=3, label="estimate (colour: error)")
        ax.plot(truth[:, 0], truth[:, 1], color="black", lw=1.2, label="true path", zorder=3)
        ax.plot(*truth[-1], "s", color="black", ms=6, label="end (true)", zorder=4)
        fig.colorbar(line, ax=ax, label="position error [m]",
                     **({"location": "bottom", "shrink": 0.5, "aspect": 40} if thin
                        else {"shrink": 0.9}))
    else:
        ax.plot(est[:, 0], est[:, 1], color="tab:orange", lw=1.6, label="estimate", zorder=2)
    ax.plot(*result.start[:2], "o", color="tab:green", ms=9, mec="black", label="start",
            zorder=4)
    if result.goal is not None:
        ax.plot(*result.goal, "*", color="tab:red", ms=16, mec="black", label="goal", zorder=4)
    cfg = result.config
    ax.set_title(f"{cfg.scenario} / {cfg.localizer} / {cfg.planner} / seed {cfg.seed}: "
                 f"{result.outcome} (success {result.success})")
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if thin:
        handles, labels = ax.get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 6),
                   fontsize="small")
    else:
        ax.legend(loc="best", fontsize="small")
    return fig, ax


def plot_episode(result: EpisodeResult, path: str | os.PathLike[str],
                 overwrite: bool = False) -> Path:
    """Save a PNG of the episode: the walls, the true and estimated paths, start and goal;
    an existing file is refused unless ``overwrite``."""
    p = new_path(path, overwrite)
    fig, _ = _episode_axes(result)
    fig.savefig(p, dpi=120, bbox_inches="tight", pad_inches=0.08)
    return p


def animate_episode(result: EpisodeResult, path: str | os.PathLike[str], every: int = 5,
                    fps: int = 10, overwrite: bool = False) -> Path:
    """Save an animated GIF (matplotlib + Pillow): the robot's true pose, its estimate and
    the laser returns (drawn from the true pose, or the estimate without ground truth),
    one frame per ``every`` steps; an existing file is refused unless ``overwrite``."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    p = new_path(path, overwrite)
    if every < 1:
        raise ValueError(f"animate_episode every must be >= 1, got {every}")
    fig, ax = _episode_axes(result)
    tr = result.trace
    true_dot, = ax.plot([], [], "o", color="black", ms=8, zorder=5)
    est_dot, = ax.plot([], [], "x", color="tab:orange", ms=8, mew=2, zorder=5)
    returns, = ax.plot([], [], ".", color="tab:red", ms=2, zorder=5)
    seen_from = tr.true_pose if result.has_truth else tr.estimate
    mount = Pose2D(*result.laser_mount)
    frames = list(range(0, len(tr.time), every))

    def draw(k: int) -> tuple[Any, ...]:
        pose = Pose2D.from_array(seen_from[k])
        pts = pose.compose(mount).transform_points(tr.scan(k).points())
        true_dot.set_data([tr.true_pose[k, 0]], [tr.true_pose[k, 1]])
        est_dot.set_data([tr.estimate[k, 0]], [tr.estimate[k, 1]])
        returns.set_data(pts[:, 0], pts[:, 1])
        return true_dot, est_dot, returns

    FuncAnimation(fig, draw, frames=frames, blit=False).save(p, writer=PillowWriter(fps=fps))
    return p
