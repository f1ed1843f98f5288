"""Flight logs read into FlightData (quadsim.fit.data): quadsim's recordings (.rrd), a flight flown
in this process, and (quadsim.fit.cfclient) the CSV files cfclient's logging writes.

`read_log(path)` reads any of them: a `.rrd`, a `.csv` file, or a folder of `.csv` files (cfclient
writes one a log block, all of one connection into one folder). A log that cannot be read, or
lacks what every use needs (time, position), is a LogError naming the file and what is missing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from quadsim.errors import RecordingError
from quadsim.fit.cfclient import read_cfclient
from quadsim.fit.data import TRUE_STATE, FlightData, LogError
from quadsim.physics.actuation import battery_voltage
from quadsim.record.recording import TIMELINE
from quadsim.record.replay import check_recording
from quadsim.sim.flightlog import Flight
from quadsim.world.scene import vehicle_timestep


def read_log(path: str | Path) -> FlightData:
    """The flight in `path`: a quadsim recording (.rrd), a cfclient CSV file, or a folder of them
    (one flight's log blocks). LogError when it is none of these or cannot be read."""
    path = Path(path)
    if not path.exists():
        raise LogError(f"{path}: no such file or folder")
    if path.is_dir() or path.suffix.lower() == ".csv":
        return read_cfclient(path)
    if path.suffix.lower() == ".rrd":
        return read_recording(path)
    raise LogError(f"{path}: not a flight log; give a quadsim recording (.rrd), a cfclient log (.csv) "
                   "or a folder of cfclient .csv files")


def flight_data(flight: Flight, profile=None, *, steps: bool = True) -> FlightData:
    """A flight flown in this process as a log: what its recording holds (quadsim.record) in
    full precision. `profile` (quadsim.profiles.Profile) gives the battery voltage of a flight
    flown without one (the battery of an ideal flight is full). steps: the flight's rows are
    physics steps (the default rates)."""
    log, sensed = flight.log, flight.sensed
    if sensed is not None:
        mocap, battery = sensed.mocap_position, sensed.battery_voltage
        estimated = (sensed.estimated_position, sensed.estimated_velocity)
    else:
        mocap, estimated = None, (None, None)
        battery = None if profile is None else battery_voltage(profile.battery, log.time)
    return FlightData(source="<flight>", time=log.time, position=log.position, position_source=TRUE_STATE,
                      attitude=log.attitude, velocity=log.velocity, rotor_commands=log.rotor_commands,
                      battery=battery, mocap_position=mocap, desired_position=log.desired_position,
                      desired_velocity=log.desired_velocity, estimated_position=estimated[0],
                      estimated_velocity=estimated[1], body_rates=log.body_rates, truth=True, steps=steps)


def read_recording(path: str | Path) -> FlightData:
    """The flight of a quadsim recording (quadsim.record.recording's layout). LogError when the
    file is not a readable recording or lacks the vehicle's pose."""
    path = Path(path)
    try:
        check_recording(path)
    except RecordingError as e:
        raise LogError(str(e)) from None
    series = _recording_series(path)
    missing = [name for name in ("timeseries/position", "vehicle:quaternion") if name not in series]
    if missing:
        raise LogError(f"{path}: not a quadsim flight recording (no {' or '.join(missing)})")
    time, both = series["timeseries/position"]
    if len(time) < 2:
        raise LogError(f"{path}: the recording holds {len(time)} rows of flight; it needs at least two")

    def at_rows(name: str, width: int):
        if name not in series:
            return None
        t, values = series[name]
        out = np.full((len(time), width), np.nan)
        out[np.searchsorted(time, t)] = values.reshape(len(t), width)
        return out if width > 1 else out[:, 0]

    velocity = at_rows("timeseries/velocity", 6)
    period = float(np.median(np.diff(time)))
    return FlightData(
        source=str(path), time=time, position=both[:, 3:6], position_source=TRUE_STATE,
        attitude=_wxyz(at_rows("vehicle:quaternion", 4)),
        velocity=None if velocity is None else velocity[:, 3:6],
        rotor_commands=at_rows("timeseries/rotor_commands", 4),
        battery=at_rows("timeseries/battery", 1),
        mocap_position=at_rows("flight/mocap", 3),
        desired_position=both[:, 0:3], desired_velocity=None if velocity is None else velocity[:, 0:3],
        estimated_position=at_rows("timeseries/position/estimated", 3),
        estimated_velocity=at_rows("timeseries/velocity/estimated", 3),
        truth=True, steps=bool(np.isclose(period, vehicle_timestep(), rtol=1e-6)))


def _wxyz(xyzw: np.ndarray) -> np.ndarray:
    """rerun's [x, y, z, w] quaternions as [w, x, y, z], unit length (they are stored as float32)."""
    q = xyzw[:, [3, 0, 1, 2]]
    return q / np.linalg.norm(q, axis=1, keepdims=True)


# The entities a recording's flight is read from, and the component that holds each one's values.
_COMPONENTS = {"timeseries/position": "scalars", "timeseries/velocity": "scalars",
               "timeseries/rotor_commands": "scalars", "timeseries/battery": "scalars",
               "timeseries/position/estimated": "scalars", "timeseries/velocity/estimated": "scalars",
               "flight/mocap": "positions", "vehicle:quaternion": "quaternion"}


def _recording_series(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{entity (or entity:component): (times (n,) s, values (n, k))} of the entities in _COMPONENTS,
    rows in time order."""
    import pyarrow.compute as pc
    from rerun.chunk import RrdReader

    parts: dict[str, list] = {}
    for chunk in RrdReader(str(path)).stream().to_chunks():
        if chunk.is_static:
            continue
        entity = chunk.entity_path.lstrip("/")
        batch = chunk.to_record_batch()
        names = [f.name for f in batch.schema]
        for key, component in _COMPONENTS.items():
            base, _, wanted = key.partition(":")
            if base != entity:
                continue
            column = next((i for i, n in enumerate(names) if n.endswith(f":{wanted or component}")), None)
            if column is None or TIMELINE not in names:
                continue
            values = batch.column(column)
            while hasattr(values.type, "value_type"):  # lists of (fixed-size lists of) numbers
                values = pc.list_flatten(values)
            t = batch.column(TIMELINE).cast("int64").to_numpy() / 1e9
            parts.setdefault(key, []).append((t, np.asarray(values.to_numpy(zero_copy_only=False), float)
                                              .reshape(len(t), -1)))
    series = {}
    for key, chunks in parts.items():
        t = np.concatenate([c[0] for c in chunks])
        values = np.concatenate([c[1] for c in chunks])
        order = np.argsort(t, kind="stable")
        series[key] = (t[order], values[order])
    return series
