"""Vehicle parameters read from a compiled model: the MJCF is the one source of truth."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from quadsim.world.scene import VEHICLE_BODY


@dataclass(frozen=True, eq=False)
class Vehicle:
    """mass: kg. inertia: (3,) principal moments, kg m^2 (body frame, FLU).
    rotor_positions: (4, 3) rotor centres in the body frame, m.
    rotor_axes: (4, 3) unit thrust directions in the body frame.
    yaw_torque_per_newton: (4,) body-z reaction torque per newton of thrust, m (+ = CCW torque).
    thrust_max: (4,) N, from ctrlrange (= k_thrust * rotor_speed_max^2, checked).
    motor_time_constant: (4,) s, first-order lag of each motor.
    k_thrust: N/(rad/s)^2. rotor_speed_max: rad/s. gravity: m/s^2 (positive)."""

    mass: float
    inertia: np.ndarray
    rotor_positions: np.ndarray
    rotor_axes: np.ndarray
    yaw_torque_per_newton: np.ndarray
    thrust_min: np.ndarray
    thrust_max: np.ndarray
    motor_time_constant: np.ndarray
    k_thrust: float
    rotor_speed_min: float
    rotor_speed_max: float
    gravity: float
    body_id: int
    actuator_ids: np.ndarray

    @property
    def weight(self) -> float:
        return self.mass * self.gravity

    @property
    def arm_length(self) -> float:
        """Mean distance of the rotor centres from the body z axis, m."""
        return float(np.mean(np.hypot(self.rotor_positions[:, 0], self.rotor_positions[:, 1])))

    @property
    def hover_thrust(self) -> float:
        """Per-rotor thrust (N) that holds the vehicle still."""
        return self.weight / len(self.thrust_max)

    def allocation_matrix(self) -> np.ndarray:
        """(4, 4) map from rotor thrusts (N) to [u1 (N), Mx, My, Mz (N m)] in the body frame."""
        columns = []
        for r, axis, c in zip(self.rotor_positions, self.rotor_axes, self.yaw_torque_per_newton):
            moment = np.cross(r, axis) + c * axis
            columns.append([axis[2], *moment])
        return np.array(columns).T

    def rotor_speeds(self, thrusts: np.ndarray) -> np.ndarray:
        """Rotor speeds (rad/s) that produce `thrusts` (N): w = sqrt(F / k_f)."""
        return np.sqrt(np.maximum(thrusts, 0.0) / self.k_thrust)


def _numeric(model: mujoco.MjModel, name: str) -> float:
    return float(model.numeric(name).data[0])


def vehicle_from_model(model: mujoco.MjModel, body: str = VEHICLE_BODY) -> Vehicle:
    """Collect the vehicle's parameters from `model`: mass and inertia of `body`, one rotor per
    actuator on a site of that body (position, axis, yaw reaction from the gear), limits and lag."""
    body_id = model.body(body).id
    gravity = float(-model.opt.gravity[2])
    positions, axes, yaw, act_ids = [], [], [], []
    for i in range(model.nu):
        if model.actuator_trntype[i] != mujoco.mjtTrn.mjTRN_SITE:
            continue
        site = model.actuator_trnid[i, 0]
        if model.site_bodyid[site] != body_id:
            continue
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, model.site_quat[site])
        rot = rot.reshape(3, 3)
        gear = model.actuator_gear[i]
        axis = rot @ gear[:3]
        positions.append(model.site_pos[site].copy())
        axes.append(axis)
        yaw.append(float((rot @ gear[3:6])[2]))
        act_ids.append(i)
    act_ids = np.array(act_ids)
    k_thrust = _numeric(model, "k_thrust")
    speed_max = _numeric(model, "rotor_speed_max")
    thrust_max = model.actuator_ctrlrange[act_ids, 1].copy()
    if not np.allclose(thrust_max, k_thrust * speed_max**2, rtol=1e-3):
        raise ValueError(f"actuator ctrlrange {thrust_max} disagrees with k_thrust * rotor_speed_max^2 "
                         f"= {k_thrust * speed_max**2:.5g} N")
    return Vehicle(
        mass=float(model.body_subtreemass[body_id]),
        inertia=model.body_inertia[body_id].copy(),
        rotor_positions=np.array(positions),
        rotor_axes=np.array(axes),
        yaw_torque_per_newton=np.array(yaw),
        thrust_min=model.actuator_ctrlrange[act_ids, 0].copy(),
        thrust_max=thrust_max,
        motor_time_constant=model.actuator_dynprm[act_ids, 0].copy(),
        k_thrust=k_thrust,
        rotor_speed_min=_numeric(model, "rotor_speed_min"),
        rotor_speed_max=speed_max,
        gravity=gravity,
        body_id=body_id,
        actuator_ids=act_ids,
    )
