"""Nothing mixed, nothing silent, nothing unbounded (issue 26): every case is a real failure made
here, never mocked: FIFOs, device nodes and links in tmp_path, a second sweep process on the same
file, input files edited between a sweep and its resume, and costs that would not finish.

    1. inputs are regular files, refused unopened otherwise (a FIFO blocks its reader)
    2. writers replace only their own kind of file, unless --force
    3. one sweep table, whatever name reaches it
    4. a resumed sweep refuses rows flown on other inputs, naming the input
    5. a finished parquet table resumes
    6. costs are estimated before anything is allocated or stepped
    7. what the messages and summaries say is true
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from conftest import TINY_MAP
from test_failures import char_device, one_error_line, quadsim

from quadsim import sweep
from quadsim.cli import EXIT_BAD_INPUT
from quadsim.errors import MapError, QuadsimError, RecordingError, SweepError
from quadsim.limits import MAX_FLIGHT_TIME, MAX_FLIGHT_WALL_TIME, MAX_SWEEP_FLIGHTS
from quadsim.sweep import RowTable, failed_row, make_tasks, read_table
from quadsim.world import load_world

ROOT = Path(__file__).resolve().parents[1]
MAPS = ROOT / "quadsim" / "maps"


@contextmanager
def refused_within(seconds: float = 30.0):
    """Fail, instead of hanging the suite, when the block takes longer (a blocked open of a FIFO
    is interrupted by the alarm)."""
    def timeout(signum, frame):
        raise AssertionError(f"still running after {seconds:g} s: blocked on the input?")

    previous = signal.signal(signal.SIGALRM, timeout)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def special(kind: str, path: Path) -> Path:
    """A FIFO, a character device (null), a directory, or a symlink to a FIFO, at `path`."""
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "device":
        char_device(path, 1, 3)
    elif kind == "directory":
        path.mkdir()
    else:
        os.mkfifo(path.with_name(f"real-{path.name}"))
        path.symlink_to(path.with_name(f"real-{path.name}"))
    return path


def tiny_map_at(path: Path, **changes) -> Path:
    path.write_text(json.dumps({**TINY_MAP, **changes}))
    return path


# --- 1. inputs are regular files ---------------------------------------------------------------

INPUTS = {  # what is read -> (its file name, the command line that reads it)
    "map": ("m.json", lambda f, d: ["check", f]),
    "profile": ("p.json", lambda f, d: ["fly", d / "tiny.json", "--profile", f]),
    "controller plug-in": ("ctl.py", lambda f, d: ["fly", d / "tiny.json", "--controller", f"{f}:PD"]),
    "planner plug-in": ("plan.py", lambda f, d: ["plan", d / "tiny.json", "--planner", f"{f}:plan"]),
    "lab script": ("lab.py", lambda f, d: ["run", f, "--map", d / "tiny.json"]),
    "recording": ("f.rrd", lambda f, d: ["replay", f, "--screenshot", d / "out.png"]),
    "mesh": ("m.stl", lambda f, d: ["check", d / "with_mesh.json"]),
}


@pytest.mark.parametrize("kind", ["fifo", "device", "link to a fifo"])
@pytest.mark.parametrize("what", INPUTS)
def test_an_input_that_is_not_a_regular_file_is_refused_without_blocking(tmp_path, run_cli, what, kind):
    name, command = INPUTS[what]
    tiny_map_at(tmp_path / "tiny.json")
    (tmp_path / "with_mesh.json").write_text(json.dumps(
        {**TINY_MAP, "shapes": [{"type": "mesh", "name": "m", "file": "m.stl", "position": [3, 1, 1]}]}))
    target = special(kind, tmp_path / name)
    with refused_within():
        code, out, err = run_cli(*command(target, tmp_path))
    assert code == EXIT_BAD_INPUT, err
    assert "not a regular file" in err and len(err.strip().splitlines()) == 1, err


def test_a_fifo_map_in_a_shell_exits_2_at_once(tmp_path):
    """The issue's case, as a shell runs it: `mkfifo fifo.json; quadsim check fifo.json`."""
    os.mkfifo(tmp_path / "fifo.json")
    done = quadsim("check", tmp_path / "fifo.json", timeout=60)
    assert done.returncode == EXIT_BAD_INPUT and "is a FIFO, not a regular file" in one_error_line(done.stderr)


