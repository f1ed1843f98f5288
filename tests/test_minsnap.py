"""Minimum snap: interpolation, continuity, rest, and optimality against generic QP solvers."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.polynomial import polynomial as P
from scipy.optimize import minimize

from quadsim.planning.minsnap import minimum_snap
from quadsim.planning.polynomial import PiecewisePolynomial


def random_problem(seed: int, m: int):
    rng = np.random.default_rng(seed)
    waypoints = np.cumsum(rng.uniform(-1.5, 1.5, (m + 1, 3)), axis=0)
    durations = rng.uniform(0.2, 3.0, m)
    return waypoints, durations


def piece_derivative(traj, piece: int, order: int, tau: float) -> np.ndarray:
    """(3,) the order-th derivative of a piece at local time tau, by numpy's polynomial module."""
    return np.array([P.polyval(tau, P.polyder(traj.coefficients[piece, :, a], order))
                     for a in range(3)])


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 12))
def test_passes_waypoints_is_c6_and_at_rest(seed, m):
    waypoints, durations = random_problem(seed, m)
    traj = minimum_snap(waypoints, durations)
    scale = 1 + np.abs(waypoints).max()
    for i in range(m):
        np.testing.assert_allclose(piece_derivative(traj, i, 0, 0.0), waypoints[i], atol=1e-9 * scale)
        np.testing.assert_allclose(piece_derivative(traj, i, 0, durations[i]), waypoints[i + 1],
                                   atol=1e-9 * scale)
    for i in range(m - 1):
        for d in range(1, 7):
            left = piece_derivative(traj, i, d, durations[i])
            right = piece_derivative(traj, i + 1, d, 0.0)
            np.testing.assert_allclose(left, right, rtol=1e-7,
                                       atol=1e-7 * (1 + np.abs(left).max()))
    for d in (1, 2, 3):
        np.testing.assert_allclose(piece_derivative(traj, 0, d, 0.0), 0, atol=1e-9 * scale)
        np.testing.assert_allclose(piece_derivative(traj, m - 1, d, durations[-1]), 0,
                                   atol=1e-8 * scale)


def snap_hessian(T: float) -> np.ndarray:
    """(8, 8) H with integral of snap^2 over [0, T] = c^T H c, c ascending coefficients."""
    H = np.zeros((8, 8))
    for k in range(4, 8):
        for l in range(4, 8):
            fk = k * (k - 1) * (k - 2) * (k - 3)
            fl = l * (l - 1) * (l - 2) * (l - 3)
            H[k, l] = fk * fl * T ** (k + l - 7) / (k + l - 7)
    return H


def qp_constraints(waypoints_1d, durations):
    """Equality constraints of the generic QP for one axis: waypoints, rest at both ends and
    continuity of velocity, acceleration and jerk only (no higher continuity imposed)."""
    m = len(durations)
    rows, rhs = [], []

    def deriv_row(piece, order, tau):
        row = np.zeros(8 * m)
        for k in range(order, 8):
            row[8 * piece + k] = np.prod(range(k - order + 1, k + 1)) * tau ** (k - order)
        return row

    for i in range(m):
        rows += [deriv_row(i, 0, 0.0), deriv_row(i, 0, durations[i])]
        rhs += [waypoints_1d[i], waypoints_1d[i + 1]]
    for d in (1, 2, 3):
        rows += [deriv_row(0, d, 0.0), deriv_row(m - 1, d, durations[-1])]
        rhs += [0.0, 0.0]
    for i in range(m - 1):
        for d in (1, 2, 3):
            rows.append(deriv_row(i, d, durations[i]) - deriv_row(i + 1, d, 0.0))
            rhs.append(0.0)
    return np.array(rows), np.array(rhs)


