"""Each thesis localizer tracks a simulated corridor run of the env (issue 5, item 8)."""

import math

import gymnasium
import numpy as np
import pytest

import corridor_env  # noqa: F401  (registers the env)
import localizers
from corridor_env.geometry import Pose2D

THESIS = ("split_merge", "ransac_ga", "wall_distance")


def drive(scenario, waypoints, max_steps, seed=0):
    """Drive the env through ``waypoints`` steering on the true pose; the scans, odometry
    increments and true poses of the run, and the laser mount."""
    env = gymnasium.make("corridor_env/Corridor-v0", scenario=scenario)
    _, info = env.reset(seed=seed)
    mount = Pose2D(*env.unwrapped.laser.config.mount)
    run = {"scans": [info["scan"]], "odom": [None], "truth": [info["pose"]], "mount": mount}
    targets = list(waypoints)
    for _ in range(max_steps):
        p = info["pose"]
        while len(targets) > 1 and math.hypot(targets[0][0] - p.x, targets[0][1] - p.y) < 0.8:
            targets.pop(0)
        if math.hypot(targets[-1][0] - p.x, targets[-1][1] - p.y) < 0.5:
            break  # arrived
        heading = math.atan2(targets[0][1] - p.y, targets[0][0] - p.x)
        err = math.remainder(heading - p.theta, 2 * math.pi)
        v = 0.5 if abs(err) < 0.5 else 0.1
        prev = info
        _, _, terminated, truncated, info = env.step(
            np.array([v - 0.375 * err, v + 0.375 * err], np.float32))
        assert not info["collision"]
        run["scans"].append(info["scan"])
        run["odom"].append(info["odom_pose"].relative_to(prev["odom_pose"]))
        run["truth"].append(info["pose"])
        if terminated or truncated:
            break
    env.close()
    return run


@pytest.fixture(scope="module")
def straight_run():
    return drive("straight", [(27.0, 0.0)], 400)


@pytest.fixture(scope="module")
def l_turn_run():
    return drive("l_turn", [(19.2, 0.0), (20.0, 1.0), (20.0, 13.0)], 700)


def replay(name, run, **params):
    loc = localizers.make(name, laser_mount=run["mount"], **params)
    loc.reset(run["scans"][0], run["truth"][0])
    errors, oks = [], []
    for scan, odom, truth in zip(run["scans"][1:], run["odom"][1:], run["truth"][1:], strict=True):
        est = loc.update(scan, odom)
        errors.append(est.pose.distance_to(truth))
        oks.append(est.ok)
    odometry = run["truth"][0]
    for odom in run["odom"][1:]:
        odometry = odometry.compose(odom)
    travelled = sum(a.distance_to(b) for a, b in zip(run["truth"][:-1], run["truth"][1:],
                                                         strict=True))
    return np.array(errors), np.array(oks), odometry.distance_to(run["truth"][-1]), travelled


@pytest.mark.parametrize("name", THESIS)
@pytest.mark.parametrize("scenario", ["straight", "l_turn"])
@pytest.mark.parametrize("fuse", [True, False], ids=["fused", "laser-first"])
def test_tracks_the_simulated_corridor_better_than_odometry(name, scenario, fuse, request):
    run = request.getfixturevalue(f"{scenario}_run")
    errors, oks, odometry_error, travelled = replay(name, run, fuse=fuse)
    assert travelled > 15.0
    # stated tolerance: the fused profile ends closer than odometry and never drifts
    # farther than odometry does in the whole run (it weighs the simulated odometry's slip,
    # a bias, as white noise, so it cannot promise the laser's accuracy); the laser-first
    # variant ends within 1.5 % of the distance, is never more than 0.4 m off and beats
    # the odometry; both find enough to go on in at least 85 % of the updates
    assert errors[-1] < odometry_error
    if fuse:
        assert errors.max() < odometry_error
    else:
        assert errors[-1] < 0.015 * travelled
        assert errors.max() < 0.4
    assert oks.mean() > 0.85
