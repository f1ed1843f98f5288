"""Flights recorded to rerun `.rrd` files: one file per flight, with a default blueprint.

`record_flight(path, world, flight, plan)` writes a self-contained recording that the rerun viewer
(`quadsim replay FILE.rrd`) opens as a 3D view of the scene beside time-series panels.

Layout of a recording (entity paths; "static" = timeless, the rest over the `sim_time` timeline,
a duration in seconds from the flight start, one row per control step, or per n-th with `every`):

    world/bounds            static  Boxes3D wireframe of the map bounds
    world/obstacles         static  Boxes3D, one per block, in the block colors, labelled block_i
    world/shapes/<name>     static  Mesh3D of each shape (cylinders, spheres, capsules, hoops and
                                    meshes, tessellated), in its color
    world/start, world/goal static  Points3D (absent when the map has none)
    plan/path               static  LineStrips3D, the A* path          (absent without a plan)
    plan/waypoints          static  Points3D, the pruned waypoints     (absent without a plan)
    plan/trajectory         static  LineStrips3D, the trajectory sampled at TRAJECTORY_SAMPLE_RATE
    vehicle                 columns Transform3D (translation + quaternion), TransformAxes3D static
    vehicle/body            static  the vehicle's MJCF geoms: boxes, capsules, cylinders, spheres
    vehicle/drawn_6x_size   static  the same geoms scaled up DISPLAY_SCALE times, so the 9 cm
                                    vehicle shows in a map-sized view (the name says it is enlarged)
    flight/desired_position columns Points3D, the reference at each step
    flight/trail            columns LineStrips3D, one segment per step; the blueprint shows it from
                                    the start up to the time cursor, so it draws the path so far
    events                  one row at the end time: a TextLog naming what happened ("collision
                                    with block_3") and a Points3D marker at the end position
    timeseries/position     columns Scalars x ref, y ref, z ref, x, y, z (m)
    timeseries/velocity     columns Scalars x ref, y ref, z ref, x, y, z (m/s)
    timeseries/position_error, timeseries/velocity_error
                            columns Scalars x, y, z of actual - desired (m, m/s)
    timeseries/rotor_speeds columns Scalars rotor 1..4 (rad/s)
    timeseries/thrust       columns Scalars collective thrust command u1 (N)
  with a profile (quadsim.profiles) also:
    timeseries/position/estimated, timeseries/velocity/estimated
                            columns Scalars x, y, z the estimator gave the controller (m, m/s)
    timeseries/wind         columns Scalars x, y, z of the air at the vehicle (m/s)
    flight/mocap            columns Points3D, the mocap frame the lab last received

Everything time-varying goes through `send_columns`, one call per entity: per-axis series share
one entity (several scalars a row) so that a 30 s flight costs a handful of calls, not 15,000.

rerun is imported on first use, so `import quadsim` stays fast for commands that never record.
"""

from __future__ import annotations

import functools
import math
import operator
import os
import uuid
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from quadsim.atomic import replaced_atomically
from quadsim.control.rotation import matrix_from_quaternion
from quadsim.errors import QuadsimError, RecordingError, WriteError
from quadsim.sim.flightlog import Flight, FlightLog, SensedLog, Status
from quadsim.world import World

if TYPE_CHECKING:
    import rerun.blueprint as rrb

TIMELINE = "sim_time"
TRAJECTORY_SAMPLE_RATE = 100.0  # Hz: the planned trajectory is drawn from this many samples a second
MAX_TRAJECTORY_SAMPLES = 20_000  # cap on the samples of one planned trajectory
AXIS_LENGTH = 0.2  # m, the vehicle's body axes as drawn (the vehicle is 9 cm across)
DISPLAY_SCALE = 6  # the enlarged copy of the vehicle, drawn for visibility only
DISPLAY_ENTITY = f"vehicle/drawn_{DISPLAY_SCALE}x_size"

ENTITIES_STATIC = ("world/bounds", "world/obstacles", "world/start", "world/goal",
                   "plan/path", "plan/waypoints", "plan/trajectory")
ENTITIES_TIME_SERIES = ("vehicle", "flight/desired_position", "flight/trail",
                        "timeseries/position", "timeseries/velocity",
                        "timeseries/position_error", "timeseries/velocity_error",
                        "timeseries/rotor_speeds", "timeseries/thrust")
ENTITIES_EVENTS = ("events",)

