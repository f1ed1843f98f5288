"""Profiles in the loop: the physics against numbers computed independently, seeds, failures."""

import math
from dataclasses import replace

import numpy as np
import pytest

from quadsim.control.actuation import Actuation
from quadsim.control.protocol import ThrustAttitude
from quadsim.control.se3 import Gains, controller_constants, se3_wrench
from quadsim.physics.aero import ground_effect_gain
from quadsim.planning.trajectory import Hover
from quadsim.profiles import load_profile
from quadsim.sim import SimConfig, Simulator, open_world
from quadsim.sim.flightlog import Status
from quadsim.sim.profiled import se3_thrust_attitude
from quadsim.world import load_world

M, G, KP = 0.030, 9.81, 13.0
K_D = 1.0251e-6
HOVER_SPEED = math.sqrt(M * G / 4 / 2.3e-8)  # rad/s


def hover(profile: dict, point=(0.0, 0.0, 1.5), seconds: float = 8.0, gains: Gains = Gains()):
    sim = Simulator(open_world(), SimConfig(settle_time=0.0, gains=gains), profile=load_profile(profile))
    return sim, sim.run(Hover(point, duration=seconds), stop_at_goal=False)


def test_hover_in_a_steady_wind_is_pushed_downwind_by_rotor_drag():
    wind = 2.0
    profile = {"aero": {"rotor_drag": True}, "wind": {"steady": [wind, 0, 0]}}
    _, flight = hover(profile)
    offset = flight.log.position[-1, 0]
    assert offset == pytest.approx(4 * K_D * HOVER_SPEED * wind / (M * KP), rel=0.10)
    _, flight = hover(profile, seconds=20.0, gains=Gains(ki=(5.0, 5.0, 5.0)))
    assert abs(flight.log.position[-1, 0]) < 0.1 * offset  # the integral term removes it


def test_an_unknown_payload_sags_by_dm_g_over_m_kp():
    dm = 0.003
    sim, flight = hover({"payload": {"mass": dm}})
    assert sim.vehicle.mass == pytest.approx(M)  # the controller does not know
    assert 1.5 - flight.log.position[-1, 2] == pytest.approx(dm * G / (M * KP), rel=0.10)


def test_ground_effect_raises_thrust_near_the_floor_by_the_models_factor():
    r, c = 0.0231348, 11.36859
    _, flight = hover({"aero": {"ground_effect": True}}, point=(0.0, 0.0, 0.05), seconds=6.0)
    assert flight.status is Status.REACHED_GOAL
    z = flight.log.position[-1, 2]
    gain = c * (r / (4 * z)) ** 2  # gym-pybullet-drones' per-rotor term, rotors level at the body's height
    assert ground_effect_gain(z, r, c) == pytest.approx(gain)
    rotors = flight.log.rotor_thrusts[-1].sum()
    assert rotors * (1 + gain) == pytest.approx(M * G, rel=1e-6)  # with the floor's help they hold the weight
    assert rotors == pytest.approx(M * (G - KP * (z - 0.05)), rel=1e-3)  # what the controller's spring asks
    assert rotors < 0.97 * M * G and z > 0.05  # measurably less work, pushed above the setpoint


def test_a_battery_sagging_below_hover_thrust_ends_the_flight_as_a_failure():
    # (V / 4.2)^2 falls below the hover fraction 0.51 at 3.0 V: after 1 s from 3.2 V.
    _, flight = hover({"battery": {"voltage_start": 3.2, "sag_rate": 0.2}}, seconds=10.0)
    assert flight.status in (Status.COLLISION, Status.OUT_OF_BOUNDS)
    assert flight.collided_with in (None, "floor")
    assert np.isfinite(flight.log.position).all() and flight.end_time < 10.0
    assert flight.log.position[:, 2].min() < 0.1  # it came down


def test_same_seed_same_flight_another_seed_another():
    lab = load_profile("lab", {"motors": {"noise_std": 20.0}, "mocap": {"dropout": 0.1}})
    sim = Simulator(open_world(), SimConfig(settle_time=0.0), profile=lab)
    a = sim.run(Hover((0, 0, 1.5), duration=2.0), stop_at_goal=False).log
    b = sim.run(Hover((0, 0, 1.5), duration=2.0), stop_at_goal=False).log
    other = Simulator(open_world(), SimConfig(settle_time=0.0), profile=replace(lab, seed=1))
    c = other.run(Hover((0, 0, 1.5), duration=2.0), stop_at_goal=False).log
    assert np.array_equal(a.position, b.position) and np.array_equal(a.rotor_commands, b.rotor_commands)
    assert not np.array_equal(a.position, c.position)


def test_ideal_is_the_default_path():
    sim = Simulator(open_world(), SimConfig(settle_time=0.0, engine="python"), profile=load_profile("ideal"))
    assert sim.profile is None
    plain = Simulator(open_world(), SimConfig(settle_time=0.0, engine="python"))
    a = sim.run(Hover((0, 0, 1.5), duration=1.0), stop_at_goal=False).log
    b = plain.run(Hover((0, 0, 1.5), duration=1.0), stop_at_goal=False).log
    assert np.array_equal(a.position, b.position) and np.array_equal(a.rotor_commands, b.rotor_commands)


