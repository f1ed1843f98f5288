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

from quadsim import atomic, sweep
from quadsim.cli import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_WRITE_FAILED
from quadsim.errors import LimitError, MapError, WriteError
from quadsim.limits import MAX_FLIGHT_TIME, MAX_SPEED
from quadsim.metrics import min_clearance
from quadsim.recording import record_flight
from quadsim.sim import Simulator
from quadsim.sweep import RowTable, read_table
from quadsim.world import MAX_MAP_BYTES, load_world, world_from_dict

from conftest import TINY_MAP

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
    folder = disk("1200k")  # room for one recording of the tiny map, not two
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
    real.write_text("old")
    link = tmp_path / "link.xml"
    link.symlink_to(real)
    code, _, err = run_cli("compile", tiny_map, "-o", link)
    assert code == 0, err
    assert link.is_symlink() and real.read_text().startswith("<mujoco")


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
