"""A simulated Crazyflie for lab scripts written against cflib: `cf.high_level_commander`
has cflib's HighLevelCommander methods and arguments, `cf.upload_trajectory` loads the
polynomial CSV `quadsim plan --export` writes, and `cf.sleep(s)` advances simulated time (a
script's `time.sleep` under quadsim.commander.run_script).

The vehicle starts on the floor under the map's start, motors off. Each control step the
firmware's planner (quadsim.commander.planner) gives the setpoint, the built-in SE(3) law
tracks it (the plug-in form, quadsim.control.se3.SE3, through quadsim.control.actuation),
and quadsim.sim.termination ends the flight on a crash. Touching the floor slower than
TOUCHDOWN_SPEED is resting or landing, not a crash. While the planner is idle the motors are
off and the logged reference is the vehicle's own position.
"""

from __future__ import annotations

import math
import struct
import time

import mujoco
import numpy as np

from quadsim.commander.planner import IDLE, Planner, Setpoint
from quadsim.control.layout import REF_COLUMNS
from quadsim.control.se3 import SE3
from quadsim.errors import QuadsimError
from quadsim.planning.export import CRAZYFLIE_MAX_PIECES, load_crazyflie_csv
from quadsim.planning.polynomial import PiecewisePolynomial
from quadsim.sim import SimConfig, Simulator, flight_log, timers
from quadsim.sim.flightlog import Flight, Status, end_message
from quadsim.sim.plugins import ReferenceView, StateView
from quadsim.sim.termination import FLYING, failure_limits, outcome, termination
from quadsim.world import World
from quadsim.world.scene import FLOOR

TOUCHDOWN_SPEED = 0.5  # m/s: slower floor contact is resting or landing
PIECE_BYTES = 132  # the firmware's poly4d: 4 x 8 float32 coefficients and a float32 duration
LANDED_HEIGHT = 0.02  # m above the floor: the vehicle sits on it
_REALTIME_CHUNK = 0.02  # s of simulated time between checks of the wall clock
_BLOCK = 512  # control steps of setpoints computed at once


class HighLevelCommander:
    """cflib.crazyflie.high_level_commander.HighLevelCommander's methods on the simulator.
    Units: m, s, rad. group_mask works as on the firmware (0: every group)."""

    ALL_GROUPS = 0
    TRAJECTORY_TYPE_POLY4D = 0
    TRAJECTORY_TYPE_POLY4D_COMPRESSED = 1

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

    def start_trajectory(self, trajectory_id, time_scale=1.0, relative=False, reversed=False, group_mask=ALL_GROUPS):
        """Fly a defined trajectory from now; time_scale > 1 slower; relative: shifted to
        start at the current setpoint; reversed: from its end to its start."""
        if not (isinstance(time_scale, (int, float)) and math.isfinite(time_scale) and time_scale > 0):
            raise QuadsimError(f"start_trajectory: time_scale must be a number > 0, got {time_scale!r}")
        if self._mine(group_mask):
            cf = self._cf
            cf.planner.start_trajectory(cf.defined(trajectory_id), cf.setpoint_now(), cf.time, float(time_scale),
                                        bool(relative), bool(reversed))

    def define_trajectory(self, trajectory_id, offset, n_pieces, type=TRAJECTORY_TYPE_POLY4D):
        """Name n_pieces pieces of the trajectory memory from byte `offset` (a multiple of 132)."""
        self._cf.define(trajectory_id, offset, n_pieces, type)


def _duration(value) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise QuadsimError(f"duration_s must be a number >= 0 s, got {value!r}")
    return float(value)


