"""The Crazyflie firmware's controllers (mellinger, pid): constants as cited, units, loops."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy import signal
from scipy.spatial.transform import Rotation

import quadsim
from quadsim.control import ThrustMoments, firmware, mellinger, pid
from quadsim.control.mellinger import Mellinger, MellingerGains, flat_body_rates
from quadsim.control.pid import PID, FirmwarePid, LoopGains, LowPass2, PIDVelocityFeedforward
from quadsim.planning.trajectory import Circle, Hover, Setpoints
from quadsim.record.metrics import path_deviation
from quadsim.sim import SimConfig, Simulator, open_world
from quadsim.sim.experiments import step_metrics
from quadsim.sim.flightlog import Status
from quadsim.world import shipped_maps
from quadsim.world.scene import compile_scene
from quadsim.world.vehicle import vehicle_from_model

# The firmware's defaults, as read from github:bitcraze/crazyflie-firmware (file, name, value);
# the closing note of issue 11 lists the same table.
CF2 = "src/platform/interface/platform_defaults_cf2.h"
DEFAULTS = "src/platform/interface/platform_defaults.h"
MEL = "src/modules/src/controller/controller_mellinger.c"
POS = "src/modules/src/controller/position_controller_pid.c"
CITED = [
    (CF2, "CF_MASS", firmware.CF_MASS, 0.027),
    (CF2, "ARM_LENGTH", firmware.ARM_LENGTH, 0.046),
    (DEFAULTS, "THRUST2TORQUE", firmware.THRUST2TORQUE, 0.005964552),
    ("src/modules/src/controller/controller_lee.c", "J", firmware.CF_INERTIA,
     (16.571710e-6, 16.655602e-6, 29.261652e-6)),
    (MEL, "massThrust", firmware.PWM_PER_NEWTON, 132000),
    ("src/modules/interface/stabilizer_types.h", "ATTITUDE_RATE", firmware.ATTITUDE_RATE, 500),
    ("src/modules/interface/stabilizer_types.h", "POSITION_RATE", firmware.POSITION_RATE, 100),
    (MEL, "kp_xy, kd_xy, ki_xy, i_range_xy",
     (MellingerGains.kp_xy, MellingerGains.kd_xy, MellingerGains.ki_xy, MellingerGains.i_range_xy),
     (0.4, 0.2, 0.05, 2.0)),
    (MEL, "kp_z, kd_z, ki_z, i_range_z",
     (MellingerGains.kp_z, MellingerGains.kd_z, MellingerGains.ki_z, MellingerGains.i_range_z), (1.25, 0.4, 0.05, 0.4)),
    (MEL, "kR_xy, kw_xy, ki_m_xy, i_range_m_xy",
     (MellingerGains.kR_xy, MellingerGains.kw_xy, MellingerGains.ki_m_xy, MellingerGains.i_range_m_xy),
     (70000, 20000, 0.0, 1.0)),
    (MEL, "kR_z, kw_z, ki_m_z, i_range_m_z",
     (MellingerGains.kR_z, MellingerGains.kw_z, MellingerGains.ki_m_z, MellingerGains.i_range_m_z),
     (60000, 12000, 500, 1500)),
    (MEL, "kd_omega_rp", MellingerGains.kd_omega_rp, 200),
    (MEL, "moment clamp", mellinger.MOMENT_LIMIT, 32000),
    (CF2, "PID_ROLL_RATE_KP/KI/KD/KFF/INTEGRATION_LIMIT", pid.ROLL_RATE, (250.0, 500.0, 2.5, 0.0, 33.3)),
    (CF2, "PID_PITCH_RATE_KP/KI/KD/KFF/INTEGRATION_LIMIT", pid.PITCH_RATE, (250.0, 500.0, 2.5, 0.0, 33.3)),
    (CF2, "PID_YAW_RATE_KP/KI/KD/KFF/INTEGRATION_LIMIT", pid.YAW_RATE, (120.0, 16.7, 0.0, 0.0, 166.7)),
    (CF2, "PID_ROLL_KP/KI/KD/KFF/INTEGRATION_LIMIT", pid.ROLL, (6.0, 3.0, 0.0, 0.0, 20.0)),
    (CF2, "PID_PITCH_KP/KI/KD/KFF/INTEGRATION_LIMIT", pid.PITCH, (6.0, 3.0, 0.0, 0.0, 20.0)),
    (CF2, "PID_YAW_KP/KI/KD/KFF/INTEGRATION_LIMIT", pid.YAW, (6.0, 1.0, 0.35, 0.0, 360.0)),
    (CF2, "PID_VEL_X_KP/KI/KD/KFF", pid.VEL_X, (25.0, 1.0, 0.0, 0.0, 5000.0)),
    (CF2, "PID_VEL_Y_KP/KI/KD/KFF", pid.VEL_Y, (25.0, 1.0, 0.0, 0.0, 5000.0)),
    (CF2, "PID_VEL_Z_KP/KI/KD/KFF", pid.VEL_Z, (25.0, 15.0, 0.0, 0.0, 5000.0)),
    (CF2, "PID_POS_X_KP/KI/KD/KFF", pid.POS_X, (2.0, 0.0, 0.0, 0.0, 5000.0)),
    (CF2, "PID_POS_Y_KP/KI/KD/KFF", pid.POS_Y, (2.0, 0.0, 0.0, 0.0, 5000.0)),
    (CF2, "PID_POS_Z_KP/KI/KD/KFF", pid.POS_Z, (2.0, 0.5, 0.0, 0.0, 5000.0)),
    (CF2, "PID_VEL_ROLL_MAX/PITCH_MAX", pid.ROLL_PITCH_MAX, 20.0),
    (CF2, "PID_VEL_THRUST_BASE", pid.THRUST_BASE, 36000),
    (CF2, "PID_VEL_THRUST_MIN", pid.THRUST_MIN, 20000),
    (CF2, "PID_POS_VEL_X_MAX/Y/Z", pid.VEL_MAX, 1.0),
    (POS, "rpLimitOverhead, velMaxOverhead, thrustScale",
     (pid.RP_LIMIT_OVERHEAD, pid.VEL_MAX_OVERHEAD, pid.THRUST_SCALE), (1.10, 1.10, 1000)),
    (DEFAULTS, "PID_POS_*/PID_VEL_* _FILT_CUTOFF (enabled)",
     tuple(g.cutoff for g in (pid.POS_X, pid.POS_Y, pid.POS_Z, pid.VEL_X, pid.VEL_Y, pid.VEL_Z)), (20.0,) * 6),
    (DEFAULTS, "ATTITUDE_LPF_ENABLE, ATTITUDE_RATE_LPF_ENABLE (false)",
     tuple(g.cutoff for g in (pid.ROLL, pid.PITCH, pid.YAW, pid.ROLL_RATE, pid.PITCH_RATE, pid.YAW_RATE)), (0.0,) * 6),
]


def _values(v):
    if isinstance(v, LoopGains):
        return (v.kp, v.ki, v.kd, v.kff, v.i_limit)
    return v


@pytest.mark.parametrize("source, name, ours, cited", CITED, ids=[c[1] for c in CITED])
def test_constants_equal_the_firmware_defaults_they_cite(source, name, ours, cited):
    assert np.allclose(_values(ours), cited, rtol=0, atol=0), f"{source}: {name}"


@pytest.fixture(scope="module")
def vehicle():
    return vehicle_from_model(compile_scene(open_world()))


def state_at(position=(0.0, 0.0, 1.0), velocity=(0.0, 0.0, 0.0), quaternion=(1.0, 0.0, 0.0, 0.0),
             angular_velocity=(0.0, 0.0, 0.0)):
    return SimpleNamespace(position=np.array(position, float), velocity=np.array(velocity, float),
                           quaternion=np.array(quaternion, float),
                           angular_velocity=np.array(angular_velocity, float), rotor_thrusts=np.zeros(4))


def reference_at(position=(0.0, 0.0, 1.0), velocity=(0.0, 0.0, 0.0), acceleration=(0.0, 0.0, 0.0),
                 jerk=(0.0, 0.0, 0.0), yaw=0.0, yaw_rate=0.0):
    return SimpleNamespace(position=np.array(position, float), velocity=np.array(velocity, float),
                           acceleration=np.array(acceleration, float), jerk=np.array(jerk, float),
                           snap=np.zeros(3), yaw=yaw, yaw_rate=yaw_rate)


def test_power_distribution_units_match_the_motor_forces_on_this_airframe(vehicle):
    """The firmware's legacy mixing of (T, r, p, y) into motor PWMs, each motor giving
    PWM / (4 * massThrust) N and THRUST2TORQUE m of yaw reaction, summed over this model's rotor
    positions (M1 front right, M2 back right, M3 back left, M4 front left) and spin directions,
    then scaled by the inertia ratio: the same moments as FirmwareUnits."""
    units = firmware.FirmwareUnits(vehicle)
    thrust, roll, pitch, yaw = 30000.0, 2000.0, -1500.0, 800.0
    pwm = np.array([thrust - roll / 2 + pitch / 2 + yaw, thrust - roll / 2 - pitch / 2 - yaw,
                    thrust + roll / 2 - pitch / 2 + yaw, thrust + roll / 2 + pitch / 2 - yaw])
    forces = pwm / (4 * firmware.PWM_PER_NEWTON)
    positions = vehicle.rotor_positions / np.linalg.norm(vehicle.rotor_positions[:, :2], axis=1)[:, None]
    positions = positions * firmware.ARM_LENGTH  # the firmware's arm on this layout
    spin = np.sign(vehicle.yaw_torque_per_newton)
    moments = np.array([np.sum(positions[:, 1] * forces), -np.sum(positions[:, 0] * forces),
                        np.sum(spin * firmware.THRUST2TORQUE * forces)])
    expected = moments * vehicle.inertia / np.array(firmware.CF_INERTIA)
    assert np.allclose(units.moments(roll, pitch, yaw), expected, rtol=1e-12)
    assert math.isclose(units.thrust(thrust), forces.sum() * vehicle.mass / firmware.CF_MASS, rel_tol=1e-12)


def test_thrust_base_is_within_4_percent_of_hover(vehicle):
    """The PID's hover feed-forward, through the Mellinger's PWM factor: the firmware's two
    numbers agree, and scaled by mass they land near this vehicle's weight."""
    hover = firmware.FirmwareUnits(vehicle).thrust(pid.THRUST_BASE)
    assert 1.0 < hover / vehicle.weight < 1.04


