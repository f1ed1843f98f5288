"""A simulated Crazyflie for lab scripts written against cflib: `cf.high_level_commander` has
cflib's HighLevelCommander methods and arguments, `cf.param` and `cf.log` the firmware's
parameters and log variables (quadsim.commander.telemetry), `cf.mem` the trajectory memory
(quadsim.commander.memory), `cf.upload_trajectory` loads the polynomial CSV `quadsim plan
--export` writes, and `cf.sleep(s)` advances simulated time (a script's `time.sleep` under
quadsim.commander.run_script).

The vehicle starts on the floor under the map's start, motors off. It flies the profiled loop
(quadsim.sim.profiled.profiled_steps, any profile, the ideal one by default) a block of control
steps at a time: each block is what the firmware's planner (quadsim.commander.planner) gives
until the script's next command, with the controller given (the built-in se3, or a plug-in;
`stabilizer.controller` picks pid, mellinger or se3 before the first sleep). While the planner
is idle the motors are off and the logged reference is the vehicle's own position. A crash ends
the flight (quadsim.sim.termination); a touchdown on the floor is a landing, not a crash, when it
is slower than a TOUCHDOWN_DROP fall and tilted less than TOUCHDOWN_TILT.
"""

from __future__ import annotations

import math
import numbers
import struct
import time

import mujoco
import numpy as np

from quadsim.commander.memory import PIECE_BYTES, Memory
from quadsim.commander.planner import IDLE, Planner, Setpoint
from quadsim.commander.telemetry import CONTROLLERS, Log, LogConfig, Param, Snapshot
from quadsim.control.layout import QPOS, REF_COLUMNS
from quadsim.control.plugins import DEFAULT, build_controller, is_builtin_se3
from quadsim.errors import LimitError, QuadsimError
from quadsim.limits import MAX_FLIGHT_TIME, SCRIPT_TIME, check_flight_time
from quadsim.planning.export import CRAZYFLIE_MAX_PIECES, load_crazyflie_csv
from quadsim.planning.polynomial import PiecewisePolynomial
from quadsim.profiles.schema import Profile
from quadsim.sim import SimConfig, Simulator, flight_log, timers
from quadsim.sim.flightlog import Flight, Status, end_message, from_goal
from quadsim.sim.profiled import profiled_steps, sensed_log
from quadsim.sim.termination import blowup_warnings, limits, outcome
from quadsim.world import World
from quadsim.world.scene import FLOOR

# A touchdown is a landing, not a crash, below both (and a crash above either):
# - speed: what a 5 cm drop with the motors off reaches, sqrt(2 g h) = 0.99 m/s. Lab
#   scripts land to a few centimetres and stop the motors (land(0.05, 2.0) then stop(): a 4.2 cm
#   drop onto the motor mounts the vehicle stands on, 0.91 m/s); faster, MuJoCo's (default, soft)
#   floor contact lets the 8 mm mounts sink until the vehicle's centre passes below the floor
#   (at 1.3 m/s): the mark of a hard impact. The speed is the larger of the step's and the step's
#   before, as the first contact has already slowed the vehicle;
# - tilt: 45 degrees. Beyond 48 degrees the propeller tips (45 mm props 13.3 mm above the motor
#   mounts, assets/crazyflie.xml) reach the floor before the motor mounts do.
TOUCHDOWN_DROP = 0.05  # m
TOUCHDOWN_TILT = math.radians(45.0)
LANDED_HEIGHT = 0.02  # m above the floor: the vehicle sits on it
_REALTIME_CHUNK = 0.02  # s of simulated time between checks of the wall clock
_BLOCK = 512  # control steps of setpoints computed at once
_NOT_SIMULATED = ("commander", "loc", "extpos", "console", "appchannel", "link_statistics", "localization")