_AXIS_COLORS = ((228, 26, 28), (77, 175, 74), (55, 126, 184))  # x red, y green, z blue
_REF_COLORS = ((251, 154, 153), (178, 223, 138), (166, 206, 227))  # the same hues, lighter
_ROTOR_COLORS = ((228, 26, 28), (255, 127, 0), (55, 126, 184), (152, 78, 163))
_EVENT_TEXT = {
    Status.REACHED_GOAL: "reached the goal",
    Status.OUT_OF_BOUNDS: "left the map bounds",
    Status.DIVERGED: "diverged",
    Status.TIMEOUT: "timed out",
    Status.INTERRUPTED: "interrupted by the user",
    Status.ERROR: "stopped by an error",
}
_EVENT_LEVEL = {Status.REACHED_GOAL: "INFO", Status.TIMEOUT: "WARN", Status.INTERRUPTED: "WARN"}  # the rest: ERROR


def xyzw_from_wxyz(q: np.ndarray) -> np.ndarray:
    """Quaternions (..., 4) from MuJoCo's [w, x, y, z] to rerun's (and scipy's) [x, y, z, w]."""
    q = np.asarray(q)
    return q[..., [1, 2, 3, 0]]


def event_text(flight: Flight) -> str:
    """What ended the flight, in a few words: "collision with block_3", "reached the goal"."""
    if flight.status is Status.COLLISION:
        return f"collision with {flight.collided_with or 'an obstacle'}"
    return _EVENT_TEXT.get(flight.status, str(flight.status))


def steps_between_rows(rate: float | None, control_rate: float) -> int:
    """Control steps a recording row stands for when it holds `rate` rows a second (None: every
    step), so that a recording can be lighter than the flight; QuadsimError unless `rate` is
    positive and divides `control_rate` (Hz)."""
    if rate is None:
        return 1
    every = control_rate / rate if math.isfinite(rate) and rate > 0 else 0.0
    if not (1 <= round(every) < 2**62 and math.isclose(every, round(every), rel_tol=1e-6)):
        raise QuadsimError(f"a recording rate of {rate:g} Hz must divide the control rate {control_rate:g} Hz "
                           f"(e.g. {control_rate / 5:g} Hz: every 5th control step)")
    return round(every)


def record_flight(path: str | Path, world: World, flight: Flight, plan: Any = None, *,
                  every: int = 1, vehicle_mesh: bool = True, application_id: str = "quadsim") -> Path:
    """Write one flight to the rerun recording `path` (.rrd) and return its path.

    world: the map flown. flight: the simulator's result (its log may end early: a crash still
    gives a complete file). plan: anything with `path` (K, 3) m, `waypoints` (M, 3) m and
    `trajectory` (`.duration` s, `.sample(t)`), any of them None, or None for no plan.
    every: record every n-th control step (and the last), 1: all of them. A recording costs
    7-14 ms plus 1-2 us a recorded step (benchmarks/bench_recording.py): every=5 (100 Hz of
    500) records a 30 s flight in half the time, into a file a quarter the size.
    vehicle_mesh: draw the vehicle's geoms (else only its body axes).
    application_id: the rerun application the recording belongs to (viewers group by it).

    The file appears whole under `path` or not at all: it is written beside `path` under a
    temporary name, read back and renamed into place; on any error (KeyboardInterrupt too) the
    temporary file is removed. Raises RecordingError when `path` cannot be a recording (see
    quadsim.atomic.check_target) or rerun is disabled, WriteError when the disk is full or a
    file-size limit is reached (rerun only logs those; the file is read back to find them).
    """
    import rerun as rr
    from rerun.error_utils import catch_and_log_exceptions

    path = Path(path)
    if isinstance(every, bool) or operator.index(every) < 1:
        raise ValueError(f"every must be a whole number of control steps >= 1, got {every!r}")
    rec = rr.RecordingStream(application_id, recording_id=uuid.uuid4(), send_properties=False)
    if not rec.is_enabled():
        raise RecordingError(f"{path}: rerun logging is disabled (RERUN=off in the environment); "
                             "unset RERUN to record flights")
    with replaced_atomically(path, RecordingError) as tmp:
        try:
            try:
                # strict: any misuse of the rerun API raises here instead of warning and writing less.
                with catch_and_log_exceptions("record_flight", strict=True):
                    rec.save(tmp)
                    _log_recording(rec, world, flight, plan, vehicle_mesh, every)
                    # The blueprint goes last (as the default one): building it is Python work that
                    # overlaps with rerun encoding the columns in its own threads.
                    rec.send_blueprint(default_blueprint(world), make_active=True, make_default=True)
            finally:
                rec.disconnect()  # flushes, writes the footer and closes the file
        except Exception:
            failure = _write_failure(tmp)
            if failure is None:
                raise  # not the disk: a bug
            raise _incomplete(path, failure) from None
        _check_complete(tmp, path)
    return path


