"""User planners: --planner FILE.py:function | module:function, and plan(planner=callable)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import quadsim
from quadsim import sweep
from quadsim.errors import QuadsimError
from quadsim.planning.minsnap import minimum_snap
from quadsim.sweep.worker import fly_task

EXAMPLE = Path(__file__).parent.parent / "examples" / "user_planner.py"
SPEC = f"{EXAMPLE}:straight_lines"


def test_the_example_flies_to_the_goal_through_the_cli(run_cli):
    code, out, err = run_cli("fly", "map1", "--planner", SPEC, "--speed", "2", "--json")
    assert code == 0, err
    result = json.loads(out)
    assert result["status"] == "reached_goal" and result["planner"] == SPEC
    assert result["min_clearance"] >= quadsim.load_world("map1").margin


def test_plan_says_the_waypoints_came_from_the_user_planner(run_cli):
    code, out, err = run_cli("plan", "map1", "--planner", SPEC)
    assert code == 0, err
    assert "(user planner: " in out and "A* path" not in out
    code, out, _ = run_cli("plan", "map1")
    assert code == 0 and "(A* path: " in out


def test_plan_takes_a_function_returning_waypoints_or_a_trajectory(tiny_map):
    world = quadsim.load_world(tiny_map)
    corner = np.array([[0.5, 2.6, 1.0], [3.5, 2.6, 1.0]])  # around the first wall's open end

    def around(w, start, goal, speed):
        return np.vstack([start, corner, goal])

    p = quadsim.plan(world, 1.0, planner=around)
    assert p.planner == "around"
    np.testing.assert_allclose(p.waypoints, np.vstack([world.start, corner, world.goal]))
    assert p.feasibility.feasible and p.clearance is not None

    def own(w, start, goal, speed):
        return minimum_snap(np.vstack([start, corner, goal]), np.array([3.0, 4.0, 3.0]))

    q = quadsim.plan(world, 1.0, planner=own)
    assert q.total_time == pytest.approx(10.0) and q.feasibility.feasible  # flown as given


@pytest.mark.parametrize("spec, message", [
    ("missing_planner.py:plan", "missing_planner.py: no such file"),
    (f"{EXAMPLE}:nope", "has no function 'nope' (it defines straight_lines)"),
    ("quadsim_no_such_module:plan", "cannot import module 'quadsim_no_such_module'"),
    ("json:dumps", r"the function raised TypeError"),
])
def test_a_bad_plug_in_is_one_error_line(run_cli, spec, message):
    for command in ("plan", "fly"):
        code, out, err = run_cli(command, "map1", "--planner", spec)
        assert code == 2 and out == ""
        assert err.startswith("error:") and len(err.strip().splitlines()) == 1, err
        assert message in err


def test_a_wrong_return_is_one_error_line(run_cli, tmp_path):
    bad = tmp_path / "bad.py"
    bad.write_text("def planner(world, start, goal, speed):\n    return [1, 2]\n")
    code, _, err = run_cli("plan", "map1", "--planner", f"{bad}:planner")
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "must return waypoints, an (N, 3) array" in err
    with pytest.raises(QuadsimError, match="must return waypoints"):
        quadsim.plan(quadsim.load_world("map1"), planner=lambda *a: "north")


def test_a_sweep_flies_a_user_planner():
    tasks = sweep.make_tasks(["map1"], (2.0,), planners=(SPEC,))
    row = fly_task(tasks[0])
    assert row["status"] == "reached_goal" and row["planner"] == SPEC
    assert "/" not in tasks[0].record_name
