"""Aerodynamic forces on the airframe, on plain floats (they run every physics step).

Rotor drag and induced inflow, as RotorPy's `Multirotor.compute_body_wrench` defines them
(RotorPy 3.0, rotorpy/vehicles/multirotor.py): each rotor i sees the air velocity

    v_i = R^T (v - w) + omega_body x r_i        (body frame; v the body's velocity, w the wind)

and feels, at its hub, H_i = -Omega_i diag(k_d, k_d, k_z) v_i with Omega_i its speed (rad/s):
drag in the rotor plane and a loss of thrust when climbing into the inflow. Parasitic drag acts
at the centre of mass, D = -|v_a| diag(c_x, c_y, c_z) v_a with v_a = R^T (v - w).

Ground effect: gym-pybullet-drones' per-rotor Cheeseman-Bennett term (gym_pybullet_drones/envs/
BaseAviary.py, _groundEffect; Cheeseman & Bennett 1955, "The effect of the ground on a
helicopter rotor in forward flight", ARC R&M 3021): rotor i at height h_i above the floor adds
T_i C (r / (4 h_i))^2 along its axis, with h_i clipped below at h_clip so that the gain never
exceeds 4/15 (their GND_EFF_H_CLIP, which is 0.25 r sqrt(15 C / 4) for any rotor).
"""

from __future__ import annotations

from math import sqrt

GROUND_EFFECT_MAX_GAIN = 4.0 / 15.0  # gym-pybullet-drones' cap, the gain at h_clip


def aero_wrench(rot, v, wind, w, rotor_positions, rotor_speeds, k_d, k_z, body_drag):
    """Body-frame force (N) and moment about the centre of mass (N m) of rotor drag, induced
    inflow and parasitic drag: (fx, fy, fz, mx, my, mz). rot: R (body to world) row-major,
    9 floats; v, wind: world m/s; w: body rad/s; rotor_positions: body-frame hubs relative to the
    centre of mass, m;
    rotor_speeds rad/s; k_d, k_z kg/rad; body_drag (c_x, c_y, c_z) N/(m/s)^2."""
    ax, ay, az = v[0] - wind[0], v[1] - wind[1], v[2] - wind[2]
    bx = rot[0] * ax + rot[3] * ay + rot[6] * az
    by = rot[1] * ax + rot[4] * ay + rot[7] * az
    bz = rot[2] * ax + rot[5] * ay + rot[8] * az
    wx, wy, wz = w
    fx = fy = fz = mx = my = mz = 0.0
    for (rx, ry, rz), om in zip(rotor_positions, rotor_speeds):  # v_i = b + w x r_i, H_i = -om K v_i
        hx = -om * k_d * (bx + wy * rz - wz * ry)
        hy = -om * k_d * (by + wz * rx - wx * rz)
        hz = -om * k_z * (bz + wx * ry - wy * rx)
        fx, fy, fz = fx + hx, fy + hy, fz + hz
        mx += ry * hz - rz * hy
        my += rz * hx - rx * hz
        mz += rx * hy - ry * hx
    cx, cy, cz = body_drag
    if cx or cy or cz:
        s = sqrt(bx * bx + by * by + bz * bz)
        fx, fy, fz = fx - s * cx * bx, fy - s * cy * by, fz - s * cz * bz
    return fx, fy, fz, mx, my, mz


def ground_effect_gain(height: float, prop_radius: float, coeff: float) -> float:
    """Extra thrust as a fraction of a rotor's own, at `height` (m) of its hub above the floor:
    C (r / (4 h))^2, with h clipped so that it never exceeds GROUND_EFFECT_MAX_GAIN."""
    h_clip = 0.25 * prop_radius * sqrt(coeff / GROUND_EFFECT_MAX_GAIN)
    h = height if height > h_clip else h_clip
    q = prop_radius / (4.0 * h)
    return coeff * q * q
