"""Pictures of an `EpisodeResult`: a PNG of the paths and an animated GIF of the run.

matplotlib (and Pillow, for the GIF) is imported only when a picture is drawn.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from corridor_env.episode import EpisodeResult, new_path
from corridor_env.geometry import Pose2D

__all__ = ["plot_episode", "animate_episode"]


def _episode_axes(result: EpisodeResult) -> tuple[Any, Any]:
    """A figure with the scenario's walls, the true and estimated paths, start and goal."""
    from matplotlib.figure import Figure

    from corridor_env import scenarios

    scenario = scenarios.load(result.config.scenario)
    fig = Figure(figsize=(10, 6), layout="constrained")
    ax = fig.add_subplot()
    for line in scenario.walls.geoms:
        xs, ys = line.xy
        ax.plot(xs, ys, color="black", lw=1.5)
    tr = result.trace
    ax.plot(tr.true_pose[:, 0], tr.true_pose[:, 1], color="tab:blue", label="true path")
    ax.plot(tr.estimate[:, 0], tr.estimate[:, 1], color="tab:orange", ls="--", label="estimate")
    ax.plot(*result.start[:2], "o", color="tab:green", label="start")
    ax.plot(*result.goal, "*", color="tab:red", ms=14, label="goal")
    cfg = result.config
    ax.set_title(f"{cfg.scenario} / {cfg.localizer} / {cfg.planner} / seed {cfg.seed}: "
                 f"{result.outcome} (success {result.success})")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="best")
    return fig, ax


def plot_episode(result: EpisodeResult, path: str | os.PathLike[str],
                 overwrite: bool = False) -> Path:
    """Save a PNG of the episode: the walls, the true and estimated paths, start and goal;
    an existing file is refused unless ``overwrite``."""
    p = new_path(path, overwrite)
    fig, _ = _episode_axes(result)
    fig.savefig(p, dpi=120)
    return p


def animate_episode(result: EpisodeResult, path: str | os.PathLike[str], every: int = 5,
                    fps: int = 10, overwrite: bool = False) -> Path:
    """Save an animated GIF (matplotlib + Pillow): the robot's true pose, its estimate and
    the laser returns (drawn from the true pose), one frame per ``every`` steps; an
    existing file is refused unless ``overwrite``."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    p = new_path(path, overwrite)
    if every < 1:
        raise ValueError(f"animate_episode every must be >= 1, got {every}")
    fig, ax = _episode_axes(result)
    tr = result.trace
    true_dot, = ax.plot([], [], "o", color="tab:blue", ms=8)
    est_dot, = ax.plot([], [], "x", color="tab:orange", ms=8)
    returns, = ax.plot([], [], ".", color="tab:red", ms=2)
    mount = Pose2D(*result.laser_mount)
    frames = list(range(0, len(tr.time), every))

    def draw(k: int) -> tuple[Any, ...]:
        pose = Pose2D.from_array(tr.true_pose[k])
        pts = pose.compose(mount).transform_points(tr.scan(k).points())
        true_dot.set_data([pose.x], [pose.y])
        est_dot.set_data([tr.estimate[k, 0]], [tr.estimate[k, 1]])
        returns.set_data(pts[:, 0], pts[:, 1])
        return true_dot, est_dot, returns

    FuncAnimation(fig, draw, frames=frames, blit=False).save(p, writer=PillowWriter(fps=fps))
    return p