def test_low_pass_is_the_second_order_butterworth():
    f = LowPass2(100.0, 20.0)
    b, a = signal.butter(2, 20.0 / 50.0)
    assert np.allclose([f.b0, 2 * f.b0, f.b0], b, rtol=1e-9) and np.allclose([1.0, f.a1, f.a2], a, rtol=1e-9)
    x = np.random.default_rng(1).normal(size=200)
    assert np.allclose([f.apply(v) for v in x], signal.lfilter(b, a, x), atol=1e-12)


def test_pid_derivative_acts_on_the_measurement_and_integral_and_output_are_clamped():
    loop = FirmwarePid(LoopGains(kp=1.0, ki=10.0, kd=0.5, i_limit=0.2), rate=100.0, output_limit=3.0)
    assert loop.update(0.0, 0.0) == 0.0
    assert loop.update(2.0, 0.0) == pytest.approx(2.0 + 10.0 * 0.02)  # a setpoint jump: no D kick
    assert loop.update(2.0, 0.1) == pytest.approx(1.9 - 0.5 * 10.0 + 10.0 * 0.039)  # D on -dmeasured/dt
    for _ in range(100):
        out = loop.update(100.0, 0.0)
    assert loop.integral == pytest.approx(0.2) and out == 3.0


def test_yaw_loop_takes_the_short_way_round():
    loop = FirmwarePid(pid.YAW, rate=500.0, wrap=True)
    assert loop.update(-179.0, 179.0) > 0  # +2 deg, not -358
    # The measurement crosses 180 (179 -> 180.5): D sees +1.5 deg in 2 ms, not -358.5.
    out = loop.update(-179.0, -179.5)
    assert out == pytest.approx(6.0 * 0.5 - 0.35 * 1.5 * 500.0 + 1.0 * (2.0 + 0.5) * 0.002)


