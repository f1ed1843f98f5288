"""Nothing lost, nothing lied about (issue 16): every failure is reproduced for real, never
mocked: a small tmpfs mounted here is a full disk, RLIMIT_FSIZE in a subprocess is a file-size
limit, device nodes and FIFOs are made in tmp_path, signals go to real processes."""

from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import TINY_MAP

from quadsim import atomic, sweep
from quadsim.cli import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_WRITE_FAILED
from quadsim.errors import LimitError, MapError, WriteError
from quadsim.limits import MAX_FLIGHT_TIME, MAX_SPEED
from quadsim.record.metrics import min_clearance
from quadsim.record.recording import record_flight
from quadsim.sweep import RowTable, read_table
from quadsim.world import World, load_world, world_from_dict
from quadsim.world.files import MAX_MAP_BYTES

ROOT = Path(__file__).resolve().parents[1]


def quadsim(*args, timeout=180, **kwargs) -> subprocess.CompletedProcess:
    """`quadsim ARGS` in a process of its own (what a shell runs)."""
    return subprocess.run([sys.executable, "-m", "quadsim", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT, **kwargs)


def one_error_line(stderr: str) -> str:
    """The command's verdict: its last stderr line, an `error: ...`, and no traceback."""
    assert "Traceback" not in stderr, stderr
    last = stderr.strip().splitlines()[-1]
    assert last.startswith("error: "), stderr
    return last


@pytest.fixture
def disk(tmp_path):
    """mount(size) -> a folder on a tmpfs of `size` bytes (a real full disk), unmounted after."""
    mounted = []

    def mount(size: str) -> Path:
        folder = tmp_path / f"disk{len(mounted)}"
        folder.mkdir()
        if shutil.which("mount") is None:
            pytest.skip("no mount command here to make a small disk")
        done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)],
                              capture_output=True, text=True)
        if done.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs here (needs root): {done.stderr.strip()}")
        mounted.append(folder)
        return folder

    yield mount
    for folder in mounted:
        subprocess.run(["umount", "-l", str(folder)], capture_output=True)


def char_device(path: Path, major: int, minor: int) -> Path:
    """A character device node of our own (1, 3 is null, 1, 5 zero, 1, 7 full)."""
    try:
        os.mknod(path, 0o666 | stat.S_IFCHR, os.makedev(major, minor))
        with open(path, "rb" if minor == 5 else "wb"):
            pass
    except OSError as e:
        pytest.skip(f"cannot make a device node here: {e.strerror}")
    return path


@pytest.fixture(scope="module")
def flown():
    world = world_from_dict(TINY_MAP, name="tiny")
    from quadsim.mission import fly

    result = fly(world, speed=2.0)
    return result.world, result.flight, result.plan


# --- 1. a failed write is a failure -----------------------------------------------------------

@pytest.mark.parametrize("size", ["64k", "600k"])  # before the first frame, and in the middle of the file
def test_a_recording_on_a_full_disk_raises_and_leaves_nothing(flown, disk, size):
    folder = disk(size)
    with pytest.raises(WriteError, match=r"x\.rrd: the recording could not be written in full "
                                         r"\(No space left on device\); nothing was left under this name"):
        record_flight(folder / "x.rrd", *flown)
    assert os.listdir(folder) == []


def test_fly_on_a_full_disk_exits_4_keeps_the_result_and_leaves_nothing(disk, tiny_map):
    folder = disk("300k")
    done = quadsim("fly", tiny_map, "--record", folder / "x.rrd", "--json")
    assert done.returncode == EXIT_WRITE_FAILED == 4
    result = json.loads(done.stdout)  # the flight's result, with no recording to point at
    assert result["status"] == "reached_goal" and result["record"] is None
    assert "No space left on device" in one_error_line(done.stderr)
    assert os.listdir(folder) == []


def test_fly_past_the_file_size_limit_exits_4(tmp_path, tiny_map):
    def limit():  # ulimit -f 200 (kB), and SIGXFSZ ignored so that writes fail with EFBIG
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (200_000, 200_000))

    out = tmp_path / "out"
    out.mkdir()
    done = quadsim("fly", tiny_map, "--record", out / "x.rrd", "--quiet", preexec_fn=limit)
    assert done.returncode == EXIT_WRITE_FAILED
    assert "File too large" in one_error_line(done.stderr)
    assert os.listdir(out) == []


