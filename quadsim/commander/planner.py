"""The Crazyflie firmware's high-level planner, from its equations (planner.c, pptraj.c).

States: IDLE (motors off), FLYING, LANDING (IDLE again once the landing piece is over).
    takeoff   only from IDLE: one 7th-order piece from the last setpoint (the measured state
              when idle) to the same x, y at the given height and yaw, at rest at both ends
    land      from any state but LANDING: the same kind of piece down to the given height
    go_to     one 7th-order piece from the current setpoint (position, velocity, acceleration,
              yaw rate) to the target at rest, absolute or relative; or a straight line (linear)
    start_trajectory  an uploaded piecewise polynomial from now, time stretched by time_scale
              (> 1 slower), optionally reversed, optionally turned about its first point by
              the last setpoint's yaw less its own first yaw (relative yaw), optionally shifted
              to start at the last setpoint (relative position)
    stop      IDLE at once

Every piece starts and ends with zero jerk (the firmware's "7th order, no jerk"): position,
velocity, acceleration and jerk at both ends fix the 8 coefficients. Yaw turns the short way.
Past its end a trajectory holds its last point at rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from quadsim.control.layout import (REF_ACCELERATION, REF_COLUMNS, REF_JERK, REF_POSITION, REF_VELOCITY, REF_YAW,
                                    REF_YAW_RATE)
from quadsim.planning.polynomial import N_COEFFS, PiecewisePolynomial

IDLE, FLYING, LANDING = "idle", "flying", "landing"
_FALLING = np.array([[math.factorial(k) / math.factorial(k - d) if k >= d else 0.0 for k in range(N_COEFFS)]
                     for d in range(4)])  # [derivative d, power k]: d-th derivative of t^k is this t^(k-d)


@dataclass(frozen=True)
class Setpoint:
    """position, velocity, acceleration, jerk (3,) world m, m/s, m/s^2, m/s^3; yaw rad, yaw_rate rad/s."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    yaw: float
    yaw_rate: float


def at_rest(position, yaw: float) -> Setpoint:
    z = np.zeros(3)
    return Setpoint(np.asarray(position, dtype=float).copy(), z, z, z, float(yaw), 0.0)


def normalize_angle(a: float) -> float:
    """a wrapped to [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def shortest_yaw(current: float, target: float) -> float:
    """The yaw equal to `target` (mod 2 pi) nearest to `current` (normalised)."""
    c = normalize_angle(current)
    return c + normalize_angle(target - c)


def no_jerk_piece(duration: float, start: Setpoint, end_position, end_yaw: float) -> PiecewisePolynomial:
    """One 7th-order piece from `start` (position, velocity, acceleration, yaw, yaw rate) to
    end_position at rest, jerk zero at both ends; a zero duration jumps to the end."""
    if duration <= 0:
        return constant(end_position, end_yaw)
    rows = np.zeros((8, N_COEFFS))
    powers = np.arange(N_COEFFS)
    for d in range(4):
        rows[d, d] = _FALLING[d, d]  # at t = 0 only t^d survives the d-th derivative
        rows[4 + d] = _FALLING[d] * duration ** np.maximum(powers - d, 0) * (powers >= d)
    rhs = np.zeros((8, 4))
    rhs[0, :3], rhs[1, :3], rhs[2, :3] = start.position, start.velocity, start.acceleration
    rhs[0, 3], rhs[1, 3] = start.yaw, start.yaw_rate
    rhs[4, :3], rhs[4, 3] = end_position, end_yaw
    return PiecewisePolynomial(np.array([float(duration)]), np.linalg.solve(rows, rhs)[None])


def linear_piece(duration: float, start: Setpoint, end_position, end_yaw: float) -> PiecewisePolynomial:
    """A straight line at constant speed from start's position and yaw to the end."""
    if duration <= 0:
        return constant(end_position, end_yaw)
    c = np.zeros((1, N_COEFFS, 4))
    c[0, 0, :3], c[0, 0, 3] = start.position, start.yaw
    c[0, 1, :3], c[0, 1, 3] = (np.asarray(end_position) - start.position) / duration, (end_yaw - start.yaw) / duration
    return PiecewisePolynomial(np.array([float(duration)]), c)


def constant(position, yaw: float) -> PiecewisePolynomial:
    c = np.zeros((1, N_COEFFS, 4))
    c[0, 0, :3], c[0, 0, 3] = position, yaw
    return PiecewisePolynomial(np.array([1e-9]), c)


