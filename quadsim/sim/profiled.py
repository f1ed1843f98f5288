"""The loop with a profile's effects on (quadsim.profiles): the lab between physics and controller.

Each control step, in this order (the same termination and log row as the other paths):

    true state ─▶ termination, log
               ─▶ mocap frame (rate, latency, noise, dropout), IMU sample
               ─▶ estimator (truth, or a Kalman filter of the mocap positions)
               ─▶ controller:  onboard  - the controller every control step, on the estimate's
                                          position and velocity and the vehicle's own attitude
                               offboard - the built-in se3 split as the report's lab flew it:
                                          its position loop on the estimate, once a mocap frame,
                                          its thrust + attitude over the radio (latency) to the
                                          onboard attitude loop (IMU rates, every step); a
                                          plug-in flies onboard, as the firmware's controllers
                                          do: every step, on the lab's position and velocity and
                                          the vehicle's own attitude and gyro
               ─▶ motors (dead time, noise, weak rotor, battery) ─▶ MuJoCo's ctrl
               ─▶ aerodynamics (rotor drag, body drag, ground effect in the wind) ─▶ xfrc_applied
               ─▶ mj_step

The gyro is the body's angular velocity at the control step (MuJoCo's sensordata, read after
mj_step, holds the previous physics step's: a 2 ms lag nobody chose, which the report's attitude
gains cannot take), late only by `imu.latency`; the accelerometer is MuJoCo's, the specific
force of the last physics step (the current one is known only once mj_step has run).
The aerodynamic wrench is computed once a control step and held over its physics substeps
(one substep at the default rates). Every random draw comes from one numpy Generator seeded
with the profile's seed, made at the start of each run: the same seed flies the same flight
bit for bit. A profile whose effects are all off never comes here (Profile.is_ideal).
"""

from __future__ import annotations

import math
import struct
from math import sqrt

import mujoco
import numpy as np

from quadsim.control.inner import InnerLoops
from quadsim.control.layout import REF_COLUMNS
from quadsim.control.mixer import mix
from quadsim.control.protocol import ThrustAttitude
from quadsim.control.rotation import matrix_from_quaternion, quaternion_from_matrix
from quadsim.control.se3 import controller_constants, se3_wrench
from quadsim.physics.actuation import Motors, add_payload, set_motor_lag
from quadsim.physics.aero import GROUND_EFFECT_MAX_GAIN, add_ground_effect, aero_wrench
from quadsim.physics.wind import in_zones, wind_series
from quadsim.profiles.schema import Profile
from quadsim.sim.flightlog import SensedLog
from quadsim.sim.plugins import ReferenceView, controller_failed
from quadsim.sim.sensors import Imu, KalmanFilter, Mocap, steps_of
from quadsim.sim.termination import termination
from quadsim.world.scene import build_spec

ZERO = (0.0, 0.0, 0.0)
SENSED_COLUMNS = 12  # estimated position (3), estimated velocity (3), wind (3), last mocap position (3)


class EstimatedState:
    """What the controller sees (quadsim.control.protocol.State), refilled each step."""

    __slots__ = ("position", "velocity", "quaternion", "angular_velocity", "rotor_thrusts")

    def __init__(self, data: mujoco.MjData):
        self.position, self.velocity = np.zeros(3), np.zeros(3)
        self.quaternion, self.angular_velocity = np.zeros(4), np.zeros(3)
        self.rotor_thrusts = data.act

    def set(self, qpos, qvel) -> None:
        self.position[:] = qpos[0:3]
        self.quaternion[:] = qpos[3:7]
        self.velocity[:] = qvel[0:3]
        self.angular_velocity[:] = qvel[3:6]


