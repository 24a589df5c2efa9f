"""People tracked from successive scans: clusters of moving returns, associated frame to frame.

The planner gives the returns its map does not explain, and, optionally, which of them
moved in: lie where an earlier scan saw through (`seen_through`, scan differencing).
They are grouped into clusters (single linkage:
points closer than ``cluster_gap`` [m] belong together); a cluster wider than
``max_extent`` [m] is a piece of wall or a box coming into view, not a person, and is
dropped, and so is one of fewer than ``min_points`` returns (far wall returns at a
grazing angle lie farther apart than ``cluster_gap``). Each cluster's centroid is associated with the nearest track predicted within
``gate`` [m] (greedy, nearest pair first); the track's velocity is the least-squares
slope of its last ``history`` centroids against the scans' time stamps (zero until it
has three), capped at ``max_speed`` [m/s]: the centroid of the side a scanner sees
wobbles as the view changes, a walking person's drifts steadily. A cluster that no
track takes starts one only if enough of it moved in (``birth_fraction``); a track
counts the frames in which it did (`Track.moved`). A track not seen in a frame coasts at its velocity for up
to ``coast`` frames (a person in a blind spot), then is dropped. Only scans and poses are
used, never the simulator's truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from corridor_env.config import build, require_positive, require_range
from corridor_env.geometry import Scan
from planners.base import require_count

__all__ = ["Track", "PeopleTracker", "TrackerParams", "clusters", "compact", "seen_through"]


@dataclass(frozen=True)
class TrackerParams:
    """Tracker parameters (SI units); see the module docstring. ``min_radius`` [m]: the
    least radius a person is given (a scanner sees one side of it). ``min_points``: the
    fewest returns of a person's cluster. ``birth_fraction``: the least share of a
    cluster's returns that moved in for it to start a track (`PeopleTracker.update`)."""

    cluster_gap: float = 0.25
    min_points: int = 3
    max_extent: float = 1.0
    gate: float = 0.5
    max_speed: float = 2.0
    history: int = 8
    coast: int = 5
    min_radius: float = 0.25
    birth_fraction: float = 0.25

    def __post_init__(self) -> None:
        require_positive(self, "cluster_gap", "max_extent", "gate", "max_speed", "min_radius")
        require_range(self, "birth_fraction", 0.0, 1.0)
        require_count(self, "history", minimum=3)
        require_count(self, "coast", minimum=0)
        require_count(self, "min_points", minimum=1)


@dataclass(frozen=True)
class Track:
    """One tracked person: ``position`` and ``velocity`` [m, m/s] in the world frame,
    ``radius`` [m], ``seen`` frames observed, ``missed`` frames since last observed,
    ``history`` the last observations (stamp [s], x, y [m]), ``moved`` the frames in
    which its cluster had moved in (at least ``birth_fraction`` of it; all of them when
    the tracker is not told)."""

    id: int
    position: tuple[float, float]
    velocity: tuple[float, float]
    radius: float
    seen: int
    missed: int
    history: tuple[tuple[float, float, float], ...] = ()
    moved: int = 0

    def predict(self, t: float) -> tuple[float, float]:
        """Where the person is ``t`` [s] from now, walking on at its velocity."""
        return (self.position[0] + self.velocity[0] * t, self.position[1] + self.velocity[1] * t)


def clusters(points: NDArray[np.float64], gap: float, *labels_of: NDArray
             ) -> tuple[list[NDArray], ...]:
    """Single-linkage clusters of ``points`` (M, 2) with links shorter than ``gap`` [m];
    with arrays ``labels_of`` (M, ...) beside, their rows split the same way."""
    if len(points) == 0:
        return ([],) * (1 + len(labels_of))
    pairs = cKDTree(points).query_pairs(gap, output_type="ndarray")
    m = len(points)
    links = csr_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(m, m))
    _, labels = connected_components(links, directed=False)
    order = np.argsort(labels, kind="stable")
    cuts = np.flatnonzero(np.diff(labels[order])) + 1
    return tuple(np.split(np.asarray(a)[order], cuts) for a in (points, *labels_of))


