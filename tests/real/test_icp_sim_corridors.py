"""The ICP baselines on simulated corridor drives: they must beat wheel odometry.

The simulated LMS 200 has per-beam systematic range offsets (up to 4 cm, the same in
every scan), 5 mm noise and 1 cm steps, and its corridors leave the along-corridor
motion almost unobservable. Scan-to-scan ICP once drifted 50-70 % of the distance here
(tilted normals from few-beam fits invented information along the corridor, and every
increment between nearby scans carried the same offset-induced bias); these drives
check the fixed behaviour end to end through the env, with the laser mount passed as
the closed loop does.
"""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest

import corridor_env  # noqa: F401  (registers the env)
import localizers
from corridor_env.geometry import Pose2D

ROUTES = {
    "straight": ([(26.0, 0.0)], 400),
    "l_turn": ([(19.0, 0.0), (20.0, 1.5), (20.0, 13.5)], 520),
}
"""Waypoints along each corridor's centre line (world frame [m]) and control steps."""


def _wheels(pose: Pose2D, target: tuple[float, float], track: float) -> np.ndarray:
    """Left and right wheel speeds [m/s] that drive at 0.5 m/s towards ``target``."""
    error = math.atan2(target[1] - pose.y, target[0] - pose.x) - pose.theta
    error = math.atan2(math.sin(error), math.cos(error))
    v = 0.5 * max(0.0, math.cos(error))
    w = float(np.clip(2.0 * error, -1.5, 1.5))
    return np.array([v - w * track / 2, v + w * track / 2], dtype=np.float32)


def _drive(scenario: str, seed: int) -> dict[str, np.ndarray]:
    """Drive the env along its route on the true pose; track with icp and icp_graph in the
    robot frame (scans, odometry increments); return each path and the truth (N, 3)."""
    waypoints, steps = ROUTES[scenario]
    env = gymnasium.make("corridor_env/Corridor-v0", scenario=scenario)
    try:
        _, info = env.reset(seed=seed)
        u = env.unwrapped
        mount = u.laser.mount
        assert mount.x > 0.0  # the simulated laser sits ahead of the wheel axle
        trackers = {name: localizers.make(name, laser_mount=mount)
                    for name in ("icp", "icp_graph")}
        for loc in trackers.values():
            loc.reset(info["scan"], info["pose"])
        paths: dict[str, list] = {"truth": [], "odometry": [], "icp": [], "icp_graph": []}
        unobservable: list[tuple[str, ...]] = []
        k = 0
        for _ in range(steps):
            if math.dist((info["pose"].x, info["pose"].y), waypoints[k]) < 1.0:
                k = min(k + 1, len(waypoints) - 1)
            prev = info
            _, _, terminated, truncated, info = env.step(
                _wheels(info["pose"], waypoints[k], u.robot_config.track_width))
            assert not (terminated or truncated or info["collision"])
            odom = info["odom_pose"].relative_to(prev["odom_pose"])
            for name, loc in trackers.items():
                est = loc.update(info["scan"], odom)
                assert est.ok, est.reason
                paths[name].append(est.pose.as_array())
                if name == "icp":
                    unobservable.append(est.unobservable)
            paths["truth"].append(info["pose"].as_array())
            paths["odometry"].append(info["start_pose"].compose(info["odom_pose"]).as_array())
    finally:
        env.close()
    out = {name: np.array(p) for name, p in paths.items()}
    out["unobservable_x"] = np.array(["x" in u for u in unobservable])
    return out


def _drift_percent(path: np.ndarray, truth: np.ndarray) -> float:
    travelled = np.sum(np.hypot(*np.diff(truth[:, :2], axis=0).T))
    return 100.0 * float(np.hypot(*(path[-1, :2] - truth[-1, :2]))) / travelled


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("scenario", sorted(ROUTES))
def test_icp_and_icp_graph_beat_odometry_in_simulated_corridors(scenario, seed):
    run = _drive(scenario, seed)
    truth = run["truth"]
    travelled = np.sum(np.hypot(*np.diff(truth[:, :2], axis=0).T))
    assert travelled > 18.0  # the L-turn drive goes round the corner
    odometry = _drift_percent(run["odometry"], truth)
    assert odometry > 1.0  # the simulated wheel odometry does drift
    for name in ("icp", "icp_graph"):
        drift = _drift_percent(run[name], truth)
        assert drift < 0.75 * odometry, (name, drift, odometry)  # seen: 0.2-0.6 x
        position = np.hypot(*(run[name][:, :2] - truth[:, :2]).T)
        assert position.max() < 0.6, name  # seen: 0.13-0.43 m; before the fix, metres
        heading = np.abs(np.angle(np.exp(1j * (run[name][:, 2] - truth[:, 2]))))
        assert heading.max() < 0.08, name  # seen: 0.009-0.056 rad
    # a 2 m corridor leaves its length to odometry for much of the way, until an end wall
    # comes close enough for normals (seen: straight 70 %, L-turn 20 % of the updates)
    assert run["unobservable_x"].mean() > 0.15
