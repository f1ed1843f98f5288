"""The built-in se3 law, and the profiled loop's split of it, against the numpy reference of
tests/se3_reference.py on random states and references with jerk, snap and a yaw rate: the
body-rate feed-forward, the thrust cap and the integral included."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from se3_reference import desired_attitude, desired_force, se3_reference, world_from_body

from quadsim.control.layout import REF_JERK, REF_SNAP, REF_YAW, REF_YAW_RATE
from quadsim.control.se3 import SE3, Gains, controller_constants
from quadsim.sim.profiled import se3_thrust_attitude

DT = 0.002


def floats(n: int, bound: float):
    return st.lists(st.floats(-bound, bound), min_size=n, max_size=n)


QUATERNION = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 0.1)
# position, velocity, acceleration (to 8 m/s^2: some flights ask for more than the thrust cap),
# jerk, snap, yaw, yaw rate
REFERENCE = st.tuples(floats(3, 1.0), floats(3, 2.0), floats(3, 8.0), floats(3, 20.0), floats(3, 100.0),
                      st.floats(-3.2, 3.2), st.floats(-3.0, 3.0))
STATE = st.tuples(floats(3, 1.0), floats(3, 2.0), floats(3, 6.0))  # position, velocity, body rates
GAINS = st.sampled_from([Gains(), Gains(ki=(5.0, 5.0, 8.0)), Gains().scaled(0.7)])


@pytest.fixture(scope="module")
def vehicle():
    from quadsim.sim import Simulator, open_world

    return Simulator(open_world()).vehicle


def row(reference) -> list[float]:
    p, v, a, j, s, yaw, yaw_rate = reference
    return [*p, *v, *a, *j, *s, yaw, yaw_rate]


def well_posed(vehicle, gains, qpos, qvel, ref, integral) -> None:
    """Leave out the states where the law's direction is ill-conditioned (a thrust of almost
    nothing, or along the heading) or the cap is within rounding of binding."""
    force, _, uncapped = desired_force(vehicle, gains, qpos[0:3], qvel[0:3], ref, integral, DT)
    cap = 0.9 * float(np.sum(vehicle.thrust_max))
    b3 = force / np.linalg.norm(force)
    assume(np.linalg.norm(force) > 1e-3 and abs(np.linalg.norm(uncapped) - cap) > 1e-9)
    assume(np.linalg.norm(np.cross(b3, [np.cos(ref[REF_YAW]), np.sin(ref[REF_YAW]), 0.0])) > 0.05)


@settings(max_examples=300, deadline=None)
@given(QUATERNION, STATE, REFERENCE, GAINS, floats(3, 0.4))
def test_se3_is_the_reference_law_with_the_flatness_feed_forward(vehicle, quaternion, state, reference, gains,
                                                                  integral):
    q = np.array(quaternion) / np.linalg.norm(quaternion)
    qpos, qvel, ref = [*state[0], *q], [*state[1], *state[2]], row(reference)
    well_posed(vehicle, gains, qpos, qvel, ref, integral)
    controller = SE3(vehicle, gains, DT)
    controller.integral = list(integral)
    u1, *moments = controller.compute(qpos, qvel, ref)
    expected_u1, expected_moments, expected_integral = se3_reference(vehicle, gains, qpos, qvel, ref, integral, DT)
    assert u1 == pytest.approx(expected_u1, rel=1e-12, abs=1e-15)
    # The finite differences of w_d are good to ~1e-9 rad/s: J K_w times that is ~1e-12 N m.
    np.testing.assert_allclose(moments, expected_moments, rtol=1e-7, atol=1e-10)
    np.testing.assert_allclose(controller.integral, expected_integral, rtol=0, atol=1e-15)


@settings(max_examples=100, deadline=None)
@given(QUATERNION, STATE, REFERENCE)
def test_the_feed_forward_is_the_jerk_and_yaw_rates_and_snap_changes_nothing(vehicle, quaternion, state, reference):
    """Jerk and yaw rate move the moments by J K_w w_d exactly; the snap, not at all."""
    q = np.array(quaternion) / np.linalg.norm(quaternion)
    qpos, qvel, ref = [*state[0], *q], [*state[1], *state[2]], row(reference)
    well_posed(vehicle, Gains(), qpos, qvel, ref, (0, 0, 0))
    controller = SE3(vehicle)
    no_snap, still = list(ref), list(ref)
    no_snap[REF_SNAP] = [0.0] * 3
    still[REF_JERK], still[REF_SNAP], still[REF_YAW_RATE] = [0.0] * 3, [0.0] * 3, 0.0
    assert controller.compute(qpos, qvel, ref) == controller.compute(qpos, qvel, no_snap)
    _, with_ff, _ = se3_reference(vehicle, Gains(), qpos, qvel, ref)
    _, without, _ = se3_reference(vehicle, Gains(), qpos, qvel, still)
    np.testing.assert_allclose(np.subtract(controller.compute(qpos, qvel, ref)[1:], controller.compute(qpos, qvel, still)[1:]),
                               with_ff - without, rtol=1e-6, atol=1e-10)


@settings(max_examples=200, deadline=None)
@given(QUATERNION, STATE, REFERENCE, GAINS, floats(3, 0.4))
def test_the_labs_position_half_gives_the_reference_thrust_and_attitude(vehicle, quaternion, state, reference, gains,
                                                                         integral):
    """The profiled loop's offboard split (quadsim.sim.profiled.se3_thrust_attitude): u1 and
    the attitude R_d that it sends over the radio, as a quaternion."""
    q = np.array(quaternion) / np.linalg.norm(quaternion)
    qpos, qvel, ref = [*state[0], *q], [*state[1], *state[2]], row(reference)
    well_posed(vehicle, gains, qpos, qvel, ref, integral)
    c = controller_constants(vehicle, gains, DT)
    got_integral = list(integral)
    u1, quaternion_d = se3_thrust_attitude(c, got_integral, qpos, qvel, ref)
    expected_u1, _, expected_integral = se3_reference(vehicle, gains, qpos, qvel, ref, integral, DT)
    force, _, _ = desired_force(vehicle, gains, qpos[0:3], qvel[0:3], ref, integral, DT)
    assert u1 == pytest.approx(expected_u1, rel=1e-12, abs=1e-15)
    np.testing.assert_allclose(world_from_body(quaternion_d), desired_attitude(force, ref[REF_YAW]), atol=1e-12)
    np.testing.assert_allclose(got_integral, expected_integral, rtol=0, atol=1e-15)