def test_offboard_position_half_and_the_inner_loop_make_the_se3_law():
    """With no jerk or yaw rate (w_d = 0) the lab's split is the report's controller exactly."""
    sim = Simulator(open_world())
    c = controller_constants(sim.vehicle, Gains(), 0.002)
    actuation = Actuation(sim.vehicle, Gains())
    rng = np.random.default_rng(5)
    for _ in range(50):
        q = rng.normal(size=4) * [1, 0.2, 0.2, 0.5]
        q /= np.linalg.norm(q)
        qpos = [*rng.normal(0, 0.3, 3), *q]
        qvel = [*rng.normal(0, 0.5, 3), *rng.normal(0, 1, 3)]
        ref = [*rng.normal(0, 0.3, 3), *rng.normal(0, 0.5, 3), *rng.normal(0, 2, 3), 0, 0, 0, 0, 0, 0,
               rng.uniform(-3, 3), 0.0]
        u1, mx, my, mz = se3_wrench(c, [0.0] * 3, qpos, qvel, ref)
        t, quat = se3_thrust_attitude(c, [0.0] * 3, qpos, qvel, ref)

        class S:
            quaternion, angular_velocity = np.array(q), np.array(qvel[3:6])
        assert t == pytest.approx(u1, rel=1e-12)
        np.testing.assert_allclose(actuation(ThrustAttitude(t, quat), S)[1:4], (mx, my, mz), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("name", ["map1", "map2", "map3"])
def test_the_lab_reaches_every_report_map_at_1_5_m_s_with_its_z_error(name, capsys):
    from quadsim.cli import main

    assert main(["fly", name, "--profile", "lab", "--json"]) == 0
    import json
    result = json.loads(capsys.readouterr().out)
    assert result["status"] == "reached_goal"
    report_z = {"map1": 0.1261, "map2": 0.1192, "map3": 0.1015}[name]  # Table I
    assert report_z / 2 < result["mean_abs_position_error"][2] < 2 * report_z


def test_profile_flags_compose_and_bad_ones_exit_2(tmp_path, capsys):
    from quadsim.cli import main

    wind = tmp_path / "wind.json"
    wind.write_text('{"aero": {"rotor_drag": true}, "wind": {"steady": [0, 2, 0]}}')
    assert main(["waypoints", "0,0,1", "0,0,1.2", "--dwell", "3", "--profile", "lab", "--profile", str(wind),
                 "--seed", "3", "--json"]) == 0
    capsys.readouterr()
    wind.write_text('{"wind": {"stedy": [0, 2, 0]}}')
    assert main(["step", "--profile", str(wind)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {wind}: unknown key 'wind.stedy' (did you mean 'wind.steady'?)")
    with pytest.raises(SystemExit) as exit_:  # a bad flag value is argparse's usage error: one line, exit 2
        main(["fly", "map1", "--profile", "lab", "--seed", "-1"])
    assert exit_.value.code == 2
    assert capsys.readouterr().err.startswith("error: argument --seed: expected a whole number >= 0, got '-1'")


def test_fly_batch_flies_profiled_simulators_as_run_does():
    from quadsim.sim.batch import fly_batch

    lab = Simulator(open_world(), SimConfig(settle_time=0.0), profile=load_profile("lab"))
    ideal = Simulator(open_world(), SimConfig(settle_time=0.0))
    hover = Hover((0, 0, 1.5), duration=1.0)
    a, b = fly_batch([lab, ideal], [hover, hover], stop_at_goal=False)
    assert np.array_equal(a.log.position, lab.run(hover, stop_at_goal=False).log.position)
    assert np.array_equal(b.log.position, ideal.run(hover, stop_at_goal=False).log.position)
    assert not np.array_equal(a.log.position, b.log.position)


def test_a_profiled_flight_logs_and_records_what_the_sensors_and_estimator_gave(tmp_path):
    from rerun.chunk import RrdReader

    from quadsim.record.recording import record_flight

    world = open_world()
    sim = Simulator(world, SimConfig(settle_time=0.0), profile=load_profile("lab", "windy"))
    flight = sim.run(Hover((0, 0, 1.5), duration=1.0), stop_at_goal=False)
    log, sensed = flight.log, flight.sensed
    assert sensed.estimated_position.shape == sensed.wind.shape == (len(log), 3)
    assert 0 < np.abs(sensed.estimated_position - log.position).max() < 0.01  # the Kalman filter, mm off
    assert np.isnan(sensed.mocap_position[0]).all() and np.isfinite(sensed.mocap_position[-1]).all()  # 4 ms latency
    assert np.abs(sensed.wind[:, 0]).mean() > 1.0  # the windy profile's 2 m/s
    assert Simulator(world).run(Hover((0, 0, 1.5), duration=0.1)).sensed is None
    path = record_flight(tmp_path / "lab.rrd", world, flight, every=5)
    entities = {c.entity_path.lstrip("/") for c in RrdReader(path).stream().to_chunks()}
    assert {"timeseries/position/estimated", "timeseries/velocity/estimated", "timeseries/wind",
            "flight/mocap"} <= entities


def test_a_plug_in_controller_flies_a_profile_and_its_failures_are_the_plug_in_paths():
    from quadsim.control.se3 import SE3
    from quadsim.sim.flightlog import Status

    profile = load_profile({"payload": {"mass": 0.003}, "mocap": {"rate": 100}, "estimator": "kalman"})
    plugin = Simulator(open_world(), SimConfig(settle_time=0.0), controller=SE3, profile=profile)
    builtin = Simulator(open_world(), SimConfig(settle_time=0.0), profile=profile)
    a = plugin.run(Hover((0, 0, 1.5), duration=6.0), stop_at_goal=False).log
    b = builtin.run(Hover((0, 0, 1.5), duration=6.0), stop_at_goal=False).log
    assert np.array_equal(a.position, b.position)  # the same law on the same estimate
    assert 1.5 - a.position[-1, 2] == pytest.approx(0.003 * G / (M * KP), rel=0.10)

    class Raises(SE3):
        def update(self, t, state, reference):
            if t > 0.5:
                raise ValueError("boom")
            return super().update(t, state, reference)

    flight = Simulator(open_world(), SimConfig(settle_time=0.0), controller=Raises, profile=profile).run(
        Hover((0, 0, 1.5), duration=2.0), stop_at_goal=False)
    assert flight.status is Status.ERROR and "ValueError: boom" in flight.message


@pytest.mark.parametrize("estimator", ["truth", "kalman", "kalman_imu"])
@pytest.mark.parametrize("architecture", ["onboard", "offboard"])
def test_every_estimator_and_architecture_tracks_a_circle(estimator, architecture):
    from quadsim.planning.trajectory import Circle

    profile = load_profile("lab", {"estimator": estimator, "architecture": architecture, "payload": {"mass": 0.0}})
    sim = Simulator(open_world(), SimConfig(settle_time=0.0), profile=profile)
    flight = sim.run(Circle(center=(0.0, 0.0, 1.5), radius=0.5, speed=1.0, laps=1.0), stop_at_goal=False)
    error = np.linalg.norm(flight.log.position - flight.log.desired_position, axis=1)
    assert len(error) > 1500 and error[len(error) // 2:].mean() < 0.02  # flown to its end, tracked past the start
    estimate_error = np.abs(flight.sensed.estimated_velocity - flight.log.velocity)[500:].mean()
    assert estimate_error == 0.0 if estimator == "truth" else 0 < estimate_error < 0.05



def saturated_fraction(sim, flight) -> float:
    """Fraction of control steps in which some rotor is commanded to its thrust limit."""
    commands = flight.log.rotor_commands
    at_limit = (commands >= sim.vehicle.thrust_max.min()) | (commands <= sim.vehicle.thrust_min.max())
    return float(at_limit.any(axis=1).mean())


def test_the_lab_attitude_loop_reads_the_gyro_of_the_step_it_flies():
    """Regression: the onboard attitude loop read MuJoCo's gyro after mj_step, the previous physics
    step's rate beside the current attitude; those 2 ms left the report's gains so little margin
    that a rotor sat at its limit in 69% of map1's steps. An explicit imu.latency puts it back."""
    import goldens

    world = load_world(goldens.ROOT / "maps" / "map1.json")
    fractions = []
    for latency in (0.0, 0.002):
        sim = Simulator(world, SimConfig(), profile=load_profile("lab", {"imu": {"latency": latency}}))
        flight = sim.run(goldens.planned("map1", 1.5))
        assert flight.status is Status.REACHED_GOAL
        fractions.append(saturated_fraction(sim, flight))
    assert fractions[0] < 0.1 and fractions[1] > 0.5

def test_an_onboard_controller_flies_on_the_vehicles_own_attitude_not_the_mocaps():
    """Onboard, the whole controller runs on the vehicle: position and velocity from the lab's
    filter of its mocap frames, the attitude from the vehicle's own estimate. Flown on the
    mocap's attitude (10-14 ms old here), the attitude loop rang into the rotor limits."""
    import goldens

    world = load_world(goldens.ROOT / "maps" / "map1.json")
    fractions = []
    for latency in (0.004, 0.010):  # the lab's Vicon latency, and a slower link
        sim = Simulator(world, SimConfig(), profile=load_profile("lab", {"architecture": "onboard",
                                                                         "mocap": {"latency": latency}}))
        flight = sim.run(goldens.planned("map1", 1.5))
        assert flight.status is Status.REACHED_GOAL
        fractions.append(saturated_fraction(sim, flight))
    assert max(fractions) < 0.1, fractions