def test_a_sweep_whose_recordings_fill_the_disk_stops_and_resumes_to_whole_files(disk, tiny_map, tmp_path):
    folder = disk("1500k")  # room for one recording of the tiny map (1.35 MB), not two
    out = tmp_path / "rows.csv"
    args = ["sweep", tiny_map, "--speeds", "2,2.5,3", "--workers", "1", "--batch", "1", "--record-dir", folder,
            "--out", out, "--quiet"]
    done = quadsim(*args)
    assert done.returncode == EXIT_WRITE_FAILED
    assert "No space left on device" in one_error_line(done.stderr) and "--resume" in done.stderr
    rows = list(read_table(out))
    assert len(rows) < 3 and all(Path(r["record"]).exists() for r in rows)  # no row points at nothing
    assert sorted(os.listdir(folder)) == sorted(Path(r["record"]).name for r in rows)  # no half files
    subprocess.run(["mount", "-o", "remount,size=16m", str(folder)], check=True)  # room made
    assert quadsim(*args, "--resume").returncode == 0
    rows = list(read_table(out))
    assert len(rows) == 3 and all(r["status"] == "reached_goal" for r in rows)
    for r in rows:
        assert _whole_recording(Path(r["record"]))


def _whole_recording(path: Path) -> bool:
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    return len(reader.recordings()) == 1 and reader.store() is not None


def test_temporaries_of_killed_writers_are_removed_by_the_next_writer(tmp_path):
    target = tmp_path / "x.rrd"
    killed = ("import os, signal, sys\n"
              "from quadsim.atomic import replaced_atomically\n"
              "with replaced_atomically(sys.argv[1]) as tmp:\n"
              "    tmp.write_bytes(b'half a recording')\n"
              "    os.kill(os.getpid(), signal.SIGKILL)\n")
    for _ in range(3):
        assert subprocess.run([sys.executable, "-c", killed, str(target)], cwd=ROOT).returncode == -signal.SIGKILL
    live = subprocess.Popen([sys.executable, "-c", killed.replace("os.kill(os.getpid(), signal.SIGKILL)",
                                                                  "print(flush=True); sys.stdin.read()"),
                             str(target)], cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    live.stdout.readline()  # it holds its temporary now
    parts = sorted(tmp_path.glob(".x.rrd.*.part"))
    assert len(parts) == 4
    for p in parts:  # as old as a temporary must be to be called stale
        os.utime(p, (time.time() - atomic.STALE_AFTER - 1,) * 2)
    atomic.write_atomically(target, b"new")
    left = sorted(tmp_path.glob(".x.rrd.*.part"))
    assert target.read_bytes() == b"new" and len(left) == 1  # the live writer's stays
    live.communicate("")
    assert live.returncode == 0 and target.read_bytes() == b"half a recording"
    assert list(tmp_path.glob(".x.rrd.*.part")) == []


# --- 2. writers check before touching ---------------------------------------------------------

def test_a_symlink_is_written_through_and_stays_a_link(tmp_path, tiny_map, run_cli):
    real = tmp_path / "real.xml"
    real.write_text('<mujoco model="quadsim_old"/>')  # a scene compile wrote before
    link = tmp_path / "link.xml"
    link.symlink_to(real)
    code, _, err = run_cli("compile", tiny_map, "-o", link)
    assert code == 0, err
    assert link.is_symlink() and real.read_text().startswith('<mujoco model="quadsim_tiny"')


@pytest.mark.parametrize("kind", ["device", "fifo", "directory"])
def test_special_files_are_refused_and_left_as_they_were(tmp_path, tiny_map, run_cli, kind):
    target = tmp_path / "scene.xml"
    if kind == "device":
        char_device(target, 1, 3)
    elif kind == "fifo":
        os.mkfifo(target)
    else:
        target.mkdir()
    mode = target.stat().st_mode
    code, _, err = run_cli("compile", tiny_map, "-o", target)
    assert code == EXIT_BAD_INPUT
    words = {"device": "is a character device", "fifo": "is a FIFO", "directory": "is a directory"}[kind]
    assert words in one_error_line(err)
    assert target.stat().st_mode == mode and os.listdir(tmp_path) == sorted(os.listdir(tmp_path))
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".part")] == []


@pytest.mark.parametrize("command", [["compile", "{map}", "-o", "{map}"],
                                     ["plan", "{map}", "--export", "{map}"],
                                     ["sweep", "{map}", "--speeds", "2", "--out", "{map}"]])
