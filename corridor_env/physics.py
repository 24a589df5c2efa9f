"""Rigid-box motion of the robots with exact contact tests against walls and people.

Each control step is split into ``substeps``; in each, a robot's box moves with the
velocity its wheels give, along the heading at mid-step (second-order on the arc):
``x += v cos(theta + w h / 2) h``, ``theta += w h``. Before a move is committed, the box at
its new pose is tested against the world's wall segments (those in the grid cells under
the box) and the people's boxes (where they are at the end of the substep): any overlap,
touching included, is a contact. A move into a contact is not made, so a robot pushing
into a wall or a person stays where it was while its wheels keep turning, and the step
reports the contact (the env ends the episode on it). `wheel` (the wheel limits and
slip) and `substeps` (one robot's step) are the inline pieces the simulation core's
`corridor_env.tick` runs; `wheel_speeds` and `drive` run them over robots' separate
arrays; each robot's people are its own (``m_lo``/``m_hi``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numpy.typing import NDArray

from corridor_env.raycast import SegmentGrid

__all__ = ["wheel_speeds", "drive", "box_touches", "wheel", "substeps"]


@njit(cache=True, error_model="numpy", inline="always")
def _segment_touches_box(ax, ay, bx, by, cx, cy, c, s, hl, hw):
    """True when segment a-b meets the box of half sizes (hl, hw) centred at (cx, cy)
    with heading cos c, sin s (Liang-Barsky clipping in the box frame)."""
    px, py = ax - cx, ay - cy
    qx, qy = bx - cx, by - cy
    x0 = c * px + s * py
    y0 = -s * px + c * py
    dx = (c * qx + s * qy) - x0
    dy = (-s * qx + c * qy) - y0
    t0, t1 = 0.0, 1.0
    for p, q in ((-dx, x0 + hl), (dx, hl - x0), (-dy, y0 + hw), (dy, hw - y0)):
        if p == 0.0:
            if q < 0.0:
                return False
        else:
            r = q / p
            if p < 0.0:
                t0 = max(t0, r)
            else:
                t1 = min(t1, r)
            if t0 > t1:
                return False
    return True


@njit(cache=True, error_model="numpy", inline="always")
def _square_touches_box(mx, my, half, cx, cy, c, s, hl, hw):
    """True when the axis-aligned square (centre (mx, my), half side ``half``) and the
    box overlap (separating axes: x, y and the box's two axes)."""
    ex = abs(c) * hl + abs(s) * hw  # the box's half extents along x and y
    ey = abs(s) * hl + abs(c) * hw
    dx, dy = mx - cx, my - cy
    if abs(dx) > half + ex or abs(dy) > half + ey:
        return False
    u = c * dx + s * dy  # centre offset along the box's axes
    v = -s * dx + c * dy
    r = half * (abs(c) + abs(s))  # the square's half extent along either box axis
    return abs(u) <= hl + r and abs(v) <= hw + r


@njit(cache=True, error_model="numpy")
def _touches(cx, cy, theta, hl, hw, x0, y0, cell, nx, ny, cell_start, cell_items, segs,
             movers, half, m_lo, m_hi):
    """True when the box at (cx, cy, theta) meets a wall segment or a mover square."""
    c, s = math.cos(theta), math.sin(theta)
    for m in range(m_lo, m_hi):
        if _square_touches_box(movers[m, 0], movers[m, 1], half[m], cx, cy, c, s, hl, hw):
            return True
    ex = abs(c) * hl + abs(s) * hw
    ey = abs(s) * hl + abs(c) * hw
    i0 = max(int(math.floor((cx - ex - x0) / cell)), 0)
    i1 = min(int(math.floor((cx + ex - x0) / cell)), nx - 1)
    j0 = max(int(math.floor((cy - ey - y0) / cell)), 0)
    j1 = min(int(math.floor((cy + ey - y0) / cell)), ny - 1)
    for j in range(j0, j1 + 1):
        for i in range(i0, i1 + 1):
            k = j * nx + i
            for q in range(cell_start[k], cell_start[k + 1]):
                g = cell_items[q]
                if _segment_touches_box(segs[g, 0], segs[g, 1], segs[g, 2], segs[g, 3],
                                        cx, cy, c, s, hl, hw):
                    return True
    return False


@njit(cache=True, error_model="numpy", inline="always")
def substeps(px, py, pa, v, w, h, substeps, hl, hw, x0, y0, cell, nx, ny, cell_start,
             cell_items, segs, movers_from, movers_to, half, m_lo, m_hi, scratch):
    """One robot's control step from (px, py, pa) at forward speed ``v``, turn rate ``w``
    in ``substeps`` of ``h`` [s] (see the module docstring; its people are rows
    ``m_lo:m_hi``): (x, y, angle, vx, vy, omega of the last substep, touched)."""
    vx = vy = om = 0.0
    hit = False
    for sub in range(substeps):
        f = (sub + 1) / substeps  # the movers' share of their step at this substep's end
        for m in range(m_lo, m_hi):
            scratch[m, 0] = movers_from[m, 0] + f * (movers_to[m, 0] - movers_from[m, 0])
            scratch[m, 1] = movers_from[m, 1] + f * (movers_to[m, 1] - movers_from[m, 1])
        mid = pa + 0.5 * w * h
        ux = v * math.cos(mid)
        uy = v * math.sin(mid)
        nx_, ny_, na = px + ux * h, py + uy * h, pa + w * h
        if _touches(nx_, ny_, na, hl, hw, x0, y0, cell, nx, ny, cell_start, cell_items,
                    segs, scratch, half, m_lo, m_hi):
            hit = True
            vx = vy = om = 0.0
        else:
            px, py, pa = nx_, ny_, na
            vx, vy, om = ux, uy, w
    return px, py, pa, vx, vy, om, hit


@njit(cache=True, error_model="numpy")
def _drive(rows, x, y, angle, v, w, h, n_sub, hl, hw, x0, y0, cell, nx, ny, cell_start,
           cell_items, segs, movers_from, movers_to, half, m_lo, m_hi, velocity, touched,
           scratch):
    for j in range(rows.shape[0]):
        r = rows[j]
        x[r], y[r], angle[r], vx, vy, om, touched[r] = substeps(
            x[r], y[r], angle[r], v[r], w[r], h, n_sub, hl, hw, x0, y0, cell, nx, ny,
            cell_start, cell_items, segs, movers_from, movers_to, half, m_lo[r], m_hi[r],
            scratch)
        velocity[r, 0], velocity[r, 1], velocity[r, 2] = vx, vy, om


@njit(cache=True, error_model="numpy")
def _wheel_speeds(rows, actions, wheels, scale, normals, lo, slip, vmax, dv, track, v, w):
    for j in range(rows.shape[0]):
        r = rows[j]
        wheels[r, 0], g0 = wheel(actions[j, 0], wheels[r, 0], scale[r, 0], normals[r - lo, 0],
                                 slip, vmax, dv)
        wheels[r, 1], g1 = wheel(actions[j, 1], wheels[r, 1], scale[r, 1], normals[r - lo, 1],
                                 slip, vmax, dv)
        v[r] = (g0 + g1) / 2.0
        w[r] = (g1 - g0) / track[r]


@njit(cache=True, error_model="numpy", inline="always")
def wheel(command, now, scale, normal, slip, vmax, dv):
    """One wheel: (its new nominal speed, its ground speed) from the ``command`` [m/s], its
    speed ``now``, its true/nominal diameter ``scale`` and its slip draw ``normal``."""
    target = min(max(command, -vmax), vmax)  # the motor limit
    speed = min(max(target, now - dv), now + dv)  # the acceleration limit
    g = speed * scale
    if slip > 0.0:  # a wheel loses |N(0, slip)| of its motion, at most all of it
        g = g * max(1.0 - abs(normal) * slip, 0.0)
    return speed, g


def wheel_speeds(rows: NDArray[np.int64], actions: NDArray[np.float64],
                 wheels: NDArray[np.float64], scale: NDArray[np.float64],
                 normals: NDArray[np.float64], lo: int, slip: float, max_speed: float,
                 max_change: float, track: NDArray[np.float64], v: NDArray[np.float64],
                 w: NDArray[np.float64]) -> None:
    """Wheel commands ``actions`` (len(rows), 2) [m/s] of robots ``rows``: clipped to
    ``max_speed``, then changed by at most ``max_change`` [m/s] from ``wheels`` (updated in
    place, the nominal speeds the encoders count); the true ground speeds (``scale`` =
    true/nominal wheel diameters, slip from the standard normals ``normals[r - lo, :2]``
    when ``slip`` > 0) give each robot's forward speed ``v[r]`` [m/s] and turn rate ``w[r]``
    [rad/s] through its true track width ``track[r]`` [m]."""
    _wheel_speeds(rows, actions, wheels, scale, normals, lo, slip, max_speed, max_change, track,
                  v, w)


def drive(rows: NDArray[np.int64], x: NDArray[np.float64], y: NDArray[np.float64],
          angle: NDArray[np.float64], v: NDArray[np.float64], w: NDArray[np.float64],
          dt: float, substeps: int, half_length: float, half_width: float, grid: SegmentGrid,
          movers_from: NDArray[np.float64], movers_to: NDArray[np.float64],
          half: NDArray[np.float64], m_lo: NDArray[np.int64], m_hi: NDArray[np.int64],
          velocity: NDArray[np.float64], touched: NDArray[np.bool_]) -> None:
    """Move robots ``rows`` (indices into the state arrays) for ``dt`` [s] in ``substeps``.

    State (updated in place): box centres ``x``, ``y`` [m] and unwrapped headings ``angle``
    [rad]; forward speed ``v`` [m/s] and turn rate ``w`` [rad/s] from the wheels. Robot r's
    people are rows ``m_lo[r]:m_hi[r]`` of ``movers_from``/``movers_to`` (square centres at
    the start and the end of the step [m]) and ``half`` (half sides [m]). Writes each
    robot's realized world velocity (vx, vy, omega) of its last substep and whether it
    touched anything during the step.
    """
    _drive(rows, x, y, angle, v, w, dt / substeps, substeps, half_length, half_width,
           grid.x0, grid.y0, grid.cell, grid.nx, grid.ny, grid.cell_start, grid.cell_items,
           grid.segments, movers_from, movers_to, half, m_lo, m_hi, velocity, touched,
           np.empty_like(movers_from))


_NO_CENTRES = np.zeros((0, 2))  # no movers: shared empty inputs (read only by `_touches`)
_NO_HALVES = np.zeros(0)


def box_touches(grid: SegmentGrid, cx: float, cy: float, theta: float, half_length: float,
                half_width: float, movers: NDArray[np.float64] | None = None,
                half: NDArray[np.float64] | None = None) -> bool:
    """True when the box (centre (cx, cy) [m], heading ``theta`` [rad], half sizes [m])
    meets a segment of ``grid`` or a mover square (centres ``movers`` (K, 2), half sides
    ``half``)."""
    mv = _NO_CENTRES if movers is None else np.ascontiguousarray(movers, dtype=np.float64)
    hf = _NO_HALVES if half is None else np.ascontiguousarray(half, dtype=np.float64)
    return bool(_touches(cx, cy, theta, half_length, half_width, grid.x0, grid.y0, grid.cell,
                         grid.nx, grid.ny, grid.cell_start, grid.cell_items, grid.segments, mv,
                         hf, 0, mv.shape[0]))