def _check_complete(tmp: Path, path: Path) -> None:
    """Raise WriteError unless `tmp` reads back as a whole recording (its footer, the
    recording and the blueprint): rerun reports its write errors only as log lines."""
    from rerun.chunk import RrdReader

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # rerun warns, and reads on, when the footer is missing
            reader = RrdReader(tmp)
            stores = reader.recordings() + reader.blueprints()
            for store in stores:
                reader.store(store=store)
        if len(stores) == 2:
            return
    except Exception:  # noqa: BLE001 - whatever rerun raises, the file is not whole
        pass
    raise _incomplete(path, _write_failure(tmp) or "rerun stopped writing it")


def _incomplete(path: Path, reason: str) -> WriteError:
    return WriteError(f"{path}: the recording could not be written in full ({reason}); "
                      "nothing was left under this name")


def _write_failure(tmp: Path) -> str | None:
    """Why writes to `tmp` fail, found by trying one more byte (rerun logs the reason and
    raises nothing); None when they do not."""
    try:
        with open(tmp, "ab") as f:
            f.write(b"\0")
            f.flush()
            os.fsync(f.fileno())
    except OSError as e:
        return e.strerror or str(e)
    return None


def _log_recording(rec, world: World, flight: Flight, plan: Any, vehicle_mesh: bool, every: int) -> None:
    """Everything but the blueprint; the big columns first, so that rerun's encoder starts."""
    log, sensed = flight.log, flight.sensed
    if every > 1 and len(log) > 1:
        kept = np.arange(0, len(log), min(every, len(log)))
        kept = kept if kept[-1] == len(log) - 1 else np.append(kept, len(log) - 1)
        log, sensed = log.rows(kept), sensed.rows(kept) if sensed is not None else None
    if len(log):
        _log_states(rec, [_time_column(log.time)], log)
        if sensed is not None:
            _log_sensing(rec, log.time, sensed)
    _log_event(rec, flight)
    rec.send_recording_name(f"{world.name}: {event_text(flight)}")
    _log_world(rec, world)
    if plan is not None:
        _log_plan(rec, plan)
    _log_vehicle_model(rec, vehicle_mesh)


def _time_column(seconds: np.ndarray):
    """`sim_time` values, s, rounded to whole nanoseconds (rerun truncates float seconds)."""
    import rerun as rr

    return rr.TimeColumn(TIMELINE, duration=np.round(np.asarray(seconds, dtype=float) * 1e9)
                         .astype("timedelta64[ns]"))


def _log_world(rec, world: World) -> None:
    import rerun as rr

    from quadsim.world.scene import block_name

    lo, hi = world.lower, world.upper
    rec.log("world/bounds", rr.Boxes3D(mins=[lo], sizes=[hi - lo], colors=[(160, 160, 170)],
                                       fill_mode=rr.components.FillMode.MajorWireframe,
                                       radii=0.01), static=True)
    if len(world.blocks):
        mins, maxs = world.blocks[:, 0::2], world.blocks[:, 1::2]
        colors = np.round(np.clip(world.colors, 0, 1) * 255).astype(np.uint8)
        rec.log("world/obstacles", rr.Boxes3D(
            mins=mins, sizes=maxs - mins, colors=colors, fill_mode=rr.components.FillMode.Solid,
            labels=[block_name(i) for i in range(len(mins))], show_labels=False), static=True)
    for shape in world.shapes:
        surface = shape.surface()
        rec.log(rr.new_entity_path(["world", "shapes", shape.name]), rr.Mesh3D(
            vertex_positions=surface.vertices, triangle_indices=surface.faces,
            vertex_normals=surface.vertex_normals,
            albedo_factor=np.round(np.clip(shape.color, 0, 1) * 255).astype(np.uint8)), static=True)
    for key, point, color in (("start", world.start, (46, 204, 64)),
                              ("goal", world.goal, (255, 65, 54))):
        if point is not None:
            rec.log(f"world/{key}", rr.Points3D([point], colors=[color], radii=0.06,
                                                labels=[key], show_labels=True), static=True)


