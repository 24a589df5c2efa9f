"""The dynamic window approach (Fox, Burgard and Thrun 1997), on a wavefront global path.

Every control step:

1. **Global path.** The wavefront layer (`planners.wavefront`: an occupancy grid from
   every scanner's returns, a navigation function to the goal, here a weighted A* that
   settles every cell within a few metres of cost around the robot) gives each cell its
   cost-to-go; it is replanned every ``replan_every`` calls or when the robot's cell is
   cut off. Its impassable band is half the robot's body width (plus ``safety_margin``),
   not the turning disc: the exact footprint test below decides what fits. Gaps
   narrower than ``2 * narrow_clearance`` cost more (an office door is taken only when
   no wide way is much longer), the current path is kept unless a new one is
   ``commitment`` cheaper (unseen space counts as free, so routes of equal cost swap as
   the scans reveal more), and the grid is *sticky*: walls fade under grazing beams
   instead of vanishing, people's cells are freed at once (`planners.occupancy`).
2. **People.** Returns not on settled cells are clustered and tracked frame to frame
   (`planners.tracking`); a track starts only from returns that *moved in*, where the
   scans of a few steps before saw through (scan differencing: the face of a wall or
   box that comes into view as the robot moves slides along like a walker, but stands
   where the earlier beams ended), and counts as a person only while it keeps moving
   in. Each walking person is predicted at its observed velocity over the horizon, its
   returns stay obstacle points where it is now, and they are taken out of the grid
   (a person in a gap does not close it for the global path, and one walking
   alongside leaves no wall of its flank's cells).
3. **Dynamic window.** Wheel-speed pairs (left, right) are sampled, ``samples`` per
   wheel, within what the wheels reach in one control period from the last command
   (``max_wheel_accel * dt`` of the body) and the motor limit, with the forward speed at
   most ``max_speed`` and at least ``-max_reverse``.
4. **Rollouts.** Each pair is held for ``horizon`` [s] (an arc), checked every ``dt``
   against the obstacle points (every scanner's returns, the settled returns
   remembered where no scanner sees now, and the grid's remembered walls within reach)
   with the robot's box footprint, and against the predicted people (also
   while the robot would stand at the arc's end, up to ``people_horizon``).
   A pair is *admissible* (Fox et al.) when the robot, after one period at that speed,
   can still brake to a stop at ``max_wheel_accel`` along its arc without touching an
   obstacle (``safety_margin``) or a predicted person (``people_margin``).
5. **Score** of an admissible pair, weights ``w_*``: progress (the fall of the
   cost-to-go along the arc, per metre the arc could run at ``max_speed``, at most 1:
   in a narrow gap's costly cells the cost-to-go falls faster than the robot moves),
   heading
   (the end heading against the direction to the path point ``heading_lookahead`` [m]
   ahead), clearance to the obstacle points (capped at ``clearance_cap`` [m]) and to the
   predicted people (``people_cap`` [m]), and speed; an arc that would touch an
   obstacle within the horizon if held scores up to ``collision_penalty`` less, the
   sooner the more, one that meets a predicted person (while moving or standing at its
   end) up to ``people_penalty`` less, falling linearly to 0 for a meeting at
   ``people_horizon`` (time to step aside later), except where the arc ends in a gap
   narrower than ``2 * narrow_clearance``: there a meeting costs the full penalty,
   however late, since neither can step aside. Progress counts only up to the contact.
   The best pair is sent as the command's ``wheels``.

When no pair is admissible: if some pairs only meet a predicted person, the robot
*yields* with the one that keeps farthest from the predicted people (and clear of the
obstacles); otherwise it *rotates to free*
(turning in place toward the most open direction of the scans) or, if even that
touches something, *recovers* by backing away along the pair that gains the most
clearance. After ``max_blocked`` such calls in a row, or with no progress over
``progress_window`` calls, it reports ``stuck`` with the reason.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from numba import njit
from scipy.spatial import cKDTree

from corridor_env.config import require_non_negative, require_positive, require_range
from corridor_env.geometry import Pose2D, Scan
from corridor_env.platform import Body
from planners.base import Command, require_count
from planners.tracking import PeopleTracker, Track, seen_through
from planners.wavefront import WavefrontParams, WavefrontPlanner

__all__ = ["DwaParams", "DwaPlanner", "rollouts"]

_STATIC_MIN, _STATIC_HIT, _PEOPLE_MIN, _PEOPLE_HIT, _NAV_MIN, _END_X, _END_Y, _END_TH, \
    _BRAKE_STATIC, _BRAKE_PEOPLE = range(10)
_VOXEL = 0.05  # [m] obstacle points are thinned to one per square of this side
_CONFIRM = 3  # frames a cluster must be tracked before it counts as a person
_NAV_SLACK = 2.5  # [m] cost-to-go settled around the robot (beyond what a rollout reaches)
_NAV_WEIGHT = 1.5  # heuristic weight of the global A* (its path is at most 1.5 x the best)
_SETTLED = 5  # [steps] a cell hit this many steps in a row is a wall, box or someone standing
_WALL_GAP = 0.2  # [m] a person's returns lie at least this far from every explained return
_WALKING = 0.45  # [m/s] a slower track is left to the obstacle points
_STALLED = 0.05  # [m] an arc whose cost-to-go falls less than this gets nowhere
_TURN_AHEAD = 0.6  # [m] the stretch of path a stalled robot turns toward
_ALIGNED = 0.35  # [rad] heading this near the path's direction: turning does not help
_DIFFERENCE = 3  # [steps] returns are compared with the scans this many steps before
_MOVED = 0.1  # [m] a return this much nearer than the earlier beam's moved in (LMS noise
# and per-beam offsets stay below; a person at 0.45 m/s or more covers it in 3 steps)


def _thin(points: np.ndarray) -> np.ndarray:
    """The first point (in order) of each ``_VOXEL`` square the points (N, 2) [m] fall in."""
    if len(points) == 0:
        return points.reshape(0, 2)
    cells = np.floor(points / _VOXEL).astype(np.int64)
    key = (cells[:, 0] << 32) + (cells[:, 1] & 0xFFFFFFFF)
    _, first = np.unique(key, return_index=True)
    return points[np.sort(first)]


@njit(cache=True)
def _box_distance(px, py, c, s, hx, hy, qx, qy):
    """Distance [m] from point q to the box of half sides (hx, hy) at (px, py) with
    heading cosine/sine (c, s); negative inside (the penetration depth)."""
    dx, dy = qx - px, qy - py
    lx, ly = abs(c * dx + s * dy), abs(-s * dx + c * dy)
    ex, ey = lx - hx, ly - hy
    if ex <= 0.0 and ey <= 0.0:
        return max(ex, ey)
    return math.sqrt(max(ex, 0.0) ** 2 + max(ey, 0.0) ** 2)


@njit(cache=True)
def _nav_at(nav, ox, oy, res, x, y):
    """Bilinear cost-to-go [m] at (x, y) over the finite corners; inf if none is."""
    ny, nx = nav.shape
    fx, fy = (x - ox) / res - 0.5, (y - oy) / res - 0.5
    c0, r0 = int(math.floor(fx)), int(math.floor(fy))
    tx, ty = fx - c0, fy - r0
    total, weight = 0.0, 0.0
    for dr in range(2):
        for dc in range(2):
            r, c = r0 + dr, c0 + dc
            if 0 <= r < ny and 0 <= c < nx and math.isfinite(nav[r, c]):
                w = (tx if dc else 1.0 - tx) * (ty if dr else 1.0 - ty) + 1e-9
                total += w * nav[r, c]
                weight += w
    return total / weight * res if weight > 0.0 else math.inf


@njit(cache=True)
def _clear(px, py, th, t, points, hx, hy, people, pvel, prad):
    """(static clearance, people clearance) [m] of the box at (px, py, th) at time t."""
    c, s = math.cos(th), math.sin(th)
    ds, dp = np.inf, np.inf
    for i in range(points.shape[0]):
        d = _box_distance(px, py, c, s, hx, hy, points[i, 0], points[i, 1])
        if d < ds:
            ds = d
    for j in range(people.shape[0]):
        d = _box_distance(px, py, c, s, hx, hy, people[j, 0] + pvel[j, 0] * t,
                          people[j, 1] + pvel[j, 1] * t) - prad[j]
        if d < dp:
            dp = d
    return ds, dp


@njit(cache=True)
def rollouts(x, y, th, left, right, track, dt, steps, linger, accel, points, hx, hy, people,
             pvel, prad, nav, ox, oy, res, margin, people_margin):
    """Roll every wheel pair (left[k], right[k]) [m/s] out from pose (x, y, th).

    Returns (K, 10): the least static and people clearance [m] over ``steps`` periods of
    ``dt`` [s] at constant speed, the first step that comes within ``margin`` /
    ``people_margin`` (``linger + 1``: none; for the people the robot then stands at
    the arc's end until step ``linger``), the least cost-to-go [m] along the arc up to
    that contact, the
    end pose, and whether the braking manoeuvre (one period at the pair, then both
    wheels slowed at ``accel`` [m/s^2] to a stop) stays clear of the obstacles (1/0) and
    of the people (1/0). ``points`` (N, 2) obstacle points, ``people`` (P, 2) with
    velocities ``pvel`` and radii ``prad``; ``nav`` the cost-to-go grid [cells]."""
    k_n = left.shape[0]
    out = np.empty((k_n, 10))
    for k in range(k_n):
        v, w = 0.5 * (left[k] + right[k]), (right[k] - left[k]) / track
        px, py, pth = x, y, th
        smin, pmin, shit, phit = np.inf, np.inf, steps + 1.0, linger + 1.0
        nmin = _nav_at(nav, ox, oy, res, px, py)
        for i in range(1, steps + 1):
            px += v * dt * math.cos(pth + 0.5 * w * dt)
            py += v * dt * math.sin(pth + 0.5 * w * dt)
            pth += w * dt
            ds, dp = _clear(px, py, pth, i * dt, points, hx, hy, people, pvel, prad)
            smin, pmin = min(smin, ds), min(pmin, dp)
            if ds < margin and shit > steps:
                shit = i
            if dp < people_margin and phit > linger:
                phit = i
            if shit > steps and phit > linger:  # progress counts up to the first contact
                nmin = min(nmin, _nav_at(nav, ox, oy, res, px, py))
        # then standing at the end: does someone walk into where the robot stopped?
        c, s_ = math.cos(pth), math.sin(pth)
        for i in range(steps + 1, linger + 1):
            for j in range(people.shape[0]):
                d = _box_distance(px, py, c, s_, hx, hy, people[j, 0] + pvel[j, 0] * i * dt,
                                  people[j, 1] + pvel[j, 1] * i * dt) - prad[j]
                pmin = min(pmin, d)
                if d < people_margin and phit > i:
                    phit = i
        out[k, 0], out[k, 1], out[k, 2], out[k, 3], out[k, 4] = smin, shit, pmin, phit, nmin
        out[k, 5], out[k, 6], out[k, 7] = px, py, pth
        # braking: one period at the pair, then slow both wheels proportionally
        bx, by, bth = x, y, th
        top = max(abs(left[k]), abs(right[k]))
        scale, t = 1.0, 0.0
        ok_s, ok_p = 1.0, 1.0
        while scale > 0.0:
            bv, bw = v * scale, w * scale
            bx += bv * dt * math.cos(bth + 0.5 * bw * dt)
            by += bv * dt * math.sin(bth + 0.5 * bw * dt)
            bth += bw * dt
            t += dt
            ds, dp = _clear(bx, by, bth, t, points, hx, hy, people, pvel, prad)
            if ds < margin:
                ok_s = 0.0
            if dp < people_margin:
                ok_p = 0.0
            if top <= 0.0:
                break
            scale = max(0.0, scale - accel * dt / top)
        # a robot standing still that a person walks into is not the robot's doing
        if ok_p == 0.0 and top == 0.0:
            ok_p = 1.0
        out[k, 8], out[k, 9] = ok_s, ok_p
    return out


@dataclass(frozen=True)
class DwaParams(WavefrontParams):
    """Dynamic-window parameters (SI units) on top of the wavefront's; see the module
    docstring. ``body``: the robot's footprint, track width, wheel limits and control
    period (the platform's `Body`; the loop passes it, the `Controller` applies the same
    limits). ``samples``: wheel speeds per wheel in the window. ``horizon`` [s]; after
    it the robot is taken to stand at the arc's end until ``people_horizon`` [s], so it
    does not stop where a person will walk.
    ``max_reverse`` [m/s]: the fastest backward speed (0 when no scanner faces backward:
    the robot does not reverse into what it cannot see). ``people_margin`` [m]: the gap
    kept to a predicted person. ``reach`` [m]: remembered wall cells this near are
    obstacle points too. ``max_blocked`` [calls]: calls in a row without an admissible
    pair before ``stuck``."""

    max_speed: float = 0.6
    resolution: float = 0.2
    replan_every: int = 10
    margin: float = 8.0
    body: Body = Body()
    samples: int = 7
    horizon: float = 2.0
    people_horizon: float = 4.0
    max_reverse: float = 0.3
    people_margin: float = 0.15
    safety_margin: float = 0.04
    reach: float = 2.5
    w_progress: float = 1.0
    w_heading: float = 0.3
    w_clearance: float = 0.4
    w_people: float = 0.6
    w_speed: float = 0.15
    clearance_cap: float = 0.4
    people_cap: float = 1.2
    collision_penalty: float = 1.0
    people_penalty: float = 2.0
    heading_lookahead: float = 1.5
    max_blocked: int = 150
    track_range: float = 6.0
    commitment: float = 0.25
    narrow_clearance: float = 0.5
    narrow_weight: float = 20.0
    commitment_width: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.body, Body):
            raise ValueError(f"DwaParams.body must be a corridor_env.platform.Body, got {self.body!r}")
        require_positive(self, "horizon", "people_horizon", "commitment_width", "people_margin", "reach", "clearance_cap", "track_range",
                         "people_cap", "heading_lookahead")
        require_non_negative(self, "narrow_clearance", "narrow_weight", "max_reverse", "w_progress", "w_heading", "w_clearance",
                             "w_people", "w_speed", "collision_penalty", "people_penalty")
        require_count(self, "samples", "max_blocked")
        require_range(self, "commitment", 0.0, 0.9)


class DwaPlanner(WavefrontPlanner):
    """Chooses wheel speeds in the dynamic window by rollouts on a wavefront global path."""

    name = "dwa"
    Params = DwaParams

    def __init__(self, **params: object) -> None:
        super().__init__(**params)
        p = self.params
        self._inflation = 0.5 * p.body.width + p.safety_margin
        # A weighted A* (bounded suboptimality) that settles every cell within _NAV_SLACK of
        # cost around the robot: the cells the rollouts end in hold their cost-to-go.
        self._slack_m, self._weight = _NAV_SLACK, _NAV_WEIGHT
        self._moving_layer = False  # people are the rollouts' business, not the grid's
        self._sticky_walls = True  # walls fade instead of vanishing under grazing beams
        self.tracker = PeopleTracker()
        self._wheels = (0.0, 0.0)
        self._blocked = 0
        self._unexplained = np.zeros((0, 2))
        self._moved_in = np.zeros(0, dtype=bool)  # which of them lie where earlier scans saw through
        self._earlier: deque = deque(maxlen=_DIFFERENCE)  # the last steps' (sensor, scan) pairs
        self._memory = np.zeros((0, 2))  # settled returns [m], world frame
        # no scanner facing backward: what lies behind is unseen, so no reversing into it
        self._max_reverse = p.max_reverse if any(math.cos(m.theta) < 0.0 for m in p.laser_mounts) \
            else 0.0

    def _reset(self) -> None:
        super()._reset()
        self.tracker.reset()
        self._earlier.clear()
        self._memory = np.zeros((0, 2))
        self._wheels = (0.0, 0.0)
        self._blocked = 0

    def _adjust_cost(self, cost: np.ndarray) -> np.ndarray:
        """Narrow passages and path commitment. A cell nearer than ``narrow_clearance``
        [m] to an obstacle costs ``narrow_weight`` more: the global path takes a gap that
        leaves the robot little room to turn (an office's 0.9 m door) only when no wide
        way is much longer, so it does not lead the robot through every door toward a
        goal beyond unseen rooms. Path commitment: the cells within ``commitment_width`` [m] of the current global
        path cost ``1 - commitment`` times as much, so a new route must be that much
        cheaper to take over (a band, so stepping aside for a person costs nothing). Without it
        two routes of about equal cost through unseen space (a side corridor and the one
        ahead) swap as each scan reveals a little more, and the robot turns back and forth."""
        path, g, p = self._path, self.grid, self.params
        cost = cost + p.narrow_weight * (self._free_distance < p.narrow_clearance)
        if len(path) < 2 or p.commitment <= 0.0:
            return cost
        cols = np.floor((path[:-1, 0] - g.origin[0]) / g.resolution).astype(np.int64)
        rows = np.floor((path[:-1, 1] - g.origin[1]) / g.resolution).astype(np.int64)
        k = math.ceil(p.commitment_width / g.resolution)
        dr, dc = np.mgrid[-k:k + 1, -k:k + 1]
        disc = np.hypot(dr, dc) <= k
        rows = (rows[:, None] + dr[disc][None, :]).ravel()
        cols = (cols[:, None] + dc[disc][None, :]).ravel()
        inside = (rows >= 0) & (rows < cost.shape[0]) & (cols >= 0) & (cols < cost.shape[1])
        band = np.zeros(cost.shape, dtype=bool)
        band[rows[inside], cols[inside]] = True
        cost[band] *= 1.0 - p.commitment
        return cost

    def _needs_replan(self, cell: tuple[int, int], points: np.ndarray) -> bool:
        """Replan every ``replan_every`` calls or when the robot's cell is cut off; people
        are the local layer's business, so they trigger nothing here."""
        return (self._dist is None or self._since_plan >= self.params.replan_every
                or not math.isfinite(self._dist[cell]))

    def window(self) -> tuple[np.ndarray, np.ndarray]:
        """The sampled (left, right) wheel-speed pairs [m/s] of the dynamic window."""
        p, b = self.params, self.params.body
        step = b.max_wheel_accel * b.dt
        axes = [np.linspace(max(-b.max_wheel_speed, w - step), min(b.max_wheel_speed, w + step),
                            p.samples) for w in self._wheels]
        left, right = (a.ravel() for a in np.meshgrid(*axes))
        v = 0.5 * (left + right)
        keep = (v <= p.max_speed + 1e-9) & (v >= -self._max_reverse - 1e-9)
        if not keep.any():  # above the speed cap: the slowest pairs of the window
            keep = v <= v.min() + 1e-9
        return np.ascontiguousarray(left[keep]), np.ascontiguousarray(right[keep])

    def _before_insert(self, pose: Pose2D, points: np.ndarray, scans: tuple[Scan, ...],
                       sensors: list[Pose2D]) -> None:
        """Keep the candidates for people: the returns within ``track_range`` that the
        grid does not explain yet (not on a cell hit for ``_SETTLED`` steps in a row,
        before this scan goes in), with, for each, whether it *moved in*: it lies where
        the scans of ``_DIFFERENCE`` steps ago saw through (`tracking.seen_through`,
        beyond ``_MOVED`` [m]). A return within ``_WALL_GAP`` of an explained one that
        did not move in is left out (a wall's fresh returns, at a grazing angle or just
        come into view, adjoin its explained ones); one that moved in is kept (a person
        walking past a box)."""
        near = points[np.hypot(points[:, 0] - pose.x, points[:, 1] - pose.y)
                      <= self.params.track_range]
        settled = self.grid.settled_at(near, _SETTLED)
        fresh, known = near[~settled], near[settled]
        self._remember(pose, known)
        moved = np.zeros(len(fresh), dtype=bool)
        for sensor, scan in self._earlier[0] if self._earlier else ():
            moved |= seen_through(fresh, sensor, scan, _MOVED)
        self._earlier.append(tuple(((s.x, s.y, s.theta), scan)
                                   for s, scan in zip(sensors, scans, strict=True)))
        if len(fresh) and len(known):
            gap, _ = cKDTree(known).query(fresh, distance_upper_bound=_WALL_GAP)
            keep = moved | ~np.isfinite(gap)
            fresh, moved = fresh[keep], moved[keep]
        self._unexplained, self._moved_in = fresh, moved

    def _remember(self, pose: Pose2D, known: np.ndarray) -> None:
        """Fold the settled returns (walls, boxes) into the point memory: one point per
        ``_VOXEL`` square within ``track_range``, so the rollouts see the walls beside
        the robot, between the scanners' fields, where they are (not a cell centre)."""
        mem = np.vstack([known, self._memory])
        mem = mem[np.hypot(mem[:, 0] - pose.x, mem[:, 1] - pose.y) <= self.params.track_range]
        self._memory = _thin(mem)

    def _people(self, scans: tuple[Scan, ...]) -> list[Track]:
        return self.tracker.update(self._unexplained, scans[0].stamp, self.params.body.dt,
                                   self._moved_in)

    def _release(self, tracks: list[Track]) -> None:
        """Take the walking people's returns (the unexplained ones within a walking
        track's radius) out of the grid (`OccupancyGrid.release`): the rollouts see them
        as people and as the scans' points. In the grid a person would close the gap it
        walks through for the global path, and one walking alongside would leave a wall
        of its flank's cells, kept where no scanner sees again (beside the robot, between
        the scanners' fields)."""
        pts = self._unexplained
        if not tracks or len(pts) == 0:
            return
        centres = np.array([t.position for t in tracks])
        radii = np.array([t.radius for t in tracks])
        gap = np.hypot(pts[:, None, 0] - centres[None, :, 0], pts[:, None, 1] - centres[None, :, 1])
        self.grid.release(pts[(gap <= radii[None, :] + _VOXEL).any(axis=1)])

    def _moving_people(self, tracks: list[Track]) -> list[Track]:
        """The confirmed tracks that walk (``_WALKING``), at any pace: someone overtaking
        the robot at about its own speed comes up alongside. Confirmed: the track's
        returns moved in (`tracking.seen_through`) in ``_CONFIRM`` frames; the part of a
        wall or box that comes into view as the robot moves slides along like a walker,
        but stands where the earlier beams ended. Once confirmed, a person stays one
        while tracked (walking away, its returns lie behind the earlier ones). Their
        returns stay obstacle points too (where the person is now)."""
        return [t for t in tracks if t.moved >= _CONFIRM and math.hypot(*t.velocity) > _WALKING]

    def _plan(self, pose: Pose2D, scans: tuple[Scan, ...]) -> Command:
        p, b = self.params, self.params.body
        points, cell, reason = self._global_plan(pose, scans)
        if reason:
            return Command(stuck=True, reason=reason)
        tracks = self._moving_people(self._people(scans))
        self._release(tracks)
        obstacles = self._obstacles(pose, points, tracks)
        people = np.array([t.position for t in tracks]).reshape(-1, 2)
        pvel = np.array([t.velocity for t in tracks]).reshape(-1, 2)
        prad = np.array([t.radius for t in tracks])
        left, right = self.window()
        steps = max(1, round(p.horizon / b.dt))
        linger = max(steps, round(p.people_horizon / b.dt))
        grid = self.grid
        r = rollouts(pose.x, pose.y, pose.theta, left, right, b.track_width, b.dt, steps,
                     linger, b.max_wheel_accel, obstacles, 0.5 * b.length, 0.5 * b.width, people, pvel,
                     prad, self._dist, grid.origin[0], grid.origin[1], grid.resolution,
                     p.safety_margin, p.people_margin)
        k, mode = self._choose(pose, r, left, right, points)
        wl, wr = float(left[k]), float(right[k])
        self._wheels = (wl, wr)
        v = 0.5 * (wl + wr)
        velocity = (v * math.cos(pose.theta), v * math.sin(pose.theta))
        path = tuple([(pose.x, pose.y)] + [tuple(xy) for xy in self._path.tolist()])
        distance = math.hypot(self._goal[0] - pose.x, self._goal[1] - pose.y)
        self._blocked = self._blocked + 1 if mode else 0
        direction = (math.cos(pose.theta), math.sin(pose.theta)) if v >= 0 else \
            (-math.cos(pose.theta), -math.sin(pose.theta))
        reason = self._monitor.update(distance, direction if abs(v) > 1e-3 else (0.0, 0.0))
        if self._blocked >= p.max_blocked:
            reason = f"no admissible rollout for {self._blocked} steps ({mode})"
        return Command(velocity=velocity, target=self._target(), path=path, stuck=bool(reason),
                       reason=reason or mode, wheels=(wl, wr))

    def _obstacles(self, pose: Pose2D, points: np.ndarray, tracks: list[Track]) -> np.ndarray:
        """The obstacle points (N, 2) [m] a rollout can come near, within what the horizon
        reaches plus ``clearance_cap``, thinned to one per ``_VOXEL`` square: the scans'
        returns (a tracked person's too: it is there now), the remembered settled returns
        the scans do not see now (beside the robot, between the scanners' fields), and the
        grid's remembered wall cells that neither gives (a cell centre lies up to 0.7
        cells off the wall, so a cell near a return is left out)."""
        p, b = self.params, self.params.body
        reach = min(p.reach, max(p.max_speed, p.max_reverse) * p.horizon
                    + 0.5 * math.hypot(b.length, b.width) + p.clearance_cap)
        self._memory = self._memory[self.grid.occupied_at(self._memory)]  # faded: forgotten
        seen = points[np.hypot(points[:, 0] - pose.x, points[:, 1] - pose.y)
                      <= reach + self.grid.resolution]
        mem = self._memory[np.hypot(self._memory[:, 0] - pose.x, self._memory[:, 1] - pose.y)
                           <= reach]
        if len(mem) and len(seen):  # what the scans see now, they give
            gap, _ = cKDTree(seen).query(mem, distance_upper_bound=2 * _VOXEL)
            mem = mem[~np.isfinite(gap)]
        seen = np.vstack([seen, mem])
        cells = self.grid.static_cells(pose.x, pose.y, reach)
        if len(cells) and len(seen):  # a cell centre is up to 0.7 cells off the wall
            gap, _ = cKDTree(seen).query(cells, distance_upper_bound=self.grid.resolution)
            cells = cells[~np.isfinite(gap)]
        pts = np.vstack([seen, cells])
        pts = pts[np.hypot(pts[:, 0] - pose.x, pts[:, 1] - pose.y) <= reach]
        return np.ascontiguousarray(_thin(pts))

    def _target(self, lookahead: float | None = None) -> tuple[float, float]:
        """The global path's point ``lookahead`` [m] (default ``heading_lookahead``)
        along it (or the goal)."""
        path = self._path
        if len(path) < 2:
            return float(self._goal[0]), float(self._goal[1])
        ahead = self.params.heading_lookahead if lookahead is None else lookahead
        run = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
        k = min(int(np.searchsorted(run, ahead)), len(path) - 1)
        return float(path[k, 0]), float(path[k, 1])

    def _turn_to_path(self, pose: Pose2D, r: np.ndarray, admissible: np.ndarray) -> int | None:
        """When no admissible arc gets anywhere along the path, the one that ends
        heading most nearly along the path's next ``_TURN_AHEAD`` [m] (None if the robot
        already heads that way within ``_ALIGNED`` [rad]). From a standstill the window's
        slow arcs reach only a few decimetres; where the path first turns sharply (up a
        gap beside a box) every such arc runs into costlier cells or stays put, standing
        still scores best, and the robot would wait there for ever."""
        tx, ty = self._target(_TURN_AHEAD)
        direction = math.atan2(ty - pose.y, tx - pose.x)
        if math.cos(direction - pose.theta) >= math.cos(_ALIGNED):
            return None
        key = np.cos(r[:, _END_TH] - direction) + 1e-3 * np.minimum(r[:, _STATIC_MIN], 1.0)
        return int(np.argmax(np.where(admissible, key, -np.inf)))

    def _choose(self, pose: Pose2D, r: np.ndarray, left: np.ndarray, right: np.ndarray,
                points: np.ndarray) -> tuple[int, str]:
        """The index of the pair to send and the fallback it came from ("" if none)."""
        p, b = self.params, self.params.body
        admissible = (r[:, _BRAKE_STATIC] > 0) & (r[:, _BRAKE_PEOPLE] > 0)
        if admissible.any():
            score, fall = self._score(pose, r, left, right)
            if fall[admissible].max() < _STALLED:
                turn = self._turn_to_path(pose, r, admissible)
                if turn is not None:
                    return turn, ""
            return int(np.argmax(np.where(admissible, score, -np.inf))), ""
        static_ok = r[:, _BRAKE_STATIC] > 0
        if static_ok.any():  # only people in the way: yield, keeping as far from them as it can
            room = np.clip(r[:, _STATIC_MIN] / p.clearance_cap, 0.0, 1.0)
            key = np.where(static_ok, r[:, _PEOPLE_MIN] + 0.05 * room + 1e-3 * r[:, _PEOPLE_HIT],
                           -np.inf)
            return int(np.argmax(key)), "yielding to a person"
        # rotate to free: in place toward the scans' most open direction
        v = 0.5 * (left + right)
        w = (right - left) / b.track_width
        sense = self._free_side(pose, points)
        turning = (np.abs(v) <= 0.05) & (np.sign(w) == sense) & (
            r[:, _STATIC_MIN] >= min(self._current_clearance(r), p.safety_margin) - 1e-3)
        if turning.any():
            return int(np.argmax(np.where(turning, np.abs(w), -np.inf))), "rotating to free"
        return int(np.argmax(r[:, _STATIC_MIN])), "recovery: backing away from the nearest obstacle"

    @staticmethod
    def _current_clearance(r: np.ndarray) -> float:
        return float(r[:, _STATIC_MIN].max())

    def _free_side(self, pose: Pose2D, points: np.ndarray) -> float:
        """+1 (turn left) or -1 (right): the side where the returns are farthest."""
        if len(points) == 0:
            return 1.0
        d = points - (pose.x, pose.y)
        bearing = np.arctan2(d[:, 1], d[:, 0]) - pose.theta
        side = np.sin(bearing)
        dist = np.hypot(d[:, 0], d[:, 1])
        left, right = dist[side > 0], dist[side < 0]
        ml = float(np.median(left)) if len(left) else np.inf
        mr = float(np.median(right)) if len(right) else np.inf
        return 1.0 if ml >= mr else -1.0

    def _score(self, pose: Pose2D, r: np.ndarray, left: np.ndarray, right: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """The weighted score of every pair's rollout (higher is better), and how far
        [m of cost-to-go] each gets along the path."""
        p = self.params
        here = self._nav_here(pose)
        run = max(p.max_speed * p.horizon, 1e-9)
        nav = r[:, _NAV_MIN]
        if not math.isfinite(here) and np.isfinite(nav).any():
            here = float(nav[np.isfinite(nav)].max())  # in the impassable band: the worst arc
        with np.errstate(invalid="ignore"):
            progress = np.where(np.isfinite(nav) & math.isfinite(here), (here - nav) / run, 0.0)
        # at most 1, an arc along the path at full speed: where the cells cost more (a
        # narrow gap's 20 times), the cost-to-go falls faster than the robot moves, and
        # the fall into such a gap would outweigh the people in it and the clearance
        progress = np.minimum(progress, 1.0)
        tx, ty = self._target()
        ex, ey = tx - r[:, _END_X], ty - r[:, _END_Y]
        far = np.hypot(ex, ey) > 0.3
        heading = np.where(far, 0.5 * (1.0 + np.cos(np.arctan2(ey, ex) - r[:, _END_TH])), 1.0)
        clear = np.clip(r[:, _STATIC_MIN] / p.clearance_cap, 0.0, 1.0)
        people = np.clip(r[:, _PEOPLE_MIN] / p.people_cap, 0.0, 1.0)
        speed = 0.5 * (left + right) / p.max_speed
        steps = max(1, round(p.horizon / p.body.dt))
        linger = max(steps, round(p.people_horizon / p.body.dt))
        soon = np.clip((steps + 1 - r[:, _STATIC_HIT]) / steps, 0.0, 1.0)  # 1: at once, 0: never
        meets = r[:, _PEOPLE_HIT] <= linger  # in a person's way: out of it, however late
        # a late meeting leaves time to step aside, unless the arc ends in a gap too narrow
        # for that (beside a box, in a door): the person and the robot would face each other
        late = np.clip((r[:, _PEOPLE_HIT] - 1) / linger, 0.0, 1.0) * (
            self._room_at(r[:, _END_X], r[:, _END_Y]) >= p.narrow_clearance)
        score = (p.w_progress * progress + p.w_heading * heading + p.w_clearance * clear
                 + p.w_people * people + p.w_speed * speed - p.collision_penalty * soon
                 - p.people_penalty * meets * (1.0 - late))
        return score, progress * run

    def _room_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The global layer's distance [m] to the nearest obstacle cell at world points
        (x, y); 0 outside the grid."""
        inside, rows, cols = self.grid.cells_of(np.column_stack([x, y]))
        out = np.zeros(inside.size)
        out[inside] = self._free_distance[rows, cols]
        return out

    def _nav_here(self, pose: Pose2D) -> float:
        """The cost-to-go [m] at the robot's position."""
        g = self.grid
        return float(_nav_at(self._dist, g.origin[0], g.origin[1], g.resolution, pose.x, pose.y))