def test_pid_runs_its_loops_at_100_and_500_hz_and_holds_the_command_between(vehicle):
    controller = PID(vehicle)
    position_runs = []
    outer = controller._position_velocity
    controller._position_velocity = lambda *args: (position_runs.append(k), outer(*args))
    ref, state = reference_at(position=(0.3, 0.0, 1.0)), state_at()
    commands = []
    for k in range(25):  # a 1 kHz call rate, the firmware's main loop
        commands.append(controller.update(k * 0.001, state, ref))
    changes = [k for k in range(1, 25) if commands[k] is not commands[k - 1]]
    assert changes == list(range(2, 25, 2))  # attitude and rate loops every 2 ms
    assert position_runs == [0, 10, 20]  # position and velocity loops every 10 ms


def test_a_control_rate_below_the_attitude_rate_is_refused_in_flight(vehicle):
    controller = Mellinger(vehicle)
    controller.update(0.0, state_at(), reference_at())
    with pytest.raises(ValueError, match="500 Hz"):
        controller.update(0.004, state_at(), reference_at())  # 250 Hz
    flight = Simulator(open_world(), SimConfig(control_rate=250.0), controller=PID).run(Hover(HOVER, 1.0))
    assert flight.status is Status.ERROR and "500 Hz" in flight.message