@pytest.mark.parametrize("kind", ["fifo", "directory"])
def test_library_readers_refuse_special_files_too(tmp_path, kind):
    """The readers Python users call: maps, trajectory CSVs (a lab script's upload_trajectory),
    sweep tables (read_table), recordings."""
    from quadsim.planning.export import load_crazyflie_csv
    from quadsim.record.replay import check_recording

    for name, read, error in (("m.json", load_world, MapError), ("t.csv", load_crazyflie_csv, QuadsimError),
                              ("rows.csv", lambda p: list(read_table(p)), SweepError),
                              ("f.rrd", check_recording, RecordingError)):
        path = special(kind, tmp_path / name)
        with refused_within(), pytest.raises(error, match=r"is a (FIFO|directory)"):
            read(path)


# --- 2. writers replace only their own kind ----------------------------------------------------

@pytest.fixture
def foreign(tmp_path):
    """foreign(name) -> a file of someone else's at tmp_path/name, and its bytes."""
    def make(name: str, data: bytes = b"my notes, not quadsim's\n") -> tuple[Path, bytes]:
        path = tmp_path / name
        path.write_bytes(data)
        return path, data

    return make


def test_fly_record_over_a_text_file_is_refused_before_flying_and_replaces_it_with_force(foreign, tiny_map, run_cli):
    notes, data = foreign("notes.rrd")
    t0 = time.perf_counter()
    code, out, err = run_cli("fly", tiny_map, "--record", notes)
    assert code == EXIT_BAD_INPUT and out == "" and time.perf_counter() - t0 < 10, err
    assert "--record" in err and "not a rerun recording" in err and "--force" in err and notes.read_bytes() == data
    code, _, err = run_cli("fly", tiny_map, "--record", notes, "--force", "--quiet")
    assert code == 0, err
    assert notes.read_bytes()[:3] == b"RRF"
    code, _, err = run_cli("fly", tiny_map, "--record", notes, "--quiet")  # its own kind: replaced as before
    assert code == 0, err


def test_compile_over_a_text_file_and_generate_over_a_mesh_are_refused(foreign, tiny_map, run_cli):
    notes, data = foreign("notes.txt")
    code, _, err = run_cli("compile", tiny_map, "-o", notes)
    assert code == EXIT_BAD_INPUT and "not a MuJoCo scene written by quadsim compile" in err
    assert notes.read_bytes() == data
    code, _, err = run_cli("compile", tiny_map, "-o", notes, "--force")
    assert code == 0 and notes.read_text().startswith('<mujoco model="quadsim_tiny"'), err
    mesh, stl = foreign("arch.stl", (MAPS / "arch.stl").read_bytes())  # a mesh another map uses
    code, _, err = run_cli("generate", "forest", "-o", mesh)
    assert code == EXIT_BAD_INPUT and "not a map" in err and mesh.read_bytes() == stl
    code, _, err = run_cli("generate", "forest", "-o", mesh, "--force")
    assert code == 0 and "bounds" in json.loads(mesh.read_text()), err
    code, _, err = run_cli("generate", "forest", "-o", mesh, "--seed", "1")  # a map now: its own kind
    assert code == 0, err


def test_every_writer_names_its_kind_and_leaves_a_foreign_file_alone(foreign, tiny_map, run_cli, tmp_path):
    pytest.importorskip("matplotlib", reason="plots need the plot extra")
    cases = [(["plan", tiny_map, "--export"], "t.csv", "Crazyflie trajectory CSV"),
             (["fly", tiny_map, "--plot"], "f.png", "a PNG image"),
             (["step", "--duration", "1", "--plot"], "s.png", "a PNG image"),
             (["sweep", tiny_map, "--speeds", "2", "--out", tmp_path / "r.csv", "--plot"], "w.png", "a PNG image")]
    for args, name, kind in cases:
        path, data = foreign(name)
        code, _, err = run_cli(*args, path)
        assert code == EXIT_BAD_INPUT and kind in err and "--force" in err, (args, err)
        assert path.read_bytes() == data
    assert not (tmp_path / "r.csv").exists()  # refused before flying