def test_an_input_of_the_command_is_never_overwritten(tiny_map, run_cli, command):
    before = tiny_map.read_bytes()
    code, _, err = run_cli(*(a.format(map=tiny_map) for a in command))
    assert code == EXIT_BAD_INPUT and "which this command reads" in one_error_line(err)
    assert tiny_map.read_bytes() == before


@pytest.mark.parametrize("name, content", [("t.csv", b"a,b\n1,2"), ("t.json", b'{"a": 1}'),
                                           ("t.jsonl", b"x")])
@pytest.mark.parametrize("resume", [[], ["--resume"]])
def test_a_foreign_file_without_a_final_newline_is_not_cut(tmp_path, run_cli, name, content, resume):
    out = tmp_path / name
    out.write_bytes(content)
    code, _, err = run_cli("sweep", "map1", "--speeds", "2", "--out", out, *resume)
    assert code == EXIT_BAD_INPUT and "not a quadsim sweep's" in one_error_line(err)
    assert out.read_bytes() == content


# --- 10. output errors ------------------------------------------------------------------------

@pytest.mark.parametrize("command", [["check", "map1"], ["fly", "{map}", "--json"]])
def test_output_to_a_full_device_is_one_line_and_exit_4(tmp_path, tiny_map, command):
    full = char_device(tmp_path / "full", 1, 7)
    with open(full, "w") as stdout:
        done = subprocess.run([sys.executable, "-m", "quadsim", *(a.format(map=tiny_map) for a in command)],
                              stdout=stdout, stderr=subprocess.PIPE, text=True, cwd=ROOT, timeout=180)
    assert done.returncode == EXIT_WRITE_FAILED
    assert one_error_line(done.stderr) == "error: cannot write the output to stdout (No space left on device)"
    assert len(done.stderr.strip().splitlines()) == 1


# --- 3. concurrent and killed sweeps ----------------------------------------------------------

SLOW_SWEEP = ["sweep", "map1", "--speeds", "0.6:1.2:0.1", "--repeat", "50", "--workers", "2", "--batch", "1",
              "--quiet"]  # 350 flights: minutes on two workers; the tests stop it long before


