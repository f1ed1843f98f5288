"""Certified clearance: a lower bound, valid at every instant, on a trajectory's distance to the map.

The distance from a point to the map (the nearest block surface, or the nearest face of the
bounds) is computed exactly and is 1-Lipschitz in the point. Each piece's speed is bounded from
above by the Bernstein coefficients of its velocity polynomials (a polynomial on [0, 1] lies in
the convex hull of its Bernstein coefficients), so every point of a piece sampled dt apart lies
within v_max dt / 2 of a sample, and its distance is at least the sample's minus v_max dt / 2.
Samples are spaced so that this slack is at most `tolerance`. The bound holds for the whole
curve, not only at samples; `tests/test_clearance.py` checks it against brute force.
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb

import numpy as np

from quadsim.planning.polynomial import N_COEFFS, PiecewisePolynomial
from quadsim.planning.safety import Collision
from quadsim.world import World

DEFAULT_TOLERANCE = 0.01  # m, the most the bound may lie below the sampled distance
_V_DEGREE = N_COEFFS - 2  # velocity is degree 6
# _TO_BERNSTEIN[i, k] = C(i, k) / C(n, k) for k <= i: power coefficients on [0, 1] -> Bernstein.
_TO_BERNSTEIN = np.array([[comb(i, k) / comb(_V_DEGREE, k) if k <= i else 0.0
                           for k in range(_V_DEGREE + 1)] for i in range(_V_DEGREE + 1)])


@dataclass(frozen=True, eq=False)
class ClearanceCertificate:
    """lower_bound: m, no point of the trajectory is nearer the map than this. required: m, the
    clearance asked for. clear: lower_bound >= required. pieces: (k,) indices of the pieces whose
    own bound is below `required`. first: where the earliest such piece comes nearest (or None).
    samples: distance evaluations made."""

    lower_bound: float
    required: float
    clear: bool
    pieces: np.ndarray
    first: Collision | None
    samples: int


def distance_to_map(world: World, points: np.ndarray) -> np.ndarray:
    """(N,) m from each of the (N, 3) points to the nearest block or shape (0 inside one) or face
    of the bounds (negative outside them)."""
    points = np.atleast_2d(points)
    walls = np.min(np.minimum(points - world.lower, world.upper - points), axis=1)
    return np.minimum(walls, world.distance_to_obstacles(points))


def speed_bounds(trajectory: PiecewisePolynomial) -> np.ndarray:
    """(m,) m/s, an upper bound on each piece's speed over its whole duration."""
    c = trajectory.coefficients[:, 1:, :3] * np.arange(1, N_COEFFS)[None, :, None]  # velocity, powers 0..6
    c = c * trajectory.durations[:, None, None] ** np.arange(_V_DEGREE + 1)[None, :, None]  # on [0, 1]
    bern = np.einsum("ik,mka->mia", _TO_BERNSTEIN, c)
    return np.sqrt(np.sum(np.max(np.abs(bern), axis=1) ** 2, axis=1))


def certify(trajectory: PiecewisePolynomial, world: World, required: float | None = None,
            tolerance: float = DEFAULT_TOLERANCE) -> ClearanceCertificate:
    """The certified clearance of `trajectory` from `world`'s obstacles and bounds, against
    `required` (m). Default: the map's margin, or, when the trajectory's own first or last point
    lies within margin + tolerance of the map (a start validated to be just outside the margin),
    that point's distance less the tolerance, which is the most a bound can certify there."""
    vmax = speed_bounds(trajectory)
    T, start = trajectory.durations, trajectory.breaks[:-1]
    if required is None:
        ends = trajectory.evaluate(np.array([0.0, trajectory.duration]))[:, :3]
        required = min(world.margin, float(distance_to_map(world, ends).min()) - tolerance)
    # n samples, n - 1 gaps of T / (n - 1): slack vmax T / (2 (n - 1)) <= tolerance.
    n = np.maximum(np.ceil(vmax * T / (2 * tolerance)).astype(np.int64), 1) + 1
    piece = np.repeat(np.arange(len(T)), n)
    k = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
    t = start[piece] + T[piece] * k / (n[piece] - 1)
    p = trajectory.evaluate(t)[:, :3]
    d = distance_to_map(world, p)
    slack = vmax * T / (2 * (n - 1))
    nearest = np.full(len(T), np.inf)
    np.minimum.at(nearest, piece, d)
    bound = nearest - slack
    bad = np.flatnonzero(bound < required)
    first = None
    if len(bad):
        i = int(np.argmin(np.where(piece == bad[0], d, np.inf)))
        first = Collision(time=float(t[i]), point=p[i], piece=int(bad[0]))
    lower = float(bound.min())
    return ClearanceCertificate(lower_bound=lower, required=required, clear=len(bad) == 0, pieces=bad,
                                first=first, samples=len(t))
