"""The Crazyflie firmware's default controller: its cascade of PID loops, in SI at the edges.

From github:bitcraze/crazyflie-firmware (paths below are in that repository):

    position  (100 Hz)  x, y in the body-yaw frame, z: P(I) on position -> velocity setpoint
    velocity  (100 Hz)  PI on velocity -> roll, pitch (deg) and thrust (PWM)
    attitude  (500 Hz)  PI(D) on Euler angles (deg) -> body rate setpoint (deg/s)
    rate      (500 Hz)  PI(D) on body rates (deg/s) -> roll, pitch, yaw commands (int16)

src/modules/src/controller/controller_pid.c (the cascade and its rates),
position_controller_pid.c (position and velocity loops, limits, thrustBase/thrustMin),
attitude_pid_controller.c (attitude and rate loops, int16 saturation), src/modules/src/pid.c
(one PID: derivative on the measurement, integral clamp, output clamp, optional 2-pole
low-pass on the derivative) and src/utils/src/filter.c (that low-pass). Default gains, limits
and filter settings: src/platform/interface/platform_defaults_cf2.h and platform_defaults.h.
Thrust and moments leave in the firmware's units and are converted by
`quadsim.control.firmware.FirmwareUnits` (PWM -> N and N m, scaled to this vehicle).

Where this departs from the firmware, and why:
- It reads quadsim's state (true, or whatever estimator feeds it) instead of the firmware's
  estimator and gyro, and tracks the reference as the high-level commander hands it over
  (position, velocity, yaw; mode.x/y/z = modeAbs, crtp_commander_high_level.c). As in the
  firmware, the reference velocity and acceleration are not used: in modeAbs the position
  loop's output overwrites the velocity setpoint (positionController(), position_controller_pid.c
  @2e72179 lines 216-231; its kff terms multiply each loop's own setpoint and default to 0), so
  the vehicle trails a moving reference by v / kp (kp = 2 1/s), the velocity setpoint is
  capped at 1.1 m/s a axis (line 196) and the tilt at 20 degrees (lines 254-255). PID declares
  these to the planner as `feasibility_limits`, so that quadsim plans what it can follow.
  `PIDVelocityFeedforward` adds the reference velocity to the position loop's output (not in
  the firmware), within the same limits.
- Of the power distribution, the upper cap is kept (`FirmwareUnits.command`: the thrust gives
  way so no motor exceeds full scale); below zero, quadsim's mixer saturation applies.
- Floats throughout: no int16 truncation of r/2, p/2 in the mixing.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import cos, degrees, pi, radians, sin, tan

from quadsim.control.firmware import (ATTITUDE_RATE, INT16_MAX, POSITION_RATE, UINT16_MAX, FirmwareUnits, RateGate,
                                      clamp, legacy_euler_degrees)
from quadsim.control.protocol import ThrustMoments
from quadsim.planning.feasibility import FeasibilityLimits
from quadsim.world.vehicle import Vehicle


@dataclass(frozen=True)
class LoopGains:
    """One firmware PID: kp, ki, kd, kff, the integral limit (0: none) and the 2-pole low-pass
    cutoff on its derivative in Hz (0: off)."""

    kp: float
    ki: float
    kd: float
    kff: float = 0.0
    i_limit: float = 5000.0  # DEFAULT_PID_INTEGRATION_LIMIT, src/modules/interface/pid.h
    cutoff: float = 0.0


# src/platform/interface/platform_defaults_cf2.h (PID_*), integration limits as set by
# attitude_pid_controller.c (pidSetIntegralLimit); the attitude and rate filters are off
# (ATTITUDE_LPF_ENABLE, ATTITUDE_RATE_LPF_ENABLE false, platform_defaults.h); the position and
# velocity filters are on at 20 Hz (PID_POS_*_FILT_*, PID_VEL_*_FILT_*, platform_defaults.h).
ROLL_RATE = LoopGains(250.0, 500.0, 2.5, i_limit=33.3)
PITCH_RATE = LoopGains(250.0, 500.0, 2.5, i_limit=33.3)
YAW_RATE = LoopGains(120.0, 16.7, 0.0, i_limit=166.7)
ROLL = LoopGains(6.0, 3.0, 0.0, i_limit=20.0)
PITCH = LoopGains(6.0, 3.0, 0.0, i_limit=20.0)
YAW = LoopGains(6.0, 1.0, 0.35, i_limit=360.0)
VEL_X = LoopGains(25.0, 1.0, 0.0, cutoff=20.0)
VEL_Y = LoopGains(25.0, 1.0, 0.0, cutoff=20.0)
VEL_Z = LoopGains(25.0, 15.0, 0.0, cutoff=20.0)
POS_X = LoopGains(2.0, 0.0, 0.0, cutoff=20.0)
POS_Y = LoopGains(2.0, 0.0, 0.0, cutoff=20.0)
POS_Z = LoopGains(2.0, 0.5, 0.0, cutoff=20.0)

# src/platform/interface/platform_defaults_cf2.h
ROLL_PITCH_MAX = 20.0  # deg, PID_VEL_ROLL_MAX / PID_VEL_PITCH_MAX
THRUST_BASE = 36000.0  # PWM, PID_VEL_THRUST_BASE: "approximate throttle needed when in perfect hover"
THRUST_MIN = 20000.0  # PWM, PID_VEL_THRUST_MIN
VEL_MAX = 1.0  # m/s, PID_POS_VEL_X_MAX / _Y_ / _Z_
# src/modules/src/controller/position_controller_pid.c
RP_LIMIT_OVERHEAD = 1.10
VEL_MAX_OVERHEAD = 1.10
THRUST_SCALE = 1000.0  # PWM per unit of the z-velocity PID's output
# Of the roll/pitch clamp, what the planner may use; the rest is left for the velocity loop's corrections.
TILT_SHARE = 0.75


class LowPass2:
    """The firmware's 2-pole Butterworth low-pass (lpf2p in src/utils/src/filter.c)."""

    def __init__(self, sample_rate: float, cutoff: float):
        ohm = tan(pi * cutoff / sample_rate)
        c = 1.0 + 2.0 * cos(pi / 4.0) * ohm + ohm * ohm
        self.b0 = ohm * ohm / c
        self.a1 = 2.0 * (ohm * ohm - 1.0) / c
        self.a2 = (1.0 - 2.0 * cos(pi / 4.0) * ohm + ohm * ohm) / c
        self.reset()

    def reset(self) -> None:
        self.d1 = self.d2 = 0.0

    def apply(self, x: float) -> float:
        d0 = x - self.d1 * self.a1 - self.d2 * self.a2
        out = self.b0 * (d0 + 2.0 * self.d1 + self.d2)  # b1 = 2 b0, b2 = b0
        self.d2, self.d1 = self.d1, d0
        return out