@pytest.fixture
def running_sweep(tmp_path):
    """start() -> a sweep in a process group of its own (so the test can always end all of it),
    its stdout a pipe as in `quadsim sweep ... | tail`, once it has written its first row."""
    started = []

    def start() -> subprocess.Popen:
        out = tmp_path / "rows.csv"
        proc = subprocess.Popen([sys.executable, "-m", "quadsim", *SLOW_SWEEP, "--out", str(out)], cwd=ROOT,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
        started.append(proc)
        deadline = time.monotonic() + 120
        while not (out.exists() and len(out.read_text().splitlines()) >= 2):
            assert proc.poll() is None and time.monotonic() < deadline, "the sweep ended before its first row"
            time.sleep(0.02)
        return proc

    yield start
    for proc in started:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.communicate()


def test_a_second_sweep_on_one_out_is_refused_and_sigterm_stops_the_first_like_ctrl_c(tmp_path, running_sweep):
    out = tmp_path / "rows.csv"
    first = running_sweep()
    second = quadsim(*SLOW_SWEEP, "--out", out)
    assert second.returncode == EXIT_BAD_INPUT
    assert f"another sweep (pid {first.pid}) is writing it" in one_error_line(second.stderr)
    first.send_signal(signal.SIGTERM)  # the sweep alone, not its workers
    _, err = first.communicate(timeout=30)  # EOF: no worker is left holding its output
    assert first.returncode == EXIT_INTERRUPTED
    assert "interrupted: " in err and "rows kept in" in err and "--resume" in err and "Traceback" not in err
    rows = list(read_table(out))
    assert len(rows) == len({(r["map"], r["planner"], r["speed"], r["repeat"]) for r in rows}) >= 1
    assert not (tmp_path / ".rows.csv.lock").exists()


def test_kill_9_of_a_sweep_leaves_no_worker_holding_its_stdout(running_sweep):
    proc = running_sweep()
    os.kill(proc.pid, signal.SIGKILL)  # the sweep alone: its workers must notice and go
    proc.communicate(timeout=30)  # `| tail` would hang until the workers die
    assert proc.returncode == -signal.SIGKILL


def test_a_crash_between_the_parquet_file_and_its_journal_does_not_duplicate_rows(tmp_path):
    pytest.importorskip("pyarrow", reason="parquet files need the parquet extra")
    from test_sweep import _write_and_die

    out = tmp_path / "rows.parquet"
    journal = Path(f"{out}{sweep.JOURNAL_SUFFIX}")
    _write_and_die(out, 1.0, 2.0)  # a killed sweep: its journal holds two rows
    kept = journal.read_bytes()
    with RowTable(out, resume=True):
        pass  # resumed and closed: the parquet file written, the journal removed...
    journal.write_bytes(kept)  # ...but as if killed between the two
    assert [r["speed"] for r in read_table(out)] == [1.0, 2.0]
    with RowTable(out, resume=True) as table:
        assert len(table.done) == 2
    assert [r["speed"] for r in read_table(out)] == [1.0, 2.0] and not journal.exists()


# --- 4. unreadable or foreign result files ----------------------------------------------------

@pytest.mark.parametrize("name, content, says", [
    ("r.jsonl", b"garbage\n", "not a quadsim sweep's results"),
    ("r.csv", ",".join(sweep.COLUMNS).encode() + b"\n\xff\xfe\xfa\n", "not text"),
    ("r.parquet", b"PAR1 this is no parquet file PAR1", "not a readable parquet file"),
    ("r.csv", None, "is a directory"),
    ("r.csv", ",".join(sweep.COLUMNS).encode() + b"\nmap1,default,2.0\n", "torn"),
    ("r.csv", ",".join(sweep.COLUMNS).encode() + b"\n" + b"x," * (len(sweep.COLUMNS) - 1) + b"x\n",
     "not a quadsim sweep's results"),
])
def test_a_results_file_that_cannot_be_read_is_one_line(tmp_path, run_cli, name, content, says):
    out = tmp_path / name
    if content is None:
        out.mkdir()
    else:
        out.write_bytes(content)
    code, _, err = run_cli("sweep", "map1", "--speeds", "2", "--out", out, "--resume")
    line = one_error_line(err)
    assert code == EXIT_BAD_INPUT and says in line
    assert line.count(str(out)) == 1 and line.count("choose another file") <= 1  # said once, not wrapped twice
    assert content is None or out.read_bytes() == content


def cli_as_nobody(*args) -> tuple[int, str]:
    """`quadsim ARGS` in a forked child that runs as the user nobody (root ignores permissions,
    so an unreadable file needs another user): (exit code, stderr)."""
    if os.geteuid() != 0:
        pytest.skip("needs root to run a command as another user")
    import quadsim.cli.check  # noqa: F401 - imported while root, who may read the installed packages
    import quadsim.cli.sweep  # noqa: F401
    from quadsim.cli import build_parser, main

    build_parser()
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns into pytest
        code = 99
        try:
            os.close(read)
            sys.stderr = os.fdopen(write, "w")
            os.setgroups([])
            os.setgid(65534)
            os.setuid(65534)
            code = main([str(a) for a in args])
        except BaseException:
            import traceback

            traceback.print_exc()  # the test shows it
        finally:
            sys.stderr.flush()
            os._exit(code)
    os.close(write)
    with os.fdopen(read) as f:
        err = f.read()
    return os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]), err


@pytest.fixture
def shared_dir(tmp_path):
    """A folder the user nobody may enter (pytest's tmp_path is root's alone)."""
    folder = Path(os.environ.get("TMPDIR", "/tmp")) / f"quadsim-{os.getpid()}-{tmp_path.name}"
    folder.mkdir()
    folder.chmod(0o777)
    (folder / "tiny.json").write_text(json.dumps(TINY_MAP))
    (folder / "tiny.json").chmod(0o644)
    yield folder
    for p in folder.rglob("*"):
        p.chmod(0o777)
    shutil.rmtree(folder)


def test_an_unreadable_results_file_is_one_line(shared_dir):
    out = shared_dir / "r.csv"
    out.write_text(",".join(sweep.COLUMNS) + "\n")
    out.chmod(0o000)
    code, err = cli_as_nobody("sweep", shared_dir / "tiny.json", "--speeds", "2", "--out", out, "--resume")
    assert code == EXIT_BAD_INPUT and "Permission denied" in one_error_line(err)


# --- 5. absurd numbers ------------------------------------------------------------------------

