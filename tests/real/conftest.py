"""Fixtures of the real-data tests: the Intel excerpt and a small numpy ray caster."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from corridor_env.geometry import Pose2D, Scan

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.fixture
def excerpt_log() -> Path:
    return DATA / "intel_excerpt.clf"


@pytest.fixture
def excerpt_relations() -> Path:
    return DATA / "intel_excerpt.relations"


def _ray_cast(segments: np.ndarray, pose: Pose2D, n_beams: int = 181,
              max_range: float = 30.0) -> Scan:
    """A noiseless scan from ``pose`` against segments (M, 4) [ax, ay, bx, by]; no hit
    within ``max_range`` gives +inf."""
    angles = -math.pi / 2 + np.arange(n_beams) * math.pi / 180
    world = pose.theta + angles
    d = np.column_stack((np.cos(world), np.sin(world)))  # (N, 2)
    a, b = segments[:, :2], segments[:, 2:]
    e = b - a  # (M, 2)
    w = a - np.array([pose.x, pose.y])  # (M, 2)
    denom = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]  # (N, M)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[None, :, 0] * e[None, :, 1] - w[None, :, 1] * e[None, :, 0]) / denom
        u = (w[None, :, 0] * d[:, None, 1] - w[None, :, 1] * d[:, None, 0]) / denom
    hit = (np.abs(denom) > 1e-12) & (t > 1e-9) & (u >= 0.0) & (u <= 1.0)
    t = np.where(hit, t, np.inf).min(axis=1)
    t[t > max_range] = np.inf
    return Scan(ranges=t, angle_min=-math.pi / 2, angle_increment=math.pi / 180,
                range_max=max_range)


@pytest.fixture(scope="session")
def ray_cast():
    return _ray_cast


@pytest.fixture(scope="session")
def room() -> np.ndarray:
    """An irregular room (10 m x 6 m with an alcove) and two boxes: every direction
    is observable."""
    outline = [(-3, -3), (7, -3), (7, 3), (2, 3), (2, 4.5), (0, 4.5), (0, 3), (-3, 3)]
    segs = [(*outline[i], *outline[(i + 1) % len(outline)]) for i in range(len(outline))]
    for cx, cy, h in ((4.0, -1.0, 0.4), (1.0, 1.5, 0.3)):
        box = [(cx - h, cy - h), (cx + h, cy - h), (cx + h, cy + h), (cx - h, cy + h)]
        segs += [(*box[i], *box[(i + 1) % 4]) for i in range(4)]
    arr = np.array(segs, dtype=np.float64)
    arr.flags.writeable = False
    return arr
