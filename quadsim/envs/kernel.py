"""One copy's work in an agent step, in plain floats: what quadsim.envs.native compiles into one
call over every copy (around MuJoCo's own mj_step), and what the fallback runs in CPython
around the same mj_step (quadsim.envs.core), so that both give the same transitions.

    rotor_thrusts  a scaled action -> the four rotor thrusts: the rate loop (CTBR), the
                   attitude loop (thrust + attitude) or the clamp (rotor thrusts), then the mixer
    aero_force     the profile's rotor and body drag in the wind, world frame (physics.aero)
    finish         reward, goal reached / next goal, and the observation of one copy

The inner loops are quadsim.control.inner's law, written here on floats (quadsim.control.actuation
flies it for plug-ins); tests/test_envs.py checks both give the same thrusts on random states.

A copy's state row is MuJoCo's mjSTATE_FULLPHYSICS: time, qpos (7), qvel (6), act (4).
"""

from __future__ import annotations

import math

import numpy as np

from quadsim.control.inner import attitude_error
from quadsim.control.mixer import mix, mixer_constants
from quadsim.control.rotation import matrix_from_quaternion, quaternion_from_euler, unit_quaternion
from quadsim.physics.aero import aero_wrench

CTBR_LEVEL, ROTORS_LEVEL, ATTITUDE_LEVEL = 0, 1, 2
LEVEL_CODES = {"ctbr": CTBR_LEVEL, "rotor_thrusts": ROTORS_LEVEL, "thrust_attitude": ATTITUDE_LEVEL}
# The vehicle constants' layout (kernel_constants): mixer (20), J (3), K_R (3), K_w (3), k_f,
# the four rotor hubs (12, body frame m).
INERTIA, K_ROT, K_RATE, K_F, ROTORS = 20, 23, 26, 29, 30
# The state row (mjSTATE_FULLPHYSICS) and the per-copy drag row (drag_row).
POS, QUAT, VEL, RATE, ACT = 1, 4, 8, 11, 14
K_D, K_Z, BODY_DRAG = 0, 1, 2


def kernel_constants(vehicle, gains) -> np.ndarray:
    """The constants rotor_thrusts and aero_force read, in the layout above."""
    return np.array([*mixer_constants(vehicle), *map(float, vehicle.inertia), *map(float, gains.k_rot),
                     *map(float, gains.k_rate), float(vehicle.k_thrust),
                     *np.asarray(vehicle.rotor_positions, dtype=float).ravel()])


def inner_moments(c, wx, wy, wz, ewx, ewy, ewz, erx, ery, erz):
    """M = J (-K_R e_R - K_w e_w) + w x J w (body N m): InnerLoops._rate_moments."""
    jx, jy, jz = c[INERTIA], c[INERTIA + 1], c[INERTIA + 2]
    hx, hy, hz = jx * wx, jy * wy, jz * wz
    return (jx * (-c[K_ROT] * erx - c[K_RATE] * ewx) + (wy * hz - wz * hy),
            jy * (-c[K_ROT + 1] * ery - c[K_RATE + 1] * ewy) + (wz * hx - wx * hz),
            jz * (-c[K_ROT + 2] * erz - c[K_RATE + 2] * ewz) + (wx * hy - wy * hx))


def rotor_thrusts(level, c, cmd, s):
    """The rotor thrusts (N) of one scaled command cmd (4,) (quadsim.envs.actions) at state row s."""
    lo, hi = c[16], c[17]
    if level == ROTORS_LEVEL:
        return (min(max(cmd[0], lo), hi), min(max(cmd[1], lo), hi), min(max(cmd[2], lo), hi),
                min(max(cmd[3], lo), hi))
    wx, wy, wz = s[RATE], s[RATE + 1], s[RATE + 2]
    if level == CTBR_LEVEL:
        mx, my, mz = inner_moments(c, wx, wy, wz, wx - cmd[1], wy - cmd[2], wz - cmd[3], 0.0, 0.0, 0.0)
    else:
        ex, ey, ez = attitude_error(quaternion_from_euler(cmd[1], cmd[2], cmd[3]),
                                    (s[QUAT], s[QUAT + 1], s[QUAT + 2], s[QUAT + 3]))
        mx, my, mz = inner_moments(c, wx, wy, wz, wx, wy, wz, ex, ey, ez)
    return mix(c[0:20], cmd[0], mx, my, mz)