def test_pid_at_rest_on_its_setpoint_asks_for_thrust_base_and_no_moment(vehicle):
    command = PID(vehicle).update(0.0, state_at(), reference_at())
    assert isinstance(command, ThrustMoments)
    assert command.thrust == pytest.approx(firmware.FirmwareUnits(vehicle).thrust(pid.THRUST_BASE))
    assert command.moments == pytest.approx((0.0, 0.0, 0.0), abs=1e-15)


@pytest.mark.parametrize("controller_class", [PID, Mellinger])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_an_attitude_error_gives_a_restoring_moment(vehicle, controller_class, axis):
    rotvec = np.zeros(3)
    rotvec[axis] = 0.1
    x, y, z, w = Rotation.from_rotvec(rotvec).as_quat()
    command = controller_class(vehicle).update(0.0, state_at(quaternion=(w, x, y, z)), reference_at())
    moments = np.array(command.moments)
    assert moments[axis] < 0 and np.all(np.abs(np.delete(moments, axis)) < 1e-3 * abs(moments[axis]))


@pytest.mark.parametrize("controller_class", [PID, Mellinger])
@pytest.mark.parametrize("axis, sign", [(0, 1), (0, -1), (1, 1), (1, -1)])
def test_a_position_error_tilts_towards_the_reference(vehicle, controller_class, axis, sign):
    target = [0.0, 0.0, 1.0]
    target[axis] = 0.2 * sign
    command = controller_class(vehicle).update(0.0, state_at(), reference_at(position=target))
    moments = np.array(command.moments)
    # To accelerate along +x the nose goes down (+My); along +y, the left side up (-Mx).
    expected = np.array([-sign, 0, 0]) if axis == 1 else np.array([0, sign, 0])
    assert np.all(np.sign(np.round(moments / np.abs(moments).max(), 6)) == expected)


def test_mellinger_at_hover_on_its_setpoint_asks_for_the_weight(vehicle):
    command = Mellinger(vehicle).update(0.0, state_at(), reference_at())
    assert command.thrust == pytest.approx(vehicle.weight, rel=1e-12)
    assert command.moments == pytest.approx((0.0, 0.0, 0.0), abs=1e-15)


