"""People tracked from successive scans: clusters of moving returns, associated frame to frame.

The planner's occupancy grid (`planners.occupancy`) says which returns land where
something moved in (a cell seen free before, now hit: `OccupancyGrid.moving_at`). Those
returns, not explained by the static map, are grouped into clusters (single linkage:
points closer than ``cluster_gap`` [m] belong together); a cluster wider than
``max_extent`` [m] is a piece of wall or a box coming into view, not a person, and is
dropped, and so is one of fewer than ``min_points`` returns (far wall returns at a
grazing angle lie farther apart than ``cluster_gap``). Each cluster's centroid is associated with the nearest track predicted within
``gate`` [m] (greedy, nearest pair first); the track's velocity is the least-squares
slope of its last ``history`` centroids against the scans' time stamps (zero until it
has three), capped at ``max_speed`` [m/s]: the centroid of the side a scanner sees
wobbles as the view changes, a walking person's drifts steadily. A track not seen in a frame coasts at its velocity for up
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

from corridor_env.config import build, require_positive
from planners.base import require_count

__all__ = ["Track", "PeopleTracker", "TrackerParams", "clusters", "compact"]


@dataclass(frozen=True)
class TrackerParams:
    """Tracker parameters (SI units); see the module docstring. ``min_radius`` [m]: the
    least radius a person is given (a scanner sees one side of it). ``min_points``: the
    fewest returns of a person's cluster."""

    cluster_gap: float = 0.25
    min_points: int = 3
    max_extent: float = 1.0
    gate: float = 0.5
    max_speed: float = 2.0
    history: int = 8
    coast: int = 5
    min_radius: float = 0.25

    def __post_init__(self) -> None:
        require_positive(self, "cluster_gap", "max_extent", "gate", "max_speed", "min_radius")
        require_count(self, "history", minimum=3)
        require_count(self, "coast", minimum=0)
        require_count(self, "min_points", minimum=1)


@dataclass(frozen=True)
class Track:
    """One tracked person: ``position`` and ``velocity`` [m, m/s] in the world frame,
    ``radius`` [m], ``seen`` frames observed, ``missed`` frames since last observed,
    ``history`` the last observations (stamp [s], x, y [m])."""

    id: int
    position: tuple[float, float]
    velocity: tuple[float, float]
    radius: float
    seen: int
    missed: int
    history: tuple[tuple[float, float, float], ...] = ()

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

    def update(self, points: NDArray[np.float64], stamp: float, dt: float) -> list[Track]:
        """Fold in one frame's moving returns ``points`` (M, 2) [m, world frame] taken at
        ``stamp`` [s]; ``dt`` [s] is the frame period used when stamps do not advance.
        Returns the current tracks."""
        p = self.params
        step = dt if self._stamp is None or not stamp > self._stamp else stamp - self._stamp
        self._stamp = stamp
        observed = []
        for c in clusters(np.asarray(points, dtype=np.float64).reshape(-1, 2), p.cluster_gap)[0]:
            if len(c) >= p.min_points and compact(c, p.max_extent):
                extent = float(np.hypot(*(c.max(axis=0) - c.min(axis=0))))
                observed.append((c.mean(axis=0), max(p.min_radius, 0.5 * extent)))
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
                                    max(radius, t.radius), t.seen + 1, 0, history))
            elif t.missed < p.coast:
                tracks.append(Track(t.id, predicted[i], t.velocity, t.radius, t.seen,
                                    t.missed + 1, t.history))
        for j, ((cx, cy), radius) in enumerate(observed):
            if j not in used:
                tracks.append(Track(self._next_id, (float(cx), float(cy)), (0.0, 0.0), radius, 1, 0,
                                    ((stamp, float(cx), float(cy)),)))
                self._next_id += 1
        self.tracks = tracks
        return tracks
