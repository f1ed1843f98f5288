"""A user controller at the rotor-thrust level: a geometric (SE(3)) tracking law whose wrench
the controller itself turns into four rotor thrusts through the vehicle's allocation matrix.

    python examples/rotor_thrusts.py                # fly map1 at 1.5 m/s (or the map named)
    quadsim fly maps/map1.json --controller examples/rotor_thrusts.py:RotorThrustController

Everything about the airframe comes from `vehicle`: mass, inertia, the allocation matrix
(rotor positions, spin directions) and each rotor's thrust limits. The clipping here is the
simplest possible (per rotor); quadsim's mixer still applies the rotor limits afterwards.
"""

from __future__ import annotations

import sys

import numpy as np

from quadsim.control import RotorThrusts


def rotation(q):
    """Rotation matrix (body to world) of the quaternion [w, x, y, z]."""
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


class RotorThrustController:
    """kp 1/s^2 and kd 1/s on position; k_rot 1/s^2 and k_rate 1/s on attitude, times inertia."""

    kp = np.array([10.0, 10.0, 12.0])
    kd = np.array([6.0, 6.0, 7.0])
    k_rot = np.array([3000.0, 3000.0, 1500.0])
    k_rate = np.array([150.0, 150.0, 100.0])

    def __init__(self, vehicle):
        self.mass, self.gravity = vehicle.mass, vehicle.gravity
        self.inertia = np.asarray(vehicle.inertia, dtype=float)
        self.wrench_to_thrusts = np.linalg.inv(vehicle.allocation_matrix())  # [u1, Mx, My, Mz] -> rotors
        self.thrust_min = np.asarray(vehicle.thrust_min, dtype=float)
        self.thrust_max = np.asarray(vehicle.thrust_max, dtype=float)

    def reset(self):
        pass

    def update(self, t, state, reference):
        acc = (reference.acceleration + self.kp * (reference.position - state.position)
               + self.kd * (reference.velocity - state.velocity))
        force = self.mass * (acc + [0.0, 0.0, self.gravity])
        r = rotation(state.quaternion)
        u1 = float(force @ r[:, 2])
        z_d = force / np.linalg.norm(force)
        y_d = np.cross(z_d, [np.cos(reference.yaw), np.sin(reference.yaw), 0.0])
        y_d /= np.linalg.norm(y_d)
        r_d = np.column_stack([np.cross(y_d, z_d), y_d, z_d])
        e = r_d.T @ r - r.T @ r_d
        e_rot = 0.5 * np.array([e[2, 1], e[0, 2], e[1, 0]])
        w = state.angular_velocity
        w_d = np.array([0.0, 0.0, reference.yaw_rate])
        moments = (self.inertia * (-self.k_rot * e_rot - self.k_rate * (w - w_d))
                   + np.cross(w, self.inertia * w))
        thrusts = self.wrench_to_thrusts @ np.concatenate([[u1], moments])
        return RotorThrusts(np.clip(thrusts, self.thrust_min, self.thrust_max))


if __name__ == "__main__":
    import quadsim

    world = quadsim.load_world(sys.argv[1] if len(sys.argv) > 1 else "map1")
    flight = quadsim.fly(world, speed=1.5, controller=RotorThrustController).flight
    print(f"{flight.status.value}: {flight.message}")
    raise SystemExit(0 if flight.ok else 1)
