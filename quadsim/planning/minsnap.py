"""Minimum-snap trajectories through waypoints: the report's Eqn. 12, solved as a banded system.

With m pieces of 7th order (8 coefficients each) the 8m conditions are: position at every
waypoint (each interior one from both sides), rest at both ends (velocity, acceleration and
jerk zero) and continuity of derivatives 1..6 at every interior waypoint. The Euler-Lagrange
condition of min integral(snap^2) makes each optimal piece a 7th-order polynomial, and
continuity to the 6th derivative is exactly what the optimum satisfies at a junction, so this
square system has the minimum-snap trajectory as its unique solution (tests compare it with
a generic QP).

Each piece is solved in normalised time s = tau / T_i in [0, 1], which keeps the matrix
entries near 1 whatever the durations, and the unknowns and rows are ordered piece by piece,
so the matrix has 4 sub- and 4 super-diagonals: a banded LU solves it in O(m).
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb

import numpy as np
from scipy.linalg import solve_banded

from quadsim.planning.polynomial import _FALLING, N_COEFFS, PiecewisePolynomial

_K = np.arange(N_COEFFS)
# _BINOM[d, k] = C(k, d) = (d-th derivative at s = 1) / d!, the row for a derivative at a piece end.
_BINOM = np.array([[comb(k, d) for k in range(N_COEFFS)] for d in range(N_COEFFS)], dtype=float)
_BANDS = 4  # sub- and super-diagonals of the ordering above


@dataclass(frozen=True, eq=False)
class MinSnapTrajectory(PiecewisePolynomial):
    """A minimum-snap PiecewisePolynomial (yaw held at zero) with the waypoints it passes.

    waypoints: (m + 1, 3) world-frame metres; piece i runs from waypoint i to i + 1.
    """

    waypoints: np.ndarray

    def snap_cost(self) -> float:
        """Sum over x, y, z of the integral of snap^2 over the whole trajectory, m^2 s^-7."""
        c = self.coefficients[:, 4:, :3]  # (m, 4, 3) powers 4..7
        f = _FALLING[4, 4:]  # 24, 120, 360, 840
        k = np.arange(4, N_COEFFS)
        e = k[:, None] + k[None, :] - 7  # integral of t^(k+l-8) over [0, T] is T^e / e
        q = f[:, None] * f[None, :] * self.durations[:, None, None] ** e / e  # (m, 4, 4)
        return float(np.einsum("mka,mkl,mla->", c, q, c))


def minimum_snap(waypoints: np.ndarray, durations: np.ndarray) -> MinSnapTrajectory:
    """The minimum-snap trajectory through `waypoints` ((m + 1, 3) m) with piece `durations`
    ((m,) s, each > 0), at rest at both ends."""
    waypoints = np.asarray(waypoints, dtype=float)
    durations = np.asarray(durations, dtype=float)
    m = len(durations)
    if waypoints.shape != (m + 1, 3):
        raise ValueError(f"waypoints must be ({m + 1}, 3) for {m} durations, got {waypoints.shape}")
    if not np.all(durations > 0):
        raise ValueError("every segment duration must be > 0 s")
    ab, rhs = _banded_system(waypoints, durations)
    a = solve_banded((_BANDS, _BANDS), ab, rhs, overwrite_ab=True, overwrite_b=True,
                     check_finite=False).reshape(m, N_COEFFS, 3)
    coefficients = np.zeros((m, N_COEFFS, 4))
    # Back from normalised time: the s^k coefficient is T^k times the tau^k one.
    coefficients[:, :, :3] = a / durations[:, None, None] ** _K[None, :, None]
    return MinSnapTrajectory(durations=durations, coefficients=coefficients, waypoints=waypoints)


def _banded_system(waypoints: np.ndarray, durations: np.ndarray):
    """The 8m x 8m matrix of Eqn. 12 in LAPACK banded storage, and its (8m, 3) right side.

    Rows: 4 start conditions (position, velocity, acceleration, jerk of piece 0 at s = 0);
    for each junction i: piece i's end position, derivatives 1..6 matched, piece i + 1's start
    position; 4 end conditions. Junction row d is scaled by sqrt(T_i T_i+1)^d / d! so that its
    two sides read C(k, d) rho^(d/2) and -rho^(-d/2), rho = T_i+1 / T_i.
    """
    m = len(durations)
    n = N_COEFFS * m
    ab = np.zeros((2 * _BANDS + 1, n))
    rhs = np.zeros((n, 3))

    def put(rows, cols, vals):
        ab[_BANDS + rows - cols, cols] = vals

    d4 = np.arange(4)
    put(d4, d4, 1.0)  # a_0d = 0 for d >= 1, a_00 = start
    rhs[0] = waypoints[0]

    if m > 1:
        i = np.arange(m - 1)
        base = 4 + N_COEFFS * i  # (m - 1,) first row of each junction
        col_i, col_next = N_COEFFS * i, N_COEFFS * (i + 1)
        # End position of piece i: sum_k a_ik.
        put(np.repeat(base, N_COEFFS), (col_i[:, None] + _K).ravel(), 1.0)
        rhs[base] = waypoints[1:-1]
        # Derivatives 1..6 equal across the junction.
        rho = durations[1:] / durations[:-1]  # (m - 1,)
        for d in range(1, 7):
            k = _K[d:]
            rows = base + d
            put(np.repeat(rows, k.size), (col_i[:, None] + k).ravel(),
                (_BINOM[d, k][None, :] * rho[:, None] ** (d / 2)).ravel())
            put(rows, col_next + d, -(rho ** (-d / 2)))
        # Start position of piece i + 1.
        put(base + 7, col_next, 1.0)
        rhs[base + 7] = waypoints[1:-1]

    last = N_COEFFS * (m - 1)
    for d in range(4):
        k = _K[d:]
        put(np.full(k.size, n - 4 + d), last + k, _BINOM[d, k])
    rhs[n - 4] = waypoints[-1]
    return ab, rhs
