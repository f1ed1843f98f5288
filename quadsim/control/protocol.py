"""The controller plug-in contract: what a controller reads, what it returns, how it is built.

A controller is any class built as `Class(vehicle)` with two methods:

    reset() -> None                                  forget internal state (integrals, filters)
    update(t, state, reference) -> command           called once a control step

`t` is the simulated time in seconds from the flight's start. `state` and `reference` are
read-only for the controller and valid only during the call (copy what you keep). The
command is one of the five levels below; quadsim's inner loops and mixer turn it into rotor
thrusts, and the mixer's saturation applies to every level.

Units are SI; world frame z up, body frame x forward, y left, z up (FLU); quaternions are
[w, x, y, z] (MuJoCo's order), rotating body vectors into the world frame.

Optionally, a controller declares what it can follow as a class attribute

    feasibility_limits = FeasibilityLimits(max_tilt=..., max_speed=...)   # quadsim.planning.feasibility

(tilt, speed, body rate, rotor headroom: a controller that clamps its attitude or velocity
setpoint declares the clamp, less a margin for its own corrections; fields left at their
defaults declare nothing). `quadsim fly`, `sweep` and `quadsim.fly` then plan within each
declared limit where it is stricter than the planner's own, so a
request that asks for more is slowed where it must be, and the result says so
(`speed_capped`, `planned_mean_speed`). Without the attribute, the planner's limits alone apply.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence, Union, runtime_checkable

import numpy as np


class State(Protocol):
    """What the controller sees of the vehicle (true or estimated state).

    position: (3,) m, world. velocity: (3,) m/s, world. quaternion: (4,) [w, x, y, z], body to
    world. angular_velocity: (3,) rad/s, body frame. rotor_thrusts: (n_rotors,) N, what the
    motors deliver now (after their lag)."""

    position: np.ndarray
    velocity: np.ndarray
    quaternion: np.ndarray
    angular_velocity: np.ndarray
    rotor_thrusts: np.ndarray


class Reference(Protocol):
    """The trajectory at time t: position (3,) m, velocity (3,) m/s, acceleration (3,) m/s^2,
    jerk (3,) m/s^3, snap (3,) m/s^4, all world frame; yaw rad and yaw_rate rad/s (floats)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    snap: np.ndarray
    yaw: float
    yaw_rate: float


@dataclass(frozen=True, slots=True)
class RotorThrusts:
    """Per-rotor thrust, N, in the vehicle's rotor order."""

    thrusts: Sequence[float]


@dataclass(frozen=True, slots=True)
class RotorSpeeds:
    """Per-rotor speed, rad/s (thrust = k_thrust * speed^2)."""

    speeds: Sequence[float]


@dataclass(frozen=True, slots=True)
class ThrustMoments:
    """Collective thrust along body z, N, and body moments [Mx, My, Mz], N m."""

    thrust: float
    moments: Sequence[float]


@dataclass(frozen=True, slots=True)
class CTBR:
    """Collective thrust, N, and body rates [p, q, r], rad/s, tracked by the built-in rate loop."""

    thrust: float
    body_rates: Sequence[float]


@dataclass(frozen=True, slots=True)
class ThrustAttitude:
    """Collective thrust, N, and attitude [w, x, y, z], tracked by the built-in attitude loop."""

    thrust: float
    quaternion: Sequence[float]


Command = Union[RotorThrusts, RotorSpeeds, ThrustMoments, CTBR, ThrustAttitude]
COMMAND_TYPES = (RotorThrusts, RotorSpeeds, ThrustMoments, CTBR, ThrustAttitude)


@runtime_checkable
class Controller(Protocol):
    """Built as `Class(vehicle)` (a quadsim.world.vehicle.Vehicle: mass, gravity, inertia, arm_length,
    thrust_max, allocation_matrix(), ...), so that it hard-codes nothing about the airframe.
    May declare `feasibility_limits` (see the module's docstring)."""

    def reset(self) -> None: ...

    def update(self, t: float, state: State, reference: Reference) -> Command: ...
