"""`quadsim plan`: output, JSON, export, and one-line errors (exit 2; exit 3 is tested with fly)."""

import json

import numpy as np
import pytest

from quadsim.planning.pipeline import STAGES


def test_plan_prints_the_summary(run_cli, tiny_map):
    code, out, err = run_cli("plan", tiny_map, "--speed", "2")
    assert code == 0, err
    for label in ("waypoints", "total time", "path length", "max speed", "max accel",
                  "stage times", "collision    none"):
        assert label in out
    for stage in STAGES:
        assert stage in out


def test_plan_json_has_the_documented_keys(run_cli, tiny_map):
    code, out, _ = run_cli("plan", tiny_map, "--json", "--planner", "report")
    assert code == 0
    data = json.loads(out)
    for key in ("waypoints", "segment_durations", "total_time", "path_length", "max_speed",
                "max_acceleration", "timings_ms", "clear", "planner"):
        assert key in data
    assert set(data["timings_ms"]) == set(STAGES) | {"total"}
    assert len(data["segment_durations"]) == len(data["waypoints"]) - 1
    assert data["total_time"] == pytest.approx(sum(data["segment_durations"]))
    assert data["planner"] == "report"


def test_plan_start_goal_override(run_cli, tiny_map):
    code, out, _ = run_cli("plan", tiny_map, "--json", "--start", "0.5", "2.5", "1",
                           "--goal", "3.5", "0.3", "1.5")
    assert code == 0
    data = json.loads(out)
    assert data["waypoints"][0] == [0.5, 2.5, 1.0] and data["waypoints"][-1] == [3.5, 0.3, 1.5]


def test_plan_export_writes_the_csv(run_cli, tiny_map, tmp_path):
    target = tmp_path / "traj.csv"
    code, out, _ = run_cli("plan", tiny_map, "--export", target)
    assert code == 0 and "exported" in out
    rows = np.loadtxt(target, delimiter=",", skiprows=1, ndmin=2)
    assert rows.shape[1] == 33 and np.all(rows[:, 0] > 0)


@pytest.mark.parametrize("speed", ["0", "-1", "nan", "inf"])
def test_bad_speed_is_one_line_exit_2(run_cli, tiny_map, speed):
    code, out, err = run_cli("plan", tiny_map, "--speed", speed)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("error: argument --speed: expected a")
    assert "Traceback" not in err


def test_missing_start_asks_for_the_flag(run_cli, tmp_path):
    path = tmp_path / "bare.json"
    path.write_text(json.dumps({"bounds": {"extents": [0, 2, 0, 2, 0, 2]}}))
    code, _, err = run_cli("plan", path)
    assert code == 2 and "pass --start X Y Z" in err and err.count("\n") == 1
    code, out, _ = run_cli("plan", path, "--start", "0.5", "0.5", "0.5", "--goal", "1.5", "1.5", "1.5")
    assert code == 0


def test_export_into_a_missing_directory_is_exit_2(run_cli, tiny_map, tmp_path):
    code, _, err = run_cli("plan", tiny_map, "--export", tmp_path / "nope" / "t.csv")
    assert code == 2 and "does not exist" in err and err.count("\n") == 1


def test_unknown_map_is_exit_2(run_cli):
    code, _, err = run_cli("plan", "no_such_map")
    assert code == 2 and "no such file or shipped map" in err


def test_export_warns_when_the_crazyflie_cannot_hold_every_piece(run_cli, tmp_path):
    target = tmp_path / "long.csv"
    code, out, err = run_cli("plan", "switchback", "--planner", "report", "--export", target)
    pieces = len(target.read_text().splitlines()) - 1
    assert code == 0 and pieces > 31
    assert f"warning: {target}: {pieces} pieces exceed the 31" in err
