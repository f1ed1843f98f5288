"""Flight logs in, FlightData out: recordings hold what the fit needs and read back as the flight
was, cfclient CSV files round-trip at a radio's rates and precision, bad logs are one line."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from quadsim.fit import LogError, read_log
from quadsim.fit.cfclient import (BLOCKS, MAX_BLOCK_BYTES, MIN_PERIOD, TYPE_BYTES, motor_pwm, motor_thrust,
                                  read_cfclient, write_cfclient)
from quadsim.fit.logs import flight_data
from quadsim.planning.trajectory import Circle
from quadsim.profiles import load_profile
from quadsim.record.recording import record_flight
from quadsim.sim import SimConfig, Simulator, open_world

CLOCK_START = 10.0  # s, write_cfclient's default: the Crazyflie's clock at the flight's start
PROFILE = {"battery": {"voltage_start": 4.1, "sag_rate": 0.02}, "mocap": {"latency": 0.004}, "seed": 5}


@pytest.fixture(scope="module")
def flown():
    """A profiled 3 s circle: (world, flight, profile)."""
    profile = load_profile("lab", PROFILE)
    world = open_world(center=(0.0, 0.0, 1.0), half_size=3.0)
    flight = Simulator(world, SimConfig(settle_time=0.0), None, profile).run(
        Circle(center=(0.0, 0.0, 1.0), radius=0.5, speed=1.0, laps=0.5), stop_at_goal=False)
    return world, flight, profile


def test_a_recording_reads_back_as_the_flight_was(flown, tmp_path):
    world, flight, profile = flown
    path = record_flight(tmp_path / "f.rrd", world, flight)
    data, expected = read_log(path), flight_data(flight, profile)
    assert data.truth and data.steps and len(data) == len(flight.log)
    np.testing.assert_allclose(data.time, expected.time, atol=1e-9)  # whole nanoseconds
    np.testing.assert_array_equal(data.position, expected.position)  # float64 scalars
    np.testing.assert_array_equal(data.rotor_commands, expected.rotor_commands)
    np.testing.assert_array_equal(data.desired_position, expected.desired_position)
    np.testing.assert_allclose(data.battery, 4.1 - 0.02 * flight.log.time)
    np.testing.assert_allclose(np.abs(np.sum(data.attitude * expected.attitude, axis=1)), 1.0, atol=1e-6)  # float32
    seen = np.isfinite(expected.mocap_position).all(axis=1)
    assert not seen[:2].any() and seen[2:].all()  # 4 ms: the first frame arrives at the third step
    np.testing.assert_allclose(data.mocap_position[seen], expected.mocap_position[seen], atol=1e-6)


def test_a_cfclient_log_round_trips_at_a_radios_rate(flown, tmp_path):
    world, flight, profile = flown
    data = flight_data(flight, profile)
    files = write_cfclient(tmp_path / "log", data, battery=profile.battery)
    assert sorted(f.stem.split("-")[0] for f in files) == sorted(BLOCKS)
    for variables in BLOCKS.values():
        assert sum(TYPE_BYTES[kind] for _, kind in variables) <= MAX_BLOCK_BYTES
    stamps = [int(line.split(",")[0]) for line in files[0].read_text().splitlines()[1:]]
    assert set(np.diff(stamps)) == {round(MIN_PERIOD * 1000)}  # every 10 ms, on the Crazyflie's clock
    back = read_cfclient(tmp_path / "log")
    assert back.period == pytest.approx(MIN_PERIOD) and back.battery_in_commands
    k = np.rint((back.time - CLOCK_START) / data.period).astype(int)  # the flight's rows at the log's times
    # The attitude block carries the motors: its samples are the rows, so they come back as logged,
    # what the uncompensated battery let the commands deliver.
    delivered = data.rotor_commands[k] * ((4.1 - 0.02 * data.time[k]) / 4.2)[:, None] ** 2
    np.testing.assert_allclose(back.rotor_commands, delivered, atol=2e-5)  # PWM steps
    np.testing.assert_allclose(back.battery, data.battery[k], atol=1e-6)
    relative = Rotation.from_quat(back.attitude[:, [1, 2, 3, 0]]).inv() * Rotation.from_quat(
        data.attitude[k][:, [1, 2, 3, 0]])
    assert relative.magnitude().max() < 1e-5  # the pitch came back un-inverted
    np.testing.assert_allclose(back.estimated_position, data.estimated_position[k], atol=0.02)  # 2 ms apart
    assert back.position_source.startswith("the onboard estimate")


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, 0.14375), st.floats(3.0, 4.2))
def test_pwm_and_thrust_are_the_firmwares_curve_both_ways(thrust, vbat):
    pwm = motor_pwm(thrust, vbat)
    assert 0 <= pwm <= 65535 and float(pwm).is_integer()
    if pwm < 65535:  # below full duty the PWM holds the thrust to a PWM step (steeper near full duty)
        step = motor_thrust(pwm + 1, vbat) - motor_thrust(pwm, vbat)
        assert step >= 0  # the curve rises with PWM (flat below the motors' dead band)
        assert abs(motor_thrust(pwm, vbat) - thrust) <= max(step, 1e-12)


@pytest.mark.parametrize("grams, pwm, supply", [(4.8, 0.1225, 3.95), (24.4, 0.5, 3.71), (41.7, 0.75, 3.56),
                                                (57.9, 0.9375, 3.30)])
def test_the_curve_is_motors_c_table(grams, pwm, supply):
    # Rows of the table in motors.c: the four motors' thrust at a PWM fraction on a supply voltage.
    assert 4 * motor_thrust(pwm * 65535, supply) / 9.81e-3 == pytest.approx(grams, rel=0.05)


def test_a_gap_the_radio_lost_is_not_covered(flown, tmp_path):
    _, flight, profile = flown
    write_cfclient(tmp_path / "log", flight_data(flight, profile), battery=profile.battery)
    for path in (tmp_path / "log").glob("pose-*.csv"):
        lines = path.read_text().splitlines()
        path.write_text("\n".join(lines[:101] + lines[131:]) + "\n")  # 30 packets, 0.3 s, lost
    back = read_cfclient(tmp_path / "log")
    assert 25 <= (~back.valid).sum() <= 32 and back.valid[:90].all()


@pytest.mark.parametrize("content, says", [
    ("time,stateEstimate.x\n1,2\n", "the first column of its header must be Timestamp"),
    ("Timestamp,stateEstimate.x\n1,a\n2,b\n", "not a table of numbers"),
    ("Timestamp,stateEstimate.x\n1,2\n", "holds 1 samples"),
    ("Timestamp,pm.vbat\n10,4\n20,4\n30,4\n", "no position: log stateEstimate.x"),
    ("Timestamp,stateEstimate.x,stateEstimate.y,stateEstimate.z\n10,0,0,1\n20,0,0,1\n30,0,0,1\n",
     "no attitude: log stabilizer.roll"),
])
def test_a_bad_cfclient_log_is_one_line_naming_the_file(tmp_path, content, says):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(LogError, match=says) as e:
        read_log(path)
    assert str(path) in str(e.value) and "\n" not in str(e.value)


def test_logs_that_are_not_logs(tmp_path):
    with pytest.raises(LogError, match="no such file"):
        read_log(tmp_path / "none.rrd")
    (tmp_path / "a.txt").write_text("x")
    with pytest.raises(LogError, match="not a flight log"):
        read_log(tmp_path / "a.txt")
    (tmp_path / "empty").mkdir()
    with pytest.raises(LogError, match="holds no .csv files"):
        read_log(tmp_path / "empty")
    (tmp_path / "b.rrd").write_bytes(b"not rerun")
    with pytest.raises(LogError, match="not a rerun recording"):
        read_log(tmp_path / "b.rrd")


def test_blocks_of_different_flights_do_not_merge(tmp_path):
    head = "Timestamp,stateEstimate.x,stateEstimate.y,stateEstimate.z\n"
    (tmp_path / "a.csv").write_text(head + "".join(f"{t},0,0,1\n" for t in range(0, 1000, 10)))
    (tmp_path / "b.csv").write_text("Timestamp,stabilizer.roll,stabilizer.pitch,stabilizer.yaw\n"
                                    + "".join(f"{t},0,0,0\n" for t in range(5000, 6000, 10)))
    with pytest.raises(LogError, match="share only 0.000 s of the Crazyflie's clock"):
        read_log(tmp_path)


def test_a_log_block_over_26_bytes_is_refused(flown, tmp_path):
    _, flight, profile = flown
    with pytest.raises(LogError, match="log block big: 28 bytes of variables; a block holds at most 26"):
        write_cfclient(tmp_path, flight_data(flight, profile), blocks={"big": [("stateEstimate.x", "float")] * 7})
    assert math.isclose(MIN_PERIOD, 0.01)
