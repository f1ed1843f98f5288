"""The CSV files cfclient's logging writes, read into FlightData and written from it.

cfclient writes one file a log block (cfclient/utils/logdatawriter.py): a header
`Timestamp,group.name,...` then a row a sample, the Crazyflie's millisecond tick and each
variable's value; the files of one connection go into one folder. A block holds at most 26 bytes
of variables and comes at most every 10 ms (cflib's LogConfig: the period is in 10 ms units), so
a radio log is 100 Hz at best, each block on its own clock phase. The variables are the
firmware's (crazyflie-firmware src/modules/src/stabilizer.c, crtp_localization_service.c,
src/drivers/src/motors.c):

    stateEstimate.x, .y, .z (m), .vx, .vy, .vz (m/s), .qx, .qy, .qz, .qw   the onboard estimate
    stabilizer.roll, .pitch, .yaw (deg; pitch inverted, the legacy CF2 frame)   the same attitude
    motor.m1 .. m4 (PWM, 0..65535), or motor.m1req .. m4req (the request, uncapped)
    pm.vbat (V)   locSrv.x, .y, .z, .qx .. .qw (the mocap pose received)
    gyro.x, .y, .z (deg/s)   acc.x, .y, .z (g)   ctrltarget.x .. .z, .vx .. .vz (the setpoint)

Motor PWM to thrust is Bitcraze's measured curve (motors.c, above motorsCompensateBatteryVoltage:
thrust of the four motors against PWM and supply voltage, fitted as V_motor = a t^2 + b t + c with
t in grams, a = -0.00062390, b = 0.08835522, c = 0.06865956); the motor voltage is the duty cycle
times pm.vbat. (The firmware drops c when it sets the duty cycle, so that zero thrust is zero
PWM; the curve with c is the measurement.)

Written from a quadsim flight, the PWM is the duty cycle at which the firmware's curve gives the
thrust quadsim's battery model lets the command deliver (quadsim.physics.actuation: the command
itself up to the ceiling of full duty when compensated, the command times (V / V_full)^2 when
not): reading the file back gives what the motors were asked to deliver.
"""

from __future__ import annotations

import csv
import datetime
import io
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from quadsim.atomic import FileKind, write_atomically
from quadsim.fit.data import FlightData, LogError, model_vehicle
from quadsim.physics.actuation import Motors
from quadsim.profiles.schema import Battery
from quadsim.profiles.schema import Motors as MotorsProfile

CURVE_A, CURVE_B, CURVE_C = -0.00062390, 0.08835522, 0.06865956  # V/g^2, V/g, V: motors.c's polyfit
CURVE_MAX_VOLTS = CURVE_C - CURVE_B * CURVE_B / (4.0 * CURVE_A)  # the curve's vertex, 3.20 V: its top
G0 = 9.81  # m/s^2, the firmware's g (stabilizer.c compressState): acc is in g, thrust in grams
GRAM = G0 / 1000.0  # N per gram-force
PWM_MAX = 65535
CFCLIENT_CSV = FileKind("a cfclient log CSV", magic=b"Timestamp,")  # what write_cfclient replaces
NOMINAL_VBAT = 3.7  # V, a LiPo mid-charge (motors.c's comment): used when a log has no pm.vbat
MAX_BLOCK_BYTES = 26  # one CRTP log packet's data
MIN_PERIOD = 0.01  # s, cflib's LogConfig period unit
GAP_PERIODS = 2.5  # a block silent this many of its periods has lost packets: those rows are not covered
TYPE_BYTES = {"float": 4, "uint16_t": 2, "FP16": 2}

POSITION = ("stateEstimate.x", "stateEstimate.y", "stateEstimate.z")
VELOCITY = ("stateEstimate.vx", "stateEstimate.vy", "stateEstimate.vz")
QUATERNION = ("stateEstimate.qx", "stateEstimate.qy", "stateEstimate.qz", "stateEstimate.qw")
EULER = (("stabilizer.roll", "stabilizer.pitch", "stabilizer.yaw"),
         ("stateEstimate.roll", "stateEstimate.pitch", "stateEstimate.yaw"))
MOTORS = (("motor.m1", "motor.m2", "motor.m3", "motor.m4"),
          ("motor.m1req", "motor.m2req", "motor.m3req", "motor.m4req"))
