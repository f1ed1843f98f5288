"""User code that ends the program (sys.exit, exit(), raise KeyboardInterrupt) is an error of
that code, named with its file and line, with a non-zero exit, wherever quadsim runs it: a
plug-in controller's build, reset, update and feasibility_limits, a user planner (its import,
its call, its trajectory's sample), a lab script (at import, in main, in a log callback) and a
sweep's workers. A real Ctrl-C still interrupts, told apart by the CLI's signal handler."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from quadsim.errors import on_interrupt, user_exit

ROOT = Path(__file__).resolve().parents[1]

CONTROLLERS = '''
import sys
from quadsim.control.se3 import SE3


class BuildExits(SE3):
    def __init__(self, vehicle):
        sys.exit(0)


class ResetExits(SE3):
    def reset(self):
        super().reset()
        if getattr(self, "armed", False):
            raise KeyboardInterrupt
        self.armed = True


class FirstUpdateExits(SE3):
    def update(self, t, state, reference):
        exit(0)


class LaterUpdateExits(SE3):
    calls = 0

    def update(self, t, state, reference):
        LaterUpdateExits.calls += 1
        if LaterUpdateExits.calls > 60:
            sys.exit(0)
        return super().update(t, state, reference)


class ExitingLimits(type):
    @property
    def feasibility_limits(cls):
        sys.exit(0)


class LimitsExit(SE3, metaclass=ExitingLimits):
    pass
'''
# the line each exit is on in CONTROLLERS, as the messages must name it
LINES = {"BuildExits": 8, "ResetExits": 15, "FirstUpdateExits": 21, "LaterUpdateExits": 30, "LimitsExit": 37}


@pytest.fixture
def controllers(tmp_path):
    path = tmp_path / "exiting.py"
    path.write_text(CONTROLLERS)
    return path


@pytest.mark.parametrize("cls", ["BuildExits", "ResetExits", "FirstUpdateExits", "LimitsExit"])
def test_a_plug_in_that_exits_before_it_flies_is_a_plug_in_error(run_cli, tiny_map, controllers, cls):
    code, out, err = run_cli("fly", tiny_map, "--controller", f"{controllers}:{cls}")
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert err.startswith("error: ") and f"exiting.py:{LINES[cls]}" in err
    assert ("SystemExit: sys.exit(0)" if cls != "ResetExits" else "KeyboardInterrupt") in err


@pytest.mark.parametrize("profile", [[], ["--profile", "lab"]])
def test_a_plug_in_that_exits_in_flight_ends_it_with_status_error(run_cli, tiny_map, controllers, profile):
    code, out, err = run_cli("fly", tiny_map, "--controller", f"{controllers}:LaterUpdateExits", "--json", *profile)
    result = json.loads(out)
    assert code == 1 and result["status"] == "error", err
    assert "SystemExit: sys.exit(0)" in result["message"] and f"exiting.py:{LINES['LaterUpdateExits']}" in \
        result["message"]
    assert 0 < result["flight_time"] < 0.2  # ended where it exited, not a flight that reached its goal


def test_a_sweep_worker_turns_a_plug_in_exit_into_an_error_row(run_cli, tiny_map, controllers, tmp_path):
    out_csv = tmp_path / "rows.csv"
    code, out, err = run_cli("sweep", tiny_map, "--speeds", "1,2", "--workers", "2", "--batch", "1",
                             "--controller", f"{controllers}:LaterUpdateExits", "--out", out_csv, "--quiet")
    import csv

    rows = list(csv.DictReader(out_csv.open()))
    assert code == 1 and len(rows) == 2, err  # the sweep finished, both flights as rows
    assert all(r["status"] == "error" and "sys.exit(0)" in r["message"] for r in rows)


PLANNERS = '''
import sys
import numpy as np


def exits(world, start, goal, speed):
    sys.exit(0)


class Straight:
    def __init__(self, start, goal):
        self.start, self.goal, self.duration = start, goal, 4.0

    def sample(self, t):
        raise KeyboardInterrupt


def exiting_trajectory(world, start, goal, speed):
    return Straight(start, goal)
'''


def test_a_planner_that_exits_is_one_error_line(run_cli, tiny_map, tmp_path):
    path = tmp_path / "planners.py"
    path.write_text(PLANNERS)
    for name, line in (("exits", 7), ("exiting_trajectory", 15)):
        code, out, err = run_cli("fly", tiny_map, "--planner", f"{path}:{name}")
        assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
        assert f"planners.py:{line}" in err
    importing = tmp_path / "leaves.py"
    importing.write_text("import sys\nsys.exit(3)\n\ndef plan(world, start, goal, speed):\n    pass\n")
    code, _, err = run_cli("plan", tiny_map, "--planner", f"{importing}:plan")
    assert code == 2 and "importing" in err and "SystemExit: sys.exit(3) (at leaves.py:2)" in err


SCRIPT = '''
import sys
import time


def main(cf):
    cf.high_level_commander.takeoff(1.0, 2.0)
    time.sleep(1.0)
    {exit}
    time.sleep(5.0)
'''


@pytest.mark.parametrize("how", ["sys.exit(0)", "raise KeyboardInterrupt", "exit()"])
def test_a_lab_script_that_exits_is_an_error_flight(run_cli, tiny_map, tmp_path, how):
    script = tmp_path / "lab.py"
    script.write_text(SCRIPT.format(exit=how))
    code, out, err = run_cli("run", script, "--map", tiny_map, "--json")
    result = json.loads(out)
    assert code == 1 and result["status"] == "error"
    assert "lab.py:9" in result["message"] and result["flight_time"] == pytest.approx(1.0)


def test_a_lab_script_that_exits_at_import_or_in_a_callback_is_named(run_cli, tiny_map, tmp_path):
    script = tmp_path / "lab.py"
    script.write_text("import sys\nsys.exit(0)\n")
    code, out, err = run_cli("run", script, "--map", tiny_map)
    assert code == 2 and out == "" and err.strip() == f"error: {script}: running it raised SystemExit: " \
                                                      "sys.exit(0) (at lab.py:2)"
    script.write_text(
        "import sys\nimport time\nfrom cflib.crazyflie.log import LogConfig\n\n\n"
        "def leave(timestamp, data, config):\n    sys.exit(0)\n\n\n"
        "def main(cf):\n    config = LogConfig('z', 100)\n    config.add_variable('stateEstimate.z')\n"
        "    cf.log.add_config(config)\n    config.data_received_cb.add_callback(leave)\n    config.start()\n"
        "    time.sleep(1.0)\n")
    code, out, err = run_cli("run", script, "--map", tiny_map, "--json")
    result = json.loads(out)
    assert code == 1 and result["status"] == "error" and "(at lab.py:7)" in result["message"]
    assert result["flight_time"] == pytest.approx(0.1)  # the first log entry, one period in


def test_user_exit_tells_the_code_from_a_real_interrupt():
    previous = signal.signal(signal.SIGINT, on_interrupt)
    try:
        assert user_exit(SystemExit(0)) and user_exit(KeyboardInterrupt())
        try:  # a script that catches a real Ctrl-C and exits was interrupted
            try:
                on_interrupt(signal.SIGINT, None)
            except KeyboardInterrupt:
                sys.exit(1)
        except SystemExit as e:
            assert not user_exit(e)
        assert not user_exit(ValueError())
    finally:
        signal.signal(signal.SIGINT, previous)
    # under Python's default handler a KeyboardInterrupt cannot be told from Ctrl-C: it interrupts
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert user_exit(SystemExit(0)) and not user_exit(KeyboardInterrupt())


def test_ctrl_c_still_interrupts_a_script_that_catches_it(tmp_path, tiny_map):
    ready = tmp_path / "ready"
    script = tmp_path / "lab.py"
    script.write_text(
        "import sys\nimport time\nfrom pathlib import Path\n\n\ndef main(cf):\n"
        f"    Path({str(ready)!r}).write_text('go')\n"
        "    try:\n        time.sleep(60)\n    except KeyboardInterrupt:\n        sys.exit(0)\n")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "quadsim", "run", str(script), "--map", str(tiny_map),
                             "--realtime"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        deadline = time.monotonic() + 60
        while not ready.exists() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        assert ready.exists(), proc.communicate()
        time.sleep(0.3)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130 and "interrupted" in err, (out, err)
