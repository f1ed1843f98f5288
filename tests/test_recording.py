"""Flight recordings (.rrd): what they hold, read back with rerun's own reader, that they are whole
even when the flight crashed or the recording failed, and `quadsim replay`."""

from __future__ import annotations

import ctypes.util
import glob
import os
import re
import subprocess
import threading
from collections import defaultdict
from pathlib import Path
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest
from rerun.chunk import RrdReader
from scipy.spatial.transform import Rotation

from quadsim.errors import QuadsimError, RecordingError
from quadsim.planning.trajectory import Circle
from quadsim.record import recording
from quadsim.record.recording import TIMELINE, record_flight, xyzw_from_wxyz
from quadsim.record.replay import rerun_executable
from quadsim.sim import Simulator
from quadsim.sim.flightlog import Flight, FlightLog, Status
from quadsim.world import world_from_dict

ROOM = {"bounds": {"extents": [-2, 2, -2, 2, 0, 3]}, "margin": 0.0, "resolution": 0.5,
        "start": [1.0, 0.0, 1.5], "goal": [1.0, 0.0, 1.5]}
CIRCLE = Circle(center=(0.0, 0.0, 1.5), radius=1.0, speed=1.5, laps=1.0)
# A wall on the circle's way, a quarter lap after the start.
WALL = {"extents": [-0.3, 0.3, 0.7, 1.3, 0, 3], "color": [0.8, 0.3, 0.2]}
ASIDE = {"extents": [1.5, 1.8, 1.5, 1.8, 0, 1], "color": [0.2, 0.5, 0.8]}


def stand_in_plan(trajectory: Circle) -> SimpleNamespace:
    """What `quadsim.planning.pipeline.plan` returns, duck-typed: path, waypoints, trajectory."""
    t = np.linspace(0, trajectory.duration, 9)
    waypoints = trajectory.sample(t).position
    return SimpleNamespace(path=np.repeat(waypoints, 2, axis=0), waypoints=waypoints,
                           trajectory=trajectory)


@pytest.fixture(scope="module")
def flown():
    world = world_from_dict({**ROOM, "blocks": [ASIDE]}, name="room")
    return world, Simulator(world).run(CIRCLE), stand_in_plan(CIRCLE)


@pytest.fixture(scope="module")
def crashed():
    world = world_from_dict({**ROOM, "blocks": [ASIDE, WALL]}, name="wall")
    flight = Simulator(world).run(CIRCLE)
    assert flight.status is Status.COLLISION and flight.collided_with == "block_1", flight.message
    return world, flight, stand_in_plan(CIRCLE)


def read(path: Path) -> dict[str, list]:
    """Entity path -> its chunks, for the recording store of `path`."""
    chunks = defaultdict(list)
    for chunk in RrdReader(path).stream().to_chunks():
        chunks[chunk.entity_path.lstrip("/")].append(chunk)
    return chunks


def _without_timestamps(batch):
    """The batch minus its nanosecond timestamp columns (pyarrow needs pandas to show those)."""
    import pyarrow as pa

    keep = [i for i, f in enumerate(batch.schema) if not pa.types.is_timestamp(f.type)]
    return batch.select(keep)


def column(chunks: list, suffix: str) -> list:
    """Per-row values of the component whose column name ends with `suffix`, over the
    temporal chunks of one entity (rows in time order)."""
    rows = []
    for chunk in chunks:
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        names = [f.name for f in batch.schema]
        matches = [i for i, n in enumerate(names) if n.endswith(suffix)]
        assert matches, f"{chunk.entity_path}: no column ending in {suffix!r} among {names}"
        rows += batch.column(matches[0]).to_pylist()
    return rows


def times(chunks: list) -> np.ndarray:
    """sim_time of every temporal row of one entity, s."""
    out = []
    for chunk in chunks:
        if not chunk.is_static:
            values = chunk.to_record_batch().column(TIMELINE).cast("int64").to_numpy()
            out.append(values / 1e9)
    return np.concatenate(out) if out else np.array([])


