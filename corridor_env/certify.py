"""Is a drawn episode solvable? A check on the true map for the robot's footprint.

A draw (layout jitter, random obstacles, people's routes) is *certified* when a robot
that needs a clear disc of ``turning_radius`` [m] around its centre to turn in place can
get from the start to the goal:

* **static map**: the free space eroded by ``turning_radius`` (shapely ``buffer(-r)``:
  every point at least r from every wall and obstacle) holds one connected piece that
  both ends reach. An end (the start, the goal) reaches that piece when the straight
  segment to its nearest point keeps ``half_width`` [m] (half the robot's body width)
  from the walls: the robot drives straight out of a tight start or into a tight goal.
* **people**: a person walking back and forth along a route is a box of its ``size``
  that the robot's disc must stay clear of. At a position along its route the person
  *blocks* when the eroded free space minus the box grown by ``turning_radius`` no
  longer connects the two ends. Positions are checked every ``size / 2`` (at most every
  0.25 m) along the route. A route blocks the way **permanently** when the person
  blocks at every checked position (it walks the length of a passage too narrow to pass
  it), or stands still (``speed = 0``) where it blocks; such a draw is unsolvable. A
  person who blocks only part of its route (crossing a door, walking through a gap the
  random boxes left) clears the way within a walk of the route, so the robot can wait
  or yield: that draw is solvable, and yielding is the planner's job. Each person is
  checked on its own.

`certify` returns a `Certificate` (solvable or not, and why). Pure shapely; imports
neither gymnasium nor pymunk.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import shapely
import shapely.ops
from shapely.geometry import LineString, Point, box
from shapely.geometry.base import BaseGeometry

__all__ = ["Certificate", "certify", "eroded", "straight_drive", "DEFAULT_TURNING_RADIUS", "DEFAULT_HALF_WIDTH",
           "MAX_REDRAWS"]

DEFAULT_TURNING_RADIUS = math.hypot(0.6, 0.5) / 2.0
"""[m] half the diagonal of the default robot's 0.6 x 0.5 m box: the disc it turns in."""
DEFAULT_HALF_WIDTH = 0.25
"""[m] half the default robot's body width (what a straight drive needs)."""
MAX_REDRAWS = 50
"""Unsolvable draws tolerated before a scenario is rejected as impossible."""

_EPS = 1e-6  # [m] slack of the coverage tests against shapely's rounding


class _Mover(Protocol):
    path: tuple[tuple[float, float], ...]
    speed: float
    size: float

    def position(self, distance: float) -> tuple[float, float]: ...


@dataclass(frozen=True)
class Certificate:
    """The verdict on one draw: ``solvable``, and ``reason`` (empty when solvable)."""

    solvable: bool
    reason: str = ""


def eroded(free_space: BaseGeometry, radius: float) -> BaseGeometry:
    """The points of ``free_space`` at least ``radius`` [m] from its boundary."""
    return free_space.buffer(-radius, quad_segs=4)


def straight_drive(free_space: BaseGeometry, half_width: float) -> BaseGeometry:
    """Where the robot's centre may drive straight: ``half_width`` [m] from the walls."""
    return free_space.buffer(-half_width + _EPS, quad_segs=4)


def _components(region: BaseGeometry) -> list[BaseGeometry]:
    return [g for g in getattr(region, "geoms", [region]) if not g.is_empty]


def _entry(pieces: list[BaseGeometry], corridor: BaseGeometry, xy: tuple[float, float],
           inside: set[int]) -> set[int]:
    """Indices of the ``pieces`` the robot at ``xy`` reaches: those it stands in
    (``inside``), or those whose nearest point it drives to straight within ``corridor``."""
    if inside:
        return inside
    point = Point(xy)
    reach = set()
    for k, g in enumerate(pieces):
        _, near = shapely.ops.nearest_points(point, g)
        if corridor.covers(LineString([point, near])):
            reach.add(k)
    return reach


def _connected(region: BaseGeometry, corridor: BaseGeometry, start: tuple[float, float],
               goal: tuple[float, float]) -> bool:
    pieces = _components(region)
    # a point is covered exactly when it intersects; the _xy form makes no Point (profiled:
    # the Points and covers() were half of a reset's certification), and one query per
    # piece asks for both points (measured: a query costs mostly its call, 2 -> 1 a reset)
    hits = [shapely.intersects_xy(g, (start[0], goal[0]), (start[1], goal[1])) for g in pieces]
    at_start = _entry(pieces, corridor, start, {k for k, h in enumerate(hits) if h[0]})
    return bool(at_start & _entry(pieces, corridor, goal, {k for k, h in enumerate(hits) if h[1]}))


def _positions(mover: _Mover) -> np.ndarray:
    """The route's check points (K, 2) [m]: every min(size / 2, 0.25) m, both ends
    included; for a person standing still, where it stands."""
    if mover.speed == 0.0:
        return np.array([mover.position(float(getattr(mover, "phase", None) or 0.0))])
    length = float(LineString(mover.path).length)
    step = min(0.5 * mover.size, 0.25)
    s = np.append(np.arange(0.0, length, step), length)
    return np.array([mover.position(float(d)) for d in s])


def certify(free_space: BaseGeometry, start: tuple[float, float], goal: tuple[float, float],
            movers: Sequence[_Mover] = (), turning_radius: float = DEFAULT_TURNING_RADIUS,
            half_width: float = DEFAULT_HALF_WIDTH,
            eroded_space: BaseGeometry | None = None,
            corridor_space: BaseGeometry | None = None) -> Certificate:
    """Whether the robot can get from ``start`` to ``goal`` in ``free_space`` (shapely,
    the true map with this draw's obstacles) past the ``movers``; see the module
    docstring. ``eroded_space``: ``eroded(free_space, turning_radius)`` and
    ``corridor_space``: ``straight_drive(free_space, half_width)``, if the caller has them
    already (a scenario keeps those of its static map: they are the same every episode)."""
    if not (turning_radius > 0 and half_width > 0):
        raise ValueError(f"turning_radius and half_width must be > 0 m, got {turning_radius}, "
                         f"{half_width}")
    region = eroded(free_space, turning_radius) if eroded_space is None else eroded_space
    corridor = straight_drive(free_space, half_width) if corridor_space is None else corridor_space
    a, b = (float(start[0]), float(start[1])), (float(goal[0]), float(goal[1]))
    if not _connected(region, corridor, a, b):
        return Certificate(False, f"no path keeps {turning_radius:.3f} m (the robot's turning "
                                  f"radius) from the walls between start ({a[0]:.2f}, {a[1]:.2f}) "
                                  f"and goal ({b[0]:.2f}, {b[1]:.2f})")
    for k, m in enumerate(movers):
        blocking = []
        for x, y in _positions(m):
            half = 0.5 * m.size
            body = box(x - half, y - half, x + half, y + half).buffer(turning_radius, quad_segs=4)
            if not body.intersects(region):
                blocking.append(False)
                continue
            blocking.append(not _connected(region.difference(body), corridor, a, b))
            if not blocking[-1]:
                break  # one open spot on the route: the person clears the way
        if all(blocking):
            where = "where it stands" if m.speed == 0.0 else "along its whole route"
            return Certificate(False, f"mover[{k}] blocks the only passage {where} (the robot "
                                      f"needs {turning_radius:.3f} m clear around it)")
    return Certificate(True)
