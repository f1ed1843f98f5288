"""The agent's action, a vector in [-1, 1]^4, turned into one of the loop's command levels.

    "ctbr"             [thrust, p, q, r]: collective thrust 0..the rotors' total, body rates
                       +-max_body_rate rad/s, tracked by the built-in rate loop (the default)
    "rotor_thrusts"    [f1, f2, f3, f4]: each rotor 0..its thrust_max, N
    "thrust_attitude"  [thrust, roll, pitch, yaw]: roll and pitch +-max_tilt rad, yaw +-pi rad
                       (Z-Y-X Euler angles, world frame), tracked by the built-in attitude loop

Each maps linearly, so a = 0 is the middle of the range and `hover` is the action that holds
the vehicle still (at yaw 0). quadsim.control.actuation then applies the mixer's limits.
"""

from __future__ import annotations

import math

import numpy as np

from quadsim.control.protocol import CTBR, RotorThrusts, ThrustAttitude
from quadsim.errors import QuadsimError
from quadsim.vehicle import Vehicle

ACTION_LEVELS = ("ctbr", "rotor_thrusts", "thrust_attitude")
MAX_BODY_RATE = 2 * math.pi  # rad/s at |a| = 1 (one turn a second)
MAX_TILT = math.pi / 6  # rad at |a| = 1


class ActionMap:
    """command(a) -> the Command of the action a (4,) in [-1, 1] (values outside are clipped)."""

    def __init__(self, vehicle: Vehicle, level: str = "ctbr", max_body_rate: float = MAX_BODY_RATE,
                 max_tilt: float = MAX_TILT):
        if level not in ACTION_LEVELS:
            raise QuadsimError(f"action level {level!r}: pass one of {', '.join(ACTION_LEVELS)}")
        self.level = level
        self.thrust_max = tuple(map(float, vehicle.thrust_max))
        self.total = float(sum(self.thrust_max))
        self.max_body_rate, self.max_tilt = float(max_body_rate), float(max_tilt)
        self.command = {"ctbr": self._ctbr, "rotor_thrusts": self._rotors,
                        "thrust_attitude": self._attitude}[level]
        h = vehicle.hover_thrust
        self.hover = np.array([2 * h / f - 1 for f in self.thrust_max] if level == "rotor_thrusts"
                              else [2 * 4 * h / self.total - 1, 0.0, 0.0, 0.0], dtype=np.float32)

    def _thrust(self, a: float) -> float:
        return 0.5 * (min(max(a, -1.0), 1.0) + 1.0) * self.total

    def _ctbr(self, a) -> CTBR:
        t, p, q, r = a
        s = self.max_body_rate
        return CTBR(self._thrust(t), (s * min(max(p, -1.0), 1.0), s * min(max(q, -1.0), 1.0),
                                      s * min(max(r, -1.0), 1.0)))

    def _rotors(self, a) -> RotorThrusts:
        return RotorThrusts(tuple(0.5 * (min(max(x, -1.0), 1.0) + 1.0) * f for x, f in zip(a, self.thrust_max)))

    def _attitude(self, a) -> ThrustAttitude:
        t, roll, pitch, yaw = a
        tilt = self.max_tilt
        return ThrustAttitude(self._thrust(t), quaternion_from_euler(tilt * min(max(roll, -1.0), 1.0),
                                                                     tilt * min(max(pitch, -1.0), 1.0),
                                                                     math.pi * min(max(yaw, -1.0), 1.0)))


def quaternion_from_euler(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """[w, x, y, z] of R = Rz(yaw) Ry(pitch) Rx(roll), body to world."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)