def verify(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([rerun_executable(), "rrd", "verify", str(path)],
                          capture_output=True, text=True, timeout=120)


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def test_recording_holds_every_entity_with_one_row_per_control_step(flown, tmp_path):
    world, flight, plan = flown
    path = record_flight(tmp_path / "flight.rrd", world, flight, plan)
    assert path == tmp_path / "flight.rrd" and leftovers(tmp_path) == []
    entities = read(path)
    n = len(flight.log)
    for name in recording.ENTITIES_STATIC:
        assert name in entities and all(c.is_static for c in entities[name]), name
    for name in recording.ENTITIES_TIME_SERIES:
        t = times(entities[name])
        assert len(t) == n, f"{name}: {len(t)} rows for {n} control steps"
        np.testing.assert_allclose(t, flight.log.time, atol=1e-9)
    assert "vehicle/body" in entities  # the mesh, static under the moving transform

    scalars = {name: np.array(column(entities[f"timeseries/{name}"], "scalars"))
               for name in ("position", "velocity", "position_error", "velocity_error",
                            "rotor_speeds", "thrust")}
    log = flight.log
    np.testing.assert_allclose(scalars["position"], np.hstack([log.desired_position, log.position]))
    np.testing.assert_allclose(scalars["velocity"], np.hstack([log.desired_velocity, log.velocity]))
    np.testing.assert_allclose(scalars["position_error"], log.position - log.desired_position)
    np.testing.assert_allclose(scalars["velocity_error"], log.velocity - log.desired_velocity)
    np.testing.assert_allclose(scalars["rotor_speeds"], log.rotor_speeds)
    np.testing.assert_allclose(scalars["thrust"][:, 0], log.thrust)

    vehicle = entities["vehicle"]
    translation = np.array(column(vehicle, "translation")).reshape(n, 3)
    quaternion = np.array(column(vehicle, "quaternion")).reshape(n, 4)
    np.testing.assert_allclose(translation, log.position, atol=1e-6)  # float32 in the file
    np.testing.assert_allclose(quaternion, log.attitude[:, [1, 2, 3, 0]], atol=1e-6)
    trail = column(entities["flight/trail"], "strips")
    np.testing.assert_allclose(trail[-1][0][-1], log.position[-1], atol=1e-6)
    np.testing.assert_allclose(trail[-1][0][0], log.position[-2], atol=1e-6)
    desired = np.array(column(entities["flight/desired_position"], "positions")).reshape(n, 3)
    np.testing.assert_allclose(desired, log.desired_position, atol=1e-6)

    text = column(entities["events"], "text")
    assert flight.message.startswith("reached the goal at t=")
    assert text == [[flight.message]]
    np.testing.assert_allclose(times(entities["events"]), [flight.end_time], atol=1e-9)

    reader = RrdReader(path)
    assert reader.recordings()[0].application_id == "quadsim"
    assert len(reader.blueprints()) == 1
    blueprint = " ".join(str(_without_timestamps(c.to_record_batch()).to_pylist())
                         for c in reader.stream(store=reader.blueprints()[0]).to_chunks())
    for view in ("scene", "position (m)", "velocity (m/s)", "position error (m)",
                 "velocity error (m/s)", "rotor speeds (rad/s)", "thrust u1 (N)", "events"):
        assert f"'{view}'" in blueprint, view


def test_every_nth_step_keeps_those_rows_and_the_last(crashed, tmp_path):
    world, flight, plan = crashed
    log = flight.log
    path = record_flight(tmp_path / "light.rrd", world, flight, plan, every=7)
    assert verify(path).returncode == 0
    kept = sorted({*range(0, len(log), 7), len(log) - 1})
    entities = read(path)
    for name in recording.ENTITIES_TIME_SERIES:
        np.testing.assert_allclose(times(entities[name]), log.time[kept], atol=1e-9)
    position = np.array(column(entities["timeseries/position"], "scalars"))
    np.testing.assert_allclose(position, np.hstack([log.desired_position, log.position])[kept])
    trail = column(entities["flight/trail"], "strips")  # the kept points joined up, in order
    np.testing.assert_allclose(trail[1][0], log.position[kept[0:2]], atol=1e-6)
    np.testing.assert_allclose(trail[-1][0], log.position[kept[-2:]], atol=1e-6)
    with pytest.raises(ValueError, match="every"):
        record_flight(tmp_path / "bad.rrd", world, flight, every=0)
    assert not (tmp_path / "bad.rrd").exists()
    sparse = read(record_flight(tmp_path / "sparse.rrd", world, flight, every=np.int64(10**9)))
    np.testing.assert_allclose(times(sparse["vehicle"]), log.time[[0, -1]], atol=1e-9)  # first and last


@pytest.mark.parametrize("rate, every", [(None, 1), (500.0, 1), (100.0, 5), (250.0, 2), (1.0, 500)])
def test_recording_rates_that_divide_the_control_rate(rate, every):
    assert recording.steps_between_rows(rate, 500.0) == every


def test_the_rate_a_refusal_suggests_is_accepted():
    with pytest.raises(QuadsimError) as refused:
        recording.steps_between_rows(60.0, 333.3333)
    suggested = float(re.search(r"e\.g\. ([0-9.]+) Hz", str(refused.value)).group(1))
    assert recording.steps_between_rows(suggested, 333.3333) == 5


@pytest.mark.parametrize("rate", [60.0, 1000.0, 0.0, -100.0, 1e-300, float("inf"), float("nan")])
def test_recording_rates_that_do_not_divide_it_are_refused(rate):
    with pytest.raises(QuadsimError, match="must divide the control rate 500 Hz"):
        recording.steps_between_rows(rate, 500.0)


def test_a_crashed_flight_gives_a_complete_file_with_the_collision(crashed, tmp_path):
    world, flight, plan = crashed
    path = record_flight(tmp_path / "crash.rrd", world, flight, plan)
    result = verify(path)
    assert result.returncode == 0, result.stdout + result.stderr
    entities = read(path)
    assert len(times(entities["vehicle"])) == len(flight.log)
    text = column(entities["events"], "text")
    assert text == [[f"collision with block_1: {flight.message}"]]
    assert column(entities["events"], "level") == [["ERROR"]]
    assert column(entities["events"], "labels") == [["collision with block_1"]]
    marker = np.array(column(entities["events"], "positions")).reshape(-1, 3)
    np.testing.assert_allclose(marker[0], flight.end_position, atol=1e-6)
    np.testing.assert_allclose(times(entities["events"]), [flight.end_time], atol=1e-9)


def test_without_plan_or_mesh_and_with_an_empty_log(flown, tmp_path):
    world, flight, _ = flown
    path = record_flight(tmp_path / "bare.rrd", world, flight, vehicle_mesh=False,
                         application_id="quadsim-test")
    entities = read(path)
    assert not any(name.startswith("plan/") for name in entities)
    assert "vehicle/body" not in entities
    assert RrdReader(path).recordings()[0].application_id == "quadsim-test"

    n = 0
    empty = FlightLog(*(np.zeros((n,) + np.shape(getattr(flight.log, f))[1:])
                        for f in FlightLog.__dataclass_fields__))
    nothing = Flight(Status.COLLISION, "collided with floor at t=0.000 s", 0.0,
                     np.array([1.0, 0.0, 1.5]), "floor", empty)
    path = record_flight(tmp_path / "empty.rrd", world, nothing)
    assert verify(path).returncode == 0
    entities = read(path)
    assert column(entities["events"], "labels") == [["collision with floor"]]
    assert "vehicle" in entities and len(times(entities["vehicle"])) == 0


@pytest.mark.parametrize("error", [RuntimeError("disk on fire"), KeyboardInterrupt()])
def test_an_error_while_recording_leaves_no_file_under_the_final_name(flown, tmp_path, monkeypatch,
                                                                       error):
    world, flight, plan = flown

    def fail(*args, **kwargs):
        raise error

    monkeypatch.setattr(recording, "_log_event", fail)
    with pytest.raises(type(error)):
        record_flight(tmp_path / "new.rrd", world, flight, plan)
    assert not (tmp_path / "new.rrd").exists()
    (tmp_path / "old.rrd").write_bytes(b"RRF2 previous recording")
    with pytest.raises(type(error)):
        record_flight(tmp_path / "old.rrd", world, flight, plan)
    assert (tmp_path / "old.rrd").read_bytes() == b"RRF2 previous recording"
    assert leftovers(tmp_path) == []


def test_recording_errors_name_the_path(flown, tmp_path, monkeypatch):
    world, flight, plan = flown
    with pytest.raises(RecordingError, match="does not exist"):
        record_flight(tmp_path / "missing" / "f.rrd", world, flight, plan)
    monkeypatch.setenv("RERUN", "off")
    with pytest.raises(RecordingError, match="RERUN=off"):
        record_flight(tmp_path / "f.rrd", world, flight, plan)
    assert list(tmp_path.iterdir()) == []


def test_concurrent_recordings_do_not_mix(flown, crashed, tmp_path):
    jobs = {"ok.rrd": flown, "crash.rrd": crashed}
    errors = []

    def job(name, world, flight, plan):
        try:
            for i in range(3):
                record_flight(tmp_path / f"{i}-{name}", world, flight, plan)
        except BaseException as e:  # reported below
            errors.append(e)

    threads = [threading.Thread(target=job, args=(name, *args)) for name, args in jobs.items()]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    for i in range(3):
        for name, (world, flight, _) in jobs.items():
            entities = read(tmp_path / f"{i}-{name}")
            assert len(times(entities["vehicle"])) == len(flight.log)
            assert column(entities["events"], "labels") == [[recording.event_text(flight)]]
            assert len(RrdReader(tmp_path / f"{i}-{name}").recordings()) == 1


def test_xyzw_from_wxyz_agrees_with_mujoco_and_scipy():
    rng = np.random.default_rng(7)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    for wxyz, xyzw in zip(q, xyzw_from_wxyz(q)):
        m = np.zeros(9)
        mujoco.mju_quat2Mat(m, wxyz)
        np.testing.assert_allclose(Rotation.from_quat(xyzw).as_matrix(), m.reshape(3, 3), atol=1e-12)


# --- quadsim replay ---------------------------------------------------------------------------

@pytest.mark.parametrize("content, says", [
    (None, "no such file"),
    (b"", "not a rerun recording"),
    (b'{"bounds": {"extents": [0, 1, 0, 1, 0, 1]}}', "not a rerun recording"),
    (b"RRF2" + bytes(60), "not a readable rerun recording"),
])
def test_replay_of_a_missing_or_non_rrd_file_exits_2_with_one_line(tmp_path, run_cli, content, says):
    path = tmp_path / "x.rrd"
    if content is not None:
        path.write_bytes(content)
    code, out, err = run_cli("replay", path)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith(f"error: {path}: {says}"), err
    assert "Traceback" not in err


def test_replay_of_a_truncated_recording_exits_2(flown, tmp_path, run_cli):
    world, flight, plan = flown
    whole = record_flight(tmp_path / "whole.rrd", world, flight, plan).read_bytes()
    (tmp_path / "cut.rrd").write_bytes(whole[: len(whole) // 2])
    code, _, err = run_cli("replay", tmp_path / "cut.rrd")
    assert code == 2 and err.count("\n") == 1 and "not a readable rerun recording" in err


def test_replay_opens_the_viewer_shipped_with_rerun_sdk(flown, tmp_path, run_cli, monkeypatch):
    world, flight, plan = flown
    path = record_flight(tmp_path / "f.rrd", world, flight, plan)
    calls = []
    monkeypatch.setattr(subprocess, "run", lambda argv, **kw: calls.append(argv) or
                        SimpleNamespace(returncode=0))
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.delenv("DISPLAY", raising=False)
    code, _, err = run_cli("replay", path)
    if os.uname().sysname == "Linux":
        assert code == 2 and "no display" in err and "--screenshot" in err and calls == []
    monkeypatch.setenv("DISPLAY", ":0")
    assert run_cli("replay", path)[0] == 0
    assert calls[-1] == [rerun_executable(), str(path)] and Path(calls[-1][0]).is_file()
    monkeypatch.setattr(subprocess, "run", lambda argv, **kw: SimpleNamespace(returncode=1))
    code, _, err = run_cli("replay", path)
    assert code == 2 and "exited with code 1" in err


def test_replay_help_explains(run_cli):
    code, out, _ = run_cli("replay", "--help")
    assert code == 0
    for word in ("FILE.rrd", "--screenshot", "--at", "--size", "headless", "mesa-vulkan-drivers"):
        assert word in out, word


def vulkan_driver() -> str | None:
    """Why a headless screenshot cannot work here, or None if a Vulkan driver is installed."""
    if not ctypes.util.find_library("vulkan"):
        return "no Vulkan loader (libvulkan1)"
    dirs = ["/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d", "/usr/local/share/vulkan/icd.d"]
    if not (os.environ.get("VK_ICD_FILENAMES") or os.environ.get("VK_DRIVER_FILES")
            or any(glob.glob(f"{d}/*.json") for d in dirs)):
        return "no Vulkan driver (apt-get install mesa-vulkan-drivers)"
    return None


def test_replay_screenshot_renders_the_recording_headless(crashed, tmp_path, run_cli):
    reason = vulkan_driver()
    if reason:
        pytest.skip(f"headless rendering needs Vulkan: {reason}")
    from PIL import Image

    world, flight, plan = crashed
    path = record_flight(tmp_path / "crash.rrd", world, flight, plan)
    code, out, err = run_cli("replay", path, "--screenshot", tmp_path / "shot.png", "--size", "800x450")
    assert code == 0, err
    assert out.strip() == f"screenshot  {tmp_path / 'shot.png'}"
    with Image.open(tmp_path / "shot.png") as image:
        assert image.size == (800, 450)
        colors = image.convert("RGB").getcolors(maxcolors=1 << 20)
    assert colors is not None and len(colors) > 200  # a scene and plots, not a blank window
    assert leftovers(tmp_path) == []
