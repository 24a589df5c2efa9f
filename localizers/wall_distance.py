"""Thesis method 3 (section 5): localization from the distances to the walls.

Steps, as in the thesis:

1. irrelevant-point elimination (5.1): a point with fewer than ``min_neighbours`` other
   points within its distance threshold is dropped. The threshold is ``neighbour_radius``
   or, for far points, ``neighbour_beams`` beam spacings at the point's range, whichever
   is larger (the thesis's fixed threshold would drop every wall beyond a few metres,
   where the beams are farther apart than it);
2. wall categorization (5.2) into opposite, left and right walls. Heading along the
   corridor (|psi| < ``heading_tolerance``, psi the heading relative to the nearest map
   axis), from the slopes between consecutive points (5.2.2), each taken over at least
   ``slope_baseline`` of scan: points whose slope is within ``slope_range`` of the
   expected wall direction are kept; opposite walls are runs whose consecutive slopes
   differ by less than ``slope_threshold`` (and whose consecutive x values differ by less
   than ``wall_gap``: the side walls' rule applied to x); side walls are runs whose
   consecutive y values differ by less than ``wall_gap``, left at y > 0, right at y < 0.
   Turned (5.2.3), by the line-generation search: every line ``y = m x + k`` (side walls;
   ``x = m y + k`` for opposite walls, whose m in the thesis's form would be unbounded) with
   m around the expected slope and k over the scan's extent is tried and the points that
   satisfy it, within ``search_step``, are collected;
3. the longest wall of each category is the most appropriate one (5.2.2.x.1);
4. its line equation comes from a least squares fit of its points (5.3);
5. the distance to each wall is eq. 5.2, ``|k| / sqrt(m^2 + 1)`` (the robot at the origin),
   and the position changes by the change of the distances to the same walls (5.4). The
   change is taken from the scan where the wall was first seen rather than summed over
   consecutive scans (the same sum, telescoped), so a scan whose distance is rejected as
   an outlier leaves no error behind; theta comes from the side walls' slopes.

Frames: REP-103, y to the left. The thesis's y points right, so its left walls at
negative y are at positive y here, and its "heading left: positive side-wall slopes" is
negative slopes here.

Assumptions, checked on every scan: the walls are straight and aligned with the map axes
(a wall's normal is one of +x, +y, -x, -y of the world frame the pose is given in), so the
distance to a wall changes only by the robot's motion along that axis; the heading is
known to better than 45 deg from the previous estimate and the odometry. When no wall is
found, or the walls found are not mutually parallel or perpendicular, the estimate is
``ok=False`` and the pose is carried forward. A world axis with no wall in the scan (the
along-corridor axis when the corridor's end is out of sight) is unobservable: that
component is taken from the odometry increment and named in ``Estimate.unobservable``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numba
import numpy as np
from numpy.typing import NDArray

from corridor_env.config import require_in, require_non_negative, require_positive, require_range
from corridor_env.geometry import Pose2D, Scan, wrap_angle
from localizers.base import Estimate
from localizers.features.neighbours import neighbour_counts
from localizers.features.segment import fit_line, scan_points
from localizers.fusion import (
    UNSEEN_VARIANCE,
    FusionParams,
    NoiseScale,
    fuse,
    keyframe_reached,
    odometry_covariance,
    propagate,
)
from localizers.mounting import as_mount, sensor_motion
from localizers.profiles import ProfiledLocalizer

__all__ = ["Wall", "WallDistanceLocalizer", "WallDistanceParams", "point_line_distance"]

CATEGORIES = ("opposite", "left", "right")
_HALF_PI = 0.5 * math.pi


@dataclass(frozen=True)
class WallDistanceParams(FusionParams):
    """Method 3 settings (the odometry and fusion fields are those of
    `localizers.fusion.FusionParams`).

    ``neighbour_radius`` [m], ``neighbour_beams``, ``min_neighbours``: irrelevant-point
    elimination (5.1). ``heading_tolerance`` [rad]: |psi| below it uses the parallel
    procedure (5.2.2). ``slope_range`` [rad]: how far a consecutive-point slope may be from
    the expected wall direction. ``slope_baseline`` [m]: a slope runs from a point to the
    first point at least this far along the scan (the thesis takes the next point; with
    1 cm range noise and 5 cm beam spacing near the robot that slope is noise).
    ``slope_threshold`` [rad]: largest difference of consecutive slopes on one opposite
    wall. ``wall_gap`` [m]: largest difference of the y (side walls) or x (opposite walls)
    values of consecutive points of one wall. ``search_range`` [rad] and ``search_step``
    [rad, m]: the line-generation search's slope range around the expected direction, its
    angle step and its k step (5.2.3). ``max_beam_gap``: beams that may lie between
    consecutive points of one generated wall. ``min_wall_points``, ``min_wall_length`` [m]:
    what counts as a wall. ``max_wall_jump`` [m]: a wall distance that puts the robot
    farther than this from the odometry's prediction is not used; ``wall_change_scans``
    such scans in a row mean a different wall, which is then measured from anew.
    ``laser_mount``: the sensor's pose in the robot frame. ``search``: the turned
    procedure's line generation, ``"nested"`` (the thesis's nested loops over m, k and the
    points: every line with at least ``min_wall_points`` points is a wall) or
    ``"histogram"`` (the points binned by their normal offset for each slope, the best bin
    per category). ``opposite_wall``: the most appropriate opposite wall, the
    ``"longest"`` or the ``"most_distant"`` (5.2.2.1.1 offers both).
    """

    neighbour_radius: float = 0.3
    neighbour_beams: float = 2.5
    min_neighbours: int = 2
    heading_tolerance: float = math.radians(5.0)
    slope_range: float = math.radians(10.0)
    slope_baseline: float = 0.3
    slope_threshold: float = math.radians(8.0)
    wall_gap: float = 0.15
    search_range: float = math.radians(10.0)
    search_step: tuple[float, float] = (math.radians(0.5), 0.05)
    max_beam_gap: int = 3
    min_wall_points: int = 3
    min_wall_length: float = 0.5
    max_wall_jump: float = 0.1
    wall_change_scans: int = 3
    laser_mount: Pose2D = Pose2D()
    search: str = "histogram"
    opposite_wall: str = "longest"

    def __post_init__(self) -> None:
        FusionParams.__post_init__(self)
        as_mount(self)
        require_positive(self, "neighbour_radius", "heading_tolerance",
                         "slope_range", "slope_threshold", "wall_gap",
                         "search_range", "min_wall_length")
        require_non_negative(self, "neighbour_beams", "slope_baseline")
        if not self.max_wall_jump > 0.0:  # inf allowed: no test
            raise ValueError(f"WallDistanceParams.max_wall_jump must be > 0 m (inf: no test), "
                             f"got {self.max_wall_jump!r}")
        require_in(self, "search", ("nested", "histogram"))
        require_in(self, "opposite_wall", ("longest", "most_distant"))
        require_range(self, "min_neighbours", 0, 100_000)
        require_range(self, "min_wall_points", 2, 100_000)
        require_range(self, "max_beam_gap", 1, 100_000)
        require_range(self, "wall_change_scans", 1, 100_000)
        require_range(self, "heading_tolerance", 0.0, math.pi / 4)
        step = tuple(self.search_step)
        if len(step) != 2 or not all(isinstance(v, int | float) and v > 0 for v in step):
            raise ValueError(
                f"WallDistanceParams.search_step must be (angle step [rad] > 0, k step [m] > 0), "
                f"got {self.search_step!r}")
        object.__setattr__(self, "search_step", (float(step[0]), float(step[1])))


@dataclass(frozen=True)
class Wall:
    """The most appropriate wall of one category, in the sensor frame.

    ``line``: ``(m, k)`` of ``y = m x + k`` (side walls) or of ``x = m y + k`` (opposite
    walls). ``distance`` [m]: eq. 5.2. ``angle`` [rad]: the wall's direction in (-pi/2,
    pi/2]. ``start``, ``end`` [m]: its extreme points; ``n_points``: points on it.
    """

    category: str
    line: tuple[float, float]
    distance: float
    angle: float
    start: tuple[float, float]
    end: tuple[float, float]
    n_points: int
    rms: float = 0.0

    @property
    def length(self) -> float:
        """Length [m]."""
        return math.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1])


def point_line_distance(m: float, k: float, x0: float = 0.0, y0: float = 0.0) -> float:
    """Eq. 5.2: the distance [m] from ``(x0, y0)`` to the line ``y = m x + k``."""
    return abs(m * x0 - y0 + k) / math.sqrt(m * m + 1.0)


def _wrap_half(a: NDArray[np.float64] | float) -> NDArray[np.float64] | float:
    """An undirected line angle wrapped to [-pi/2, pi/2)."""
    return (np.asarray(a) + _HALF_PI) % math.pi - _HALF_PI


def _make_wall(category: str, pts: NDArray[np.float64], tolerance: float) -> Wall:
    """The wall through ``pts``: a least squares line, fitted again without the points
    farther than ``tolerance`` [m] from the first fit (a corner's points at a wall's end)."""
    centre, u = fit_line(pts)
    rel = pts - centre
    near = np.abs(u[0] * rel[:, 1] - u[1] * rel[:, 0]) <= tolerance
    if 2 <= near.sum() < len(pts):
        pts = pts[near]
        centre, u = fit_line(pts)
    s = (pts - centre) @ u
    a, b = centre + s.min() * u, centre + s.max() * u
    angle = float(_wrap_half(math.atan2(u[1], u[0])))
    if category == "opposite":  # x = m y + k; eq. 5.2 with x and y exchanged
        m = math.tan(_HALF_PI - angle) if angle != 0.0 else math.inf
        k = centre[0] - m * centre[1]
    else:
        m = math.tan(angle)
        k = centre[1] - m * centre[0]
    distance = point_line_distance(m, k) if math.isfinite(m) else abs(float(centre[0]))
    rel = pts - centre
    rms = float(np.sqrt(np.mean((u[0] * rel[:, 1] - u[1] * rel[:, 0]) ** 2)))
    return Wall(category, (m, k), distance, angle, (a[0], a[1]), (b[0], b[1]), len(pts), rms)


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """[start, stop) ranges of the True runs of a boolean array."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.view(np.int8), [0]))))
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


