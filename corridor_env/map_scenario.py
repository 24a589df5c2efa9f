"""Scenarios from ROS ``map_server`` maps, and scenarios exported as such maps.

`from_map` turns a map (`corridor_env.mapfile`) into a `Scenario`: the occupied cells
(occupancy >= `mapfile.OCCUPIED_MIN`), merged into polygons with shapely, give the walls
(their boundary segments, for pymunk and the ray cast); the free cells (<= `mapfile.FREE_MAX`)
give the free space; unknown cells are neither (not free, and no wall: a ray crosses them).
The map's origin (x, y, yaw) places the grid in the world. Start and goal are given, or
chosen: the start is the point of the largest free region farthest from its edges, the
goal the point of that region (kept 0.5 m clear of its edges) farthest from the start.

`export_map` rasterises a scenario's nominal free space and walls the way ``map_saver``
writes a SLAM map: free cells (centre in free space), occupied cells (outside free space
within one cell of a wall) and unknown cells elsewhere.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import MultiLineString, Point, Polygon, box
from shapely.geometry.base import BaseGeometry
from shapely.ops import polylabel

from corridor_env.geometry import Pose2D
from corridor_env.mapfile import (
    FREE_MAX,
    OCCUPIED_MIN,
    MapFileError,
    OccupancyGrid,
    read_map,
    write_map,
)

__all__ = ["from_map", "grid_scenario", "export_map", "rasterize", "cells_to_geometry",
           "MAP_SUFFIXES"]

MAP_SUFFIXES = (".yaml", ".yml")
_GOAL_CLEARANCE_M = 0.5


def cells_to_geometry(mask: np.ndarray, grid: OccupancyGrid) -> BaseGeometry:
    """The union of the ``mask`` cells of ``grid`` as (multi)polygons in the world [m]:
    row runs become boxes, merged with shapely, collinear vertices dropped."""
    res = grid.resolution
    boxes = []
    for row in range(mask.shape[0]):
        line = np.concatenate([[False], mask[row], [False]])
        edges = np.flatnonzero(line[1:] != line[:-1])
        for c0, c1 in zip(edges[::2], edges[1::2], strict=True):
            boxes.append(box(c0 * res, row * res, c1 * res, (row + 1) * res))
    if not boxes:
        return Polygon()
    merged = shapely.union_all(boxes).simplify(0.0)
    o = grid.origin
    c, s = math.cos(o.theta), math.sin(o.theta)
    placed = affinity.affine_transform(merged, [c, -s, s, c, o.x, o.y])
    return shapely.set_precision(placed, 1e-9)


def _lines(geom: BaseGeometry) -> MultiLineString:
    if geom.is_empty:
        return MultiLineString()
    b = shapely.line_merge(geom.boundary)
    return MultiLineString([b]) if b.geom_type == "LineString" else MultiLineString(list(b.geoms))


def _default_start_goal(free: BaseGeometry, resolution: float, source: str
                        ) -> tuple[Pose2D, tuple[float, float]]:
    parts = list(getattr(free, "geoms", [free]))
    region = max(parts, key=lambda p: p.area)
    start = polylabel(region, tolerance=resolution)
    inner = region.buffer(-_GOAL_CLEARANCE_M)
    if inner.is_empty:
        raise ValueError(f"{source}: the largest free region has no point {_GOAL_CLEARANCE_M} m "
                         "from its edges: give start and goal")
    pieces = [p for p in getattr(inner, "geoms", [inner]) if not p.is_empty]
    coords = np.vstack([np.asarray(p.exterior.coords) for p in pieces])
    far = coords[np.argmax(np.hypot(coords[:, 0] - start.x, coords[:, 1] - start.y))]
    return Pose2D(start.x, start.y, 0.0), (float(far[0]), float(far[1]))


def grid_scenario(grid: OccupancyGrid, source: str, *, start: Pose2D | None = None,
                  goal: tuple[float, float] | None = None, name: str | None = None):
    """A `Scenario` from an occupancy grid (see the module docstring); ``source`` names
    it in errors."""
    from corridor_env.scenarios import Scenario

    free = cells_to_geometry(grid.free(FREE_MAX), grid)
    if free.is_empty:
        raise ValueError(f"{source}: the map has no free cells (occupancy <= {FREE_MAX})")
    walls = _lines(cells_to_geometry(grid.occupied(OCCUPIED_MIN), grid))
    if start is None or goal is None:
        auto_start, auto_goal = _default_start_goal(free, grid.resolution, source)
        start = auto_start if start is None else start
        goal = auto_goal if goal is None else goal
    for field, (x, y) in (("start", (start.x, start.y)), ("goal", goal)):
        if not free.contains(Point(x, y)):
            raise ValueError(f"{source}: {field} ({x}, {y}) is not on a free cell of the map")
    stem = Path(source).stem
    return Scenario(name=name or stem, description=f"map_server map {source}", source=source,
                    free_space=free, walls=walls, start=start, goal=(float(goal[0]), float(goal[1])))


def from_map(path: str | Path, *, start: Pose2D | None = None,
             goal: tuple[float, float] | None = None):
    """A `Scenario` from a ``map_server`` YAML file; errors name the file and the field."""
    try:
        grid = read_map(path)
    except MapFileError as exc:
        raise ValueError(str(exc)) from None
    return grid_scenario(grid, str(path), start=start, goal=goal)


def rasterize(scenario, resolution: float = 0.05, margin: float = 0.5) -> OccupancyGrid:
    """A scenario's nominal map as an occupancy grid of ``resolution`` [m] cells, with
    ``margin`` [m] around its walls (see the module docstring)."""
    if not (math.isfinite(resolution) and resolution > 0):
        raise ValueError(f"resolution must be > 0 [m], got {resolution!r}")
    xmin, ymin, xmax, ymax = scenario.walls.bounds
    x0, y0 = math.floor((xmin - margin) / resolution) * resolution, \
        math.floor((ymin - margin) / resolution) * resolution
    width = int(math.ceil((xmax + margin - x0) / resolution))
    height = int(math.ceil((ymax + margin - y0) / resolution))
    cx = x0 + (np.arange(width) + 0.5) * resolution
    cy = y0 + (np.arange(height) + 0.5) * resolution
    xx, yy = np.meshgrid(cx, cy)
    free = shapely.contains_xy(scenario.free_space, xx, yy)
    points = shapely.points(xx[~free], yy[~free])
    near = shapely.dwithin(points, scenario.walls, resolution)
    data = np.full((height, width), -1, dtype=np.int8)
    data[free] = 0
    occupied = np.zeros_like(free)
    occupied[~free] = near
    data[occupied] = 100
    return OccupancyGrid(data=data, resolution=resolution, origin=Pose2D(x0, y0, 0.0))


def export_map(scenario, out: str | Path, *, resolution: float = 0.05,
               image_format: str = "pgm", overwrite: bool = False) -> Path:
    """Write a scenario (a `Scenario`, a built-in name or a path) as a ``map_server`` map
    (image + YAML) into ``out`` (a folder or a ``*.yaml`` path); returns the YAML's path."""
    from corridor_env.scenarios import load

    sc = load(scenario)
    out = Path(out)
    target = out if out.suffix in MAP_SUFFIXES else out / f"{sc.name}.yaml"
    return write_map(rasterize(sc, resolution), target, image_format=image_format,  # type: ignore[arg-type]
                     overwrite=overwrite)
