"""A user controller at the CTBR level: a position PID that commands collective thrust and
body rates; quadsim's built-in rate loop turns the rates into moments.

    python examples/ctbr_pid.py                     # fly map1 at 1.5 m/s (or the map named)
    quadsim fly maps/map1.json --controller examples/ctbr_pid.py:CtbrPid

Position PID -> desired acceleration -> thrust vector -> desired attitude (the thrust along
body z, the reference yaw) -> body rates proportional to the attitude error (its rotation
vector). numpy and scipy for clarity; nothing here knows the airframe beyond `vehicle`.
"""

from __future__ import annotations

import sys

import numpy as np
from scipy.spatial.transform import Rotation

from quadsim.control import CTBR


class CtbrPid:
    """kp 1/s^2, ki 1/s^3, kd 1/s on the position error; k_att 1/s from attitude error to rate."""

    kp = np.array([8.0, 8.0, 10.0])
    ki = np.array([1.0, 1.0, 2.0])
    kd = np.array([5.0, 5.0, 6.0])
    k_att = np.array([16.0, 16.0, 8.0])
    integral_limit = 0.5  # m s

    def __init__(self, vehicle):
        self.mass, self.gravity = vehicle.mass, vehicle.gravity
        self.reset()

    def reset(self):
        self.integral = np.zeros(3)
        self.last_t = None

    def update(self, t, state, reference):
        dt = 0.0 if self.last_t is None else t - self.last_t
        self.last_t = t
        error = reference.position - state.position
        self.integral = np.clip(self.integral + error * dt, -self.integral_limit, self.integral_limit)
        acc = (reference.acceleration + self.kp * error + self.kd * (reference.velocity - state.velocity)
               + self.ki * self.integral)
        force = self.mass * (acc + [0.0, 0.0, self.gravity])
        attitude = Rotation.from_quat(np.roll(state.quaternion, -1))  # scipy wants [x, y, z, w]
        thrust = float(force @ attitude.apply([0.0, 0.0, 1.0]))
        # Desired attitude: first the yaw, then the shortest tilt that puts body z along the force.
        heading = Rotation.from_euler("z", reference.yaw)
        z_in_heading = heading.inv().apply(force / np.linalg.norm(force))
        tilt_axis = np.cross([0.0, 0.0, 1.0], z_in_heading)
        tilt = Rotation.from_rotvec(tilt_axis / max(np.linalg.norm(tilt_axis), 1e-12)
                                    * np.arccos(np.clip(z_in_heading[2], -1.0, 1.0)))
        error = ((heading * tilt).inv() * attitude).as_rotvec()  # body frame, rad
        rates = -self.k_att * error + [0.0, 0.0, reference.yaw_rate]
        return CTBR(thrust, rates)


if __name__ == "__main__":
    import quadsim

    world = quadsim.load_world(sys.argv[1] if len(sys.argv) > 1 else "map1")
    flight = quadsim.fly(world, speed=1.5, controller=CtbrPid).flight
    print(f"{flight.status.value}: {flight.message}")
    raise SystemExit(0 if flight.ok else 1)
