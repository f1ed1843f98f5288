"""The simulated firmware's parameters and log variables, with cflib's API on them
(cflib.crazyflie.param.Param, cflib.crazyflie.log.Log and LogConfig, cflib.utils.callbacks.Caller).

Names and types are the Crazyflie firmware's (bitcraze/crazyflie-firmware, its PARAM_ADD and
LOG_ADD lines). Parameters:

    commander.enHighLevel     uint8  1; changes nothing (the firmware made it a no-op and then
                                     removed it; older lab scripts set it first)
    stabilizer.controller     uint8  0 Any, 1 PID, 2 Mellinger, 5 Lee (quadsim's se3): the
                                     controller flown (quadsim.control's pid, mellinger, se3);
                                     settable before the first sleep only; 3 INDI, 4 Brescianini
                                     are not simulated
    stabilizer.estimator      uint8  0 Any, 1 complementary, 2 Kalman; reads back the profile's
                                     estimator (truth: 1, kalman, kalman_imu: 2); another value
                                     warns that the profile's estimator flies
    stabilizer.stop           uint8  nonzero: the motors stop at once, as the firmware's
    kalman.resetEstimation    uint8  1 resets the estimate; reads back 0 (the firmware clears it)

Log variables, sampled at a LogConfig's period in simulated time (the firmware sends float32,
as cflib decodes them): stateEstimate.x/y/z (m), vx/vy/vz (m/s) - the estimate the controller
flies on; stateEstimate.roll/pitch/yaw and stabilizer.roll/pitch/yaw (degrees; pitch with the
firmware's legacy sign, positive nose up); stateEstimate.qx/qy/qz/qw; stabilizer.thrust (the
collective thrust command, 0-65535 for 0 to four rotors' maximum); motor.m1..m4 (uint16
0-65535: the rotor speed commanded, a fraction of its maximum, which a brushed motor's PWM
duty sets); gyro.x/y/z (deg/s); pm.vbat (V, the profile's battery); kalman.varPX/varPY/varPZ
(m^2, the filter's position variance; 0 for truth). A name outside these tables raises as
cflib does on a firmware without it: KeyError.
"""

from __future__ import annotations

import math
import struct
import warnings
from dataclasses import dataclass
from typing import Callable

from quadsim.errors import QuadsimError


class Caller:
    """cflib.utils.callbacks.Caller: callbacks registered once each, called in order."""

    def __init__(self):
        self.callbacks: list = []

    def add_callback(self, cb) -> None:
        if cb not in self.callbacks:
            self.callbacks.append(cb)

    def remove_callback(self, cb) -> None:
        self.callbacks.remove(cb)

    def call(self, *args) -> None:
        for cb in list(self.callbacks):
            cb(*args)


# cflib's LogTocElement.types: C type -> (struct format, bytes)
TYPES = {"uint8_t": ("<B", 1), "uint16_t": ("<H", 2), "uint32_t": ("<L", 4), "int8_t": ("<b", 1),
         "int16_t": ("<h", 2), "int32_t": ("<i", 4), "FP16": ("<e", 2), "float": ("<f", 4)}


def as_type(value: float, ctype: str):
    """`value` as the firmware sends it in `ctype`: a float rounded to it, an integer truncated
    and wrapped as C casts it."""
    fmt, size = TYPES[ctype]
    if ctype in ("float", "FP16"):
        try:
            return struct.unpack(fmt, struct.pack(fmt, value))[0]
        except OverflowError:  # past the type's largest number: its infinity, as a C cast gives
            return math.copysign(math.inf, value)
    bits = 8 * size
    wrapped = int(value) & ((1 << bits) - 1) if math.isfinite(value) else 0
    return wrapped - (1 << bits) if fmt[1].islower() and wrapped >= 1 << (bits - 1) else wrapped


