"""Built-in inner loops: the CTBR and thrust + attitude command levels turned into body moments.

Both are the attitude half of the report's geometric controller (Lee et al.), with its gains:

    attitude:  M = J (-K_R e_R - K_w w) + w x J w,   e_R = 1/2 vee(R_d^T R - R^T R_d)
    body rate: M = J (-K_w (w - w_cmd)) + w x J w

K_R = diag(4000, 4000, 3000) 1/s^2 and K_w = diag(170, 170, 325) 1/s (the report's section II),
multiplied by the inertia J. The collective thrust passes through unchanged; the mixer then
applies the rotors' limits as for every other level. Plain floats: these run every step.
"""

from __future__ import annotations

from math import sqrt

from quadsim.control.mixer import mix, mixer_constants
from quadsim.control.protocol import CTBR, ThrustAttitude, ThrustMoments
from quadsim.control.se3 import Gains
from quadsim.vehicle import Vehicle


class InnerLoops:
    """The inner loops of a vehicle. `wrench(command, qpos, qvel)` is the plug-in loop's one
    function for the three wrench levels (ThrustMoments, CTBR, ThrustAttitude): (u1, Mx, My,
    Mz, f1, f2, f3, f4), the wrench (N, N m, body frame) and the four rotor thrusts the mixer
    makes of it, on the vehicle's state in MuJoCo's layout (qpos (7,), qvel (6,) sequences of
    floats, the quaternion of unit length as MuJoCo keeps it; the position and velocity
    unused). moments(command, state) is the same on a quadsim.control.protocol.State. Stateless,
    so reset() has nothing to forget."""

    def __init__(self, vehicle: Vehicle, gains: Gains = Gains()):
        self.inertia = tuple(map(float, vehicle.inertia))
        self.k_rot = tuple(map(float, gains.k_rot))
        self.k_rate = tuple(map(float, gains.k_rate))
        self._rate_moments = _rate_moments(self.inertia, self.k_rot, self.k_rate)
        self.wrench = _wrench(self.inertia, self.k_rot, self.k_rate, mixer_constants(vehicle))

    def reset(self) -> None:
        pass

    def moments(self, command, state) -> tuple[float, float, float]:
        if not isinstance(command, (CTBR, ThrustAttitude)):
            raise TypeError(f"InnerLoops takes CTBR or ThrustAttitude, got {type(command).__name__}")
        return self.wrench(command, *mujoco_layout(state))[1:4]


def _rate_moments(inertia, k_rot, k_rate):
    """rate_moments(wx, wy, wz, ewx, ewy, ewz, erx, ery, erz) = J (-K_R e_R - K_w e_w) + w x J w,
    for loops that make their own errors (the profiled path's attitude loop); the constants
    bound as closure variables (cheaper than attributes every step)."""
    jx, jy, jz = inertia
    krx, kry, krz = k_rot
    kwx, kwy, kwz = k_rate

    def rate_moments(wx, wy, wz, ewx, ewy, ewz, erx, ery, erz):
        hx, hy, hz = jx * wx, jy * wy, jz * wz
        return (jx * (-krx * erx - kwx * ewx) + (wy * hz - wz * hy),
                jy * (-kry * ery - kwy * ewy) + (wz * hx - wx * hz),
                jz * (-krz * erz - kwz * ewz) + (wx * hy - wy * hx))

    return rate_moments


def x_layout(mc) -> bool:
    """Whether the mixer constants `mc` (quadsim.control.mixer.mixer_constants) are the
    Crazyflie's X: every rotor the same share of u1 and, per moment, the same magnitude with
    the signs (-, -, +, +) for Mx, (-, +, +, -) for My and (-, +, -, +) for Mz, exactly."""
    rows = (mc[0:4], mc[4:8], mc[8:12], mc[12:16])
    signs = ((1, -1, -1, -1), (1, -1, 1, 1), (1, 1, 1, -1), (1, 1, -1, 1))
    first = mc[0:4]
    return all(v == s * abs(f) and f != 0.0 for row, sign in zip(rows, signs)
               for v, s, f in zip(row, sign, first))


def _wrench(inertia, k_rot, k_rate, mc):
    """The wrench levels' function (InnerLoops.wrench), its constants folded once and bound
    as closure variables: ~70 float operations for an attitude command, where CPython pays
    ~9 ns each. With e_w = w - w_cmd (CTBR) or w (attitude), e_R = s v_e (attitude_error, the
    quaternion of unit length) and w x J w = ((J_z - J_y) w_y w_z, ...):

        M_x = -(2 J_x K_Rx) s v_ex - J_x K_wx e_wx + (J_z - J_y) w_y w_z,  and so on,

    equal to the equations in the module's docstring within rounding. The mixer's unsaturated
    case is written out for an X layout (x_layout: four products, not sixteen, the same bits
    as `mix`); a saturated command, or another layout, goes through `mix`."""
    jx, jy, jz = inertia
    krx, kry, krz = k_rot
    kwx, kwy, kwz = k_rate
    rx, ry, rz = jx * kwx, jy * kwy, jz * kwz  # the rate gains J K_w
    ax, ay, az = -2.0 * jx * krx, -2.0 * jy * kry, -2.0 * jz * krz  # the attitude gains -2 J K_R
    gx, gy, gz = jz - jy, jx - jz, jy - jx  # the gyroscopic w x J w
    x = x_layout(mc)
    share, cx, cy, cz = abs(mc[0]), abs(mc[1]), abs(mc[2]), abs(mc[3])  # the X's magnitudes
    lo, hi = mc[16], mc[17]

    def wrench(command, qpos, qvel):
        u1 = command.thrust
        level = type(command)
        if level is ThrustAttitude:  # v_e of conj(q_d) q; s = w_e / |q_d|^2, its 2 in the gains
            dw, dx, dy, dz = command.quaternion
            _, _, _, qw, qx, qy, qz = qpos
            _, _, _, wx, wy, wz = qvel
            s = (dw * qw + dx * qx + dy * qy + dz * qz) / (dw * dw + dx * dx + dy * dy + dz * dz)
            mx = ax * (s * (dw * qx - dx * qw - dy * qz + dz * qy)) - rx * wx + gx * wy * wz
            my = ay * (s * (dw * qy - dy * qw - dz * qx + dx * qz)) - ry * wy + gy * wz * wx
            mz = az * (s * (dw * qz - dz * qw - dx * qy + dy * qx)) - rz * wz + gz * wx * wy
        elif level is CTBR:
            px, py, pz = command.body_rates
            _, _, _, wx, wy, wz = qvel
            mx = rx * (px - wx) + gx * wy * wz
            my = ry * (py - wy) + gy * wz * wx
            mz = rz * (pz - wz) + gz * wx * wy
        else:  # ThrustMoments
            mx, my, mz = command.moments
        if x:
            t, mxc, myc, mzc = share * u1, cx * mx, cy * my, cz * mz
            p, q = t - mxc, t + mxc
            f1, f2, f3, f4 = p - myc - mzc, p + myc + mzc, q + myc - mzc, q - myc + mzc
            if lo <= f1 and f1 <= hi and lo <= f2 and f2 <= hi and lo <= f3 and f3 <= hi and lo <= f4 and f4 <= hi:
                return u1, mx, my, mz, f1, f2, f3, f4
        f1, f2, f3, f4 = mix(mc, u1, mx, my, mz)
        return u1, mx, my, mz, f1, f2, f3, f4

    return wrench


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
