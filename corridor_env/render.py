"""Drawing the simulation with pygame (an optional extra, imported only when rendering).

`Renderer.draw` draws one robot of a simulation core (its world, people, goal, scans and
box); `Renderer.grid` tiles several robots' frames, each in its own world. ``"rgb_array"``
returns the frame as an (H, W, 3) uint8 array; ``"human"`` shows it in a window paced to
the env's ``render_fps``. Both work headless with SDL's dummy video driver
(``SDL_VIDEODRIVER=dummy``).
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

__all__ = ["Renderer"]

_WIDTH = 900  # [px] of a frame; the height follows the world's aspect ratio
_TILE = 300  # [px] width of one sub-env's frame in a grid
_MARGIN = 20  # [px]
_BACKGROUND = (250, 250, 250)
_WALL = (30, 30, 30)
_ROBOT = (40, 110, 200)
_MOVER = (220, 120, 40)
_BEAM = (230, 60, 60)
_GOAL = (40, 170, 70)
_GAP = (200, 200, 200)


class Renderer:
    """Draws robots of a `corridor_env.core.Core` and shows or returns the frame."""

    def __init__(self, mode: str, fps: int) -> None:
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        try:
            import pygame
        except ImportError as exc:  # the render extra is not installed
            raise ImportError("rendering needs pygame: pip install 'corridor-env[render]'") from exc
        self._pg = pygame
        self.mode = mode
        self.fps = fps
        self._window = None
        self._clock = None

    def draw(self, core: Any, k: int, width: int = _WIDTH) -> Any:
        """Robot ``k``'s world, people, goal, scans and box on a surface ``width`` px wide."""
        pg = self._pg
        world = core.worlds[k]
        xmin, ymin, xmax, ymax = world.walls.bounds
        scale = (width - 2 * _MARGIN) / max(xmax - xmin, 1e-6)
        size = (width, int(math.ceil((ymax - ymin) * scale)) + 2 * _MARGIN)

        def px(points: np.ndarray) -> np.ndarray:
            p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
            return np.column_stack([_MARGIN + (p[:, 0] - xmin) * scale,
                                    _MARGIN + (ymax - p[:, 1]) * scale])

        surface = pg.Surface(size)
        surface.fill(_BACKGROUND)
        for ax, ay, bx, by in world.segments:
            a, b = px(np.array([[ax, ay], [bx, by]]))
            pg.draw.line(surface, _WALL, a, b, 2)
        moving = world.moving_segments()
        for m in range(world.n_movers):
            pg.draw.polygon(surface, _MOVER, px(moving[4 * m: 4 * m + 4, :2]))
        gx, gy = px(np.array(world.goal))[0]
        pg.draw.circle(surface, _GOAL, (gx, gy),
                       max(4, int(core.reward_config.goal_tolerance * scale)), 2)
        pose = core.pose(k)
        for j, laser in enumerate(core.lasers):
            hits = core.scan(j, k).points()
            if len(hits):
                for hx, hy in px(pose.compose(laser.mount).transform_points(hits)):
                    pg.draw.circle(surface, _BEAM, (hx, hy), 2 if width >= _WIDTH else 1)
        c = core.robot_config
        box = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * (c.length / 2, c.width / 2)
        pg.draw.polygon(surface, _ROBOT, px(pose.transform_points(box)))
        nose = px(pose.transform_points(np.array([[0.0, 0.0], [c.length / 2, 0.0]])))
        pg.draw.line(surface, _BACKGROUND, nose[0], nose[1], 2)
        return surface

    def grid(self, core: Any, indices: list[int]) -> Any:
        """The frames of robots ``indices`` tiled row by row, ``_TILE`` px each."""
        pg = self._pg
        tiles = [self.draw(core, k, _TILE) for k in indices]
        cols = math.ceil(math.sqrt(len(tiles)))
        rows = math.ceil(len(tiles) / cols)
        h = max(t.get_height() for t in tiles)
        surface = pg.Surface((cols * (_TILE + 2), rows * (h + 2)))
        surface.fill(_GAP)
        for i, tile in enumerate(tiles):
            surface.blit(tile, ((i % cols) * (_TILE + 2), (i // cols) * (h + 2)))
        return surface

    def show(self, surface: Any) -> np.ndarray | None:
        """Return ``surface`` as an (H, W, 3) uint8 frame, or in ``"human"`` mode show it."""
        pg = self._pg
        if self.mode == "human":
            size = surface.get_size()
            if self._window is None:
                pg.display.init()  # display only: no audio or other pygame modules
                self._window = pg.display.set_mode(size)
                pg.display.set_caption("corridor_env")
                self._clock = pg.time.Clock()
            elif self._window.get_size() != size:
                self._window = pg.display.set_mode(size)
            pg.event.pump()
            self._window.blit(surface, (0, 0))
            pg.display.flip()
            self._clock.tick(self.fps)
            return None
        return np.transpose(pg.surfarray.array3d(surface), (1, 0, 2)).copy()

    def close(self) -> None:
        """Close the window, if one is open."""
        if self._window is not None:
            self._pg.display.quit()
            self._window = None
