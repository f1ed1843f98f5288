"""Every command level turned into rotor thrusts: the one path from a plug-in's command to the motors.

    RotorThrusts     clipped to each rotor's thrust range
    RotorSpeeds      thrust = k_thrust w^2, then clipped
    ThrustMoments    the mixer (quadsim.control.mixer: prioritised saturation)
    CTBR             the built-in body-rate loop (quadsim.control.inner), then the mixer
    ThrustAttitude   the built-in attitude loop, then the mixer

Plain floats: this runs every control step of a plug-in controller.
"""

from __future__ import annotations

import math

from quadsim.control.inner import InnerLoops
from quadsim.control.mixer import mix, mixer_constants
from quadsim.control.protocol import CTBR, COMMAND_TYPES, RotorSpeeds, RotorThrusts, ThrustAttitude, ThrustMoments
from quadsim.control.se3 import Gains
from quadsim.errors import ControllerError
from quadsim.vehicle import Vehicle

NAN = math.nan
INF = math.inf
LEVELS = ", ".join(t.__name__ for t in COMMAND_TYPES)


class Actuation:
    """actuation(command, state) -> (u1, Mx, My, Mz, f1, f2, f3, f4): the collective thrust (N)
    and body moments (N m) the command asks for, and the four rotor thrusts (N) sent to the
    motors. For the rotor levels u1 and the moments are NaN here: the log fills them in after
    the flight with the wrench the rotor commands make (`wrench_of`), which costs nothing a
    step. Raises ControllerError for a command of no known level or with a non-finite value."""

    def __init__(self, vehicle: Vehicle, gains: Gains = Gains()):
        if len(vehicle.thrust_max) != 4:
            raise ValueError("the command levels drive four rotors; this vehicle has "
                             f"{len(vehicle.thrust_max)}")
        self.mc = mixer_constants(vehicle)
        self.lo, self.hi = self.mc[16], self.mc[17]
        self.k_thrust = float(vehicle.k_thrust)
        self.inner = InnerLoops(vehicle, gains)
        self.allocation = vehicle.allocation_matrix()
        self._by_type = {RotorThrusts: self._thrusts, RotorSpeeds: self._speeds, ThrustMoments: self._moments,
                         CTBR: self._inner, ThrustAttitude: self._inner}

    def __call__(self, command, state):
        handler = self._by_type.get(type(command))
        if handler is None:
            raise ControllerError(f"update() returned {type(command).__name__}; return one of {LEVELS} "
                                  "(quadsim.control)")
        try:
            out = handler(command, state)
        except (TypeError, ValueError) as e:
            raise ControllerError(f"update() returned an unusable {type(command).__name__}: {e}") from None
        if not (out[4] + out[5] + out[6] + out[7] < INF):  # NaN anywhere reaches the rotors
            raise ControllerError(f"update() returned a non-finite command: {command}")
        return out

    def _thrusts(self, command, state):
        lo, hi = self.lo, self.hi
        f1, f2, f3, f4 = command.thrusts
        return (NAN, NAN, NAN, NAN, min(max(f1, lo), hi), min(max(f2, lo), hi), min(max(f3, lo), hi),
                min(max(f4, lo), hi))

    def _speeds(self, command, state):
        lo, hi, k = self.lo, self.hi, self.k_thrust
        w1, w2, w3, w4 = command.speeds
        return (NAN, NAN, NAN, NAN, min(max(k * w1 * w1, lo), hi), min(max(k * w2 * w2, lo), hi),
                min(max(k * w3 * w3, lo), hi), min(max(k * w4 * w4, lo), hi))

    def _moments(self, command, state):
        u1 = command.thrust
        mx, my, mz = command.moments
        return (u1, mx, my, mz, *mix(self.mc, u1, mx, my, mz))

    def _inner(self, command, state):
        u1 = command.thrust
        mx, my, mz = self.inner.moments(command, state)
        return (u1, mx, my, mz, *mix(self.mc, u1, mx, my, mz))

    def wrench_of(self, rotor_thrusts):
        """(n, 4) [u1, Mx, My, Mz] that (n, 4) rotor thrusts (N) make."""
        return rotor_thrusts @ self.allocation.T