@dataclass(frozen=True)
class Snapshot:
    """The simulated Crazyflie at one instant, as its log variables read it (SI units, world
    frame): time (s); estimate position and velocity (3,); quaternion [w, x, y, z] and
    body_rates (3,) rad/s (the onboard attitude estimate and gyro: the vehicle's own);
    thrust (N) the collective command; rotor_commands (4,) N; rotor_max (N) a rotor's
    maximum thrust; battery (V); position_variance (m^2)."""

    time: float
    position: tuple
    velocity: tuple
    quaternion: tuple
    body_rates: tuple
    thrust: float
    rotor_commands: tuple
    rotor_max: float
    battery: float
    position_variance: float


def _euler_degrees(q) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in degrees as the firmware logs them: its pitch is negated (the legacy
    CF2 body frame of kalman_core.c, 'pitch = -pitch * RAD_TO_DEG')."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - x * z))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return math.degrees(roll), -math.degrees(pitch), math.degrees(yaw)


def _motor(i: int) -> Callable[[Snapshot], float]:
    return lambda s: round(65535 * math.sqrt(max(s.rotor_commands[i], 0.0) / s.rotor_max))


def _euler(i: int) -> Callable[[Snapshot], float]:
    return lambda s: _euler_degrees(s.quaternion)[i]


# name -> (C type, its value in a Snapshot)
LOG_TOC: dict[str, tuple[str, Callable[[Snapshot], float]]] = {
    **{f"stateEstimate.{a}": ("float", (lambda i: lambda s: s.position[i])(i)) for i, a in enumerate("xyz")},
    **{f"stateEstimate.v{a}": ("float", (lambda i: lambda s: s.velocity[i])(i)) for i, a in enumerate("xyz")},
    **{f"{group}.{a}": ("float", _euler(i)) for group in ("stateEstimate", "stabilizer")
       for i, a in enumerate(("roll", "pitch", "yaw"))},
    **{f"stateEstimate.q{a}": ("float", (lambda i: lambda s: s.quaternion[i])(i)) for i, a in enumerate("wxyz")},
    "stabilizer.thrust": ("float", lambda s: 65535 * s.thrust / (4 * s.rotor_max)),
    **{f"motor.m{i + 1}": ("uint16_t", _motor(i)) for i in range(4)},
    **{f"gyro.{a}": ("float", (lambda i: lambda s: math.degrees(s.body_rates[i]))(i)) for i, a in enumerate("xyz")},
    "pm.vbat": ("float", lambda s: s.battery),
    **{f"kalman.varP{a}": ("float", lambda s: s.position_variance) for a in "XYZ"},
}

CONTROLLER_NAMES = {0: "Any", 1: "PID", 2: "Mellinger", 3: "INDI", 4: "Brescianini", 5: "Lee"}
CONTROLLERS = {1: "pid", 2: "mellinger", 5: "se3"}  # the firmware's number -> quadsim's built-in
ESTIMATOR_NAMES = {0: "Any", 1: "complementary", 2: "Kalman"}


@dataclass(frozen=True)
class ParamEntry:
    """A parameter: its C type, whether it is read-only, and what setting it does on the
    SimCrazyflie (`apply(cf, value)` returns the value it then reads back)."""

    ctype: str
    apply: Callable
    read_only: bool = False


def _no_effect(cf, value):
    return value


def _set_controller(cf, value):
    if value not in CONTROLLER_NAMES:
        raise QuadsimError(f"stabilizer.controller {value}: the firmware knows 0-5 "
                           f"({', '.join(f'{k} {v}' for k, v in CONTROLLER_NAMES.items())})")
    if value not in (0, *CONTROLLERS):
        raise QuadsimError(f"stabilizer.controller {value} ({CONTROLLER_NAMES[value]}) is not simulated; quadsim "
                           "flies 1 PID, 2 Mellinger and 5 Lee (its se3)")
    cf.select_controller(CONTROLLERS.get(value))
    return value