VBAT = "pm.vbat"
MOCAP = ("locSrv.x", "locSrv.y", "locSrv.z")
GYRO = ("gyro.x", "gyro.y", "gyro.z")
ACC = ("acc.x", "acc.y", "acc.z")
TARGET = ("ctrltarget.x", "ctrltarget.y", "ctrltarget.z")
TARGET_VELOCITY = ("ctrltarget.vx", "ctrltarget.vy", "ctrltarget.vz")

# The blocks write_cfclient logs: what a lab would ask of the radio, every block within 26 bytes.
BLOCKS = {
    "pose": [(v, "float") for v in POSITION + VELOCITY],
    "attitude": [(v, "float") for v in EULER[0]] + [(VBAT, "float")] + [(m, "uint16_t") for m in MOTORS[0]],
    "mocap": [(v, "float") for v in MOCAP + ACC],
    "rates": [(v, "float") for v in GYRO + TARGET],
    "target": [(v, "float") for v in TARGET_VELOCITY],
}


def motor_thrust(pwm, vbat) -> np.ndarray:
    """Thrust (N) of one motor at PWM `pwm` (0..65535) on a battery at `vbat` (V): the firmware's
    curve, capped at its top."""
    volts = np.minimum(np.clip(np.asarray(pwm, float) / PWM_MAX, 0.0, 1.0) * vbat, CURVE_MAX_VOLTS)
    above = np.maximum(volts - CURVE_C, 0.0)  # below c the motors do not turn
    grams = (-CURVE_B + np.sqrt(CURVE_B * CURVE_B + 4.0 * CURVE_A * above)) / (2.0 * CURVE_A)
    return grams / 4.0 * GRAM


def motor_pwm(thrust, vbat) -> np.ndarray:
    """The PWM (0..65535, whole) at which one motor gives `thrust` (N) on a battery at `vbat` (V):
    motor_thrust's inverse (zero thrust is zero PWM)."""
    grams = 4.0 * np.maximum(np.asarray(thrust, float), 0.0) / GRAM
    volts = np.where(grams > 0, CURVE_A * grams * grams + CURVE_B * grams + CURVE_C, 0.0)
    return np.round(np.clip(volts / vbat, 0.0, 1.0) * PWM_MAX)


def read_cfclient(path: str | Path) -> FlightData:
    """The flight in a cfclient CSV file, or in a folder of them (the blocks of one connection,
    merged on the Crazyflie's clock): resampled at the times of the block holding the motors
    (the fastest block without one), the others interpolated to them."""
    path = Path(path)
    files = sorted(path.glob("*.csv")) if path.is_dir() else [path]
    if not files:
        raise LogError(f"{path}: the folder holds no .csv files (cfclient writes one a log block)")
    blocks = [_read_block(f) for f in files]
    variables: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for t, columns in blocks:
        for name, values in columns.items():
            if name not in variables or len(t) > len(variables[name][0]):
                variables[name] = (t, values)
    start, end = max(t[0] for t, _ in blocks), min(t[-1] for t, _ in blocks)
    motors = next((m for m in MOTORS if all(v in variables for v in m)), None)
    clock = variables[motors[0]][0] if motors else min((t for t, _ in blocks), key=lambda t: np.median(np.diff(t)))
    time = clock[(clock >= start) & (clock <= end)]
    if len(time) < 3:
        raise LogError(f"{path}: the log blocks share only {max(end - start, 0):.3f} s of the Crazyflie's clock; "
                       "give the blocks of one flight")
    period = float(np.median(np.diff(time)))
    time = time[0] + period * np.arange(int(round((time[-1] - time[0]) / period)) + 1)
    valid = np.ones(len(time), bool)
    for t, _ in blocks:
        block_period = float(np.median(np.diff(t)))
        for i in np.nonzero(np.diff(t) > GAP_PERIODS * block_period)[0]:
            valid &= ~((time > t[i]) & (time < t[i + 1]))
    if motors:  # thrust at each sample, then interpolated: the curve is not linear in PWM
        t_m = variables[motors[0]][0]
        vbat = np.interp(t_m, *variables[VBAT]) if VBAT in variables else NOMINAL_VBAT
        for i, name in enumerate(motors):
            variables[f"thrust{i}"] = (t_m, motor_thrust(variables[name][1], vbat))
    return _flight(path, time, variables, valid, motors is not None)


