"""Every attitude conversion against scipy's Rotation, on random attitudes: the module the
loops, controllers and kernels share (quadsim.control.rotation), and the places that read an
attitude through it (the firmware's Euler angles, Mellinger's thrust axis, the env kernels'
aerodynamics), against scipy or MuJoCo's own xmat."""

from __future__ import annotations

import math
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from quadsim.control import rotation

FOUR = st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda q: np.linalg.norm(q) > 0.1)
# Half turns about each axis and about a diagonal: the branches of Shepperd's method where the
# trace is negative, and the edge between them.
HALF_TURNS = [[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [0, 1, 1, 0], [0, 1, 0, 1], [0, 0, 1, 1], [0, 1, 1, 1],
              [1e-9, 1, 0, 0], [0.01, 0, 0, 1]]
QUATERNIONS = st.one_of(FOUR, st.sampled_from(HALF_TURNS))


def unit(q) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return q / np.linalg.norm(q)


def scipy_rotation(q) -> Rotation:
    return Rotation.from_quat(q, scalar_first=True)


def assert_same_angles(a, b, atol: float) -> None:
    """Angles equal up to whole turns (-pi and pi are one yaw)."""
    np.testing.assert_allclose(np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b)))), 0.0, atol=atol)


def same_attitude(a, b) -> bool:
    """q and -q are one attitude."""
    return np.allclose(a, b, atol=1e-12) or np.allclose(a, -np.asarray(b), atol=1e-12)


@settings(max_examples=150, deadline=None)
@given(QUATERNIONS)
def test_matrix_from_quaternion_is_scipys_matrix(q):
    q = unit(q)
    r = np.array(rotation.matrix_from_quaternion(*q))
    np.testing.assert_allclose(r, scipy_rotation(q).as_matrix().ravel(), atol=1e-15)


@settings(max_examples=100, deadline=None)
@given(QUATERNIONS, st.floats(0.2, 5.0))
def test_unit_quaternion_divides_by_the_norm(q, scale):
    u = rotation.unit_quaternion(*(scale * np.asarray(q)))
    np.testing.assert_allclose(u, unit(q), atol=1e-15)


@settings(max_examples=150, deadline=None)
@given(QUATERNIONS)
def test_quaternion_from_matrix_is_scipys_quaternion_with_w_at_least_zero(q):
    q = unit(q)
    m = scipy_rotation(q).as_matrix()
    got = np.array(rotation.quaternion_from_matrix(*m.ravel()))
    assert got[0] >= 0 and same_attitude(got, q)
    np.testing.assert_allclose(scipy_rotation(got).as_matrix(), m, atol=1e-14)


@settings(max_examples=150, deadline=None)
@given(st.floats(-math.pi, math.pi), st.floats(-math.pi / 2, math.pi / 2), st.floats(-math.pi, math.pi))
def test_euler_angles_are_scipys_intrinsic_z_y_x(roll, pitch, yaw):
    expected = Rotation.from_euler("ZYX", [yaw, pitch, roll])  # R = Rz(yaw) Ry(pitch) Rx(roll)
    q = rotation.quaternion_from_euler(roll, pitch, yaw)
    np.testing.assert_allclose(scipy_rotation(q).as_matrix(), expected.as_matrix(), atol=1e-15)
    if abs(pitch) < math.pi / 2 - 1e-3:  # away from gimbal lock the angles come back
        assert_same_angles(rotation.euler_from_quaternion(*q), expected.as_euler("ZYX")[::-1], atol=1e-12)


@settings(max_examples=150, deadline=None)
@given(QUATERNIONS)
def test_euler_from_quaternion_gives_the_attitude_back(q):
    q = unit(q)
    roll, pitch, yaw = rotation.euler_from_quaternion(*q)
    assert abs(pitch) <= math.pi / 2 and abs(roll) <= math.pi and abs(yaw) <= math.pi
    if abs(pitch) < math.pi / 2 - 1e-3:
        back = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
        np.testing.assert_allclose(back, scipy_rotation(q).as_matrix(), atol=1e-12)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.floats(-4, 4), min_size=3, max_size=3), st.sampled_from([1.0, 1e-6, 1e-16, 0.0]))
def test_quaternion_from_rotation_vector_is_scipys(r, scale):
    r = scale * np.asarray(r)
    q = rotation.quaternion_from_rotation_vector(*r)
    assert same_attitude(q, Rotation.from_rotvec(r).as_quat(scalar_first=True))


@settings(max_examples=150, deadline=None)
@given(QUATERNIONS, QUATERNIONS)
def test_quaternion_product_is_the_rotation_b_then_a(a, b):
    a, b = unit(a), unit(b)
    got = rotation.quaternion_product(*a, *b)
    expected = (scipy_rotation(a) * scipy_rotation(b)).as_quat(scalar_first=True)
    assert same_attitude(got, expected)