# Hand-written kernel: the thesis's nested loops (slopes x offsets x points) are ~3 million
# point tests per scan, seconds in Python; compiled, a few milliseconds.
@numba.njit(cache=True)
def _nested_search(x: NDArray[np.float64], y: NDArray[np.float64], phi: NDArray[np.float64],
                   k_low: float, k_step: float, n_k: int
                   ) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """For every direction ``phi`` and normal offset ``k_low + i k_step``: how many points
    lie within half a step of the line, and the extent [m] of those points along it."""
    counts = np.zeros((phi.size, n_k), dtype=np.intp)
    extent = np.zeros((phi.size, n_k))
    for a in range(phi.size):
        c, s = math.cos(phi[a]), math.sin(phi[a])
        for i in range(n_k):
            k = k_low + i * k_step
            lo, hi = math.inf, -math.inf
            n = 0
            for j in range(x.size):
                if abs(-s * x[j] + c * y[j] - k) <= 0.5 * k_step:
                    n += 1
                    along = c * x[j] + s * y[j]
                    lo = min(lo, along)
                    hi = max(hi, along)
            counts[a, i] = n
            extent[a, i] = hi - lo if n > 0 else 0.0
    return counts, extent


# Hand-written kernel: the histogram search bins ~40 slopes x ~180 points twice per scan;
# as a dozen numpy passes over (40, 180) arrays it was ~250 us, compiled it is a few us.
@numba.njit(cache=True)
def _offset_histogram(x: NDArray[np.float64], y: NDArray[np.float64],
                      sin_phi: NDArray[np.float64], cos_phi: NDArray[np.float64], k_step: float
                      ) -> tuple[NDArray[np.int64], int, NDArray[np.int64]]:
    """Each point's cell ``floor((-sin phi x + cos phi y) / k_step)`` per direction, the
    lowest cell, and per side of the robot (row 0: offset > 0, row 1: < 0) the first
    (direction, cell - lowest, count) with the most points, in row-major order."""
    m, n = sin_phi.size, x.size
    cell = np.empty((m, n), dtype=np.int64)
    lo, hi = np.iinfo(np.int64).max, np.iinfo(np.int64).min
    for a in range(m):
        for j in range(n):
            c = np.int64(math.floor((-sin_phi[a] * x[j] + cos_phi[a] * y[j]) / k_step))
            cell[a, j] = c
            lo, hi = min(lo, c), max(hi, c)
    width = hi - lo + 1
    counts = np.zeros((m, width), dtype=np.int64)
    for a in range(m):
        for j in range(n):
            counts[a, cell[a, j] - lo] += 1
    best = np.zeros((2, 3), dtype=np.int64)
    best[:, 2] = -1
    for a in range(m):
        for c in range(width):
            rho = (c + lo + 0.5) * k_step
            side = 0 if rho > 0.0 else 1 if rho < 0.0 else -1
            if side >= 0 and counts[a, c] > best[side, 2]:
                best[side, 0], best[side, 1], best[side, 2] = a, c, counts[a, c]
    return cell, lo, best


