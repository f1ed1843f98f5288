"""Closed loop against MuJoCo: the SE(3) controller, the mixer and the simulator."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import signal
from scipy.spatial.transform import Rotation

from quadsim.control.layout import REF_YAW
from quadsim.control.mixer import Mixer
from quadsim.control.se3 import SE3, THRUST_HEADROOM, Gains
from quadsim.errors import QuadsimError
from quadsim.planning.trajectory import Circle, Hover, flat_outputs
from quadsim.sim import SimConfig, Simulator, open_world
from quadsim.sim.experiments import step_metrics, step_response
from quadsim.sim.flightlog import Status
from quadsim.world import world_from_dict
from quadsim.world.scene import compile_scene
from quadsim.world.vehicle import vehicle_from_model


@pytest.fixture(scope="module")
def open_sim():
    return Simulator(open_world())


@pytest.fixture(scope="module")
def vehicle():
    return vehicle_from_model(compile_scene(open_world()))


def test_hover_holds_within_1mm_for_10s(open_sim):
    flight = open_sim.run(Hover((0.0, 0.0, 1.5), 10.0), stop_at_goal=False)
    assert flight.log.time[-1] >= 10.0
    assert np.abs(flight.log.position - [0, 0, 1.5]).max() < 1e-3


def test_z_step_matches_second_order_model_of_the_gains():
    _, m = step_response("z", 0.5)
    kp, kd = 13.0, 7.0
    model = signal.lti([kp], [1.0, kd, kp])  # z'' = -kd z' - kp (z - r)
    t, y = signal.step(model, T=np.linspace(0, 5, 50001))
    rise = t[np.argmax(y >= 0.9)] - t[np.argmax(y >= 0.1)]
    settle = t[np.nonzero(np.abs(y - 1) > 0.02)[0][-1] + 1]
    assert rise == pytest.approx(0.89, abs=0.01) and settle == pytest.approx(1.53, abs=0.02)
    assert m.rise_time == pytest.approx(rise, rel=0.2)
    assert m.settling_time == pytest.approx(settle, rel=0.2)
    assert m.overshoot < 0.05
    assert m.steady_state_error < 0.01
    assert m.damping_ratio == pytest.approx(kd / (2 * math.sqrt(kp)), rel=0.2)


def test_circle_tracked_under_1cm(open_sim):
    circle = Circle((0.0, 0.0, 1.5), radius=1.0, speed=1.5, laps=2.5)
    flight = open_sim.run(circle)
    assert flight.status is Status.REACHED_GOAL, flight.message
    log = flight.log
    lap = 2 * math.pi * circle.radius / circle.speed
    steady = (log.time > lap) & (log.time <= circle.duration)  # after the start-from-rest transient
    error = np.linalg.norm(log.position[steady] - log.desired_position[steady], axis=1)
    assert error.mean() < 0.01


def test_flying_into_a_wall_is_a_collision_naming_the_block():
    world = world_from_dict({"bounds": {"extents": [-3, 3, -3, 3, 0, 3]}, "margin": 0.0,
                             "blocks": [{"extents": [-2, 2, -2, 2, 2.5, 2.6]},
                                        {"extents": [-0.2, 0.2, 0.8, 1.5, 0, 3]}]})
    flight = Simulator(world).run(Circle((0.0, 0.0, 1.5), radius=1.0, speed=1.0, laps=1))
    assert flight.status is Status.COLLISION
    assert flight.collided_with == "block_1"
    assert "block_1" in flight.message and "t=" in flight.message
    assert 0.6 < flight.end_position[1] < 1.3 and abs(flight.end_position[0]) < 0.4


class Accelerate:
    """A reference that demands `accel` (m/s^2) along `direction` for `duration` s."""

    def __init__(self, start, direction, accel, duration=3.0):
        self.start, self.direction = np.asarray(start, float), np.asarray(direction, float)
        self.accel, self.duration = accel, duration

    def sample(self, t):
        t = np.atleast_1d(t)[:, None]
        a = self.accel * self.direction * np.ones_like(t)
        return flat_outputs(self.start + 0.5 * a * t**2, a * t, a)


def test_more_thrust_than_the_rotors_have_saturates_without_nan(vehicle):
    world = open_world(half_size=200.0)
    flight = Simulator(world).run(Accelerate((0, 0, 1.5), (0, 0, 1), 40.0, duration=2.0))
    log = flight.log
    assert np.all(np.isfinite(log.position)) and np.all(np.isfinite(log.rotor_commands))
    # The controller asks for at most THRUST_HEADROOM of the rotors (attitude keeps the rest).
    assert np.isclose(log.rotor_commands.max(), THRUST_HEADROOM * vehicle.thrust_max[0])
    assert np.all(log.rotor_thrusts <= vehicle.thrust_max + 1e-12)
    climb = log.velocity[-1, 2] / log.time[-1]
    assert climb < THRUST_HEADROOM * vehicle.thrust_max.sum() / vehicle.mass - vehicle.gravity + 0.1


def test_runaway_reference_ends_as_a_failure_not_an_exception():
    world = open_world(half_size=20.0)
    flight = Simulator(world).run(Accelerate((0, 0, 1.5), (1, 0, 0), 1e4, duration=5.0))
    assert flight.status in (Status.DIVERGED, Status.OUT_OF_BOUNDS)
    assert flight.log.time[-1] < 5.0


def test_same_inputs_identical_log(open_sim):
    circle = Circle((0.0, 0.0, 1.5), radius=1.0, speed=2.0, laps=0.5)
    a, b = open_sim.run(circle), open_sim.run(circle)
    for name in a.log.__dataclass_fields__:
        assert np.array_equal(getattr(a.log, name), getattr(b.log, name)), name


def test_an_error_inside_a_step_keeps_the_whole_steps_before_it(monkeypatch):
    """The log holds whole rows only: a step that raises after its state was logged (here in
    the controller) is dropped, and the steps before it are the ones an unbroken flight logs."""
    import quadsim.sim.loop as sim

    open_sim = Simulator(open_world(), SimConfig(engine="python"))
    hover = Hover((0.0, 0.0, 1.5), 1.0)
    real, calls = sim.se3_wrench, [0]

    def wrench(*args):
        calls[0] += 1
        if calls[0] > 100:
            raise RuntimeError("boom")
        return real(*args)

    monkeypatch.setattr(sim, "se3_wrench", wrench)
    with pytest.raises(sim.FlightError, match=r"RuntimeError: boom \(at test_control.py:\d+\) at t=0.200 s") as stopped:
        open_sim.run(hover)
    monkeypatch.undo()
    assert stopped.value.flight.status is Status.ERROR and stopped.value.world is open_sim.world
    a, b = stopped.value.flight.log, open_sim.run(hover).log
    assert len(a) == 100
    for name in a.__dataclass_fields__:
        assert np.array_equal(getattr(a, name), getattr(b, name)[:100]), name


def test_control_and_physics_rates_are_settings():
    config = SimConfig(control_rate=250.0, physics_timestep=0.001)
    sim = Simulator(open_world(), config)
    assert sim.substeps == 4
    flight = sim.run(Circle((0.0, 0.0, 1.5), radius=1.0, speed=1.0, laps=0.5))
    assert flight.ok and np.allclose(np.diff(flight.log.time), 0.004)
    with pytest.raises(QuadsimError, match="must divide"):
        Simulator(open_world(), SimConfig(control_rate=300.0, physics_timestep=0.002))


def test_gain_scale_and_integral_term_remove_a_payload_offset():
    """The report blames its z error on unmodelled weight: with 10% extra mass, PD leaves a
    steady-state droop of 0.1 g / kp; the integral term removes it."""
    def droop(gains):
        sim = Simulator(open_world(), SimConfig(gains=gains))
        sim.model.body_mass[sim.vehicle.body_id] *= 1.1  # the controller still believes 30 g
        flight = sim.run(Hover((0.0, 0.0, 1.5), 8.0), stop_at_goal=False)
        return 1.5 - flight.log.position[-1, 2]

    kp = 13.0
    assert droop(Gains()) == pytest.approx(0.1 * 9.81 / kp, rel=0.05)
    assert droop(Gains(ki=(30.0, 30.0, 30.0))) < 0.002
    assert droop(Gains().scaled(0.7)) == pytest.approx(0.1 * 9.81 / (0.7 * kp), rel=0.05)


def _reference_controller(vehicle, gains, qpos, qvel, ref):
    """The DESIGN.md equations with numpy and scipy, written plainly (no rate feedforward)."""
    m, J = vehicle.mass, np.diag(vehicle.inertia)
    p, q, v, w = np.array(qpos[:3]), np.array(qpos[3:]), np.array(qvel[:3]), np.array(qvel[3:])
    R = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()
    r = np.array(ref)
    f_des = m * (r[6:9] - np.array(gains.kd) * (v - r[3:6]) - np.array(gains.kp) * (p - r[0:3])
                 + [0, 0, vehicle.gravity])
    u1 = f_des @ R[:, 2]
    b3 = f_des / np.linalg.norm(f_des)
    b2 = np.cross(b3, [math.cos(r[REF_YAW]), math.sin(r[REF_YAW]), 0])
    b2 /= np.linalg.norm(b2)
    Rd = np.column_stack([np.cross(b2, b3), b2, b3])
    S = Rd.T @ R - R.T @ Rd
    e_r = 0.5 * np.array([S[2, 1], S[0, 2], S[1, 0]])
    u2 = J @ (-np.array(gains.k_rot) * e_r - np.array(gains.k_rate) * w) + np.cross(w, J @ w)
    return np.array([u1, *u2]), np.linalg.norm(f_des)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 0.1),
       st.lists(st.floats(-2, 2), min_size=9, max_size=9),
       st.lists(st.floats(-3, 3), min_size=9, max_size=9), st.floats(-3, 3))
def test_controller_matches_plain_numpy_equations(vehicle, quat, state, ref, yaw):
    q = np.array(quat) / np.linalg.norm(quat)
    q = q if q[0] >= 0 else -q
    qpos = [*state[:3], *q]
    qvel = state[3:]
    reference = [*ref, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, yaw, 0.0]  # zero jerk: no rate feedforward
    gains = Gains()
    u = SE3(vehicle, gains).compute(qpos, qvel, reference)
    expected, f_des_norm = _reference_controller(vehicle, gains, qpos, qvel, reference)
    if f_des_norm > THRUST_HEADROOM * vehicle.thrust_max.sum():
        return  # thrust-limited: the controller deliberately departs from the plain law
    assert np.allclose(u, expected, rtol=1e-9, atol=1e-12)


def test_mixer_inverts_the_allocation(vehicle):
    mixer = Mixer(vehicle)
    A = vehicle.allocation_matrix()
    wrench = np.array([vehicle.weight, 1e-4, -2e-4, 3e-5])
    f = np.array(mixer.thrusts(*wrench))
    assert np.allclose(A @ f, wrench)


@settings(max_examples=200, deadline=None)
@given(st.floats(0, 1.0), st.floats(-0.02, 0.02), st.floats(-0.02, 0.02), st.floats(-0.01, 0.01))
def test_mixer_saturation_keeps_thrust_then_roll_pitch_before_yaw(vehicle, u1, mx, my, mz):
    mixer = Mixer(vehicle)
    A = vehicle.allocation_matrix()
    f = np.array(mixer.thrusts(u1, mx, my, mz))
    lo, hi = vehicle.thrust_min[0], vehicle.thrust_max[0]
    assert np.all(f >= lo - 1e-15) and np.all(f <= hi + 1e-15)
    got = A @ f
    u1_feasible = min(max(u1, 4 * lo), 4 * hi)
    assert got[0] == pytest.approx(u1_feasible, abs=1e-12)  # collective thrust always kept
    rp, rp_got = np.array([mx, my]), got[1:3]
    if np.linalg.norm(rp) > 1e-9:  # below that, rounding in A @ f swamps the moment itself
        # Roll/pitch keeps its direction, only its size may shrink.
        assert np.linalg.norm(rp_got) <= np.linalg.norm(rp) + 1e-12
        assert abs(rp[0] * rp_got[1] - rp[1] * rp_got[0]) < 1e-12
        # Roll/pitch is cut only as far as thrust alone forces: a little more is infeasible.
        scale = np.linalg.norm(rp_got) / np.linalg.norm(rp)
        if scale < 1 - 1e-9:
            more = np.linalg.inv(A) @ [u1_feasible, *(1.01 * scale * rp + 1e-9 * np.sign(rp)), 0.0]
            assert np.any(more < lo - 1e-15) or np.any(more > hi + 1e-15)
    if abs(got[3] - mz) > 1e-12:
        # Yaw was cut and roll/pitch was not traded for it: a little more yaw is infeasible.
        step = 1e-3 * (mz - got[3])
        more = np.linalg.inv(A) @ [got[0], got[1], got[2], got[3] + step]
        assert np.any(more < lo - 1e-15) or np.any(more > hi + 1e-15)


def test_numba_engine_gives_the_identical_log():
    pytest.importorskip("numba", reason="the numba engine needs the fast extra")
    circle = Circle((0.0, 0.0, 1.5), radius=1.0, speed=2.0, laps=0.5)
    gains = Gains(ki=(5.0, 5.0, 5.0))  # the integral path too
    a = Simulator(open_world(), SimConfig(engine="python", gains=gains)).run(circle)
    b = Simulator(open_world(), SimConfig(engine="numba", gains=gains)).run(circle)
    assert a.status == b.status and len(a.log) == len(b.log)
    for name in a.log.__dataclass_fields__:
        assert np.array_equal(getattr(a.log, name), getattr(b.log, name)), name


def test_numba_cache_folder_follows_every_inlined_source():
    """A cached kernel must never outlive an edit of the controller, mixer or termination
    checks it inlines."""
    from quadsim.sim import kernels
    from quadsim.sim.jit import cache_dir

    inlined = kernels.inlined_functions()
    full = cache_dir(inlined)
    for i in range(len(inlined)):
        assert cache_dir(inlined[:i] + inlined[i + 1:]) != full
    assert full == cache_dir(kernels.inlined_functions())


def test_a_step_that_never_settles_is_not_reported_as_reached():
    """Experiments run to the end of the reference; they reach the goal only if settled there."""
    flight, _ = step_response("z", 0.5, config=SimConfig(gains=Gains().scaled(0.05)))  # too soft to settle
    assert flight.status is Status.TIMEOUT
    assert np.linalg.norm(flight.end_position - [0.0, 0.0, 1.5]) > SimConfig().goal_tolerance
    flight, _ = step_response("z", 0.5)
    assert flight.status is Status.REACHED_GOAL


def test_flight_ends_where_the_message_says():
    world = open_world(half_size=3.0)
    flight = Simulator(world).run(Accelerate((0, 0, 1.5), (1, 0, 0), 20.0, duration=5.0))
    assert flight.status is Status.OUT_OF_BOUNDS
    assert flight.end_position[0] > world.upper[0]  # the state that left the bounds
    assert f"t={flight.end_time:.3f} s" in flight.message
    assert flight.end_time == pytest.approx(flight.log.time[-1] + 1 / SimConfig().control_rate)


def test_the_attitude_error_is_half_the_vee_of_the_rotation_matrices_skew_part():
    from quadsim.control.inner import attitude_error

    rng = np.random.default_rng(11)
    for _ in range(300):
        desired, actual = rng.normal(size=4) * rng.uniform(0.3, 3.0), rng.normal(size=4) * rng.uniform(0.3, 3.0)
        if rng.random() < 0.3:  # nearly agreeing, and q against -q
            actual = -desired * 1.7 + rng.normal(size=4) * 1e-3
        rd, r = (Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix() for q in (desired, actual))
        m = rd.T @ r - r.T @ rd
        expected = 0.5 * np.array([m[2, 1], m[0, 2], m[1, 0]])
        np.testing.assert_allclose(attitude_error(tuple(desired), tuple(actual)), expected, atol=1e-12)


def test_a_step_that_settles_with_an_offset_is_measured_against_its_settled_value():
    """A second-order response (zeta 0.6, wn 4 rad/s) that moves 70% of the commanded step, from a
    start offset below the commanded one: scipy's response of the same model, scaled, gives the
    rise, overshoot and settling a control engineer reads off it."""
    zeta, wn, gain, offset = 0.6, 4.0, 0.7, -0.1  # gain: the settled change / the step; offset: m at the step
    t = np.linspace(0.0, 6.0, 3001)
    _, y = signal.step(signal.lti([wn * wn], [1.0, 2 * zeta * wn, wn * wn]), T=t)
    rise = t[np.argmax(y >= 0.9)] - t[np.argmax(y >= 0.1)]
    settle = t[np.nonzero(np.abs(y - 1) > 0.02)[0][-1] + 1]
    start, target = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.5])
    positions = np.tile(start, (len(t), 1))
    positions[:, 2] += offset + gain * 0.5 * y
    m = step_metrics(t, positions, start, target)
    assert m.rise_time == pytest.approx(rise, abs=0.01) and m.settling_time == pytest.approx(settle, abs=0.01)
    assert m.overshoot == pytest.approx(y.max() - 1.0, abs=1e-3)
    assert m.settled == pytest.approx(gain, abs=1e-3)
    assert m.steady_state_error == pytest.approx(0.5 - offset - gain * 0.5, abs=1e-3)  # m from the command
    assert m.damping_ratio == pytest.approx(zeta, abs=0.02) and m.natural_frequency == pytest.approx(wn, rel=0.02)


def test_the_lab_step_has_a_rise_and_a_settling_time(run_cli):
    code, out, err = run_cli("step", "--axis", "z", "--size", "0.5", "--profile", "lab", "--gain-scale", "0.7",
                             "--json")
    m = json.loads(out)
    assert code == 0, err
    assert 0.3 < m["rise_time"] < 1.5 and 0.5 < m["settling_time"] < 3.5  # they were NaN
    assert 0.1 < m["steady_state_error"] < 0.25  # the lab's payload: the report's Fig. 1 has 0.25 m
    assert 0.3 < m["damping_ratio"] < 1.5  # it was the fit's bound, 20
    assert m["settled"] == pytest.approx(1.0, abs=0.05)  # it moves the step, offset throughout


def test_a_step_that_does_not_move_has_no_times():
    t = np.linspace(0.0, 2.0, 101)
    m = step_metrics(t, np.tile([0.0, 0.0, 1.0], (101, 1)), [0, 0, 1], [0, 0, 1.5])
    assert math.isnan(m.rise_time) and math.isnan(m.settling_time) and m.steady_state_error == pytest.approx(0.5)
