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

from quadsim.control.inner import InnerLoops, mujoco_layout
from quadsim.control.mixer import mixer_constants
from quadsim.control.protocol import CTBR, COMMAND_TYPES, RotorSpeeds, RotorThrusts, ThrustAttitude, ThrustMoments
from quadsim.control.se3 import Gains
from quadsim.errors import ControllerError
from quadsim.vehicle import Vehicle

NAN = math.nan
INF = math.inf
LEVELS = ", ".join(t.__name__ for t in COMMAND_TYPES)
INNER_LEVELS = (CTBR, ThrustAttitude)  # the levels whose handlers read the state


class Actuation:
    """actuation(command, state) -> (u1, Mx, My, Mz, f1, f2, f3, f4): the collective thrust (N)
    and body moments (N m) the command asks for, and the four rotor thrusts (N) sent to the
    motors. For the rotor levels u1 and the moments are NaN here: the log fills them in after
    the flight with the wrench the rotor commands make (`wrench_of`), which costs nothing a
    step. Raises ControllerError for a command of no known level or with a non-finite value.

    The loop calls `handlers[type(command)](command, qpos, qvel)` itself (a call a step less),
    with the state it read as tuples in MuJoCo's layout, and checks the rotor thrusts are
    finite, as __call__ does."""

    def __init__(self, vehicle: Vehicle, gains: Gains = Gains()):
        if len(vehicle.thrust_max) != 4:
            raise ValueError("the command levels drive four rotors; this vehicle has "
                             f"{len(vehicle.thrust_max)}")
        self.allocation = vehicle.allocation_matrix()
        self.mc = mixer_constants(vehicle)
        self.handlers = _handlers(self.mc, float(vehicle.k_thrust), InnerLoops(vehicle, gains))

    def __call__(self, command, state):
        handler = self.handlers.get(type(command)) or self.reject(command)
        # Only the inner loops read the state (its attitude and body rates).
        qpos, qvel = mujoco_layout(state) if type(command) in INNER_LEVELS else (None, None)
        try:  # a field of the wrong type (an array, a string, None) fails in the handler or the mixer
            u1, mx, my, mz, f1, f2, f3, f4 = handler(command, qpos, qvel)
            finite = f1 + f2 + f3 + f4 < INF  # NaN anywhere reaches the rotors
        except (TypeError, ValueError) as e:
            raise ControllerError(f"update() returned an unusable {type(command).__name__}: {e}") from None
        if not finite:
            self.reject(command)
        return u1, mx, my, mz, f1, f2, f3, f4

    def reject(self, command):
        """Raise the ControllerError that says why `command` cannot fly."""
        if type(command) not in self.handlers:
            raise ControllerError(f"update() returned {type(command).__name__}; return one of {LEVELS} "
                                  "(quadsim.control)")
        raise ControllerError(f"update() returned a non-finite command: {command}")

    def wrench_of(self, rotor_thrusts):
        """(n, 4) [u1, Mx, My, Mz] that (n, 4) rotor thrusts (N) make."""
        return rotor_thrusts @ self.allocation.T


def _handlers(mc, k_thrust: float, inner: InnerLoops) -> dict:
    """One function a command level, its constants bound as closure variables (cheaper than
    attributes in the hot path); each returns the whole tuple, mixed where the level is a wrench."""
    lo, hi = mc[16], mc[17]

    # Clipping by comparisons, not min/max calls (a third of the cost); a NaN passes through,
    # for the finiteness check to catch.
    def thrusts(command, qpos, qvel):
        f1, f2, f3, f4 = command.thrusts
        return (NAN, NAN, NAN, NAN, lo if f1 < lo else hi if f1 > hi else f1, lo if f2 < lo else hi if f2 > hi else f2,
                lo if f3 < lo else hi if f3 > hi else f3, lo if f4 < lo else hi if f4 > hi else f4)

    def speeds(command, qpos, qvel):
        w1, w2, w3, w4 = command.speeds
        f1, f2, f3, f4 = k_thrust * w1 * w1, k_thrust * w2 * w2, k_thrust * w3 * w3, k_thrust * w4 * w4
        return (NAN, NAN, NAN, NAN, lo if f1 < lo else hi if f1 > hi else f1, lo if f2 < lo else hi if f2 > hi else f2,
                lo if f3 < lo else hi if f3 > hi else f3, lo if f4 < lo else hi if f4 > hi else f4)

    wrench = inner.wrench  # the wrench levels, the inner loops and the mixer in one function
    return {RotorThrusts: thrusts, RotorSpeeds: speeds, ThrustMoments: wrench, CTBR: wrench, ThrustAttitude: wrench}
