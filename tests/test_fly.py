"""The main job end to end: plan, fly in MuJoCo, measure; the CLI's result and exit codes."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import TINY_MAP

from quadsim.mission import fly
from quadsim.world import load_world, shipped_maps, world_from_dict


@pytest.mark.parametrize("speed", [1.5, 3.0])
@pytest.mark.parametrize("path", shipped_maps(), ids=lambda p: p.stem)
def test_every_shipped_map_is_flown_to_its_goal(path, speed):
    result = fly(load_world(path), speed=speed)
    assert result.flight.status == "reached_goal", result.flight.message
    assert result.flight.collided_with is None
    assert np.linalg.norm(result.flight.end_position - result.world.goal) < 0.05
    assert result.metrics.min_clearance > 0.05


def test_table_one_equals_an_independent_computation():
    result = fly(world_from_dict(TINY_MAP), speed=2.0)
    log = result.flight.log
    n = len(log)
    pos_err = [sum(abs(log.position[i, a] - log.desired_position[i, a]) for i in range(n)) / n for a in range(3)]
    vel_err = [sum(abs(log.velocity[i, a] - log.desired_velocity[i, a]) for i in range(n)) / n for a in range(3)]
    assert np.allclose(result.metrics.mean_abs_position_error, pos_err, rtol=1e-9)
    assert np.allclose(result.metrics.mean_abs_velocity_error, vel_err, rtol=1e-9)
    path = [*log.position, result.flight.end_position]  # through the state that ended the flight
    times = [*log.time, result.flight.end_time]
    hops = [(float(np.sqrt((b - a) @ (b - a))), t1 - t0) for a, b, t0, t1 in zip(path, path[1:], times, times[1:])]
    speeds = [float(np.sqrt(v @ v)) for v in log.velocity] + [d / dt for d, dt in hops if dt > 0]
    assert result.metrics.max_speed == pytest.approx(max(speeds))
    length = sum(d for d, _ in hops)
    assert result.metrics.path_length == pytest.approx(length)
    assert result.metrics.mean_speed == pytest.approx(length / result.flight.end_time)


def test_fly_json_keys_and_exit_0(tiny_map, run_cli):
    code, out, err = run_cli("fly", tiny_map, "--json", "--speed", "2")
    assert code == 0, err
    r = json.loads(out)
    for key in ("status", "flight_time", "path_length", "min_clearance", "mean_abs_position_error",
                "mean_abs_velocity_error", "wall_time", "peak_rotor_saturation", "planning_time"):
        assert key in r
    assert r["status"] == "reached_goal" and len(r["mean_abs_position_error"]) == 3


def test_fly_text_result_block(run_cli):
    code, out, _ = run_cli("fly", "map1")
    assert code == 0
    for label in ("status", "flight time", "path length", "min clearance", "rotor saturation",
                  "wall time", "position (m)", "velocity (m/s)"):
        assert label in out


def test_failed_flight_exits_1(tiny_map, run_cli):
    code, out, _ = run_cli("fly", tiny_map, "--json", "--gain-scale", "0.02")
    assert code == 1
    assert json.loads(out)["status"] in ("collision", "timeout", "out_of_bounds", "diverged")


def test_quiet_prints_nothing(tiny_map, run_cli):
    code, out, err = run_cli("fly", tiny_map, "--quiet")
    assert code == 0 and out == "" and err == ""


@pytest.mark.parametrize("command", ["fly", "plan"])
def test_no_path_exits_3(tmp_path, run_cli, command):
    sealed = dict(TINY_MAP, blocks=[{"extents": [2.0, 2.2, 0, 3, 0, 2]}])
    path = tmp_path / "sealed.json"
    path.write_text(json.dumps(sealed))
    code, _, err = run_cli(command, path)
    assert code == 3
    assert err.count("\n") == 1 and "no path from start [0.5, 0.5, 1] to goal [3.5, 2.5, 1]" in err


@pytest.mark.parametrize("args, fragment", [
    (["--speed", "0"], "--speed"),
    (["--speed", "nan"], "--speed"),
    (["--start", "1", "2"], "--start"),
    (["--record", "out.txt"], ".rrd"),
    (["--planner", "nope"], "--planner"),
])
def test_bad_flags_exit_2_with_one_line(tiny_map, run_cli, args, fragment):
    code, _, err = run_cli("fly", tiny_map, *args)
    assert code == 2
    assert fragment in err and "Traceback" not in err


def test_start_goal_overrides_for_a_rotorpy_world(tmp_path, run_cli):
    world = {"bounds": {"extents": [0, 4, 0, 3, 0, 2]}, "blocks": [{"extents": [1.5, 1.7, 0, 2, 0, 2]}]}
    path = tmp_path / "rotorpy.json"
    path.write_text(json.dumps(world))
    code, _, err = run_cli("fly", path)
    assert code == 2 and "--start" in err
    code, out, err = run_cli("fly", path, "--start", "0.5", "0.5", "1", "--goal", "3.5", "0.5", "1", "--json")
    assert code == 0, err
    assert json.loads(out)["status"] == "reached_goal"
    code, _, err = run_cli("fly", path, "--start", "1.6", "0.5", "1", "--goal", "3.5", "0.5", "1")
    assert code == 2 and "start" in err and "inside block 0" in err


def _step_then_raise(monkeypatch, exc, after=500):
    """mj_step raises `exc` after `after` calls, as Ctrl-C or a bug would mid-flight (on the
    python engine's path: the numba engine steps MuJoCo from compiled code)."""
    import quadsim.sim.loop as sim

    real, calls = sim.mujoco.mj_step, [0]

    def step(model, data, nstep=1):
        calls[0] += 1
        if calls[0] > after:
            raise exc
        real(model, data, nstep)

    monkeypatch.setattr(sim.mujoco, "mj_step", step)


@pytest.mark.parametrize("exc, code", [(KeyboardInterrupt(), 130), (RuntimeError("boom"), None)])
def test_interrupted_or_raising_flight_still_records_a_complete_file(tiny_map, tmp_path, run_cli,
                                                                     monkeypatch, exc, code):
    import subprocess

    from rerun.chunk import RrdReader

    from quadsim.record.replay import rerun_executable

    (tmp_path / "out").mkdir()
    out = tmp_path / "out" / "partial.rrd"
    _step_then_raise(monkeypatch, exc)
    if code is None:
        with pytest.raises(RuntimeError, match="boom"):
            run_cli("fly", tiny_map, "--record", out, "--engine", "python")
    else:
        got, _, err = run_cli("fly", tiny_map, "--record", out, "--engine", "python")
        assert got == code and "interrupted by the user at t=1.000 s" in err and "recorded" in err
    assert [p.name for p in out.parent.iterdir()] == ["partial.rrd"]  # no temporary left
    verify = subprocess.run([rerun_executable(), "rrd", "verify", str(out)], capture_output=True, text=True)
    assert verify.returncode == 0, verify.stderr
    rows = sum(chunk.num_rows for chunk in RrdReader(str(out)).stream().to_chunks()
               if chunk.entity_path == "/vehicle" and not chunk.is_static)
    assert rows == 501  # the states at t = 0 .. 1.000 s, each with the command computed from it


@pytest.mark.parametrize("args, fragment", [
    (["--control-rate", "7"], "--control-rate"),
    (["--physics-timestep", "0.0015"], "--control-rate"),
    (["--record", "/nonexistent-dir/out.rrd"], "does not exist"),
    (["--record", "out.rrd", "--record-rate", "60"], "must divide the control rate 500 Hz"),
    (["--record-rate", "100"], "add --record"),
])
def test_settings_that_cannot_fly_are_refused_before_flying(tiny_map, run_cli, args, fragment):
    code, out, err = run_cli("fly", tiny_map, *args)
    assert code == 2 and out == "" and fragment in err and len(err.strip().splitlines()) == 1


def test_flight_time_is_when_the_flight_ended(tiny_map, run_cli):
    code, out, _ = run_cli("fly", tiny_map, "--json")
    r = json.loads(out)
    assert f"t={r['flight_time']:.3f} s" in r["message"]


def test_record_rate_keeps_every_nth_control_step(tiny_map, tmp_path, run_cli):
    from rerun.chunk import RrdReader

    out = tmp_path / "light.rrd"
    code, result, err = run_cli("fly", tiny_map, "--record", out, "--record-rate", "100", "--json")
    assert code == 0, err
    steps = round(json.loads(result)["flight_time"] * 500)  # the logged control steps
    rows = sum(chunk.num_rows for chunk in RrdReader(str(out)).stream().to_chunks()
               if chunk.entity_path == "/vehicle" and not chunk.is_static)
    assert rows == len(range(0, steps, 5)) + ((steps - 1) % 5 != 0)  # every 5th, and the last


def test_rotor_limit_steps_counts_the_steps_a_rotor_was_clipped(run_cli):
    """The lab profile's flight hits the rotors' limits in a few percent of its steps; counted
    here one step at a time against the model's actuator range, and printed by the CLI."""
    from quadsim.profiles import load_profile
    from quadsim.record.metrics import rotor_limit_steps
    from quadsim.world.scene import compile_scene
    from quadsim.world.vehicle import vehicle_from_model

    result = fly(load_world("map1"), speed=1.5, profile=load_profile("lab"))
    ctrlrange = compile_scene(result.world).actuator_ctrlrange
    low, high = ctrlrange[:, 0].max(), ctrlrange[:, 1].min()
    commands = result.flight.log.rotor_commands
    clipped = sum(1 for row in commands if any(f >= high or f <= low for f in row) and not all(f <= low for f in row))
    assert 0 < clipped < len(commands)
    assert result.metrics.rotor_limit_steps == clipped / len(commands)
    assert fly(load_world("map1"), speed=1.5).metrics.rotor_limit_steps == 0.0  # ideal: never clipped
    vehicle = vehicle_from_model(compile_scene(result.world))
    hover = float(vehicle.hover_thrust)
    rows = np.array([[low] * 4, [low, hover, hover, hover], [hover, hover, hover, high], [hover] * 4])
    assert rotor_limit_steps(rows, vehicle) == 0.5  # motors off (all four at the floor) is no clipping
    code, out, _ = run_cli("fly", "map1", "--profile", "lab")
    assert code == 0 and f"a rotor at a limit in {clipped / len(commands):.1%} of the control steps" in out