def se3_thrust_attitude(c, integral, qpos, qvel, ref):
    """The position half of the report's controller, as its lab split it: u1 = F_des . R e3
    (N) and the desired attitude R_d = [b2 x b3, b2, b3] as a quaternion [w, x, y, z], from the
    same constants and integral as se3_wrench (tests check the two agree)."""
    m, grav = c[0], c[1]
    kpx, kpy, kpz, kdx, kdy, kdz, kix, kiy, kiz = c[5:14]
    f_max, dt, integral_on = c[20], c[21], c[22]
    x, y, z, qw, qx, qy, qz = qpos
    vx, vy, vz = qvel[0], qvel[1], qvel[2]
    px, py, pz, rvx, rvy, rvz, ax, ay, az = ref[0:9]
    psi = ref[15]
    epx, epy, epz = x - px, y - py, z - pz
    fx = ax - kdx * (vx - rvx) - kpx * epx
    fy = ay - kdy * (vy - rvy) - kpy * epy
    fz = az - kdz * (vz - rvz) - kpz * epz + grav
    if integral_on:
        for i, e in enumerate((epx, epy, epz)):
            integral[i] = min(max(integral[i] + e * dt, -0.5), 0.5)
        fx, fy, fz = fx - kix * integral[0], fy - kiy * integral[1], fz - kiz * integral[2]
    fx, fy, fz = m * fx, m * fy, m * fz
    norm = sqrt(fx * fx + fy * fy + fz * fz)
    if norm > f_max:  # as se3_wrench: keep the vertical demand, cut the horizontal
        if fz >= f_max or fz <= -f_max:
            fx, fy, fz = 0.0, 0.0, min(max(fz, -f_max), f_max)
        else:
            h = sqrt((f_max * f_max - fz * fz) / (fx * fx + fy * fy))
            fx, fy = fx * h, fy * h
        norm = f_max
    r13, r23, r33 = 2.0 * (qx * qz + qw * qy), 2.0 * (qy * qz - qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy)
    u1 = fx * r13 + fy * r23 + fz * r33
    if norm > 1e-9:
        b3x, b3y, b3z = fx / norm, fy / norm, fz / norm
    else:
        b3x, b3y, b3z = 0.0, 0.0, 1.0
    c_, s_ = math.cos(psi), math.sin(psi)
    b2x, b2y, b2z = -b3z * s_, b3z * c_, b3x * s_ - b3y * c_
    n2 = sqrt(b2x * b2x + b2y * b2y + b2z * b2z)
    if n2 > 1e-9:
        b2x, b2y, b2z = b2x / n2, b2y / n2, b2z / n2
    else:
        b2x, b2y, b2z = -s_, c_, 0.0
    b1x, b1y, b1z = b2y * b3z - b2z * b3y, b2z * b3x - b2x * b3z, b2x * b3y - b2y * b3x
    return u1, quaternion_from_matrix(b1x, b2x, b3x, b1y, b2y, b3y, b1z, b2z, b3z)


def profiled_model(world, timestep, profile: Profile) -> mujoco.MjModel:
    """The scene the profiled flight's physics runs: the payload welded on, the motors' lag.
    The controller's Vehicle comes from the scene without them. MuJoCo's sensors are switched
    off unless the estimator reads the accelerometer (the loop takes the gyro from the state):
    they only output, so the flight is the same, ~0.4 us a step sooner."""
    spec = build_spec(world, timestep=timestep)
    add_payload(spec, profile.payload)
    model = spec.compile()
    set_motor_lag(model, profile.motors)
    if profile.estimator.type != "kalman_imu":
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
    return model


