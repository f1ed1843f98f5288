"""The closed loop: a controller at its control rate against MuJoCo physics.

The reference is sampled once, before the loop, at every control step (quadsim.control.layout's
reference row). Each step checks termination (quadsim.sim.termination), runs the controller,
turns its command into four rotor thrusts, writes them and steps MuJoCo. Three paths share
that order and those functions:

- the built-in se3, engine "python": the state as Python floats, the law and mixer inline;
- the built-in se3, engine "numba": thousands of control steps and their physics in one
  compiled call (quadsim.sim.native; one kernel call a step where that is not available);
- a plug-in controller (quadsim.control.protocol): `update(t, state, reference)` on views of
  MuJoCo's arrays and of the reference row, its command turned into rotor thrusts by
  quadsim.control.actuation.

The python paths append each step's state and command bytes to one bytearray (one memcpy at
the end); the numba path writes rows of a preallocated array.
"""

from __future__ import annotations

import ctypes
import dataclasses
import functools
import io
import math
import struct
import threading

import mujoco
import numpy as np

from quadsim.control.actuation import Actuation
from quadsim.control.layout import (QPOS, QVEL, REF_ACCELERATION, REF_COLUMNS, REF_JERK, REF_POSITION, REF_SNAP,
                                    REF_VELOCITY, REF_YAW, REF_YAW_RATE)
from quadsim.control.mixer import Mixer, mix
from quadsim.control.plugins import reset_controller
from quadsim.control.se3 import controller_constants, se3_wrench
from quadsim.errors import ControllerError, QuadsimError, describe
from quadsim.physics.wind import check_wind_cost
from quadsim.planning.trajectory import Trajectory
from quadsim.sim import native, timers
from quadsim.sim.config import SimConfig
from quadsim.sim.flightlog import Flight, FlightLog, LogRow, Status
from quadsim.sim.jit import resolve_engine
from quadsim.sim.kernels import kernel_constants, single_kernel
from quadsim.sim.plugins import ControllerRaised, ReferenceView, StateView, controller_failed
from quadsim.sim.profiled import fly_profiled, profiled_model, sensed_log
from quadsim.sim.termination import FLYING, Contacts, blowup_warnings, keep_blowups, limits, outcome, termination
from quadsim.world import World
from quadsim.world.scene import compile_scene
from quadsim.world.vehicle import Vehicle, vehicle_from_model

NATIVE_CHUNK = 8192  # control steps a compiled call flies (~25 ms): Ctrl-C is seen between calls


def open_world(center=(0.0, 0.0, 1.5), half_size: float = 20.0) -> World:
    """An obstacle-free world around `center` for step responses, hover and circles."""
    from quadsim.world import world_from_dict

    c = np.asarray(center, dtype=float)
    ext = [c[0] - half_size, c[0] + half_size, c[1] - half_size, c[1] + half_size,
           0.0, c[2] + half_size]
    # One voxel an axis: the simulator needs no planning grid.
    return world_from_dict({"bounds": {"extents": ext}, "margin": 0.0,
                            "resolution": [ext[1] - ext[0], ext[3] - ext[2], ext[5] - ext[4]]},
                           name="open")


class FlightStopped(BaseException):
    """A flight that stopped early, built with what a caller needs to save it: `flight` (the
    log up to that moment), the flown `world`, and the `plan` when a mission flew one."""

    def __init__(self, flight: Flight, world: World | None = None, plan=None):
        super().__init__(flight.message)
        self.flight, self.world, self.plan = flight, world, plan

    def with_plan(self, plan) -> "FlightStopped":
        """The same stop, built with the mission's plan (raise it from this one)."""
        return type(self)(self.flight, self.world, plan)


class FlightInterrupted(FlightStopped, KeyboardInterrupt):
    """Ctrl-C during a flight; flight.status is INTERRUPTED."""


class FlightError(FlightStopped, RuntimeError):
    """An exception inside the built-in loop (a bug, not a failed flight); flight.status is
    ERROR. A plug-in controller that raises ends its flight with status ERROR instead."""