def test_every_writer_replaces_its_own_file_without_force(tiny_map, run_cli, tmp_path):
    """A second run over the first one's output replaces it: the file is of the writer's own kind
    (a Crazyflie CSV's header is longer than the bytes a kind is usually told from)."""
    pytest.importorskip("matplotlib", reason="plots need the plot extra")
    cases = [["plan", tiny_map, "--export", tmp_path / "t.csv"], ["fly", tiny_map, "--quiet", "--record", tmp_path / "f.rrd"],
             ["fly", tiny_map, "--quiet", "--plot", tmp_path / "f.png"], ["compile", tiny_map, "-o", tmp_path / "s.xml"],
             ["generate", "forest", "--seed", "1", "-o", tmp_path / "g.json"]]
    for args in cases:
        for _ in range(2):
            code, _, err = run_cli(*args)
            assert code == 0, (args, err)


def test_an_empty_file_is_anyones_and_the_library_says_force(tmp_path):
    from quadsim.atomic import FileKind, write_atomically

    kind = FileKind("a test file", magic=b"TEST")
    empty = tmp_path / "empty.bin"
    empty.touch()
    write_atomically(empty, b"TEST 1", kind=kind)
    other = tmp_path / "other.bin"
    other.write_bytes(b"someone else's")
    with pytest.raises(QuadsimError, match=r"not a test file.*force=True"):
        write_atomically(other, b"TEST 2", kind=kind)
    write_atomically(other, b"TEST 2", kind=kind, force=True)
    assert empty.read_bytes() == b"TEST 1" and other.read_bytes() == b"TEST 2"


def test_sweep_force_starts_a_table_over_and_is_not_for_resume(tmp_path, run_cli):
    out = tmp_path / "rows.csv"
    out.write_text("not a sweep's table\n")
    base = ("sweep", tiny_map_at(tmp_path / "tiny.json"), "--speeds", "2", "--workers", "1", "--quiet", "--out", out)
    code, _, err = run_cli(*base)
    assert code == EXIT_BAD_INPUT and "not a quadsim sweep's" in err
    code, _, err = run_cli(*base, "--force")
    assert code == 0 and len(list(read_table(out))) == 1, err
    code, _, err = run_cli(*base)
    assert code == EXIT_BAD_INPUT and "(--resume)" in err and "(--force)" in err
    code, _, err = run_cli(*base, "--resume", "--force")
    assert code == EXIT_BAD_INPUT and "give one" in err


# --- 3. one table, whatever name reaches it ---------------------------------------------------

SLOW_SWEEP = ["sweep", "map1", "--speeds", "0.6:1.2:0.1", "--repeat", "50", "--workers", "1", "--batch", "1",
              "--quiet"]  # 350 flights: minutes; the test stops it long before


