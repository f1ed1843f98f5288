"""A flight log as one dataclass, whatever wrote it (quadsim.fit.logs reads them into it)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import mujoco
import numpy as np

from quadsim.errors import QuadsimError
from quadsim.world.scene import VEHICLE_XML
from quadsim.world.vehicle import Vehicle, vehicle_from_model

TRUE_STATE = "the simulator's true state"


def model_vehicle() -> Vehicle:
    """The vehicle the controller knows (assets/crazyflie.xml): a fit's starting point."""
    return vehicle_from_model(mujoco.MjModel.from_xml_path(str(VEHICLE_XML)))


class LogError(QuadsimError, ValueError):
    """A flight log is unreadable or lacks what was asked of it; the message names the file and
    what is missing (exit 2)."""


@dataclass(frozen=True, eq=False)
class FlightData:
    """One flight as a log holds it, on a uniform time base; SI units, world frame z up, body FLU.

    time: (N,) s on the log's clock (a recording's from the flight's start, a cfclient log's the
    Crazyflie's since power-on), spacing `period`. position: (N, 3) m, from `position_source`. attitude: (N, 4)
    quaternion [w, x, y, z], body to world. The rest is None when the log lacks it:
    velocity (N, 3) m/s; rotor_commands (N, 4) N, the thrust each motor was commanded (rotor
    order M1..M4 of assets/crazyflie.xml); battery (N,) V; mocap_position (N, 3) m, the last mocap
    frame received (NaN before the first); desired_position, desired_velocity (N, 3), the
    reference; estimated_position, estimated_velocity (N, 3), what the controller's estimator
    gave; body_rates (N, 3) rad/s body (a gyro); specific_force (N, 3) m/s^2 body (an
    accelerometer). mocap_samples: (times (K,) s, positions (K, 3) m), the mocap pose as logged,
    before resampling (a cfclient log's). valid: (N,) rows the log really covers (False in a gap
    the radio lost).
    truth: position and attitude are the simulator's true state (a recording), so the mocap
    frames can be checked against them. steps: each row is one control step of one physics step,
    so the simulator's discrete equations hold exactly between rows. battery_in_commands: the rotor
    commands are the thrust at the logged battery voltage (a cfclient log's PWM, read through the
    firmware's curve), not the command before the battery. notes: what reading assumed."""

    source: str
    time: np.ndarray
    position: np.ndarray
    position_source: str
    attitude: np.ndarray
    velocity: np.ndarray | None = None
    rotor_commands: np.ndarray | None = None
    battery: np.ndarray | None = None
    mocap_position: np.ndarray | None = None
    desired_position: np.ndarray | None = None
    desired_velocity: np.ndarray | None = None
    estimated_position: np.ndarray | None = None
    estimated_velocity: np.ndarray | None = None
    body_rates: np.ndarray | None = None
    specific_force: np.ndarray | None = None
    mocap_samples: tuple[np.ndarray, np.ndarray] | None = None
    valid: np.ndarray | None = None
    truth: bool = False
    steps: bool = False
    battery_in_commands: bool = False
    notes: tuple[str, ...] = field(default=())

    def __len__(self) -> int:
        return len(self.time)

    @property
    def period(self) -> float:
        """s between rows."""
        return float(self.time[1] - self.time[0]) if len(self.time) > 1 else float("nan")

    @property
    def duration(self) -> float:
        return float(self.time[-1] - self.time[0]) if len(self.time) else 0.0

    @property
    def covered(self) -> np.ndarray:
        """(N,) bool: `valid`, all True when the log has no gaps."""
        return np.ones(len(self.time), bool) if self.valid is None else self.valid

    def rows(self, index) -> "FlightData":
        """The log at some of its rows (a slice keeps the time base uniform)."""
        changes = {}
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if isinstance(value, np.ndarray):
                changes[name] = value[index]
        return replace(self, **changes)
