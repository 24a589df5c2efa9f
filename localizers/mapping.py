"""Occupancy-grid mapping from known poses: log-odds ray casting (Moravec & Elfes 1985;
Thrun, Burgard & Fox, "Probabilistic Robotics", ch. 9).

Each beam with a return adds ``log_odds_miss`` (< 0) to every cell it crosses before the
return and ``log_odds_hit`` (> 0) to the cell of the return; a beam with no return
(``+inf``) clears the cells up to ``free_range_m`` of it only when that is set (a no-return
reading says nothing about where a glass door or an open hall ends). Values are clamped to
``±log_odds_max`` so a cell that changed (a door opened) can change back. Cells no beam
touched stay unknown (-1). The result is a `corridor_env.mapfile.OccupancyGrid`: occupancy
``100 p`` with ``p = 1 / (1 + exp(-l))``, ready for `corridor_env.mapfile.write_map`.

The cells a beam crosses are walked exactly (Amanatides & Woo 1987) in a numba kernel:
a 13 600-scan log integrates in a few seconds.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
from numba import njit

from corridor_env.config import require_non_negative, require_positive
from corridor_env.geometry import Pose2D, Scan, compose_arrays
from corridor_env.mapfile import OccupancyGrid

__all__ = ["MappingParams", "build_map"]


@dataclass(frozen=True)
class MappingParams:
    """Parameters of `build_map` (SI units).

    ``resolution_m`` [m] the cell side (5 cm: about the LMS 200's range noise, fine enough
    for a planner's footprint); ``max_range_m`` [m] beams longer than this are cut there
    and count as no return (long readings are the least accurate and smear the map);
    ``free_range_m`` [m] how far a no-return beam clears (0: not at all);
    ``log_odds_hit`` and ``log_odds_miss`` the increments of a return and a pass-through
    (p = 0.7 and 0.4, the usual inverse sensor model), clamped to ``±log_odds_max``
    (p = 0.97 ... 0.03); ``margin_m`` [m] of unknown cells around the map.
    """

    resolution_m: float = 0.05
    max_range_m: float = 30.0
    free_range_m: float = 0.0
    log_odds_hit: float = 0.85
    log_odds_miss: float = -0.4
    log_odds_max: float = 3.5
    margin_m: float = 1.0

    def __post_init__(self) -> None:
        require_positive(self, "resolution_m", "max_range_m", "log_odds_hit", "log_odds_max")
        require_non_negative(self, "free_range_m", "margin_m")
        if not self.log_odds_miss < 0.0:
            raise ValueError(f"MappingParams.log_odds_miss must be < 0, got {self.log_odds_miss}")


@njit(cache=True)
def _integrate(log_odds: np.ndarray, seen: np.ndarray, origin_x: float, origin_y: float,
               res: float, sx: float, sy: float, ex: np.ndarray, ey: np.ndarray,
               hit: np.ndarray, l_hit: float, l_miss: float, l_max: float) -> None:
    """Walk each beam from the sensor (sx, sy) to its end (ex, ey) [m] through the grid."""
    rows, cols = log_odds.shape
    for k in range(ex.size):
        x0 = (sx - origin_x) / res
        y0 = (sy - origin_y) / res
        x1 = (ex[k] - origin_x) / res
        y1 = (ey[k] - origin_y) / res
        cx, cy = int(math.floor(x0)), int(math.floor(y0))
        end_x, end_y = int(math.floor(x1)), int(math.floor(y1))
        dx, dy = x1 - x0, y1 - y0
        step_x = 1 if dx > 0 else -1
        step_y = 1 if dy > 0 else -1
        t_dx = abs(1.0 / dx) if dx != 0 else np.inf
        t_dy = abs(1.0 / dy) if dy != 0 else np.inf
        t_x = ((cx + 1 - x0) if dx > 0 else (x0 - cx)) * t_dx if dx != 0 else np.inf
        t_y = ((cy + 1 - y0) if dy > 0 else (y0 - cy)) * t_dy if dy != 0 else np.inf
        n = abs(end_x - cx) + abs(end_y - cy)
        for _ in range(n):
            if 0 <= cy < rows and 0 <= cx < cols:
                v = log_odds[cy, cx] + l_miss
                log_odds[cy, cx] = v if v > -l_max else -l_max
                seen[cy, cx] = True
            if t_x < t_y:
                cx += step_x
                t_x += t_dx
            else:
                cy += step_y
                t_y += t_dy
        if 0 <= end_y < rows and 0 <= end_x < cols:
            if hit[k]:
                v = log_odds[end_y, end_x] + l_hit
                log_odds[end_y, end_x] = v if v < l_max else l_max
            else:
                v = log_odds[end_y, end_x] + l_miss
                log_odds[end_y, end_x] = v if v > -l_max else -l_max
            seen[end_y, end_x] = True


def _beams(scan: Scan, params: MappingParams) -> tuple[np.ndarray, np.ndarray]:
    """Sensor-frame beam ends (N, 2) [m] and whether each is a return (N,), for the beams
    that say something (a return, or no return when ``free_range_m`` > 0)."""
    ranges = np.asarray(scan.ranges, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        hit = scan.valid & (ranges <= params.max_range_m)
        free = ~np.isnan(ranges) & ~hit
    length = np.where(hit, ranges, min(params.free_range_m, params.max_range_m))
    keep = hit | (free & (params.free_range_m > 0))
    a = scan.angles[keep]
    r = length[keep]
    return np.column_stack((r * np.cos(a), r * np.sin(a))), hit[keep]


def build_map(poses: np.ndarray, scans: Iterable[Scan], laser_mount: Pose2D = Pose2D(),
              params: MappingParams | None = None) -> OccupancyGrid:
    """The occupancy grid of ``scans`` taken at the robot poses ``poses`` (N, 3) [m, rad]
    by a laser at ``laser_mount`` on the robot. The grid covers every beam's end plus
    ``margin_m``; its origin is the lower-left corner, axis-aligned. ``params``: the
    defaults of `MappingParams` when None."""
    params = MappingParams() if params is None else params
    poses = np.asarray(poses, dtype=np.float64)
    scan_list = list(scans)
    if poses.ndim != 2 or poses.shape[1] != 3 or poses.shape[0] != len(scan_list):
        raise ValueError(f"build_map needs one pose (N, 3) per scan: got poses of shape "
                         f"{poses.shape} for {len(scan_list)} scans")
    if not scan_list:
        raise ValueError("build_map needs at least one scan")
    if not np.all(np.isfinite(poses)):
        raise ValueError("build_map: poses must be finite")
    sensors = compose_arrays(poses, laser_mount.as_array())
    beams = []
    lo = sensors[:, :2].min(axis=0)
    hi = sensors[:, :2].max(axis=0)
    for sensor, scan in zip(sensors, scan_list, strict=True):
        local, hit = _beams(scan, params)
        c, s = math.cos(sensor[2]), math.sin(sensor[2])
        world = local @ np.array([[c, s], [-s, c]]) + sensor[:2]
        beams.append((world, hit))
        if world.shape[0]:
            lo = np.minimum(lo, world.min(axis=0))
            hi = np.maximum(hi, world.max(axis=0))
    res = params.resolution_m
    origin = np.floor((lo - params.margin_m) / res) * res
    cols = int(math.ceil((hi[0] + params.margin_m - origin[0]) / res)) + 1
    rows = int(math.ceil((hi[1] + params.margin_m - origin[1]) / res)) + 1
    log_odds = np.zeros((rows, cols), dtype=np.float32)
    seen = np.zeros((rows, cols), dtype=np.bool_)
    for sensor, (world, hit) in zip(sensors, beams, strict=True):
        if world.shape[0]:
            _integrate(log_odds, seen, float(origin[0]), float(origin[1]), res,
                       float(sensor[0]), float(sensor[1]), np.ascontiguousarray(world[:, 0]),
                       np.ascontiguousarray(world[:, 1]), hit, params.log_odds_hit,
                       params.log_odds_miss, params.log_odds_max)
    occupancy = np.rint(100.0 / (1.0 + np.exp(-log_odds.astype(np.float64)))).astype(np.int8)
    occupancy[~seen] = -1
    return OccupancyGrid(occupancy, res, Pose2D(float(origin[0]), float(origin[1]), 0.0))