def _read_block(path: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """(times (n,) s, {variable: values (n,)}) of one cfclient CSV file, rows in time order."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise LogError(f"{path}: cannot read the log ({e})") from None
    rows = list(csv.reader(io.StringIO(text)))
    if not rows or not rows[0] or rows[0][0].strip() != "Timestamp":
        raise LogError(f"{path}: not a cfclient log: the first column of its header must be Timestamp")
    header = [h.strip() for h in rows[0]]
    body = [r for r in rows[1:] if r]
    if len(body) < 2:
        raise LogError(f"{path}: the log holds {len(body)} samples; a flight needs many")
    try:
        table = np.array([[float(x) for x in r] for r in body])
    except ValueError as e:
        raise LogError(f"{path}: not a table of numbers ({e})") from None
    if table.shape[1] != len(header):
        raise LogError(f"{path}: rows of {table.shape[1]} values under a header of {len(header)} names")
    t = table[:, 0] / 1000.0
    keep = np.concatenate([[True], np.diff(t) > 0])  # the tick is a millisecond: drop repeats
    order = np.argsort(t[keep], kind="stable")
    table = table[keep][order]
    return table[:, 0] / 1000.0, {name: table[:, i] for i, name in enumerate(header) if i}


def _flight(path: Path, time: np.ndarray, variables: dict, valid: np.ndarray, motors: bool) -> FlightData:
    def series(names):
        if not all(n in variables for n in names):
            return None
        return np.column_stack([np.interp(time, *variables[n]) for n in names])

    notes = []
    estimate, mocap = series(POSITION), series(MOCAP)
    if estimate is None and mocap is None:
        raise LogError(f"{path}: no position: log {', '.join(POSITION)} (or the mocap pose {', '.join(MOCAP)})")
    quaternion, euler = series(QUATERNION), next((series(e) for e in EULER if series(e) is not None), None)
    if quaternion is not None:
        attitude = quaternion[:, [3, 0, 1, 2]]
    elif euler is not None:
        roll, pitch, yaw = np.radians(euler).T
        notes.append("attitude from roll, pitch, yaw (pitch logged inverted, the legacy CF2 frame)")
        attitude = Rotation.from_euler("xyz", np.column_stack([roll, -pitch, yaw])).as_quat()[:, [3, 0, 1, 2]]
    else:
        raise LogError(f"{path}: no attitude: log {', '.join(EULER[0])} (or {', '.join(QUATERNION)})")
    attitude = attitude / np.linalg.norm(attitude, axis=1, keepdims=True)
    vbat = series((VBAT,))
    commands = series([f"thrust{i}" for i in range(4)]) if motors else None
    if motors and vbat is None:
        notes.append(f"motor PWM read as thrust at {NOMINAL_VBAT:g} V: the log has no {VBAT}")
    rates, acc = series(GYRO), series(ACC)
    raw_mocap = None
    if mocap is not None:
        t_mocap = variables[MOCAP[0]][0]
        raw_mocap = (t_mocap, np.column_stack([variables[n][1] for n in MOCAP]))
    return FlightData(
        source=str(path), time=time, position=estimate if estimate is not None else mocap,
        position_source="the onboard estimate (stateEstimate)" if estimate is not None else "the mocap pose (locSrv)",
        attitude=attitude, velocity=series(VELOCITY), rotor_commands=commands,
        battery=None if vbat is None else vbat[:, 0], mocap_position=mocap, desired_position=series(TARGET),
        desired_velocity=series(TARGET_VELOCITY), estimated_position=estimate, estimated_velocity=series(VELOCITY),
        body_rates=None if rates is None else np.radians(rates),
        specific_force=None if acc is None else acc * G0,
        mocap_samples=raw_mocap, valid=valid, battery_in_commands=commands is not None and vbat is not None,
        notes=tuple(notes))


def write_cfclient(folder: str | Path, data: FlightData, *, battery: Battery | None = None, period: float = MIN_PERIOD,
                   blocks=BLOCKS, accel_noise: float = 0.0, gyro_noise: float = 0.0, seed: int = 0,
                   clock_start: float = 10.0, force: bool = False) -> list[Path]:
    """Write `data` (a flight flown or recorded by quadsim, `data.truth`) as the CSV files cfclient
    would log from a Crazyflie flying it: each of `blocks` ({name: [(variable, type)]}, at most 26
    bytes each) every `period` s (at least 10 ms), block i i control steps after block 0, the values
    the firmware holds at that moment. stateEstimate is the controller's estimate (the true state
    without one), the attitude the vehicle's own; motor PWM gives at pm.vbat (4.2 V, a full
    battery, when the flight has none) what `battery` (the flight's profile's; None: full) let
    the rotor commands deliver; acc
    and gyro are the true specific force and body rates plus white noise of `accel_noise` (m/s^2)
    and `gyro_noise` (rad/s) drawn from a generator seeded with `seed`. Timestamps start at
    `clock_start` s (the Crazyflie's clock runs from its power-on). A file in the way that is not
    a cfclient CSV is refused unless `force`. Returns the files written."""
    if not data.truth or data.rotor_commands is None:
        raise LogError(f"{data.source}: only a flight quadsim flew (its true state and rotor commands) can be "
                       "written as a cfclient log")
    if period < MIN_PERIOD - 1e-12:
        raise LogError(f"a cfclient log block comes at most every {MIN_PERIOD * 1000:g} ms, not {period * 1000:g} ms")
    for name, variables in blocks.items():
        size = sum(TYPE_BYTES[kind] for _, kind in variables)
        if size > MAX_BLOCK_BYTES:
            raise LogError(f"log block {name}: {size} bytes of variables; a block holds at most {MAX_BLOCK_BYTES}")
    values = _firmware_values(data, battery or Battery(), accel_noise, gyro_noise, seed)
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    stamp = datetime.datetime(2024, 1, 1).strftime("%Y%m%dT%H-%M-%S")
    h = data.period
    first = int(np.argmax(np.isfinite(values[MOCAP[0]]))) if MOCAP[0] in values else 0
    written = []
    for b, (name, variables) in enumerate(blocks.items()):
        variables = [(v, kind) for v, kind in variables if v in values]  # what this flight has
        if not variables:
            continue
        rows = np.arange(first + b, len(data), max(int(round(period / h)), 1))
        lines = ["Timestamp," + ",".join(v for v, _ in variables)]
        for k in rows:
            cells = [str(int(round((clock_start + data.time[k]) * 1000)))]
            for v, kind in variables:
                x = values[v][k]
                cells.append(str(int(x)) if kind == "uint16_t" else repr(float(np.float32(x))))
            lines.append(",".join(cells))
        path = folder / f"{name}-{stamp}.csv"
        write_atomically(path, ("\n".join(lines) + "\n").encode(), kind=CFCLIENT_CSV, force=force)
        written.append(path)
    return written


def _firmware_values(data: FlightData, battery: Battery, accel_noise: float, gyro_noise: float,
                     seed: int) -> dict[str, np.ndarray]:
    """{variable: (N,) values} the firmware would log at each row of `data`, in its units."""
    rng = np.random.default_rng(seed)
    h, n = data.period, len(data)
    rotation = Rotation.from_quat(data.attitude[:, [1, 2, 3, 0]])
    estimate = data.estimated_position if data.estimated_position is not None else data.position
    velocity = data.estimated_velocity if data.estimated_velocity is not None else data.velocity
    roll, pitch, yaw = np.degrees(rotation.as_euler("xyz")).T
    vbat = data.battery if data.battery is not None else np.full(n, battery.voltage_full)
    motors = Motors(MotorsProfile(), battery, model_vehicle(), h, n, rng)
    delivered = np.array([motors.command(k, u) for k, u in enumerate(data.rotor_commands.tolist())])
    pwm = motor_pwm(delivered, vbat[:, None])
    accel = np.zeros((n, 3))  # the world acceleration of each step (the simulator's, exactly: Euler steps)
    accel[1:-1] = (data.position[2:] - 2 * data.position[1:-1] + data.position[:-2]) / (h * h)
    accel[0], accel[-1] = accel[1], accel[-2]
    specific = rotation.inv().apply(accel + [0.0, 0.0, G0]) + accel_noise * rng.standard_normal((n, 3))
    rates = (data.body_rates if data.body_rates is not None else np.zeros((n, 3))) \
        + gyro_noise * rng.standard_normal((n, 3))
    out = {VBAT: vbat}
    for axis in range(3):
        out[POSITION[axis]], out[VELOCITY[axis]] = estimate[:, axis], velocity[:, axis]
        out[ACC[axis]], out[GYRO[axis]] = specific[:, axis] / G0, np.degrees(rates[:, axis])
        if data.mocap_position is not None:
            out[MOCAP[axis]] = data.mocap_position[:, axis]
        if data.desired_position is not None:
            out[TARGET[axis]] = data.desired_position[:, axis]
        if data.desired_velocity is not None:
            out[TARGET_VELOCITY[axis]] = data.desired_velocity[:, axis]
    out.update(zip(EULER[0], (roll, -pitch, yaw), strict=True))
    out.update(zip(MOTORS[0], pwm.T, strict=True))
    return out