def fly_profiled(sim, profile: Profile, data, table, lim, progress) -> int:
    """Fly `table` with `profile`'s effects; the contract of Simulator._fly_python (returns the
    termination code, progress[0] the steps begun, progress[1] the log bytearray)."""
    model, vehicle, cfg = sim.model, sim.vehicle, sim.config
    step, nstep, dt = mujoco.mj_step, sim.substeps, cfg.control_dt
    n = len(table) + 1
    rng = np.random.default_rng(profile.seed)
    wind = wind_series(profile.wind, n, dt, rng).tolist() if profile.wind.active else None
    zones = profile.wind.zones
    motors = Motors(profile.motors, profile.battery, vehicle, dt, n, rng)
    motors_on = not motors.passthrough
    mocap = Mocap(profile.mocap, cfg.control_rate, n, rng)
    mocap_events = mocap.events
    imu, imu_on = Imu(profile.imu, dt, n, rng), profile.imu.active
    aero, ground = profile.aero, profile.aero.ground_effect
    drag_on = aero.rotor_drag or any(aero.body_drag)
    k_d, k_z = (aero.k_d, aero.k_z) if aero.rotor_drag else (0.0, 0.0)
    rotors = tuple(tuple(map(float, r)) for r in vehicle.rotor_positions)
    body_drag = tuple(aero.body_drag)
    k_f, body, floor = float(vehicle.k_thrust), vehicle.body_id, float(sim.world.bounds[4])
    ge_scale = aero.ground_effect_coeff * aero.prop_radius ** 2 / 16.0
    h_clip = 0.25 * aero.prop_radius * sqrt(aero.ground_effect_coeff / GROUND_EFFECT_MAX_GAIN)
    xfrc = memoryview(data.xfrc_applied[body])
    accel_adr = int(model.sensor("accelerometer").adr[0])

    kind = profile.estimator.type
    offboard = profile.architecture == "offboard"
    every_step = profile.mocap.rate is None  # no mocap rate: the outer loop runs every control step
    radio = steps_of(profile.radio.latency, dt)
    outer_dt = 1.0 / profile.mocap.rate if (offboard and profile.mocap.rate) else dt
    c = controller_constants(vehicle, cfg.gains, outer_dt if offboard else dt)
    mc, integral = sim.mixer.constants, [0.0, 0.0, 0.0]
    plugin, actuate = sim.controller, sim.actuation
    need_rotation = (offboard and plugin is None) or drag_on or ground  # R: the attitude loop's, the wrench's
    est = EstimatedState(data)
    qpos0, qvel0 = data.qpos.tolist(), data.qvel.tolist()
    est_qpos, est_qvel = qpos0, qvel0  # what the lab knows before its first mocap frame
    kf = KalmanFilter(profile.estimator, profile.mocap.position_noise, dt, qpos0[0:3], qvel0[0:3]) if kind != "truth" else None
    use_accel = kind == "kalman_imu"
    gravity = vehicle.gravity
    seen = (qpos0[0:3], qpos0[3:7])  # the last mocap pose the lab has (the start, before any frame)
    held = ThrustAttitude(vehicle.weight, tuple(qpos0[3:7]))  # what the vehicle flies before the first setpoint
    d0, d1, d2, d3, d4, d5, d6, d7, d8 = matrix_from_quaternion(*held.quaternion)  # R_d of the held setpoint
    attitude_moments = InnerLoops(vehicle, cfg.gains)._rate_moments  # the attitude loop's J(-K_R e_R - K_w w) + w x Jw
    in_flight: list = []  # (arrival step, command) on the radio

    qpos_mv, qvel_mv, act_mv = memoryview(data.qpos), memoryview(data.qvel), memoryview(data.act)
    read_qpos, read_qvel, read_act = qpos_mv.tolist, qvel_mv.tolist, act_mv.tolist
    sensor_mv, ctrl = memoryview(data.sensordata), memoryview(data.ctrl)
    pack_command = struct.Struct("8d").pack
    ref_row = struct.Struct(f"{REF_COLUMNS}d")
    read_ref, ref_bytes = ref_row.unpack_from, ref_row.size  # a row when the built-in law runs
    rows = memoryview(table.reshape(-1))
    width = REF_COLUMNS
    ref_view = None
    if plugin is not None:
        ref_view = ReferenceView()
        plugin.reset()
    log = progress[1] = bytearray()
    sensed = bytearray()  # per step: estimate (p, v), wind, last mocap position (SENSED_COLUMNS)
    progress.append(sensed)
    pack_sensed = struct.Struct(f"{SENSED_COLUMNS}d").pack
    held_frame = (math.nan,) * 3
    for k in range(n):
        progress[0] = k
        qpos = read_qpos()
        qvel = read_qvel()
        code = termination(lim, k, data.ncon, qpos, qvel)
        if code:
            return code
        log += qpos_mv
        log += qvel_mv
        log += act_mv
        if need_rotation:
            rot = matrix_from_quaternion(qpos[3], qpos[4], qpos[5], qpos[6])
            r0, r1, r2, r3, r4, r5, r6, r7, r8 = rot

        # Sensing and estimation.
        frame = mocap.update(k, qpos) if k in mocap_events else None
        wx, wy, wz = qvel[3], qvel[4], qvel[5]  # the gyro, now: the imu site has the body's axes
        if imu_on:
            wx, wy, wz = imu.gyro(k, wx, wy, wz)
        if frame is not None:
            seen = (frame[0], frame[1])
            held_frame = frame[0]
            if kf is not None:
                kf.update(frame[0])
        run_outer = not offboard or frame is not None or every_step
        if run_outer:  # what the (outer) controller sees
            if kind == "truth":
                est_qpos, est_qvel = qpos, qvel
            else:  # the filter's position and velocity; the attitude: the last mocap frame's on
                # the lab's computer (offboard), the vehicle's own estimate onboard (the true
                # attitude, as the onboard attitude loop's)
                est_qpos = [*kf.p, *(seen[1] if offboard else qpos[3:7])]
                est_qvel = [*kf.v, wx, wy, wz]

        # Control.
        if offboard and plugin is None:  # the lab's split of the built-in se3
            if run_outer:
                u1, quat = se3_thrust_attitude(c, integral, est_qpos, est_qvel, read_ref(table, k * ref_bytes))
                in_flight.append((k + radio, ThrustAttitude(u1, quat)))
            while in_flight and in_flight[0][0] <= k:
                held = in_flight.pop(0)[1]
                d0, d1, d2, d3, d4, d5, d6, d7, d8 = matrix_from_quaternion(*held.quaternion)
            # onboard: its attitude estimate (the true attitude) and its gyro (wx, wy, wz); the
            # built-in attitude loop (quadsim.control.inner), R_d kept per setpoint
            ex = 0.5 * (d2 * r1 + d5 * r4 + d8 * r7 - d1 * r2 - d4 * r5 - d7 * r8)
            ey = 0.5 * (d0 * r2 + d3 * r5 + d6 * r8 - d2 * r0 - d5 * r3 - d8 * r6)
            ez = 0.5 * (d1 * r0 + d4 * r3 + d7 * r6 - d0 * r1 - d3 * r4 - d6 * r7)
            mx, my, mz = attitude_moments(wx, wy, wz, wx, wy, wz, ex, ey, ez)
            u1 = held.thrust
            f1, f2, f3, f4 = mix(mc, u1, mx, my, mz)
        elif plugin is None:
            u1, mx, my, mz = se3_wrench(c, integral, est_qpos, est_qvel, read_ref(table, k * ref_bytes))
            f1, f2, f3, f4 = mix(mc, u1, mx, my, mz)
        else:
            if offboard:  # a plug-in flies onboard, as the firmware's controllers do: every control
                # step, on the lab's position and velocity (from its mocap frames) and the vehicle's
                # own attitude and gyro
                plugin_qpos, plugin_qvel = [*est_qpos[0:3], *qpos[3:7]], [*est_qvel[0:3], wx, wy, wz]
            else:
                plugin_qpos, plugin_qvel = est_qpos, est_qvel
            command = _plugin_update(plugin, est, plugin_qpos, plugin_qvel, ref_view, rows, k, width, dt)
            u1, mx, my, mz, f1, f2, f3, f4 = _guarded(k, plugin, actuate, command, est)
        log += pack_command(u1, mx, my, mz, f1, f2, f3, f4)
        w_now = wind[k] if wind is not None and in_zones(zones, qpos[0], qpos[1], qpos[2]) else ZERO
        if kf is None:
            sensed += pack_sensed(qpos[0], qpos[1], qpos[2], qvel[0], qvel[1], qvel[2], *w_now, *held_frame)
        else:
            sensed += pack_sensed(*kf.p, *kf.v, *w_now, *held_frame)
        if motors_on:
            ctrl[0], ctrl[1], ctrl[2], ctrl[3] = motors.command(k, (f1, f2, f3, f4))
        else:
            ctrl[0], ctrl[1], ctrl[2], ctrl[3] = f1, f2, f3, f4

        # Aerodynamics, from the true state.
        if drag_on or ground:
            act = read_act()
            fx = fy = fz = mx = my = mz = 0.0
            if drag_on:
                a1, a2, a3, a4 = act
                speeds = (sqrt(a1 / k_f) if a1 > 0 else 0.0, sqrt(a2 / k_f) if a2 > 0 else 0.0,
                          sqrt(a3 / k_f) if a3 > 0 else 0.0, sqrt(a4 / k_f) if a4 > 0 else 0.0)
                fx, fy, fz, mx, my, mz = aero_wrench(rot, qvel[0:3], w_now, qvel[3:6], rotors, speeds, k_d, k_z,
                                                     body_drag)
            if ground:
                fz, mx, my = add_ground_effect(fz, mx, my, r6, r7, r8, qpos[2], act, rotors, floor, ge_scale, h_clip)
            xfrc[0] = r0 * fx + r1 * fy + r2 * fz
            xfrc[1] = r3 * fx + r4 * fy + r5 * fz
            xfrc[2] = r6 * fx + r7 * fy + r8 * fz
            xfrc[3] = r0 * mx + r1 * my + r2 * mz
            xfrc[4] = r3 * mx + r4 * my + r5 * mz
            xfrc[5] = r6 * mx + r7 * my + r8 * mz

        if kf is not None:
            if use_accel:  # the accelerometer's specific force, to the world, plus gravity
                r = matrix_from_quaternion(*seen[1])
                ax_, ay_, az_ = sensor_mv[accel_adr:accel_adr + 3].tolist()
                if imu_on:
                    ax_, ay_, az_ = imu.accel(k, ax_, ay_, az_)
                kf.predict((r[0] * ax_ + r[1] * ay_ + r[2] * az_,
                            r[3] * ax_ + r[4] * ay_ + r[5] * az_,
                            r[6] * ax_ + r[7] * ay_ + r[8] * az_ - gravity))
            else:
                kf.predict(ZERO)
        step(model, data, nstep)
    raise AssertionError("termination ends every flight at the end of its reference")


