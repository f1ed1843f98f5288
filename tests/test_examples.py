"""examples/: each example runs as a script and does what its docstring claims."""

from __future__ import annotations

import json
import math
import runpy
import sys
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader
from scipy.spatial.transform import Rotation

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def run_script(name: str, *args: str, capsys) -> tuple[int, str]:
    """Run examples/NAME as `python examples/NAME ARGS...` does (in-process: no interpreter start)."""
    argv = sys.argv
    sys.argv = [str(EXAMPLES / name), *args]
    try:
        runpy.run_path(str(EXAMPLES / name), run_name="__main__")
        code = 0
    except SystemExit as e:
        code = e.code
    finally:
        sys.argv = argv
    return code, capsys.readouterr().out


@pytest.mark.parametrize("name", ["ctbr_pid.py", "rotor_thrusts.py"])
def test_user_controller_flies_map1_to_the_goal_at_1_5_m_s(name, capsys):
    code, out = run_script(name, "map1", capsys=capsys)
    assert code == 0 and out.startswith("reached_goal"), out


def quaternions_in(path: Path) -> np.ndarray:
    """The vehicle's recorded attitude, one [x, y, z, w] row a control step, in time order."""
    rows = []
    for chunk in RrdReader(path).stream().to_chunks():
        if chunk.entity_path.lstrip("/") != "vehicle" or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        names = [f.name for f in batch.schema]
        column = next(i for i, n in enumerate(names) if n.endswith("quaternion"))
        rows += batch.column(column).to_pylist()
    return np.array(rows, dtype=float).reshape(-1, 4)


def test_flip_rolls_a_full_turn_and_recovers_to_hover_in_its_recording(tmp_path, capsys):
    path = tmp_path / "flip.rrd"
    code, out = run_script("flip.py", "--record", str(path), capsys=capsys)
    assert code == 0 and out.startswith("reached_goal"), out
    attitude = Rotation.from_quat(quaternions_in(path))
    # Roll turned, summed from the recorded attitudes alone: the body-frame rotation between
    # consecutive rows (a few degrees each at 500 Hz), about body x.
    steps = (attitude[:-1].inv() * attitude[1:]).as_rotvec()
    turned = np.cumsum(steps[:, 0])
    assert turned.max() >= 2 * math.pi
    assert abs(turned[-1] - 2 * math.pi) < math.radians(2)  # one turn net: level again
    assert np.all(np.abs(steps[:, 1:]).sum(axis=0) < 0.2 * np.abs(steps[:, 0]).sum())  # a roll, not a tumble
    tilt = np.degrees(np.arccos(attitude[-1].apply([0.0, 0.0, 1.0])[2]))
    assert tilt < 2.0


@pytest.mark.parametrize("spec", ["ctbr_pid.py:CtbrPid", "rotor_thrusts.py:RotorThrustController", "flip.py:Flip"])
def test_each_example_is_a_plug_in_for_the_cli(spec, run_cli):
    """`quadsim fly map1 --controller examples/FILE.py:Class`: the flip flips a second into the
    trajectory and still reaches the goal."""
    code, out, err = run_cli("fly", "map1", "--controller", f"{EXAMPLES}/{spec}", "--json")
    assert code == 0, err
    assert json.loads(out)["status"] == "reached_goal"
