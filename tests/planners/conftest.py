"""Synthetic worlds for planner tests: wall segments, a ray caster, a point-robot run."""

from __future__ import annotations

import math

import numpy as np
import pytest

from corridor_env.geometry import Pose2D, Scan

ANGLES = -math.pi / 2 + math.pi / 180 * np.arange(181)

# A U-shaped dead end opening toward the start (0, 0); the goal (6, 0) lies behind it.
U_TRAP = np.array([
    [[3.0, -1.5], [3.0, 1.5]],
    [[1.5, 1.5], [3.0, 1.5]],
    [[1.5, -1.5], [3.0, -1.5]],
])
U_GOAL = (6.0, 0.0)


def cast(segments: np.ndarray, pose: Pose2D, range_max: float = 8.0) -> Scan:
    """A 181-beam scan at ``pose`` against ``segments`` (N, 2, 2): exact ray-segment hits."""
    a = ANGLES + pose.theta
    d = np.stack([np.cos(a), np.sin(a)], axis=1)[:, None, :]          # (B, 1, 2)
    p0, p1 = segments[None, :, 0, :], segments[None, :, 1, :]          # (1, N, 2)
    e = p1 - p0
    w = p0 - np.array([pose.x, pose.y])
    den = d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[..., 1] - w[..., 1] * e[..., 0]) / den
        u = (w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]) / den
    hit = (np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
    r = np.where(hit, t, np.inf).min(axis=1) if len(segments) else np.full(181, np.inf)
    r[r > range_max] = np.inf
    return Scan(ranges=r, angle_min=-math.pi / 2, angle_increment=math.pi / 180,
                range_max=range_max)


def clearance(segments: np.ndarray, x: float, y: float) -> float:
    """Distance [m] from (x, y) to the nearest segment."""
    p0, p1 = segments[:, 0], segments[:, 1]
    e = p1 - p0
    t = np.clip(((np.array([x, y]) - p0) * e).sum(1) / (e * e).sum(1), 0.0, 1.0)
    closest = p0 + t[:, None] * e
    return float(np.hypot(closest[:, 0] - x, closest[:, 1] - y).min())


def drive(planner, segments, start=Pose2D(), steps=600, dt=0.1):
    """Move a point robot along each command's velocity; returns (commands, poses).
    ``segments`` may be a function of the time [s] (moving obstacles)."""
    pose, commands, poses = start, [], [start]
    for k in range(steps):
        world = segments(k * dt) if callable(segments) else segments
        cmd = planner.plan(pose, cast(world, pose))
        commands.append(cmd)
        if cmd.reached or cmd.stuck:
            break
        vx, vy = cmd.velocity
        heading = math.atan2(vy, vx) if (vx or vy) else pose.theta
        pose = Pose2D(pose.x + vx * dt, pose.y + vy * dt, heading)
        poses.append(pose)
    return commands, poses


@pytest.fixture
def world():
    """The helpers above, as one namespace for the tests."""

    class World:
        pass

    w = World()
    w.cast, w.clearance, w.drive = cast, clearance, drive
    w.U_TRAP, w.U_GOAL, w.ANGLES = U_TRAP, U_GOAL, ANGLES
    return w
