"""Sweeps: rows equal `quadsim fly --json`, reproduce, survive a kill, turn failures into rows,
and come out the same from the local pool and from Ray."""

from __future__ import annotations

import hashlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import TINY_MAP

from quadsim import sweep
from quadsim.sim import SimConfig
from quadsim.sweep import (COLUMNS, ERROR, NO_PATH, OK, WALL_TIME_COLUMNS, WALL_TIMEOUT, RowTable, SweepTask,
                           make_tasks, parse_speeds, read_table, run_sweep, run_task, runner, summarize, worker)
from quadsim.sweep.tasks import settings_of
from quadsim.world import resolve_map_path

# The small grid every comparison uses: 4 speeds x 2 planners on map1, ~0.1 s a flight.
GRID = dict(maps=["map1"], speeds=(1.5, 2.0, 2.5, 3.0), planners=("default", "report"))
GRID_ARGS = ["map1", "--speeds", "1.5:3:0.5", "--planner", "default,report"]


def without_wall_times(rows) -> list[dict]:
    return sorted(({k: v for k, v in r.items() if k not in WALL_TIME_COLUMNS} for r in rows),
                  key=lambda r: (r["map"], r["planner"], r["speed"], r["repeat"]))


def json_safe(row: dict) -> dict:
    return {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in row.items()}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The grid flown once, uninterrupted, on two local workers, one flight at a time: its rows."""
    out = tmp_path_factory.mktemp("reference") / "rows.csv"
    with RowTable(out) as table:
        run_sweep(make_tasks(**GRID), table, workers=2, batch=1)
    return list(read_table(out))


# --- speeds -------------------------------------------------------------------------------

@pytest.mark.parametrize("spec, speeds", [
    ("1,2,4", (1.0, 2.0, 4.0)),
    ("1:8:0.5", tuple(1 + 0.5 * i for i in range(15))),  # includes the stop, on the grid
    ("1:2:0.3", (1.0, 1.3, 1.6, 1.9)),  # the stop is off the grid
    ("0.1:0.3:0.1", (0.1, 0.2, 0.3)),  # 0.1 + 2 * 0.1 is 0.30000000000000004: still on the grid, rounded
    ("2:2:1", (2.0,)),
    ("3,1,3", (3.0, 1.0)),
])
def test_speed_specs(spec, speeds):
    assert parse_speeds(spec) == speeds


@pytest.mark.parametrize("spec, message", [
    ("1:8", "a range is START:STOP:STEP"),
    ("1:8:0", "the step must be positive"),
    ("8:1:1", "the stop 1 is below the start 8"),
    ("1,fast", "'fast' is not a number"),
    ("0,1", "speed must be a positive finite number"),
    ("1,inf", "not a finite number"),
    ("1:8:1e-9", "more than 10000"),
])
def test_bad_speed_specs_say_what_to_write(spec, message):
    with pytest.raises(sweep.SweepError, match=message):
        parse_speeds(spec)


# --- rows -----------------------------------------------------------------------------------

def test_rows_equal_quadsim_fly_json(reference, run_cli):
    by_key = {(r["planner"], r["speed"]): r for r in reference}
    for planner, speed in (("default", 2.5), ("report", 1.5)):
        code, out, _ = run_cli("fly", "map1", "--speed", speed, "--planner", planner, "--json")
        flown = json.loads(out)
        expected = {"repeat": 0}
        for key, value in flown.items():
            if isinstance(value, list):
                expected.update({f"{key}_{axis}": v for axis, v in zip("xyz", value)})
            else:
                expected[key] = value
        map_file = resolve_map_path("map1")  # fly's defaults (no profile, default gains), and the map's content
        digest = hashlib.sha256(map_file.read_bytes()).hexdigest()[:12]
        expected["settings"] = f"{settings_of(SimConfig(), None)}; map map1 ({map_file}) #{digest}"
        assert set(expected) == set(COLUMNS)
        row = json_safe(by_key[(planner, speed)])
        assert {k: row[k] for k in COLUMNS if k not in WALL_TIME_COLUMNS} == \
               {k: expected[k] for k in COLUMNS if k not in WALL_TIME_COLUMNS}
        assert code == (0 if row["status"] == OK else 1)


def test_resume_refuses_rows_flown_with_other_settings(tmp_path, run_cli):
    """A resumed sweep with another profile, seed or gain must not count the old rows as its own."""
    out, tiny = tmp_path / "a.csv", tmp_path / "tiny.json"
    tiny.write_text(json.dumps(TINY_MAP))
    base = ("sweep", tiny, "--speeds", "1", "--workers", "1", "--quiet", "--out", out)
    code, _, err = run_cli(*base)
    assert code in (0, 1), err
    before = out.read_bytes()
    for flags in (("--profile", "lab"), ("--gain-scale", "0.7"), ("--control-rate", "250")):
        code, _, err = run_cli(*base, "--resume", *flags)
        assert code == 2 and "flown with other settings" in err and err.count("\n") == 1, err
        assert out.read_bytes() == before
    code, _, err = run_cli(*base, "--resume")  # the same flags: nothing left to fly
    assert code in (0, 1) and out.read_bytes() == before, err
    assert settings_of(SimConfig(), None) in before.decode()


@pytest.mark.parametrize("suffix", [".jsonl", ".parquet"])
def test_the_same_sweep_twice_gives_the_same_rows(reference, suffix, tmp_path, run_cli):
    if suffix == ".parquet":
        pytest.importorskip("pyarrow", reason="parquet files need the parquet extra")
    out = tmp_path / f"again{suffix}"
    code, stdout, _ = run_cli("sweep", *GRID_ARGS, "--workers", "2", "--out", out)
    assert code == 0
    expected = map(json_safe, reference) if suffix == ".jsonl" else reference  # JSON has no inf
    assert without_wall_times(read_table(out)) == without_wall_times(expected)
    assert "| map1 | default | se3 | 4/4 |" in stdout


def test_killed_sweep_resumes_to_the_same_table(reference, tmp_path, run_cli):
    out = tmp_path / "killed.csv"
    proc = subprocess.Popen([sys.executable, "-m", "quadsim", "sweep", *GRID_ARGS, "--workers", "1",
                             "--out", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.monotonic() + 60
    try:
        while _complete_rows(out) < 3:
            assert proc.poll() is None and time.monotonic() < deadline, "the sweep ended before 3 rows"
            time.sleep(0.01)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the sweep and its worker: a process group of our own
        proc.wait()
    kept = _complete_rows(out)
    assert 3 <= kept < len(reference), "killed too late to test resuming"
    with out.open("a") as f:
        f.write("map1,default,9.0,0,reached_go")  # as if killed mid-write: half a row
    code, _, err = run_cli("sweep", *GRID_ARGS, "--out", out)
    assert code == 2 and "--resume" in err
    code, _, _ = run_cli("sweep", *GRID_ARGS, "--out", out, "--resume", "--quiet")
    assert code == 0
    assert without_wall_times(read_table(out)) == without_wall_times(reference)


# --- batched flights -------------------------------------------------------------------------

def test_batched_sweep_gives_the_per_flight_rows(reference, tmp_path, run_cli):
    """--batch 8 on 2 workers: two chunks of 4 flown by fly_batch; the rows are the per-flight
    ones (and so `quadsim fly --json`'s) but for the wall times."""
    out = tmp_path / "batched.csv"
    code, _, _ = run_cli("sweep", *GRID_ARGS, "--workers", "2", "--batch", "8", "--out", out, "--quiet")
    assert code == 0
    assert without_wall_times(read_table(out)) == without_wall_times(reference)


def _strip(rows) -> list[dict]:
    return [json_safe({k: v for k, v in r.items() if k not in WALL_TIME_COLUMNS}) for r in rows]


@pytest.fixture
def mixed_chunk(tmp_path):
    """A chunk with a flight on map1, a map with no path, a map text that breaks, another flight."""
    walled = tmp_path / "walled.json"
    walled.write_text(json.dumps(dict(TINY_MAP, blocks=[{"extents": [1.5, 1.7, 0, 3, 0, 2]}])))
    flights = make_tasks(["map1"], (2.0, 3.0), ("report",))
    task = flights[0]
    broken = SweepTask(task.map_name, task.map_source, "{not json", task.planner, 2.5)
    return [flights[0], make_tasks([walled], (2.0,))[0], broken, flights[1]]


def test_a_chunk_gives_each_task_its_own_row(mixed_chunk):
    rows = sweep.run_chunk(mixed_chunk)
    assert [r["status"] for r in rows] == [OK, NO_PATH, ERROR, OK]
    assert rows[2]["message"].startswith("JSONDecodeError:")
    assert _strip(rows) == _strip(run_task(t) for t in mixed_chunk)
    assert all(r["simulation_time"] > 0 for r in rows if r["status"] == OK)


def test_a_batch_that_raises_flies_its_chunk_one_by_one(mixed_chunk, monkeypatch):
    def broken_batch(simulators, trajectories):
        raise RuntimeError("injected batch failure")

    monkeypatch.setattr(worker, "fly_batch", broken_batch)
    assert _strip(sweep.run_chunk(mixed_chunk)) == _strip(run_task(t) for t in mixed_chunk)


def test_a_chunk_past_its_wall_time_limit_flies_one_by_one(monkeypatch):
    tasks = make_tasks(["map1"], (2.0, 3.0))
    monkeypatch.setattr(worker, "fly_batch", lambda simulators, trajectories: time.sleep(60))
    t0 = time.perf_counter()
    rows = sweep.run_chunk(tasks, flight_timeout=2.0)  # the chunk's limit: 2 x 2 s
    assert time.perf_counter() - t0 < 15
    assert [r["status"] for r in rows] == [OK, OK]


def test_a_worker_that_dies_in_a_chunk_takes_only_its_flight(tmp_path):
    out = tmp_path / "dies.csv"
    with RowTable(out) as table:
        run_sweep(make_tasks(["map1"], (2.0, 3.0), ("report",)), table, workers=1, flight=die_at_two, batch=2)
    rows = {r["speed"]: r for r in read_table(out)}
    assert rows[2.0]["status"] == ERROR and "BrokenProcessPool" in rows[2.0]["message"]
    assert rows[3.0]["status"] == OK


def test_chunk_size_batches_only_where_it_is_faster():
    engine = sweep.batch_engine()
    full = sweep.DEFAULT_BATCH[engine]
    assert sweep.chunk_size(None, None, 2) == full  # a stream of unknown length
    assert sweep.chunk_size(None, 1000 * full, 2) == full
    assert sweep.chunk_size(None, 8, 2) == 1  # chunks of 4 (or too few flights to compile for)
    assert sweep.chunk_size(8, 8, 2) == 4  # an explicit batch: every worker still gets a chunk
    assert sweep.chunk_size(1, 1000, 2) == 1


def test_a_batch_below_one_is_refused():
    with pytest.raises(sweep.SweepError, match="batch must be a whole number of flights >= 1"):
        sweep.run_tasks(make_tasks(["map1"], (2.0,)), batch=0)


def _complete_rows(path) -> int:
    return max(path.read_bytes().count(b"\n") - 1, 0) if path.exists() else 0


# --- failures become rows -------------------------------------------------------------------

def raise_at_two(task: SweepTask) -> dict:
    """A flight that raises at 2 m/s and flies otherwise (the error-injection hook)."""
    if task.speed == 2.0:
        raise RuntimeError("injected failure")
    return sweep.fly_task(task)


def die_at_two(task: SweepTask) -> dict:
    """A worker that dies outright at 2 m/s, as a crash in native code would."""
    if task.speed == 2.0:
        os._exit(3)
    return sweep.fly_task(task)


def thread_pools(task: SweepTask) -> dict:
    """The task's row, its message the threads of every BLAS and OpenMP pool in the worker."""
    import threadpoolctl

    row = sweep.fly_task(task)
    row["message"] = json.dumps([(i["internal_api"], i["num_threads"]) for i in threadpoolctl.threadpool_info()])
    return row


@pytest.mark.skipif((len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()) < 2,
                    reason="on one core BLAS runs one thread anyway")
def test_a_workers_blas_and_openmp_run_one_thread(tmp_path, monkeypatch):
    """A pool has a worker a core: a BLAS pool of a thread a core would spin on the others'."""
    for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):  # the worker's libraries start with 2, whatever the machine
        monkeypatch.setenv(name, "2")
    with RowTable(tmp_path / "t.csv") as table:
        run_sweep(make_tasks(["map1"], (2.0, 3.0), ("default",)), table, workers=1, flight=thread_pools, batch=1)
    pools = [json.loads(r["message"]) for r in read_table(tmp_path / "t.csv")]
    assert len(pools) == 2 and all(pools)
    assert all(threads == 1 for flown in pools for _, threads in flown), pools