class HighLevelCommander:
    """cflib.crazyflie.high_level_commander.HighLevelCommander's methods on the simulator.
    Units: m, s, rad. group_mask works as on the firmware (0: every group)."""

    ALL_GROUPS = 0
    TRAJECTORY_TYPE_POLY4D = 0
    TRAJECTORY_TYPE_POLY4D_COMPRESSED = 1
    TRAJECTORY_LOCATION_MEM = 1

    def __init__(self, crazyflie: "SimCrazyflie"):
        self._cf = crazyflie
        self._group_mask = 0

    def _mine(self, group_mask: int) -> bool:
        return group_mask == self.ALL_GROUPS or bool(group_mask & self._group_mask)

    def set_group_mask(self, group_mask=ALL_GROUPS):
        self._group_mask = int(group_mask)

    def takeoff(self, absolute_height_m, duration_s, group_mask=ALL_GROUPS, yaw=0.0):
        """Vertical takeoff from the current x, y to absolute_height_m (yaw None: keep it)."""
        self._vertical(self._cf.planner.takeoff, absolute_height_m, duration_s, group_mask, yaw)

    def land(self, absolute_height_m, duration_s, group_mask=ALL_GROUPS, yaw=0.0):
        """Vertical landing to absolute_height_m; the motors stop when the piece ends."""
        self._vertical(self._cf.planner.land, absolute_height_m, duration_s, group_mask, yaw)

    def _vertical(self, plan, height, duration_s, group_mask, yaw) -> None:
        if self._mine(group_mask):
            cf = self._cf
            now = cf.setpoint_now()
            plan(now, float(height), now.yaw if yaw is None else float(yaw), _duration(duration_s), cf.time)

    def stop(self, group_mask=ALL_GROUPS):
        """Motors off, now."""
        if self._mine(group_mask):
            self._cf.planner.stop()

    def go_to(self, x, y, z, yaw, duration_s, relative=False, linear=False, group_mask=ALL_GROUPS):
        if self._mine(group_mask):
            cf = self._cf
            cf.planner.go_to(cf.setpoint_now(), (float(x), float(y), float(z)), float(yaw), _duration(duration_s),
                             cf.time, bool(relative), bool(linear))

    def start_trajectory(self, trajectory_id, time_scale=1.0, relative_position=False, relative_yaw=False,
                         reversed=False, group_mask=ALL_GROUPS, *, relative=None):
        """Fly a defined trajectory from now; time_scale > 1 slower; relative_position: shifted
        to start at the current setpoint (`relative`, older cflib's name for it); relative_yaw:
        turned to the current yaw; reversed: from its end to its start."""
        if not (isinstance(time_scale, (int, float)) and math.isfinite(time_scale) and time_scale > 0):
            raise QuadsimError(f"start_trajectory: time_scale must be a number > 0, got {time_scale!r}")
        if self._mine(group_mask):
            cf = self._cf
            cf.planner.start_trajectory(cf.defined(trajectory_id), cf.setpoint_now(), cf.time, float(time_scale),
                                        bool(relative_position if relative is None else relative), bool(reversed),
                                        bool(relative_yaw))

    def define_trajectory(self, trajectory_id, offset, n_pieces, type=TRAJECTORY_TYPE_POLY4D):
        """Name n_pieces pieces of the trajectory memory from byte `offset` (a multiple of 132)."""
        self._cf.define(trajectory_id, offset, n_pieces, type)


def _duration(value) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise QuadsimError(f"duration_s must be a number >= 0 s, got {value!r}")
    return float(value)


class Supervisor:
    """cflib's supervisor (and platform) arming request: the simulated vehicle flies armed."""

    def __init__(self):
        self.armed = True

    def send_arming_request(self, do_arm: bool) -> None:
        self.armed = bool(do_arm)


