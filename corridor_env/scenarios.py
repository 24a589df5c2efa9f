"""Scenario library: corridor layouts described in TOML, validated, and sampled per episode.

A scenario file describes free space as a union of shapely shapes (``corridor``: a
polyline buffered to a width with flat ends; ``room``: an axis-aligned rectangle;
``area``: any polygon; ``door``: a rectangle that opens a gap between two of them),
minus ``obstacle`` shapes (boxes, polygons, round pillars). The walls are the boundary of
that free space. ``start``/``goal`` give nominal poses with uniform jitter,
``random_obstacles`` scatters boxes per episode and ``mover`` entries are people walking
along a path. Every random draw uses the generator passed to `Scenario.sample` (the
env's ``np_random``). Errors name the file and the field, e.g.
``straight.toml: corridor[0].width must be > 0``.

Built-in scenarios live in ``corridor_env/scenarios/*.toml``; `load` takes a built-in
name or a path.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import LineString, MultiLineString, Point, Polygon, box
from shapely.geometry.base import BaseGeometry

from corridor_env import certify
from corridor_env.geometry import Pose2D, wrap_angle
from corridor_env.lms200_model import LMS200Config

__all__ = [
    "Scenario",
    "Layout",
    "MoverSpec",
    "RandomObstacles",
    "load",
    "available",
    "from_mapping",
    "with_start_goal",
    "SCENARIO_DIR",
    "DEFAULT_LASERS",
]

SCENARIO_DIR = Path(__file__).with_name("scenarios")

_TOP_KEYS = {"name", "description", "corridor", "room", "area", "door", "obstacle",
             "start", "goal", "random_obstacles", "mover", "laser"}
DEFAULT_LASERS = (Pose2D(*LMS200Config().mount),)
"""One LMS 200 facing forward at the simulated laser's default mount."""


@dataclass(frozen=True)
class MoverSpec:
    """A person walking back and forth along ``path`` (K, 2) [m] at ``speed`` [m/s], as a
    square of side ``size`` [m]. ``phase`` [m] is where along the path it starts (None:
    drawn uniformly per episode)."""

    path: tuple[tuple[float, float], ...]
    speed: float
    size: float
    phase: float | None = None

    @property
    def length(self) -> float:
        """Length of the path [m]."""
        return float(LineString(self.path).length)

    def position(self, distance: float) -> tuple[float, float]:
        """Where the mover is after walking ``distance`` [m] from the path start (it
        turns around at each end)."""
        length = self.length
        s = math.fmod(distance, 2.0 * length)
        if s < 0.0:
            s += 2.0 * length
        if s > length:
            s = 2.0 * length - s
        p = LineString(self.path).interpolate(s)
        return float(p.x), float(p.y)


@dataclass(frozen=True)
class RandomObstacles:
    """``count`` = (min, max) boxes with sides in ``size`` = (min, max) [m], placed inside
    ``region`` = (xmin, ymin, xmax, ymax) [m], wholly in free space and at least
    ``clearance`` [m] from the start and goal."""

    count: tuple[int, int]
    size: tuple[float, float]
    region: tuple[float, float, float, float]
    clearance: float = 1.0


