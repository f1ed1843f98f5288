"""A controller's declared feasibility_limits: planned within by fly, sweep and quadsim.fly;
a controller without them flies today's plan."""

from __future__ import annotations

import json
import math

import numpy as np

import quadsim
from quadsim.control.pid import PID
from quadsim.planning.feasibility import FeasibilityLimits
from quadsim.planning.pipeline import plan
from quadsim.sweep import read_table

SLOW = '''
from quadsim.control.mellinger import Mellinger
from quadsim.planning.feasibility import FeasibilityLimits


class Slow(Mellinger):
    feasibility_limits = FeasibilityLimits(max_speed=0.8)
'''


def test_a_controller_without_limits_flies_the_plan_it_flew_before():
    world = quadsim.load_world("map1")
    result = quadsim.fly(world, speed=1.5, controller="mellinger")
    plain = plan(world, speed=1.5)
    assert result.plan.controller_limits is None and not result.plan.speed_capped
    assert np.array_equal(result.plan.segment_durations, plain.segment_durations)
    assert np.array_equal(result.plan.waypoints, plain.waypoints)


def test_a_request_within_the_limits_is_planned_as_asked():
    """Slowed only where the controller cannot follow: asked for 0.2 m/s (Eqn. 7's v_avg: a
    mean of 0.36 m/s) the forest stays under the PID's 1 m/s and 15 degrees, so its plan is
    the planner's own."""
    world = quadsim.load_world("forest")
    limited = plan(world, speed=0.2, limits=PID.feasibility_limits)
    assert not limited.speed_capped and limited.max_speed < 1.0
    assert np.array_equal(limited.segment_durations, plan(world, speed=0.2).segment_durations)


def test_a_user_controller_declares_limits_and_the_cli_says_it_was_slowed(tmp_path, run_cli):
    path = tmp_path / "slow.py"
    path.write_text(SLOW)
    code, out, err = run_cli("fly", "map1", "--controller", f"{path}:Slow", "--json")
    result = json.loads(out)
    assert code == 0 and result["status"] == "reached_goal" and result["speed"] == 1.5
    assert result["speed_capped"] is True and result["planned_mean_speed"] < 0.8
    assert result["max_speed"] < 0.8 * 1.05  # flown, not only planned
    assert err.startswith("warning:") and "the controller's limits: max_speed 0.8 m/s" in err


def test_sweep_rows_of_the_pid_are_planned_within_its_limits(tmp_path, run_cli):
    out = tmp_path / "rows.csv"
    code, _, _ = run_cli("sweep", "map2", "--speeds", "1.5", "--controller", "se3,pid", "--out", out, "--quiet")
    rows = {r["controller"]: r for r in read_table(out)}
    assert code == 0 and {r["status"] for r in rows.values()} == {"reached_goal"}
    assert rows["pid"]["speed_capped"] == 1 and rows["pid"]["planned_mean_speed"] < 1.0
    flown = quadsim.fly(quadsim.load_world("map2"), speed=1.5, controller="pid")
    assert rows["pid"]["planned_time"] == flown.plan.total_time
    assert rows["se3"]["planned_mean_speed"] > rows["pid"]["planned_mean_speed"]


def test_pid_declares_the_firmware_velocity_cap_and_three_quarters_of_its_tilt_clamp():
    assert PID.feasibility_limits == FeasibilityLimits(max_tilt=math.radians(15.0), max_speed=1.0)


def test_limits_that_are_not_feasibility_limits_are_one_error_line(tmp_path, run_cli):
    path = tmp_path / "bad.py"
    path.write_text(SLOW.replace("FeasibilityLimits(max_speed=0.8)", "{'max_speed': 0.8}"))
    code, out, err = run_cli("fly", "map1", "--controller", f"{path}:Slow")
    assert code == 2 and out == ""
    assert err.strip().splitlines() == [f"error: controller '{path}:Slow': feasibility_limits must be a "
                                        "quadsim.planning.feasibility.FeasibilityLimits (or absent), not dict"]


def test_plan_shows_the_plan_fly_flies_for_a_controller(tmp_path, run_cli):
    code, out, err = run_cli("plan", "map2", "--controller", "pid", "--json")
    shown = json.loads(out)
    flown = quadsim.fly(quadsim.load_world("map2"), speed=1.5, controller="pid")
    assert code == 0 and shown["controller"] == "pid" and shown["speed_capped"] is True
    assert shown["total_time"] == flown.plan.total_time and shown["waypoints"] == flown.plan.waypoints.tolist()
    assert shown["controller_limits"] == {"max_tilt": math.radians(15.0), "max_speed": 1.0}
    assert "the controller's limits: max_tilt 15 deg, max_speed 1 m/s" in err
    path = tmp_path / "slow.py"
    path.write_text(SLOW)
    code, out, _ = run_cli("plan", "map1", "--controller", f"{path}:Slow")
    assert code == 0 and f"controller   {path}:Slow  (planned within its limits: max_speed 0.8 m/s)" in out
    code, out, _ = run_cli("plan", "map1", "--planner", "report", "--controller", "pid", "--json")
    report = json.loads(out)  # the report planner never retimes: nothing was fitted to the limits
    assert code == 0 and report["controller_limits"] is None and report["max_speed"] > 1.0
    code, out, _ = run_cli("plan", "map1", "--planner", "report", "--controller", "pid")
    assert "planner 'report' keeps its own timing" in out
    for spec, says in (("nope", "controller 'nope' is not a built-in; use one of se3, mellinger, pid, or "
                                "FILE.py:Class or module:Class"),
                       ("json:loads", "controller 'json:loads' is not a controller: it needs reset() and update(")):
        code, out, err = run_cli("plan", "map1", "--controller", spec)
        assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
        assert err.startswith(f"error: --controller: {says}")