THESIS_WALL_DISTANCE: dict[str, object] = {
    "use_odometry": False, "fuse": False,          # 2.1: laser only; direction from the
                                                    # previous laser estimate (5.2.1)
    "neighbour_beams": 0.0,                         # 5.1: a fixed distance threshold
    "slope_baseline": 0.0,                          # 5.2.2: slopes to the next point
    "search": "nested", "max_beam_gap": 100_000,    # 5.2.3: nested m/k loops, no cut
    "max_wall_jump": math.inf,                      # 5.4: no test against a prediction
}
"""The thesis profile of method 3; ``opposite_wall`` stays "longest" (pass "most_distant"
for the thesis's other choice)."""


def _direction_variance(wall: Wall, line_sigma: float, rms_floor: float) -> float:
    """The variance [rad^2] of a wall's direction: ``(2 line_sigma^2 + 12 rms^2 / n) /
    L^2``, a total least squares line's direction error (``rms`` at least ``rms_floor``)
    plus the position error no number of points averages away (``line_sigma``), which is
    independent at the wall's two ends and so turns it by ``sqrt(2) line_sigma / L``."""
    rms = max(wall.rms, rms_floor)
    return ((2.0 * line_sigma ** 2 + 12.0 * rms ** 2 / max(wall.n_points, 2))
            / max(wall.length, 1e-3) ** 2)