@dataclass(frozen=True)
class Layout:
    """One episode's world: the walls actually present, the start pose and the goal.

    ``certified``: `corridor_env.certify` found the draw solvable for the robot's
    footprint (False only when the check was switched off). ``redraws``: unsolvable draws
    thrown away before this one.
    """

    free_space: BaseGeometry
    walls: MultiLineString
    start: Pose2D
    goal: tuple[float, float]
    movers: tuple[MoverSpec, ...]
    obstacles: tuple[Polygon, ...]
    certified: bool = False
    redraws: int = 0

    def segments(self) -> np.ndarray:
        """The walls as an (M, 4) array of segments [ax, ay, bx, by] [m]."""
        return wall_segments(self.walls)


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: nominal free space, walls (shapely), start and goal.

    ``start_jitter`` = (dx, dy, dtheta) and ``goal_jitter`` = (dx, dy) are uniform
    half-widths [m, rad] of the per-episode draws. ``lasers``: the mounts (x [m], y [m],
    theta [rad] on the robot) of the scenario's LMS 200 scanners, from the file's
    ``[[laser]] mount = [x, y, theta]`` tables (default: one facing forward).
    """

    name: str
    description: str
    source: str
    free_space: BaseGeometry
    walls: MultiLineString
    start: Pose2D
    goal: tuple[float, float]
    start_jitter: tuple[float, float, float] = (0.0, 0.0, 0.0)
    goal_jitter: tuple[float, float] = (0.0, 0.0)
    random_obstacles: RandomObstacles | None = None
    movers: tuple[MoverSpec, ...] = ()
    lasers: tuple[Pose2D, ...] = DEFAULT_LASERS

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the walls [m]."""
        return tuple(float(v) for v in self.walls.bounds)  # type: ignore[return-value]

    def segments(self) -> np.ndarray:
        """The nominal walls as an (M, 4) array [ax, ay, bx, by] [m]."""
        return wall_segments(self.walls)

    def draw_start(self, rng: np.random.Generator | None) -> Pose2D:
        """The nominal start moved by a uniform draw within ``start_jitter`` (None: nominal)."""
        if rng is None or not any(self.start_jitter):
            return self.start
        return self._start_at(rng.uniform(-1.0, 1.0, 3).tolist())  # floats: the same sums

    def draw_goal(self, rng: np.random.Generator | None) -> tuple[float, float]:
        """The nominal goal moved by a uniform draw within ``goal_jitter`` (None: nominal)."""
        if rng is None or not any(self.goal_jitter):
            return self.goal
        return self._goal_at(rng.uniform(-1.0, 1.0, 2).tolist())

    def _start_at(self, u: list[float]) -> Pose2D:
        """The start moved by ``u`` (3 uniforms in [-1, 1)) times ``start_jitter``."""
        jx, jy, jt = self.start_jitter
        # sums of finite numbers: `Pose2D.checked` with the wrap, without the checks of
        # Pose2D(...) (the same pose; measured: 1.0 -> 0.4 us a reset)
        return Pose2D.checked(self.start.x + u[0] * jx, self.start.y + u[1] * jy,
                              wrap_angle(self.start.theta + u[2] * jt))

    def _goal_at(self, u: list[float]) -> tuple[float, float]:
        """The goal moved by ``u`` (2 uniforms in [-1, 1)) times ``goal_jitter``."""
        return (float(self.goal[0]) + u[0] * self.goal_jitter[0],
                float(self.goal[1]) + u[1] * self.goal_jitter[1])

    def sample(
        self,
        rng: np.random.Generator | None,
        start: Pose2D | None = None,
        goal: Sequence[float] | None = None,
        *,
        turning_radius: float = certify.DEFAULT_TURNING_RADIUS,
        half_width: float = certify.DEFAULT_HALF_WIDTH,
        check: bool = True,
    ) -> Layout:
        """Draw one episode's layout with ``rng`` (None: the nominal layout, no draws).

        ``start``/``goal`` override the drawn ones; they must lie in free space. With
        ``check`` the draw is certified solvable for a robot turning in a disc of
        ``turning_radius`` [m] with a body ``2 * half_width`` [m] wide
        (`corridor_env.certify`); an unsolvable draw is redrawn from ``rng`` (the count is
        ``Layout.redraws``), and after ``certify.MAX_REDRAWS`` of them (or at once, when
        nothing is drawn) a ``ValueError`` names the scenario file and the reason.
        """
        region, corridor = self._static(turning_radius, half_width) if check else (None, None)
        # every drawn start and goal of the nominal map lies in one piece of the eroded
        # space: with no people such a draw is solvable, as `certify.certify` would find
        # (profiled: the certification was a fifth of a reset on the straight corridor)
        connected = (check and start is None and goal is None and not self.movers
                     and self._ends_connected(turning_radius, half_width))
        for redraws in range(certify.MAX_REDRAWS + 1):
            layout = self._draw(rng, start, goal, check, redraws)
            if not check or (connected and not layout.obstacles):
                return layout
            free = layout.free_space
            if layout.obstacles:
                space = region.difference(
                    shapely.unary_union(layout.obstacles).buffer(turning_radius, quad_segs=4))
                verdict = certify.certify(free, (layout.start.x, layout.start.y), layout.goal,
                                          layout.movers, turning_radius, half_width, space)
            else:  # the nominal map: its eroded spaces are this scenario's, every episode
                verdict = certify.certify(free, (layout.start.x, layout.start.y), layout.goal,
                                          layout.movers, turning_radius, half_width, region,
                                          corridor)
            if verdict.solvable:
                return layout
            if rng is None:
                break
        tries = 1 if rng is None else certify.MAX_REDRAWS + 1
        raise ValueError(f"{self.source}: no solvable episode in {tries} draw(s): "
                         f"{verdict.reason}")

    def _static(self, radius: float, half_width: float) -> tuple[BaseGeometry, BaseGeometry]:
        """The nominal free space eroded by ``radius`` [m] and by ``half_width`` [m]
        (`certify.eroded`, `certify.straight_drive`), computed once per value: a reset's
        certification reuses them (profiled: the buffers were most of a reset)."""
        cache = self.__dict__.setdefault("_static_cache", {})
        if (radius, half_width) not in cache:
            spaces = (certify.eroded(self.free_space, radius),
                      certify.straight_drive(self.free_space, half_width))
            shapely.prepare(spaces)  # every episode's checks query them
            cache[(radius, half_width)] = spaces
        return cache[(radius, half_width)]

    @functools.cached_property
    def _jitter_boxes(self) -> tuple[BaseGeometry, BaseGeometry]:
        """The rectangles every start and goal draw lands in (`draw_start`, `draw_goal`:
        the nominal point plus a product of a uniform in [-1, 1) and the half-width, so
        never past the corner sums), grown by 1e-6 m against shapely's rounding."""
        (x, y), (jx, jy) = (self.start.x, self.start.y), self.start_jitter[:2]
        (gx, gy), (kx, ky) = self.goal, self.goal_jitter
        return (box(x - jx, y - jy, x + jx, y + jy).buffer(1e-6),
                box(gx - kx, gy - ky, gx + kx, gy + ky).buffer(1e-6))

    @functools.cached_property
    def _draws_free(self) -> bool:
        """Whether every drawn start and goal lies in free space (both `_jitter_boxes` in
        it), so that a draw needs no check of its own. Prepares the free space for the
        checks that remain (given ends, random boxes)."""
        shapely.prepare(self.free_space)
        return all(self.free_space.contains(b) for b in self._jitter_boxes)

    def _ends_connected(self, radius: float, half_width: float) -> bool:
        """Whether both `_jitter_boxes` lie in one piece of the nominal free space eroded
        by ``radius`` [m] (`_static`), so that `certify.certify` finds every drawn start
        and goal of the nominal map connected (each stands inside that piece, and only in
        it). False for radii `certify.certify` rejects (it names them)."""
        if not (radius > 0 and half_width > 0 and self._draws_free):
            return False
        cache = self.__dict__.setdefault("_connected_cache", {})
        if (radius, half_width) not in cache:
            region = self._static(radius, half_width)[0]
            cache[(radius, half_width)] = any(
                all(piece.contains(b) for b in self._jitter_boxes)
                for piece in getattr(region, "geoms", [region]))
        return cache[(radius, half_width)]

    def _draw(self, rng: np.random.Generator | None, start: Pose2D | None,
              goal: Sequence[float] | None, certified: bool = False, redraws: int = 0) -> Layout:
        """One draw of start, goal, random boxes and movers' phases (labelled
        ``certified`` after ``redraws``: `sample` keeps it only once it is certified)."""
        drawn = start is None and goal is None
        if drawn and rng is not None and any(self.start_jitter) and any(self.goal_jitter):
            # the five uniforms draw_start and draw_goal take in turn, in one call (the
            # same numbers: the generator's doubles in order; measured: 1.2 us a reset less)
            u = rng.uniform(-1.0, 1.0, 5).tolist()
            start, goal = self._start_at(u), self._goal_at(u[3:])
        else:
            start = self.draw_start(rng) if start is None else start
            goal = self.draw_goal(rng) if goal is None else _point(goal, "goal")
        free = self.free_space
        if not (self._draws_free and drawn):  # a drawn start and goal are in free space
            inside = shapely.contains_xy(free, (start.x, goal[0]), (start.y, goal[1]))  # no Points
            for what, (x, y), ok in (("start", (start.x, start.y), inside[0]),
                                     ("goal", goal, inside[1])):
                if not ok:
                    raise ValueError(f"scenario {self.name!r}: {what} ({x:.3f}, {y:.3f}) is not in free space")
        obstacles: list[Polygon] = []
        if rng is not None and self.random_obstacles is not None:
            obstacles = _place_boxes(self.random_obstacles, free, start, goal, rng)
            if obstacles:
                free = free.difference(shapely.unary_union(obstacles))
        movers = tuple(
            MoverSpec(m.path, m.speed, m.size,
                      m.phase if m.phase is not None or rng is None else
                      float(rng.uniform(0.0, 2.0 * m.length)))
            for m in self.movers
        )
        walls = self.walls if not obstacles else _boundary(free)  # a map's walls: its occupied cells
        return Layout(free, walls, start, goal, movers, tuple(obstacles), certified, redraws)


