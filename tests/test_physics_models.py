"""The physics and sensing models on their own, against numbers computed independently."""

import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from quadsim.physics.actuation import Motors, add_payload, battery_factor
from quadsim.physics.aero import GROUND_EFFECT_MAX_GAIN, aero_wrench, ground_effect_gain
from quadsim.physics.wind import dryden_series, gust_series, in_zones, wind_series
from quadsim.profiles.schema import Battery, Dryden, Gusts
from quadsim.profiles.schema import Motors as MotorsProfile
from quadsim.profiles.schema import Payload, Wind
from quadsim.sim import open_world
from quadsim.world.scene import build_spec
from quadsim.world.vehicle import vehicle_from_model

FIXTURE = Path(__file__).parent / "data" / "rotorpy_aero.json"


def _ours(case):
    return np.array(aero_wrench(case["rotation"], case["velocity"], case["wind"], case["body_rates"],
                                [tuple(r) for r in case["rotor_positions"]], case["rotor_speeds"],
                                case["k_d"], case["k_z"], case["body_drag"]))


def test_rotor_and_body_drag_equal_rotorpys_multirotor():
    """tests/data/rotorpy_aero.json: RotorPy 3.0's own numbers (benchmarks/rotorpy_aero_fixture.py)."""
    data = json.loads(FIXTURE.read_text())
    assert data["rotorpy"].startswith("3.")
    for case in data["cases"]:
        ref = np.array(case["force"] + case["moment"])
        np.testing.assert_allclose(_ours(case), ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_rotor_drag_equals_rotorpy_live():
    """The same comparison against an installed RotorPy (the `bench` extra)."""
    pytest.importorskip("rotorpy")
    from rotorpy.vehicles.crazyflie_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(3)
    on, off = Multirotor(quad_params, aero=True), Multirotor(quad_params, aero=False)
    for _ in range(20):
        R = Rotation.random(random_state=rng).as_matrix()
        v, wind, w, speeds = rng.normal(0, 3, 3), rng.normal(0, 3, 3), rng.normal(0, 5, 3), rng.uniform(0, 2500, 4)
        f1, m1 = on.compute_body_wrench(w, speeds, R.T @ (v - wind))
        f0, m0 = off.compute_body_wrench(w, speeds, R.T @ (v - wind))
        ref = np.concatenate([f1 - f0, m1 - m0])
        case = dict(rotation=R.flatten().tolist(), velocity=v, wind=wind, body_rates=w, rotor_speeds=speeds,
                    rotor_positions=on.rotor_geometry, k_d=on.k_d, k_z=on.k_z, body_drag=(0.0, 0.0, 0.0))
        np.testing.assert_allclose(_ours(case), ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_rotor_drag_in_a_steady_wind_at_hover_is_4_k_d_omega_w_downwind():
    k_d, omega, w = 1.0251e-6, 1788.0, 2.0
    rotors = [(0.0325, -0.0325, 0.0), (-0.0325, -0.0325, 0.0), (-0.0325, 0.0325, 0.0), (0.0325, 0.0325, 0.0)]
    f = aero_wrench((1, 0, 0, 0, 1, 0, 0, 0, 1), (0, 0, 0), (w, 0, 0), (0, 0, 0), rotors, (omega,) * 4,
                    k_d, 7.553e-7, (0, 0, 0))
    assert f[0] == pytest.approx(4 * k_d * omega * w, rel=1e-12)
    assert f[1:] == pytest.approx((0, 0, 0, 0, 0), abs=1e-15)


def test_ground_effect_follows_gym_pybullet_drones():
    r, c = 0.0231348, 11.36859
    # gym-pybullet-drones: GND_EFF_H_CLIP = 0.25 R sqrt(15 rpm^2 kf C / MAX_THRUST), MAX_THRUST = 4 kf rpm^2
    kf, rpm = 3.16e-10, 21702.0
    h_clip = 0.25 * r * math.sqrt(15 * rpm**2 * kf * c / (4 * kf * rpm**2))
    for h in (h_clip * 1.01, 0.05, 0.1, 1.0):
        assert ground_effect_gain(h, r, c) == pytest.approx(c * (r / (4 * h)) ** 2, rel=1e-12)
    assert ground_effect_gain(h_clip / 2, r, c) == pytest.approx(GROUND_EFFECT_MAX_GAIN)
    assert ground_effect_gain(0.05, r, c) > ground_effect_gain(0.1, r, c) > ground_effect_gain(1.0, r, c) > 0



def test_the_loops_ground_effect_is_each_rotors_gain_times_its_thrust_at_its_hub():
    from scipy.spatial.transform import Rotation

    from quadsim.physics.aero import add_ground_effect

    r, c, floor = 0.0231348, 11.36859, 0.1
    h_clip = 0.25 * r * math.sqrt(c / GROUND_EFFECT_MAX_GAIN)
    rotors = ((0.0325, -0.0325, 0.004), (-0.0325, -0.0325, 0.0), (-0.0325, 0.0325, -0.002), (0.0325, 0.0325, 0.0))
    rng = np.random.default_rng(6)
    for z in (floor + 0.005, floor + 0.02, floor + 0.3):
        R = Rotation.from_rotvec(rng.normal(0, 0.3, 3)).as_matrix()
        thrusts = rng.uniform(0.02, 0.14, 4)
        hubs = z + R[2] @ np.array(rotors).T - floor  # each hub's height above the floor
        extra = thrusts * [ground_effect_gain(h, r, c) for h in hubs]
        want = (1.0 + extra.sum(), 2.0 + extra @ [p[1] for p in rotors], 3.0 - extra @ [p[0] for p in rotors])
        got = add_ground_effect(1.0, 2.0, 3.0, *R[2], z, thrusts.tolist(), rotors, floor, c * r * r / 16, h_clip)
        np.testing.assert_allclose(got, want, rtol=1e-12)

def test_dryden_turbulence_has_its_intensity_and_correlation_time():
    d = Dryden(intensity=(0.5, 0.3, 0.2), length_scale=(4.0, 4.0, 1.0), airspeed=2.0)
    dt, n = 0.01, 200_000
    x = dryden_series(d, (0.0, 0.0, 0.0), n, dt, np.random.default_rng(1))
    np.testing.assert_allclose(x.std(axis=0), d.intensity, rtol=0.06)
    # u is first order with T = L/V = 2 s: its autocorrelation at lag T is 1/e.
    u, lag = x[:, 0] - x[:, 0].mean(), int(2.0 / dt)
    rho = (u[:-lag] @ u[lag:]) / (u @ u)
    assert rho == pytest.approx(math.exp(-1), abs=0.06)
    once = dryden_series(d, (0.0, 0.0, 0.0), 1000, dt, np.random.default_rng(1))
    np.testing.assert_array_equal(dryden_series(d, (0.0, 0.0, 0.0), 1000, dt, np.random.default_rng(1)), once)
    assert not np.array_equal(dryden_series(d, (0.0, 0.0, 0.0), 1000, dt, np.random.default_rng(2)), once)


def test_dryden_u_axis_follows_the_steady_wind():
    d = Dryden(intensity=(0.5, 0.0, 0.0), length_scale=(4.0, 4.0, 1.0))
    x = dryden_series(d, (0.0, 3.0, 0.0), 1000, 0.01, np.random.default_rng(2))
    assert np.abs(x[:, 0]).max() < 1e-12 and np.abs(x[:, 1]).max() > 0.1


def test_gusts_are_one_cosine_pulses_at_the_given_rate():
    g, dt = Gusts(speed=1.5, duration=1.0, rate=0.05), 0.01
    x = gust_series(g, 1_000_000, dt, np.random.default_rng(4))  # 10000 s
    assert np.all(x[:, 2] == 0)
    speed = np.hypot(x[:, 0], x[:, 1])
    edges = np.flatnonzero(np.diff((speed > 0).astype(int)))
    runs = list(zip(edges[0::2] + 1, edges[1::2] + 1))
    assert len(runs) == pytest.approx(g.rate * 10_000, rel=0.15)
    single = [speed[a:b].max() for a, b in runs if (b - a) * dt <= g.duration + dt]
    assert len(single) > 0.8 * len(runs)
    peaked = [p for p in single if 0.999 * g.speed <= p <= g.speed]  # the rest: two gusts in one run
    assert len(peaked) > 0.95 * len(single)


def test_wind_series_and_zones():
    w = Wind(steady=(2.0, 0.0, 0.0))
    np.testing.assert_array_equal(wind_series(w, 5, 0.002, np.random.default_rng(0)), [[2.0, 0.0, 0.0]] * 5)
    zones = ((0, 1, 0, 1, 0, 1),)
    assert in_zones((), 5, 5, 5) and in_zones(zones, 0.5, 0.5, 0.5) and not in_zones(zones, 1.5, 0.5, 0.5)


def test_battery_factor_is_the_voltage_ratio_squared():
    b = Battery(voltage_full=4.2, voltage_start=3.5, sag_rate=0.01)
    assert battery_factor(b, 0.0) == pytest.approx((3.5 / 4.2) ** 2)
    assert battery_factor(b, 20.0) == pytest.approx((3.3 / 4.2) ** 2)
    assert battery_factor(b, 1000.0) == 0.0


def test_motors_delay_scale_battery_and_noise():
    model = build_spec(open_world()).compile()
    vehicle = vehicle_from_model(model)
    hover, dt = vehicle.hover_thrust, 0.002
    m = Motors(MotorsProfile(delay=0.004, thrust_scale=(1, 1, 1, 0.5)), Battery(), vehicle, dt, 10,
               np.random.default_rng(0))
    out = [m.command(k, (0.01 * k,) * 4) for k in range(5)]
    assert out[0] == out[1] == (hover, hover, hover, 0.5 * hover)           # two steps of dead time
    assert out[4] == pytest.approx((0.02, 0.02, 0.02, 0.01))
    weak = Battery(voltage_start=3.0)
    f = battery_factor(weak, 0.0)
    m = Motors(MotorsProfile(), weak, vehicle, dt, 10, np.random.default_rng(0))
    assert m.command(0, (0.1,) * 4) == pytest.approx((0.1 * f,) * 4)
    m = Motors(MotorsProfile(), Battery(voltage_start=3.0, compensated=True), vehicle, dt, 10, np.random.default_rng(0))
    assert m.command(0, (0.05, 0.1, 0.05, 0.1)) == pytest.approx((0.05, vehicle.thrust_max[1] * f, 0.05, vehicle.thrust_max[3] * f))
    m = Motors(MotorsProfile(noise_std=20.0), Battery(), vehicle, dt, 20_000, np.random.default_rng(0))
    speeds = np.sqrt(np.array([m.command(k, (hover,) * 4) for k in range(20_000)]) / vehicle.k_thrust)
    assert speeds.std() == pytest.approx(20.0, rel=0.05)
    assert speeds.mean() == pytest.approx(math.sqrt(hover / vehicle.k_thrust), abs=1.0)


def test_payload_is_mass_the_vehicle_does_not_count():
    payload = Payload(mass=0.005, offset=(0.01, -0.02, -0.015))
    spec = build_spec(open_world())
    add_payload(spec, payload)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    body = model.body("quad").id
    assert model.body_subtreemass[body] == pytest.approx(0.035)
    np.testing.assert_allclose(data.subtree_com[body] - data.xpos[body], np.array(payload.offset) * 0.005 / 0.035,
                               atol=1e-12)
    assert vehicle_from_model(build_spec(open_world()).compile()).mass == pytest.approx(0.030)
