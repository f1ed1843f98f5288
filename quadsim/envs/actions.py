"""The agent's action, a vector in [-1, 1]^4, turned into one of the loop's command levels.

    "ctbr"             [thrust, p, q, r]: collective thrust 0..the rotors' total, body rates
                       +-max_body_rate rad/s, tracked by the built-in rate loop (the default)
    "rotor_thrusts"    [f1, f2, f3, f4]: each rotor 0..its thrust_max, N
    "thrust_attitude"  [thrust, roll, pitch, yaw]: roll and pitch +-max_tilt rad, yaw +-pi rad
                       (Z-Y-X Euler angles, world frame: quadsim.control.rotation.quaternion_from_euler),
                       tracked by the built-in attitude loop

Each maps linearly, so a = 0 is the middle of the range and `hover` is the action that holds
the vehicle still (at yaw 0). quadsim.envs.kernel then applies the mixer's limits.
"""

from __future__ import annotations

import math

import numpy as np

from quadsim.errors import QuadsimError
from quadsim.world.vehicle import Vehicle

ACTION_LEVELS = ("ctbr", "rotor_thrusts", "thrust_attitude")
MAX_BODY_RATE = 2 * math.pi  # rad/s at |a| = 1 (one turn a second)
MAX_TILT = math.pi / 6  # rad at |a| = 1


class ActionMap:
    """scale(actions) -> the (n, 4) command values (a + offset) * gain of (n, 4) actions in
    [-1, 1]: [thrust N, p, q, r rad/s], [f1..f4 N] or [thrust N, roll, pitch, yaw rad]."""

    def __init__(self, vehicle: Vehicle, level: str = "ctbr", max_body_rate: float = MAX_BODY_RATE,
                 max_tilt: float = MAX_TILT):
        if level not in ACTION_LEVELS:
            raise QuadsimError(f"action level {level!r}: pass one of {', '.join(ACTION_LEVELS)}")
        self.level = level
        thrust_max = np.asarray(vehicle.thrust_max, dtype=float)
        total = float(thrust_max.sum())
        if level == "rotor_thrusts":  # (a + 1) * half of each rotor's range
            self.offset, self.gain = np.ones(4), 0.5 * thrust_max
        else:  # thrust (a + 1) * half the total, angles or rates a * their limit
            angles = (max_tilt, max_tilt, math.pi) if level == "thrust_attitude" else (max_body_rate,) * 3
            self.offset, self.gain = np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.5 * total, *map(float, angles)])
        h = vehicle.hover_thrust
        self.hover = np.array([2 * h / f - 1 for f in thrust_max] if level == "rotor_thrusts"
                              else [2 * 4 * h / total - 1, 0.0, 0.0, 0.0], dtype=np.float32)

    def scale(self, actions: np.ndarray) -> np.ndarray:
        return (np.clip(actions, -1.0, 1.0) + self.offset) * self.gain
