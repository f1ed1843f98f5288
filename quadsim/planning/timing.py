"""Segment durations from segment lengths and a speed.

- naive: T_i = L_i / v, constant speed on every segment.
- Eqn. 7 of the report: T_i' = T_i sqrt(alpha / T_i) = sqrt(alpha T_i), which gives short
  segments (tight corners) more time and long ones less; alpha (s) is the naive duration
  that is left unchanged. The report found alpha = 1.2 s worked.
"""

from __future__ import annotations

import numpy as np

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