class SimCrazyflie:
    """The simulated Crazyflie a script's main(cf) gets. realtime: sleep() also waits for the
    wall clock to catch up with simulated time. `flight()` gives the Flight so far."""

    def __init__(self, world: World, config: SimConfig = SimConfig(), realtime: bool = False, start=None):
        self.world, self.config, self.realtime = world, config, bool(realtime)
        sim = Simulator(world, config)
        self.model, self.vehicle, self.actuation, self.contacts = sim.model, sim.vehicle, sim.actuation, sim.contacts
        self.row, self.substeps, self.dt = sim.row, sim.substeps, config.control_dt
        self.data = mujoco.MjData(self.model)
        self.controller = SE3(self.vehicle, config.gains, config.control_dt)
        self.planner = Planner()
        self.high_level_commander = HighLevelCommander(self)
        self.memory: list[tuple[float, np.ndarray]] = []  # (duration, (8, 4) coefficients) a piece
        self.trajectories: dict[int, PiecewisePolynomial] = {}
        self._floor = self.model.geom(FLOOR).id
        self._floor_z = float(world.lower[2])
        self._lim = failure_limits(config, world.bounds.tolist())
        self._state, self._reference = StateView(self.data), ReferenceView()
        self._off = (0.0, 0.0, 0.0, 0.0, *map(float, self.vehicle.thrust_min))
        self._log, self._refs = bytearray(), bytearray()
        self._pack_ref = struct.Struct(f"{REF_COLUMNS}d").pack
        self._pack_command = struct.Struct("8d").pack
        self._zeros = (0.0,) * (REF_COLUMNS - 3)
        self.k = 0
        self._ended: tuple[Status, str, str | None] | None = None
        self._wall0 = None
        self._place_on_floor(world.start if start is None else start)

    @property
    def time(self) -> float:
        """Simulated seconds since the script started."""
        return self.k * self.dt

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
    def sleep(self, seconds: float) -> None:
        """Advance simulated time by `seconds` (whole control steps, rounded)."""
        steps = int(round(max(float(seconds), 0.0) / self.dt))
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
        """`steps` control steps (fewer if the flight ends): termination, setpoint, SE(3), motors.
        The planner's rows come a block at a time: no command can come in during a sleep."""
        with timers.off():
            while steps > 0 and self._ended is None:
                n = min(steps, _BLOCK)
                self._fly(*self.planner.table((self.k + np.arange(n)) * self.dt))
                steps -= n

    def _fly(self, table: np.ndarray, flying: np.ndarray) -> None:
        d, model, nstep = self.data, self.model, self.substeps
        lim, check, dt = self._lim, termination, self.dt
        state, ref = self._state, self._reference
        ref_mv, width = ref._mv, REF_COLUMNS
        rows, flags = memoryview(table.reshape(-1)), flying.tolist()
        ctrl, log, refs = d.ctrl, self._log, self._refs
        update, actuate = self.controller.update, self.actuation
        qpos_mv, qvel_mv, act_mv = memoryview(d.qpos), memoryview(d.qvel), memoryview(d.act)
        for j, on in enumerate(flags):
            qpos, qvel = qpos_mv.tolist(), qvel_mv.tolist()
            code = check(lim, 0, self._crash_contacts(qvel) if d.ncon else 0, qpos, qvel)
            if code != FLYING:
                hit = self.contacts.collided_with(d) if d.ncon else None
                status, message = outcome(code, self.k, self.config, qpos, qvel, hit, True)
                self._ended = (status, message, hit)
                return
            if on:
                ref_mv[:] = rows[j * width:(j + 1) * width]
                out = actuate(update(self.k * dt, state, ref), state)
                refs += ref_mv
            else:  # motors off; the reference is where the vehicle is
                out = self._off
                refs += self._pack_ref(*qpos[0:3], *self._zeros)
            log += qpos_mv
            log += qvel_mv
            log += act_mv
            log += self._pack_command(*out)
            ctrl[0], ctrl[1], ctrl[2], ctrl[3] = out[4], out[5], out[6], out[7]
            mujoco.mj_step(model, d, nstep)
            self.k += 1

    def _crash_contacts(self, qvel) -> int:
        """Contacts that end the flight: all but the floor's below TOUCHDOWN_SPEED."""
        d = self.data
        slow = qvel[0] ** 2 + qvel[1] ** 2 + qvel[2] ** 2 < TOUCHDOWN_SPEED ** 2
        n = 0
        for c in d.contact[:d.ncon]:
            if slow and self._floor in (c.geom1, c.geom2):
                continue
            n += 1
        return n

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
        n = len(self._log) // (8 * self.row.columns)
        rows = np.frombuffer(bytes(self._log), count=n * self.row.columns).reshape(n, self.row.columns).copy()
        table = np.frombuffer(bytes(self._refs), count=n * REF_COLUMNS).reshape(n, REF_COLUMNS)
        log = flight_log(np.arange(n) * self.dt, table, rows, self.row, self.vehicle, self.actuation)
        end = self.data.qpos[0:3].copy()
        if self._ended is not None:
            status, message, hit = self._ended
            return Flight(status, message, self.time, end, hit, log)
        goal, tol = self.world.goal, self.config.goal_tolerance
        if goal is None:
            return Flight(Status.TIMEOUT, f"the script ended at t={self.time:.3f} s (the map has no goal)",
                          self.time, end, None, log)
        landed = self.planner.state == IDLE and end[2] - self._floor_z < LANDED_HEIGHT
        off = np.hypot(*(end[:2] - goal[:2]))
        if off < tol and (landed or abs(end[2] - goal[2]) < tol):
            return Flight(Status.REACHED_GOAL, end_message(Status.REACHED_GOAL, self.time) +
                          (" (landed)" if landed else ""), self.time, end, None, log)
        return Flight(Status.TIMEOUT, f"the script ended at t={self.time:.3f} s, {np.linalg.norm(end - goal):.3f} m "
                      "from the goal", self.time, end, None, log)


_real_sleep = time.sleep  # the wall clock's, kept before a script's time.sleep is replaced
