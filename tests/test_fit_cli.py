"""quadsim fit, compare and excite end to end: a map1 flight with hidden parameters fits into a
profile that flies map3 as the hidden one does; compare aligns recordings and cfclient logs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from quadsim.fit import read_log
from quadsim.mission import fly
from quadsim.planning.export import load_crazyflie_csv
from quadsim.profiles import load_profile
from quadsim.record.replay import check_recording
from quadsim.world import load_world

HIDDEN = {"payload": {"mass": 0.0072, "offset": [0.003, -0.005, 0.0]}, "motors": {"time_constant": 0.021},
          "aero": {"k_d": 1.35e-6, "k_z": 9.5e-7}, "mocap": {"latency": 0.006, "position_noise": 0.0003},
          "seed": 7}


@pytest.fixture(scope="module")
def map1_fitted(tmp_path_factory):
    """(hidden profile file, its map1 recording, the fitted profile file, fit's JSON output)."""
    from quadsim.cli import main

    folder = tmp_path_factory.mktemp("fit")
    hidden = folder / "hidden.json"
    hidden.write_text(json.dumps(HIDDEN))
    record, fitted = folder / "map1.rrd", folder / "fitted.json"
    assert main(["fly", "map1", "--profile", "lab", "--profile", str(hidden), "--record", str(record), "--quiet"]) == 0
    return hidden, record, fitted


def test_a_hidden_map1_flight_fits_and_flies_map3_as_the_hidden_profile(map1_fitted, run_cli):
    hidden, record, fitted = map1_fitted
    code, out, err = run_cli("fit", record, "--base", "lab", "-o", fitted, "--json")
    assert code == 0, err
    estimates = json.loads(out)["estimates"]
    profile = json.loads(fitted.read_text())
    assert profile["payload"]["mass"] == pytest.approx(HIDDEN["payload"]["mass"], abs=1e-3)  # within 1 g
    assert profile["motors"]["time_constant"] == pytest.approx(HIDDEN["motors"]["time_constant"], rel=0.2)
    assert profile["aero"]["k_d"] == pytest.approx(HIDDEN["aero"]["k_d"], rel=0.25)
    assert estimates["payload.mass"]["identified"] and estimates["payload.mass"]["sigma"] < 5e-4
    assert profile["architecture"] == "offboard"  # the base's structure stands
    sources = profile["sources"]
    assert "residuals" in sources["payload.mass"] and "map1.rrd" in sources["motors.time_constant"]
    assert sources["motors.thrust_scale"].startswith("not identified")
    world = load_world("map3")
    errors = [fly(world, profile=load_profile(*specs)).metrics
              for specs in (("lab", str(hidden)), (str(fitted),))]
    for name in ("mean_abs_position_error", "mean_abs_velocity_error"):
        np.testing.assert_allclose(getattr(errors[1], name), getattr(errors[0], name), rtol=0.2)


def test_compare_two_recordings_and_a_cfclient_log_of_one(map1_fitted, run_cli, tmp_path):
    from quadsim.fit.cfclient import write_cfclient

    hidden, record, _ = map1_fitted
    code, out, err = run_cli("compare", record, record, "--json")
    assert code == 0, err
    same = json.loads(out)
    assert abs(same["shift"]) < 1e-4 and max(same["position_max"]) < 1e-9
    assert same["tracking_a"]["position"] == pytest.approx(same["tracking_b"]["position"])
    data = read_log(record)
    logs = tmp_path / "log"
    write_cfclient(logs, data, clock_start=10.0)
    png, both = tmp_path / "cmp.png", tmp_path / "both.rrd"
    code, out, err = run_cli("compare", record, logs, "--plot", png, "--record", both, "--json")
    assert code == 0, err
    against = json.loads(out)
    # The Crazyflie's clock starts 10 s before the flight; its stateEstimate, the lab's Kalman filter of
    # 6 ms old mocap frames, trails the true state by about their age, and is within millimetres of it.
    assert 10.0 < against["shift"] < 10.0 + 2 * HIDDEN["mocap"]["latency"]
    assert max(against["position_mean_abs"]) < 0.005
    assert against["tracking_b"] is not None  # ctrltarget.x..z is the reference
    assert png.stat().st_size > 10_000 and check_recording(both)
    code, out, _ = run_cli("compare", record, logs)
    assert code == 0 and "clock shifted by +10.0" in out and "Table I" in out


def test_excite_exports_a_crazyflie_trajectory_and_logs_its_flight(run_cli, tmp_path):
    export, record, logs = tmp_path / "excite.csv", tmp_path / "excite.rrd", tmp_path / "logs"
    code, out, err = run_cli("excite", "--export", export, "--record", record, "--log", logs, "--profile", "lab")
    assert code == 0, err
    assert "hover" in out and "circle" in out
    trajectory = load_crazyflie_csv(export)
    assert trajectory.pieces <= 31 and trajectory.duration == pytest.approx(14.39, abs=0.1)
    assert check_recording(record) and len(list(logs.glob("*.csv"))) == 5
    code, out, err = run_cli("fit", logs, "--base", "lab", "-o", tmp_path / "cf.json")
    assert code == 0 and "100 Hz" in err  # one line: the radio's rate limits the attitude equation
    assert json.loads((tmp_path / "cf.json").read_text())["payload"]["mass"] == pytest.approx(0.0046, abs=3e-4)


@pytest.mark.parametrize("args, says", [
    (["fit", "{log}", "-o", "out.txt"], "-o out.txt: the profile is a JSON file"),
    (["fit", "nothing.rrd", "-o", "{dir}/o.json"], "nothing.rrd: no such file"),
    (["compare", "{log}", "{log}", "--record", "x.txt"], "--record x.txt: the recording file must end in .rrd"),
    (["excite", "--export", "x.json"], "--export x.json: give a file ending in .csv"),
])
def test_bad_input_is_one_line_and_exit_2(map1_fitted, run_cli, tmp_path, args, says):
    _, record, _ = map1_fitted
    args = [a.format(log=record, dir=tmp_path) for a in args]
    code, out, err = run_cli(*args)
    assert code == 2 and says in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("args, target, kind", [
    (["fit", "{log}", "-o", "{target}"], "notes.json", "a profile"),
    (["compare", "{log}", "{log}", "--plot", "{target}"], "notes.png", "a PNG image"),
    (["compare", "{log}", "{log}", "--record", "{target}"], "notes.rrd", "a rerun recording"),
    (["excite", "--export", "{target}"], "notes.csv", "a Crazyflie trajectory CSV"),
])
def test_a_foreign_file_in_the_way_is_left_alone_unless_forced(map1_fitted, run_cli, tmp_path, args, target, kind):
    _, record, _ = map1_fitted
    path = tmp_path / target
    path.write_bytes(b"my notes\n")
    args = [a.format(log=record, target=path) for a in args]
    code, out, err = run_cli(*args)
    assert code == 2 and f"is not {kind}" in err and "--force" in err and len(err.strip().splitlines()) == 1
    assert path.read_bytes() == b"my notes\n"
    code, out, err = run_cli(*args, "--force")
    assert code == 0 and path.read_bytes() != b"my notes\n", err


def test_a_log_without_motors_is_named_and_identifies_nothing(run_cli, tmp_path):
    path = tmp_path / "pose.csv"
    path.write_text("Timestamp,stateEstimate.x,stateEstimate.y,stateEstimate.z,stabilizer.roll,stabilizer.pitch,"
                    "stabilizer.yaw\n" + "".join(f"{t},0,0,1,0,0,0\n" for t in range(0, 5000, 10)))
    code, _, err = run_cli("fit", path, "-o", tmp_path / "o.json")
    assert code == 2 and "no rotor commands" in err and "motor.m1..m4" in err
    assert not (tmp_path / "o.json").exists()
