"""Plug-in controllers under profiles: the seams a review of the merged loop found, each a test."""

import math

import numpy as np
import pytest

from quadsim.control import ThrustAttitude, ThrustMoments
from quadsim.control.plugins import check_controller
from quadsim.errors import ControllerError
from quadsim.planning.trajectory import Circle, Hover
from quadsim.profiles import load_profile
from quadsim.sim import SimConfig, Simulator, open_world
from quadsim.sim.flightlog import Status
from quadsim.sweep import make_tasks, vary_tasks, worker

WORLD = open_world((0.0, 0.0, 1.5))
CONFIG = SimConfig(engine="python", settle_time=1.0)
CIRCLE = Circle((0.0, 0.0, 1.5), 1.0, 1.5, 1.0)
OFFBOARD = {"architecture": "offboard"}


def _mean_error(flight) -> float:
    return float(np.abs(flight.log.position - flight.log.desired_position).mean())


class PD:
    """A PD position loop at the thrust + attitude level, its quaternion scaled by `scale`
    (the same attitude), its thrust NaN after `nan_after` s."""

    scale, nan_after = 1.0, math.inf

    def __init__(self, vehicle):
        self.m, self.g = vehicle.mass, vehicle.gravity

    def reset(self):
        pass

    def update(self, t, state, reference):
        f = self.m * (np.array([0.0, 0.0, self.g]) + 13.0 * (reference.position - state.position)
                      + 7.0 * (reference.velocity - state.velocity))
        thrust = math.nan if t > self.nan_after else float(np.linalg.norm(f))
        return ThrustAttitude(thrust, self.scale * np.array([math.cos(0.15), 0.0, 0.0, math.sin(0.15)]))


@pytest.mark.parametrize("controller", ["mellinger", "pid"])
def test_the_firmware_controllers_fly_the_lab_profile(controller):
    """Offboard, a plug-in flies onboard every control step (the firmware's loops need 500 Hz)."""
    flight = Simulator(WORLD, CONFIG, controller=controller, profile=load_profile("lab")).run(CIRCLE)
    assert flight.status is Status.REACHED_GOAL, flight.message


def test_the_se3_plugin_tracks_like_the_built_in_under_the_lab_profile():
    lab = load_profile("lab")
    built_in = Simulator(WORLD, CONFIG, profile=lab).run(CIRCLE)
    plugin = Simulator(WORLD, CONFIG, controller="quadsim.control.se3:SE3", profile=lab).run(CIRCLE)
    assert plugin.status not in (Status.COLLISION, Status.ERROR)
    assert abs(_mean_error(plugin) - _mean_error(built_in)) < 0.02


@pytest.mark.parametrize("profile", [None, OFFBOARD])
def test_a_scaled_quaternion_is_the_same_attitude_on_every_path(profile):
    class Scaled(PD):
        scale = 3.0

    flight = Simulator(WORLD, CONFIG, controller=Scaled, profile=profile and load_profile(profile)).run(
        Hover((0.0, 0.0, 1.5), 3.0), stop_at_goal=False)
    w, _, _, z = flight.log.attitude[-1]
    assert 2 * math.atan2(z, w) == pytest.approx(0.3, abs=0.01)


@pytest.mark.parametrize("profile", [None, OFFBOARD])
def test_a_nan_command_ends_the_flight_as_an_error_on_every_path(profile):
    class Nan(PD):
        nan_after = 1.0

    flight = Simulator(WORLD, CONFIG, controller=Nan, profile=profile and load_profile(profile)).run(
        Hover((0.0, 0.0, 1.5), 3.0), stop_at_goal=False)
    assert flight.status is Status.ERROR and "non-finite" in flight.message
    assert flight.end_time == pytest.approx(1.002, abs=0.003)


