"""The function the plug-in loop calls every step at the wrench levels (the inner loops and
the mixer: quadsim.control.actuation's handlers), against the documented equations written
out independently with numpy: rotation matrices, e_R = 1/2 vee(R_d^T R - R^T R_d),
M = J (-K_R e_R - K_w e_w) + w x J w, rotor thrusts = inverse allocation @ wrench. Its
constants are folded and its mixer written out, so it must agree to rounding, at random
states and commands, for the Crazyflie and for a rotor order the written-out mixer does not
cover."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quadsim.control import CTBR, ThrustAttitude, ThrustMoments
from quadsim.control.actuation import Actuation, x_layout
from quadsim.control.mixer import mix, mixer_constants
from quadsim.control.se3 import Gains
from quadsim.errors import ControllerError
from quadsim.sim import Simulator, open_world

RTOL = 1e-12  # of the largest term summed: the folded constants round differently, nothing more
CASES = 3000


@pytest.fixture(scope="module")
def crazyflie():
    return Simulator(open_world()).vehicle


def permuted(vehicle):
    """The same airframe with its rotors numbered in another order (not the X that the written-out
    mixer covers, so every command goes through `mix`)."""
    order = [2, 0, 3, 1]
    fields = ("rotor_positions", "rotor_axes", "yaw_torque_per_newton", "thrust_min", "thrust_max",
              "motor_time_constant")
    return dataclasses.replace(vehicle, **{f: getattr(vehicle, f)[order] for f in fields})


def expected_moments(vehicle, gains, command, q, w):
    """M (3,) and the size of its largest term, from the equations with matrices."""
    J = np.asarray(vehicle.inertia, dtype=float)
    k_rot, k_rate = np.asarray(gains.k_rot), np.asarray(gains.k_rate)
    if isinstance(command, CTBR):
        e_r, e_w = np.zeros(3), w - np.asarray(command.body_rates)
    else:
        qd = np.asarray(command.quaternion)
        rd, r = (Rotation.from_quat([v[1], v[2], v[3], v[0]]).as_matrix() for v in (qd, q))
        m = rd.T @ r - r.T @ rd
        e_r, e_w = 0.5 * np.array([m[2, 1], m[0, 2], m[1, 0]]), w
    terms = np.stack([-J * k_rot * e_r, -J * k_rate * e_w, np.cross(w, J * w)])
    return terms.sum(axis=0), np.abs(terms).max()


def random_case(rng):
    """A state (unit quaternion, body rates to 8 rad/s) and a command of each inner level."""
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    if rng.random() < 0.2:
        q = -q
    w = rng.normal(0.0, 3.0, 3)
    u1 = rng.uniform(0.0, 0.7)
    rates = rng.normal(0.0, 3.0, 3)
    if rng.random() < 0.5:  # near the state: mostly unsaturated, the mixer's written-out case
        qd, rates = q + rng.normal(0, 2e-3, 4), w + rng.normal(0, 2e-2, 3)
        u1 = rng.uniform(0.2, 0.35)
    else:
        qd = rng.normal(size=4)
    qd = qd * rng.uniform(0.5, 2.0)  # the attitude loop takes any length of q_d
    return q, w, (CTBR(u1, tuple(rates)), ThrustAttitude(u1, tuple(qd)))


@pytest.mark.parametrize("layout", ["crazyflie", "permuted"])
def test_the_inner_loops_and_mixer_are_the_documented_equations(crazyflie, layout):
    vehicle = crazyflie if layout == "crazyflie" else permuted(crazyflie)
    mc = mixer_constants(vehicle)
    assert x_layout(mc) == (layout == "crazyflie")
    gains = Gains()
    actuate = Actuation(vehicle, gains).handlers[CTBR]  # the wrench levels' one function
    inverse = np.linalg.inv(vehicle.allocation_matrix())
    lo, hi = mc[16], mc[17]
    rng = np.random.default_rng(7)
    unsaturated = 0
    for _ in range(CASES):
        q, w, commands = random_case(rng)
        qpos, qvel = (0.0, 0.0, 1.0, *q.tolist()), (0.0, 0.0, 0.0, *w.tolist())
        for command in commands:
            u1, mx, my, mz, *rotors = actuate(command, qpos, qvel)
            moments, scale = expected_moments(vehicle, gains, command, q, w)
            assert u1 == command.thrust
            np.testing.assert_allclose((mx, my, mz), moments, rtol=0, atol=RTOL * scale)
            thrusts = inverse @ [u1, *moments]
            if np.all((thrusts >= lo + 1e-9) & (thrusts <= hi - 1e-9)):
                unsaturated += 1
                np.testing.assert_allclose(rotors, thrusts, rtol=0, atol=RTOL * max(1.0, scale * np.abs(inverse).max()))
            else:  # saturated: the general mixer, on the moments just checked
                assert tuple(rotors) == mix(mc, u1, mx, my, mz)
    assert unsaturated > CASES // 3  # the written-out case was exercised


def test_written_out_mixer_gives_mix_bits_for_thrust_and_moments(crazyflie):
    """The ThrustMoments level flies exactly as through `mix` (the built-in se3 as a plug-in
    returns ThrustMoments and flies bit-identically to the built-in)."""
    actuate, mc = Actuation(crazyflie).handlers[ThrustMoments], mixer_constants(crazyflie)
    rng = np.random.default_rng(3)
    for _ in range(CASES):
        u1, moments = rng.uniform(0.0, 0.7), tuple(rng.normal(0.0, rng.choice([1e-4, 1e-3, 1e-2]), 3))
        assert actuate(ThrustMoments(u1, moments), None, None)[4:] == mix(mc, u1, *moments)


def test_a_state_with_an_unnormalised_quaternion_is_normalised_first(crazyflie):
    """Actuation(command, state) (an estimator's state may drift from unit length) gives what
    the loop gives for the unit quaternion."""
    actuation = Actuation(crazyflie)
    q, w = np.array([0.9, 0.1, -0.2, 0.3]), np.array([0.5, -1.0, 2.0])
    q /= np.linalg.norm(q)
    command = ThrustAttitude(0.3, (1.0, 0.0, 0.0, 0.0))
    state = type("S", (), {"quaternion": 1.3 * q, "angular_velocity": w})
    loop = actuation.handlers[ThrustAttitude](command, (0.0, 0.0, 0.0, *q.tolist()), (0.0, 0.0, 0.0, *w.tolist()))
    np.testing.assert_allclose(actuation(command, state), loop, rtol=1e-14, atol=1e-17)


def test_a_zero_quaternion_is_an_unusable_command(crazyflie):
    state = type("S", (), {"quaternion": np.array([1.0, 0.0, 0.0, 0.0]), "angular_velocity": np.zeros(3)})
    with pytest.raises(ControllerError, match="unusable ThrustAttitude"):
        Actuation(crazyflie)(ThrustAttitude(0.3, (0.0, 0.0, 0.0, 0.0)), state)
