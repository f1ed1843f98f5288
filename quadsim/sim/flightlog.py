"""FlightLog: one flight as arrays over the control steps, and how it ended."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np

from quadsim.control.layout import QPOS, QVEL


class Status(str, Enum):
    """How a flight ends. A failed flight is a result, not an exception."""

    REACHED_GOAL = "reached_goal"
    COLLISION = "collision"
    OUT_OF_BOUNDS = "out_of_bounds"
    DIVERGED = "diverged"
    TIMEOUT = "timeout"
    INTERRUPTED = "interrupted"  # Ctrl-C: the log up to that moment
    ERROR = "error"  # the controller (or quadsim) raised: the message says what, the log is kept

    def __str__(self) -> str:
        return self.value


def end_message(status: Status, t: float, position=None, *, collided: str | None = None,
                speed: float = 0.0, body_rate: float = 0.0, settle_time: float = 0.0, cause: str = "",
                goal=None, tolerance: float = 0.0) -> str:
    """The one sentence that says how a flight ended at time t (s); position: (3,) m; cause:
    what MuJoCo reported of a blow-up; goal (3,) m and its tolerance (m): a timeout says how
    far from it the flight ended."""
    where = "" if position is None else f", position [{_metres(position[0])}, {_metres(position[1])}, " \
                                        f"{_metres(position[2])}] m"
    if status is Status.COLLISION:
        return f"collided with {collided} at t={t:.3f} s{where}"
    if status is Status.REACHED_GOAL:
        return f"reached the goal at t={t:.3f} s"
    if status is Status.TIMEOUT:
        return f"timed out at t={t:.3f} s, {settle_time:g} s after the reference ended" + \
            from_goal(position, goal, tolerance)
    if status is Status.DIVERGED and cause:
        return f"diverged at t={t:.3f} s{where}; {cause}"
    if status is Status.DIVERGED and position is None:
        return f"diverged at t={t:.3f} s: speed {speed:.3g} m/s, body rate {body_rate:.3g} rad/s"
    return f"{status} at t={t:.3f} s{where}"


def from_goal(position, goal, tolerance: float) -> str:
    """', 1.234 m from the goal (tolerance 0.1 m)': how far `position` (3,) m ended from `goal`
    (3,) m, against the tolerance that would have counted as reaching it ('' without both)."""
    if position is None or goal is None:
        return ""
    d = math.dist(position[0:3], goal[0:3])
    return f", {_metres(d)} m from the goal (tolerance {tolerance:g} m)"


def _metres(v: float) -> str:
    """A coordinate to the millimetre, or in 3 significant digits when blown up (1e301 m)."""
    return f"{v:.3f}" if abs(v) < 1e6 else f"{v:.3g}"


RAN_TO_END = "ran to the end of the reference"

# The command part of a log row: collective thrust u1 (N), body moments (N m), then the
# thrust sent to each rotor (N).
COMMAND = ("thrust", "mx", "my", "mz")


class LogRow:
    """Column positions of one log row for a vehicle with `nu` rotors: qpos, qvel, the
    rotors' delivered thrusts (MuJoCo's act), the command (COMMAND), the rotor commands."""

    def __init__(self, nu: int):
        self.nu = nu
        self.qpos = slice(0, QPOS)
        self.qvel = slice(QPOS, QPOS + QVEL)
        self.act = slice(QPOS + QVEL, QPOS + QVEL + nu)
        start = self.act.stop
        self.command = slice(start, start + len(COMMAND))
        self.rotor_commands = slice(self.command.stop, self.command.stop + nu)
        self.columns = self.rotor_commands.stop
        self.state = slice(0, self.act.stop)  # qpos, qvel, act: what is copied from MuJoCo


@dataclass(frozen=True, eq=False)
class FlightLog:
    """Arrays over the N control steps, world frame and SI units unless noted.

    time: (N,) s. position, velocity: (N, 3) m, m/s. attitude: (N, 4) quaternion [w, x, y, z]
    (body to world). body_rates: (N, 3) rad/s, body frame.
    desired_position, desired_velocity, desired_acceleration: (N, 3). desired_yaw: (N,) rad.
    thrust: (N,) commanded collective thrust u1, N. moments: (N, 3) commanded body moments, N m.
    rotor_commands: (N, 4) thrusts sent to the motors, N (after the mixer's limits).
    rotor_thrusts: (N, 4) thrusts the lagging motors deliver, N. rotor_speeds: (N, 4) rad/s.
    Row k holds the state at time[k] and the command computed from it."""

    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    attitude: np.ndarray
    body_rates: np.ndarray
    desired_position: np.ndarray
    desired_velocity: np.ndarray
    desired_acceleration: np.ndarray
    desired_yaw: np.ndarray
    thrust: np.ndarray
    moments: np.ndarray
    rotor_commands: np.ndarray
    rotor_thrusts: np.ndarray
    rotor_speeds: np.ndarray

    def __len__(self) -> int:
        return len(self.time)

    @property
    def nbytes(self) -> int:
        return sum(getattr(self, f).nbytes for f in self.__dataclass_fields__)

    def rows(self, index) -> "FlightLog":
        """The log at some of its rows: `index` selects along the step axis (a slice or indices)."""
        return FlightLog(**{f: getattr(self, f)[index] for f in self.__dataclass_fields__})


@dataclass(frozen=True, eq=False)
class SensedLog:
    """What a profiled flight's sensors and estimator gave (quadsim.profiles), row for row with
    its FlightLog: estimated_position, estimated_velocity (N, 3) m, m/s, world: the estimate the
    controller saw; wind (N, 3) m/s, world: the air at the vehicle; mocap_position (N, 3) m: the
    frame the lab last received (NaN before the first); battery_voltage (N,) V: the battery's
    voltage (what the firmware logs as pm.vbat), the profile's battery model."""

    estimated_position: np.ndarray
    estimated_velocity: np.ndarray
    wind: np.ndarray
    mocap_position: np.ndarray
    battery_voltage: np.ndarray

    def rows(self, index) -> "SensedLog":
        return SensedLog(**{f: getattr(self, f)[index] for f in self.__dataclass_fields__})


@dataclass(frozen=True, eq=False)
class Flight:
    """The end of a simulated flight. collided_with: the geom the vehicle touched ("block_3",
    "floor"), else None. end_time: s; end_position: (3,) m."""

    status: Status
    message: str
    end_time: float
    end_position: np.ndarray
    collided_with: str | None
    log: FlightLog
    sensed: SensedLog | None = None  # with a profile: the sensors' and estimator's rows

    @property
    def ok(self) -> bool:
        return self.status is Status.REACHED_GOAL