@pytest.mark.parametrize("thrust", [np.array([0.0, 0.0, 0.3]), "0.3", None])
def test_a_thrust_of_the_wrong_type_is_a_controller_error(thrust):
    class Wrong:
        def __init__(self, vehicle):
            pass

        def reset(self):
            pass

        def update(self, t, state, reference):
            return ThrustMoments(thrust, (0.0, 0.0, 0.0))

    vehicle = Simulator(WORLD, CONFIG).vehicle
    with pytest.raises(ControllerError, match="unusable ThrustMoments"):
        check_controller(Wrong, vehicle)


def test_a_raising_plugin_under_a_profile_keeps_what_its_sensors_gave():
    class Raises(PD):
        def update(self, t, state, reference):
            if t > 0.5:
                raise RuntimeError("boom")
            return super().update(t, state, reference)

    flight = Simulator(WORLD, CONFIG, controller=Raises, profile=load_profile("lab")).run(CIRCLE)
    assert flight.status is Status.ERROR
    assert flight.sensed is not None and len(flight.sensed.estimated_position) == len(flight.log)


def test_a_batched_sweep_keeps_an_ideal_profiles_goal_tolerance():
    tasks = vary_tasks(make_tasks(["map1"], [1.0], config=SimConfig(engine="python")),
                       [("goal_tolerance", [0.0002])])
    alone = worker.fly_task(tasks[0])
    [batched] = worker._fly_chunk(tasks)
    assert batched["flight_time"] == alone["flight_time"]


class LabSplit:
    """The built-in se3's position half, as the report's lab split it, as a plug-in: thrust +
    attitude at the outer loop's rate (quadsim.sim.profiled.se3_thrust_attitude)."""

    def __init__(self, vehicle):
        from quadsim.control.se3 import Gains, controller_constants

        self.c = controller_constants(vehicle, Gains(), 0.01)  # the lab's 100 Hz mocap rate

    def reset(self):
        self.integral = [0.0, 0.0, 0.0]

    def update(self, t, s, r):
        from quadsim.sim.profiled import se3_thrust_attitude

        ref = (*r.position, *r.velocity, *r.acceleration, *r.jerk, 0.0, 0.0, 0.0, r.yaw, r.yaw_rate)
        u1, q = se3_thrust_attitude(self.c, self.integral, [*s.position, *s.quaternion],
                                    [*s.velocity, *s.angular_velocity], ref)
        return ThrustAttitude(u1, q)


def test_a_plug_in_offboard_flies_at_the_mocap_rate_over_the_radio_as_the_built_in_split():
    lab = load_profile("lab")
    built_in = Simulator(WORLD, CONFIG, profile=lab).run(CIRCLE, stop_at_goal=False)
    offboard = Simulator(WORLD, CONFIG, LabSplit, load_profile("lab", {"plugin": "offboard"})).run(
        CIRCLE, stop_at_goal=False)
    onboard = Simulator(WORLD, CONFIG, LabSplit, lab).run(CIRCLE, stop_at_goal=False)
    assert len(offboard.log) == len(built_in.log) == len(onboard.log)
    # the same law, the same lab: the same flight to rounding (the onboard loop in quaternions)
    np.testing.assert_allclose(offboard.log.position, built_in.log.position, atol=1e-9)
    # onboard (every control step, no radio) it is another flight
    assert np.abs(onboard.log.position - built_in.log.position).max() > 1e-3


def test_a_plug_in_offboard_must_send_what_the_radio_carries():
    class Moments:
        def __init__(self, vehicle):
            self.weight = vehicle.mass * vehicle.gravity

        def reset(self):
            pass

        def update(self, t, s, r):
            return ThrustMoments(self.weight, (0.0, 0.0, 0.0))

    sim = Simulator(WORLD, CONFIG, Moments, load_profile("lab", {"plugin": "offboard"}))
    with pytest.raises(ControllerError, match="sends its command over the radio: return CTBR or ThrustAttitude"):
        sim.run(Hover((0.0, 0.0, 1.5), 1.0))
    with pytest.warns(UserWarning, match="set architecture 'offboard', or it changes nothing"):
        load_profile({"plugin": "offboard"})