def wall_segments(walls: BaseGeometry) -> np.ndarray:
    """All straight pieces of a (multi)line geometry as an (M, 4) array [m]."""
    rows = []
    for line in getattr(walls, "geoms", [walls]):
        c = np.asarray(line.coords, dtype=np.float64)
        if len(c) >= 2:
            rows.append(np.hstack([c[:-1], c[1:]]))
    if not rows:
        return np.zeros((0, 4))
    segs = np.vstack(rows)
    keep = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]) > 1e-9
    return np.ascontiguousarray(segs[keep])


def _boundary(free: BaseGeometry) -> MultiLineString:
    b = shapely.line_merge(free.boundary) if not free.is_empty else MultiLineString()
    if isinstance(b, LineString):
        return MultiLineString([b])
    return b


def _place_boxes(spec: RandomObstacles, free: BaseGeometry, start: Pose2D,
                 goal: tuple[float, float], rng: np.random.Generator) -> list[Polygon]:
    n = int(rng.integers(spec.count[0], spec.count[1] + 1))
    keep_clear = shapely.unary_union(
        [Point(start.x, start.y).buffer(spec.clearance), Point(*goal).buffer(spec.clearance)]
    )
    xmin, ymin, xmax, ymax = spec.region
    placed: list[Polygon] = []
    for _ in range(20 * n):  # bounded rejection sampling
        if len(placed) == n:
            break
        w, h = rng.uniform(spec.size[0], spec.size[1], 2)
        cx, cy = rng.uniform(xmin, xmax), rng.uniform(ymin, ymax)
        angle = rng.uniform(0.0, math.pi)
        cand = shapely.affinity.rotate(box(cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2),
                                       angle, use_radians=True)
        if free.contains(cand) and not cand.intersects(keep_clear) and not any(
            cand.intersects(p) for p in placed
        ):
            placed.append(cand)
    return placed


