"""`quadsim sweep --vary KEY=SPEC`: robustness curves over any numeric profile key."""

import csv

import pytest

from quadsim import sweep
from quadsim.cli import main
from quadsim.errors import ProfileError, SweepError
from quadsim.profiles import load_profile


def test_values_parse_like_speeds_but_of_any_sign():
    assert sweep.parse_values("0:6:2", "wind.steady.0") == (0.0, 2.0, 4.0, 6.0)
    assert sweep.parse_values("-1,0,0.5", "x") == (-1.0, 0.0, 0.5)
    with pytest.raises(SweepError, match=r"^payload.mass '0:1': a range is START:STOP:STEP, e.g. 1:8:0.5"):
        sweep.parse_values("0:1", "payload.mass")
    with pytest.raises(SweepError, match=r"speeds .0,1.: speed must be a positive finite number of m/s"):
        sweep.parse_speeds("0,1")


def test_vary_tasks_set_the_key_in_each_tasks_profile():
    base = sweep.make_tasks(["map1"], [1.5], profile=load_profile("lab"))
    tasks = sweep.vary_tasks(base, [("wind.steady.0", (0.0, 3.0)), ("payload.mass", (0.0, 0.01))])
    assert [t.varied for t in tasks] == [(("wind.steady.0", a), ("payload.mass", b)) for a in (0.0, 3.0)
                                         for b in (0.0, 0.01)]
    assert [(t.profile.wind.steady[0], t.profile.payload.mass) for t in tasks] == [(0, 0), (0, 0.01), (3, 0), (3, 0.01)]
    assert tasks[0].profile.architecture == "offboard" and len({t.key for t in tasks}) == 4
    with pytest.raises(ProfileError, match="must be >= 0"):
        sweep.vary_tasks(base, [("payload.mass", (-1.0,))])


def test_sweep_vary_writes_a_column_per_key_and_resumes_only_the_same_keys(tmp_path, capsys):
    out = tmp_path / "wind.csv"
    args = ["sweep", "map1", "--speeds", "1.5", "--vary", "wind.steady.1=0,3", "--workers", "1", "--quiet",
            "--out", str(out)]
    assert main(args + ["--profile", "lab"]) == 0
    rows = list(csv.DictReader(out.open()))
    assert [float(r["wind.steady.1"]) for r in rows] == [0.0, 3.0]
    assert all(r["status"] == "reached_goal" for r in rows)
    assert float(rows[1]["mean_abs_position_error_y"]) > float(rows[0]["mean_abs_position_error_y"])  # blown sideways
    assert main(args + ["--profile", "lab", "--resume"]) == 0  # nothing left to fly
    assert len(list(csv.DictReader(out.open()))) == 2
    capsys.readouterr()
    assert main(["sweep", "map1", "--speeds", "1.5", "--vary", "payload.mass=0", "--quiet", "--resume",
                 "--out", str(out)]) == 2
    assert "are not this sweep's" in capsys.readouterr().err
    assert main(["sweep", "map1", "--speeds", "1.5", "--vary", "wind.stedy.0=1", "--out", str(tmp_path / "x.csv")]) == 2
    assert "did you mean 'wind.steady'" in capsys.readouterr().err
