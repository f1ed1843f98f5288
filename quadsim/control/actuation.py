"""Every command level turned into rotor thrusts: the one path from a plug-in's command to the motors.

    RotorThrusts     clipped to each rotor's thrust range
    RotorSpeeds      thrust = k_thrust w^2, then clipped
    ThrustMoments    the mixer (quadsim.control.mixer: prioritised saturation)
    CTBR             the built-in body-rate loop, then the mixer
    ThrustAttitude   the built-in attitude loop, then the mixer

(the inner loops' law and its folded constants: quadsim.control.inner)

Plain floats: this runs every control step of a plug-in controller.
"""

from __future__ import annotations

import math

from quadsim.control.inner import InnerLoops, mujoco_layout
from quadsim.control.mixer import mix, mixer_constants
from quadsim.control.protocol import COMMAND_TYPES, CTBR, RotorSpeeds, RotorThrusts, ThrustAttitude, ThrustMoments
from quadsim.control.se3 import Gains
from quadsim.errors import ControllerError
from quadsim.world.vehicle import Vehicle

NAN = math.nan
INF = math.inf
LEVELS = ", ".join(t.__name__ for t in COMMAND_TYPES)
INNER_LEVELS = (CTBR, ThrustAttitude)  # the levels that read the state


class Actuation:
    """actuation(command, state) -> (u1, Mx, My, Mz, f1, f2, f3, f4): the collective thrust (N)
    and body moments (N m) the command asks for, and the four rotor thrusts (N) sent to the
    motors. For the rotor levels u1 and the moments are NaN here: the log fills them in after
    the flight with the wrench the rotor commands make (`wrench_of`), which costs nothing a
    step. Raises ControllerError for a command of no known level or with a non-finite value.

    The loop calls `handlers[type(command)](command, qpos, qvel)` itself (a call a step
    less), with the state it read as tuples in MuJoCo's layout (the quaternion of unit length,
    as MuJoCo keeps it), and `reject` on a KeyError; a handler returns the same tuple, raises
    the same ControllerError for non-finite rotor thrusts, and TypeError, ValueError or
    ArithmeticError (a zero quaternion) for an unusable field."""

    def __init__(self, vehicle: Vehicle, gains: Gains = Gains()):
        if len(vehicle.thrust_max) != 4:
            raise ValueError("the command levels drive four rotors; this vehicle has "
                             f"{len(vehicle.thrust_max)}")
        self.allocation = vehicle.allocation_matrix()
        self.handlers = _handlers(mixer_constants(vehicle), float(vehicle.k_thrust), InnerLoops(vehicle, gains),
                                  self.reject)

    def __call__(self, command, state):
        # Only the inner loops read the state (its attitude and body rates).
        qpos, qvel = mujoco_layout(state) if type(command) in INNER_LEVELS else (None, None)
        handler = self.handlers.get(type(command)) or self.reject(command)
        try:  # a field of the wrong type (an array, a string, None) or value (a zero quaternion) fails in there
            return handler(command, qpos, qvel)
        except ControllerError:  # a non-finite command: reject's own words
            raise
        except (TypeError, ValueError, ArithmeticError) as e:
            raise ControllerError(f"update() returned an unusable {type(command).__name__}: {e}") from None

    def reject(self, command):
        """Raise the ControllerError that says why `command` cannot fly."""
        if type(command) not in COMMAND_TYPES:
            raise ControllerError(f"update() returned {type(command).__name__}; return one of {LEVELS} "
                                  "(quadsim.control)")
        raise ControllerError(f"update() returned a non-finite command: {command}")

    def wrench_of(self, rotor_thrusts):
        """(n, 4) [u1, Mx, My, Mz] that (n, 4) rotor thrusts (N) make."""
        return rotor_thrusts @ self.allocation.T


def x_layout(mc) -> bool:
    """Whether the mixer constants `mc` (quadsim.control.mixer.mixer_constants) are the
    Crazyflie's X: every rotor the same share of u1 and, per moment, the same magnitude with
    the signs (-, -, +, +) for Mx, (-, +, +, -) for My and (-, +, -, +) for Mz, exactly."""
    rows = (mc[0:4], mc[4:8], mc[8:12], mc[12:16])
    signs = ((1, -1, -1, -1), (1, -1, 1, 1), (1, 1, 1, -1), (1, 1, -1, 1))
    return all(v == s * abs(f) and f != 0.0 for row, sign in zip(rows, signs) for v, s, f in zip(row, sign, mc[0:4]))