@pytest.mark.filterwarnings("ignore:Gimbal lock detected")
@settings(max_examples=100, deadline=None)
@given(QUATERNIONS)
def test_the_firmwares_euler_degrees_are_scipys_with_pitch_negated(q):
    from quadsim.control.firmware import legacy_euler_degrees

    q = unit(q)
    yaw, pitch, roll = scipy_rotation(q).as_euler("ZYX")
    if abs(pitch) < math.pi / 2 - 1e-3:  # away from gimbal lock, where scipy sets roll to zero
        assert_same_angles(np.radians(legacy_euler_degrees(*q)), (roll, -pitch, yaw), atol=1e-12)


@pytest.fixture(scope="module")
def scene():
    from quadsim.sim import Simulator, open_world

    sim = Simulator(open_world())
    return sim.model, sim.vehicle


def mujoco_xmat(model, body: int, q) -> np.ndarray:
    """MuJoCo's own world_from_body matrix of the body at attitude q (its kinematics)."""
    data = mujoco.MjData(model)
    data.qpos[3:7] = q
    mujoco.mj_kinematics(model, data)
    return data.xmat[body].reshape(3, 3).copy()


@settings(max_examples=50, deadline=None)
@given(QUATERNIONS, st.lists(st.floats(-5, 5), min_size=3, max_size=3))
def test_mellingers_thrust_is_its_force_along_the_body_z_axis(scene, q, acceleration):
    """At the reference (no position or velocity error) the Mellinger law's thrust is
    m (a + g e3) . R e3, R as MuJoCo computes it."""
    from quadsim.control.mellinger import Mellinger

    model, vehicle = scene
    q = unit(q)
    zeros = np.zeros(3)
    state = SimpleNamespace(position=zeros, velocity=zeros, quaternion=q, angular_velocity=zeros,
                            rotor_thrusts=np.zeros(4))
    reference = SimpleNamespace(position=zeros, velocity=zeros, acceleration=np.array(acceleration), jerk=zeros,
                                snap=zeros, yaw=0.0, yaw_rate=0.0)
    controller, thrusts = Mellinger(vehicle), []
    units = controller.units
    command = units.command  # the thrust before the power distribution's cap, which large moments lower

    def recorded(thrust, *moments):
        thrusts.append(units.thrust(thrust))
        return command(thrust, *moments)
    units.command = recorded
    controller.update(0.0, state, reference)
    force = vehicle.mass * (np.array(acceleration) + [0, 0, vehicle.gravity])
    expected = force @ mujoco_xmat(model, vehicle.body_id, q)[:, 2]
    if expected > 1e-9:  # at or below zero the firmware idles the motors
        assert thrusts == [pytest.approx(expected, rel=1e-12)]


@settings(max_examples=50, deadline=None)
@given(QUATERNIONS, st.floats(0.5, 2.0), st.lists(st.floats(-3, 3), min_size=9, max_size=9),
       st.lists(st.floats(0.0, 0.15), min_size=4, max_size=4))
def test_the_env_kernels_drag_is_the_body_wrench_turned_by_mujocos_attitude(scene, q, scale, motion, thrusts):
    """quadsim.envs.kernel.aero_force reads the state row's quaternion (of any length) and
    turns the body-frame drag to the world frame: MuJoCo's xmat times aero_wrench's wrench."""
    from quadsim.control.se3 import Gains
    from quadsim.envs import kernel
    from quadsim.physics.aero import aero_wrench

    model, vehicle = scene
    q = unit(q)
    v, w, wind = motion[0:3], motion[3:6], motion[6:9]
    s = np.zeros(kernel.ACT + 4)
    s[kernel.QUAT:kernel.QUAT + 4], s[kernel.VEL:kernel.VEL + 3], s[kernel.RATE:kernel.RATE + 3] = scale * q, v, w
    s[kernel.ACT:kernel.ACT + 4] = thrusts
    drag = np.array([1.0251e-6, 7.553e-7, 0.01, 0.02, 0.03])  # k_d, k_z, body drag
    got = kernel.aero_force(kernel.kernel_constants(vehicle, Gains()), drag, np.array(wind), s)

    r = mujoco_xmat(model, vehicle.body_id, q)
    speeds = np.sqrt(np.array(thrusts) / vehicle.k_thrust)
    hubs = [tuple(map(float, p)) for p in vehicle.rotor_positions]
    body = np.array(aero_wrench(tuple(r.ravel()), v, wind, w, hubs, speeds, drag[0], drag[1], tuple(drag[2:])))
    np.testing.assert_allclose(got, [*(r @ body[:3]), *(r @ body[3:])], rtol=1e-9, atol=1e-15)