def hang(task: SweepTask) -> dict:
    time.sleep(60)
    raise AssertionError("the wall-time limit did not stop the flight")


def test_a_flight_that_raises_becomes_an_error_row_and_the_sweep_goes_on(reference, tmp_path):
    out = tmp_path / "raises.csv"
    with RowTable(out) as table:
        run_sweep(make_tasks(**GRID), table, workers=2, flight=raise_at_two)
    rows = {(r["planner"], r["speed"]): r for r in read_table(out)}
    for planner in GRID["planners"]:
        bad = rows.pop((planner, 2.0))
        assert bad["status"] == ERROR and bad["flight_time"] is None
        assert bad["message"].startswith("RuntimeError: injected failure (at test_sweep.py:")
    assert without_wall_times(rows.values()) == without_wall_times(r for r in reference if r["speed"] != 2.0)


def test_a_worker_that_dies_becomes_an_error_row_and_a_fresh_pool_flies_on(tmp_path):
    out = tmp_path / "dies.csv"
    with RowTable(out) as table:
        run_sweep(make_tasks(["map1"], (2.0, 3.0), ("report",)), table, workers=1, flight=die_at_two)
    rows = {r["speed"]: r for r in read_table(out)}
    assert rows[2.0]["status"] == ERROR and "BrokenProcessPool" in rows[2.0]["message"]
    assert rows[3.0]["status"] == OK


