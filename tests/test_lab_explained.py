"""The report's lab against quadsim's: what explains Table I's x/y errors and Fig. 1's 3.5 s
settling, and what does not. Each test isolates one effect on the lab profile and measures it
independently of quadsim's own metrics code."""

from __future__ import annotations

import numpy as np
import pytest

from quadsim.mission import fly
from quadsim.profiles import load_profile
from quadsim.sim.experiments import HOVER_POINT, step_response
from quadsim.world import load_world

# The report's Table I (mean absolute tracking error, real flights): map -> (position, velocity), x y z.
TABLE_I = {"map1": ((0.0427, 0.0589, 0.1261), (0.0030, 0.0115, 0.0332)),
           "map2": ((0.0073, 0.0122, 0.1192), (0.0007, 0.0077, 0.0339)),
           "map3": ((0.0074, 0.0430, 0.1015), (0.0056, 0.0054, 0.0015))}
LARGE = [("map1", 0), ("map1", 1), ("map3", 1)]  # the x/y errors quadsim's lab misses by 3-5x


def table_i(log) -> tuple[np.ndarray, np.ndarray]:
    return (np.abs(log.position - log.desired_position).mean(0), np.abs(log.velocity - log.desired_velocity).mean(0))


@pytest.fixture(scope="module")
def lab_map1():
    return fly(load_world("map1"), profile=load_profile("lab")).flight.log


def test_the_reports_large_xy_errors_are_static_offsets_not_tracking_lag(lab_map1):
    """A tracking error from any lag or gain (or a clock offset against the reference) moves with
    the vehicle: its velocity error is as large as its position error times the manoeuvres' rate,
    about 1-3 1/s here. The report's large x/y errors have velocity errors 5-15 times smaller
    than that: offsets that hold through the flight."""
    for name, axis in LARGE:
        position, velocity = TABLE_I[name]
        assert velocity[axis] / position[axis] < 0.25
    position, velocity = table_i(lab_map1)
    assert np.all(velocity[:2] / position[:2] > 1.0)  # quadsim's lab: dynamic errors
    t, ref = lab_map1.time, lab_map1.desired_position
    for lag in (0.02, 0.05, 0.1):  # the reference read late by `lag`: a pure clock offset
        late = np.column_stack([np.interp(t - lag, t, ref[:, i]) for i in range(3)])
        v = np.gradient(late, t, axis=0)
        dp = np.abs(late - ref).mean(0)[:2]
        dv = np.abs(v - lab_map1.desired_velocity).mean(0)[:2]
        assert np.all(dv / dp > 0.8)


CANDIDATES = {  # each at the size a Crazyflie lab could plausibly have
    "centre of mass 4 mm off (the 4.6 g payload 32 mm forward)": {"payload": {"offset": [0.032, 0.0, 0.0]}},
    "one rotor 10% weak": {"motors": {"thrust_scale": [0.9, 1.0, 1.0, 1.0]}},
    "mocap at 50 Hz": {"mocap": {"rate": 50}},
    "radio latency 20 ms": {"radio": {"latency": 0.02}},
    "mocap latency 20 ms": {"mocap": {"latency": 0.02}},
    "motor time constant 25 ms": {"motors": {"time_constant": 0.025}},
    "an uncalibrated gyro (the MPU-9250's 5 deg/s zero-rate offset)": {"imu": {"gyro_bias": [0.087, 0.087, 0.0]}},
    "payload 9 g (the feed-forward's mass 30 g)": {"payload": {"mass": 0.009}},
}


@pytest.mark.parametrize("name", CANDIDATES)
def test_no_candidate_of_plausible_size_makes_map1_xy_errors_what_the_lab_saw(lab_map1, name):
    lab = table_i(lab_map1)[0]
    flown = table_i(fly(load_world("map1"), profile=load_profile("lab", CANDIDATES[name])).flight.log)[0]
    real = np.array(TABLE_I["map1"][0])
    assert np.all(flown[:2] < 2.0 * lab[:2])  # at most doubled ...
    assert np.all(real[:2] > 4.0 * lab[:2])  # ... where the lab saw 4-5 times


def test_a_centre_of_mass_offset_big_enough_for_static_xy_errors_wrecks_map2():
    """A static x/y offset needs a steady tilt: a centre of mass ~10 mm off under the report's
    attitude law (no integral). That doubles map1's errors and saturates map2's rotors, where the
    lab flew map2 cleanly with errors like quadsim's."""
    profile = load_profile("lab", {"payload": {"offset": [0.045, 0.045, 0.0]}})  # 10 mm, x and y
    result = fly(load_world("map2"), profile=profile)
    assert not result.ok or result.metrics.rotor_limit_steps > 0.3


def settling_to_final(flight, size: float = 0.5, dwell: float = 5.0, band: float = 0.02):
    """(settling time, s: when z last left band x size about its final value; steady-state
    error, m) of a z step of `size` from HOVER_POINT taken at `dwell` s."""
    after = flight.log.time >= dwell
    t, z = flight.log.time[after] - dwell, flight.log.position[after, 2]
    final = z[t > t[-1] - 0.5].mean()
    outside = np.nonzero(np.abs(z - final) > band * size)[0]
    return float(t[outside[-1]]) if len(outside) else 0.0, float(final - HOVER_POINT[2] - size)


SAGGING = {"battery": {"voltage_start": 4.0, "sag_rate": 0.012, "compensated": False}}


def test_a_sagging_uncompensated_battery_stretches_the_step_as_fig1():
    """Fig. 1: settling ~3.5 s, steady-state error ~0.25 m. The lab profile settles in ~1.6 s
    with 0.12 m; a battery sagging 0.012 V/s from 4.0 V without the firmware's compensation (the
    report: 'when battery levels ... were low ... insufficient power was being sent to motors')
    keeps the thrust falling, so the end creeps and the error grows: both as the figure."""
    settle, error = settling_to_final(step_response("z", 0.5, 5.0, profile=load_profile("lab"))[0])
    assert settle < 2.0 and error == pytest.approx(-0.116, abs=0.01)
    settle, error = settling_to_final(step_response("z", 0.5, 5.0, profile=load_profile("lab", SAGGING))[0])
    assert 2.8 < settle < 4.0 and -0.3 < error < -0.2


@pytest.mark.parametrize("layer", [{"motors": {"time_constant": 0.025}},
                                   {"mocap": {"rate": 50}, "radio": {"latency": 0.02}},
                                   {"payload": {"mass": 0.007}}], ids=["motor 25 ms", "50 Hz, 20 ms radio", "7 g"])
def test_the_other_candidates_leave_the_step_settling_near_one_and_a_half_seconds(layer):
    settle, _ = settling_to_final(step_response("z", 0.5, 5.0, profile=load_profile("lab", layer))[0])
    assert settle < 2.0
