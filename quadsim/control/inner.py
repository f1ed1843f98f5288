"""Built-in inner loops' law and constants: the CTBR and thrust + attitude command levels turned
into body moments (flown every step by quadsim.control.actuation, the constants folded here).

Both are the attitude half of the report's geometric controller (Lee et al.), with its gains:

    attitude:  M = J (-K_R e_R - K_w w) + w x J w,   e_R = 1/2 vee(R_d^T R - R^T R_d)
    body rate: M = J (-K_w (w - w_cmd)) + w x J w

K_R = diag(4000, 4000, 3000) 1/s^2 and K_w = diag(170, 170, 325) 1/s (the report's section II),
multiplied by the inertia J. The collective thrust passes through unchanged; the mixer then
applies the rotors' limits as for every other level.
"""

from __future__ import annotations

from math import sqrt

from quadsim.control.se3 import Gains
from quadsim.world.vehicle import Vehicle


class InnerLoops:
    """The inner loops' constants for a vehicle, folded once (quadsim.control.actuation flies
    them on plain floats, with the mixer, in the function it calls every step):

        M_x = a_x s v_ex - r_x e_wx + g_x w_y w_z,  and so on for y and z,

    with e_w = w - w_cmd (CTBR) or w (attitude); e_R = 2 s v_e, s = w_e / |q_d|^2, from the
    error quaternion (w_e, v_e) = conj(q_d) q (attitude_error, the state's quaternion of unit
    length); the attitude gains a = -2 J K_R, the rate gains r = J K_w, and w x J w = (g_x w_y
    w_z, ...) with g = (J_z - J_y, J_x - J_z, J_y - J_x). Equal to the equations above within
    rounding (tests/test_inner_loops.py). _rate_moments is the law with its errors given, for
    loops that make their own (the profiled path's attitude loop)."""

    def __init__(self, vehicle: Vehicle, gains: Gains = Gains()):
        self.inertia = jx, jy, jz = tuple(map(float, vehicle.inertia))
        self.k_rot = tuple(map(float, gains.k_rot))
        self.k_rate = tuple(map(float, gains.k_rate))
        self.attitude_gains = tuple(-2.0 * j * k for j, k in zip(self.inertia, self.k_rot))
        self.rate_gains = tuple(j * k for j, k in zip(self.inertia, self.k_rate))
        self.gyroscopic = (jz - jy, jx - jz, jy - jx)
        self._rate_moments = _rate_moments(self.inertia, self.k_rot, self.k_rate)


def _rate_moments(inertia, k_rot, k_rate):
    """rate_moments(wx, wy, wz, ewx, ewy, ewz, erx, ery, erz) = J (-K_R e_R - K_w e_w) + w x J w,
    the constants bound as closure variables (cheaper than attributes every step)."""
    jx, jy, jz = inertia
    krx, kry, krz = k_rot
    kwx, kwy, kwz = k_rate

    def rate_moments(wx, wy, wz, ewx, ewy, ewz, erx, ery, erz):
        hx, hy, hz = jx * wx, jy * wy, jz * wz
        return (jx * (-krx * erx - kwx * ewx) + (wy * hz - wz * hy),
                jy * (-kry * ery - kwy * ewy) + (wz * hx - wx * hz),
                jz * (-krz * erz - kwz * ewz) + (wx * hy - wy * hx))

    return rate_moments


def mujoco_layout(state) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(qpos, qvel) in MuJoCo's layout with the attitude and body rates of `state` (a
    quadsim.control.protocol.State), the quaternion normalised (an estimate's may not be
    of unit length); the position and velocity slots are zero."""
    w, x, y, z = state.quaternion.tolist()
    n = sqrt(w * w + x * x + y * y + z * z) or 1.0
    return (0.0, 0.0, 0.0, w / n, x / n, y / n, z / n), (0.0, 0.0, 0.0, *state.angular_velocity.tolist())


def attitude_error(desired, actual) -> tuple[float, float, float]:
    """e_R = 1/2 vee(R_d^T R - R^T R_d) for quaternions [w, x, y, z] (body to world); rad-like,
    body frame, zero when they agree (q and -q are the same attitude). R_d^T R is the rotation
    of q_e = conj(q_d) q, and for a unit q_e = (w, v) 1/2 vee(R_e - R_e^T) = 2 w v; so e_R =
    2 w_e v_e / (|q_d|^2 |q|^2), which normalises both (~40 flops, not two matrices)."""
    dw, dx, dy, dz = desired
    w, x, y, z = actual
    ew = dw * w + dx * x + dy * y + dz * z
    ex = dw * x - dx * w - dy * z + dz * y
    ey = dw * y - dy * w - dz * x + dx * z
    ez = dw * z - dz * w - dx * y + dy * x
    s = 2.0 * ew / ((dw * dw + dx * dx + dy * dy + dz * dz) * (w * w + x * x + y * y + z * z))
    return s * ex, s * ey, s * ez