def _plugin_update(plugin, est, qpos, qvel, ref_view, rows, k, width, dt):
    est.set(qpos, qvel)
    ref_view._mv[:] = rows[k * width:(k + 1) * width]
    return _guarded(k, plugin, plugin.update, k * dt, est, ref_view)


def _guarded(k: int, plugin, call, *args):
    """`call(*args)` for a plug-in controller, its failures as the plug-in path reports them: an
    unusable first command is a ControllerError, a raise later in flight ends it with status ERROR."""
    try:
        return call(*args)
    except Exception as e:
        raise controller_failed(plugin, k, e) from e


def sensed_log(n: int, sensed: bytearray) -> SensedLog:
    """The SensedLog of a flight whose log has n rows, from the profiled loop's sensing bytes."""
    m = min(n, len(sensed) // (8 * SENSED_COLUMNS))  # an interrupt may leave the last step unsensed
    rows = np.full((n, SENSED_COLUMNS), np.nan)
    rows[:m] = np.frombuffer(sensed, count=m * SENSED_COLUMNS).reshape(m, SENSED_COLUMNS)
    return SensedLog(estimated_position=rows[:, 0:3], estimated_velocity=rows[:, 3:6], wind=rows[:, 6:9],
                     mocap_position=rows[:, 9:12])