def _log_plan(rec, plan: Any) -> None:
    import rerun as rr

    path = getattr(plan, "path", None)
    if path is not None and len(path):
        rec.log("plan/path", rr.LineStrips3D([np.asarray(path, dtype=float)],
                                             colors=[(255, 220, 0)], radii=0.008), static=True)
    waypoints = getattr(plan, "waypoints", None)
    if waypoints is not None and len(waypoints):
        rec.log("plan/waypoints", rr.Points3D(np.asarray(waypoints, dtype=float),
                                              colors=[(255, 140, 0)], radii=0.035), static=True)
    trajectory = getattr(plan, "trajectory", None)
    if trajectory is not None:
        duration = float(trajectory.duration)
        n = int(min(max(math.ceil(duration * TRAJECTORY_SAMPLE_RATE), 1), MAX_TRAJECTORY_SAMPLES)) + 1
        points = trajectory.sample(np.linspace(0.0, duration, n)).position
        rec.log("plan/trajectory", rr.LineStrips3D([points], colors=[(0, 190, 255)], radii=0.006),
                static=True)


def _log_vehicle_model(rec, vehicle_mesh: bool) -> None:
    import rerun as rr

    rec.log("vehicle", rr.TransformAxes3D(AXIS_LENGTH), static=True)
    if vehicle_mesh:
        rec.log("vehicle/body", *_vehicle_shapes(), static=True)
        rec.log(DISPLAY_ENTITY, rr.Transform3D(scale=DISPLAY_SCALE), *_vehicle_shapes(), static=True)


@functools.cache
def _vehicle_shapes() -> tuple:
    """The vehicle body's geoms from assets/crazyflie.xml as rerun archetypes, one per geom type
    (compiled once a process). Body frame, metres."""
    import mujoco
    import rerun as rr

    from quadsim.world.scene import VEHICLE_BODY, VEHICLE_XML

    model = mujoco.MjModel.from_xml_path(str(VEHICLE_XML))
    body = model.body(VEHICLE_BODY).id
    kinds: dict[int, list[int]] = {}
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == body:
            kinds.setdefault(int(model.geom_type[g]), []).append(g)
    solid = rr.components.FillMode.Solid
    shapes = []
    for kind, ids in kinds.items():
        pos, size, quat_wxyz = model.geom_pos[ids], model.geom_size[ids], model.geom_quat[ids]
        quat = xyzw_from_wxyz(quat_wxyz)
        colors = np.round(model.geom_rgba[ids] * 255).astype(np.uint8)
        if kind == mujoco.mjtGeom.mjGEOM_BOX:
            shapes.append(rr.Boxes3D(centers=pos, half_sizes=size, quaternions=quat, colors=colors,
                                     fill_mode=solid))
        elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
            shapes.append(rr.Cylinders3D(lengths=2 * size[:, 1], radii=size[:, 0], centers=pos,
                                         quaternions=quat, colors=colors, fill_mode=solid))
        elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            # rerun's capsule runs from its translation along its +z; MuJoCo's is centred on pos.
            axis = np.array([matrix_from_quaternion(*q)[2::3] for q in quat_wxyz.tolist()])  # R e3
            shapes.append(rr.Capsules3D(lengths=2 * size[:, 1], radii=size[:, 0],
                                        translations=pos - axis * size[:, 1:2], quaternions=quat,
                                        colors=colors))
        elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            shapes.append(rr.Ellipsoids3D(centers=pos, half_sizes=np.repeat(size[:, :1], 3, axis=1),
                                          colors=colors, fill_mode=solid))
    return tuple(shapes)


def _log_states(rec, times: list, log: FlightLog) -> None:
    """The time-varying entities: one send_columns call each, one row per recorded control step."""
    import rerun as rr

    p, v = log.position, log.velocity
    pd, vd = log.desired_position, log.desired_velocity
    n = len(log)
    position, velocity = np.empty((n, 6)), np.empty((n, 6))
    position[:, :3], position[:, 3:] = pd, p
    velocity[:, :3], velocity[:, 3:] = vd, v
    series = {"position": position, "velocity": velocity,
              "position_error": np.subtract(p, pd), "velocity_error": np.subtract(v, vd),
              "rotor_speeds": log.rotor_speeds, "thrust": log.thrust}
    for name, values in series.items():
        rec.send_columns(f"timeseries/{name}", indexes=times, columns=[_scalars_column(values)])
    T = rr.Transform3D
    rec.send_columns("vehicle", indexes=times, columns=[
        _vector_column(T.descriptor_translation(), rr.components.Translation3DBatch, p),
        _vector_column(T.descriptor_quaternion(), rr.components.RotationQuatBatch,
                       xyzw_from_wxyz(log.attitude))])
    rec.send_columns("flight/desired_position", indexes=times, columns=[
        _vector_column(rr.Points3D.descriptor_positions(), rr.components.Position3DBatch, pd)])
    rec.send_columns("flight/trail", indexes=times, columns=[_segments_column(p)])
    for entity, style in _styles(log.rotor_speeds.shape[1]):
        rec.log(entity, style, static=True)


