"""Dense collision check of a trajectory against the inflated grid, and repair by insertion.

Why it is sound: a voxel is free only if its centre is more than `margin` from every obstacle
(block or shape; distance is 1-Lipschitz for any solid), so any point inside a free voxel is
more than margin - h from every obstacle (h = half the voxel diagonal). Samples at most
`spacing` apart along the curve leave every point of it within spacing / 2 of a sample, so a
trajectory whose samples all lie in free voxels keeps at least `margin - h - spacing / 2` (the
report's `certified_clearance`) from every obstacle. The spacing is chosen to keep that
positive where the map allows it (margin > h), so a passing trajectory never touches one. The
exception is the start's and goal's own voxels, which the pipeline frees; there the bound is
margin - 2h, from the validated start or goal point.

Samples are placed per piece from its arc length, estimated as 1.25 times the largest of 33
sampled speeds times the duration (speed is a degree-6 polynomial, smooth at that scale).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from quadsim.errors import PlanningError
from quadsim.planning.occupancy import OccupancyGrid
from quadsim.planning.polynomial import PiecewisePolynomial
from quadsim.planning.waypoints import at

MAX_REPAIR_ROUNDS = 16
_SPEED_PROBES = 33
_SPEED_SAFETY = 1.25


@dataclass(frozen=True, eq=False)
class Collision:
    """The first sample found in an occupied voxel: time (s), point ((3,) m), piece index."""

    time: float
    point: np.ndarray
    piece: int


@dataclass(frozen=True, eq=False)
class SafetyReport:
    """clear: no sample in an occupied voxel. first: the earliest collision, or None.
    pieces: (k,) indices of the pieces with a colliding sample. spacing: the largest arc
    length between samples, m. samples: how many were checked. certified_clearance: metres
    from every block that a clear trajectory is guaranteed to keep (see the module doc)."""

    clear: bool
    first: Collision | None
    pieces: np.ndarray
    spacing: float
    samples: int
    certified_clearance: float


def sample_spacing(grid: OccupancyGrid) -> float:
    """Arc-length spacing, m: margin - h (so the certified clearance is (margin - h) / 2),
    kept between 1/100 and 1/4 of the smallest voxel edge to bound the sample count."""
    res = float(np.min(grid.resolution))
    return float(np.clip(grid.margin - _half_diagonal(grid), res / 100, res / 4))


def check(trajectory: PiecewisePolynomial, grid: OccupancyGrid,
          spacing: float | None = None) -> SafetyReport:
    """Sample `trajectory` at most `spacing` m apart (default `sample_spacing(grid)`) and report
    the samples that fall in occupied voxels or outside the grid."""
    spacing = sample_spacing(grid) if spacing is None else float(spacing)
    T, start = trajectory.durations, trajectory.breaks[:-1]
    probe = np.linspace(0.0, 1.0, _SPEED_PROBES)
    v = trajectory.evaluate((start[:, None] + T[:, None] * probe).ravel(), 1)[:, :3]
    vmax = np.linalg.norm(v, axis=1).reshape(len(T), _SPEED_PROBES).max(axis=1)
    n = np.maximum(np.ceil(_SPEED_SAFETY * vmax * T / spacing).astype(np.int64), 1) + 1
    piece = np.repeat(np.arange(len(T)), n)
    k = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)  # 0 .. n_i - 1 within each piece
    t = start[piece] + T[piece] * k / (n[piece] - 1)
    p = trajectory.evaluate(t)[:, :3]
    bad = grid.is_occupied(p)
    first = None
    if bad.any():
        i = int(np.argmax(bad))
        first = Collision(time=float(t[i]), point=p[i], piece=int(piece[i]))
    return SafetyReport(clear=first is None, first=first, pieces=np.unique(piece[bad]),
                        spacing=spacing, samples=len(t),
                        certified_clearance=grid.margin - _half_diagonal(grid) - spacing / 2)


def repair(path: np.ndarray, u: np.ndarray, trajectory: PiecewisePolynomial,
           report: SafetyReport, grid: OccupancyGrid,
           build: Callable[[np.ndarray], PiecewisePolynomial],
           max_rounds: int = MAX_REPAIR_ROUNDS, verify: Callable | None = None):
    """Insert waypoints until the trajectory is clear.

    path: (K, 3) m, the A* path; u: (m + 1,) float indices of the waypoints into it;
    build: waypoints ((n, 3) m) -> trajectory (timing and min-snap). verify: trajectory -> a
    report with `clear`, `pieces` and `first` (default: `check` against `grid`). Each round adds, to
    every colliding piece, the path point halfway (in path index) between its waypoints, or
    the midpoint of the path segment when they are adjacent path points.
    Returns (u, trajectory, report, rounds). Raises PlanningError after `max_rounds`.
    """
    rounds = 0
    while not report.clear:
        if rounds == max_rounds:
            c = report.first
            raise PlanningError(
                f"the trajectory still collides at t = {c.time:.3f} s, point "
                f"[{', '.join(f'{x:.3f}' for x in c.point)}] m, after {max_rounds} repair "
                f"rounds; try a lower speed or a smaller margin")
        lo, hi = u[report.pieces], u[report.pieces + 1]
        mid = 0.5 * (lo + hi)
        whole = np.clip(np.round(mid), np.floor(lo) + 1, np.ceil(hi) - 1)
        inserted = np.where((whole > lo) & (whole < hi), whole, mid)
        u = np.sort(np.concatenate([u, inserted]))
        trajectory = build(at(path, u))
        report = check(trajectory, grid) if verify is None else verify(trajectory)
        rounds += 1
    return u, trajectory, report, rounds


def _half_diagonal(grid: OccupancyGrid) -> float:
    return 0.5 * float(np.linalg.norm(grid.resolution))
