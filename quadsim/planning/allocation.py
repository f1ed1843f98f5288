"""Segment durations from what the vehicle can fly: slow-down to feasibility, and minimum time.

- `slow_to_feasible`: the requested timing, with the pieces that break a limit slowed first
  (per segment, while the curve they then take stays certified clear), then every piece alike
  (which keeps the curve, hence its clearance) until the whole trajectory is feasible.
- `minimum_time`: durations that make the trajectory as short as the limits allow, by a direct
  search over the durations in the spirit of Mellinger & Kumar (ICRA 2011, segment times by
  iterative descent on the minimum-snap cost) and Richter, Bry & Roy (ISRR 2013 / 2016,
  time-penalised polynomial trajectories): start from a clear trajectory's durations (the
  pipeline's: Eqn. 7, after repair), scale them uniformly to the feasibility boundary, then
  repeatedly shorten the pieces that use less of the vehicle than the binding one (acceleration
  goes as 1 / T^2, so a piece at utilisation u shrinks by u^(1/2)), re-solve, re-scale to the
  boundary, and keep the result when it is shorter and certified clear, after inserting A* path
  points where the faster curve cuts a corner (as the repair does); a rejected step halves the
  exponent. That stalls where pieces interact, so a coordinate descent follows: each piece in
  turn, least used first, shortened by a fifth, kept under the same test.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from quadsim.planning.feasibility import (Feasibility, FeasibilityLimits, assess, global_time_scale,
                                          time_scale_and_feasibility)
from quadsim.planning.minsnap import MinSnapTrajectory, minimum_snap
from quadsim.planning.timing import segment_lengths
from quadsim.world.vehicle import Vehicle

SLOW_DOWN_ROUNDS = 4  # per-segment rounds before the uniform slow-down
MIN_TIME_ITERATIONS = 12
_MAX_REJECTED = 2  # successive rejected all-pieces steps before the coordinate descent takes over
COORDINATE_SWEEPS = 1
_COORDINATE_SHRINK = 0.8  # a coordinate step: one piece's duration times this
_SHRINK_FLOOR = 0.25  # a piece's utilisation below this shrinks it as if it were this
_SCALE_TOLERANCE = 5e-3  # relative, of the uniform scale to the boundary
_MIN_GAIN = 0.01  # the search stops when no piece would shrink by more than this


@dataclass(frozen=True, eq=False)
class Allocation:
    """trajectory: the retimed trajectory. slowed: the durations were lengthened beyond the
    request (per segment or uniformly). uniform_scale: the last uniform factor applied (>= 1)."""

    trajectory: MinSnapTrajectory
    slowed: bool
    uniform_scale: float


def slow_to_feasible(trajectory: MinSnapTrajectory, vehicle: Vehicle, limits: FeasibilityLimits,
                     is_clear: Callable[[MinSnapTrajectory], bool]) -> Allocation:
    """The trajectory slowed until it is feasible: per segment where the re-solved curve stays
    clear (`is_clear`), then uniformly; or only uniformly, when that is shorter."""
    uniform = global_time_scale(trajectory, vehicle, limits, _SCALE_TOLERANCE)
    original = trajectory
    slowed = False
    for _ in range(SLOW_DOWN_ROUNDS):
        f = assess(trajectory, vehicle, limits)
        if f.feasible:
            break
        stretch = np.sqrt(np.maximum(f.piece_utilisation, 1.0))
        candidate = minimum_snap(trajectory.waypoints, trajectory.durations * stretch)
        if not is_clear(candidate):
            break
        trajectory, slowed = candidate, True
    k = global_time_scale(trajectory, vehicle, limits, _SCALE_TOLERANCE) if slowed else uniform
    if k * trajectory.duration >= uniform * original.duration:
        trajectory, k = original, uniform
    return Allocation(retimed(trajectory, k), trajectory is not original or k > 1.0, k)


def minimum_time(initial: MinSnapTrajectory, vehicle: Vehicle, limits: FeasibilityLimits,
                 make_clear: Callable[[MinSnapTrajectory, object], tuple[MinSnapTrajectory, object] | None],
                 tag: object = None, iterations: int = MIN_TIME_ITERATIONS) -> MinSnapTrajectory:
    """The shortest feasible trajectory the search finds from `initial` (which must be clear:
    its retimed curve is the start). make_clear(candidate, tag) returns the candidate, or a
    version of it with waypoints inserted (and its new tag), when that is clear, else None;
    `tag` is the caller's record of `initial`'s waypoints (the pipeline's path indices)."""
    best, feasibility = _to_boundary(initial, vehicle, limits)  # initial's curve, so as clear

    def attempt(durations: np.ndarray):
        """(trajectory, feasibility, tag) at the boundary if shorter than `best` and clear, else None."""
        candidate, f = _to_boundary(minimum_snap(best.waypoints, durations), vehicle, limits)
        cleared = make_clear(candidate, tag) if candidate.duration < best.duration * (1 - _MIN_GAIN / 10) else None
        if cleared is not None and cleared[0] is not candidate:  # waypoints were inserted:
            candidate, f = _to_boundary(cleared[0], vehicle, limits)  # retimed, the same clear curve
        return (candidate, f, cleared[1]) if cleared is not None and candidate.duration < best.duration else None

    exponent, rejected = 0.5, 0
    for _ in range(iterations):  # all pieces at once, towards equal utilisation
        shrink = np.clip(feasibility.piece_utilisation, _SHRINK_FLOOR, 1.0) ** exponent
        if np.all(shrink > 1 - _MIN_GAIN) or rejected == _MAX_REJECTED:
            break
        found = attempt(best.durations * shrink)
        if found is None:
            exponent, rejected = exponent / 2, rejected + 1
        else:
            (best, feasibility, tag), rejected = found, 0
    for _ in range(COORDINATE_SWEEPS):  # then one piece at a time, the least used first
        improved = False
        for i in np.argsort(feasibility.piece_utilisation):
            if i >= best.pieces:
                continue  # an insertion renumbered the pieces; the next sweep sees them
            durations = best.durations.copy()
            durations[i] *= _COORDINATE_SHRINK
            found = attempt(durations)
            if found is not None:
                (best, feasibility, tag), improved = found, True
        if not improved:
            break
    return best


def split_durations(waypoints: np.ndarray, durations: np.ndarray, refined: np.ndarray) -> np.ndarray:
    """Durations for `refined` waypoints ((n, 3) m, holding every one of `waypoints` in order):
    each old piece's duration shared among its new pieces as the square roots of their lengths
    (Eqn. 7's proportions)."""
    old = 0
    is_old = np.zeros(len(refined), dtype=bool)
    for i, p in enumerate(refined):
        if old < len(waypoints) and np.array_equal(p, waypoints[old]):
            is_old[i], old = True, old + 1
    piece = np.cumsum(is_old)[:-1] - 1  # old piece of each new piece
    weight = np.sqrt(segment_lengths(refined))
    total = np.zeros(len(durations))
    np.add.at(total, piece, weight)
    return durations[piece] * weight / total[piece]


def _to_boundary(trajectory: MinSnapTrajectory, vehicle: Vehicle,
                 limits: FeasibilityLimits) -> tuple[MinSnapTrajectory, Feasibility]:
    """Uniformly retimed (faster or slower) to where the binding limit is just met."""
    k, f = time_scale_and_feasibility(trajectory, vehicle, limits, _SCALE_TOLERANCE, lowest=1e-3)
    return retimed(trajectory, k), f


def retimed(trajectory: MinSnapTrajectory, k: float) -> MinSnapTrajectory:
    """Every duration times k: the same curve (min-snap is invariant under uniform retiming)."""
    return trajectory if k == 1.0 else minimum_snap(trajectory.waypoints, trajectory.durations * k)