def test_a_second_sweep_through_a_symlink_to_a_running_sweeps_table_is_refused(tmp_path):
    """The issue's case: one sweep writing conc3.csv, another writing sub/link.csv -> ../conc3.csv."""
    table = tmp_path / "conc3.csv"
    (tmp_path / "sub").mkdir()
    link = tmp_path / "sub" / "link.csv"
    link.symlink_to("../conc3.csv")
    first = subprocess.Popen([sys.executable, "-m", "quadsim", *SLOW_SWEEP, "--out", str(table), "--resume"],
                             cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not (table.exists() and len(table.read_text().splitlines()) >= 2):
            assert first.poll() is None and time.monotonic() < deadline, "the first sweep ended before its first row"
            time.sleep(0.05)
        second = quadsim(*SLOW_SWEEP, "--out", link, "--resume")
        assert second.returncode == EXIT_BAD_INPUT
        assert f"another sweep (pid {first.pid}) is writing it" in one_error_line(second.stderr)
    finally:
        os.killpg(first.pid, signal.SIGKILL)
        first.communicate()
    rows = list(read_table(table))
    assert len(rows) == len({(r["speed"], r["repeat"]) for r in rows}) >= 1  # no setting twice


def _task(world_file: Path, speed: float = 1.0, **kwargs):
    return make_tasks([world_file], [speed], **kwargs)[0]


def test_tables_are_one_file_whatever_the_name_and_hard_links_are_refused(tmp_path):
    pytest.importorskip("pyarrow", reason="parquet files need the parquet extra")
    tiny = tiny_map_at(tmp_path / "tiny.json")
    real, link = tmp_path / "real.parquet", tmp_path / "link.parquet"
    link.symlink_to(real.name)
    with RowTable(real) as table:
        with pytest.raises(SweepError, match=r"another sweep .* is writing it \(the file .*real.parquet\)"):
            RowTable(link, resume=True)
        table.write(failed_row(_task(tiny), sweep.ERROR, "not flown", None))
        assert (tmp_path / f"real.parquet{sweep.JOURNAL_SUFFIX}").exists()  # beside the file, not the link
    assert link.is_symlink() and len(list(read_table(real))) == 1
    twin = tmp_path / "twin.csv"
    with RowTable(tmp_path / "one.csv") as table:
        table.write(failed_row(_task(tiny), sweep.ERROR, "not flown", None))
    os.link(tmp_path / "one.csv", twin)
    with pytest.raises(SweepError, match="has 2 names"):
        RowTable(twin, resume=True)


# --- 4. a resume over changed inputs is refused, naming them ------------------------------------

MESH_MAP = {"bounds": {"extents": [0, 4, 0, 3, 0, 2]}, "start": [0.5, 0.5, 1.0], "goal": [3.5, 2.5, 1.0],
            "shapes": [{"type": "mesh", "name": "rock", "file": "rock.stl", "position": [2, 1.5, 0.4]}]}
CONTROLLER = "from quadsim.control.pid import PID as PD  # {}\n"
PLANNER = "import numpy as np\n\ndef plan(world, start, goal, speed):  # {}\n    return np.array([start, goal])\n"


@pytest.fixture
def inputs(tmp_path):
    """The files a sweep reads, made here, and the sweep's tasks over them."""
    import trimesh

    trimesh.creation.box([0.4, 0.4, 0.4]).export(tmp_path / "rock.stl")
    (tmp_path / "mesh.json").write_text(json.dumps(MESH_MAP))
    (tmp_path / "wind.json").write_text(json.dumps({"wind": {"steady": [1.0, 0, 0]}, "aero": {"rotor_drag": True}}))
    (tmp_path / "ctl.py").write_text(CONTROLLER.format(1))
    (tmp_path / "planner.py").write_text(PLANNER.format(1))

    def tasks():
        from quadsim.profiles import load_profile

        return make_tasks([tmp_path / "mesh.json"], [1.0, 2.0], [f"{tmp_path}/planner.py:plan"],
                          controllers=[f"{tmp_path}/ctl.py:PD"], profile=load_profile(tmp_path / "wind.json"),
                          profile_files=[tmp_path / "wind.json"])

    return tmp_path, tasks


def _expected(tasks) -> dict:
    return {(t.map_name, t.planner, t.controller): t.settings for t in tasks}


def _flown(out: Path, tasks) -> bytes:
    """A table holding rows of the first task (written as a sweep writes them, unflown)."""
    with RowTable(out) as table:
        table.write(failed_row(tasks[0], sweep.ERROR, "not flown", None))
    return out.read_bytes()


@pytest.mark.parametrize("edit, names", [
    (lambda d: (d / "mesh.json").write_text(json.dumps({**MESH_MAP, "goal": [3.5, 2.4, 1.0]})), "map mesh"),
    (lambda d: __import__("trimesh").creation.box([0.5, 0.4, 0.4]).export(d / "rock.stl"), "mesh rock"),
    (lambda d: (d / "wind.json").write_text(json.dumps({"wind": {"steady": [1.0, 0, 0]}, "aero": {"rotor_drag": True},
                                                        "seed": 0})), "profile wind"),
    (lambda d: (d / "ctl.py").write_text(CONTROLLER.format(2)), "controller"),
    (lambda d: (d / "planner.py").write_text(PLANNER.format(2)), "planner"),
])
def test_a_resume_after_an_input_file_changed_is_refused_naming_it(inputs, edit, names):
    folder, tasks = inputs
    out = folder / "rows.csv"
    before = _flown(out, tasks())
    with RowTable(out, resume=True, settings=_expected(tasks())):
        pass  # the same inputs: resumes
    edit(folder)
    with pytest.raises(SweepError, match=rf"{names}.* changed since its rows were flown"):
        RowTable(out, resume=True, settings=_expected(tasks()))
    assert out.read_bytes() == before


def test_the_issues_case_a_block_edited_between_a_sweep_and_its_resume(tmp_path, run_cli):
    """`sweep mm/map1.json --speeds 1,2`, an edit to one block, `--speeds 1,2,3 --resume`: exit 2."""
    (tmp_path / "mm").mkdir()
    map1 = tmp_path / "mm" / "map1.json"
    map1.write_bytes((MAPS / "map1.json").read_bytes())
    out = tmp_path / "a.csv"
    code, _, err = run_cli("sweep", map1, "--speeds", "1,2", "--out", out, "--quiet", "--workers", "1")
    assert code == 0, err
    before = out.read_bytes()
    data = json.loads(map1.read_text())
    data["blocks"][0]["extents"][1] += 0.1
    map1.write_text(json.dumps(data))
    code, _, err = run_cli("sweep", map1, "--speeds", "1,2,3", "--out", out, "--quiet", "--resume")
    assert code == EXIT_BAD_INPUT and f"map map1 ({map1}) changed since its rows were flown" in one_error_line(err)
    assert out.read_bytes() == before


def test_a_map_given_under_another_spelling_of_its_path_resumes(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    tiny = tiny_map_at(tmp_path / "tiny.json")
    out = tmp_path / "rows.csv"
    _flown(out, make_tasks([tiny], [1.0]))
    with RowTable(out, resume=True, settings=_expected(make_tasks(["./tiny.json"], [1.0]))) as table:
        assert len(table.done) == 1


# --- 5. a finished parquet table resumes ----------------------------------------------------------

def test_resuming_a_finished_parquet_sweep_twice_changes_nothing(tmp_path, run_cli):
    """The issue's case: `sweep map1 --speeds 1,2 --out small.parquet --resume`, twice (a traceback:
    FileNotFoundError small.parquet.partial.csv)."""
    pytest.importorskip("pyarrow", reason="parquet files need the parquet extra")
    out = tmp_path / "small.parquet"
    args = ("sweep", tiny_map_at(tmp_path / "tiny.json"), "--speeds", "1,2", "--out", out, "--resume",
            "--workers", "1")
    code, _, err = run_cli(*args)
    assert code == 0, err
    before = out.read_bytes()
    for _ in range(2):
        code, stdout, err = run_cli(*args)
        assert code == 0 and "Traceback" not in err and "2 rows in" in stdout, err
        assert out.read_bytes() == before and not Path(f"{out}{sweep.JOURNAL_SUFFIX}").exists()


# --- 6. costs estimated up front ---------------------------------------------------------------------

# The issue's cases, each in a process of its own with 2 GB of address space: a refusal, not a
# MemoryError, an OOM kill or a hang.
CANNOT_FINISH = [
    (["sweep", "map1", "--speeds", "1,2", "--repeat", "1000000000"], "MAX_SWEEP_FLIGHTS"),
    (["fly", "map1", "--physics-timestep", "1e-9"], "MAX_PHYSICS_STEPS"),
    (["fly", "map1", "--profile", '{"wind": {"gusts": {"rate": 1e9, "speed": 1}}, "aero": {"rotor_drag": true}}'],
     "key 'wind.gusts.rate' must be <= 10"),
    (["fly", "map1", "--profile", '{"wind": {"dryden": {"intensity": [1, 1, 1], "airspeed": 1e-9}}, '
                                  '"aero": {"rotor_drag": true}}'], "MAX_STEPS"),
    (["generate", "forest", "--density", "1e9"], "MAX_GENERATED_OBSTACLES"),
]
# The other inputs found to cost without bound, refused in this process.
UNBOUNDED = [
    (["sweep", "map1", "--speeds", "1", "--vary", "payload.mass=0:0.01:0.000002", "--vary",
      "wind.steady.0=0:1:0.0002"], "MAX_SWEEP_FLIGHTS"),
    (["sweep", "map1", "--speeds", "1", "--workers", "100000"], "MAX_WORKERS_PER_CORE"),
    (["sweep", "map1", "--speeds", "1", "--flight-timeout", "1e300"], f"at most {MAX_FLIGHT_WALL_TIME:g}"),
    (["fly", "map1", "--control-rate", "1e-6"], f"more than the {MAX_FLIGHT_TIME:g} s"),
    (["fly", "map1", "--profile", json.dumps({"wind": {"steady": [1, 0, 0], "zones": [{"extents": [0, 1, 0, 1, 0, 1]}]
                                                        * 1000}, "aero": {"rotor_drag": True}})], "MAX_WIND_ZONES"),
    (["generate", "maze", "--cell", "1e-6"], "MAX_GENERATED_OBSTACLES"),
    (["generate", "windows", "--walls", "100000000"], "MAX_GENERATED_OBSTACLES"),
    (["generate", "hoops", "--hoops", "100000000"], "MAX_GENERATED_OBSTACLES"),
    (["generate", "city", "--lot", "1e-6"], "MAX_GENERATED_OBSTACLES"),
    (["generate", "city", "--size", "1e308", "1e308", "1e308"], "MAX_VOXELS"),
]


def _command(tmp_path: Path, args: list) -> list:
    """`args` with a profile's JSON in a file, and the output each command writes in tmp_path."""
    args = [a if not a.startswith("{") else _profile(tmp_path, a) for a in args]
    return args + {"generate": ["-o", tmp_path / "g.json"], "sweep": ["--out", tmp_path / "rows.csv", "--quiet"]
                   }.get(args[0], [])


@pytest.mark.parametrize("args, says", CANNOT_FINISH)
def test_what_cannot_finish_is_refused_in_one_line_before_it_starts(tmp_path, args, says):
    def two_gigabytes():
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))

    t0 = time.perf_counter()
    done = quadsim(*_command(tmp_path, args), timeout=120, preexec_fn=two_gigabytes)
    assert done.returncode == EXIT_BAD_INPUT and says in one_error_line(done.stderr), done.stderr
    assert time.perf_counter() - t0 < 60
    assert not (tmp_path / "rows.csv").exists() and not (tmp_path / "g.json").exists()


