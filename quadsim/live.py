"""Live views: a flight streamed to a rerun viewer (`fly --view`), and MuJoCo's interactive
viewer on a map's scene (`quadsim view`).

The stream carries what a recording holds (quadsim.recording's entities and blueprint), the
static scene first and then the flight in chunks of CHUNK seconds of simulated time, so a
viewer draws it as it arrives; with realtime=True each chunk is sent when the wall clock
reaches its simulated time. The flight itself is flown by the simulator first (hundreds of
times faster than real time) and then streamed: what the viewer shows is the flown log.
"""

from __future__ import annotations

import os
import socket
import sys
import time
import uuid
from urllib.parse import urlsplit

import numpy as np

from quadsim.errors import QuadsimError
from quadsim.flightlog import Flight
from quadsim.world import World

CHUNK = 0.1  # s of simulated time a message
DEFAULT_PORT = 9876  # rerun's gRPC port when a URL names none
CONNECT_TIMEOUT = 3.0  # s to reach the viewer before flying
FLUSH_TIMEOUT = 60.0  # s to hand the stream over at the end
NO_DISPLAY = "there is no display here (DISPLAY and WAYLAND_DISPLAY are unset) to open a viewer on"
RECORD_INSTEAD = "record instead with 'quadsim fly MAP --record FILE.rrd' and open it where there is one " \
                 "('quadsim replay FILE.rrd')"


def display_available() -> bool:
    """Whether a window can open: always on macOS and Windows, else an X11 or Wayland display."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def open_stream(connect: str | None = None, application_id: str = "quadsim"):
    """A rerun RecordingStream to a viewer: the one at `connect` (a rerun+http://HOST:PORT/proxy
    URL, e.g. of `rerun --serve-grpc`), else a newly spawned viewer (QuadsimError without a display)."""
    import rerun as rr

    if connect is None and not display_available():
        raise QuadsimError(f"--view: {NO_DISPLAY}; {RECORD_INSTEAD}, or stream to a viewer elsewhere with "
                           "--view --connect URL")
    rec = rr.RecordingStream(application_id, recording_id=uuid.uuid4(), send_properties=False)
    if connect is not None:
        _check_listening(connect)
        try:
            rec.connect_grpc(connect)
        except RuntimeError as e:
            raise QuadsimError(f"--connect {connect}: {e}") from None
    else:
        rec.spawn()
    return rec


def _check_listening(url: str) -> None:
    """QuadsimError unless something accepts TCP connections at the URL's host and port (rerun
    would otherwise buffer and wait for a server forever)."""
    parts = urlsplit(url)
    try:
        host, port = parts.hostname, parts.port or DEFAULT_PORT
    except ValueError as e:
        raise QuadsimError(f"--connect {url}: {e}") from None
    if not parts.scheme.startswith("rerun") or not host:
        raise QuadsimError(f"--connect {url}: expected rerun+http://HOST:PORT/proxy")
    try:
        socket.create_connection((host, port), timeout=CONNECT_TIMEOUT).close()
    except OSError as e:
        raise QuadsimError(f"--connect {url}: nothing answers at {host}:{port} ({e.strerror or e}); start a "
                           "viewer ('rerun') or a server ('rerun --serve-grpc') there first") from None


def stream_flight(rec, world: World, flight: Flight, plan=None, realtime: bool = False) -> None:
    """Send the scene, the plan and the flight to `rec`, CHUNK s of flight a message (paced at
    real time with realtime=True), then disconnect (flushing everything)."""
    from quadsim import recording as r

    try:
        r._log_world(rec, world)
        if plan is not None:
            r._log_plan(rec, plan)
        r._log_vehicle_model(rec, True)
        rec.send_blueprint(r.default_blueprint(world), make_active=True, make_default=True)
        log, start = flight.log, time.perf_counter()
        n = len(log)
        step = max(1, int(round(CHUNK / (log.time[1] - log.time[0])))) if n > 1 else 1
        for a in range(0, n, step):
            part = log.rows(np.arange(a, min(a + step, n)))
            r._log_states(rec, [r._time_column(part.time)], part)
            if realtime:
                wait = start + float(part.time[-1]) - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
        r._log_event(rec, flight)
        rec.send_recording_name(f"{world.name}: {r.event_text(flight)}")
        rec.flush(timeout_sec=FLUSH_TIMEOUT)
    finally:
        rec.disconnect()


def view_scene(world: World, flight: Flight | None = None, timestep: float | None = None) -> None:
    """MuJoCo's interactive viewer on the compiled scene, replaying `flight` at real time
    (looping until the window closes), or the scene at rest."""
    if not display_available():
        raise QuadsimError(f"quadsim view: {NO_DISPLAY}; {RECORD_INSTEAD}")
    import mujoco
    import mujoco.viewer

    from quadsim.scene import compile_scene

    model = compile_scene(world, timestep=timestep)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with mujoco.viewer.launch_passive(model, data) as viewer:
        while viewer.is_running():
            if flight is None or not len(flight.log):
                viewer.sync()
                time.sleep(0.02)
                continue
            log, start = flight.log, time.perf_counter()
            for k in range(len(log)):
                if not viewer.is_running():
                    return
                wait = start + float(log.time[k]) - time.perf_counter()
                if wait < 0 and k + 1 < len(log):
                    continue  # behind the wall clock: skip frames, not time
                time.sleep(max(wait, 0.0))
                data.qpos[0:3], data.qpos[3:7] = log.position[k], log.attitude[k]
                mujoco.mj_forward(model, data)
                viewer.sync()
            time.sleep(1.0)
