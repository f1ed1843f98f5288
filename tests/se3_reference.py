"""The report's SE(3) controller written plainly with numpy from its equations (DESIGN.md; Lee
et al. 2010), with the body-rate feed-forward of Mellinger & Kumar 2011's differential
flatness, for tests to hold quadsim.control.se3 and the profiled loop's split of it against:

    F_des = m (a - K_d e_v - K_p e_p - K_i int(e_p) + g e3), at most THRUST_HEADROOM of the
            rotors' thrust: its vertical part kept, its horizontal part shortened
    u1 = F_des . R e3,   b3 = F_des / |F_des|,   b2 = b3 x [cos psi, sin psi, 0] / |.|,
    R_d = [b2 x b3, b2, b3]
    w_d: the body rate of R_d while F_des moves at m j (the reference's jerk) and psi at
         psi_rate, vee(R_d^T dR_d/dt) by central differences, for x and y; for z, Mellinger &
         Kumar's r = psi_rate e3 . b3, which the controller flies (the exact z rate of this
         R_d differs from it where the thrust is tilted)
    e_R = 1/2 vee(R_d^T R - R^T R_d),   e_w = w - w_d,   M = J (-K_R e_R - K_w e_w) + w x J w

The report's law has no angular-acceleration feed-forward (J dw_d/dt), so the reference's snap
changes nothing. R comes from scipy, never from quadsim.control.rotation.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from quadsim.control.layout import REF_ACCELERATION, REF_JERK, REF_POSITION, REF_VELOCITY, REF_YAW, REF_YAW_RATE
from quadsim.control.se3 import INTEGRAL_LIMIT, THRUST_HEADROOM

E3 = np.array([0.0, 0.0, 1.0])


def vee(s: np.ndarray) -> np.ndarray:
    return np.array([s[2, 1], s[0, 2], s[1, 0]])


def world_from_body(quaternion_wxyz) -> np.ndarray:
    return Rotation.from_quat(quaternion_wxyz, scalar_first=True).as_matrix()


def desired_force(vehicle, gains, position, velocity, ref, integral, dt):
    """(F_des N world, the position-error integral after this step, F_des before the thrust cap)."""
    r = np.asarray(ref, dtype=float)
    e_p, e_v = np.asarray(position) - r[REF_POSITION], np.asarray(velocity) - r[REF_VELOCITY]
    integral = np.asarray(integral, dtype=float)
    if any(gains.ki):
        integral = np.clip(integral + e_p * dt, -INTEGRAL_LIMIT, INTEGRAL_LIMIT)
    f = vehicle.mass * (r[REF_ACCELERATION] - np.multiply(gains.kd, e_v) - np.multiply(gains.kp, e_p)
                        - np.multiply(gains.ki, integral) + vehicle.gravity * E3)
    uncapped, cap = f.copy(), THRUST_HEADROOM * float(np.sum(vehicle.thrust_max))
    if np.linalg.norm(f) > cap:
        if abs(f[2]) >= cap:
            f = np.array([0.0, 0.0, np.clip(f[2], -cap, cap)])
        else:
            f[:2] *= np.sqrt(cap ** 2 - f[2] ** 2) / np.linalg.norm(f[:2])
    return f, integral, uncapped


def desired_attitude(force, yaw) -> np.ndarray:
    """R_d = [b2 x b3, b2, b3] of the force F_des and the yaw psi."""
    b3 = force / np.linalg.norm(force)
    b2 = np.cross(b3, [np.cos(yaw), np.sin(yaw), 0.0])
    b2 /= np.linalg.norm(b2)
    return np.column_stack([np.cross(b2, b3), b2, b3])


def desired_body_rate(force, force_rate, yaw, yaw_rate, step: float = 1e-6) -> np.ndarray:
    """w_d (rad/s, the desired body frame) while the force moves at force_rate (N/s) and the yaw
    at yaw_rate (rad/s): see the module docstring."""
    rd = desired_attitude(force, yaw)
    later = desired_attitude(force + step * force_rate, yaw + step * yaw_rate)
    earlier = desired_attitude(force - step * force_rate, yaw - step * yaw_rate)
    w = vee(rd.T @ (later - earlier) / (2 * step))
    return np.array([w[0], w[1], yaw_rate * rd[2, 2]])


def se3_reference(vehicle, gains, qpos, qvel, ref, integral=(0.0, 0.0, 0.0), dt=0.002):
    """(u1 N, M (3,) N m body, the integral after this step) for MuJoCo's qpos (7,), qvel (6,)
    and a reference row (quadsim.control.layout)."""
    r = np.asarray(ref, dtype=float)
    R = world_from_body(qpos[3:7])
    w = np.asarray(qvel[3:6], dtype=float)
    force, integral, _ = desired_force(vehicle, gains, qpos[0:3], qvel[0:3], r, integral, dt)
    rd = desired_attitude(force, r[REF_YAW])
    w_d = desired_body_rate(force, vehicle.mass * r[REF_JERK], r[REF_YAW], r[REF_YAW_RATE])
    e_r = 0.5 * vee(rd.T @ R - R.T @ rd)
    J = np.diag(vehicle.inertia)
    moments = J @ (-np.multiply(gains.k_rot, e_r) - np.multiply(gains.k_rate, w - w_d)) + np.cross(w, J @ w)
    return float(force @ R[:, 2]), moments, integral