def test_a_map_that_breaks_in_the_worker_is_an_error_row():
    task = make_tasks(["map1"], (2.0,))[0]
    broken = SweepTask(task.map_name, task.map_source, "{not json", task.planner, task.speed)
    row = run_task(broken)
    assert row["status"] == ERROR and row["message"].startswith("JSONDecodeError:")
    assert row["map"] == "map1" and row["speed"] == 2.0 and set(row) == set(COLUMNS)


def test_a_flight_past_its_wall_time_limit_is_a_wall_timeout_row():
    t0 = time.perf_counter()
    row = run_task(make_tasks(["map1"], (2.0,))[0], flight_timeout=0.2, flight=hang)
    assert time.perf_counter() - t0 < 5
    assert row["status"] == WALL_TIMEOUT and "0.2 s of wall time" in row["message"]


def test_no_path_is_a_no_path_row(tmp_path):
    walled = dict(TINY_MAP, blocks=[{"extents": [1.5, 1.7, 0, 3, 0, 2]}])  # a wall from side to side
    path = tmp_path / "walled.json"
    path.write_text(json.dumps(walled))
    row = run_task(make_tasks([path], (2.0,))[0])
    assert row["status"] == NO_PATH and row["map"] == "walled"


def test_recorded_flights_name_their_file(tmp_path):
    row = run_task(make_tasks(["map1"], (3.0,), record_dir=tmp_path / "rrd")[0])
    assert row["status"] == OK
    assert row["record"] == str(tmp_path / "rrd" / "map1_default_v3_r0.rrd")
    assert os.path.getsize(row["record"]) > 0
    light = run_task(make_tasks(["map1"], (3.0,), record_dir=tmp_path / "light", record_every=5)[0])
    assert 0 < os.path.getsize(light["record"]) < os.path.getsize(row["record"]) / 2