def _log_sensing(rec, time: np.ndarray, sensed: SensedLog) -> None:
    """A profiled flight's sensing at `time` (s): the estimate beside the true state (children of
    the position and velocity plots), the wind at the vehicle, and the mocap frames in the scene."""
    import rerun as rr

    times = [_time_column(time)]
    for name, values in (("position/estimated", sensed.estimated_position),
                         ("velocity/estimated", sensed.estimated_velocity), ("wind", sensed.wind)):
        rec.send_columns(f"timeseries/{name}", indexes=times, columns=[_scalars_column(values)])
    seen = np.isfinite(sensed.mocap_position).all(axis=1)
    if seen.any():
        rec.send_columns("flight/mocap", indexes=[_time_column(time[seen])], columns=[
            _vector_column(rr.Points3D.descriptor_positions(), rr.components.Position3DBatch,
                           sensed.mocap_position[seen])])


@functools.cache
def _styles(rotors: int) -> tuple:
    """Static looks of the time-varying entities (names and colours of the series)."""
    import rerun as rr

    def axes(ref: bool):
        names, colors, widths = ["x", "y", "z"], list(_AXIS_COLORS), [1.5] * 3
        if ref:  # the reference first, wide and pale, so that the flown line draws on top of it
            names = ["x ref", "y ref", "z ref"] + names
            colors = list(_REF_COLORS) + colors
            widths = [4.0] * 3 + widths
        return rr.SeriesLines(names=names, colors=colors, widths=widths)

    return (
        ("timeseries/position", axes(ref=True)),
        ("timeseries/velocity", axes(ref=True)),
        ("timeseries/position_error", axes(ref=False)),
        ("timeseries/velocity_error", axes(ref=False)),
        ("timeseries/rotor_speeds", rr.SeriesLines(names=[f"rotor {i + 1}" for i in range(rotors)],
                                                   colors=[_ROTOR_COLORS[i % 4] for i in range(rotors)])),
        ("timeseries/thrust", rr.SeriesLines(names=["u1"], colors=[(90, 90, 90)])),
        ("flight/desired_position", rr.Points3D.from_fields(colors=[(0, 190, 255)], radii=0.025)),
        ("flight/trail", rr.LineStrips3D.from_fields(colors=[(230, 60, 200)], radii=0.005)),
        ("events", rr.Points3D.from_fields(show_labels=True)),
    )


# The columns below are handed to arrow as flat buffers: the archetypes' `columns()` copy the data
# once more and build offsets with numpy (a Python loop for line strips); this way the Python side
# of a 30 s flight takes about a third less (benchmarks/bench_recording.py --phases).

def _scalars_column(values: np.ndarray):
    """(N, k) or (N,) values as a Scalars column: N rows of k scalars."""
    import pyarrow as pa
    import rerun as rr

    values = np.ascontiguousarray(values, dtype=np.float64)
    n = len(values)
    k = values.size // n if n else 1
    batch = rr.components.ScalarBatch(pa.array(values.reshape(-1)))
    return rr.ComponentColumn(rr.Scalars.descriptor_scalars(), batch, offsets=_offsets(n, k))


@functools.lru_cache(maxsize=32)
def _offsets(n: int, k: int) -> np.ndarray:
    """[0, k, 2k, ... nk] as int32: the offsets of n rows of k items (shared, never written)."""
    offsets = np.arange(0, n * k + 1, k, dtype=np.int32)
    offsets.flags.writeable = False
    return offsets


@functools.cache
def _arrow_type(batch_type: type, shape: tuple[int, ...]):
    """The arrow type rerun stores `batch_type` as, asked of rerun once (never retyped here)."""
    return batch_type(np.zeros(shape, np.float32)).as_arrow_array().type


