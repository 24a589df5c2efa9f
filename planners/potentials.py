"""The thesis's potential functions (section 6, design eq. 6.4-6.13), each with its gradient.

``q`` is the robot position and ``goal`` the goal, both ``(2,)`` float arrays [m]; the
force on the robot is ``-gradient`` (eq. 6.3). The attractive gain ``zeta`` and the
repulsive gain ``eta`` set the units of the force (with ``zeta`` in 1/s the conical and
combined forces are velocities in m/s). These are the production kernels of the potential
field planner, compiled with numba (the planner step must take <= 20 us; numpy on
181-point arrays spends more than that in call overhead).

Obstacles are points, as the thesis defines them (6.1): the repulsion of a point cloud is
the sum over its points of eq. 6.12/6.13 with ``D`` the distance to that point, or, with
``nearest=True``, eq. 6.12/6.13 once with ``D`` the distance to the nearest point. A
robot of ``radius`` [m] is treated as a disc (the obstacles grown by it, as in
configuration space): ``D = ||q - p|| - radius``, so the repulsion grows without bound
as the disc touches a point; ``radius = 0`` is the thesis's point robot. Points farther
than the radius of influence ``q_star`` exert nothing. Inside the disc (``D <= 0``) the
potential is infinite; the gradient there uses ``D = 1e-3 m`` (a very hard push out),
and a point exactly at ``q`` (no direction) is left out.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "conical_potential",
    "conical_gradient",
    "quadratic_potential",
    "quadratic_gradient",
    "combined_potential",
    "combined_gradient",
    "repulsive_potential",
    "repulsive_gradient",
]


@njit(cache=True)
def conical_potential(q, goal, zeta):
    """Eq. 6.4: ``U = zeta d``, ``d = ||q - goal||``."""
    return zeta * math.hypot(q[0] - goal[0], q[1] - goal[1])


@njit(cache=True)
def conical_gradient(q, goal, zeta):
    """Eq. 6.5: ``zeta (q - goal) / d``; zero at the goal, where it is undefined."""
    out = np.zeros(2)
    d = math.hypot(q[0] - goal[0], q[1] - goal[1])
    if d > 0.0:
        out[0] = zeta * (q[0] - goal[0]) / d
        out[1] = zeta * (q[1] - goal[1]) / d
    return out


@njit(cache=True)
def quadratic_potential(q, goal, zeta):
    """Eq. 6.6: ``U = 0.5 zeta d^2``."""
    dx, dy = q[0] - goal[0], q[1] - goal[1]
    return 0.5 * zeta * (dx * dx + dy * dy)


@njit(cache=True)
def quadratic_gradient(q, goal, zeta):
    """Eq. 6.7-6.9: ``zeta (q - goal)``."""
    out = np.empty(2)
    out[0] = zeta * (q[0] - goal[0])
    out[1] = zeta * (q[1] - goal[1])
    return out


@njit(cache=True)
def combined_potential(q, goal, zeta, d_star):
    """Eq. 6.10: quadratic within ``d_star`` [m] of the goal, conical beyond."""
    d = math.hypot(q[0] - goal[0], q[1] - goal[1])
    if d <= d_star:
        return 0.5 * zeta * d * d
    return d_star * zeta * d - 0.5 * zeta * d_star * d_star


@njit(cache=True)
def combined_gradient(q, goal, zeta, d_star):
    """Eq. 6.11: ``zeta (q - goal)`` within ``d_star``, ``d_star zeta (q - goal) / d`` beyond."""
    out = np.empty(2)
    d = math.hypot(q[0] - goal[0], q[1] - goal[1])
    scale = zeta if d <= d_star else d_star * zeta / d
    out[0] = scale * (q[0] - goal[0])
    out[1] = scale * (q[1] - goal[1])
    return out


_INSIDE = 1e-3  # [m] the clearance used for the gradient of a point inside the disc


@njit(cache=True)
def _nearest(q, points):
    best, index = np.inf, -1
    for i in range(points.shape[0]):
        d = math.hypot(q[0] - points[i, 0], q[1] - points[i, 1])
        if d < best:
            best, index = d, i
    return index, best


@njit(cache=True)
def _span(q, points, nearest):
    if not nearest:
        return 0, points.shape[0]
    index, _ = _nearest(q, points)
    return (index, index + 1) if index >= 0 else (0, 0)


@njit(cache=True)
def repulsive_potential(q, points, eta, q_star, nearest, radius=0.0):
    """Eq. 6.12: ``0.5 eta (1/D - 1/q_star)^2`` for ``D <= q_star`` [m], else 0."""
    start, stop = _span(q, points, nearest)
    total = 0.0
    for i in range(start, stop):
        d = math.hypot(q[0] - points[i, 0], q[1] - points[i, 1]) - radius
        if d <= q_star:
            if d <= 0.0:
                return np.inf
            total += 0.5 * eta * (1.0 / d - 1.0 / q_star) ** 2
    return total


@njit(cache=True)
def repulsive_gradient(q, points, eta, q_star, nearest, radius=0.0):
    """Eq. 6.13: ``eta (1/q_star - 1/D) (1/D^2) grad D`` with ``grad D = (q - p) / ||q - p||``."""
    out = np.zeros(2)
    start, stop = _span(q, points, nearest)
    for i in range(start, stop):
        dx, dy = q[0] - points[i, 0], q[1] - points[i, 1]
        norm = math.hypot(dx, dy)
        d = max(norm - radius, _INSIDE)
        if norm > 0.0 and d <= q_star:
            scale = eta * (1.0 / q_star - 1.0 / d) / (d * d * norm)
            out[0] += scale * dx
            out[1] += scale * dy
    return out
