"""Robust margins from measured tracking (the report's own suggestion, section IV): grow the
clearance by the tracking error a previous flight showed, and slow the segments that pass where
it tracked worse.

A `TrackingProfile` holds where a previous flight (or a sweep's flights) went and how far it was
from its reference there. The planner adds `mean_error` to the margin (the A* grid's inflation
and the certified clearance alike), and gives each segment that passes within `radius` of a
point that tracked worse than `target` more time: tracking error grows with the demanded
acceleration, which falls as 1 / T^2, so the duration is multiplied by sqrt(error / target).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadsim.errors import QuadsimError

DEFAULT_TARGET = 0.02  # m, tracking error below which a segment keeps its speed
DEFAULT_RADIUS = 0.3  # m, how near a segment must pass to a measured point to inherit its error
MAX_SLOW_DOWN = 4.0  # the most a segment's duration is multiplied by


@dataclass(frozen=True, eq=False)
class TrackingProfile:
    """mean_error: m, added to the margin. points: (K, 3) m where tracking was measured.
    errors: (K,) m, the position error at each. target, radius: m (see the module doc)."""

    mean_error: float
    points: np.ndarray
    errors: np.ndarray
    target: float = DEFAULT_TARGET
    radius: float = DEFAULT_RADIUS

    def __post_init__(self):
        if not (np.isfinite(self.mean_error) and self.mean_error >= 0):
            raise QuadsimError(f"tracking error must be a finite number of metres >= 0, got {self.mean_error!r}")
        if self.points.shape != (len(self.errors), 3):
            raise QuadsimError(f"tracking profile: points must be ({len(self.errors)}, 3), got {self.points.shape}")
        if not (self.target > 0 and self.radius > 0):
            raise QuadsimError("tracking profile: target and radius must be positive metres")

    def segment_stretch(self, waypoints: np.ndarray) -> np.ndarray:
        """(m,) factors >= 1 for the durations of the segments of (m + 1, 3) waypoints."""
        if len(self.errors) == 0:
            return np.ones(len(waypoints) - 1)
        a, ab = waypoints[:-1, None], (waypoints[1:] - waypoints[:-1])[:, None]  # (m, 1, 3)
        t = np.clip(np.sum((self.points[None] - a) * ab, axis=2) / np.maximum(np.sum(ab * ab, axis=2), 1e-12),
                    0.0, 1.0)  # (m, K): the nearest point of each segment to each measured point
        d = np.linalg.norm(a + t[:, :, None] * ab - self.points[None], axis=2)
        near = np.where(d <= self.radius, self.errors[None], 0.0).max(axis=1)
        return np.clip(np.sqrt(near / self.target), 1.0, MAX_SLOW_DOWN)


def tracking_error_only(error: float) -> TrackingProfile:
    """A profile that grows the margin by `error` (m) and slows nothing: `--tracking-error`."""
    return TrackingProfile(float(error), np.zeros((0, 3)), np.zeros(0))


def profile_from_flights(flights, every: int = 10) -> TrackingProfile:
    """A profile from flown flights (`quadsim.Flight`s, e.g. `fly(...).flight` or a batch): the
    mean position error over them and the error at every `every`-th control step."""
    points, errors = [], []
    for flight in flights:
        log = flight.log
        e = np.linalg.norm(log.position - log.desired_position, axis=1)
        points.append(log.position[::every])
        errors.append(e[::every])
    errors_all = np.concatenate(errors) if errors else np.zeros(0)
    return TrackingProfile(float(errors_all.mean()) if len(errors_all) else 0.0,
                           np.concatenate(points) if points else np.zeros((0, 3)), errors_all)
