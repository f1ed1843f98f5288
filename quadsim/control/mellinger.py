"""The Crazyflie firmware's Mellinger controller (Mellinger & Kumar, ICRA 2011, with the
firmware's integral terms and rate D-term), in SI at the edges.

From github:bitcraze/crazyflie-firmware, src/modules/src/controller/controller_mellinger.c,
everything at ATTITUDE_RATE (500 Hz, src/modules/interface/stabilizer_types.h), errors as
reference minus state:

    F_des = m (a_ref + g e3) + kp e_p + kd e_v + ki int(e_p)        (N; integral clamped per axis)
    T     = F_des . z_B,   z_B,des = F_des / |F_des|,   x_C = [cos yaw, sin yaw, 0]
    y_B,des = z_B,des x x_C (normalised),   x_B,des = y_B,des x z_B,des
    e_R   = vee(R_des^T R - R^T R_des)       (no factor 1/2, unlike Lee's; the firmware's own)
    M     = -kR e_R + kw e_w + ki_m int(-e_R) + kd_omega d(e_w)/dt,   e_w = w_des - w

with w_des the body rates the high-level commander derives from the trajectory's jerk
(src/modules/src/pptraj.c: h = (j - (z.j) z) / |a + g|, w_des = [-h.y_B, h.x_B, yaw_rate z_B.z]),
and the kd_omega term on roll and pitch only. The gains are forces for the firmware's 27 g
Crazyflie (kp: N/m) and moments on its PWM scale; `quadsim.control.firmware.FirmwareUnits`
turns M into N m, and kp, kd, ki are multiplied by m / CF_MASS, so that on this vehicle every
gain gives the acceleration it gives the Crazyflie (the feed-forward uses this vehicle's mass).

Where this departs from the firmware, and why:
- It reads quadsim's state instead of the firmware's estimator and gyro; the reference is the
  high-level commander's full-state setpoint (position, velocity, acceleration, yaw, the rates
  above; mode.x = modeAbs), the only mode ported.
- Thrust leaves in newtons: the firmware multiplies T by massThrust to get PWM, and the power
  distribution's PWM is turned back into newtons by that same factor, so the two cancel,
  except where the power distribution's upper cap lowers it (`FirmwareUnits.command`).
  Below zero, quadsim's mixer saturation applies.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import cos, sin, sqrt

from quadsim.control.firmware import ATTITUDE_RATE, FirmwareUnits, RateGate, clamp
from quadsim.control.protocol import ThrustMoments
from quadsim.control.rotation import matrix_from_quaternion
from quadsim.world.vehicle import Vehicle


@dataclass(frozen=True)
class MellingerGains:
    """The firmware's defaults (controller_mellinger.c, g_self). Position: kp N/m, kd N s/m,
    ki N/(m s), i_range m s. Attitude: kR PWM/rad, kw PWM s/rad, ki_m PWM/(rad s), i_range_m
    rad s, kd_omega_rp PWM s^2/rad."""

    kp_xy: float = 0.4
    kd_xy: float = 0.2
    ki_xy: float = 0.05
    i_range_xy: float = 2.0
    kp_z: float = 1.25
    kd_z: float = 0.4
    ki_z: float = 0.05
    i_range_z: float = 0.4
    kR_xy: float = 70000.0
    kw_xy: float = 20000.0
    ki_m_xy: float = 0.0
    i_range_m_xy: float = 1.0
    kR_z: float = 60000.0
    kw_z: float = 12000.0
    ki_m_z: float = 500.0
    i_range_m_z: float = 1500.0
    kd_omega_rp: float = 200.0


MOMENT_LIMIT = 32000.0  # PWM, the clamp on control->roll/pitch/yaw in controller_mellinger.c


class Mellinger:
    """update(t, state, reference) -> ThrustMoments, at ATTITUDE_RATE (500 Hz) decimated by t;
    between runs the last command is held. Call it at 500 Hz or faster."""

    def __init__(self, vehicle: Vehicle, gains: MellingerGains = MellingerGains()):
        self.gains, self.units = gains, FirmwareUnits(vehicle)
        self.mass, self.gravity = float(vehicle.mass), float(vehicle.gravity)
        r = self.units.mass_ratio
        g = gains
        self.kp = (g.kp_xy * r, g.kp_xy * r, g.kp_z * r)
        self.kd = (g.kd_xy * r, g.kd_xy * r, g.kd_z * r)
        self.ki = (g.ki_xy * r, g.ki_xy * r, g.ki_z * r)
        self.gate = RateGate(ATTITUDE_RATE)
        self.dt = 1.0 / ATTITUDE_RATE
        self.reset()

    def reset(self) -> None:
        self._forget()
        self.gate.reset()
        self.command = ThrustMoments(0.0, (0.0, 0.0, 0.0))

    def _forget(self) -> None:
        """controllerMellingerReset: the integrals (and the D term's memory)."""
        self.i_pos = [0.0, 0.0, 0.0]
        self.i_att = [0.0, 0.0, 0.0]
        self.previous_rate_error = None  # roll, pitch e_w at the last run

    def update(self, t, state, reference) -> ThrustMoments:
        if not self.gate.due(t):
            return self.command
        g, dt, m = self.gains, self.dt, self.mass
        px, py, pz = reference.position.tolist()
        rvx, rvy, rvz = reference.velocity.tolist()
        ax, ay, az = reference.acceleration.tolist()
        jx, jy, jz = reference.jerk.tolist()
        yaw, yaw_rate = float(reference.yaw), float(reference.yaw_rate)
        x, y, z = state.position.tolist()
        vx, vy, vz = state.velocity.tolist()
        qw, qx, qy, qz = state.quaternion.tolist()
        wx, wy, wz = state.angular_velocity.tolist()

        ep = (px - x, py - y, pz - z)
        ev = (rvx - vx, rvy - vy, rvz - vz)
        ranges = (g.i_range_xy, g.i_range_xy, g.i_range_z)
        for i in range(3):
            self.i_pos[i] = clamp(self.i_pos[i] + ep[i] * dt, ranges[i])
        kp, kd, ki, ip = self.kp, self.kd, self.ki, self.i_pos
        fx = m * ax + kp[0] * ep[0] + kd[0] * ev[0] + ki[0] * ip[0]
        fy = m * ay + kp[1] * ep[1] + kd[1] * ev[1] + ki[1] * ip[1]
        fz = m * (az + self.gravity) + kp[2] * ep[2] + kd[2] * ev[2] + ki[2] * ip[2]

        r = matrix_from_quaternion(qw, qx, qy, qz)
        thrust = fx * r[2] + fy * r[5] + fz * r[8]
        zd = _unit(fx, fy, fz)
        cy, sy = cos(yaw), sin(yaw)
        yd = _unit(*_cross(zd, (cy, sy, 0.0)))
        xd = _cross(yd, zd)
        er = _rotation_error((xd, yd, zd), r)
        wd = flat_body_rates(ax, ay, az + self.gravity, jx, jy, jz, yaw, yaw_rate)
        ew = (wd[0] - wx, wd[1] - wy, wd[2] - wz)

        if self.previous_rate_error is None:
            d_roll = d_pitch = 0.0
        else:
            d_roll = (ew[0] - self.previous_rate_error[0]) / dt
            d_pitch = (ew[1] - self.previous_rate_error[1]) / dt
        self.previous_rate_error = (ew[0], ew[1])
        ia = self.i_att
        ia[0] = clamp(ia[0] - er[0] * dt, g.i_range_m_xy)
        ia[1] = clamp(ia[1] - er[1] * dt, g.i_range_m_xy)
        ia[2] = clamp(ia[2] - er[2] * dt, g.i_range_m_z)
        mx = -g.kR_xy * er[0] + g.kw_xy * ew[0] + g.ki_m_xy * ia[0] + g.kd_omega_rp * d_roll
        my = -g.kR_xy * er[1] + g.kw_xy * ew[1] + g.ki_m_xy * ia[1] + g.kd_omega_rp * d_pitch
        mz = -g.kR_z * er[2] + g.kw_z * ew[2] + g.ki_m_z * ia[2]
        if thrust <= 0.0:  # the firmware idles the motors and forgets its integrals
            self._forget()
            self.command = ThrustMoments(0.0, (0.0, 0.0, 0.0))
            return self.command
        # Body (FLU) moments on the firmware's scale -> the power distribution's inputs
        # (pitch nose up, yaw negated, as controller_mellinger.c hands them over) -> N m.
        self.command = self.units.command(self.units.pwm(thrust), clamp(mx, MOMENT_LIMIT),
                                          -clamp(my, MOMENT_LIMIT), -clamp(mz, MOMENT_LIMIT))
        return self.command


def flat_body_rates(ax, ay, az_plus_g, jx, jy, jz, yaw, yaw_rate) -> tuple[float, float, float]:
    """Body rates (rad/s) the trajectory's jerk calls for, as the firmware's pptraj.c derives
    them for the high-level commander's setpoint: z_B along a + g, h = (j - (z_B.j) z_B) / |a + g|,
    w = [-h.y_B, h.x_B, yaw_rate z_B.z] with y_B = z_B x [cos yaw, sin yaw, 0] normalised."""
    norm = sqrt(ax * ax + ay * ay + az_plus_g * az_plus_g)
    if norm < 1e-9:  # a reference in free fall: no thrust direction to turn
        return 0.0, 0.0, yaw_rate
    zb = (ax / norm, ay / norm, az_plus_g / norm)
    cy, sy = cos(yaw), sin(yaw)
    yb = _unit(*_cross(zb, (cy, sy, 0.0)))
    xb = _cross(yb, zb)
    zj = zb[0] * jx + zb[1] * jy + zb[2] * jz
    hx, hy, hz = (jx - zj * zb[0]) / norm, (jy - zj * zb[1]) / norm, (jz - zj * zb[2]) / norm
    return (-(hx * yb[0] + hy * yb[1] + hz * yb[2]), hx * xb[0] + hy * xb[1] + hz * xb[2], yaw_rate * zb[2])


def _unit(x, y, z):
    n = sqrt(x * x + y * y + z * z)
    return (x / n, y / n, z / n) if n > 1e-12 else (0.0, 0.0, 1.0)


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _rotation_error(desired_columns, r):
    """vee(R_d^T R - R^T R_d), R_d given by its columns and R row-major (9 floats)."""
    def m(i, j):  # (R_d^T R)[i][j] = column i of R_d . column j of R
        c = desired_columns[i]
        return c[0] * r[j] + c[1] * r[3 + j] + c[2] * r[6 + j]
    return (m(2, 1) - m(1, 2), m(0, 2) - m(2, 0), m(1, 0) - m(0, 1))
