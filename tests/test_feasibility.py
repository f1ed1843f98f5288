"""Flatness feasibility against an independent numerical derivation, and the time scale it drives."""

from __future__ import annotations

import numpy as np
import pytest

from quadsim.planning.feasibility import FeasibilityLimits, assess, default_vehicle, flat_state, global_time_scale
from quadsim.planning.minsnap import minimum_snap
from quadsim.planning.trajectory import Circle


def _random_trajectory(seed: int, speed: float = 3.0):
    rng = np.random.default_rng(seed)
    w = np.cumsum(rng.uniform(-1, 1, size=(6, 3)), axis=0)
    lengths = np.linalg.norm(np.diff(w, axis=0), axis=1)
    return minimum_snap(w, lengths / speed + 0.2)


def _rotation_from_acceleration(acc, yaw, g):
    """world_from_body from the thrust direction and yaw alone (no jerk, no snap)."""
    z = acc + [0, 0, g]
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    xc = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=1)
    y = np.cross(z, xc)
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    return np.stack([np.cross(y, z), y, z], axis=2)


@pytest.mark.parametrize("case", ["circle", "minsnap0", "minsnap1"])
def test_flatness_matches_finite_differences_of_the_attitude(case):
    """Body rates, angular acceleration and rotor thrusts from jerk and snap agree with finite
    differences of the attitude that the acceleration alone implies."""
    vehicle = default_vehicle()
    traj = Circle(center=(0, 0, 1), radius=0.8, speed=2.5, laps=1) if case == "circle" \
        else _random_trajectory(int(case[-1]))
    h = 1e-5
    t = np.linspace(0.05, traj.duration - 0.05, 41)
    # Yaw: the circle and min-snap trajectories hold it at zero; turn it at a constant rate to
    # test the yaw terms.
    def attitude(times):
        f = traj.sample(times)
        return _rotation_from_acceleration(f.acceleration, 0.3 + 0.5 * times, vehicle.gravity)

    def rates(times):
        r0, r1 = attitude(times - h), attitude(times + h)
        r = attitude(times)
        wh = np.einsum("nji,njk->nik", r, (r1 - r0) / (2 * h))  # R^T dR/dt
        return np.stack([wh[:, 2, 1], wh[:, 0, 2], wh[:, 1, 0]], axis=1)

    w_fd = rates(t)
    alpha_fd = (rates(t + 10 * h) - rates(t - 10 * h)) / (20 * h)
    flat = traj.sample(t)
    flat = type(flat)(flat.position, flat.velocity, flat.acceleration, flat.jerk, flat.snap,
                      0.3 + 0.5 * t, np.full(len(t), 0.5))
    state = flat_state(flat, vehicle)
    np.testing.assert_allclose(state.rotation, attitude(t), atol=1e-12)
    np.testing.assert_allclose(state.body_rates, w_fd, atol=1e-4 * max(1, np.abs(w_fd).max()))
    np.testing.assert_allclose(state.angular_acceleration, alpha_fd, atol=1e-3 * max(1, np.abs(alpha_fd).max()))
    # The rotor thrusts reproduce collective thrust m|a + g| and Euler's moments through the
    # model's allocation matrix.
    J = vehicle.inertia
    moments = alpha_fd * J + np.cross(w_fd, w_fd * J)
    collective = vehicle.mass * np.linalg.norm(flat.acceleration + [0, 0, vehicle.gravity], axis=1)
    wrench = state.rotor_thrusts @ vehicle.allocation_matrix().T
    np.testing.assert_allclose(wrench[:, 0], collective, rtol=1e-12)
    np.testing.assert_allclose(wrench[:, 1:], moments, atol=1e-3 * np.abs(moments).max() + 1e-12)


def test_hover_is_feasible_and_balanced():
    vehicle = default_vehicle()
    traj = minimum_snap(np.array([[0, 0, 1.0], [0, 0, 1.0 + 1e-9]]), np.array([10.0]))
    f = assess(traj)
    assert f.feasible and f.utilisation < 1e-3
    assert f.peaks["rotor_thrust"] == pytest.approx(vehicle.hover_thrust, rel=1e-6)


def test_the_time_scale_is_the_smallest_that_is_feasible():
    traj = _random_trajectory(3, speed=20.0)
    assert not assess(traj).feasible
    k = global_time_scale(traj)
    assert k > 1
    assert assess(traj, scale=k).feasible and not assess(traj, scale=k / 1.01).feasible
    # Retiming by k is the same as re-solving with every duration times k (same curve).
    slowed = minimum_snap(traj.waypoints, traj.durations * k)
    assert assess(slowed).utilisation == pytest.approx(assess(traj, scale=k).utilisation, rel=1e-6)


def test_limits_are_checked():
    with pytest.raises(ValueError, match="rotor_min_fraction"):
        FeasibilityLimits(rotor_max_fraction=0.1, rotor_min_fraction=0.2)


def test_a_speed_limit_binds_as_the_peak_speed_and_slows_by_its_ratio():
    """The speed constraint against the peak of densely sampled velocities: its utilisation is
    peak / max_speed, and retiming by k divides the speed by k, so the slow-down is that ratio."""
    traj = _random_trajectory(5, speed=2.0)
    t = np.linspace(0.0, traj.duration, 20001)
    peak = float(np.linalg.norm(traj.sample(t).velocity, axis=1).max())
    limit = peak / 3.0
    f = assess(traj, limits=FeasibilityLimits(max_speed=limit))
    assert f.binding == "speed" and f.peaks["speed"] == pytest.approx(peak, rel=1e-3)
    assert f.utilisation == pytest.approx(3.0, rel=1e-3)
    assert global_time_scale(traj, limits=FeasibilityLimits(max_speed=limit)) == pytest.approx(3.0, rel=5e-3)
    with pytest.raises(ValueError, match="max_speed"):
        FeasibilityLimits(max_speed=0.0)


def test_tightened_limits_take_the_stricter_of_each():
    planner = FeasibilityLimits(rotor_max_fraction=0.9, max_tilt=np.radians(70.0))
    controller = FeasibilityLimits(rotor_min_fraction=0.2, max_tilt=np.radians(15.0), max_speed=1.0)
    both = planner.tightened(controller)
    assert both == FeasibilityLimits(rotor_max_fraction=0.9, rotor_min_fraction=0.2, max_tilt=np.radians(15.0),
                                     max_speed=1.0)
    assert planner.tightened(None) is planner
    assert controller.describe() == "rotor_min_fraction 0.2, max_tilt 15 deg, max_speed 1 m/s"
    assert FeasibilityLimits().describe() == ""