def test_mellinger_rotation_error_is_the_full_vee_without_lees_half(vehicle):
    """vee(R_d^T R - R^T R_d), no 1/2: a pure yaw error of a (reference yaw 0) gives
    e_R,z = 2 sin a, so M_z = -kR_z 2 sin a on the firmware's scale."""
    a = 0.1  # small enough that the moment stays inside the 32000 clamp
    state = state_at(quaternion=(math.cos(a / 2), 0.0, 0.0, math.sin(a / 2)))
    command = Mellinger(vehicle).update(0.0, state, reference_at())
    e_z = 2 * math.sin(a)
    m_z = -MellingerGains.kR_z * e_z + MellingerGains.ki_m_z * (-e_z / firmware.ATTITUDE_RATE)  # one step of integral
    yaw_input = -m_z  # controller_mellinger.c hands the power distribution -M.z
    assert command.moments[2] == pytest.approx(firmware.FirmwareUnits(vehicle).moments(0, 0, yaw_input)[2], rel=1e-9)


def test_flat_body_rates_match_the_rotation_of_the_desired_frame():
    """w_des from the jerk equals the body rate of the frame [x_B, y_B, z_B] that a + g and the
    yaw define, by finite differences along a smooth path."""
    def frame(t):
        acc = np.array([np.sin(t), 0.5 * np.cos(2 * t), 9.81 + 0.3 * np.sin(3 * t)])
        yaw = 0.4 * t
        zb = acc / np.linalg.norm(acc)
        yb = np.cross(zb, [np.cos(yaw), np.sin(yaw), 0])
        yb /= np.linalg.norm(yb)
        return np.column_stack([np.cross(yb, zb), yb, zb])
    t, h = 0.7, 1e-5
    r = frame(t)
    skew = r.T @ (frame(t + h) - frame(t - h)) / (2 * h)
    expected = [skew[2, 1], skew[0, 2], skew[1, 0]]
    acc = np.array([np.sin(t), 0.5 * np.cos(2 * t), 9.81 + 0.3 * np.sin(3 * t)])
    jerk = np.array([np.cos(t), -np.sin(2 * t), 0.9 * np.cos(3 * t)])
    got = flat_body_rates(acc[0], acc[1], acc[2], *jerk, 0.4 * t, 0.4)
    assert got[:2] == pytest.approx(expected[:2], rel=1e-5)
    # the firmware's yaw rate term is yaw_rate * z_B.z, the first-order part of the exact one
    assert got[2] == pytest.approx(expected[2], rel=0.05)


def test_power_distribution_cap_lowers_the_thrust_and_keeps_the_moments(vehicle):
    units = firmware.FirmwareUnits(vehicle)
    roll, pitch, yaw = 4000.0, 0.0, 1000.0
    inside = units.command(30000.0, roll, pitch, yaw)
    assert inside.thrust == pytest.approx(units.thrust(30000.0))
    over = units.command(70000.0, roll, pitch, yaw)  # the highest motor wants 70000 + 2000 + 1000
    assert over.thrust == pytest.approx(units.thrust(firmware.UINT16_MAX - 3000.0))
    assert over.moments == pytest.approx(inside.moments)



# Closed loop, against MuJoCo through the real Simulator.
HOVER = (0.0, 0.0, 1.5)


@pytest.mark.parametrize("controller, still_mm", [(Mellinger, 0.1), (PID, 20.0)])
def test_hovers_in_place(controller, still_mm):
    """The Mellinger's feed-forward is the weight; the PID's thrustBase is 3% over it, which
    its integrators (z velocity ki 15, z position ki 0.5) take out within seconds."""
    flight = Simulator(open_world(), SimConfig(), controller=controller).run(Hover(HOVER, 3.0), stop_at_goal=False)
    assert flight.status is Status.REACHED_GOAL, flight.message
    drift = np.linalg.norm(flight.log.position - HOVER, axis=1)
    assert drift.max() < still_mm / 1000 and drift[-1] < 0.005