def _set_estimator(cf, value):
    if value not in ESTIMATOR_NAMES:
        raise QuadsimError(f"stabilizer.estimator {value}: the firmware knows 0 Any, 1 complementary, 2 Kalman")
    flown = cf.estimator_number()
    if value not in (0, flown):
        warnings.warn(f"stabilizer.estimator {value} ({ESTIMATOR_NAMES[value]}): quadsim flies the profile's "
                      f"estimator ({cf.profile.estimator.type}); set estimator.type in the profile (--profile) to "
                      "fly another", stacklevel=4)
    return value


def _stop(cf, value):
    if value:
        cf.planner.stop()
    return value


def _reset_estimation(cf, value):
    return 0  # the estimate starts at the vehicle's state: nothing to reset; the firmware clears the flag


PARAM_TOC: dict[str, ParamEntry] = {
    "commander.enHighLevel": ParamEntry("uint8_t", _no_effect),
    "stabilizer.controller": ParamEntry("uint8_t", _set_controller),
    "stabilizer.estimator": ParamEntry("uint8_t", _set_estimator),
    "stabilizer.stop": ParamEntry("uint8_t", _stop),
    "kalman.resetEstimation": ParamEntry("uint8_t", _reset_estimation),
}


class Param:
    """cflib's Param on the simulated firmware: set_value(name, value) (value a string or a
    number, converted as cflib does: float() for a float, int() else), get_value(name) (the
    value as a string, as cflib keeps it), update callbacks cb(name, value) called when a value
    is set. Unknown names raise KeyError, read-only ones AttributeError, as cflib does."""

    def __init__(self, cf):
        self._cf = cf
        self.values = {}
        self.all_update_callback = Caller()
        self.group_update_callbacks: dict[str, Caller] = {}
        self.param_update_callbacks: dict[str, Caller] = {}
        for name, value in cf.initial_params().items():
            group, short = name.split(".")
            self.values.setdefault(group, {})[short] = str(value)

    def set_value(self, complete_name: str, value) -> None:
        entry = PARAM_TOC.get(complete_name)
        if entry is None:
            raise KeyError(f"{complete_name} not in param TOC")
        if entry.read_only:
            raise AttributeError(f"{complete_name} is read-only!")
        number = float(value) if entry.ctype == "float" else int(value)
        struct.pack(TYPES[entry.ctype][0], number)  # struct.error when it does not fit, as cflib's packing
        read_back = entry.apply(self._cf, number)
        group, name = complete_name.split(".")
        self.values[group][name] = text = str(read_back)
        for callers in (self.param_update_callbacks.get(complete_name), self.group_update_callbacks.get(group),
                        self.all_update_callback):
            if callers is not None:
                callers.call(complete_name, text)

    def get_value(self, complete_name: str, timeout=60) -> str:
        group, name = complete_name.split(".")
        return self.values[group][name]

    def add_update_callback(self, group=None, name=None, cb=None) -> None:
        if not group and not name:
            self.all_update_callback.add_callback(cb)
        elif not name:
            self.group_update_callbacks.setdefault(group, Caller()).add_callback(cb)
        else:
            self.param_update_callbacks.setdefault(f"{group}.{name}", Caller()).add_callback(cb)

    def remove_update_callback(self, group, name=None, cb=None) -> None:
        if not cb:
            return
        callers = self.group_update_callbacks.get(group) if not name else \
            self.param_update_callbacks.get(f"{group}.{name}")
        if callers is not None:
            callers.remove_callback(cb)

    def request_update_of_all_params(self) -> None:
        """Every value to its update callbacks, as after a connection."""
        for group, names in self.values.items():
            for name, text in names.items():
                for callers in (self.param_update_callbacks.get(f"{group}.{name}"),
                                self.group_update_callbacks.get(group), self.all_update_callback):
                    if callers is not None:
                        callers.call(f"{group}.{name}", text)


class LogVariable:
    """A variable of a LogConfig: its name and the C type it is fetched as."""

    def __init__(self, name: str, fetch_as: str):
        if fetch_as not in TYPES:
            raise KeyError(f"Type [{fetch_as}] not found in LogTocElement.types!")
        self.name, self.fetch_as = name, fetch_as


