"""Segment durations from segment lengths and a speed, and a stretch for thrust limits.

- naive: T_i = L_i / v, constant speed on every segment.
- Eqn. 7 of the report: T_i' = T_i sqrt(alpha / T_i) = sqrt(alpha T_i), which gives short
  segments (tight corners) more time and long ones less; alpha (s) is the naive duration
  that is left unchanged. The report found alpha = 1.2 s worked.
"""

from __future__ import annotations

import numpy as np

from quadsim.planning.polynomial import PiecewisePolynomial

REPORT_ALPHA = 1.2  # s, the report's tuned value
METHODS = ("naive", "eqn7")


def segment_lengths(waypoints: np.ndarray) -> np.ndarray:
    """(m,) metres between successive (m + 1, 3) waypoints."""
    return np.linalg.norm(np.diff(waypoints, axis=0), axis=1)


def segment_durations(waypoints: np.ndarray, speed: float, method: str = "eqn7",
                      alpha: float = REPORT_ALPHA) -> np.ndarray:
    """(m,) seconds for the segments of (m + 1, 3) metre waypoints at `speed` (m/s).

    method: "naive" (L / v) or "eqn7" (sqrt(alpha L / v), alpha in s).
    """
    if method not in METHODS:
        raise ValueError(f"timing method must be one of {METHODS}, got {method!r}")
    lengths = segment_lengths(waypoints)
    naive = lengths / speed
    if method == "naive":
        return naive
    return np.sqrt(alpha * naive)


def descent_stretch(trajectory: PiecewisePolynomial, max_descent: float,
                    samples_per_piece: int = 64) -> float:
    """The factor (>= 1) to multiply every duration by so that the downward acceleration
    stays within `max_descent` (m/s^2, positive), from samples of the trajectory.

    A quadrotor cannot push itself down: a vertical acceleration below -g needs negative
    thrust, and one near -g leaves no thrust to steer with. Stretching time by k divides
    accelerations by k^2 and keeps the path (so its collision check still holds), and with
    every duration scaled alike the minimum-snap solution is the same curve, re-timed.
    """
    T, start = trajectory.durations, trajectory.breaks[:-1]
    u = (np.arange(samples_per_piece) + 0.5) / samples_per_piece
    az = trajectory.evaluate((start[:, None] + T[:, None] * u).ravel(), 2)[:, 2]
    worst = -float(az.min())
    return 1.0 if worst <= max_descent else float(np.sqrt(worst / max_descent))