@pytest.mark.parametrize("controller", [Mellinger, PID])
@pytest.mark.parametrize("axis", [0, 2])
def test_answers_a_half_metre_step_stably(controller, axis):
    target = list(HOVER)
    target[axis] += 0.5
    dwell = 6.0
    flight = Simulator(open_world(), SimConfig(settle_time=0.0), controller=controller).run(
        Setpoints((HOVER, tuple(target)), dwell), stop_at_goal=False)
    log = flight.log
    after = log.time >= dwell
    m = step_metrics(log.time[after] - dwell, log.position[after], HOVER, target)
    assert m.rise_time < 1.0 and m.overshoot < 0.15, m
    # the firmware's slow integrators leave up to 2 cm 6 s on (Mellinger xy, PID z), still closing
    assert m.steady_state_error < 0.03 and np.linalg.norm(log.velocity[-1]) < 0.02, m
    off_axis = np.delete(log.position[after] - target, axis, axis=1)
    assert np.abs(off_axis).max() < 0.02


MAPS = [path.stem for path in shipped_maps()]


@pytest.mark.parametrize("controller", ["mellinger", "pid"])
def test_flies_every_shipped_map_to_the_goal_asked_for_1_5_m_s(controller):
    """Every shipped map, one test a controller (the maps share its cost). The Mellinger flies
    the planner's trajectory as asked, within 3 cm. The PID is planned within its declared
    limits (the firmware's 1 m/s velocity cap, 15 of its 20 degrees): slowed where the request
    asks for more, and, since the firmware's position loop discards the reference velocity,
    trailing it by at most the cap over the position gain, VEL_MAX / kp = 0.5 m, but along the
    planned curve: its cascade (a velocity loop of ~4.6 1/s in x, y and ~7 1/s in z under a
    2 1/s position loop) cuts corners by less than the map's margin, the room the planner's
    certified clearance leaves between the curve and the obstacles."""
    outcomes = {}
    for name in MAPS:
        world = quadsim.load_world(name)
        result = quadsim.fly(world, speed=1.5, controller=controller)
        log, the_plan = result.flight.log, result.plan
        error = np.linalg.norm(log.position - log.desired_position, axis=1).max()
        off_path = path_deviation(log.position, the_plan.trajectory).max() / world.margin
        outcomes[name] = (result.flight.status, round(float(error), 3), round(float(off_path), 2))
        assert the_plan.requested_speed == 1.5
        if controller == "pid":
            assert the_plan.controller_limits is PID.feasibility_limits
            assert the_plan.max_speed <= pid.VEL_MAX * 1.01 and the_plan.speed_capped, name
            assert the_plan.feasibility.peaks["tilt"] <= math.radians(15.0) * 1.01, name
    bound = 0.03 if controller == "mellinger" else pid.VEL_MAX / pid.POS_X.kp * 1.1
    assert all(status is Status.REACHED_GOAL and error < bound and off_path < 1.0
               for status, error, off_path in outcomes.values()), outcomes


def test_path_deviation_is_the_distance_to_the_curve_not_to_the_reference():
    circle = Circle(center=(0.0, 0.0, 1.0), radius=0.8, speed=2.5, laps=1)
    on_curve = circle.sample(np.linspace(0.0, circle.duration, 37)).position[::-1]  # in the wrong order
    assert path_deviation(on_curve, circle).max() < 1.5e-3  # 2.5 mm between samples at 1 kHz
    assert path_deviation(np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.3]]), circle) == pytest.approx([0.8, 0.854], abs=2e-3)


def test_pid_with_velocity_feedforward_flies_every_shipped_map_closer_than_the_firmware():
    """The departure adds the reference velocity to the position loop's output: planned within
    the same limits, it keeps within 0.25 m of the reference, where the firmware's cascade
    trails it by up to 0.5 m."""
    outcomes = {}
    for name in MAPS:
        result = quadsim.fly(quadsim.load_world(name), speed=1.5, controller=PIDVelocityFeedforward)
        error = np.linalg.norm(result.flight.log.position - result.flight.log.desired_position, axis=1).max()
        outcomes[name] = (result.flight.status, round(float(error), 3))
    assert all(status is Status.REACHED_GOAL and error < 0.25 for status, error in outcomes.values()), outcomes
