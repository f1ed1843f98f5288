"""The commander: a lab script with cflib's high-level commander methods flies map1's exported
trajectory in simulated time; the firmware planner's semantics against independent numbers."""

import json
import time

import numpy as np
import pytest

from quadsim.commander import SimCrazyflie, run_script
from quadsim.commander.planner import FLYING, IDLE, Planner, at_rest, no_jerk_piece
from quadsim.planning.export import load_crazyflie_csv
from quadsim.planning.polynomial import PiecewisePolynomial
from quadsim.world import load_world

LAB_SCRIPT = '''
import time


def main(cf):
    commander = cf.high_level_commander
    commander.takeoff(1.0, 2.0)
    time.sleep(3.0)
    duration = cf.upload_trajectory(1, {csv!r})
    commander.start_trajectory(1, time_scale=1.0, relative=False, reversed=False)
    time.sleep(duration + 1.0)
    commander.land(0.0, 2.0)
    time.sleep(3.0)
    commander.stop()
'''


@pytest.fixture
def map1_csv(tmp_path, run_cli):
    csv = tmp_path / "map1.csv"
    code, _, err = run_cli("plan", "map1", "--export", csv)
    assert code == 0, err
    return csv


def test_lab_script_flies_map1_exported_trajectory_and_lands_at_the_goal(tmp_path, map1_csv, run_cli):
    script = tmp_path / "lab.py"
    script.write_text(LAB_SCRIPT.format(csv=str(map1_csv)))
    code, out, err = run_cli("run", script, "--map", "map1", "--json")
    assert code == 0, err
    result = json.loads(out)
    goal = load_world("map1").goal
    assert result["status"] == "reached_goal" and result["collided_with"] is None
    np.testing.assert_allclose(result["final_position"][:2], goal[:2], atol=0.02)
    assert result["final_position"][2] < 0.02  # landed on the floor below the goal
    duration = load_crazyflie_csv(map1_csv).duration
    assert result["flight_time"] == pytest.approx(3.0 + duration + 1.0 + 3.0, abs=0.01)  # the sleeps, simulated
    assert result["wall_time"] < result["flight_time"]
    code, out, _ = run_cli("fly", "map1", "--json")
    assert set(result) == set(json.loads(out)) | {"script", "final_position"}  # what fly --json prints, and more

    cf, flight, _ = run_script(script, load_world("map1"))
    log = flight.log
    assert log.position[0, 2] < 0.02 and log.position[:, 2].max() > 0.95  # took off from the floor
    k = int(round((3.0 + duration / 2) / cf.dt))  # halfway along the trajectory: it tracks the CSV
    csv_point = load_crazyflie_csv(map1_csv).evaluate(np.array([log.time[k] - 3.0]))[0, :3]
    np.testing.assert_allclose(log.desired_position[k], csv_point, atol=1e-9)
    np.testing.assert_allclose(log.position[k], csv_point, atol=0.02)
    assert cf.planner.state == IDLE and np.all(log.rotor_commands[-10:] == 0)  # motors off after landing


def test_no_jerk_piece_meets_its_ends():
    start = at_rest([0.0, 0.0, 0.0], 0.0)
    start = type(start)(start.position, np.array([1.0, 0.0, -0.5]), np.array([0.0, 2.0, 0.0]), np.zeros(3), 0.3, 0.1)
    piece = no_jerk_piece(2.0, start, [1.0, 2.0, 3.0], -0.2)
    at = lambda t, k: piece.evaluate(np.array([t]), k)[0]  # noqa: E731
    np.testing.assert_allclose(at(0, 0), [0, 0, 0, 0.3], atol=1e-12)
    np.testing.assert_allclose(at(0, 1), [1, 0, -0.5, 0.1], atol=1e-12)
    np.testing.assert_allclose(at(0, 2), [0, 2, 0, 0], atol=1e-12)
    np.testing.assert_allclose(at(0, 3), 0, atol=1e-12)
    np.testing.assert_allclose(at(2, 0), [1, 2, 3, -0.2], atol=1e-12)
    for k in (1, 2, 3):
        np.testing.assert_allclose(at(2, k), 0, atol=1e-9)


