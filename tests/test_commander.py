"""The commander: a lab script with cflib's high-level commander methods flies map1's exported
trajectory in simulated time; the firmware planner's semantics against independent numbers."""

import json
import math
import time

import numpy as np
import pytest

from quadsim.commander import SimCrazyflie, run_script
from quadsim.commander.crazyflie import TOUCHDOWN_DROP
from quadsim.commander.planner import FLYING, IDLE, Planner, at_rest, no_jerk_piece
from quadsim.planning.export import load_crazyflie_csv
from quadsim.planning.polynomial import PiecewisePolynomial
from quadsim.profiles import load_profile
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
    assert code == 2 and err.strip() == f"error: {nomain}: defines no main(cf) and opens no SyncCrazyflie link; " \
                                         "the simulator calls main(cf) with the Crazyflie"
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


def _script(tmp_path, body: str, name: str = "lab.py"):
    path = tmp_path / name
    path.write_text("import time\n\n\ndef main(cf):\n    hl = cf.high_level_commander\n" +
                    "".join(f"    {line}\n" for line in body.strip().splitlines()))
    return path


def test_a_sleep_past_the_time_limit_is_refused_before_it_is_flown(tmp_path, run_cli):
    script = _script(tmp_path, "hl.takeoff(1.0, 2.0)\ntime.sleep(1.0)\ntime.sleep(1e9)")
    start = time.perf_counter()
    code, out, err = run_cli("run", script, "--map", "map1")
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert f"error: {script}:8: time.sleep(1000000000.0) would take the flight to 1e+09 s" in err
    assert "--max-time" in err and time.perf_counter() - start < 30  # refused, not flown (it grew to 1.6 GB)
    forever = _script(tmp_path, "while True:\n    time.sleep(0.5)")  # a loop's sleeps count in all
    code, _, err = run_cli("run", forever, "--map", "map1", "--max-time", "3")
    assert code == 2 and "past the 3 s it may last" in err
    code, _, err = run_cli("run", forever, "--map", "map1", "--max-time", "601")
    assert code == 2 and "more than the 600 s one flight may" in err


def test_sleep_refuses_what_python_refuses(tmp_path):
    world = load_world("map1")
    for arg, error in (("-1", ValueError), ("float('nan')", ValueError), ("'1'", TypeError)):
        with pytest.raises(error) as python:
            time.sleep(eval(arg))
        cf, flight, _ = run_script(_script(tmp_path, f"time.sleep({arg})"), world)
        assert flight.status == "error" and f"{error.__name__}: {python.value} (at lab.py:6)" in flight.message


def test_a_missing_script_is_no_such_file(run_cli, tmp_path):
    code, _, err = run_cli("run", tmp_path / "nosuch.py", "--map", "map1")
    assert code == 2 and err.strip() == f"error: {tmp_path / 'nosuch.py'}: no such file; pass the lab script SCRIPT.py"
    (tmp_path / "notes.txt").write_text("x")
    code, _, err = run_cli("run", tmp_path / "notes.txt", "--map", "map1")
    assert code == 2 and "not a Python file" in err


def test_run_takes_a_profile_and_a_controller(tmp_path, map1_csv, run_cli):
    script = tmp_path / "lab.py"
    script.write_text(LAB_SCRIPT.format(csv=str(map1_csv)))
    ideal = json.loads(run_cli("run", script, "--map", "map1", "--json")[1])
    code, out, err = run_cli("run", script, "--map", "map1", "--json", "--profile", "lab", "--controller", "mellinger")
    lab = json.loads(out)
    assert code == 0 and lab["status"] == "reached_goal" and lab["controller"] == "mellinger", err
    # the lab's unmodelled 4.6 g payload sags the hover (its Table I z errors), the ideal world's does not
    assert lab["mean_abs_position_error"][2] > 5 * ideal["mean_abs_position_error"][2]
    cf, flight, _ = run_script(script, load_world("map1"), profile=load_profile("lab"))
    assert flight.sensed is not None and np.isfinite(flight.sensed.mocap_position[-1]).all()  # the lab's mocap flew


@pytest.mark.parametrize("height, landed", [(0.0, True), (0.05, True), (0.08, False), (0.3, False)])
def test_a_low_slow_touchdown_is_a_landing_a_drop_a_collision(tmp_path, height, landed):
    script = _script(tmp_path, f"hl.takeoff(0.5, 1.0)\ntime.sleep(1.5)\nhl.land({height}, 1.0)\ntime.sleep(1.5)\n"
                               "hl.stop()\ntime.sleep(1.0)")
    cf, flight, _ = run_script(script, load_world("map1"))
    drop = max(height - flight.log.position[-1, 2], 0.0)
    if landed:  # at most a 5 cm drop with the motors off
        assert drop < TOUCHDOWN_DROP
        assert flight.status == "timeout" and "landed" in flight.message and cf.data.qpos[2] < 0.02
    else:
        assert flight.status == "collision" and flight.collided_with == "floor"


def test_a_tilted_touchdown_is_a_collision():
    cf = SimCrazyflie(load_world("map1"))
    cf.sleep(0.2)  # resting on the floor, motors off
    qpos, qvel = cf.data.qpos.tolist(), [0.0, 0.0, -0.2, 0.0, 0.0, 0.0]  # touching it, slow
    assert cf.data.ncon and cf._crash_contacts(qpos, qvel) == 0
    for degrees, crash in ((30, False), (50, True)):
        half = math.radians(degrees) / 2
        tilted = qpos[:3] + [math.cos(half), math.sin(half), 0.0, 0.0]
        assert (cf._crash_contacts(tilted, qvel) > 0) == crash


def test_a_script_that_ends_away_from_the_goal_says_how_far(tmp_path):
    world = load_world("map1")
    cf, flight, _ = run_script(_script(tmp_path, "hl.takeoff(1.0, 1.0)\ntime.sleep(2.0)"), world)
    distance = np.linalg.norm(cf.data.qpos[0:3] - world.goal)
    assert flight.status == "timeout"
    assert flight.message == f"the script ended at t=2.000 s, {distance:.3f} m from the goal " \
                             f"(tolerance {cf.config.goal_tolerance:g} m)"


def test_relative_yaw_turns_a_trajectory_to_the_current_yaw():
    line = PiecewisePolynomial(np.array([2.0]), np.zeros((1, 8, 4)))
    line.coefficients[0, 1, 0] = 0.5  # x = 0.5 t: 1 m along +x, yaw 0
    p = Planner()
    facing_y = at_rest([1.0, 1.0, 1.0], math.pi / 2)
    p.start_trajectory(line, facing_y, 0.0, relative=True, relative_yaw=True)
    end = p.setpoint(2.0)
    np.testing.assert_allclose(end.position, [1.0, 2.0, 1.0], atol=1e-12)  # along +y, from where it was
    assert end.yaw == pytest.approx(math.pi / 2)