def _wall_increment(pairs: list[tuple[Wall, Wall]], x_odom: NDArray[np.float64],
                    params: WallDistanceParams
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The sensor motion ``(x, y, theta)`` that the (previous, current) walls give,
    linearized at ``x_odom`` (one Gauss-Newton step; the directions no wall fixes keep
    ``x_odom``), and its information matrix: per wall the current wall's middle on the
    previous wall's line (the variance of `localizers.fusion.line_information`) and the
    change of its direction (the sum of the two walls' `_direction_variance`)."""
    c, s = math.cos(x_odom[2]), math.sin(x_odom[2])
    info, grad = np.zeros((3, 3)), np.zeros(3)
    for a, b in pairs:
        rms_a, rms_b = max(a.rms, params.range_sigma), max(b.rms, params.range_sigma)
        va, vb = rms_a ** 2 / max(a.n_points, 2), rms_b ** 2 / max(b.n_points, 2)
        normal = np.array([-math.sin(a.angle), math.cos(a.angle)])
        rho = float(normal @ np.asarray(a.start))
        mx, my = 0.5 * (b.start[0] + b.end[0]), 0.5 * (b.start[1] + b.end[1])
        moved = np.array([c * mx - s * my + x_odom[0], s * mx + c * my + x_odom[1]])
        lever = np.array([-s * mx - c * my, c * mx - s * my])
        j = np.array([normal[0], normal[1], float(normal @ lever)])
        weight = 1.0 / (params.line_sigma ** 2 + va + vb)
        residual = float(normal @ moved) - rho
        info += weight * np.outer(j, j)
        grad += weight * residual * j
        weight = 1.0 / sum(_direction_variance(w, params.line_sigma, params.range_sigma)
                           for w in (a, b))
        residual = float(wrap_angle(x_odom[2] - float(_wrap_half(a.angle - b.angle))))
        info[2, 2] += weight
        grad[2] += weight * residual
    return x_odom - np.linalg.pinv(info, rcond=1e-12) @ grad, info


class WallDistanceLocalizer(ProfiledLocalizer):
    """Thesis section 5: the pose from the distances to axis-aligned walls; see the module
    docstring for the steps and the assumptions. ``profile="thesis"`` gives
    `THESIS_WALL_DISTANCE`."""

    name: ClassVar[str] = "wall_distance"
    Params: ClassVar[type] = WallDistanceParams
    THESIS: ClassVar[dict[str, object]] = THESIS_WALL_DISTANCE

    def _reset(self, scan: Scan, pose: Pose2D) -> None:
        self._sensor = pose.compose(self.params.laser_mount)
        self._covariance = np.zeros((3, 3))
        self._noise = NoiseScale(self.params.noise_window)
        self._axes: float | None = None  # the corridors' axes, mod 90 deg (`_fused_walls`)
        fusing = self.params.use_odometry and self.params.fuse
        walls = (self._fused_walls if fusing else self.find_walls)(scan, self._sensor.theta)
        self._keyframe(walls)
        here = (self._sensor.x, self._sensor.y)
        # the map coordinate of each wall seen, with its count of inconsistent scans
        self._anchors = {key: [here[key % 2] + (1.0 if key < 2 else -1.0) * d, 0]
                         for key, d in self._axis_distances(walls, self._sensor.theta).items()}

    # -- the thesis's steps ------------------------------------------------------------
    def relevant_points(self, scan: Scan) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
        """Step 1 (5.1): the scan's points with enough neighbours, in beam order, and their
        beam indices."""
        p: WallDistanceParams = self.params
        pts, beams = scan_points(scan)
        radius = np.maximum(p.neighbour_radius,
                            p.neighbour_beams * abs(scan.angle_increment) * scan.ranges[beams])
        keep = neighbour_counts(pts, radius) >= p.min_neighbours
        return pts[keep], beams[keep]

    def find_walls(self, scan: Scan, heading: float) -> dict[str, Wall]:
        """Steps 1-4: the most appropriate wall of each category found in ``scan``, for a
        sensor heading ``heading`` [rad] in the map frame."""
        pts, beams = self.relevant_points(scan)
        if len(pts) < self.params.min_wall_points:
            return {}
        psi = float(wrap_angle(heading - _HALF_PI * round(heading / _HALF_PI)))
        if abs(psi) < self.params.heading_tolerance:
            candidates = self._parallel_walls(pts, psi)
        elif self.params.search == "nested":
            candidates = self._nested_walls(pts, psi)
        else:
            candidates = self._generated_walls(pts, beams, psi)
        walls = {}
        tolerance = self.params.search_step[1]
        for category, groups in candidates.items():
            # the longest (5.2.2.x.1); a wall's points are in beam order, so its first and
            # last points are its ends
            groups = [g for g in groups if len(g) >= self.params.min_wall_points]
            lengths = [float(np.hypot(*(g[-1] - g[0]))) for g in groups]
            groups = [g for g, n in zip(groups, lengths, strict=True)
                      if n >= self.params.min_wall_length]
            if not groups:
                continue
            if category == "opposite" and self.params.opposite_wall == "most_distant":
                found = [_make_wall(category, g, tolerance) for g in groups]
                walls[category] = max(found, key=lambda w: w.distance)
            else:
                best = int(np.argmax([float(np.hypot(*(g[-1] - g[0]))) for g in groups]))
                walls[category] = _make_wall(category, groups[best], tolerance)
        return walls

    def _parallel_walls(self, pts: NDArray[np.float64], psi: float
                        ) -> dict[str, list[NDArray[np.float64]]]:
        """5.2.2: walls from the slopes between consecutive points. Consecutive points are
        linked when the slope between them passes the category's tests; each run of links
        is a wall."""
        p: WallDistanceParams = self.params
        d = np.diff(pts, axis=0)
        # the slope at each point, toward the first point at least slope_baseline ahead
        arc = np.concatenate(([0.0], np.cumsum(np.hypot(d[:, 0], d[:, 1]))))
        ahead = np.searchsorted(arc, arc[:-1] + p.slope_baseline)
        ahead = np.clip(ahead, np.arange(1, len(pts)), len(pts) - 1)
        chord = pts[ahead] - pts[:-1]
        slope = _wrap_half(np.arctan2(chord[:, 1], chord[:, 0]))
        # opposite walls: slopes near the expected direction, consecutive slopes agreeing,
        # consecutive x values close
        # the slope to the very next point must still be nearer the wall's direction than
        # the perpendicular one (a chord may jump a corner)
        step = _wrap_half(np.arctan2(d[:, 1], d[:, 0]))
        near = np.abs(_wrap_half(slope - (_HALF_PI - psi))) < p.slope_range
        near &= np.abs(_wrap_half(step - (_HALF_PI - psi))) < 0.25 * math.pi
        agree = near[:-1] & near[1:] & (np.abs(_wrap_half(np.diff(slope))) < p.slope_threshold)
        agree_either = np.zeros_like(near)
        agree_either[:-1] |= agree
        agree_either[1:] |= agree
        opposite = agree_either & (np.abs(d[:, 0]) < p.wall_gap)
        # side walls: slopes near the corridor direction, consecutive y values close
        side = (np.abs(_wrap_half(slope + psi)) < p.slope_range) & (np.abs(d[:, 1]) < p.wall_gap)
        side &= np.abs(_wrap_half(step + psi)) < 0.25 * math.pi
        out: dict[str, list[NDArray[np.float64]]] = {c: [] for c in CATEGORIES}
        for links, axis, categories in ((opposite, 0, ("opposite", None)),
                                        (side, 1, ("left", "right"))):  # REP-103: left is +y
            runs = np.array(_runs(links), dtype=np.intp).reshape(-1, 2)
            if len(runs) == 0:
                continue
            first, last = runs[:, 0], runs[:, 1]  # points first..last (inclusive)
            count = last - first + 1
            span = np.hypot(*(pts[last] - pts[first]).T)
            cum = np.concatenate(([0.0], np.cumsum(pts[:, axis])))
            positive = (cum[last + 1] - cum[first]) > 0.0  # the mean x or y is > 0
            for category, side_mask in zip(categories, (positive, ~positive), strict=True):
                ok = side_mask & (count >= p.min_wall_points)
                if category is None or not ok.any():
                    continue
                best = int(np.argmax(np.where(ok, span, -1.0)))  # the longest (5.2.2.x.1)
                out[category].append(pts[first[best] : last[best] + 1])
        return out

    def _generated_walls(self, pts: NDArray[np.float64], beams: NDArray[np.intp], psi: float
                         ) -> dict[str, list[NDArray[np.float64]]]:
        """5.2.3: the line-generation search. For each slope in the range, the points that
        satisfy each k (within the k step, measured perpendicular to the line) are counted
        at once by binning ``k_i = y_i - m x_i`` (`_offset_histogram`); the best line of
        each category is kept, its points cut into walls where more than ``max_beam_gap``
        beams lie between two consecutive ones (a line through points of several walls is
        not a wall)."""
        p: WallDistanceParams = self.params
        angle_step, k_step = p.search_step
        offsets = np.arange(-p.search_range, p.search_range + 0.5 * angle_step, angle_step)
        out: dict[str, list[NDArray[np.float64]]] = {c: [] for c in CATEGORIES}
        x, y = np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1])
        for kind, expected in (("side", -psi), ("opposite", _HALF_PI - psi)):
            phi = expected + offsets  # candidate directions
            cell, base, best = _offset_histogram(x, y, np.sin(phi), np.cos(phi), k_step)
            # normal (-sin phi, cos phi): +y for side walls (offset > 0: left, REP-103), -x
            # for opposite walls (offset < 0: in front)
            sides = (("left", 0), ("right", 1)) if kind == "side" else (("opposite", 1),)
            for category, side in sides:
                row, col, count = best[side].tolist()
                if count < p.min_wall_points:
                    continue
                on_line = cell[row] == col + base
                members, member_beams = pts[on_line], beams[on_line]
                cuts = np.flatnonzero(np.diff(member_beams) > p.max_beam_gap) + 1
                out[category].extend(
                    self._refine(pts, beams, piece, piece_beams, k_step)
                    for piece, piece_beams in zip(np.split(members, cuts),
                                                  np.split(member_beams, cuts), strict=True)
                    if len(piece) >= p.min_wall_points)
        return out

    def _nested_walls(self, pts: NDArray[np.float64], psi: float
                      ) -> dict[str, list[NDArray[np.float64]]]:
        """5.2.3 as the thesis wrote it: nested loops over the slope, the offset and the
        points; every line that ``min_wall_points`` points satisfy (within half the k step)
        is a wall of its category, and the points of the longest one are kept per
        category (all of them, for the opposite wall's "most distant" choice). The offset
        is the line's distance from the robot along its normal rather than its y-axis
        crossing, so the same k step holds for every slope."""
        p: WallDistanceParams = self.params
        angle_step, k_step = p.search_step
        offsets = np.arange(-p.search_range, p.search_range + 0.5 * angle_step, angle_step)
        reach = float(np.max(np.hypot(pts[:, 0], pts[:, 1])))
        n_k = int(2.0 * reach / k_step) + 2
        x, y = np.ascontiguousarray(pts[:, 0]), np.ascontiguousarray(pts[:, 1])
        out: dict[str, list[NDArray[np.float64]]] = {c: [] for c in CATEGORIES}
        for kind, expected in (("side", -psi), ("opposite", _HALF_PI - psi)):
            phi = expected + offsets
            counts, extent = _nested_search(x, y, phi, -reach, k_step, n_k)
            rho = -reach + np.arange(n_k) * k_step
            sides = (("left", rho > 0.0), ("right", rho < 0.0)) if kind == "side" else (
                ("opposite", rho < 0.0),)
            for category, columns in sides:
                ok = (counts >= p.min_wall_points) & columns[None, :]
                ok &= extent >= p.min_wall_length
                if not ok.any():
                    continue
                rows, cols = np.nonzero(ok)
                if category == "opposite" and p.opposite_wall == "most_distant":
                    picks = [(r, c) for r, c in zip(rows, cols, strict=True)
                             if abs(rho[c]) >= np.abs(rho[cols]).max() - 0.5 * k_step]
                else:
                    picks = [np.unravel_index(int(np.argmax(np.where(ok, extent, -1.0))),
                                              ok.shape)]
                for r, c in picks:
                    offset = -np.sin(phi[r]) * x + np.cos(phi[r]) * y
                    out[category].append(pts[np.abs(offset - rho[c]) <= 0.5 * k_step])
        return out

    @staticmethod
    def _refine(pts: NDArray[np.float64], beams: NDArray[np.intp], piece: NDArray[np.float64],
                piece_beams: NDArray[np.intp], tolerance: float) -> NDArray[np.float64]:
        """The points of ``piece``'s beam range within ``tolerance`` [m] of its fitted line:
        the grid cell's band holds only part of a wall whose slope falls between steps."""
        centre, u = fit_line(piece)
        span = (beams >= piece_beams[0]) & (beams <= piece_beams[-1])
        rel = pts[span] - centre
        return pts[span][np.abs(u[0] * rel[:, 1] - u[1] * rel[:, 0]) < tolerance]

    def _fused_walls(self, scan: Scan, heading: float) -> dict[str, Wall]:
        """The fused profile's walls, for a sensor ``heading`` [rad] in the map frame. The
        thesis's map axes are the building's (5.2.1); a log's map frame is the odometry's
        start frame, which need not be aligned with the building, and the estimate's
        heading drifts from it. So the walls are sought for the heading relative to the
        corridors' axes as the walls last found put them (``_axes``), and the side walls
        found (the opposite wall without them) then give the axes. Until walls are first
        found the axes are unknown: the search is tried at offsets of ``2 search_range``
        up to 45 deg (each search covers ``search_range`` either side). Once the axes are
        known, they are not searched for again: in a rectilinear building a wall found
        20-40 deg off the axes is clutter (that search on every wall-less scan: ACES all
        relations 0.236 -> 0.287 m)."""
        p: WallDistanceParams = self.params
        offsets = [0.0]
        if self._axes is None:
            step = 2.0 * p.search_range
            offsets += [sign * k * step for k in range(1, int(0.25 * math.pi // step) + 1)
                        for sign in (1.0, -1.0)]
        axes = self._axes or 0.0
        for offset in offsets:
            relative = heading - axes - offset
            walls = self.find_walls(scan, relative)
            if not walls:
                continue
            sides = [w for c, w in walls.items() if c != "opposite"]
            angles = ([w.angle for w in sides]
                      or [float(_wrap_half(walls["opposite"].angle - _HALF_PI))])
            if max(angles) - min(angles) <= p.slope_range:  # walls agreeing on the axes
                psi = -float(np.average(angles, weights=[w.n_points for w in sides] or [1]))
                assumed = float(wrap_angle(relative - _HALF_PI * round(relative / _HALF_PI)))
                self._axes = float(_wrap_half(2.0 * (axes + offset + assumed - psi))) / 2.0
            return walls
        return {}

    # -- step 5: distances and the pose -------------------------------------------------
    def _axis_categories(self, walls: dict[str, Wall], heading: float) -> dict[int, str]:
        """The wall category seen along each world axis from the robot: 0 +x, 1 +y, 2 -x,
        3 -y."""
        base = round(heading / _HALF_PI)
        turn = {"opposite": 0, "left": 1, "right": -1}
        return {(base + turn[c]) % 4: c for c in walls}

    def _axis_distances(self, walls: dict[str, Wall], heading: float) -> dict[int, float]:
        """Wall distances keyed by the world axis of the wall's direction from the robot:
        0 +x, 1 +y, 2 -x, 3 -y."""
        return {k: walls[c].distance for k, c in self._axis_categories(walls, heading).items()}

    def _carry(self, predicted: Pose2D, odom: Pose2D | None, reason: str,
               **extra: object) -> Estimate:
        self._sensor = predicted
        return self.carry_forward(odom, reason, covariance=self._covariance, **extra)

    def _measurement(self, walls: dict[str, Wall], keys: dict[int, str],
                     measured: list[list[float]], theta: float
                     ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The measured sensor pose components (x, y, theta; nan where not measured) and
        their variances: a wall's distance is known to ``line_sigma^2 + rms^2 / n``, the
        heading from the side walls' directions to `_direction_variance` per wall
        (inverse-variance weighted)."""
        sigma2 = self.params.line_sigma ** 2
        z = np.full(3, np.nan)
        var = np.full(3, UNSEEN_VARIANCE)
        for axis in (0, 1):
            if measured[axis]:
                used = [walls[keys[k]] for k in keys if k % 2 == axis]
                var_d = [sigma2 + w.rms ** 2 / max(w.n_points, 2) for w in used]
                z[axis] = float(np.mean(measured[axis]))
                var[axis] = float(np.mean(var_d)) / len(measured[axis])
        sides = [w for c, w in walls.items() if c != "opposite"] or [walls["opposite"]]
        z[2] = theta
        var[2] = 1.0 / sum(1.0 / _direction_variance(w, self.params.line_sigma, 0.0)
                           for w in sides)
        return z, var

    def _keyframe(self, walls: dict[str, Wall]) -> None:
        """Make the walls just found, at the current sensor pose and covariance, the
        reference of the next fused updates (`FusionParams.keyframe_distance`)."""
        self._kf_walls, self._kf_sensor, self._kf_cov = walls, self._sensor, self._covariance
        self._since, self._since_cov = Pose2D(), np.zeros((3, 3))  # odometry since it

    def _fused_update(self, walls: dict[str, Wall], motion: Pose2D, odom: Pose2D,
                      info: dict[str, object]) -> Estimate:
        """The fused profile: the change of each wall seen in the keyframe and in this scan
        (its distance along its normal and its direction, thesis 5.4) measures the sensor's
        motion since the keyframe, which is fused with the odometry's by their covariances
        (`localizers.fusion.fuse`); no axis assumption is needed for a relative motion."""
        p: WallDistanceParams = self.params
        self._since_cov = propagate(self._since, self._since_cov, motion,
                                    odometry_covariance(motion, p))
        self._since = self._since.compose(motion)
        features = tuple(walls.values())
        previous = self._kf_walls
        # the directions are compared as seen, not turned by the odometry's rotation: after a
        # turn of more than slope_range since the keyframe no wall pairs and the odometry
        # carries the turn. Pairing across it fused more scans, but the laser's rotation in
        # fast turns is its least reliable (all three methods see 4-12 % less than the
        # odometry there): Intel 6.46 -> 6.36 m over all relations, ACES 0.25 -> 0.48 m.
        pairs = [(previous[c], w) for c, w in walls.items() if c in previous
                 and abs(_wrap_half(previous[c].angle - w.angle)) < p.slope_range]
        x_odom = self._since.as_array()
        unobservable: tuple[str, ...] = ()
        if pairs:
            x_laser, laser_info = _wall_increment(pairs, x_odom, p)
            fused = fuse(x_odom, self._since_cov, x_laser, laser_info, p.gate_probability,
                         self._noise.factors)
            self._noise.add(fused.samples)
            info.update(chi2=fused.chi2, dof=fused.dof, noise_factors=tuple(self._noise.factors))
            categories = {w.category for _, w in pairs}
            unobservable = (() if "opposite" in categories and len(categories) > 1 else
                            ("y",) if categories == {"opposite"} else ("x",))
        if not pairs or not fused.accepted:
            reason = ("no wall seen in the keyframe and this scan" if not pairs else
                      f"wall changes inconsistent with odometry (chi2 {fused.chi2:.1f} on "
                      f"{fused.dof} dof)")
            self._covariance = propagate(self._sensor, self._covariance, motion,
                                         odometry_covariance(motion, p))
            self._sensor = self._sensor.compose(motion)
            self._keyframe(walls)
            return self.carry_forward(odom, reason, features=features, info=info,
                                      covariance=self._covariance)
        delta = Pose2D.from_array(fused.x)
        self._covariance = propagate(self._kf_sensor, self._kf_cov, delta, fused.covariance)
        self._sensor = self._kf_sensor.compose(delta)
        if keyframe_reached(delta, p):
            self._keyframe(walls)
        info["delta"] = delta  # the sensor's motion since the keyframe
        return Estimate(pose=self._sensor.compose(p.laser_mount.inverse()), features=features,
                        unobservable=unobservable, info=info, covariance=self._covariance)

    def _update(self, scan: Scan, odom: Pose2D | None) -> Estimate:
        p: WallDistanceParams = self.params
        odom = odom if p.use_odometry else None
        mount = p.laser_mount
        motion = sensor_motion(odom if odom is not None else Pose2D(), mount)
        predicted = self._sensor.compose(motion)
        if odom is not None and p.fuse:
            walls = self._fused_walls(scan, predicted.theta)
            info: dict[str, object] = {"walls": {c: w.distance for c, w in walls.items()}}
            return self._fused_update(walls, motion, odom, info)
        walls = self.find_walls(scan, predicted.theta)
        features = tuple(walls.values())
        info = {"walls": {c: w.distance for c, w in walls.items()}}
        if odom is not None:
            self._covariance = propagate(self._sensor, self._covariance, motion,
                                         odometry_covariance(motion, p))
        if not walls:
            return self._carry(predicted, odom, "no wall found", features=features, info=info)
        # theta from the side walls' slopes (the opposite wall without side walls)
        sides = [w for c, w in walls.items() if c != "opposite"]
        angles = [w.angle for w in sides] or [float(_wrap_half(walls["opposite"].angle - _HALF_PI))]
        if max(angles) - min(angles) > p.slope_range:
            return self._carry(
                predicted, odom, f"side walls not parallel "
                f"({np.degrees(angles).round(1).tolist()} deg): the walls are not aligned "
                "with the map axes", features=features, info=info)
        weights = [w.n_points for w in sides] or [1]
        psi_measured = -float(np.average(angles, weights=weights))
        axis = _HALF_PI * round(predicted.theta / _HALF_PI)
        theta = axis + psi_measured
        if abs(wrap_angle(theta - predicted.theta)) > math.pi / 4:
            return self._carry(predicted, odom, "measured heading more than 45 deg from the "
                               "prediction", features=features, info=info)
        distances = self._axis_distances(walls, theta)
        keys = self._axis_categories(walls, theta)
        here = [predicted.x, predicted.y]
        measured: list[list[float]] = [[], []]
        for key, d in distances.items():
            axis_index, sign = key % 2, (1.0 if key < 2 else -1.0)  # wall at +axis or -axis
            anchor = self._anchors.get(key)
            if anchor is not None:
                position = anchor[0] - sign * d  # the wall's coordinate minus the distance
                if abs(position - here[axis_index]) <= p.max_wall_jump:
                    measured[axis_index].append(position)
                    anchor[1] = 0
                    continue
                anchor[1] += 1
                if anchor[1] < p.wall_change_scans:
                    continue  # an outlier, or a new wall: decided after wall_change_scans
            self._anchors[key] = [here[axis_index] + sign * d, 0]  # a wall seen anew
        keys = {k: c for k, c in keys.items()
                if measured[k % 2] and self._anchors[k][1] == 0}
        z, var = self._measurement(walls, keys, measured, theta)
        info["axis_distances"] = distances
        prior = np.array([predicted.x, predicted.y, predicted.theta])
        rows = [i for i in range(3) if np.isfinite(z[i])]
        state = np.where(np.isfinite(z), z, prior)  # the fused profile returned above
        cov = self._covariance.copy()
        for i in rows:
            cov[i, :] = cov[:, i] = 0.0
            cov[i, i] = var[i]
        self._covariance = cov
        sensor = Pose2D(state[0], state[1], state[2])
        self._sensor = sensor
        robot_axes = ("x", "y") if round(theta / _HALF_PI) % 2 == 0 else ("y", "x")
        unobservable = tuple(robot_axes[i] for i in (0, 1) if not measured[i])
        return Estimate(pose=sensor.compose(mount.inverse()), features=features,
                        unobservable=unobservable, info=info, covariance=self._covariance)