class FirmwarePid:
    """One loop as pid.c runs it: P on the error, D on the measurement (no derivative kick),
    I clamped to +-i_limit, feed-forward kff * desired, output clamped to +-output_limit
    (0: none). wrap: the error and the measurement's change are taken modulo 360 deg (yaw).
    After reset() the first update takes no derivative, as after the firmware's
    pidReset(pid, actual) on the ground."""

    def __init__(self, gains: LoopGains, rate: float, output_limit: float = 0.0, wrap: bool = False):
        self.gains, self.dt, self.output_limit, self.wrap = gains, 1.0 / rate, output_limit, wrap
        self.filter = LowPass2(rate, gains.cutoff) if gains.cutoff > 0.0 else None
        self.reset()

    def reset(self) -> None:
        self.integral, self.previous = 0.0, None
        if self.filter is not None:
            self.filter.reset()

    def update(self, desired: float, measured: float) -> float:
        g = self.gains
        error = desired - measured
        delta = 0.0 if self.previous is None else self.previous - measured
        if self.wrap:
            error, delta = _wrap180(error), _wrap180(delta)
        derivative = delta / self.dt
        if self.filter is not None:
            derivative = self.filter.apply(derivative)
        self.integral += error * self.dt
        if g.i_limit:
            self.integral = clamp(self.integral, g.i_limit)
        out = g.kp * error + g.kd * derivative + g.ki * self.integral + g.kff * desired
        self.previous = measured
        return clamp(out, self.output_limit) if self.output_limit else out


def _wrap180(angle: float) -> float:
    return angle - 360.0 if angle > 180.0 else angle + 360.0 if angle < -180.0 else angle