@dataclass(frozen=True)
class _Run:
    """A trajectory being flown: started at t_begin (s), stretched by timescale, turned by
    `turn` rad about the vertical through `pivot` (3,) m (its first point), shifted (3,) m."""

    trajectory: PiecewisePolynomial
    t_begin: float
    timescale: float = 1.0
    shift: np.ndarray = field(default_factory=lambda: np.zeros(3))
    reversed: bool = False
    turn: float = 0.0
    pivot: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def end_time(self) -> float:
        return self.t_begin + self.trajectory.duration * self.timescale

    def sample(self, times: np.ndarray) -> np.ndarray:
        """(N, REF_COLUMNS) reference rows (quadsim.control.layout) at the (N,) times `times` (s)."""
        traj, s = self.trajectory, self.timescale
        tau = (np.asarray(times, dtype=float) - self.t_begin) / s
        over = tau >= traj.duration
        u, sign = (traj.duration - tau, -1.0) if self.reversed else (np.maximum(tau, 0.0), 1.0)
        rows = np.zeros((len(tau), REF_COLUMNS))
        for k, cols in enumerate((REF_POSITION, REF_VELOCITY, REF_ACCELERATION, REF_JERK)):
            d = traj.evaluate(u, k) * (sign / s) ** k
            rows[:, cols] = d[:, :3]
            if k == 0:
                rows[:, REF_YAW] = d[:, 3]
            elif k == 1:
                rows[:, REF_YAW_RATE] = d[:, 3]
        if over.any():  # past the end: hold the last point (the first, reversed) at rest
            d = traj.evaluate(np.array([0.0 if self.reversed else traj.duration]))[0]
            rows[over] = 0.0
            rows[over, REF_POSITION], rows[over, REF_YAW] = d[:3], d[3]
        if self.turn:
            c, s = math.cos(self.turn), math.sin(self.turn)
            rows[:, REF_POSITION] -= self.pivot
            for cols in (REF_POSITION, REF_VELOCITY, REF_ACCELERATION, REF_JERK):
                x, y = rows[:, cols.start].copy(), rows[:, cols.start + 1].copy()
                rows[:, cols.start], rows[:, cols.start + 1] = c * x - s * y, s * x + c * y
            rows[:, REF_POSITION] += self.pivot
            rows[:, REF_YAW] += self.turn
        rows[:, REF_POSITION] += self.shift
        return rows

    def at(self, t: float) -> Setpoint:
        r = self.sample(np.array([t]))[0]
        return Setpoint(r[REF_POSITION], r[REF_VELOCITY], r[REF_ACCELERATION], r[REF_JERK], float(r[REF_YAW]),
                        float(r[REF_YAW_RATE]))


class Planner:
    """The planner's state and the piece or trajectory it flies. `setpoint(t)` is None when
    IDLE (motors off). Methods return 0, or 1 when the firmware would refuse the command."""

    def __init__(self):
        self.state = IDLE
        self.run: _Run | None = None

    def _settle(self, t: float) -> None:
        """A landing whose piece is over by time t leaves the planner IDLE."""
        if self.state == LANDING and t >= self.run.end_time():
            self.state = IDLE

    def setpoint(self, t: float) -> Setpoint | None:
        self._settle(t)
        return None if self.state == IDLE else self.run.at(t)

    def table(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(rows (N, REF_COLUMNS), flying (N,) bool) at the increasing times (s), as setpoint(t)
        would give them one by one with no command in between; rows where not flying are 0."""
        self._settle(float(times[0]))
        if self.state == IDLE:
            return np.zeros((len(times), REF_COLUMNS)), np.zeros(len(times), dtype=bool)
        flying = times < self.run.end_time() if self.state == LANDING else np.ones(len(times), dtype=bool)
        rows = self.run.sample(times)
        rows[~flying] = 0.0
        self._settle(float(times[-1]))
        return rows, flying

    def takeoff(self, current: Setpoint, height: float, yaw: float, duration: float, t: float) -> int:
        if self.state != IDLE:
            return 1
        self._vertical(current, height, yaw, duration, t, FLYING)
        return 0

    def land(self, current: Setpoint, height: float, yaw: float, duration: float, t: float) -> int:
        if self.state == LANDING:
            return 1
        self._vertical(current, height, yaw, duration, t, LANDING)
        return 0

    def _vertical(self, current, height, yaw, duration, t, state) -> None:
        target = current.position.copy()
        target[2] = height
        self.run = _Run(no_jerk_piece(duration, at_rest(current.position, normalize_angle(current.yaw)), target,
                                      shortest_yaw(current.yaw, yaw)), t)
        self.state = state

    def go_to(self, current: Setpoint, position, yaw: float, duration: float, t: float, relative: bool = False,
              linear: bool = False) -> int:
        position = np.asarray(position, dtype=float)
        if relative:
            position, yaw = position + current.position, yaw + current.yaw
        start = Setpoint(current.position, current.velocity, current.acceleration, current.jerk,
                         normalize_angle(current.yaw), current.yaw_rate)
        piece = (linear_piece if linear else no_jerk_piece)(duration, start, position, shortest_yaw(current.yaw, yaw))
        self.run, self.state = _Run(piece, t), FLYING
        return 0

    def start_trajectory(self, trajectory: PiecewisePolynomial, current: Setpoint, t: float, time_scale: float = 1.0,
                         relative: bool = False, reversed: bool = False, relative_yaw: bool = False) -> int:
        first = _Run(trajectory, t, time_scale, np.zeros(3), reversed).at(t)
        turn = normalize_angle(current.yaw - first.yaw) if relative_yaw else 0.0
        shift = current.position - first.position if relative else np.zeros(3)
        self.run = _Run(trajectory, t, float(time_scale), shift, bool(reversed), turn, first.position.copy())
        self.state = FLYING
        return 0

    def stop(self) -> int:
        self.state = IDLE
        return 0