# -- reading -------------------------------------------------------------------------------

class _Reader:
    """Field access with errors that name the file and the field."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, field: str, message: str) -> ValueError:
        return ValueError(f"{self.source}: {field} {message}")

    def table(self, data: Any, field: str) -> Mapping[str, Any]:
        if not isinstance(data, Mapping):
            raise self.fail(field, f"must be a table, got {type(data).__name__}")
        return data

    def tables(self, data: Mapping[str, Any], key: str) -> list[Mapping[str, Any]]:
        value = data.get(key, [])
        if isinstance(value, Mapping):
            value = [value]
        if not isinstance(value, list):
            raise self.fail(key, "must be an array of tables ([[" + key + "]])")
        return [self.table(v, f"{key}[{i}]") for i, v in enumerate(value)]

    def keys(self, data: Mapping[str, Any], field: str, allowed: set[str]) -> None:
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise self.fail(field, f"has unknown key(s) {', '.join(unknown)}; "
                                   f"allowed: {', '.join(sorted(allowed))}")

    def number(self, data: Mapping[str, Any], key: str, field: str, default: Any = None,
               positive: bool = False, non_negative: bool = False) -> float:
        if key not in data:
            if default is None:
                raise self.fail(f"{field}.{key}", "is missing")
            return float(default)
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise self.fail(f"{field}.{key}", f"must be a finite number, got {value!r}")
        if positive and value <= 0:
            raise self.fail(f"{field}.{key}", f"must be > 0, got {value!r}")
        if non_negative and value < 0:
            raise self.fail(f"{field}.{key}", f"must be >= 0, got {value!r}")
        return float(value)

    def vector(self, data: Mapping[str, Any], key: str, field: str, n: int,
               default: Any = None, non_negative: bool = False) -> tuple[float, ...]:
        if key not in data:
            if default is None:
                raise self.fail(f"{field}.{key}", "is missing")
            return tuple(default)
        value = data[key]
        if not isinstance(value, list) or len(value) != n:
            raise self.fail(f"{field}.{key}", f"must be a list of {n} numbers, got {value!r}")
        out = []
        for i, v in enumerate(value):
            out.append(self.number({"v": v}, "v", f"{field}.{key}[{i}]",
                                   non_negative=non_negative))
        return tuple(out)

    def points(self, data: Mapping[str, Any], key: str, field: str, min_len: int) -> list:
        value = data.get(key)
        if not isinstance(value, list) or len(value) < min_len:
            raise self.fail(f"{field}.{key}", f"must be a list of at least {min_len} [x, y] points")
        return [self.vector({"p": p}, "p", f"{field}.{key}[{i}]", 2) for i, p in enumerate(value)]


def _point(value: Sequence[float], what: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a pair of numbers (x, y) [m], got {value!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"{what} must be finite, got {value!r}")
    return x, y


def _valid_polygon(r: _Reader, geom: BaseGeometry, field: str) -> BaseGeometry:
    if geom.is_empty or not geom.is_valid or geom.area <= 0.0:
        raise r.fail(field, "does not describe a valid polygon of positive area")
    return geom


def _shape(r: _Reader, t: Mapping[str, Any], field: str, kind: str) -> BaseGeometry:
    """One free-space or obstacle shape of the given table kind."""
    if kind == "corridor":
        r.keys(t, field, {"path", "width"})
        pts = r.points(t, "path", field, 2)
        width = r.number(t, "width", field, positive=True)
        geom = LineString(pts).buffer(width / 2.0, cap_style="flat", join_style="mitre")
    elif kind in ("room", "door"):
        r.keys(t, field, {"min", "max"})
        lo = r.vector(t, "min", field, 2)
        hi = r.vector(t, "max", field, 2)
        if not (hi[0] > lo[0] and hi[1] > lo[1]):
            raise r.fail(f"{field}.max", f"must exceed {field}.min in x and y, got {hi} <= {lo}")
        geom = box(lo[0], lo[1], hi[0], hi[1])
    elif kind == "area":
        r.keys(t, field, {"polygon"})
        geom = Polygon(r.points(t, "polygon", field, 3))
    else:  # obstacle
        r.keys(t, field, {"shape", "center", "size", "angle", "radius", "polygon"})
        shape = t.get("shape", "box")
        if shape == "box":
            r.keys(t, field, {"shape", "center", "size", "angle"})
            cx, cy = r.vector(t, "center", field, 2)
            w, h = r.vector(t, "size", field, 2)
            if w <= 0 or h <= 0:
                raise r.fail(f"{field}.size", f"must be positive, got {[w, h]}")
            angle = r.number(t, "angle", field, default=0.0)
            geom = shapely.affinity.rotate(box(cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2),
                                           angle, use_radians=True)
        elif shape == "pillar":
            r.keys(t, field, {"shape", "center", "radius"})
            cx, cy = r.vector(t, "center", field, 2)
            radius = r.number(t, "radius", field, positive=True)
            geom = Point(cx, cy).buffer(radius, quad_segs=3)  # a 12-sided column
        elif shape == "polygon":
            r.keys(t, field, {"shape", "polygon"})
            geom = Polygon(r.points(t, "polygon", field, 3))
        else:
            raise r.fail(f"{field}.shape", f"must be 'box', 'pillar' or 'polygon', got {shape!r}")
    return _valid_polygon(r, geom, field)


def from_mapping(data: Mapping[str, Any], source: str = "<scenario>") -> Scenario:
    """Validate a parsed scenario table; ``source`` names it in errors."""
    r = _Reader(source)
    data = r.table(data, "scenario")
    r.keys(data, "scenario", _TOP_KEYS)
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str) or not name:
        raise r.fail("name", f"must be a non-empty string, got {name!r}")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise r.fail("description", "must be a string")
    pieces = [
        _shape(r, t, f"{kind}[{i}]", kind)
        for kind in ("corridor", "room", "area", "door")
        for i, t in enumerate(r.tables(data, kind))
    ]
    if not pieces:
        raise r.fail("scenario", "needs at least one corridor, room or area")
    free = shapely.unary_union(pieces)
    obstacles = [_shape(r, t, f"obstacle[{i}]", "obstacle")
                 for i, t in enumerate(r.tables(data, "obstacle"))]
    if obstacles:
        free = free.difference(shapely.unary_union(obstacles))
    free = shapely.set_precision(free, 1e-9)

    st = r.table(data.get("start"), "start")
    r.keys(st, "start", {"pose", "jitter"})
    sx, sy, sth = r.vector(st, "pose", "start", 3)
    start_jitter = r.vector(st, "jitter", "start", 3, default=(0.0, 0.0, 0.0), non_negative=True)
    gt = r.table(data.get("goal"), "goal")
    r.keys(gt, "goal", {"position", "jitter"})
    goal = r.vector(gt, "position", "goal", 2)
    goal_jitter = r.vector(gt, "jitter", "goal", 2, default=(0.0, 0.0), non_negative=True)
    for field, (x, y), (jx, jy) in (("start", (sx, sy), start_jitter[:2]),
                                   ("goal", goal, goal_jitter)):
        if not free.contains(box(x - jx, y - jy, x + jx, y + jy).buffer(1e-6)):
            raise r.fail(field, f"at ({x}, {y}) with jitter ({jx}, {jy}) is not inside free space")

    random_obstacles = None
    if "random_obstacles" in data:
        ro = r.table(data["random_obstacles"], "random_obstacles")
        r.keys(ro, "random_obstacles", {"count", "size", "region", "clearance"})
        lo_n, hi_n = r.vector(ro, "count", "random_obstacles", 2, non_negative=True)
        if lo_n != int(lo_n) or hi_n != int(hi_n) or hi_n < lo_n:
            raise r.fail("random_obstacles.count", f"must be integers [min, max], got {[lo_n, hi_n]}")
        size = r.vector(ro, "size", "random_obstacles", 2)
        if not 0 < size[0] <= size[1]:
            raise r.fail("random_obstacles.size", f"must be 0 < min <= max, got {list(size)}")
        region = r.vector(ro, "region", "random_obstacles", 4)
        if not (region[2] > region[0] and region[3] > region[1]):
            raise r.fail("random_obstacles.region", "must be [xmin, ymin, xmax, ymax] with max > min")
        clearance = r.number(ro, "clearance", "random_obstacles", default=1.0, non_negative=True)
        random_obstacles = RandomObstacles((int(lo_n), int(hi_n)), size, region, clearance)  # type: ignore[arg-type]

    movers = []
    for i, t in enumerate(r.tables(data, "mover")):
        field = f"mover[{i}]"
        r.keys(t, field, {"path", "speed", "size", "phase"})
        path = r.points(t, "path", field, 2)
        if LineString(path).length <= 0:
            raise r.fail(f"{field}.path", "must have positive length")
        speed = r.number(t, "speed", field, default=1.0, non_negative=True)
        size = r.number(t, "size", field, default=0.4, positive=True)
        phase = r.number(t, "phase", field, non_negative=True) if "phase" in t else None
        movers.append(MoverSpec(tuple(path), speed, size, phase))  # type: ignore[arg-type]

    lasers = []
    for i, t in enumerate(r.tables(data, "laser")):
        r.keys(t, f"laser[{i}]", {"mount"})
        lasers.append(Pose2D(*r.vector(t, "mount", f"laser[{i}]", 3)))

    return Scenario(
        name=name, description=description, source=source, free_space=free,
        walls=_boundary(free), start=Pose2D(sx, sy, sth), goal=goal,  # type: ignore[arg-type]
        start_jitter=start_jitter, goal_jitter=goal_jitter,  # type: ignore[arg-type]
        random_obstacles=random_obstacles, movers=tuple(movers), lasers=tuple(lasers) or DEFAULT_LASERS,
    )


def available() -> list[str]:
    """Names of the built-in scenarios."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def load(spec: str | Path | Scenario) -> Scenario:
    """A built-in scenario by name, a TOML file by path, a ROS ``map_server`` map by the
    path of its YAML (`corridor_env.map_scenario.from_map`: start and goal chosen in its
    free space unless given, see `with_start_goal`), or a `Scenario` as is."""
    if isinstance(spec, Scenario):
        return spec
    if not isinstance(spec, str | Path):
        raise ValueError(f"scenario must be a name, a path or a Scenario, got {type(spec).__name__}")
    path = Path(spec)
    if path.suffix in (".yaml", ".yml"):
        from corridor_env.map_scenario import from_map

        return from_map(path)
    if path.suffix != ".toml":
        builtin = SCENARIO_DIR / f"{spec}.toml"
        if not builtin.is_file():
            raise ValueError(f"unknown scenario {str(spec)!r}; built-in: {', '.join(available())}"
                             " (or give a path to a .toml file or a map_server .yaml map)")
        path = builtin
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"{path}: cannot read scenario file ({exc.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: invalid TOML: {exc}") from None
    return from_mapping(data, source=str(path.name if path.parent == SCENARIO_DIR else path))


