"""Live views: a flight streamed to a rerun viewer as it is flown (`fly --view`), and
MuJoCo's interactive viewer on a map's scene (`quadsim view`).

LiveStream sends what a recording holds (quadsim.record.recording's entities and blueprint): the
static scene first, then the flight in chunks of CHUNK seconds of simulated time while the
simulator flies it, then the plan and how the flight ended. It rides on the loop's plug-in
path: `LiveStream.controller(spec, config)` is a controller class that flies the given
controller (the built-in se3 as its plug-in form, quadsim.control.se3.SE3, which flies the
same flight bit for bit) and hands every step's state to the stream; with realtime=True it
holds each step until the wall clock reaches its simulated time.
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
from quadsim.sim.flightlog import Flight, FlightLog
from quadsim.world import World

CHUNK = 0.1  # s of simulated time a message
DEFAULT_PORT = 9876  # rerun's gRPC port when a URL names none
CONNECT_TIMEOUT = 3.0  # s to reach the viewer before flying
FLUSH_TIMEOUT = 60.0  # s to hand the stream over at the end
NAN = float("nan")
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


class LiveStream:
    """A flight streamed to `rec` as it is flown (see the module docstring)."""

    def __init__(self, rec, world: World, realtime: bool = False):
        from quadsim.record import recording as r

        self.rec, self.world, self.realtime, self._r = rec, world, bool(realtime), r
        self.rows: list[tuple] = []  # per step: t, qpos, qvel, reference, thrust, rotor thrusts
        self._start = None
        self.k_thrust = 1.0  # the vehicle's, set when the controller is built
        r._log_world(rec, world)
        r._log_vehicle_model(rec, True)
        rec.send_blueprint(r.default_blueprint(world), make_active=True, make_default=True)

    def controller(self, spec, config):
        """The controller class Simulator builds as Class(vehicle): `spec` (None or "se3": the
        built-in law; else a plug-in spec, class or instance) with every step streamed."""
        from quadsim.control.plugins import build_controller, controller_limits, is_builtin_se3
        from quadsim.control.se3 import SE3

        live = self

        class Streamed:
            feasibility_limits = controller_limits(spec)  # planned for the streamed controller

            def __init__(self, vehicle):
                self.inner = SE3(vehicle, config.gains, config.control_dt) if is_builtin_se3(spec) \
                    else build_controller(spec, vehicle)
                live.k_thrust = float(vehicle.k_thrust)

            def reset(self):
                self.inner.reset()
                live.rows.clear()
                live._start = None

            def update(self, t, state, reference):
                command = self.inner.update(t, state, reference)
                live.add(t, state, reference, getattr(command, "thrust", NAN))
                return command

        return Streamed

    def add(self, t, state, reference, thrust: float) -> None:
        """Buffer one control step (sent every CHUNK s); with realtime, wait for the wall clock."""
        self.rows.append((t, *state.position.tolist(), *state.quaternion.tolist(), *state.velocity.tolist(),
                          *state.angular_velocity.tolist(), *reference.position.tolist(),
                          *reference.velocity.tolist(), *reference.acceleration.tolist(), reference.yaw, thrust,
                          *state.rotor_thrusts.tolist()))
        if len(self.rows) >= 2 and self.rows[-1][0] - self.rows[0][0] >= CHUNK - 1e-9:
            self.send()
        if self.realtime:
            if self._start is None:
                self._start = time.perf_counter() - t
            wait = self._start + t - time.perf_counter()
            if wait > 0:
                time.sleep(wait)

    def send(self) -> None:
        """The buffered steps, as the recording's time-varying entities."""
        if not self.rows:
            return
        a = np.array(self.rows)
        self.rows.clear()
        thrusts, nan = a[:, 25:], np.full((len(a), 3), NAN)
        log = FlightLog(time=a[:, 0], position=a[:, 1:4], attitude=a[:, 4:8], velocity=a[:, 8:11],
                        body_rates=a[:, 11:14], desired_position=a[:, 14:17], desired_velocity=a[:, 17:20],
                        desired_acceleration=a[:, 20:23], desired_yaw=a[:, 23], thrust=a[:, 24],
                        moments=nan, rotor_commands=np.full_like(thrusts, NAN), rotor_thrusts=thrusts,
                        rotor_speeds=np.sqrt(np.maximum(thrusts, 0.0) / self.k_thrust))
        self._r._log_states(self.rec, [self._r._time_column(log.time)], log)

    def finish(self, flight: Flight | None, plan=None) -> None:
        """Send what is left, the plan and the flight's end, and disconnect (flushing)."""
        r = self._r
        try:
            self.send()
            if plan is not None:
                r._log_plan(self.rec, plan)
            if flight is not None:
                r._log_event(self.rec, flight)
                self.rec.send_recording_name(f"{self.world.name}: {r.event_text(flight)}")
            self.rec.flush(timeout_sec=FLUSH_TIMEOUT)
        finally:
            self.rec.disconnect()


def view_scene(world: World, flight: Flight | None = None, timestep: float | None = None) -> None:
    """MuJoCo's interactive viewer on the compiled scene, replaying `flight` at real time
    (looping until the window closes), or the scene at rest."""
    if not display_available():
        raise QuadsimError(f"quadsim view: {NO_DISPLAY}; {RECORD_INSTEAD}")
    import mujoco
    import mujoco.viewer

    from quadsim.world.scene import compile_scene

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
