"""Piecewise polynomial trajectories in x, y, z and yaw: evaluation, vectorised over time.

The layout is the Crazyflie's (uav_trajectories, crazyswarm, the firmware's poly4d): each
piece has a duration and, per axis, 8 coefficients in ascending powers of the time since the
piece started. Minimum-snap plans and trajectories read back from CSV share this class.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from math import factorial

import numpy as np

from quadsim.planning.trajectory import FlatOutputs

DEGREE = 7
N_COEFFS = DEGREE + 1
# _FALLING[d, k] = k! / (k - d)!: the factor the d-th derivative puts on the t^(k-d) term.
_FALLING = np.array([[factorial(k) // factorial(k - d) if k >= d else 0 for k in range(N_COEFFS)]
                     for d in range(N_COEFFS)], dtype=float)


@dataclass(frozen=True, eq=False)
class PiecewisePolynomial:
    """durations: (m,) seconds, each > 0.
    coefficients: (m, 8, 4): piece i, power k (ascending, of the seconds since piece i began),
        column x, y, z (m) or yaw (rad).

    Implements the `quadsim.planning.trajectory.Trajectory` protocol.
    """

    durations: np.ndarray
    coefficients: np.ndarray

    @property
    def duration(self) -> float:
        """Total time, s."""
        return float(self.breaks[-1])

    @property
    def pieces(self) -> int:
        return len(self.durations)

    @cached_property
    def breaks(self) -> np.ndarray:
        """(m + 1,) start time of each piece and the end time, s."""
        return np.concatenate([[0.0], np.cumsum(self.durations)])

    @cached_property
    def _derivative_coefficients(self) -> np.ndarray:
        """(m, 8, 8, 4): [piece, power j, derivative d, column] is the coefficient of t^j in
        the d-th derivative, so one matrix product per piece gives every derivative at once."""
        out = np.zeros((self.pieces, N_COEFFS, N_COEFFS, 4))
        for d in range(N_COEFFS):
            out[:, : N_COEFFS - d, d] = self.coefficients[:, d:] * _FALLING[d, d:, None]
        return out

    def evaluate(self, t: np.ndarray, order: int = 0) -> np.ndarray:
        """(N, 4) the `order`-th time derivative of [x, y, z, yaw] at the (N,) times `t` (s),
        clamped to [0, duration]. At a break the later piece is used (the last piece at the end)."""
        return self._derivatives(t, order, order + 1)[:, 0]

    def sample(self, t: np.ndarray) -> FlatOutputs:
        """Flat outputs at the (N,) times `t` (s from the start), clamped to [0, duration]."""
        d = self._derivatives(t, 0, 5)
        return FlatOutputs(position=d[:, 0, :3], velocity=d[:, 1, :3], acceleration=d[:, 2, :3],
                           jerk=d[:, 3, :3], snap=d[:, 4, :3], yaw=d[:, 0, 3], yaw_rate=d[:, 1, 3])

    def _derivatives(self, t: np.ndarray, first: int, stop: int) -> np.ndarray:
        """(N, stop - first, 4): derivatives first..stop-1 at the (N,) times `t`.

        Samples are grouped by piece (a stable sort, linear on the usual sorted times) and each
        group is one (n, 8) x (8, k) product: gathering a coefficient block per sample instead
        costs several times more.
        """
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.duration)
        piece = np.clip(np.searchsorted(self.breaks, t, side="right") - 1, 0, self.pieces - 1)
        ordered = bool(np.all(piece[1:] >= piece[:-1]))  # times in order (a reference table's): no sort
        order = None if ordered else np.argsort(piece, kind="stable")
        if order is not None:
            piece, t = piece[order], t[order]
        powers = (t - self.breaks[piece])[:, None] ** np.arange(N_COEFFS)  # (N, 8)
        coefs = self._derivative_coefficients[:, :, first:stop].reshape(self.pieces, N_COEFFS, -1)
        bounds = np.searchsorted(piece, np.arange(self.pieces + 1)).tolist()
        out = np.empty((len(t), coefs.shape[2]))
        for i in range(self.pieces):
            a, b = bounds[i], bounds[i + 1]
            if a < b:
                out[a:b] = powers[a:b] @ coefs[i]
        if order is not None:
            out[order] = out.copy()
        return out.reshape(len(t), stop - first, 4)