def seen_through(points: NDArray[np.float64], sensor: tuple[float, float, float], scan: Scan,
                 margin: float) -> NDArray[np.bool_]:
    """Whether each world point (M, 2) [m] lies where ``scan``, taken from world pose
    ``sensor`` (x, y, theta), saw through: its beam toward the point read more than
    ``margin`` [m] beyond it (or no return). Something stands there now that was not
    there then; a wall or box face just come into view was behind a nearer return or
    out of the beams."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    dx, dy = pts[:, 0] - sensor[0], pts[:, 1] - sensor[1]
    bearing = np.mod(np.arctan2(dy, dx) - sensor[2] - scan.angle_min, 2.0 * math.pi)
    beam = np.rint(bearing / scan.angle_increment).astype(np.int64)
    inside = (beam >= 0) & (beam < scan.ranges.size)
    out = np.zeros(len(pts), dtype=bool)
    out[inside] = scan.ranges[beam[inside]] > np.hypot(dx, dy)[inside] + margin
    return out


def compact(cluster: NDArray[np.float64], max_extent: float) -> bool:
    """Whether a cluster's bounding-box diagonal is at most ``max_extent`` [m]."""
    return bool(np.hypot(*(cluster.max(axis=0) - cluster.min(axis=0))) <= max_extent)


class PeopleTracker:
    """Tracks people from the moving returns of successive scans (see the module docstring)."""

    def __init__(self, params: TrackerParams | None = None, **overrides: float) -> None:
        self.params = build(TrackerParams, params, **overrides)
        self.reset()

    def reset(self) -> None:
        """Forget every track."""
        self.tracks: list[Track] = []
        self._stamp: float | None = None
        self._next_id = 0

    def _velocity(self, history: tuple[tuple[float, float, float], ...]) -> tuple[float, float]:
        """The least-squares slope [m/s] of the positions against time (zero below three)."""
        if len(history) < 3:
            return 0.0, 0.0
        h = np.asarray(history)
        t = h[:, 0] - h[:, 0].mean()
        den = float(t @ t)
        if den <= 0.0:
            return 0.0, 0.0
        vx, vy = (float(t @ (h[:, k] - h[:, k].mean()) / den) for k in (1, 2))
        speed = math.hypot(vx, vy)
        scale = min(1.0, self.params.max_speed / speed) if speed > 0 else 0.0
        return vx * scale, vy * scale

    def update(self, points: NDArray[np.float64], stamp: float, dt: float,
               moved_in: NDArray[np.bool_] | None = None) -> list[Track]:
        """Fold in one frame's moving returns ``points`` (M, 2) [m, world frame] taken at
        ``stamp`` [s]; ``dt`` [s] is the frame period used when stamps do not advance.
        ``moved_in`` (M,): which points lie where an earlier scan saw through
        (`seen_through`); then a cluster starts a new track only if at least
        ``birth_fraction`` of its points did (a person walks into space seen free; a
        wall's or box's face coming into view as the robot moves was never seen through),
        while every cluster can continue a track. Returns the current tracks."""
        p = self.params
        step = dt if self._stamp is None or not stamp > self._stamp else stamp - self._stamp
        self._stamp = stamp
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        new = np.ones(len(pts), dtype=bool) if moved_in is None else np.asarray(moved_in, dtype=bool)
        if new.shape != (len(pts),):
            raise ValueError(f"moved_in must have one flag per point ({len(pts)}), got shape {new.shape}")
        observed, may_start = [], []
        for c, flags in zip(*clusters(pts, p.cluster_gap, new), strict=True):
            if len(c) >= p.min_points and compact(c, p.max_extent):
                extent = float(np.hypot(*(c.max(axis=0) - c.min(axis=0))))
                observed.append((c.mean(axis=0), max(p.min_radius, 0.5 * extent)))
                may_start.append(flags.mean() >= p.birth_fraction)
        predicted = [t.predict(step) for t in self.tracks]
        pairs = sorted(
            (math.hypot(o[0][0] - q[0], o[0][1] - q[1]), i, j)
            for i, q in enumerate(predicted) for j, o in enumerate(observed)
        )
        track_of: dict[int, int] = {}
        used: set[int] = set()
        for d, i, j in pairs:
            if d <= p.gate and i not in track_of and j not in used:
                track_of[i] = j
                used.add(j)
        tracks = []
        for i, t in enumerate(self.tracks):
            if i in track_of:
                (cx, cy), radius = observed[track_of[i]]
                history = (*t.history, (stamp, float(cx), float(cy)))[-p.history:]
                tracks.append(Track(t.id, (float(cx), float(cy)), self._velocity(history),
                                    max(radius, t.radius), t.seen + 1, 0, history,
                                    t.moved + may_start[track_of[i]]))
            elif t.missed < p.coast:
                tracks.append(Track(t.id, predicted[i], t.velocity, t.radius, t.seen,
                                    t.missed + 1, t.history, t.moved))
        for j, ((cx, cy), radius) in enumerate(observed):
            if j not in used and may_start[j]:
                tracks.append(Track(self._next_id, (float(cx), float(cy)), (0.0, 0.0), radius, 1, 0,
                                    ((stamp, float(cx), float(cy)),), 1))
                self._next_id += 1
        self.tracks = tracks
        return tracks
