"""The attitude the profiled loop reads is MuJoCo's: at every control step of a tilted flight,
the rotation it hands the aerodynamics and turns their wrench to the world with is the body's
xmat, and the lab's onboard attitude loop flies the reference law on it."""

from __future__ import annotations

import mujoco
import numpy as np
from se3_reference import desired_attitude, desired_force, vee

from quadsim.control.se3 import Gains
from quadsim.planning.trajectory import Circle
from quadsim.profiles import load_profile
from quadsim.sim import SimConfig, Simulator, open_world, profiled

# 1.5 m/s on a 0.5 m circle: 4.5 m/s^2 inwards, the vehicle tilted by ~25 degrees throughout.
CIRCLE = Circle(center=(0.0, 0.0, 1.5), radius=0.5, speed=1.5, laps=0.5)


def mujoco_xmat(model, data_at: mujoco.MjData, qpos, body: int) -> np.ndarray:
    data_at.qpos[:] = qpos
    mujoco.mj_kinematics(model, data_at)
    return data_at.xmat[body].reshape(3, 3).copy()


def test_the_profiled_loop_reads_mujocos_attitude_and_turns_the_drag_to_the_world_by_it(monkeypatch):
    profile = load_profile({"aero": {"rotor_drag": True, "body_drag": [0.01, 0.01, 0.02]},
                            "wind": {"steady": [2.0, -1.0, 0.5]}})
    sim = Simulator(open_world(), SimConfig(settle_time=0.0), profile=profile)
    body, scratch = sim.vehicle.body_id, mujoco.MjData(sim.model)
    real_aero, real_step = profiled.aero_wrench, mujoco.mj_step
    handed, attitude_errors, wrench_errors = [], [], []

    def aero(rot, *args):
        wrench = real_aero(rot, *args)
        handed.append((np.reshape(rot, (3, 3)), np.array(wrench)))
        return wrench

    def step(model, data, nstep):  # the control step's end: what the loop read and wrote, against MuJoCo
        if handed:
            rot, wrench = handed.pop()
            r = mujoco_xmat(model, scratch, data.qpos, body)
            attitude_errors.append(np.abs(rot - r).max())
            world = np.r_[r @ wrench[:3], r @ wrench[3:]]
            wrench_errors.append(np.abs(data.xfrc_applied[body] - world).max() / np.abs(world).max())
        real_step(model, data, nstep)

    monkeypatch.setattr(profiled, "aero_wrench", aero)
    monkeypatch.setattr(mujoco, "mj_step", step)
    flight = sim.run(CIRCLE, stop_at_goal=False)
    tilt = np.degrees(np.arccos(1 - 2 * (flight.log.attitude[:, 1] ** 2 + flight.log.attitude[:, 2] ** 2)))
    assert len(attitude_errors) == len(flight.log) and np.median(tilt) > 15  # every step, tilted
    assert max(attitude_errors) < 1e-13 and max(wrench_errors) < 1e-12


def test_the_labs_onboard_attitude_loop_flies_the_reference_law_on_mujocos_attitude():
    """Offboard with every delay and noise off, each control step's setpoint reaches the
    vehicle in the same step: its logged thrust and moments are then F_des . R e3 and
    J (-K_R e_R - K_w w) + w x J w, e_R from R_d of the reference (tests/se3_reference.py) and
    MuJoCo's xmat of the logged attitude."""
    profile = load_profile("lab", {
        "estimator": {"type": "truth"}, "radio": {"latency": 0.0},
        "mocap": {"rate": None, "latency": 0.0, "position_noise": 0.0, "attitude_noise": 0.0},
        "imu": {"gyro_noise": 0.0, "accel_noise": 0.0}})
    sim = Simulator(open_world(), SimConfig(settle_time=0.0), profile=profile)
    flight = sim.run(CIRCLE, stop_at_goal=False)
    log, vehicle, gains = flight.log, sim.vehicle, Gains()
    J = np.diag(vehicle.inertia)
    scratch = mujoco.MjData(sim.model)
    thrust, moments = np.empty(len(log)), np.empty((len(log), 3))
    for k in range(len(log)):
        ref = [*log.desired_position[k], *log.desired_velocity[k], *log.desired_acceleration[k], 0, 0, 0, 0, 0, 0,
               log.desired_yaw[k], 0.0]
        force, _, _ = desired_force(vehicle, gains, log.position[k], log.velocity[k], ref, (0, 0, 0), 0.002)
        rd = desired_attitude(force, log.desired_yaw[k])
        r = mujoco_xmat(sim.model, scratch, [*log.position[k], *log.attitude[k]], vehicle.body_id)
        w = log.body_rates[k]
        e_r = 0.5 * vee(rd.T @ r - r.T @ rd)
        thrust[k] = force @ r[:, 2]
        moments[k] = J @ (-np.multiply(gains.k_rot, e_r) - np.multiply(gains.k_rate, w)) + np.cross(w, J @ w)
    assert np.abs(log.moments).max() > 1e-4  # the attitude loop works for its living
    np.testing.assert_allclose(log.thrust, thrust, rtol=1e-12)
    np.testing.assert_allclose(log.moments, moments, rtol=1e-9, atol=1e-13)