def test_start_trajectory_time_scale_reversed_and_relative():
    line = PiecewisePolynomial(np.array([2.0]), np.zeros((1, 8, 4)))
    line.coefficients[0, 0, :3] = [1.0, 0.0, 1.0]
    line.coefficients[0, 1, 0] = 0.5  # x = 1 + 0.5 t for 2 s
    p = Planner()
    here = at_rest([5.0, 5.0, 2.0], 0.0)
    p.start_trajectory(line, here, t=10.0, time_scale=2.0)
    sp = p.setpoint(12.0)  # half way at half speed
    np.testing.assert_allclose(sp.position, [1.5, 0, 1]) and np.testing.assert_allclose(sp.velocity, [0.25, 0, 0])
    np.testing.assert_allclose(p.setpoint(20.0).position, [2, 0, 1])  # over: holds its end at rest
    assert np.all(p.setpoint(20.0).velocity == 0)
    p.start_trajectory(line, here, t=0.0, reversed=True)
    np.testing.assert_allclose(p.setpoint(0.0).position, [2, 0, 1])
    np.testing.assert_allclose(p.setpoint(1.0).velocity, [-0.5, 0, 0])
    p.start_trajectory(line, here, t=0.0, relative=True)
    np.testing.assert_allclose(p.setpoint(0.0).position, [5, 5, 2])
    np.testing.assert_allclose(p.setpoint(2.0).position, [6, 5, 2])


def test_takeoff_only_from_idle_and_landing_ends_idle():
    p = Planner()
    ground = at_rest([1.0, 1.0, 0.0], 0.0)
    assert p.takeoff(ground, 1.0, 0.0, 2.0, t=0.0) == 0 and p.state == FLYING
    np.testing.assert_allclose(p.setpoint(2.0).position, [1, 1, 1])
    assert p.takeoff(ground, 2.0, 0.0, 2.0, t=2.0) == 1  # refused while flying
    p.land(p.setpoint(3.0), 0.0, 0.0, 1.0, t=3.0)
    assert p.setpoint(3.5) is not None and p.setpoint(4.0) is None and p.state == IDLE


def test_go_to_relative_and_into_a_block_ends_as_a_collision():
    cf = SimCrazyflie(load_world("map1"))
    hl = cf.high_level_commander
    hl.takeoff(1.0, 1.5)
    cf.sleep(2.0)
    hl.go_to(0.5, 0.0, 0.0, 0.0, 1.0, relative=True)
    cf.sleep(1.5)
    np.testing.assert_allclose(cf.data.qpos[0:3], [1.1, 0.6, 1.0], atol=0.01)
    hl.go_to(4.0, 0.6, 1.0, 0.0, 2.0)  # straight through map1's first wall
    cf.sleep(3.0)
    flight = cf.flight()
    assert flight.status == "collision" and flight.collided_with.startswith("block_")
    assert flight.end_time < 6.5


def test_time_sleep_is_simulated_unless_realtime(tmp_path):
    script = tmp_path / "wait.py"
    script.write_text("import time\n\ndef main(cf):\n    time.sleep(0.4)\n")
    cf, flight, wall = run_script(script, load_world("map1"))
    assert cf.time == pytest.approx(0.4) and flight.status == "timeout"  # on the floor at the start
    start = time.perf_counter()
    cf, _, _ = run_script(script, load_world("map1"), realtime=True)
    assert time.perf_counter() - start >= 0.39 and cf.time == pytest.approx(0.4)


def test_bad_scripts_are_one_line(tmp_path, run_cli):
    nomain = tmp_path / "nomain.py"
    nomain.write_text("x = 1\n")
    code, out, err = run_cli("run", nomain, "--map", "map1")
    assert code == 2 and err.strip() == f"error: {nomain}: defines no main(cf); the simulator calls main(cf) " \
                                         "with the Crazyflie"
    raising = tmp_path / "raising.py"
    raising.write_text("def main(cf):\n    cf.high_level_commander.start_trajectory(7)\n")
    code, out, err = run_cli("run", raising, "--map", "map1", "--json")
    result = json.loads(out)
    assert code == 1 and result["status"] == "error"
    assert "trajectory 7 is not defined" in result["message"] and "raising.py:2" in result["message"]


def test_the_reference_lab_script_runs(tmp_path, monkeypatch, run_cli):
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "commander.md").read_text()
    script = text.split("```python\n", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(tmp_path)
    assert run_cli("plan", "map1", "--export", "map1.csv")[0] == 0
    (tmp_path / "lab.py").write_text(script)
    code, out, err = run_cli("run", "lab.py", "--map", "map1", "--json")
    assert code == 0 and json.loads(out)["status"] == "reached_goal", err
