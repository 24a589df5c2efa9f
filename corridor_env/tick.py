"""The simulation core's step kernel: a robot's whole control step in one numba call.

Hand-written for speed. Profiled, numba charges about 0.2 us per array argument of a
call (0.35 us on the busy machine), and a step through the stage kernels (draws, wheels,
physics, odometry, state, sensor poses, ray cast, sensor model) passed about 76 arrays:
a third of an env.step. `tick` runs the same stages, from the same inline functions the
stage kernels use (`physics.wheel`, `physics.substeps`, `odometry.reckon`,
`lms200_model.sensor_pose`, `raycast.scan_grid`/`scan_sweep`, `lms200_model.model_scan`),
on the core's packed arrays: 24 arrays for any number of robots and lasers.

The robots' state is one float64 array ``body`` (n, `N_BODY`) with the columns below;
the lasers are rows of ``lasers`` (their numbers, columns ``L_*``) and ``tables`` (beam
cos, sin, angle and firing time); the outputs of a step go into three flat buffers
(float64, float32, bool) at the offsets of ``at`` (``AT_*``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from corridor_env.lms200_model import model_scan, sensor_pose
from corridor_env.odometry import reckon, wrap
from corridor_env.physics import substeps, wheel
from corridor_env.raycast import SWEEP_SEGMENTS_PER_BEAM, scan_grid, scan_sweep
from corridor_env.world import walk

__all__ = ["tick", "N_BODY", "N_PARAMS", "N_LASER"]

# body columns
X, Y, ANGLE = 0, 1, 2  # true pose [m, m, rad], heading unwrapped
WHEEL = 3  # 3, 4: nominal wheel surface speeds [m/s]
SCALE = 5  # 5, 6: true / nominal wheel diameters
TRACK = 7  # true track width [m]
VEL = 8  # 8, 9, 10: world velocity (vx, vy [m/s], omega [rad/s]) of the last substep
TIME = 11  # sim time [s]
DISTANCE = 12  # distance to the goal at the latest observation [m]
GOAL = 13  # 13, 14: goal (world frame) [m]
GOAL_ODOM = 15  # 15, 16: goal in the odometry frame, clipped [m]
COLLIDED = 17  # 1.0 when the latest step touched something
ODO = 18  # 18..24: exact wheel angles [ticks] (2), whole ticks (2), odometry x, y, theta
N_BODY = 25

# params: the robot's and the reward's numbers
(P_SLIP, P_VMAX, P_DV, P_DT, P_SUBSTEPS, P_HL, P_HW, P_TICKS_PER_SPEED, P_METRES_PER_TICK,
 P_TRACK, P_PROGRESS, P_TIME_COST, P_PENALTY, P_TOLERANCE, P_BOUND) = range(15)
N_PARAMS = 15

# lasers columns (one row per simulated laser)
(L_BEAMS, L_NORMAL_AT, L_UNIFORM_AT, L_N_UNIFORMS, L_BIAS_AT, L_OUT64, L_OUT32, L_MX, L_MY,
 L_MT, L_PER_BEAM, L_A0, L_INV_INC, L_CAST_RANGE, L_MODEL) = range(15)
N_LASER = L_MODEL + 9

# at: offsets into the output buffers (entries n apart per robot row)
AT_POSE, AT_ODOM, AT_DISTANCE, AT_TIME, AT_REWARD, AT_ODOM_OBS, AT_GOAL_OBS = range(7)
AT_COLLISION, AT_REACHED = 7, 8  # in the bool buffer


@njit(cache=True, error_model="numpy")
def tick(rows, moves, actions, lo, body, params, normals, uniforms, lasers, tables, bias,
         grid, cell_start, cell_items, cell_segs, segs, point_dir, people, ranges, moving,
         walkers, route, out64, out32, outb, at):
    """Step robots ``rows[j]`` with ``moves[j]`` (wheel commands ``actions[j]`` [m/s]), then
    observe every robot of ``rows`` (all in one static grid, ``grid`` = x0, y0, cell, nx,
    ny, number of static segments, with its CSR cells, their segments, the segments and
    the same in point-direction form).

    Robot r's people are rows ``ranges[r, 0]:ranges[r, 1]`` of ``people`` (centre before
    and after the step, half side) and of ``walkers`` (their routes from row
    ``ranges[r, 4]`` of ``route``), their edges rows ``ranges[r, 2]:ranges[r, 3]`` of
    ``moving`` (point-direction form): a moving robot's people walk first
    (`corridor_env.world.walk`; here, not in a call per world: profiled, the walk's own
    call and its Python were 1.2 us of a university env.step). Its random numbers are
    row ``r - lo`` of ``normals`` and ``uniforms`` (drawn before)."""
    dt = params[P_DT]
    n_sub = int(params[P_SUBSTEPS])
    x0, y0, cell = grid[0], grid[1], grid[2]
    nx, ny, n_static = int(grid[3]), int(grid[4]), int(grid[5])
    scratch = np.empty((people.shape[0], 2))
    b_max = tables.shape[2]
    r_scan = np.empty(b_max)
    i_scan = np.empty(b_max, dtype=np.int64)
    work = np.empty(b_max)
    invalid = np.empty(b_max, dtype=np.bool_)
    dirs = np.zeros((b_max, 2))
    px = np.empty(b_max)
    py = np.empty(b_max)
    pc = np.empty(b_max)
    ps = np.empty(b_max)
    heading = np.empty(b_max)
    beam_dirs = np.empty((2, b_max))
    for j in range(rows.shape[0]):
        r = rows[j]
        if moves[j]:
            p_lo, p_hi = ranges[r, 0], ranges[r, 1]
            if p_hi > p_lo:
                walk(route, ranges[r, 4], walkers[p_lo:p_hi], dt, people[p_lo:p_hi],
                     moving[ranges[r, 2]:ranges[r, 3]])
            # wheels: motor and acceleration limits, true diameters, slip
            body[r, WHEEL], g0 = wheel(actions[j, 0], body[r, WHEEL], body[r, SCALE],
                                       normals[r - lo, 0], params[P_SLIP], params[P_VMAX],
                                       params[P_DV])
            body[r, WHEEL + 1], g1 = wheel(actions[j, 1], body[r, WHEEL + 1], body[r, SCALE + 1],
                                           normals[r - lo, 1], params[P_SLIP], params[P_VMAX],
                                           params[P_DV])
            # physics and contacts
            (body[r, X], body[r, Y], body[r, ANGLE], body[r, VEL], body[r, VEL + 1],
             body[r, VEL + 2], hit) = substeps(
                body[r, X], body[r, Y], body[r, ANGLE], (g0 + g1) / 2.0,
                (g1 - g0) / body[r, TRACK], dt / n_sub, n_sub, params[P_HL], params[P_HW], x0,
                y0, cell, nx, ny, cell_start, cell_items, segs,
                people[:, 0:2], people[:, 2:4], people[:, 4], ranges[r, 0], ranges[r, 1],
                scratch)
            body[r, COLLIDED] = 1.0 if hit else 0.0
            # encoders and dead reckoning
            o = ODO
            (body[r, o], body[r, o + 1], body[r, o + 2], body[r, o + 3], body[r, o + 4],
             body[r, o + 5], body[r, o + 6]) = reckon(
                body[r, WHEEL], body[r, WHEEL + 1], body[r, o], body[r, o + 1], body[r, o + 2],
                body[r, o + 3], body[r, o + 4], body[r, o + 5], body[r, o + 6],
                params[P_TICKS_PER_SPEED], params[P_METRES_PER_TICK], params[P_TRACK])
            body[r, TIME] += dt
        # state, observation of the odometry and the goal, reward
        a = body[r, ANGLE]
        theta = a if -math.pi < a <= math.pi else wrap(a)
        p = at[AT_POSE] + 3 * r
        out64[p], out64[p + 1], out64[p + 2] = body[r, X], body[r, Y], theta
        q = at[AT_ODOM] + 3 * r
        bound = params[P_BOUND]
        for k in range(3):
            out64[q + k] = body[r, ODO + 4 + k]
            v = body[r, ODO + 4 + k]
            out32[at[AT_ODOM_OBS] + 3 * r + k] = min(max(v, -bound), bound) if k < 2 else v
        out32[at[AT_GOAL_OBS] + 2 * r] = body[r, GOAL_ODOM]
        out32[at[AT_GOAL_OBS] + 2 * r + 1] = body[r, GOAL_ODOM + 1]
        d = math.hypot(body[r, GOAL] - body[r, X], body[r, GOAL + 1] - body[r, Y])
        collided = body[r, COLLIDED] != 0.0
        out64[at[AT_REWARD] + r] = (params[P_PROGRESS] * (body[r, DISTANCE] - d)
                                    - params[P_TIME_COST]
                                    - (params[P_PENALTY] if collided else 0.0))
        body[r, DISTANCE] = d
        out64[at[AT_DISTANCE] + r] = d
        out64[at[AT_TIME] + r] = body[r, TIME]
        outb[at[AT_COLLISION] + r] = collided
        outb[at[AT_REACHED] + r] = d <= params[P_TOLERANCE]
        # lasers
        for la in range(lasers.shape[0]):
            lp = lasers[la]
            nb = int(lp[L_BEAMS])
            per_beam = lp[L_PER_BEAM] != 0.0
            n_t = nb if per_beam else 1
            for b in range(n_t):
                px[b], py[b], pc[b], ps[b], heading[b] = sensor_pose(
                    out64[p], out64[p + 1], theta, body[r, VEL], body[r, VEL + 1],
                    body[r, VEL + 2], tables[la, 3, b], per_beam, lp[L_MX], lp[L_MY], lp[L_MT])
            m_lo, m_hi = ranges[r, 2], ranges[r, 3]
            beam_c = tables[la, 0, :nb]
            beam_s = tables[la, 1, :nb]
            best = r_scan[:nb]
            best_i = i_scan[:nb]
            if (lp[L_INV_INC] > 0.0 and not per_beam
                    and n_static + (m_hi - m_lo) <= SWEEP_SEGMENTS_PER_BEAM * nb):
                scan_sweep(px[0], py[0], pc[0], ps[0], beam_c, beam_s, lp[L_A0], lp[L_INV_INC],
                           lp[L_CAST_RANGE], point_dir, moving, m_lo, m_hi, best, best_i,
                           beam_dirs)
            else:
                scan_grid(px, py, pc, ps, 0, per_beam, beam_c, beam_s, lp[L_A0],
                          lp[L_INV_INC], lp[L_CAST_RANGE], n_static, x0, y0, cell, nx, ny,
                          cell_start, cell_items, cell_segs, moving, m_lo, m_hi, best, best_i,
                          beam_dirs)
            model = lp[L_MODEL:L_MODEL + 9]
            if model[5] > 0.0 or model[6] > 0.0:  # weak echoes: the hit segments' directions
                for b in range(nb):
                    i = best_i[b]
                    if i < 0:
                        dirs[b, 0] = dirs[b, 1] = 0.0
                        continue
                    if i < n_static:
                        ex, ey = point_dir[i, 2], point_dir[i, 3]
                    else:
                        ex, ey = moving[m_lo + i - n_static, 2], moving[m_lo + i - n_static, 3]
                    norm = math.hypot(ex, ey)
                    dirs[b, 0], dirs[b, 1] = ex / norm, ey / norm
            ua = int(lp[L_UNIFORM_AT])
            o64 = int(lp[L_OUT64]) + r * nb
            o32 = int(lp[L_OUT32]) + r * nb
            bz = int(lp[L_BIAS_AT])
            model_scan(best, dirs[:nb], heading[:n_t], tables[la, 2, :nb],
                       normals[r - lo, int(lp[L_NORMAL_AT]):],
                       uniforms[r - lo, ua:ua + int(lp[L_N_UNIFORMS])],
                       bias[r, bz:bz + nb], model, out64[o64:o64 + nb], out32[o32:o32 + nb],
                       work[:nb], invalid)
