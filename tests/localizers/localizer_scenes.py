"""Known geometry for the localizer tests: wall segments and a numpy ray cast.

Independent of the simulator on purpose: a scan of known walls from a known pose is the
known answer the localizers are checked against. Frames: REP-103 (x forward, y left).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from shapely.geometry import LineString, MultiLineString, box
from shapely.ops import unary_union

from corridor_env.geometry import Pose2D, Scan


def _lines_to_segments(geometry) -> NDArray[np.float64]:
    lines = getattr(geometry, "geoms", [geometry])
    rows = []
    for line in lines:
        c = np.asarray(line.coords)
        rows.extend(np.column_stack((c[:-1], c[1:])))
    return np.asarray(rows, dtype=np.float64).reshape(-1, 4)


def corridor(length: float = 20.0, width: float = 2.4, doors: tuple[tuple[float, str], ...] = (),
             door_width: float = 0.9, door_depth: float = 0.2, end_walls: bool = True
             ) -> NDArray[np.float64]:
    """Wall segments (M, 4) of a straight corridor along +x from x=0 to ``length``,
    between y = -width/2 and +width/2, with door niches (x of the door's start, "left" or
    "right") recessed ``door_depth`` into the walls."""
    h = width / 2
    walls = [LineString([(0, -h), (length, -h)]), LineString([(0, h), (length, h)])]
    if end_walls:
        walls += [LineString([(0, -h), (0, h)]), LineString([(length, -h), (length, h)])]
    geometry = unary_union(walls)
    niches = []
    for x0, side in doors:
        sign = 1.0 if side == "left" else -1.0
        y_wall, y_back = sign * h, sign * (h + door_depth)
        cut = box(x0, min(y_wall, y_back) - 1e-9 if sign < 0 else y_wall - 1e-9,
                  x0 + door_width, y_wall + 1e-9 if sign < 0 else y_back)
        geometry = geometry.difference(cut.buffer(0))
        niches += [LineString([(x0, y_wall), (x0, y_back)]),
                   LineString([(x0, y_back), (x0 + door_width, y_back)]),
                   LineString([(x0 + door_width, y_back), (x0 + door_width, y_wall)])]
    geometry = unary_union([geometry, MultiLineString(niches)]) if niches else geometry
    return _lines_to_segments(geometry)


def l_turn(length: float = 12.0, width: float = 2.4, branch: float = 10.0) -> NDArray[np.float64]:
    """An L-shaped corridor: along +x from x=0 to ``length``, then turning left (+y) for
    ``branch`` metres. The outer corner is at (length + width/2, -width/2)."""
    h = width / 2
    outer = LineString([(0, -h), (length + h, -h), (length + h, branch)])
    inner = LineString([(0, h), (length - h, h), (length - h, branch)])
    ends = [LineString([(0, -h), (0, h)]),
            LineString([(length - h, branch), (length + h, branch)])]
    return _lines_to_segments(unary_union([outer, inner, *ends]))


def cast(walls: NDArray[np.float64], pose: Pose2D, *, n_beams: int = 181,
         fov: float = math.pi, range_max: float = 80.0, noise: float = 0.0,
         rng: np.random.Generator | None = None, stamp: float = 0.0) -> Scan:
    """The scan of ``walls`` seen from ``pose``: beams from -fov/2 counter-clockwise,
    first hits of an all-pairs ray cast, Gaussian range noise of ``noise`` [m]; beams
    that hit nothing within ``range_max`` are ``+inf``."""
    increment = fov / (n_beams - 1)
    angles = pose.theta - fov / 2 + increment * np.arange(n_beams)
    d = np.column_stack((np.cos(angles), np.sin(angles)))[:, None, :]  # (B, 1, 2)
    a, e = walls[None, :, :2], (walls[:, 2:] - walls[:, :2])[None]  # (1, M, 2)
    ao = a - np.array([pose.x, pose.y])
    denom = d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ao[..., 0] * e[..., 1] - ao[..., 1] * e[..., 0]) / denom
        s = (ao[..., 0] * d[..., 1] - ao[..., 1] * d[..., 0]) / denom
    hit = (np.abs(denom) > 1e-12) & (t > 1e-9) & (s >= 0.0) & (s <= 1.0)
    r = np.where(hit, t, np.inf).min(axis=1)
    if noise > 0.0:
        if rng is None:
            raise ValueError("noise needs an rng")
        r = r + rng.normal(0.0, noise, r.shape)
    r[r > range_max] = np.inf
    return Scan(ranges=r, angle_min=-fov / 2, angle_increment=increment, range_min=0.0,
                range_max=range_max, stamp=stamp)


def person(x: float, y: float, radius: float = 0.2, sides: int = 8) -> NDArray[np.float64]:
    """A person (or any round obstacle) as a closed polygon of ``sides`` segments."""
    a = np.linspace(0.0, 2.0 * math.pi, sides + 1)
    ring = np.column_stack((x + radius * np.cos(a), y + radius * np.sin(a)))
    return np.column_stack((ring[:-1], ring[1:]))


def office_corridor() -> NDArray[np.float64]:
    """The thesis-like corridor of the tests: 20 m by 2.4 m, door niches on both sides,
    closed at both ends."""
    return corridor(length=20.0, width=2.4,
                    doors=((3.0, "left"), (6.0, "right"), (9.0, "left"), (12.0, "right"),
                           (15.0, "left")))
