"""The rigid transform between two associated local maps (thesis eq. 3.1, 3.2, 4.2).

The motion ``delta`` is the current robot pose in the previous robot frame, so a point
``p`` of the current scan lies at ``q = R(dtheta) p + T`` in the previous one (eq. 3.1,
with R the rotation of eq. 3.2 and ``delta = Pose2D(T, dtheta)``); the new pose is
``pose.compose(delta)`` (eq. 3.3-3.8).

Segment end points are not corresponding points: a wall's visible extent changes as the
robot moves. The matched point pairs are therefore laid along the matched lines from an
anchor that is the same physical point in both maps: the intersection of the two matched
lines when they cross, else (parallel walls) the foot of the robot's prior position on
each line, which leaves the along-wall component to the prior: that direction is
unobservable and is reported as such.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from corridor_env.geometry import Pose2D
from localizers.association import Association
from localizers.features.segment import LineSegment

__all__ = ["matched_point_pairs", "rigid_fit", "unobservable_axis"]


def _line(s: LineSegment) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    u = np.array([s.x1 - s.x0, s.y1 - s.y0])
    return np.array([s.x0, s.y0]), u / max(math.hypot(u[0], u[1]), 1e-18)


def _intersection(c1, u1, c2, u2) -> NDArray[np.float64]:
    cross = u1[0] * u2[1] - u1[1] * u2[0]
    rel = c2 - c1
    return c1 + u1 * ((rel[0] * u2[1] - rel[1] * u2[0]) / cross)


def _foot(c, u, point) -> NDArray[np.float64]:
    return c + u * float((point - c) @ u)


def matched_point_pairs(
    previous: Sequence[LineSegment],
    current: Sequence[LineSegment],
    association: Association,
    prior: Pose2D = Pose2D(),
    spacing: float = 0.1,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Corresponding points ``(q, p)`` [m]: ``q`` in the previous frame, ``p`` in the
    current one, every ``spacing`` [m] (at least two) along each current matched segment,
    so a longer, better determined wall weighs more."""
    if not spacing > 0.0:
        raise ValueError(f"spacing must be > 0 m, got {spacing!r}")
    lines_a = [_line(previous[i]) for i, _ in association.pairs]
    lines_b = [_line(current[j]) for _, j in association.pairs]
    if association.crossing:
        anchors_a = [_intersection(*lines_a[0], *lines_a[1])] * 2
        anchors_b = [_intersection(*lines_b[0], *lines_b[1])] * 2
    else:
        here = np.array([prior.x, prior.y])
        anchors_a = [_foot(c, u, here) for c, u in lines_a]
        anchors_b = [_foot(c, u, np.zeros(2)) for c, u in lines_b]
    qs, ps = [], []
    for (_, j), (_, ua), (_, ub), xa, xb in zip(
        association.pairs, lines_a, lines_b, anchors_a, anchors_b, strict=True
    ):
        seg = current[j]
        s0 = float((np.array([seg.x0, seg.y0]) - xb) @ ub)
        s1 = float((np.array([seg.x1, seg.y1]) - xb) @ ub)
        s = np.linspace(s0, s1, max(2, math.ceil(abs(s1 - s0) / spacing) + 1))[:, None]
        qs.append(xa + s * ua)
        ps.append(xb + s * ub)
    return np.concatenate(qs), np.concatenate(ps)


def rigid_fit(p: NDArray[np.float64], q: NDArray[np.float64]) -> Pose2D:
    """The closed-form least squares rigid motion with ``q ~ R p + T`` (eq. 3.1, 3.2;
    the minimizer of eq. 4.2), as a ``Pose2D(T, dtheta)``."""
    p, q = np.asarray(p, dtype=np.float64), np.asarray(q, dtype=np.float64)
    if p.shape != q.shape or p.ndim != 2 or p.shape[1] != 2 or len(p) < 2:
        raise ValueError(f"p and q must both have shape (N>=2, 2), got {p.shape}, {q.shape}")
    cp, cq = p.mean(axis=0), q.mean(axis=0)
    a, b = p - cp, q - cq
    dtheta = math.atan2(float((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum()),
                        float((a * b).sum()))
    c, s = math.cos(dtheta), math.sin(dtheta)
    t = cq - np.array([c * cp[0] - s * cp[1], s * cp[0] + c * cp[1]])
    return Pose2D(t[0], t[1], dtheta)


def unobservable_axis(segment: LineSegment) -> str:
    """The robot-frame axis (``"x"`` or ``"y"``) closest to a wall's direction: the
    translation that parallel walls leave undetermined."""
    return "x" if abs(segment.x1 - segment.x0) >= abs(segment.y1 - segment.y0) else "y"