class SimCrazyflie:
    """The simulated Crazyflie a script's main(cf) gets (and a cflib script's SyncCrazyflie
    connects to). controller: None or "se3" (the built-in), a name or a plug-in spec as
    Simulator takes; profile: a Profile (None: ideal). realtime: sleep() also waits for the
    wall clock to catch up with simulated time. max_time: s of simulated time the script may
    sleep in all (SCRIPT_TIME; at most MAX_FLIGHT_TIME). `flight()` gives the Flight so far."""

    def __init__(self, world: World, config: SimConfig = SimConfig(), realtime: bool = False, start=None,
                 controller=None, profile: Profile | None = None, max_time: float = SCRIPT_TIME):
        check_flight_time(max_time, f"max_time {max_time:g} s")
        self.world, self.realtime, self.max_time = world, bool(realtime), float(max_time)
        self.profile = profile if profile is not None else Profile()
        self.sim = sim = Simulator(world, config, controller, self.profile)
        self.config = sim.config  # with the profile's goal tolerance
        self.model, self.vehicle, self.actuation, self.contacts = sim.model, sim.vehicle, sim.actuation, sim.contacts
        self.row, self.dt = sim.row, self.config.control_dt
        self.data = mujoco.MjData(self.model)
        self._controller = controller
        self.planner = Planner()
        self.high_level_commander = HighLevelCommander(self)
        self.memory: list[tuple[float, np.ndarray]] = []  # (duration, (8, 4) coefficients) a piece
        self.trajectories: dict[int, PiecewisePolynomial] = {}
        self.mem = Memory(self.memory)
        self.supervisor = self.platform = Supervisor()
        self._floor = self.model.geom(FLOOR).id
        self._floor_z = float(world.lower[2])
        self._max_steps = int(round(self.max_time / self.dt))
        # the goal and end checks never fire: the commander keeps its own clock and goal
        self._lim = limits(self.config, world.bounds.tolist(), (0.0, 0.0, 0.0), self._max_steps + 1,
                           self._max_steps + 1)
        self._cos_tilt = math.cos(TOUCHDOWN_TILT)
        self._touchdown2 = 2.0 * self.vehicle.gravity * TOUCHDOWN_DROP  # (m/s)^2, the drop's speed squared
        self._progress: list = [0, None, 0]  # quadsim.sim.profiled's: steps, log bytes, rows, then sensing
        self._steps = None  # the profiled loop, started by the first sleep
        self._kf = None  # its estimator, once started
        self._refs = bytearray()
        self.k = 0
        self._ended: tuple[Status, str, str | None] | None = None
        self._wall0 = None
        self._logs: dict[int, tuple[LogConfig, int, int]] = {}  # id(config) -> (config, period steps, next step)
        self._in_callback = False
        self.links_opened = 0  # cflib links to it (quadsim.commander.cflib)
        self._place_on_floor(world.start if start is None else start)
        self.param = Param(self)
        self.log = Log(self)

    def __getattr__(self, name):
        if name in _NOT_SIMULATED:
            raise AttributeError(f"cf.{name}: quadsim simulates cflib's high_level_commander, param, log, mem and "
                                 f"supervisor of a Crazyflie, not its {name}")
        raise AttributeError(f"{type(self).__name__} has no attribute {name!r}")

    @property
    def time(self) -> float:
        """Simulated seconds since the script started."""
        return self.k * self.dt

    # -- firmware settings (quadsim.commander.telemetry's parameters) ------------------------
    def initial_params(self) -> dict:
        """The parameters' values at power-on, from what quadsim flies (a plug-in of the user's
        is controller 0, Any)."""
        spec = DEFAULT if is_builtin_se3(self._controller) else self._controller
        numbers_of = {name: number for number, name in CONTROLLERS.items()}
        controller = numbers_of.get(spec, 0) if isinstance(spec, str) else 0
        return {"commander.enHighLevel": 1, "stabilizer.controller": controller,
                "stabilizer.estimator": self.estimator_number(), "stabilizer.stop": 0, "kalman.resetEstimation": 0}

    def estimator_number(self) -> int:
        """The firmware's number of the profile's estimator: 1 (complementary: the vehicle's own
        state, truth here) or 2 (Kalman)."""
        return 1 if self.profile.estimator.type == "truth" else 2

    def select_controller(self, name: str | None) -> None:
        """Fly quadsim's built-in `name` (None: the controller this Crazyflie was built with);
        only before the first step, as the firmware switches between flights."""
        if self._steps is not None:
            raise QuadsimError("stabilizer.controller: quadsim switches the controller before the script's first "
                               "sleep only (the flight has begun)")
        self.sim.controller = build_controller(self._controller if name is None else name, self.vehicle)

    # -- trajectory memory --------------------------------------------------------------
    def upload_trajectory(self, trajectory_id: int, csv_path) -> float:
        """Write the CSV's pieces to the trajectory memory after those already there, define
        them as trajectory_id, and return the trajectory's duration (s)."""
        traj = load_crazyflie_csv(csv_path)
        if len(self.memory) + traj.pieces > CRAZYFLIE_MAX_PIECES:
            raise QuadsimError(f"{csv_path}: {traj.pieces} pieces do not fit in the trajectory memory "
                               f"({len(self.memory)} of {CRAZYFLIE_MAX_PIECES} used)")
        offset = len(self.memory) * PIECE_BYTES
        self.memory += [(float(d), c) for d, c in zip(traj.durations, traj.coefficients)]
        self.define(trajectory_id, offset, traj.pieces, HighLevelCommander.TRAJECTORY_TYPE_POLY4D)
        return traj.duration

    def define(self, trajectory_id, offset, n_pieces, kind) -> None:
        if kind != HighLevelCommander.TRAJECTORY_TYPE_POLY4D:
            raise QuadsimError("define_trajectory: only TRAJECTORY_TYPE_POLY4D trajectories are simulated")
        if offset % PIECE_BYTES or offset < 0:
            raise QuadsimError(f"define_trajectory: offset {offset} must be a multiple of {PIECE_BYTES} bytes "
                               "(one poly4d piece)")
        first = offset // PIECE_BYTES
        if n_pieces < 1 or first + n_pieces > len(self.memory):
            raise QuadsimError(f"define_trajectory: pieces {first}..{first + n_pieces - 1} are not in the memory "
                               f"({len(self.memory)} uploaded)")
        pieces = self.memory[first:first + n_pieces]
        self.trajectories[int(trajectory_id)] = PiecewisePolynomial(np.array([d for d, _ in pieces]),
                                                                    np.stack([c for _, c in pieces]))

    def defined(self, trajectory_id) -> PiecewisePolynomial:
        if trajectory_id not in self.trajectories:
            raise QuadsimError(f"start_trajectory: trajectory {trajectory_id} is not defined; call "
                               "cf.upload_trajectory or define_trajectory first")
        return self.trajectories[trajectory_id]

    # -- time ----------------------------------------------------------------------------
    def sleep(self, seconds) -> None:
        """Advance simulated time by `seconds` (whole control steps, rounded), refused as
        Python's time.sleep refuses (TypeError, ValueError for a negative or NaN time) and with
        a LimitError past max_time in all, before anything is flown."""
        if isinstance(seconds, bool) or not isinstance(seconds, numbers.Real):
            raise TypeError(f"'{type(seconds).__name__}' object cannot be interpreted as an integer")
        s = float(seconds)
        if math.isnan(s):
            raise ValueError("Invalid value NaN (not a number)")
        if s < 0:
            raise ValueError("sleep length must be non-negative")
        if not self.time + s <= self.max_time:
            raise LimitError(f"time.sleep({seconds!r}) would take the flight to {self.time + s:.6g} s of simulated "
                             f"time, past the {self.max_time:g} s it may last (--max-time, at most "
                             f"{MAX_FLIGHT_TIME:g} s: quadsim.limits.MAX_FLIGHT_TIME)")
        if self._in_callback:
            raise QuadsimError("time.sleep in a log callback: cflib calls callbacks on its radio thread, which "
                               "must not sleep; sleep in the script")
        steps = int(round(s / self.dt))
        if not self.realtime:
            self._advance(steps)
            return
        chunk = max(1, int(round(_REALTIME_CHUNK / self.dt)))
        if self._wall0 is None:
            self._wall0 = time.perf_counter() - self.time
        while steps > 0:
            n = min(chunk, steps)
            self._advance(n)
            steps -= n
            ahead = self.time - (time.perf_counter() - self._wall0)
            if ahead > 0:
                _real_sleep(ahead)

    def setpoint_now(self) -> Setpoint:
        """The firmware's last setpoint: the planner's now, or the measured state when idle."""
        sp = self.planner.setpoint(self.time)
        if sp is not None:
            return sp
        d = self.data
        w, x, y, z = d.qpos[3:7]
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        return Setpoint(d.qpos[0:3].copy(), d.qvel[0:3].copy(), np.zeros(3), np.zeros(3), yaw, 0.0)

    def _advance(self, steps: int) -> None:
        """`steps` control steps (fewer if the flight ends), stopping where a log block is due.
        The planner's rows come a block at a time: no command can come in during a sleep."""
        with timers.off():
            while steps > 0 and self._ended is None:
                n = min(steps, _BLOCK, *(due - self.k for _, _, due in self._logs.values()))
                rows, flying = self.planner.table((self.k + np.arange(n)) * self.dt)
                cut = int(np.argmax(flying != flying[0])) or n  # where the motors stop (a landing's end)
                for part, on in ((rows[:cut], bool(flying[0])), (rows[cut:], not flying[0])):
                    if len(part) and self._ended is None:
                        self._fly(np.ascontiguousarray(part), on)
                steps -= n
                self._send_logs()

    def _fly(self, table: np.ndarray, on: bool) -> None:
        """Fly the rows of `table` (motors off unless `on`) through the profiled loop."""
        if self._steps is None:
            self._steps = profiled_steps(self.sim, self.profile, self.data, self._lim, self._progress,
                                         self._max_steps + 1, self._crash_contacts)
            next(self._steps)
        k0 = self.k
        try:
            self._kf = self._steps.send((table, on))
        except StopIteration as end:
            self.k = self._progress[0]
            self._end(end.value)
        else:
            self.k = self._progress[0]
        self._refs += table[: self.k - k0].tobytes()

    def _end(self, code: int) -> None:
        d = self.data
        blowup = blowup_warnings(d)
        hit = self.contacts.collided_with(d) if d.ncon and not blowup else None
        self._ended = (*outcome(code, self.k, self.config, d.qpos.tolist(), d.qvel.tolist(), hit, True,
                                blowup=blowup), hit)

    def _crash_contacts(self, qpos, qvel) -> int:
        """Contacts that end the flight: all but the floor's in a gentle touchdown (slower than
        a TOUCHDOWN_DROP fall now and a step before, tilted less than TOUCHDOWN_TILT)."""
        d, log = self.data, self._progress[1]
        x, y = qpos[4], qpos[5]
        before = struct.unpack_from("3d", log, len(log) - 8 * (self.row.columns - QPOS)) if log else qvel
        gentle = (max(qvel[0] ** 2 + qvel[1] ** 2 + qvel[2] ** 2, before[0] ** 2 + before[1] ** 2 + before[2] ** 2)
                  < self._touchdown2 and 1.0 - 2.0 * (x * x + y * y) >= self._cos_tilt)
        return sum(1 for c in d.contact[:d.ncon] if not (gentle and self._floor in (c.geom1, c.geom2)))

    # -- log blocks (quadsim.commander.telemetry) ----------------------------------------
    def schedule_log(self, logconf: LogConfig) -> None:
        """Send `logconf` every period from one period from now (the firmware's 10 ms units)."""
        every = max(1, int(round(logconf.period * 0.010 / self.dt)))
        self._logs[id(logconf)] = (logconf, every, self.k + every)

    def unschedule_log(self, logconf: LogConfig) -> None:
        self._logs.pop(id(logconf), None)

    def wait_for_log(self) -> bool:
        """Sleep to the next log block due; False (nothing flown) when none is started or the
        flight is over."""
        if self._ended is not None or not self._logs:
            return False
        self.sleep((min(due for _, _, due in self._logs.values()) - self.k) * self.dt)
        return True

    def _send_logs(self) -> None:
        due = [(conf, every) for conf, every, k in self._logs.values() if k == self.k]
        if not due:
            return
        snapshot, stamp = self.snapshot(), int(round(self.time * 1000)) & 0xFFFFFF  # the firmware's 24-bit ms tick
        for conf, every in due:
            self._logs[id(conf)] = (conf, every, self.k + every)
            self._in_callback = True
            try:
                conf.data_received_cb.call(stamp, conf.unpack(snapshot), conf)
            finally:
                self._in_callback = False

    def snapshot(self) -> Snapshot:
        """The vehicle now, as its log variables read it (the last step's estimate and command)."""
        d, cols = self.data, self.row.columns
        log, sensed = self._progress[1], self._progress[3] if len(self._progress) > 3 else b""
        if sensed:
            estimate = struct.unpack_from("6d", sensed, len(sensed) - 12 * 8)
        else:
            estimate = (*d.qpos[0:3], *d.qvel[0:3])
        command = struct.unpack_from(f"{cols}d", log, len(log) - 8 * cols) if log else (0.0,) * cols
        thrust = command[self.row.command.start]
        rotors = command[self.row.rotor_commands]
        if math.isnan(thrust):  # a rotor-level command: the thrust its rotors make
            thrust = float(sum(rotors))
        battery = self.profile.battery
        return Snapshot(self.time, estimate[0:3], estimate[3:6], tuple(d.qpos[3:7]), tuple(d.qvel[3:6]), thrust,
                        tuple(rotors), float(max(self.vehicle.thrust_max)),
                        max(battery.voltage_start - battery.sag_rate * self.time, 0.0),
                        self._kf.cov[0] if self._kf is not None else 0.0)

    def _place_on_floor(self, start) -> None:
        """At rest on the floor below `start` (x, y; the floor plan's middle if None), motors off."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        x, y = (self.world.lower[:2] + self.world.upper[:2]) / 2 if start is None else np.asarray(start)[:2]
        d.qpos[0:3] = (x, y, self._floor_z + 1.0)
        mujoco.mj_forward(m, d)
        geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] == self.vehicle.body_id and m.geom_contype[g]]
        # lowest point of each geom's box: centre z minus its half extents projected on world z
        bottom = min(d.geom_xpos[g][2] + d.geom_xmat[g].reshape(3, 3)[2] @ m.geom_aabb[g][:3]
                     - np.abs(d.geom_xmat[g].reshape(3, 3)[2]) @ m.geom_aabb[g][3:] for g in geoms)
        d.qpos[2] += self._floor_z - bottom + 1e-4
        d.act[:] = 0.0
        mujoco.mj_forward(m, d)

    # -- results -------------------------------------------------------------------------
    def flight(self) -> Flight:
        """The flight so far. Not ended by a crash: REACHED_GOAL when the vehicle is at the
        map's goal (within SimConfig.goal_tolerance), or landed right below it; else TIMEOUT."""
        cols, log = self.row.columns, self._progress[1] or bytearray()
        n = len(log) // (8 * cols)
        rows = np.frombuffer(bytes(log), count=n * cols).reshape(n, cols).copy()
        table = np.frombuffer(bytes(self._refs), count=n * REF_COLUMNS).reshape(n, REF_COLUMNS)
        flown = flight_log(np.arange(n) * self.dt, table, rows, self.row, self.vehicle, self.actuation)
        sensed = sensed_log(flown.time, self._progress[3], self.profile) \
            if len(self._progress) > 3 and not self.profile.is_ideal else None
        end = self.data.qpos[0:3].copy()
        if self._ended is not None:
            status, message, hit = self._ended
            return Flight(status, message, self.time, end, hit, flown, sensed)
        goal, tol = self.world.goal, self.config.goal_tolerance
        if goal is None:
            return Flight(Status.TIMEOUT, f"the script ended at t={self.time:.3f} s (the map has no goal)",
                          self.time, end, None, flown, sensed)
        landed = self.planner.state == IDLE and end[2] - self._floor_z < LANDED_HEIGHT
        off = np.hypot(*(end[:2] - goal[:2]))
        if off < tol and (landed or abs(end[2] - goal[2]) < tol):
            return Flight(Status.REACHED_GOAL, end_message(Status.REACHED_GOAL, self.time) +
                          (" (landed)" if landed else ""), self.time, end, None, flown, sensed)
        return Flight(Status.TIMEOUT, f"the script ended at t={self.time:.3f} s" + (" landed" if landed else "") +
                      from_goal(end, goal, tol), self.time, end, None, flown, sensed)


_real_sleep = time.sleep  # the wall clock's, kept before a script's time.sleep is replaced