@pytest.mark.parametrize("args, says", UNBOUNDED)
def test_every_input_that_sets_a_cost_is_bounded(tmp_path, run_cli, args, says):
    t0 = time.perf_counter()
    code, out, err = run_cli(*_command(tmp_path, args))
    assert code == EXIT_BAD_INPUT and says in one_error_line(err) and time.perf_counter() - t0 < 30, err
    assert not (tmp_path / "rows.csv").exists() and not (tmp_path / "g.json").exists()


def _profile(folder: Path, text: str) -> Path:
    path = folder / "profile.json"
    path.write_text(text)
    return path


def test_a_sweep_too_large_is_refused_before_a_task_is_built():
    with pytest.raises(QuadsimError, match=rf"1 speeds x 1000000000 repeats: 1,000,000,000 flights, more than "
                                           rf"the {MAX_SWEEP_FLIGHTS:,} allowed"):
        make_tasks(["map1"], [1.0], repeat=1_000_000_000)


def test_a_dead_time_or_latency_past_a_second_is_refused_in_one_line():
    """motors.delay and imu.latency of 1e9 s built their delay lines up front (MemoryError at t=0):
    the profile now bounds both at 1 s, hundreds of control steps."""
    from quadsim.profiles import load_profile

    for key, field in (("motors", "delay"), ("imu", "latency")):
        with pytest.raises(QuadsimError, match=rf"key '{key}.{field}' must be <= 1 s, got 1e\+09"):
            load_profile({key: {field: 1e9}})


