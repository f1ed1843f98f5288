"""What the simulator tracks: any object with a `duration` and a vectorised `sample(t)`.

The simulator samples the whole reference once, before the loop, at every control step
(a precomputed table), so a trajectory never runs in the per-step hot path.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True, eq=False)
class FlatOutputs:
    """A reference sampled at N times. position..snap: (N, 3) world-frame m, m/s, m/s^2,
    m/s^3, m/s^4; yaw: (N,) rad; yaw_rate: (N,) rad/s."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    snap: np.ndarray
    yaw: np.ndarray
    yaw_rate: np.ndarray


class Trajectory(Protocol):
    """duration: seconds; after it the reference holds its final point, at rest."""

    duration: float

    def sample(self, t: np.ndarray) -> FlatOutputs:
        """Flat outputs at the (N,) times `t` (s from the start; t > duration: the end, at rest)."""
        ...


def flat_outputs(position, velocity=None, acceleration=None, jerk=None, snap=None,
                 yaw=None, yaw_rate=None) -> FlatOutputs:
    """FlatOutputs with any missing derivative (and yaw) filled with zeros."""
    position = np.atleast_2d(np.asarray(position, dtype=float))
    zeros3 = np.zeros_like(position)
    zeros = np.zeros(len(position))
    return FlatOutputs(
        position,
        zeros3 if velocity is None else velocity,
        zeros3 if acceleration is None else acceleration,
        zeros3 if jerk is None else jerk,
        zeros3 if snap is None else snap,
        zeros if yaw is None else yaw,
        zeros if yaw_rate is None else yaw_rate,
    )


@dataclass(frozen=True)
class Hover:
    """Hold `point` (m) for `duration` seconds."""

    point: tuple[float, float, float]
    duration: float = 10.0

    def sample(self, t: np.ndarray) -> FlatOutputs:
        t = np.atleast_1d(t)
        return flat_outputs(np.tile(np.asarray(self.point, dtype=float), (len(t), 1)))


@dataclass(frozen=True)
class Circle:
    """A horizontal circle of `radius` (m) about `center` at tangential `speed` (m/s), started
    at the point `center + [radius, 0, 0]`, for `laps` turns."""

    center: tuple[float, float, float]
    radius: float = 1.0
    speed: float = 1.5
    laps: float = 2.0

    @property
    def duration(self) -> float:
        return 2 * np.pi * self.radius * self.laps / self.speed

    def sample(self, t: np.ndarray) -> FlatOutputs:
        t = np.atleast_1d(t)
        moving = (t <= self.duration).astype(float)  # after the last lap: hold, at rest
        t = np.minimum(t, self.duration)
        w, r = self.speed / self.radius, self.radius
        c, s = np.cos(w * t), np.sin(w * t)
        zero = np.zeros_like(t)

        def stack(x, y, z=zero):
            return np.stack([x, y, z], axis=1)

        def moving_stack(x, y):
            return stack(x, y) * moving[:, None]

        position = stack(r * c, r * s) + np.asarray(self.center, dtype=float)
        return flat_outputs(
            position,
            moving_stack(-r * w * s, r * w * c),
            moving_stack(-r * w**2 * c, -r * w**2 * s),
            moving_stack(r * w**3 * s, -r * w**3 * c),
            moving_stack(r * w**4 * c, r * w**4 * s),
        )


@dataclass(frozen=True)
class Setpoints:
    """Piecewise-constant setpoints: hold `points[i]` (m) for `dwell` seconds each (step tests)."""

    points: tuple[tuple[float, float, float], ...]
    dwell: float = 5.0

    @property
    def duration(self) -> float:
        return self.dwell * len(self.points)

    def sample(self, t: np.ndarray) -> FlatOutputs:
        t = np.atleast_1d(t)
        i = np.clip((t // self.dwell).astype(int), 0, len(self.points) - 1)
        return flat_outputs(np.asarray(self.points, dtype=float)[i])