class LogConfig:
    """cflib.crazyflie.log.LogConfig: a named block of variables sent every period_in_ms
    (cflib keeps period = period_in_ms // 10, the firmware's 10 ms units, 1..254). Its
    data_received_cb callbacks get (timestamp in ms, {name: value}, the LogConfig), in
    simulated time, from inside the script's sleep."""

    MAX_LEN = 26  # bytes of variables in one log packet, as cflib's

    def __init__(self, name: str, period_in_ms):
        self.data_received_cb, self.error_cb = Caller(), Caller()
        self.started_cb, self.added_cb = Caller(), Caller()
        self.err_no, self.id, self.cf, self.useV2 = 0, 0, None, False
        self.period = int(period_in_ms / 10)
        self.period_in_ms = period_in_ms
        self.added = self.started = self.pending = self.valid = False
        self.variables: list[LogVariable] = []
        self.default_fetch_as: list[str] = []
        self.name = name

    def add_variable(self, name: str, fetch_as=None) -> None:
        if fetch_as:
            self.variables.append(LogVariable(name, fetch_as))
        else:  # typed from the TOC when the block is added (cflib: once connected)
            self.default_fetch_as.append(name)

    def start(self) -> None:
        self._connected().log.start(self)

    def stop(self) -> None:
        self._connected().log.stop(self)

    def delete(self) -> None:
        self._connected().log.stop(self)
        self.added = False

    def _connected(self):
        if self.cf is None:
            raise QuadsimError(f"LogConfig {self.name!r}: add it to a connected Crazyflie first "
                               "(cf.log.add_config), as cflib needs")
        return self.cf

    def unpack(self, snapshot: Snapshot) -> dict:
        """{name: value} of the variables at `snapshot`, each as its fetch type."""
        return {v.name: as_type(LOG_TOC[v.name][1](snapshot), v.fetch_as) for v in self.variables}


class Log:
    """cflib's Log on the simulated firmware: add_config checks a LogConfig as cflib does
    (KeyError for a variable not in the TOC, AttributeError for a block over LogConfig.MAX_LEN
    bytes or a period outside 10..2540 ms); the SimCrazyflie then sends the started ones."""

    MAX_BLOCKS = 16

    def __init__(self, cf):
        self.cf = cf
        self.log_blocks: list[LogConfig] = []
        self.block_added_cb = Caller()
        self._ids = 1

    def add_config(self, logconf: LogConfig) -> None:
        for name in logconf.default_fetch_as:
            if name not in LOG_TOC:
                logconf.valid = False
                raise KeyError(f"Variable {name} not in TOC")
            logconf.add_variable(name, LOG_TOC[name][0])
        logconf.default_fetch_as = []
        size = 0
        for var in logconf.variables:
            size += TYPES[var.fetch_as][1]
            if var.name not in LOG_TOC:
                logconf.valid = False
                raise KeyError(f"Variable {var.name} not in TOC")
        if not (size <= LogConfig.MAX_LEN and 0 < logconf.period < 0xFF):
            logconf.valid = False
            raise AttributeError("The log configuration is too large or has an invalid parameter")
        logconf.valid, logconf.cf, logconf.id = True, self.cf, self._ids
        self._ids = (self._ids + 1) % 255
        self.log_blocks.append(logconf)
        self.block_added_cb.call(logconf)

    def start(self, logconf: LogConfig) -> None:
        if logconf not in self.log_blocks:
            raise QuadsimError(f"LogConfig {logconf.name!r}: cf.log.add_config it before start()")
        logconf.added = True
        logconf.started_cb.call(logconf, True)
        logconf.started = True
        self.cf.schedule_log(logconf)

    def wait(self) -> bool:
        """Advance simulated time to the next block due (what cflib's SyncLogger blocks for);
        False when nothing more will come (no block started, or the flight is over)."""
        return self.cf.wait_for_log()

    def stop(self, logconf: LogConfig) -> None:
        if logconf.started:
            logconf.started = False
            logconf.started_cb.call(logconf, False)
        self.cf.unschedule_log(logconf)