def aero_force(c, drag, wind, s):
    """World-frame force (N) and moment (N m) of rotor and body drag (physics.aero.aero_wrench)
    in the wind (3,) m/s, for the drag row [k_d, k_z, c_x, c_y, c_z] at state row s: what
    MuJoCo's xfrc_applied on the body takes."""
    r = matrix_from_quaternion(*unit_quaternion(s[QUAT], s[QUAT + 1], s[QUAT + 2], s[QUAT + 3]))
    kf = c[K_F]
    a1, a2, a3, a4 = s[ACT], s[ACT + 1], s[ACT + 2], s[ACT + 3]
    speeds = (math.sqrt(a1 / kf) if a1 > 0 else 0.0, math.sqrt(a2 / kf) if a2 > 0 else 0.0,
              math.sqrt(a3 / kf) if a3 > 0 else 0.0, math.sqrt(a4 / kf) if a4 > 0 else 0.0)
    p = ROTORS
    hubs = ((c[p], c[p + 1], c[p + 2]), (c[p + 3], c[p + 4], c[p + 5]), (c[p + 6], c[p + 7], c[p + 8]),
            (c[p + 9], c[p + 10], c[p + 11]))
    fx, fy, fz, mx, my, mz = aero_wrench(r, (s[VEL], s[VEL + 1], s[VEL + 2]), (wind[0], wind[1], wind[2]),
                                         (s[RATE], s[RATE + 1], s[RATE + 2]), hubs, speeds, drag[K_D], drag[K_Z],
                                         (drag[BODY_DRAG], drag[BODY_DRAG + 1], drag[BODY_DRAG + 2]))
    return (r[0] * fx + r[1] * fy + r[2] * fz, r[3] * fx + r[4] * fy + r[5] * fz, r[6] * fx + r[7] * fy + r[8] * fz,
            r[0] * mx + r[1] * my + r[2] * mz, r[3] * mx + r[4] * my + r[5] * mz, r[6] * mx + r[7] * my + r[8] * mz)


def finish(i, failed, task, weights, s, action, last_action, goals, n_goals, goal_index, goal, steps,
           matrix, noise, readout, out):
    """After copy i's agent step (failed: it crashed): its reward, returned with whether the
    step ended at its last goal (task [goal_radius, final_goal_ends]); the goal moves on when a
    goal is reached; its observation into out[i] (finish_observation)."""
    # products, not ** 2: CPython's pow and numba's differ in the last bit
    dx, dy, dz = s[POS] - goal[i, 0], s[POS + 1] - goal[i, 1], s[POS + 2] - goal[i, 2]
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    wx, wy, wz = s[RATE], s[RATE + 1], s[RATE + 2]
    rate = math.sqrt(wx * wx + wy * wy + wz * wz)
    change = 0.0
    for k in range(4):
        e = action[k] - last_action[i, k]
        change += e * e
        last_action[i, k] = action[k]
    alive, w_distance, w_rate, w_change, w_goal, w_crash = weights
    r = alive - w_distance * d - w_rate * rate - w_change * change
    reached = d < task[0] and not failed
    done = False
    if reached:
        r += w_goal
        if goal_index[i] + 1 < n_goals[i]:
            goal_index[i] += 1
            for k in range(3):
                goal[i, k] = goals[i, goal_index[i], k]
        else:
            done = task[1] != 0.0
    if failed:
        r -= w_crash
    if not math.isfinite(r):
        r = -w_crash
    steps[i] += 1
    observe(i, s, goal, last_action, matrix, noise, steps[i], readout, out)
    return r, done


def observe(i, s, goal, last_action, matrix, noise, step, readout, out):
    """out[i] = copy i's observation (quadsim.envs.core's docstring) after `step` agent steps,
    with the mocap noise row noise[i, step] when noise has rows: [position (3) m, attitude (3) rad, a
    small body-frame rotation]. readout: the maze's (occupied, origin, resolution, shape,
    radius, offsets), or occupied of no cells."""
    o = out[i]
    qw, qx, qy, qz = s[QUAT], s[QUAT + 1], s[QUAT + 2], s[QUAT + 3]
    px, py, pz = s[POS], s[POS + 1], s[POS + 2]
    if noise.shape[1]:
        e = noise[i, min(step, noise.shape[1] - 1)]
        px, py, pz = px + e[0], py + e[1], pz + e[2]
        hx, hy, hz = 0.5 * e[3], 0.5 * e[4], 0.5 * e[5]  # q * [1, e / 2]: exp of the small rotation, to first order
        qw, qx, qy, qz = (qw - qx * hx - qy * hy - qz * hz, qx + qw * hx + qy * hz - qz * hy,
                          qy + qw * hy + qz * hx - qx * hz, qz + qw * hz + qx * hy - qy * hx)
    o[0], o[1], o[2] = px - goal[i, 0], py - goal[i, 1], pz - goal[i, 2]
    qw, qx, qy, qz = unit_quaternion(qw, qx, qy, qz)
    if matrix:
        r = matrix_from_quaternion(qw, qx, qy, qz)
        for k in range(9):
            o[3 + k] = r[k]
        j = 12
    else:
        o[3], o[4], o[5], o[6] = qw, qx, qy, qz
        j = 7
    for k in range(6):
        o[j + k] = s[VEL + k]
    for k in range(4):
        o[j + 6 + k] = last_action[i, k]
    j += 10
    occupied, origin, resolution, shape, radius, offsets = readout
    if occupied.size:
        cx = min(max(math.floor((s[POS] - origin[0]) / resolution[0]), -1), shape[0]) + radius
        cy = min(max(math.floor((s[POS + 1] - origin[1]) / resolution[1]), -1), shape[1]) + radius
        cz = min(max(math.floor((s[POS + 2] - origin[2]) / resolution[2]), -1), shape[2]) + radius
        for k in range(offsets.shape[0]):
            o[j + k] = occupied[cx + offsets[k, 0], cy + offsets[k, 1], cz + offsets[k, 2]]
    for k in range(o.shape[0]):
        if not math.isfinite(o[k]):
            o[k] = 0.0 if o[k] != o[k] else (1e6 if o[k] > 0 else -1e6)