# --- the driver -------------------------------------------------------------------------------

class _CountingBackend:
    """Flies nothing: each 'flight' finishes at once; records how many were ever in the air."""

    workers = 2

    def __init__(self):
        self.in_air = self.most = 0

    def submit(self, task, flight_timeout, flight):
        self.in_air += 1
        self.most = max(self.most, self.in_air)
        return task

    def wait(self, handles):
        return [next(iter(handles))]

    def result(self, handle):
        self.in_air -= 1
        return sweep.failed_row(handle, ERROR, "not flown", None)

    def close(self, pending, abort=False):
        pass


def test_flights_in_the_air_stay_bounded_however_long_the_sweep():
    backend = _CountingBackend()
    tasks = (SweepTask("m", "m.json", "{}", "default", float(v)) for v in range(1, 1001))
    assert sum(1 for _ in runner._stream(backend, tasks, 1.0, None)) == 1000
    assert backend.most == 2 * backend.workers


def test_summary_per_map_planner_and_controller():
    def row(speed, status, flight_time=None, planner="default", controller="se3"):
        return dict(dict.fromkeys(COLUMNS), map="m", planner=planner, controller=controller, speed=speed,
                    repeat=0, status=status, flight_time=flight_time)

    rows = [row(1.0, OK, 9.0), row(2.0, OK, 6.0), row(3.0, "collision", 1.0), row(4.0, OK, 6.0),
            row(5.0, WALL_TIMEOUT), row(1.0, NO_PATH, planner="report")]
    default, report = summarize(rows)
    # 4.0 succeeded again, but above the failure at 3.0: the speed all flights reach is 2.0
    assert (default.flights, default.ok, default.max_ok_speed, default.first_failure_speed) == (5, 3, 2.0, 3.0)
    assert (default.fastest_time, default.fastest_speed) == (6.0, 2.0)  # a tie goes to the lower speed
    assert (report.ok, report.max_ok_speed, report.fastest_time) == (0, None, None)
    table = sweep.summary_markdown([default, report])
    assert "| m | report | se3 | 0/1 | - | 1 | - | - |" in table
    assert "all reached the goal up to (m/s) | first failure (m/s)" in table and sweep.summary.LEGEND in table
    mine, se3 = summarize([row(1.0, OK, 9.0, controller="mine.py:PD"), row(1.0, "collision")])
    assert (mine.controller, mine.ok, se3.controller, se3.ok) == ("mine.py:PD", 1, "se3", 0)