@pytest.mark.parametrize("args, says", [
    (["fly", "map1", "--speed", "1e308"], f"at most {MAX_SPEED:g}"),
    (["plan", "map1", "--planner", "report", "--speed", "1e100", "--json"], f"at most {MAX_SPEED:g}"),
    (["fly", "map1", "--speed", "1e-9"], f"more than the {MAX_FLIGHT_TIME:g} s one flight may"),
    (["step", "--duration", "1e7"], f"more than the {MAX_FLIGHT_TIME:g} s"),
    (["step", "--duration", "1e300"], f"more than the {MAX_FLIGHT_TIME:g} s"),
    (["waypoints", "0,0,1", "0,0,2", "--dwell", "1e300"], f"more than the {MAX_FLIGHT_TIME:g} s"),
])
def test_absurd_numbers_are_one_line_before_any_flight(run_cli, args, says):
    t0 = time.perf_counter()
    code, out, err = run_cli(*args)
    assert code == EXIT_BAD_INPUT and says in one_error_line(err) and out == ""
    assert time.perf_counter() - t0 < 20  # refused, not flown (a shared CI machine is slow)


def test_plan_json_at_the_fastest_speed_is_valid_json(run_cli):
    code, out, _ = run_cli("plan", "map1", "--planner", "report", "--speed", f"{MAX_SPEED:g}", "--json")
    assert code == 0
    plan = json.loads(out, parse_constant=lambda token: pytest.fail(f"{token} in --json output"))
    assert np.isfinite(plan["waypoints"]).all() and plan["total_time"] > 0


# --- 6. hostile map files ---------------------------------------------------------------------

@pytest.mark.parametrize("text, says", [
    ('{"bounds": {"extents": [0, 1%s, 0, 5, 0, 3]}}' % ("0" * 400), "has 401 digits"),
    ("[" * 100_000 + "]" * 100_000, "nests too deeply"),
    (b"\xff\xfe{}", "not UTF-8 text"),
])
def test_hostile_map_files_are_one_line(tmp_path, run_cli, text, says):
    path = tmp_path / "hostile.json"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(MapError, match=says):
        load_world(path)
    code, _, err = run_cli("check", path)
    assert code == EXIT_BAD_INPUT and says in one_error_line(err)


def test_a_device_that_never_ends_is_refused_unread_and_a_huge_file_read_no_further_than_the_limit(tmp_path):
    zero = char_device(tmp_path / "zero", 1, 5)
    with pytest.raises(MapError, match="is a character device, not a regular file"):
        load_world(zero)
    huge = tmp_path / "huge.json"
    with open(huge, "wb") as f:
        f.truncate(MAX_MAP_BYTES + 1)  # sparse: no disk used
    with pytest.raises(MapError, match=f"more than {MAX_MAP_BYTES / 2**20:g} MiB"):
        load_world(huge)


def test_a_map_in_a_folder_that_may_not_be_searched_is_one_line(shared_dir):
    (shared_dir / "locked").mkdir()
    (shared_dir / "locked" / "m.json").write_text(json.dumps(TINY_MAP))
    (shared_dir / "locked").chmod(0o000)
    code, err = cli_as_nobody("check", shared_dir / "locked" / "m.json")
    assert code == EXIT_BAD_INPUT and "Permission denied" in one_error_line(err)


# --- 7. memory that grows with blocks x steps -------------------------------------------------

def _random_world(blocks: int, seed: int) -> World:
    """`blocks` random boxes up to 1 m a side in a 50 m cube (built directly: validating 100k
    blocks one by one would take longer than the test)."""
    rng = np.random.default_rng(seed)
    lo = rng.uniform(0, 49, size=(blocks, 3))
    hi = lo + rng.uniform(0.01, 1, size=(blocks, 3))
    extents = np.empty((blocks, 6))
    extents[:, 0::2], extents[:, 1::2] = lo, hi
    return World(bounds=np.array([0, 50, 0, 50, 0, 50.0]), blocks=extents, colors=np.zeros((blocks, 3)),
                 start=None, goal=None, resolution=np.ones(3), margin=0.0, name="random")


@pytest.mark.parametrize("seed", range(5))
def test_min_clearance_equals_the_whole_distance_matrix_on_small_maps(seed):
    world = _random_world(30, seed)
    positions = np.random.default_rng(100 + seed).uniform(0, 50, size=(5000, 3))
    lo, hi = world.blocks[:, 0::2], world.blocks[:, 1::2]  # the formula, written out once more
    d = np.maximum(np.maximum(lo[None] - positions[:, None], positions[:, None] - hi[None]), 0.0)
    assert min_clearance(world, positions) == float(np.sqrt((d * d).sum(-1)).min())


