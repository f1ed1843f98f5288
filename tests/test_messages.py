"""Errors name the fix in the reader's terms: the library the Python argument, the CLI the flag."""

from __future__ import annotations

import os

import pytest

from quadsim import sweep
from quadsim.record import replay
from quadsim.record.recording import record_flight
from quadsim.sweep import RowTable
from quadsim.sweep.tasks import SweepTask


def _table_with_a_row(path):
    task = SweepTask("map1", "map1", "{}", "default", 1.0)
    with RowTable(path) as table:
        table.write(sweep.failed_row(task, sweep.ERROR, "not flown", 0.0))


def test_a_full_results_table_names_resume_true_in_python_and_the_flag_on_the_cli(tmp_path, run_cli):
    out = tmp_path / "sweep.csv"
    _table_with_a_row(out)
    with pytest.raises(sweep.SweepError) as library:
        RowTable(out)
    assert "RowTable(path, resume=True)" in str(library.value) and "--resume" not in str(library.value)
    code, stdout, err = run_cli("sweep", "map1", "--speeds", "1", "--out", out, "--quiet")
    assert code == 2 and stdout == ""
    assert "already holds 1 rows" in err and "(--resume)" in err and "RowTable" not in err


@pytest.mark.skipif(not os.uname().sysname == "Linux", reason="the display check is Linux's")
def test_no_display_names_screenshot_in_python_and_the_flag_on_the_cli(tmp_path, run_cli, monkeypatch,
                                                                       tiny_map):
    from quadsim import fly, load_world

    result = fly(load_world(tiny_map))
    path = record_flight(tmp_path / "f.rrd", result.world, result.flight, result.plan)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(replay.NoDisplay, match=r"replay\.screenshot\(path, 'out.png'\)"):
        replay.view(path)
    code, _, err = run_cli("replay", path)
    assert code == 2 and "render it with --screenshot out.png" in err and "replay.screenshot" not in err


def test_a_timeout_says_how_far_from_the_goal_against_the_tolerance(tiny_map):
    """The lab's unmodelled payload sags the hover ~0.1 m: under a 5 cm tolerance it never settles."""
    import numpy as np

    import quadsim

    world = quadsim.load_world(tiny_map)
    result = quadsim.fly(world, profile=["lab", {"goal_tolerance": 0.05}])
    flight = result.flight
    distance = np.linalg.norm(flight.end_position - world.goal)
    assert flight.status == "timeout" and distance > 0.05
    assert flight.message.endswith(f", {distance:.3f} m from the goal (tolerance 0.05 m)")