def test_plot_is_a_png(reference, tmp_path):
    pytest.importorskip("matplotlib", reason="plots need the plot extra")
    path = sweep.plot_sweep(reference, tmp_path / "sweep.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# --- the command line -----------------------------------------------------------------------

@pytest.mark.parametrize("args, message", [
    (["--speeds", "1:8"], "argument --speeds: speeds '1:8': a range is START:STOP:STEP"),
    (["--speeds", "2", "--planner", "default,fastest"], "unknown planner 'fastest'; choose from default"),
    (["--speeds", "2", "--repeat", "0"], "expected a whole number >= 1"),
    (["--speeds", "2", "--out", "rows.xlsx"], "rows.xlsx: a results file ends in .csv, .json, .jsonl, .parquet"),
    (["--speeds", "2", "--out", "nowhere/rows.csv"], "directory nowhere does not exist"),
    (["--speeds", "2", "--plot", "sweep.pdf"], "--plot sweep.pdf: the plot is a PNG"),
    (["--speeds", "2", "--record-rate", "100"], "--record-rate 100: there is nothing to record; add --record-dir"),
    (["--speeds", "2", "--record-dir", "rrd", "--record-rate", "7"], "must divide the control rate 500 Hz"),
])
def test_usage_errors_are_one_line_and_exit_2(args, message, run_cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, _, err = run_cli("sweep", "map1", *args)
    assert code == 2 and message in err and "Traceback" not in err


def test_a_map_without_start_or_goal_is_refused(tmp_path, run_cli):
    path = tmp_path / "rotorpy.json"
    path.write_text(json.dumps({"bounds": TINY_MAP["bounds"], "blocks": TINY_MAP["blocks"]}))
    code, _, err = run_cli("sweep", path, "--speeds", "2", "--out", tmp_path / "rows.csv")
    assert code == 2 and "has no 'start'" in err


@pytest.mark.parametrize("flag, module, extra", [
    (["--ray", "auto"], "ray", "ray"),
    (["--plot", "sweep.png"], "matplotlib", "plot"),
    (["--out", "rows.parquet"], "pyarrow", "parquet"),
])
def test_a_missing_extra_names_the_pip_command(flag, module, extra, run_cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setitem(sys.modules, module, None)  # makes `import module` raise ImportError
    code, _, err = run_cli("sweep", "map1", "--speeds", "2", *flag)
    assert code == 2 and f"pip install 'quadsim[{extra}]'" in err and err.count("\n") == 1
    assert not (tmp_path / "sweep.csv").exists()  # refused before flying anything


# --- Ray -------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def local_ray():
    """A Ray instance on this machine with 2 CPUs, started for these tests and stopped after."""
    ray = pytest.importorskip("ray", reason="ray is not installed (pip install 'quadsim[ray]')")
    # The workers import this module too, for the test hooks (`hang`).
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"PYTHONPATH": str(Path(__file__).parent)}})
    yield ray
    ray.shutdown()