class PID:
    """The firmware's PID cascade as a quadsim controller: update(t, state, reference) ->
    ThrustMoments. The position and velocity loops run at POSITION_RATE (100 Hz) and the
    attitude and rate loops at ATTITUDE_RATE (500 Hz), decimated by t; between runs the last
    command is held, as the firmware holds its control struct. Call it at 500 Hz or faster."""

    velocity_feedforward = False  # the firmware ignores the reference velocity in modeAbs
    # What the cascade can follow, for the planner (quadsim.control.protocol). Its position loop asks
    # for at most VEL_MAX (x 1.1) per axis and never sees the reference velocity, so a reference
    # faster than VEL_MAX runs away from it; its velocity loop tilts at most ROLL_PITCH_MAX.
    feasibility_limits = FeasibilityLimits(max_tilt=radians(ROLL_PITCH_MAX * TILT_SHARE), max_speed=VEL_MAX)

    def __init__(self, vehicle: Vehicle):
        self.units = FirmwareUnits(vehicle)
        self.position_gate, self.attitude_gate = RateGate(POSITION_RATE), RateGate(ATTITUDE_RATE)
        v_limit = VEL_MAX * VEL_MAX_OVERHEAD
        rp_limit = ROLL_PITCH_MAX * RP_LIMIT_OVERHEAD
        self.pos_x = FirmwarePid(POS_X, POSITION_RATE, v_limit)
        self.pos_y = FirmwarePid(POS_Y, POSITION_RATE, v_limit)
        self.pos_z = FirmwarePid(POS_Z, POSITION_RATE, max(VEL_MAX, 0.5) * VEL_MAX_OVERHEAD)
        self.vel_x = FirmwarePid(VEL_X, POSITION_RATE, rp_limit)
        self.vel_y = FirmwarePid(VEL_Y, POSITION_RATE, rp_limit)
        self.vel_z = FirmwarePid(VEL_Z, POSITION_RATE, UINT16_MAX / 2.0 / THRUST_SCALE)
        self.roll = FirmwarePid(ROLL, ATTITUDE_RATE)
        self.pitch = FirmwarePid(PITCH, ATTITUDE_RATE)
        self.yaw = FirmwarePid(YAW, ATTITUDE_RATE, wrap=True)
        self.roll_rate = FirmwarePid(ROLL_RATE, ATTITUDE_RATE, INT16_MAX)
        self.pitch_rate = FirmwarePid(PITCH_RATE, ATTITUDE_RATE, INT16_MAX)
        self.yaw_rate = FirmwarePid(YAW_RATE, ATTITUDE_RATE, INT16_MAX)
        self.loops = (self.pos_x, self.pos_y, self.pos_z, self.vel_x, self.vel_y, self.vel_z,
                      self.roll, self.pitch, self.yaw, self.roll_rate, self.pitch_rate, self.yaw_rate)
        self.reset()

    def reset(self) -> None:
        for loop in self.loops:
            loop.reset()
        self.position_gate.reset()
        self.attitude_gate.reset()
        self.roll_sp = self.pitch_sp = 0.0  # deg, legacy (pitch nose up)
        self.thrust_pwm = 0.0
        self.command = ThrustMoments(0.0, (0.0, 0.0, 0.0))

    def update(self, t, state, reference) -> ThrustMoments:
        position_due, attitude_due = self.position_gate.due(t), self.attitude_gate.due(t)
        if not (position_due or attitude_due):
            return self.command
        w, qx, qy, qz = state.quaternion.tolist()
        roll, pitch, yaw = legacy_euler_degrees(w, qx, qy, qz)
        if position_due:
            self._position_velocity(state, reference, yaw)
        if attitude_due:
            gx, gy, gz = (degrees(v) for v in state.angular_velocity.tolist())
            yaw_sp = _wrap180(degrees(float(reference.yaw)))
            roll_rate_sp = self.roll.update(self.roll_sp, roll)
            pitch_rate_sp = self.pitch.update(self.pitch_sp, pitch)
            yaw_rate_sp = self.yaw.update(yaw_sp, yaw)
            roll_cmd = self.roll_rate.update(roll_rate_sp, gx)
            pitch_cmd = self.pitch_rate.update(pitch_rate_sp, -gy)
            yaw_cmd = -self.yaw_rate.update(yaw_rate_sp, gz)  # controller_pid.c negates the yaw output
            self.command = self.units.command(self.thrust_pwm, roll_cmd, pitch_cmd, yaw_cmd)
        return self.command

    def _position_velocity(self, state, reference, yaw_deg: float) -> None:
        """positionController + velocityController: x, y in the frame yawed with the vehicle."""
        c, s = cos(radians(yaw_deg)), sin(radians(yaw_deg))
        px, py, pz = reference.position.tolist()
        x, y, z = state.position.tolist()
        vx, vy, vz = state.velocity.tolist()
        vx_sp = self.pos_x.update(px * c + py * s, x * c + y * s)
        vy_sp = self.pos_y.update(-px * s + py * c, -x * s + y * c)
        vz_sp = self.pos_z.update(pz, z)
        if self.velocity_feedforward:
            rvx, rvy, rvz = reference.velocity.tolist()
            vx_sp, vy_sp, vz_sp = vx_sp + rvx * c + rvy * s, vy_sp - rvx * s + rvy * c, vz_sp + rvz
        self.pitch_sp = clamp(-self.vel_x.update(vx_sp, vx * c + vy * s), ROLL_PITCH_MAX)
        self.roll_sp = clamp(-self.vel_y.update(vy_sp, -vx * s + vy * c), ROLL_PITCH_MAX)
        thrust = self.vel_z.update(vz_sp, vz) * THRUST_SCALE + THRUST_BASE
        self.thrust_pwm = min(max(thrust, THRUST_MIN), UINT16_MAX)


class PIDVelocityFeedforward(PID):
    """PID with the reference velocity added to the position loop's output (world velocity
    turned into the yawed frame): a departure from the firmware, which discards it."""

    velocity_feedforward = True
