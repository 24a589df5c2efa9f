"""`run_episode` on `SimPlatform` gives the episodes the loop gave before it drove a
`Platform`, and the platform reports what the env says."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from corridor_env.geometry import Pose2D
from corridor_env.loop import run_episode
from corridor_env.platform import Platform, SimPlatform

SHORT = dict(scenario="straight", start=(1.5, 0.0, 0.0), goal=(9.0, 0.0))
FIELDS = ("time", "true_pose", "estimate", "odometry", "localizer_ok", "ranges", "command",
          "stuck", "wheels", "collision", "clearance")

# Digests of the traces that corridor_env.loop gave for these episodes before the loop
# drove a Platform (commit 4164939), taken with `_digest` below. Floats are rounded to
# 1e-6 so that a last-bit difference of a vector math routine on another CPU cannot flip
# a digest; on the recording machine the exact float64 bytes matched as well.
# Re-recorded when the per-step noise (wheel slip, beam noise) moved from numpy draws on
# the env's np_random to each robot's stream in `corridor_env.noise` (issue 11, speed):
# same distributions, other numbers, so other digests; the outcomes and step counts
# stayed (time limit 60, time limit 120, reached in 148 steps (was 144), time limit 150,
# time limit 80). The platform's equivalence with the loop was checked on the old digests.
# split_merge runs with fuse=False: the recording predates the fused profile's odometry
# fusion (issue 9), and fuse=False is the earlier estimator.
LASER_FIRST = dict(localizer_params={"fuse": False})
RECORDED = [
    (dict(**SHORT, localizer="split_merge", planner="potential_field", seed=3, max_steps=60,
          **LASER_FIRST),
     "164fea72b539c5c7bbc6d60d527c21a9b6b12124ae21e3534ffaca549cb8bbb9"),
    (dict(scenario="l_turn", localizer="odometry", planner="wavefront", seed=1, max_steps=120),
     "ed0b25f9791bae50004904dff9f6a91e0d7b51271a3f03ac671f65ae57d7f687"),
    (dict(**SHORT, localizer="split_merge", planner="potential_field", seed=3, **LASER_FIRST),
     "7e8f749ad379c75515f80a87c64bd7997e2c10dc099ac840847b985c8815b689"),
    (dict(scenario="u_trap", localizer="ground_truth", planner="wavefront", seed=0, max_steps=150),
     "0279df09cc867fe6dda0da150da16ea46e3d028561c9d0e51394e4003dfdc8d3"),
    # one scanner: the recording predates cluttered's rear LMS 200 (issue 14)
    (dict(scenario="cluttered", localizer="odometry", planner="potential_field", seed=7,
          max_steps=80, env_kwargs={"laser": [None]}),
     "ec5ff3b6f3b157c094ebf149a784640b18da828718252316bc15f085f9d79c1d"),
]


def _digest(result) -> str:
    h = hashlib.sha256()
    h.update(f"{result.outcome}|{result.steps}|{result.stuck_reason}".encode())
    for name in FIELDS:
        a = np.asarray(getattr(result.trace, name))
        if a.dtype.kind == "f":
            a = np.round(a, 6)
            a = np.where(np.isfinite(a), a, np.nan_to_num(a, nan=-1.0, posinf=-2.0,
                                                          neginf=-3.0)) + 0.0
        h.update(name.encode())
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("config, digest", RECORDED,
                         ids=[f"{c['scenario']}-{c['localizer']}-{c['seed']}" for c, _ in RECORDED])
def test_same_episodes_as_before_the_platform(config, digest):
    assert _digest(run_episode(**config)) == digest


def test_sim_platform_reports_the_env():
    platform = SimPlatform("straight")
    try:
        assert isinstance(platform, Platform) and platform.has_truth
        assert platform.mounts == (Pose2D(0.25, 0.0, 0.0),)
        task, first = platform.reset(seed=0, start=(1.5, 0.0, 0.0), goal=(9.0, 0.0))
        assert task.start.is_close(Pose2D(1.5, 0.0, 0.0)) and task.goal == (9.0, 0.0)
        assert task.walls.shape[1:] == (2, 2)
        assert first.time == 0.0 and first.odom == Pose2D() and first.truth.clearance > 0.2
        reading = platform.step(0.5, 0.5)
        assert reading.time == pytest.approx(platform.body.dt)
        assert reading.scans[0].stamp == reading.time and not reading.ended
        assert reading.truth.pose.x > 1.5 and reading.odom.x > 0.0
    finally:
        platform.close()


def test_the_env_time_limit_ends_the_reading():
    platform = SimPlatform("straight", max_episode_steps=2)
    try:
        platform.reset(seed=0)
        assert platform.step(0.0, 0.0).ended == ""
        assert platform.step(0.0, 0.0).ended == "time limit"
    finally:
        platform.close()
