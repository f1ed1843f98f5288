"""Plug-in controllers in the real loop: every command level, the protocol's contract, failures."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quadsim.control import CTBR, RotorSpeeds, RotorThrusts, ThrustAttitude, ThrustMoments
from quadsim.control.inner import attitude_error
from quadsim.control.se3 import SE3
from quadsim.errors import ControllerError
from quadsim.flightlog import Status
from quadsim.sim import SimConfig, Simulator, open_world
from quadsim.trajectory import Circle

CENTER = (0.0, 0.0, 1.5)
KP, KD = 13.0, 7.0  # 1/s^2, 1/s: the position loop of every test controller
K_ATT, K_RATE = 4000.0, 170.0  # 1/s^2, 1/s: their attitude loop (times the inertia), as the report's


class PositionPD:
    """A user's controller written from scratch with numpy: a PD position loop with the
    reference's acceleration fed forward gives the desired force; its direction and the yaw
    give the desired attitude. `level` says which command it returns."""

    level = "ThrustMoments"

    def __init__(self, vehicle):
        self.m, self.g = vehicle.mass, vehicle.gravity
        self.J = np.asarray(vehicle.inertia)
        self.A_inv = np.linalg.inv(vehicle.allocation_matrix())
        self.k_thrust = vehicle.k_thrust

    def reset(self):
        pass

    def update(self, t, state, reference):
        force = self.m * (reference.acceleration + KP * (reference.position - state.position)
                          + KD * (reference.velocity - state.velocity) + [0.0, 0.0, self.g])
        w, x, y, z = state.quaternion
        R = Rotation.from_quat([x, y, z, w]).as_matrix()
        thrust = float(force @ R[:, 2])
        b3 = force / np.linalg.norm(force)
        b2 = np.cross(b3, [np.cos(reference.yaw), np.sin(reference.yaw), 0.0])
        b2 /= np.linalg.norm(b2)
        Rd = np.column_stack([np.cross(b2, b3), b2, b3])
        qx, qy, qz, qw = Rotation.from_matrix(Rd).as_quat()
        desired = (qw, qx, qy, qz)
        if self.level == "ThrustAttitude":
            return ThrustAttitude(thrust, desired)
        e_r = np.array(attitude_error(desired, tuple(state.quaternion)))
        if self.level == "CTBR":
            return CTBR(thrust, -(K_ATT / K_RATE) * e_r)
        omega = state.angular_velocity
        moments = self.J * (-K_ATT * e_r - K_RATE * omega) + np.cross(omega, self.J * omega)
        if self.level == "ThrustMoments":
            return ThrustMoments(thrust, moments)
        thrusts = self.A_inv @ [thrust, *moments]
        if self.level == "RotorThrusts":
            return RotorThrusts(thrusts)
        return RotorSpeeds(np.sqrt(np.maximum(thrusts, 0.0) / self.k_thrust))


LEVELS = ["RotorThrusts", "RotorSpeeds", "ThrustMoments", "CTBR", "ThrustAttitude"]


@pytest.mark.parametrize("level", LEVELS)
def test_every_command_level_flies_a_circle_to_2_cm(level):
    controller = type(f"PD{level}", (PositionPD,), {"level": level})
    circle = Circle(CENTER, radius=1.0, speed=1.5, laps=2.0)
    flight = Simulator(open_world(), SimConfig(), controller=controller).run(circle)
    assert flight.status is Status.REACHED_GOAL, flight.message
    log = flight.log
    lap = 2 * np.pi * 1.0 / 1.5
    second = (log.time > lap) & (log.time <= circle.duration)
    error = np.linalg.norm(log.position[second] - log.desired_position[second], axis=1).mean()
    assert error < 0.02, f"{level}: mean position error {error * 100:.2f} cm after the first lap"
    # The log holds the command for every level: the wrench the rotor commands make, as the mixer sees it.
    wrench = np.column_stack([log.thrust, log.moments])
    assert np.all(np.isfinite(wrench))
    if level.startswith("Rotor"):
        A = Simulator(open_world()).vehicle.allocation_matrix()
        assert np.allclose(wrench, log.rotor_commands @ A.T, rtol=0, atol=1e-12)