def test_min_clearance_on_a_100k_block_map_stays_in_bounded_memory():
    import tracemalloc

    world = _random_world(100_000, 7)
    positions = np.random.default_rng(8).uniform(0, 50, size=(100, 3))  # 1e7 pairs: 720 MB at once
    tracemalloc.start()
    try:
        clearance = min_clearance(world, positions)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 150e6, f"{peak / 1e6:.0f} MB"
    assert clearance == min(float(world.distance_to_blocks(p).min()) for p in positions)


# --- 8. late validation -----------------------------------------------------------------------

@pytest.mark.parametrize("args, says", [
    (["fly", "{map}", "--record", "{tmp}/folder.rrd"], "is a directory"),
    (["sweep", "{map}", "--speeds", "2", "--out", "{tmp}/r.csv", "--record-dir", "{tmp}/file"], "is a file"),
    (["sweep", "{map}", "--speeds", "2", "--out", "{tmp}/r.csv", "--plot", "{tmp}/missing/p.png"],
     "does not exist"),
])
def test_outputs_are_checked_before_the_work(tmp_path, tiny_map, run_cli, args, says):
    (tmp_path / "folder.rrd").mkdir()
    (tmp_path / "file").write_text("not a folder")
    code, out, err = run_cli(*(a.format(map=tiny_map, tmp=tmp_path) for a in args))
    assert code == EXIT_BAD_INPUT and says in one_error_line(err)
    assert out == "" and not (tmp_path / "r.csv").exists()  # nothing flown


def test_a_recording_on_a_read_only_disk_is_refused_before_flying(disk, tiny_map, run_cli):
    folder = disk("1m")
    subprocess.run(["mount", "-o", "remount,ro", str(folder)], check=True)
    code, out, err = run_cli("fly", tiny_map, "--record", folder / "x.rrd")
    assert code == EXIT_BAD_INPUT and "Read-only file system" in one_error_line(err) and out == ""


def test_ctrl_c_while_the_recording_is_written_keeps_the_flights_result(tmp_path, tiny_map):
    out = tmp_path / "out"
    out.mkdir()
    for _ in range(5):  # the signal must land while the file is written: a few tries at most
        proc = subprocess.Popen([sys.executable, "-m", "quadsim", "fly", tiny_map, "--speed", "0.5", "--json",
                                 "--record", str(out / "x.rrd")], cwd=ROOT, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True)
        seen = set()
        while proc.poll() is None:
            parts = set(out.glob(".x.rrd.*.part"))
            if parts & seen:  # the same temporary twice: the recording, not the probe before the flight
                proc.send_signal(signal.SIGINT)
                break
            seen = parts
            time.sleep(0.002)
        stdout, stderr = proc.communicate(timeout=120)
        if proc.returncode == EXIT_INTERRUPTED:
            break
        (out / "x.rrd").unlink(missing_ok=True)
    else:
        pytest.skip("the signal never landed while the recording was written")
    result = json.loads(stdout)
    assert result["status"] == "reached_goal" and result["record"] is None
    assert f"interrupted while recording: {out / 'x.rrd'} was not written" in stderr
    assert os.listdir(out) == []


# --- 9. API misuse ----------------------------------------------------------------------------

def test_api_misuse_says_what_to_pass():
    from quadsim import fly, plan

    with pytest.raises(TypeError, match=r"fly\(\) takes a World; got str: pass load_world\('map1'\)"):
        fly("map1")
    with pytest.raises(TypeError, match=r"for a decoded map, use world_from_dict\(data\)"):
        load_world(dict(TINY_MAP))
    with pytest.raises(TypeError, match=r"make_tasks\(\) takes a list of maps, got the single 'map1'"):
        sweep.make_tasks("map1", [2.0])
    with pytest.raises(TypeError, match="speed must be a number of m/s, got str"):
        plan(load_world("map1"), speed="2")
    with pytest.raises(LimitError, match="at most"):
        plan(load_world("map1"), speed=MAX_SPEED * 2)


@pytest.mark.parametrize("speed", [np.float32(2), np.int64(2), np.float64(2)])
def test_numpy_scalar_speeds_plan_as_their_float(speed):
    from quadsim import plan

    world = load_world("map1")
    assert plan(world, speed=speed).total_time == plan(world, speed=2.0).total_time
    (task,) = sweep.make_tasks(["map1"], [speed])
    assert type(task.speed) is float and task.speed == 2.0