def _vector_column(descriptor, batch_type: type, values: np.ndarray):
    """(N, k) float vectors (positions, quaternions) as a column of one vector a row."""
    import pyarrow as pa
    import rerun as rr

    values = np.ascontiguousarray(values, dtype=np.float32)
    n, k = values.shape
    arrow_type = _arrow_type(batch_type, (1, k))
    array = pa.FixedSizeListArray.from_arrays(pa.array(values.reshape(-1)), type=arrow_type)
    return rr.ComponentColumn(descriptor, batch_type(array), offsets=_offsets(n, 1))


def _segments_column(p: np.ndarray):
    """(N, 3) positions as a LineStrips3D column: row k holds the segment [p_{k-1}, p_k] (row 0
    a point), so that the rows up to the time cursor draw the path flown so far."""
    import pyarrow as pa
    import rerun as rr

    n = len(p)
    ends = np.empty((n, 2, 3), dtype=np.float32)
    ends[:, 1] = p
    ends[1:, 0] = p[:-1]
    ends[0, 0] = p[0]
    batch_type = rr.components.LineStrip3DBatch
    strip_type = _arrow_type(batch_type, (1, 2, 3))
    points = pa.FixedSizeListArray.from_arrays(pa.array(ends.reshape(-1)), type=strip_type.value_type)
    strips = pa.ListArray.from_arrays(pa.array(_offsets(n, 2)), points, type=strip_type)
    return rr.ComponentColumn(rr.LineStrips3D.descriptor_strips(), batch_type(strips),
                              offsets=_offsets(n, 1))


def _log_event(rec, flight: Flight) -> None:
    """What ended the flight, at its end time: a TextLog and a labelled marker in the scene."""
    import rerun as rr

    at = [_time_column(np.array([float(flight.end_time)]))]
    what = event_text(flight)
    message = flight.message
    text = message if message.startswith(what) else f"{what}: {message}" if message else what
    level = _EVENT_LEVEL.get(flight.status, "ERROR")
    color = (46, 204, 64) if flight.ok else (255, 65, 54)
    end = np.asarray(flight.end_position, dtype=float).reshape(1, 3)
    columns = [*rr.TextLog.columns(text=[text], level=[level]),
               *rr.Points3D.columns(positions=end, labels=[what], colors=[color], radii=[0.05])]
    rec.send_columns("events", indexes=at, columns=columns)


def default_blueprint(world: World) -> "rrb.Blueprint":
    """The viewer layout: the 3D scene (eye above a corner of the map) beside the time series."""
    return _blueprint(tuple(float(x) for x in world.bounds))


@functools.lru_cache(maxsize=16)
def _blueprint(bounds: tuple[float, ...]) -> "rrb.Blueprint":
    import rerun.blueprint as rrb

    lo, hi = np.array(bounds[0::2]), np.array(bounds[1::2])
    center, span = (lo + hi) / 2, hi - lo
    # Looking down at the map from behind its -x, -y corner, high enough to see over the walls.
    eye = center + np.array([-0.35, -0.8, 0.0]) * span + [0.0, 0.0, 1.3 * max(span[:2].max(), span[2])]
    so_far = rrb.VisibleTimeRanges(rrb.VisibleTimeRange(
        TIMELINE, start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.cursor_relative()))
    scene = rrb.Spatial3DView(
        name="scene", origin="/",
        contents=["/world/**", "/plan/**", "/vehicle/**", "/flight/**", "/events"],
        overrides={"flight/trail": so_far},
        eye_controls=rrb.EyeControls3D(position=eye, look_target=center, eye_up=(0, 0, 1)))

    def plot(entity: str, name: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(name=name, origin=f"/timeseries/{entity}")

    left = rrb.Vertical(scene, rrb.TextLogView(name="events", origin="/events"), row_shares=[7, 1])
    right = rrb.Vertical(
        plot("position", "position (m)"),
        plot("velocity", "velocity (m/s)"),
        rrb.Horizontal(plot("position_error", "position error (m)"),
                       plot("velocity_error", "velocity error (m/s)")),
        rrb.Horizontal(plot("rotor_speeds", "rotor speeds (rad/s)"), plot("thrust", "thrust u1 (N)")),
        row_shares=[3, 3, 2, 2],
    )
    # The time cursor starts at the end ("following" the latest data): the whole flight shows at
    # once, and the play button replays it.
    return rrb.Blueprint(rrb.Horizontal(left, right, column_shares=[3, 2]),
                         rrb.TimePanel(timeline=TIMELINE, state="collapsed", play_state="following"),
                         collapse_panels=True)


# --- Replay: open a recording in the rerun viewer, or render it headless to a PNG ---------------
