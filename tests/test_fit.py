"""The fit recovers what quadsim hid: parameter sets drawn at random (seeded), flown on the
excitation trajectory with noise on, identified from what a recording holds and from the
cfclient logs a radio would give; what a flight cannot identify is named, with the manoeuvre."""

from __future__ import annotations

import numpy as np
import pytest

from quadsim.fit import LogError, excitation_trajectory, fit_profile, read_log
from quadsim.fit.cfclient import write_cfclient
from quadsim.fit.identify import MANOEUVRES
from quadsim.fit.logs import flight_data
from quadsim.planning.export import CRAZYFLIE_MAX_PIECES
from quadsim.planning.trajectory import Hover
from quadsim.profiles import load_profile
from quadsim.sim import SimConfig, Simulator, open_world

ORIGIN = (0.0, 0.0, 1.0)
K_D, K_Z = 1.0251e-6, 7.553e-7  # the lab's rotor drag and inflow (RotorPy's Crazyflie)


def hidden_layer(seed: int, battery: str) -> dict:
    """A random vehicle over the lab: payload and its offset, motor lag, rotor drag and inflow,
    mocap latency and noise; battery: "none", "compensated" or "uncompensated" (sagging)."""
    rng = np.random.default_rng(seed)
    layer = {"payload": {"mass": rng.uniform(0.0, 0.010), "offset": [*rng.uniform(-0.01, 0.01, 2), 0.0]},
             "motors": {"time_constant": rng.uniform(0.008, 0.025)},
             "aero": {"k_d": K_D * rng.uniform(0.5, 1.5), "k_z": K_Z * rng.uniform(0.5, 1.5)},
             "mocap": {"latency": 0.002 * int(rng.integers(0, 6)), "position_noise": rng.uniform(1e-4, 1e-3)},
             "seed": seed}
    if battery != "none":
        layer["battery"] = {"voltage_start": rng.uniform(3.95, 4.2), "sag_rate": rng.uniform(0.005, 0.015),
                            "compensated": battery == "compensated"}
    return _floats(layer)


def _floats(x):
    if isinstance(x, dict):
        return {k: _floats(v) for k, v in x.items()}
    if isinstance(x, (list, tuple, np.ndarray)):
        return [_floats(v) for v in x]
    return x if isinstance(x, (bool, int, str)) else float(x)


def fly_excitation(profile):
    trajectory, _ = excitation_trajectory(ORIGIN)
    return Simulator(open_world(center=ORIGIN, half_size=4.0), SimConfig(), None, profile).run(trajectory)


SETS = [(11, "none"), (12, "compensated"), (13, "uncompensated")]


@pytest.fixture(scope="module", params=SETS, ids=lambda s: f"seed {s[0]}, battery {s[1]}")
def hidden(request):
    """(the hidden profile, its flight, the fit of what a recording of it holds)."""
    profile = load_profile("lab", hidden_layer(*request.param))
    flight = fly_excitation(profile)
    return profile, flight, fit_profile([flight_data(flight, profile)], base="lab")


def test_a_recording_gives_back_the_hidden_parameters(hidden):
    profile, _, result = hidden
    e = {k: v.value for k, v in result.estimates.items()}
    assert all(result.estimates[k].identified for k in ("payload.mass", "payload.offset", "motors.time_constant",
                                                        "aero.k_d", "aero.k_z", "mocap.latency",
                                                        "mocap.position_noise"))
    assert e["payload.mass"] == pytest.approx(profile.payload.mass, abs=1e-4)  # 0.1 g
    np.testing.assert_allclose(e["payload.offset"][:2], profile.payload.offset[:2], atol=3e-4)
    assert e["motors.time_constant"] == pytest.approx(profile.motors.time_constant, rel=0.02)
    assert e["aero.k_d"] == pytest.approx(profile.aero.k_d, rel=0.02)
    assert e["aero.k_z"] == pytest.approx(profile.aero.k_z, rel=0.05)
    assert e["mocap.latency"] == pytest.approx(profile.mocap.latency, abs=1e-3)
    assert e["mocap.position_noise"] == pytest.approx(profile.mocap.position_noise, rel=0.06)
    assert e["mocap.rate"] == pytest.approx(100.0)
    if profile.battery.active:
        assert e["battery.voltage_start"] == pytest.approx(profile.battery.voltage_start, abs=1e-6)
        assert e["battery.sag_rate"] == pytest.approx(profile.battery.sag_rate, rel=1e-6)
        assert result.estimates["battery.compensated"].identified
        assert e["battery.compensated"] is profile.battery.compensated
    else:
        assert not result.estimates["battery.compensated"].identified  # the voltage never moved


def test_the_equations_hold_on_quadsims_own_flights(hidden):
    """The fit's model is the simulator's physics: what it leaves is tiny against the signal."""
    _, _, result = hidden
    translational, rotational = result.residuals.values()
    assert translational < 1e-3  # N/kg, against ~10 N/kg of thrust
    assert rotational < 2e-5  # N m, against ~3e-4 N m of commanded moment