class Simulator:
    """A compiled scene with its vehicle and controller; `run(trajectory)` flies it. Each run
    starts from MuJoCo's reset state (and the controller's reset()), so the same inputs give
    an identical log.

    controller: None or "se3" for the built-in SE(3) controller (config.gains, on the engine's
    fast path); else a plug-in (quadsim.control.plugins.build_controller: a name, a
    'FILE.py:Class' or 'module:Class' spec, a class built as Class(vehicle), or an instance)."""

    def __init__(self, world: World, config: SimConfig = SimConfig(), controller=None, profile=None):
        from quadsim.control.plugins import build_controller

        if not isinstance(config, SimConfig):
            raise TypeError(f"config must be a SimConfig, got {type(config).__name__}")
        self.world, self.config = world, config
        self.model = compile_scene(world, timestep=config.physics_timestep)
        self.vehicle: Vehicle = vehicle_from_model(self.model)
        # A profile with an effect on (quadsim.profiles) flies its own path on its own model
        # (payload, motor lag) that the controller's Vehicle does not see; ideal changes nothing.
        self.profile = profile if profile is not None and not profile.is_ideal else None
        if self.profile is not None:
            self.model = profiled_model(world, config.physics_timestep, self.profile)
        else:  # no loop here reads MuJoCo's sensors, which only output: skipping them changes no state
            self.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR
        keep_blowups(self.model)  # a blown-up state stays, to end the flight as diverged
        if profile is not None and profile.goal_tolerance is not None:
            self.config = config = dataclasses.replace(config, goal_tolerance=profile.goal_tolerance)
        if list(self.vehicle.actuator_ids) != list(range(self.model.nu)):
            raise ValueError("the vehicle's actuators must be the model's only actuators")
        self.mixer = Mixer(self.vehicle)
        ratio = config.control_dt / self.model.opt.timestep
        self.substeps = int(round(ratio))
        if self.substeps < 1 or abs(ratio - self.substeps) > 1e-6:
            raise QuadsimError(f"physics timestep {self.model.opt.timestep} s must divide the control "
                               f"period {config.control_dt} s")
        self.contacts = Contacts(self.model, self.vehicle.body_id)
        self._datas = threading.local()  # one MjData a thread, reset by every run
        self.row = LogRow(self.model.nu)
        self.controller = build_controller(controller, self.vehicle)  # None: the built-in se3
        self.actuation = Actuation(self.vehicle, config.gains)

    def _data(self) -> mujoco.MjData:
        """This thread's MjData of the model. start_hovering resets it (mj_resetData), so a run
        starts from the state a fresh MjData has, without allocating MuJoCo's arena (~14 MB)
        each run."""
        data = getattr(self._datas, "data", None)
        if data is None:
            data = self._datas.data = mujoco.MjData(self.model)
        return data

    def reference_table(self, trajectory: Trajectory) -> tuple[np.ndarray, np.ndarray]:
        """Control-step times (N,) up to the timeout and the (N, REF_COLUMNS) reference rows
        (quadsim.control.layout). Only the moving part is sampled; the rows after it repeat the first
        sample past the end. N is checked against the bound on a flight's steps first."""
        dt = self.config.control_dt
        n = self.config.flight_steps(trajectory.duration)
        t = np.arange(n) * dt
        m = min(n, int(trajectory.duration / dt) + 2)  # the rows through the end, plus one past it
        r = trajectory.sample(t[:m])
        table = np.empty((n, REF_COLUMNS))
        row = table[:m]
        row[:, REF_POSITION], row[:, REF_VELOCITY], row[:, REF_ACCELERATION] = r.position, r.velocity, r.acceleration
        row[:, REF_JERK], row[:, REF_SNAP] = r.jerk, r.snap
        row[:, REF_YAW], row[:, REF_YAW_RATE] = r.yaw, r.yaw_rate
        table[m:] = table[m - 1]
        return t, table

    def start_hovering(self, model: mujoco.MjModel, data: mujoco.MjData, table: np.ndarray) -> None:
        """Put `data` (of `model`: this scene's, or a copy with extra sensors) at rest at the
        reference's first point and yaw, rotors at hover thrust."""
        vehicle = self.vehicle
        mujoco.mj_resetData(model, data)
        yaw0 = table[0, REF_YAW]
        data.qpos[0:3] = table[0, REF_POSITION]
        data.qpos[3:7] = [math.cos(yaw0 / 2), 0.0, 0.0, math.sin(yaw0 / 2)]
        data.act[vehicle.actuator_ids] = vehicle.hover_thrust
        data.ctrl[vehicle.actuator_ids] = vehicle.hover_thrust
        mujoco.mj_forward(model, data)

    def limits(self, table: np.ndarray, trajectory: Trajectory, stop_at_goal: bool) -> tuple[float, ...]:
        """The termination limits of a flight of `table` (quadsim.sim.termination.limits)."""
        n = len(table)
        k_goal = int(np.ceil(trajectory.duration / self.config.control_dt)) if stop_at_goal else n
        return limits(self.config, self.world.bounds.tolist(), table[-1, REF_POSITION].tolist(), k_goal, n)

    def run(self, trajectory: Trajectory, stop_at_goal: bool = True, engine: str | None = None) -> Flight:
        """Fly `trajectory` from rest at its first point; with stop_at_goal=False the flight
        runs to the timeout unless it fails first (used by step responses). engine: this
        flight's engine in place of config.engine (fly_batch resolves one for a whole batch)."""
        cfg, model = self.config, self.model
        times, table = self.reference_table(trajectory)
        data = self._data()
        self.start_hovering(model, data, table)
        lim = self.limits(table, trajectory, stop_at_goal)
        if self.profile is not None:
            check_wind_cost(self.profile.wind, len(table) + 1, cfg.control_dt)  # now: bad input, not a failed flight
            fly = functools.partial(fly_profiled, self, self.profile)
        elif self.controller is not None:
            fly = self._fly_plugin
        elif resolve_engine(engine or cfg.engine, steps=len(table)) == "numba":
            fly = self._fly_numba
        else:
            fly = self._fly_python
        progress = [0, None, 0]  # steps begun, the log (bytearray or array), its rows (array)
        code, failure = FLYING, None
        try:
            with timers.off():
                code = fly(data, table, lim, progress)
        except ControllerError as e:
            if not isinstance(e, ControllerRaised):
                raise  # its reset or first command is unusable: a plug-in error (quadsim.sim.plugins)
            failure = e
        except BaseException as e:  # Ctrl-C or a bug: keep what was flown, let the caller save it
            failure = e
        k, dt = progress[0], cfg.control_dt
        log = self._build_log(times, table, progress[1], progress[2])
        # The profiled path also kept what its sensors and estimator gave, a row a logged step.
        sensed = sensed_log(log.time, progress[3], self.profile) if len(progress) > 3 else None
        end = data.qpos[0:3].copy()  # the state that ended the flight (not logged: no command came from it)
        if failure is None:
            blowup = blowup_warnings(data)
            collided = self.contacts.collided_with(data) if data.ncon and not blowup else None
            status, message = outcome(code, k, cfg, data.qpos.tolist(), data.qvel.tolist(), collided, stop_at_goal,
                                      blowup=blowup, goal=table[-1, REF_POSITION])
            return Flight(status, message, k * dt, end, collided, log, sensed)
        if isinstance(failure, KeyboardInterrupt):
            flight = Flight(Status.INTERRUPTED, f"interrupted by the user at t={k * dt:.3f} s", k * dt, end, None, log,
                            sensed)
            raise FlightInterrupted(flight, self.world) from failure
        if isinstance(failure, ControllerRaised):  # a failed flight, as a crash is
            cause = failure.__cause__
            return Flight(Status.ERROR, f"the controller raised {describe(cause)} at t={k * dt:.3f} s",
                          k * dt, end, None, log, sensed)
        flight = Flight(Status.ERROR, f"{describe(failure)} at t={k * dt:.3f} s", k * dt, end, None, log, sensed)
        raise FlightError(flight, self.world) from failure

    def _fly_python(self, data, table, lim, progress) -> int:
        """The built-in se3 in CPython; returns the termination code. Reference row k as a
        tuple, unpacked at step k (each step takes exactly one); state as tuples."""
        model, step, nstep = self.model, mujoco.mj_step, self.substeps
        qpos_mv, qvel_mv, act_mv = memoryview(data.qpos), memoryview(data.qvel), memoryview(data.act)
        read_qpos, read_qvel, contacts = _state_readers(data)
        pack_command = struct.Struct("8d").pack
        next_ref = struct.Struct(f"{REF_COLUMNS}d").iter_unpack(table).__next__
        c = controller_constants(self.vehicle, self.config.gains, self.config.control_dt)
        mc, integral, ctrl = self.mixer.constants, [0.0, 0.0, 0.0], memoryview(data.ctrl)
        write_ctrl = struct.Struct("4d").pack_into  # the four rotor thrusts in one call, not four item writes
        check = termination
        log = progress[1] = bytearray()  # rows of qpos, qvel, act and the command (LogRow)
        k = 0
        try:  # zero-cost until it exits: the step reached, for the caller, however the loop ends
            for k in range(len(table) + 1):
                qpos = read_qpos(qpos_mv)
                qvel = read_qvel(qvel_mv)
                code = check(lim, k, contacts[0], qpos, qvel)
                if code:
                    return code
                log += qpos_mv
                log += qvel_mv
                log += act_mv
                u1, mx, my, mz = se3_wrench(c, integral, qpos, qvel, next_ref())
                f1, f2, f3, f4 = mix(mc, u1, mx, my, mz)
                write_ctrl(ctrl, 0, f1, f2, f3, f4)
                log += pack_command(u1, mx, my, mz, f1, f2, f3, f4)
                step(model, data, nstep)
        finally:
            progress[0] = k
        raise AssertionError("termination ends every flight at the end of its reference")

    def _fly_numba(self, data, table, lim, progress) -> int:
        """The built-in se3 compiled: NATIVE_CHUNK control steps and their physics a call
        (quadsim.sim.native), or, where compiled code cannot step MuJoCo, one kernel call a
        step (quadsim.sim.kernels)."""
        consts = kernel_constants(controller_constants(self.vehicle, self.config.gains, self.config.control_dt),
                                  self.mixer.constants, lim)
        qpos, qvel, act, ctrl = data.qpos, data.qvel, data.act, data.ctrl
        log = progress[1] = np.empty((len(table), self.row.columns))
        end = len(table) + 1  # termination ends every flight by step len(table)
        if native.available():
            fly, at = native.flight_kernel(), np.zeros(1, dtype=np.int64)
            pointers = (native.mj_step_address(), native.address(self.model), native.address(data),
                        native.ncon_offset())
            k = 0
            try:  # between calls Python sees Ctrl-C; at[0] always counts the rows written
                while k < end:
                    k1 = min(k + NATIVE_CHUNK, end)
                    code = fly(*pointers, self.substeps, consts, qpos, qvel, act, table, ctrl, log, k, k1, at)
                    if code:
                        return code
                    k = k1
            finally:
                progress[0] = progress[2] = int(at[0])
            raise AssertionError("termination ends every flight at the end of its reference")
        model, step, nstep = self.model, mujoco.mj_step, self.substeps
        kernel = single_kernel()
        k = 0
        try:  # zero-cost until it exits: the step reached, for the caller, however the loop ends
            for k in range(end):
                code = kernel(consts, k, data.ncon, qpos, qvel, act, table, ctrl, log)
                if code:
                    return code
                progress[2] = k + 1
                step(model, data, nstep)
        finally:
            progress[0] = k
        raise AssertionError("termination ends every flight at the end of its reference")

    def _fly_plugin(self, data, table, lim, progress) -> int:
        """A plug-in controller: update() on views, its command through Actuation's handlers.
        The loop of _fly_python with the plug-in's call in place of the inline law: a body
        shared through a function would cost a call a step on the built-in's path."""
        model, step, nstep, dt = self.model, mujoco.mj_step, self.substeps, self.config.control_dt
        qpos_mv, qvel_mv, act_mv = memoryview(data.qpos), memoryview(data.qvel), memoryview(data.act)
        read_qpos, read_qvel, contacts = _state_readers(data)
        pack_command, write_ctrl = struct.Struct("8d").pack, struct.Struct("4d").pack_into
        state, reference = StateView(data), ReferenceView()
        # Row k into the reference's buffer: a sequential read costs ~0.1 us a step less than
        # slicing the table at row k, for a copy of the table held during the flight (a few ns
        # and REF_COLUMNS * 8 bytes a row: 4 MB for a minute at 500 Hz).
        next_row, ref_mv = io.BytesIO(table.tobytes()).readinto, reference._mv
        controller, ctrl = self.controller, memoryview(data.ctrl)
        update, handlers, reject = controller.update, self.actuation.handlers, self.actuation.reject
        check = termination
        reset_controller(controller)
        log = progress[1] = bytearray()
        k = 0
        try:  # zero-cost until it exits: the step reached, for the caller, however the loop ends
            for k in range(len(table) + 1):
                qpos = read_qpos(qpos_mv)
                qvel = read_qvel(qvel_mv)
                code = check(lim, k, contacts[0], qpos, qvel)
                if code:
                    return code
                log += qpos_mv
                log += qvel_mv
                log += act_mv
                next_row(ref_mv)  # each step reads exactly one row, as _fly_python's next_ref
                try:
                    command = update(k * dt, state, reference)
                    try:
                        handler = handlers[type(command)]
                    except KeyError:
                        reject(command)
                    u1, mx, my, mz, f1, f2, f3, f4 = handler(command, qpos, qvel)  # finite, or it raises
                except BaseException as e:  # its sys.exit too; Ctrl-C comes back as it is
                    raise controller_failed(controller, k, e) from e
                write_ctrl(ctrl, 0, f1, f2, f3, f4)
                log += pack_command(u1, mx, my, mz, f1, f2, f3, f4)
                step(model, data, nstep)
        finally:
            progress[0] = k
        raise AssertionError("termination ends every flight at the end of its reference")

    def _build_log(self, times, table, log, n: int) -> FlightLog:
        """The FlightLog of the whole rows in `log`: a bytearray of rows (an interrupt or an
        error may fall inside a row), or an array whose first n rows were written."""
        cols = self.row.columns
        if isinstance(log, np.ndarray):
            rows = _first_rows(log, n)
        else:
            log = log if log is not None else bytearray()
            n = len(log) // (8 * cols)
            rows = np.frombuffer(log, count=n * cols).reshape(n, cols)  # a view: the bytes are this flight's
        return flight_log(times, table, rows, self.row, self.vehicle, self.actuation)