@pytest.mark.parametrize("seed,m", [(0, 1), (1, 3), (2, 4)])
def test_no_generic_qp_finds_lower_snap(seed, m):
    waypoints, durations = random_problem(seed, m)
    traj = minimum_snap(waypoints, durations)
    H = np.zeros((8 * m, 8 * m))
    for i, T in enumerate(durations):
        H[8 * i:8 * i + 8, 8 * i:8 * i + 8] = snap_hessian(T)
    ours_total = 0.0
    for axis in range(3):
        A, b = qp_constraints(waypoints[:, axis], durations)
        ours = traj.coefficients[:, :, axis].ravel()
        np.testing.assert_allclose(A @ ours, b, atol=1e-8)  # ours is feasible for the QP
        cost_ours = ours @ H @ ours
        ours_total += cost_ours
        # 1. The exact QP optimum from its KKT system (dense solve).
        n, k = A.shape[1], A.shape[0]
        kkt = np.block([[2 * H, A.T], [A, np.zeros((k, k))]])
        x_kkt = np.linalg.lstsq(kkt, np.concatenate([np.zeros(n), b]), rcond=None)[0][:n]
        cost_kkt = x_kkt @ H @ x_kkt
        assert cost_ours <= cost_kkt * (1 + 1e-6) + 1e-9
        # 2. A general-purpose constrained optimiser started from a feasible perturbation.
        x0 = x_kkt + np.linalg.lstsq(A, b - A @ x_kkt, rcond=None)[0]
        res = minimize(lambda x: x @ H @ x, x0, jac=lambda x: 2 * H @ x, method="SLSQP",
                       constraints=[{"type": "eq", "fun": lambda x: A @ x - b, "jac": lambda x: A}],
                       options={"maxiter": 500, "ftol": 1e-14})
        assert np.abs(A @ res.x - b).max() < 1e-6, res.message
        assert cost_ours <= res.fun * (1 + 1e-6) + 1e-9
    assert traj.snap_cost() == pytest.approx(ours_total, rel=1e-9)


def test_snap_cost_matches_numerical_integral():
    waypoints, durations = random_problem(5, 4)
    traj = minimum_snap(waypoints, durations)
    t = np.linspace(0, traj.duration, 200_001)
    snap = traj.sample(t).snap
    integral = np.trapezoid((snap ** 2).sum(axis=1), t)
    assert traj.snap_cost() == pytest.approx(integral, rel=1e-4)


def test_sample_is_vectorised_clamped_and_a_trajectory():
    waypoints, durations = random_problem(7, 5)
    traj = minimum_snap(waypoints, durations)
    assert traj.duration == pytest.approx(durations.sum())  # the Trajectory protocol's attribute
    t = np.array([-1.0, 0.0, traj.duration / 3, traj.duration, traj.duration + 5])
    s = traj.sample(t)
    for name in ("position", "velocity", "acceleration", "jerk", "snap"):
        assert getattr(s, name).shape == (5, 3)
    assert s.yaw.shape == s.yaw_rate.shape == (5,)
    np.testing.assert_allclose(s.position[0], waypoints[0])
    np.testing.assert_allclose(s.position[-1], waypoints[-1], atol=1e-9)
    np.testing.assert_allclose(s.velocity[[0, -1]], 0, atol=1e-9)
    # Unsorted input gives the same samples as sorted input, in the caller's order.
    shuffled = np.random.default_rng(0).permutation(np.linspace(0, traj.duration, 101))
    np.testing.assert_allclose(traj.sample(shuffled).position,
                               traj.sample(np.sort(shuffled)).position[np.argsort(np.argsort(shuffled))])
    # Velocity is the derivative of position.
    tt = np.linspace(0.1, traj.duration - 0.1, 50)
    h = 1e-6
    fd = (traj.sample(tt + h).position - traj.sample(tt - h).position) / (2 * h)
    np.testing.assert_allclose(traj.sample(tt).velocity, fd, rtol=1e-5, atol=1e-5)


def test_two_hundred_segments_solve_and_interpolate():
    waypoints, durations = random_problem(11, 200)
    traj = minimum_snap(waypoints, durations)
    np.testing.assert_allclose(traj.sample(traj.breaks).position, waypoints, atol=1e-8)


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="durations"):
        minimum_snap(np.zeros((3, 3)), np.array([1.0]))
    with pytest.raises(ValueError, match="> 0"):
        minimum_snap(np.zeros((3, 3)), np.array([1.0, 0.0]))


def test_piecewise_polynomial_yaw_is_evaluated():
    coefficients = np.zeros((1, 8, 4))
    coefficients[0, 1, 3] = 0.5  # yaw = 0.5 t
    traj = PiecewisePolynomial(durations=np.array([2.0]), coefficients=coefficients)
    s = traj.sample(np.array([1.0]))
    assert s.yaw[0] == pytest.approx(0.5)
    assert s.yaw_rate[0] == pytest.approx(0.5)