def test_ray_and_the_local_pool_give_the_same_rows(local_ray, reference, tmp_path, run_cli):
    out = tmp_path / "ray.csv"
    code, _, _ = run_cli("sweep", *GRID_ARGS, "--ray", "auto", "--out", out, "--quiet")
    assert code == 0
    assert local_ray.is_initialized()  # an existing connection is used, and left open
    assert without_wall_times(read_table(out)) == without_wall_times(reference)


def test_ray_flies_chunks_to_the_same_rows(local_ray, reference):
    rows = list(sweep.run_tasks(make_tasks(**GRID), ray_address="auto", batch=4))
    assert without_wall_times(rows) == without_wall_times(reference)


def test_ray_flights_past_their_wall_time_limit_are_rows(local_ray, tmp_path):
    tasks = make_tasks(["map1"], (2.0,))
    rows = list(sweep.run_tasks(tasks, ray_address="auto", flight_timeout=0.5, flight=hang))
    assert [r["status"] for r in rows] == [WALL_TIMEOUT]


# --- results files ---------------------------------------------------------------------------

def _synthetic_row(speed: float) -> dict:
    return sweep.failed_row(SweepTask("m", "m.json", "{}", "default", speed), ERROR, "not flown", 0.0)


def _write_and_die(out: Path, *speeds: float) -> None:
    """A real sweep process that writes rows at `speeds` to `out` and is killed (SIGKILL)."""
    code = ("import os, signal, sys\n"
            "from quadsim import sweep\n"
            "table = sweep.RowTable(sys.argv[1], resume=True)\n"
            "for v in sys.argv[2:]:\n"
            "    table.write(sweep.failed_row(sweep.SweepTask('m', 'm.json', '{}', 'default', float(v)),\n"
            "                                 sweep.ERROR, 'not flown', 0.0))\n"
            "os.kill(os.getpid(), signal.SIGKILL)\n")
    proc = subprocess.run([sys.executable, "-c", code, str(out), *map(str, speeds)], cwd=Path(__file__).parents[1])
    assert proc.returncode == -signal.SIGKILL


def test_a_killed_parquet_sweep_keeps_its_journal_and_resume_folds_it_in(tmp_path):
    pytest.importorskip("pyarrow", reason="parquet files need the parquet extra")
    out = tmp_path / "rows.parquet"
    _write_and_die(out, 1.0)
    journal = tmp_path / "rows.parquet.partial.csv"
    assert journal.exists() and not out.exists()
    with pytest.raises(sweep.SweepError, match="already holds 1 rows; resume"):
        RowTable(out)
    with RowTable(out, resume=True) as table:
        assert table.done == {("m", "default", "se3", 1.0, 0)}
        table.write(_synthetic_row(2.0))
    assert [r["speed"] for r in read_table(out)] == [1.0, 2.0] and not journal.exists()


def test_a_file_that_is_not_a_sweep_is_left_alone(tmp_path):
    out = tmp_path / "other.csv"
    out.write_text("a,b\n1,2\n")
    with pytest.raises(sweep.SweepError, match="not a quadsim sweep's; choose another file"):
        RowTable(out, resume=True)
    assert out.read_text() == "a,b\n1,2\n"


def test_another_versions_table_is_named_as_such_and_left_alone(tmp_path):
    out = tmp_path / "old.csv"
    header = ",".join(c for c in sweep.COLUMNS if c != "rotor_limit_steps") + ",extra_metric\n"
    out.write_text(header)
    with pytest.raises(sweep.SweepError, match=r"another quadsim version's sweep table \(missing rotor_limit_steps; "
                                               r"unknown extra_metric\); resume it with that version"):
        RowTable(out, resume=True)
    assert out.read_text() == header


def test_a_sweep_that_never_starts_leaves_no_file(tmp_path):
    out = tmp_path / "rows.csv"
    with pytest.raises(sweep.SweepError, match="workers must be a whole number >= 1"):
        with RowTable(out) as table:
            run_sweep(make_tasks(["map1"], (2.0,)), table, workers=0)
    assert not out.exists()