def _state_readers(data: mujoco.MjData):
    """(read_qpos, read_qvel, contacts) for the CPython loops: read_qpos(memoryview(data.qpos))
    and read_qvel(memoryview(data.qvel)) give the state as tuples (struct's unpack: ~20 ns
    less than memoryview.tolist), contacts[0] the contact count: a view of mjData's ncon where
    quadsim.sim.native finds its slot and the bindings give data's address (~60 ns less a step
    than MjData's getter, which is the fallback). The view is valid while `data` lives: hold it
    no longer than the flight."""
    offset, at = native.ncon_offset(), native.address(data)
    if offset is None or at is None:
        contacts = _ContactCount(data)
    else:
        contacts = memoryview((ctypes.c_int32 * 1).from_address(at + offset)).cast("B").cast("i")
    return struct.Struct(f"{QPOS}d").unpack, struct.Struct(f"{QVEL}d").unpack, contacts


class _ContactCount:
    """contacts[0] is data.ncon: _state_readers' fallback."""

    __slots__ = ("data",)

    def __init__(self, data: mujoco.MjData):
        self.data = data

    def __getitem__(self, i: int) -> int:
        return self.data.ncon


def flight_log(times, table, rows, row: LogRow, vehicle: Vehicle, actuation: Actuation) -> FlightLog:
    """The FlightLog of n logged steps: times (>= n,) s and reference table (>= n, REF_COLUMNS)
    as reference_table gives them, rows (n, row.columns) laid out as `row` says. Rows of a
    rotor-level command (u1 and moments NaN) get the wrench their rotor commands make. Takes
    ownership of all three (the log's arrays may be views of them)."""
    n = len(rows)
    command, rotors = rows[:, row.command], rows[:, row.rotor_commands]
    unset = np.isnan(command[:, 0])
    if unset.any():
        command[unset] = actuation.wrench_of(rotors[unset])
    thrusts = rows[:, row.act]
    times, table = _first_rows(times, n), _first_rows(table, n)
    return FlightLog(
        time=times,
        position=rows[:, 0:3],
        velocity=rows[:, 7:10],
        attitude=rows[:, 3:7],
        body_rates=rows[:, 10:13],
        desired_position=table[:, REF_POSITION],
        desired_velocity=table[:, REF_VELOCITY],
        desired_acceleration=table[:, REF_ACCELERATION],
        desired_yaw=table[:, REF_YAW],
        thrust=command[:, 0],
        moments=command[:, 1:4],
        rotor_commands=rotors,
        rotor_thrusts=thrusts,
        rotor_speeds=vehicle.rotor_speeds(thrusts),
    )


def _first_rows(a: np.ndarray, n: int) -> np.ndarray:
    """a[:n], as a view when that keeps at most twice the rows alive, else copied (a flight
    that crashed early must not hold its whole reference table)."""
    return a[:n] if 2 * n >= len(a) else a[:n].copy()
