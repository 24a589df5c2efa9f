"""Scripted routes for the SLAM scenarios of the localizer suite, where ground truth is
total and the drive must come back to where it has been.

A scenario's own drive (`benchmarks.trajectories.record_trajectory`) goes from its start
to its goal; a loop-closing method needs laps. A `Route` is the scenario's name, the
waypoints of one lap and the lap count: `record_route` drives the env along it on the
TRUE pose (pure pursuit on the waypoint polyline, slowing into the corners) and records
the scans, the wheel odometry (with the env's error sources, seeded) and the true poses
as a `Trajectory`, which every localizer then replays. Driving on the true pose keeps the
route the same for every localizer; the odometry drifts as it would.

* ``university_laps``: the `university` floor without people, two laps of its ring
  corridor (about 180 m each): odometry is metres off before the first return.
* ``aliased_corridors``: a ladder of five identical cross corridors between two long
  ones, driven in two different loops: every junction looks like every other one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from benchmarks.trajectories import Trajectory
from corridor_env import scenarios
from corridor_env.env import CorridorEnv
from corridor_env.geometry import Pose2D

__all__ = ["ROUTES", "Route", "record_route"]


@dataclass(frozen=True)
class Route:
    """``waypoints`` ((x, y) [m]) driven ``laps`` times from the scenario's start, at
    ``speed_m_s`` [m/s] on the straights; the drive ends ``overlap_m`` [m] past the last
    lap's end, on the way to the first waypoint again (onto the first lap; this must not
    need a U-turn)."""

    waypoints: tuple[tuple[float, float], ...]
    laps: int = 2
    speed_m_s: float = 0.7
    overlap_m: float = 8.0


_RING = ((58.0, 2.0), (58.0, 38.0), (2.0, 38.0), (2.0, 2.0))
_LADDER = ((40.0, 0.0), (40.0, 16.0), (0.0, 16.0), (0.0, 0.0), (20.0, 0.0), (20.0, 16.0),
           (40.0, 16.0), (40.0, 0.0), (2.0, 0.0))

ROUTES: dict[str, Route] = {
    "university_laps": Route(waypoints=_RING, laps=2),
    "aliased_corridors": Route(waypoints=_LADDER, laps=1, overlap_m=0.0),
}
"""The named SLAM scenarios (their TOMLs are under ``corridor_env/scenarios``)."""

_LOOKAHEAD_M = 0.8
_CORNER_SLOW_M = 2.0
_MAX_STEPS = 20_000


def _path(start: Pose2D, route: Route) -> np.ndarray:
    """The polyline (K, 2) from the start through every lap and ``overlap_m`` on."""
    path = np.array([(start.x, start.y)] + list(route.waypoints) * (route.laps + 1))
    seg = np.hypot(*np.diff(path, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    lap_end = cum[1 + len(route.waypoints) * route.laps - 1]
    stop = lap_end + route.overlap_m
    k = int(np.searchsorted(cum, stop))  # the vertex at or after the stop
    end = path[k - 1] + (path[k] - path[k - 1]) * ((stop - cum[k - 1]) / seg[k - 1])
    return np.vstack([path[:k], end])


def _pursue(pose: Pose2D, path: np.ndarray, s_done: float, cum: np.ndarray,
            speed: float, track: float) -> tuple[np.ndarray, float, bool]:
    """Wheel speeds toward the look-ahead point, the arc length reached, and whether the
    end is reached."""
    seg = np.diff(path, axis=0)
    lengths = np.hypot(seg[:, 0], seg[:, 1])
    # progress: the nearest point of the path within a few metres ahead of s_done
    best, best_s = np.inf, s_done
    for k in range(len(seg)):
        if cum[k + 1] < s_done - 0.5 or cum[k] > s_done + 3.0 or lengths[k] == 0:
            continue
        t = np.clip(((pose.x - path[k, 0]) * seg[k, 0] + (pose.y - path[k, 1]) * seg[k, 1])
                    / lengths[k] ** 2, 0.0, 1.0)
        q = path[k] + t * seg[k]
        d = math.hypot(pose.x - q[0], pose.y - q[1])
        if d < best:
            best, best_s = d, cum[k] + t * lengths[k]
    s_done = max(s_done, best_s)
    if s_done >= cum[-1] - 0.2:
        return np.zeros(2), s_done, True
    target_s = min(s_done + _LOOKAHEAD_M, cum[-1])
    k = int(np.searchsorted(cum, target_s, side="right") - 1)
    k = min(k, len(seg) - 1)
    target = path[k] + seg[k] * ((target_s - cum[k]) / max(lengths[k], 1e-9))
    local = Pose2D(target[0], target[1], 0.0).relative_to(pose)
    curvature = 2.0 * local.y / max(local.x**2 + local.y**2, 1e-6)
    corner = np.min(np.abs(cum[1:-1] - s_done)) if len(cum) > 2 else np.inf
    v = speed * (0.5 if corner < _CORNER_SLOW_M else 1.0)
    w = v * curvature
    return np.array([v - w * track / 2, v + w * track / 2]), s_done, False


def record_route(scenario: str, seed: int, route: Route | None = None) -> tuple[Trajectory, str]:
    """Drive ``route`` (default: ``ROUTES[scenario]``) in ``scenario`` with ``seed`` on the
    true pose; the recording and how it ended (``"route done"``, ``"collision"``)."""
    route = ROUTES[scenario] if route is None else route
    env = CorridorEnv(scenario=scenario)
    try:
        _, info = env.reset(seed=int(seed), options={"start": scenarios.load(scenario).start})
        path = _path(info["pose"], route)
        seg = np.diff(path, axis=0)
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
        rows = [info]
        s_done, outcome = 0.0, "route done"
        track = env.robot_config.track_width
        for _ in range(_MAX_STEPS):
            action, s_done, done = _pursue(info["pose"], path, s_done, cum, route.speed_m_s,
                                           track)
            if done:
                break
            _, _, terminated, _, info = env.step(action.astype(np.float32))
            rows.append(info)
            if info["collision"]:
                outcome = "collision"
                break
            if terminated:  # the goal lies off the route: only a collision ends early
                outcome = "goal reached"
                break
        geometry = rows[0]["scan"]
        mount = env.laser.mount
        traj = Trajectory(
            ranges=np.array([r["scan"].ranges for r in rows]), angle_min=geometry.angle_min,
            angle_increment=geometry.angle_increment, range_min=geometry.range_min,
            range_max=geometry.range_max, stamps=np.array([r["sim_time"] for r in rows]),
            odom=np.array([r["odom_pose"].as_array() for r in rows]),
            truth=np.array([r["pose"].as_array() for r in rows]),
            mount=np.array([mount.x, mount.y, mount.theta]),
            walls=scenarios.load(scenario).segments())
    finally:
        env.close()
    return traj, outcome