def with_start_goal(scenario: Scenario, start: Any = None, goal: Any = None) -> Scenario:
    """``scenario`` with a fixed start pose ((x, y, theta) or `Pose2D`, world frame) and/or
    goal ((x, y)), without jitter; each must lie in its free space."""
    changes: dict[str, Any] = {}
    if start is not None:
        s = start if isinstance(start, Pose2D) else Pose2D(*_vector3(start, "start"))
        changes |= {"start": s, "start_jitter": (0.0, 0.0, 0.0)}
    if goal is not None:
        changes |= {"goal": _point(goal, "goal"), "goal_jitter": (0.0, 0.0)}
    for field in ("start", "goal"):
        if field in changes:
            v = changes[field]
            x, y = (v.x, v.y) if isinstance(v, Pose2D) else v
            if not scenario.free_space.contains(Point(x, y)):
                raise ValueError(f"{scenario.source}: {field} ({x}, {y}) is not in free space")
    return dataclasses.replace(scenario, **changes) if changes else scenario


def _vector3(value: Any, what: str) -> tuple[float, float, float]:
    try:
        x, y, t = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be (x, y, theta), got {value!r}") from None
    return x, y, t


def build_parser() -> Any:
    """The ``python -m corridor_env.scenarios`` command line."""
    from corridor_env.cli import ArgumentParser, add_version

    parser = ArgumentParser(prog="python -m corridor_env.scenarios",
                            description="The scenario library: list it, export as maps.")
    add_version(parser)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    sub.add_parser("list", help="the built-in scenarios")
    ex = sub.add_parser("export", help="write a scenario as a map_server map (image + YAML)")
    ex.add_argument("scenario", metavar="NAME", help="a built-in name or a .toml/.yaml path")
    ex.add_argument("--out", type=Path, required=True, metavar="DIR",
                    help="folder for NAME.yaml and its image (or a .yaml path)")
    ex.add_argument("--resolution", type=float, default=0.05, metavar="M",
                    help="cell size [m] (default: %(default)s)")
    ex.add_argument("--format", choices=("pgm", "png"), default="pgm", help="image format")
    ex.add_argument("--overwrite", action="store_true", help="replace existing files")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m corridor_env.scenarios {list,export}``: list the built-in scenarios, or
    write one (or a TOML file) as a ROS map_server map (PGM/PNG + YAML)."""
    from corridor_env.cli import run_cli

    args = build_parser().parse_args(argv)

    def work() -> int:
        if args.command == "list":
            print("\n".join(available()))
            return 0
        from corridor_env.map_scenario import export_map

        if not (math.isfinite(args.resolution) and args.resolution > 0):
            raise ValueError(f"--resolution must be > 0, got {args.resolution}")
        sc = load(args.scenario)
        path = export_map(sc, args.out, resolution=args.resolution, image_format=args.format,
                          overwrite=args.overwrite)
        print(f"{sc.name} -> {path}")
        return 0

    return run_cli("python -m corridor_env.scenarios", work)


if __name__ == "__main__":
    import sys

    sys.exit(main())
