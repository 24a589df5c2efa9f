"""Drawing the env with pygame (an optional extra, imported only when rendering).

``"rgb_array"`` returns the frame as an (H, W, 3) uint8 array; ``"human"`` shows it in a
window paced to the env's ``render_fps``. Both work headless when SDL's dummy video
driver is selected (``SDL_VIDEODRIVER=dummy``).
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from corridor_env.world import World

__all__ = ["Renderer"]

_WIDTH = 900  # [px] of the frame; the height follows the world's aspect ratio
_MARGIN = 20  # [px]
_BACKGROUND = (250, 250, 250)
_WALL = (30, 30, 30)
_ROBOT = (40, 110, 200)
_MOVER = (220, 120, 40)
_BEAM = (230, 60, 60)
_GOAL = (40, 170, 70)


class Renderer:
    """Draws a `CorridorEnv`'s world, robot, scan and goal."""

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
        self._world: World | None = None

    def _fit(self, world: World) -> None:
        xmin, ymin, xmax, ymax = world.walls.bounds
        self._scale = (_WIDTH - 2 * _MARGIN) / max(xmax - xmin, 1e-6)
        self._size = (_WIDTH, int(math.ceil((ymax - ymin) * self._scale)) + 2 * _MARGIN)
        self._origin = (xmin, ymax)
        self._world = world

    def to_pixels(self, points: np.ndarray) -> np.ndarray:
        """World points (N, 2) [m] -> pixel coordinates (N, 2) (y down)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        px = _MARGIN + (p[:, 0] - self._origin[0]) * self._scale
        py = _MARGIN + (self._origin[1] - p[:, 1]) * self._scale
        return np.column_stack([px, py])

    def draw(self, env: Any) -> np.ndarray | None:
        """Draw the current state; returns the frame in ``"rgb_array"`` mode."""
        pg = self._pg
        world = env.world
        if world is not self._world:
            self._fit(world)
        surface = pg.Surface(self._size)
        surface.fill(_BACKGROUND)
        for ax, ay, bx, by in world.segments:
            a, b = self.to_pixels(np.array([[ax, ay], [bx, by]]))
            pg.draw.line(surface, _WALL, a, b, 2)
        for k in range(len(world.movers)):
            corners = world.moving_segments()[4 * k: 4 * k + 4, :2]
            pg.draw.polygon(surface, _MOVER, self.to_pixels(corners))
        gx, gy = self.to_pixels(np.array(world.goal))[0]
        pg.draw.circle(surface, _GOAL, (gx, gy), max(4, int(env.reward_config.goal_tolerance
                                                            * self._scale)), 2)
        pose = env.robot.pose
        for laser, scan in zip(env.lasers, env.last_scans, strict=True):
            sensor = pose.compose(laser.mount)
            hits = scan.points()
            if len(hits):
                for x, y in self.to_pixels(sensor.transform_points(hits)):
                    pg.draw.circle(surface, _BEAM, (x, y), 2)
        c = env.robot_config
        box = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * (c.length / 2, c.width / 2)
        pg.draw.polygon(surface, _ROBOT, self.to_pixels(pose.transform_points(box)))
        nose = self.to_pixels(pose.transform_points(np.array([[0.0, 0.0], [c.length / 2, 0.0]])))
        pg.draw.line(surface, _BACKGROUND, nose[0], nose[1], 2)
        if self.mode == "human":
            if self._window is None:
                pg.display.init()  # display only: no audio or other pygame modules
                self._window = pg.display.set_mode(self._size)
                pg.display.set_caption(f"corridor_env: {env.scenario.name}")
                self._clock = pg.time.Clock()
            elif self._window.get_size() != self._size:
                self._window = pg.display.set_mode(self._size)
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
