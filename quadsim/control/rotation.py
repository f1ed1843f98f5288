"""Attitude conversions on plain floats, one home each: CPython and numba both run them
(quadsim.sim.jit), so the hot loops and the compiled kernels share them.

Conventions (DESIGN.md): a quaternion is MuJoCo's [w, x, y, z], of unit length, the rotation
body to world; a matrix is R = world_from_body as 9 floats, row-major (R[0][2] is the third
float); Euler angles are Z-Y-X, R = Rz(yaw) Ry(pitch) Rx(roll), rad; a rotation vector is the
axis times the angle, rad. scipy's Rotation and rerun order quaternions [x, y, z, w]
(quadsim.record.recording converts arrays at that boundary). tests/test_rotation.py checks
every function here against scipy.
"""

from __future__ import annotations

from math import asin, atan2, cos, sin, sqrt


def matrix_from_quaternion(w, x, y, z):
    """R (world_from_body, row-major, 9 floats) of the unit quaternion [w, x, y, z]. Each
    product is computed once: this runs every control step."""
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return (1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy),
            2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx),
            2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy))


def unit_quaternion(w, x, y, z):
    """[w, x, y, z] divided by its norm (an estimate's or a perturbed quaternion may not be of unit length)."""
    n = sqrt(w * w + x * x + y * y + z * z)
    return w / n, x / n, y / n, z / n


def quaternion_from_matrix(r11, r12, r13, r21, r22, r23, r31, r32, r33):
    """[w, x, y, z] (w >= 0) of the rotation matrix given row-major (Shepperd's method: the
    largest of the four squares first, so no division by a small number)."""
    trace = r11 + r22 + r33
    if trace > 0:
        s = 2.0 * sqrt(trace + 1.0)
        q = (0.25 * s, (r32 - r23) / s, (r13 - r31) / s, (r21 - r12) / s)
    elif r11 > r22 and r11 > r33:
        s = 2.0 * sqrt(1.0 + r11 - r22 - r33)
        q = ((r32 - r23) / s, 0.25 * s, (r12 + r21) / s, (r13 + r31) / s)
    elif r22 > r33:
        s = 2.0 * sqrt(1.0 + r22 - r11 - r33)
        q = ((r13 - r31) / s, (r12 + r21) / s, 0.25 * s, (r23 + r32) / s)
    else:
        s = 2.0 * sqrt(1.0 + r33 - r11 - r22)
        q = ((r21 - r12) / s, (r13 + r31) / s, (r23 + r32) / s, 0.25 * s)
    return q if q[0] >= 0 else (-q[0], -q[1], -q[2], -q[3])


def quaternion_from_euler(roll, pitch, yaw):
    """[w, x, y, z] of R = Rz(yaw) Ry(pitch) Rx(roll) (Z-Y-X Euler angles, rad)."""
    cr, sr = cos(roll / 2), sin(roll / 2)
    cp, sp = cos(pitch / 2), sin(pitch / 2)
    cy, sy = cos(yaw / 2), sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)


def euler_from_quaternion(w, x, y, z):
    """(roll, pitch, yaw) rad, Z-Y-X Euler angles of the unit quaternion [w, x, y, z]; pitch in
    [-pi/2, pi/2] (clipped there against rounding), roll and yaw in [-pi, pi]."""
    roll = atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = asin(max(-1.0, min(1.0, 2.0 * (w * y - x * z))))
    yaw = atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def quaternion_from_rotation_vector(rx, ry, rz):
    """[w, x, y, z] of the rotation by |r| rad about r / |r| (the identity below 1e-15 rad)."""
    a = sqrt(rx * rx + ry * ry + rz * rz)
    if a < 1e-15:
        return 1.0, 0.0, 0.0, 0.0
    s = sin(0.5 * a) / a
    return cos(0.5 * a), rx * s, ry * s, rz * s


def quaternion_product(aw, ax, ay, az, bw, bx, by, bz):
    """The Hamilton product a b of [aw, ax, ay, az] and [bw, bx, by, bz]: the rotation b, then a."""
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)