def test_a_radio_log_of_the_flight_gives_them_within_its_precision(hidden, tmp_path):
    profile, flight, _ = hidden
    write_cfclient(tmp_path, flight_data(flight, profile), battery=profile.battery,
                   accel_noise=profile.imu.accel_noise, gyro_noise=profile.imu.gyro_noise, seed=profile.seed)
    result = fit_profile([read_log(tmp_path)], base="lab")
    e = {k: v.value for k, v in result.estimates.items()}
    assert any("100 Hz" in line for line in result.problems)  # the attitude equation needs 200 Hz
    assert e["payload.mass"] == pytest.approx(profile.payload.mass, abs=3e-4)
    np.testing.assert_allclose(e["payload.offset"][:2], profile.payload.offset[:2], atol=1e-3)
    assert e["motors.time_constant"] == pytest.approx(profile.motors.time_constant, rel=0.2)
    assert e["aero.k_d"] == pytest.approx(profile.aero.k_d, rel=0.06)
    assert e["aero.k_z"] == pytest.approx(profile.aero.k_z, rel=0.2)
    assert e["mocap.latency"] == pytest.approx(profile.mocap.latency, abs=3e-3)
    assert e["mocap.position_noise"] == pytest.approx(profile.mocap.position_noise, rel=0.1)
    assert not result.estimates["mocap.rate"].identified  # frames as fast as the log


def test_a_hover_identifies_the_payload_but_not_the_drag():
    profile = load_profile("lab", {"payload": {"mass": 0.004}})
    flight = Simulator(open_world(center=ORIGIN), SimConfig(), None, profile).run(Hover(ORIGIN, 4.0))
    result = fit_profile([flight_data(flight, profile)], base="lab")
    assert result.estimates["payload.mass"].identified
    assert result.estimates["payload.mass"].value == pytest.approx(0.004, abs=1e-4)
    for key in ("aero.k_d", "aero.k_z"):
        assert not result.estimates[key].identified
        assert MANOEUVRES[key] in result.estimates[key].how
    assert not result.estimates["aero.body_drag"].identified


def test_the_weighed_mass_parts_thrust_from_mass():
    """A vehicle with 10% weaker rotors flies as a heavier one: from flight alone that is payload;
    with the weighed mass it is the thrust coefficient. Stronger rotors are a lighter vehicle (MuJoCo's
    thrust limit clips the strongest commands of rotors 10% stronger than the model: a few parts in
    1000 of the fit)."""
    trajectory, _ = excitation_trajectory(ORIGIN)
    for scale, rtol in ((0.9, 1e-3), (1.1, 6e-3)):
        profile = load_profile("lab", {"payload": {"mass": 0.0}, "motors": {"thrust_scale": [scale] * 4}})
        flight = Simulator(open_world(center=ORIGIN, half_size=4.0), SimConfig(), None, profile).run(trajectory)
        data = flight_data(flight, profile)
        weighed = fit_profile([data], base="lab", mass=0.030).estimates
        assert weighed["motors.thrust_scale"].identified
        np.testing.assert_allclose(weighed["motors.thrust_scale"].value, scale, rtol=rtol)
        assert weighed["payload.mass"].value == pytest.approx(0.0, abs=1e-6)
        alone = fit_profile([data], base="lab").estimates
        if scale < 1:
            assert not alone["motors.thrust_scale"].identified
            assert alone["payload.mass"].value == pytest.approx(0.030 / scale - 0.030, rel=1e-3)
        else:  # lighter than the model: no payload, more thrust a command
            assert alone["payload.mass"].value == 0.0
            np.testing.assert_allclose(alone["motors.thrust_scale"].value, scale, rtol=rtol)


def test_logs_without_rotor_commands_name_what_is_missing(hidden):
    profile, flight, _ = hidden
    from dataclasses import replace

    data = replace(flight_data(flight, profile), rotor_commands=None)
    result = fit_profile([data], base="lab")
    assert any("no rotor commands" in line and "motor.m1..m4" in line for line in result.problems)
    assert result.estimates["mocap.latency"].identified and not result.estimates["payload.mass"].identified
    with pytest.raises(LogError, match="too short to fit|identify nothing|no rotor commands"):
        fit_profile([replace(data, mocap_position=None, battery=None)], base="lab")


def test_the_excitation_fits_a_crazyflie_and_starts_and_ends_at_rest():
    trajectory, parts = excitation_trajectory(ORIGIN)
    assert trajectory.pieces <= CRAZYFLIE_MAX_PIECES
    assert [p.name for p in parts] == ["hover", "vertical steps", "lateral steps", "circle", "settle"]
    ends = trajectory.sample(np.array([0.0, trajectory.duration]))
    np.testing.assert_allclose(ends.position, [ORIGIN, ORIGIN], atol=1e-9)
    np.testing.assert_allclose(ends.velocity, 0.0, atol=1e-9)
    t = np.linspace(0.0, trajectory.duration, 4000)
    samples = trajectory.sample(t)
    assert 1.4 < np.linalg.norm(samples.velocity[:, :2], axis=1).max() < 1.7  # rotor drag needs speed
    assert np.abs(samples.velocity[:, 2]).max() > 0.5  # inflow needs climbs
    assert np.linalg.norm(samples.acceleration, axis=1).max() < 6.0  # within a Crazyflie's thrust
