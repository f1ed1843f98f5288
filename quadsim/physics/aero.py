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
    9 floats; v, wind: world m/s; w: body rad/s; rotor_positions: the four body-frame hubs
    relative to the centre of mass, m; rotor_speeds: the four rotors' rad/s; k_d, k_z kg/rad;
    body_drag (c_x, c_y, c_z) N/(m/s)^2. Written out rotor by rotor (it runs every step), the
    sums in rotor order."""
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = rot
    ax, ay, az = v[0] - wind[0], v[1] - wind[1], v[2] - wind[2]
    bx = r0 * ax + r3 * ay + r6 * az
    by = r1 * ax + r4 * ay + r7 * az
    bz = r2 * ax + r5 * ay + r8 * az
    wx, wy, wz = w
    (x1, y1, z1), (x2, y2, z2), (x3, y3, z3), (x4, y4, z4) = rotor_positions
    o1, o2, o3, o4 = rotor_speeds
    # v_i = b + w x r_i, H_i = -o_i K v_i
    c1, c2, c3, c4 = -o1 * k_d, -o2 * k_d, -o3 * k_d, -o4 * k_d
    h1x, h1y, h1z = c1 * (bx + wy * z1 - wz * y1), c1 * (by + wz * x1 - wx * z1), -o1 * k_z * (bz + wx * y1 - wy * x1)
    h2x, h2y, h2z = c2 * (bx + wy * z2 - wz * y2), c2 * (by + wz * x2 - wx * z2), -o2 * k_z * (bz + wx * y2 - wy * x2)
    h3x, h3y, h3z = c3 * (bx + wy * z3 - wz * y3), c3 * (by + wz * x3 - wx * z3), -o3 * k_z * (bz + wx * y3 - wy * x3)
    h4x, h4y, h4z = c4 * (bx + wy * z4 - wz * y4), c4 * (by + wz * x4 - wx * z4), -o4 * k_z * (bz + wx * y4 - wy * x4)
    fx = 0.0 + h1x + h2x + h3x + h4x
    fy = 0.0 + h1y + h2y + h3y + h4y
    fz = 0.0 + h1z + h2z + h3z + h4z
    mx = 0.0 + (y1 * h1z - z1 * h1y) + (y2 * h2z - z2 * h2y) + (y3 * h3z - z3 * h3y) + (y4 * h4z - z4 * h4y)
    my = 0.0 + (z1 * h1x - x1 * h1z) + (z2 * h2x - x2 * h2z) + (z3 * h3x - x3 * h3z) + (z4 * h4x - x4 * h4z)
    mz = 0.0 + (x1 * h1y - y1 * h1x) + (x2 * h2y - y2 * h2x) + (x3 * h3y - y3 * h3x) + (x4 * h4y - y4 * h4x)
    cx, cy, cz = body_drag
    if cx or cy or cz:
        s = sqrt(bx * bx + by * by + bz * bz)
        fx, fy, fz = fx - s * cx * bx, fy - s * cy * by, fz - s * cz * bz
    return fx, fy, fz, mx, my, mz


def add_ground_effect(fz, mx, my, r6, r7, r8, z, thrusts, rotor_positions, floor, scale, h_clip):
    """(fz, mx, my) plus the ground effect of the four rotors (body frame, N and N m), in rotor
    order: rotor i, its hub at height h_i above `floor` (m; z the centre of mass's height, r6-r8
    the last row of R), thrusting `thrusts[i]` (N), adds thrusts[i] scale / max(h_i, h_clip)^2 along
    its axis, scale = C r^2 / 16: ground_effect_gain's C (r / 4h)^2, written out."""
    (x1, y1, z1), (x2, y2, z2), (x3, y3, z3), (x4, y4, z4) = rotor_positions
    t1, t2, t3, t4 = thrusts
    clip2 = h_clip * h_clip
    h = z + r6 * x1 + r7 * y1 + r8 * z1 - floor
    e = t1 * scale / (h * h if h > h_clip else clip2)
    fz, mx, my = fz + e, mx + y1 * e, my - x1 * e
    h = z + r6 * x2 + r7 * y2 + r8 * z2 - floor
    e = t2 * scale / (h * h if h > h_clip else clip2)
    fz, mx, my = fz + e, mx + y2 * e, my - x2 * e
    h = z + r6 * x3 + r7 * y3 + r8 * z3 - floor
    e = t3 * scale / (h * h if h > h_clip else clip2)
    fz, mx, my = fz + e, mx + y3 * e, my - x3 * e
    h = z + r6 * x4 + r7 * y4 + r8 * z4 - floor
    e = t4 * scale / (h * h if h > h_clip else clip2)
    return fz + e, mx + y4 * e, my - x4 * e


def ground_effect_gain(height: float, prop_radius: float, coeff: float) -> float:
    """Extra thrust as a fraction of a rotor's own, at `height` (m) of its hub above the floor:
    C (r / (4 h))^2, with h clipped so that it never exceeds GROUND_EFFECT_MAX_GAIN."""
    h_clip = 0.25 * prop_radius * sqrt(coeff / GROUND_EFFECT_MAX_GAIN)
    h = height if height > h_clip else h_clip
    q = prop_radius / (4.0 * h)
    return coeff * q * q
