"""Crazyflie CSV export, read back independently with csv + numpy, and by our loader."""

import csv

import numpy as np
import pytest
from conftest import TINY_MAP

from quadsim.errors import QuadsimError
from quadsim.planning.export import HEADER, crazyflie_csv, load_crazyflie_csv
from quadsim.planning.pipeline import plan
from quadsim.world import world_from_dict


@pytest.fixture(scope="module")
def planned():
    return plan(world_from_dict(TINY_MAP), speed=2.0)


def read_independently(path):
    """(durations (m,), coefficients {axis: (m, 8)}) parsed with the csv module only."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], np.array(rows[1:], dtype=float)
    assert header[0] == "Duration" and len(header) == 33
    coefficients = {}
    for axis in ("x", "y", "z", "yaw"):
        cols = [header.index(f"{axis}^{k}") for k in range(8)]
        coefficients[axis] = body[:, cols]
    return body[:, 0], coefficients


def evaluate_independently(durations, coefficients, t):
    """Positions (N, 3) and yaw (N,) at times t, from ascending powers of the piece time."""
    breaks = np.concatenate([[0.0], np.cumsum(durations)])
    piece = np.clip(np.searchsorted(breaks, t, side="right") - 1, 0, len(durations) - 1)
    tau = t - breaks[piece]
    out = {}
    for axis, c in coefficients.items():
        out[axis] = np.array([np.polyval(c[i][::-1], s) for i, s in zip(piece, tau)])
    return np.column_stack([out["x"], out["y"], out["z"]]), out["yaw"]


def test_exported_csv_reproduces_the_trajectory(planned, tmp_path):
    path = tmp_path / "traj.csv"
    path.write_text(crazyflie_csv(planned.trajectory))
    assert path.read_text().splitlines()[0] == HEADER
    durations, coefficients = read_independently(path)
    assert len(durations) == len(planned.segment_durations)
    np.testing.assert_allclose(durations, planned.segment_durations, rtol=1e-15)
    t = np.linspace(0, planned.total_time, 777)
    position, yaw = evaluate_independently(durations, coefficients, t)
    np.testing.assert_allclose(position, planned.trajectory.sample(t).position, atol=1e-9)
    np.testing.assert_allclose(yaw, 0.0)


def test_loader_round_trips(planned, tmp_path):
    path = tmp_path / "traj.csv"
    path.write_text(crazyflie_csv(planned.trajectory))
    loaded = load_crazyflie_csv(path)
    np.testing.assert_array_equal(loaded.durations, planned.trajectory.durations)
    np.testing.assert_array_equal(loaded.coefficients, planned.trajectory.coefficients)
    t = np.linspace(0, planned.total_time, 301)
    a, b = loaded.sample(t), planned.trajectory.sample(t)
    for name in ("position", "velocity", "acceleration", "jerk", "snap"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), atol=1e-9)


def test_loader_reads_a_uav_trajectories_style_file(tmp_path):
    """A hand-written single piece with a spaced header and yaw: x = 1 + t, yaw = 0.1 t^2."""
    row = [2.0] + [1, 1, 0, 0, 0, 0, 0, 0] + [0] * 8 + [0.5] + [0] * 7 + [0, 0, 0.1] + [0] * 5
    path = tmp_path / "hand.csv"
    path.write_text(HEADER.replace(",", ", ") + "\n" + ",".join(map(str, row)) + "\n")
    traj = load_crazyflie_csv(path)
    s = traj.sample(np.array([1.0]))
    np.testing.assert_allclose(s.position, [[2.0, 0.0, 0.5]])
    assert s.yaw[0] == pytest.approx(0.1) and s.yaw_rate[0] == pytest.approx(0.2)


@pytest.mark.parametrize("text,match", [
    ("", "header"),
    ("Duration,x^0\n1,2\n", "header"),
    (HEADER + "\n1,2,3\n", "expected rows of 33"),
    (HEADER + "\n" + ",".join(["0"] * 33) + "\n", "durations must be positive"),
    (HEADER + "\n" + ",".join(["a"] * 33) + "\n", "not a table of numbers"),
])
def test_loader_errors_name_the_file(tmp_path, text, match):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(QuadsimError, match=match):
        load_crazyflie_csv(path)
    with pytest.raises(QuadsimError, match="missing.csv: no such file"):
        load_crazyflie_csv(tmp_path / "missing.csv")