# --- 7. messages and summaries say what is true --------------------------------------------------

def test_the_flown_path_at_one_control_step_a_second_is_measured_to_where_the_flight_ended(run_cli):
    """`--control-rate 1` printed "path length 0.000 m flown" of a vehicle that fell about 1 m: its
    two logged steps were both before the fall."""
    from quadsim.mission import fly
    from quadsim.sim import SimConfig

    world = load_world("map1")
    result = fly(world, speed=1.5, config=SimConfig(control_rate=1.0))
    m, moved = result.metrics, float(np.linalg.norm(result.flight.end_position - world.start))
    assert len(result.flight.log) == 2 and moved > 0.5
    assert m.path_length >= moved and m.mean_speed == pytest.approx(m.path_length / m.flight_time)
    assert m.max_speed >= m.mean_speed > 0
    code, out, _ = run_cli("fly", "map1", "--control-rate", "1")
    assert f"path length       {m.path_length:.3f} m flown" in out and "0.000 m flown" not in out


def test_a_slowed_plan_says_the_timing_asked_for_the_speed_not_the_user(tmp_path, run_cli):
    """A user planner's straight line on a 200 m hall: Eqn. 7 times it at a mean far above the
    requested 3 m/s, which the vehicle cannot fly; the warning said "the requested speed 3 m/s is
    beyond what the vehicle can fly ... slowed to a mean of 18.51 m/s"."""
    hall = tmp_path / "hall.json"
    hall.write_text(json.dumps({"bounds": {"extents": [0, 200, 0, 10, 0, 3]}, "start": [1, 1, 1],
                                "goal": [199, 9, 1], "resolution": 0.5}))
    (tmp_path / "line.py").write_text("import numpy as np\n\ndef line(world, start, goal, speed):\n"
                                      "    return np.array([start, goal])\n")
    from quadsim.planning.pipeline import plan
    from quadsim.planning.timing import segment_durations

    for planner in (f"{tmp_path}/line.py:line", "default"):
        code, out, err = run_cli("plan", hall, "--planner", planner, "--speed", "3", "--json")
        result = json.loads(out)
        length = float(np.hypot(198, 8))
        timed = length / float(segment_durations(np.array([[1, 1, 1], [199, 9, 1.0]]), 3.0).sum())
        assert code == 0 and result["speed_capped"], err
        assert "timed its path from the requested v_avg of 3 m/s to a mean of" in err
        stated = float(err.split("to a mean of ")[1].split(" m/s")[0])
        assert stated == pytest.approx(timed, rel=0.05) and stated > 3.0  # the line's own Eqn. 7 mean
        slowed = float(err.split("slowed the trajectory to a mean of ")[1].split(" m/s")[0])
        assert slowed == pytest.approx(result["path_length"] / result["total_time"], abs=0.01) and slowed < stated
    assert plan(load_world(hall), speed=3.0).cap_message() is not None


def test_summaries_count_only_speeds_below_the_first_failure_and_group_by_varied_value():
    def row(speed, status, latency):
        return dict(dict.fromkeys(sweep.COLUMNS), map="m", planner="default", controller="se3", speed=speed,
                    repeat=0, status=status, flight_time=1.0, **{"mocap.latency": latency})

    rows = [row(3.5, sweep.OK, 0.0), row(4.5, "collision", 0.0), row(5.5, sweep.OK, 0.0),
            row(3.5, sweep.OK, 0.03), row(4.5, sweep.OK, 0.03), row(5.5, sweep.OK, 0.03)]
    slow, fast = sweep.summarize(rows)
    assert (slow.varied, slow.max_ok_speed, slow.first_failure_speed) == ((("mocap.latency", 0.0),), 3.5, 4.5)
    assert (fast.varied, fast.max_ok_speed, fast.first_failure_speed) == ((("mocap.latency", 0.03),), 5.5, None)
    table = sweep.summary_markdown([slow, fast])
    assert "| controller | mocap.latency | reached goal |" in table and "| se3 | 0.03 | 3/3 | 5.5 |" in table