def _handlers(mc, k_thrust: float, inner: InnerLoops, reject) -> dict:
    """The function of each command level: one for the two rotor levels, one for the three
    wrench levels (told apart inside by identity checks, the costliest first: the attitude
    loop is ~70 float operations, at CPython's ~8 ns each), the constants bound as closure
    variables (cheaper than attributes). Each returns the whole tuple with finite rotor thrusts,
    or raises through `reject`. The wrench function writes the mixer's unsaturated case out
    for an X layout (x_layout: four products, not sixteen, and mix's bits, P - Y - Z rounding
    as mix's sum does), and its range checks prove the thrusts finite; a saturated command, or
    another layout, goes through `mix`."""
    lo, hi = mc[16], mc[17]
    ax, ay, az = inner.attitude_gains
    rx, ry, rz = inner.rate_gains
    gx, gy, gz = inner.gyroscopic
    x_mixer = x_layout(mc)
    share, cx, cy, cz = abs(mc[0]), abs(mc[1]), abs(mc[2]), abs(mc[3])  # the X's magnitudes

    def rotors(command, qpos, qvel):
        if type(command) is RotorThrusts:
            f1, f2, f3, f4 = command.thrusts
        else:  # RotorSpeeds: thrust = k_thrust w^2
            f1, f2, f3, f4 = command.speeds
            f1, f2 = k_thrust * f1 * f1, k_thrust * f2 * f2
            f3, f4 = k_thrust * f3 * f3, k_thrust * f4 * f4
        # Clipped by comparisons, not min/max calls (a third of the cost); a NaN passes through
        # to the finiteness check.
        f1, f2 = lo if f1 < lo else hi if f1 > hi else f1, lo if f2 < lo else hi if f2 > hi else f2
        f3, f4 = lo if f3 < lo else hi if f3 > hi else f3, lo if f4 < lo else hi if f4 > hi else f4
        if not (f1 + f2 + f3 + f4 < INF):
            reject(command)
        return NAN, NAN, NAN, NAN, f1, f2, f3, f4

    def wrench(command, qpos, qvel):
        level = type(command)
        if level is ThrustAttitude:  # (w_e, v_e) = conj(q_d) q, s = w_e / |q_d|^2
            dw, dx, dy, dz = command.quaternion
            _, _, _, qw, qx, qy, qz = qpos
            _, _, _, wx, wy, wz = qvel
            s = (dw * qw + dx * qx + dy * qy + dz * qz) / (dw * dw + dx * dx + dy * dy + dz * dz)
            mx = ax * (s * (dw * qx - dx * qw - dy * qz + dz * qy)) - rx * wx + gx * wy * wz
            my = ay * (s * (dw * qy - dy * qw - dz * qx + dx * qz)) - ry * wy + gy * wz * wx
            mz = az * (s * (dw * qz - dz * qw - dx * qy + dy * qx)) - rz * wz + gz * wx * wy
        elif level is CTBR:
            px, py, pz = command.body_rates
            _, _, _, wx, wy, wz = qvel
            mx = rx * (px - wx) + gx * wy * wz
            my = ry * (py - wy) + gy * wz * wx
            mz = rz * (pz - wz) + gz * wx * wy
        else:  # ThrustMoments
            mx, my, mz = command.moments
        u1 = command.thrust
        if x_mixer:
            # (Assignments of at most three names: CPython builds a tuple for four.)
            t = share * u1
            mxc, myc, mzc = cx * mx, cy * my, cz * mz
            rotors12, rotors34 = t - mxc, t + mxc  # the roll moment's share, rotors 1-2 and 3-4
            f1, f2 = rotors12 - myc - mzc, rotors12 + myc + mzc
            f3, f4 = rotors34 + myc - mzc, rotors34 - myc + mzc
            if lo <= f1 and f1 <= hi and lo <= f2 and f2 <= hi and lo <= f3 and f3 <= hi and lo <= f4 and f4 <= hi:
                return u1, mx, my, mz, f1, f2, f3, f4
        f1, f2, f3, f4 = mix(mc, u1, mx, my, mz)
        if not (f1 + f2 + f3 + f4 < INF):
            reject(command)
        return u1, mx, my, mz, f1, f2, f3, f4

    return {RotorThrusts: rotors, RotorSpeeds: rotors, ThrustMoments: wrench, CTBR: wrench, ThrustAttitude: wrench}
