"""The closed loop: SE(3) controller at its control rate against MuJoCo physics.

The reference is sampled once, before the loop, at every control step; each step then reads
the state as Python floats, runs the controller and the mixer, writes four motor commands and
steps MuJoCo. Each step appends its state and command bytes to one bytearray, and the log's
arrays are views of one copy of it: no per-step objects to keep, one memcpy at the end.
"""

from __future__ import annotations

import functools
import math
import struct
from dataclasses import dataclass, field

import mujoco
import numpy as np

from quadsim.control.mixer import Mixer, mix
from quadsim.control.se3 import Gains, controller_constants, se3_wrench
from quadsim.errors import QuadsimError
from quadsim.flightlog import RAN_TO_END, Flight, FlightLog, Status, end_message
from quadsim.jit import compile_kernel, resolve_engine
from quadsim.scene import compile_scene
from quadsim.trajectory import Trajectory
from quadsim.vehicle import Vehicle, vehicle_from_model
from quadsim.world import World


@dataclass(frozen=True)
class SimConfig:
    """control_rate: Hz. physics_timestep: s (None: the model's, 0.002); must divide the
    control period. The flight ends at the goal once the reference is over and the vehicle is
    within goal_tolerance (m) of its final point at under goal_speed (m/s); it times out
    settle_time (s) after the reference ends. Faster than max_speed (m/s) or max_body_rate
    (rad/s), or any non-finite state, is a divergence. engine: "python" runs the control step
    in CPython; "numba" compiles it (the `fast` extra; ~1 s to compile the first time, cached on
    disk after that; ~1.3x faster a step); "auto" picks numba when it is installed."""

    control_rate: float = 500.0
    physics_timestep: float | None = None
    goal_tolerance: float = 0.05
    goal_speed: float = 0.1
    settle_time: float = 5.0
    max_speed: float = 50.0
    max_body_rate: float = 100.0
    gains: Gains = field(default_factory=Gains)
    engine: str = "python"

    @property
    def control_dt(self) -> float:
        return 1.0 / self.control_rate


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


def control_step(c, integral, mc, qpos, qvel, table, k, ctrl):
    """One control step: the SE(3) wrench for reference row k, mixed into rotor thrusts that
    are written to `ctrl`. Returns (u1, Mx, My, Mz, f1, f2, f3, f4). The kernel numba compiles
    (see quadsim.jit); the python engine makes the same two calls inline in Simulator.run,
    which saves a call a step."""
    u1, mx, my, mz = se3_wrench(c, integral, qpos, qvel, table[k])
    f1, f2, f3, f4 = mix(mc, u1, mx, my, mz)
    ctrl[0] = f1
    ctrl[1] = f2
    ctrl[2] = f3
    ctrl[3] = f4
    return u1, mx, my, mz, f1, f2, f3, f4


@functools.cache
def compiled_control_step():
    """control_step compiled by numba, with the controller and mixer inlined into it."""
    from numba.extending import register_jitable

    from quadsim.control import mixer, se3

    inlined = (se3.se3_wrench, mixer.mix, mixer._headroom, mixer._room)
    for fn in inlined:
        register_jitable(fn)
    return compile_kernel(control_step, inlined)


class _FlightStopped:
    """A flight that stopped early; `flight` holds the log up to that moment, so it can still
    be recorded. A caller that knows more (the mission) attaches the flown `world` and `plan`."""

    def __init__(self, flight: Flight):
        super().__init__(flight.message)
        self.flight = flight
        self.world = None
        self.plan = None


class FlightInterrupted(_FlightStopped, KeyboardInterrupt):
    """Ctrl-C during a flight."""


class FlightError(_FlightStopped, RuntimeError):
    """An exception inside the loop (a bug, not a failed flight); raised from the original."""


class Simulator:
    """A compiled scene with its vehicle, controller and mixer; `run(trajectory)` flies it.
    Each run starts from a fresh MjData, so the same inputs give an identical log."""

    def __init__(self, world: World, config: SimConfig = SimConfig()):
        self.world, self.config = world, config
        self.model = compile_scene(world, timestep=config.physics_timestep)
        self.vehicle: Vehicle = vehicle_from_model(self.model)
        if list(self.vehicle.actuator_ids) != list(range(self.model.nu)):
            raise ValueError("the vehicle's actuators must be the model's only actuators")
        self.mixer = Mixer(self.vehicle)
        ratio = config.control_dt / self.model.opt.timestep
        self.substeps = int(round(ratio))
        if self.substeps < 1 or abs(ratio - self.substeps) > 1e-6:
            raise QuadsimError(f"physics timestep {self.model.opt.timestep} s must divide the control "
                               f"period {config.control_dt} s")
        self._geom_names = [self.model.geom(i).name for i in range(self.model.ngeom)]
        self._quad_geoms = {i for i in range(self.model.ngeom)
                            if self.model.geom_bodyid[i] == self.vehicle.body_id}

    def reference_table(self, trajectory: Trajectory) -> tuple[np.ndarray, np.ndarray]:
        """Control-step times (N,) up to the timeout and the (N, 14) reference rows the
        controller reads: position, velocity, acceleration, jerk, yaw, yaw rate. Only the
        moving part is sampled; the rows after it repeat the first sample past the end."""
        dt = self.config.control_dt
        n = int(math.ceil((trajectory.duration + self.config.settle_time) / dt)) + 1
        t = np.arange(n) * dt
        m = min(n, int(trajectory.duration / dt) + 2)  # the rows through the end, plus one past it
        r = trajectory.sample(t[:m])
        table = np.empty((n, 14))
        table[:m] = np.column_stack([r.position, r.velocity, r.acceleration, r.jerk, r.yaw, r.yaw_rate])
        table[m:] = table[m - 1]
        return t, table

    def start_hovering(self, model: mujoco.MjModel, data: mujoco.MjData, table: np.ndarray) -> None:
        """Put `data` (of `model`: this scene's, or a copy with extra sensors) at rest at the
        reference's first point and yaw, rotors at hover thrust."""
        vehicle = self.vehicle
        mujoco.mj_resetData(model, data)
        yaw0 = table[0, 12]
        data.qpos[0:3] = table[0, 0:3]
        data.qpos[3:7] = [math.cos(yaw0 / 2), 0.0, 0.0, math.sin(yaw0 / 2)]
        data.act[vehicle.actuator_ids] = vehicle.hover_thrust
        data.ctrl[vehicle.actuator_ids] = vehicle.hover_thrust
        mujoco.mj_forward(model, data)

    def run(self, trajectory: Trajectory, stop_at_goal: bool = True) -> Flight:
        """Fly `trajectory` from rest at its first point; with stop_at_goal=False the flight
        runs to the timeout unless it fails first (used by step responses)."""
        cfg, model, vehicle = self.config, self.model, self.vehicle
        dt = cfg.control_dt
        data = mujoco.MjData(model)
        times, table = self.reference_table(trajectory)
        n = len(table)
        self.start_hovering(model, data, table)

        step, nstep = mujoco.mj_step, self.substeps
        qpos_arr, qvel_arr, ctrl = data.qpos, data.qvel, data.ctrl
        # Memoryviews of MjData: tolist() and item writes cost less than numpy's, and `log +=
        # view` appends the bytes, one memcpy.
        qpos_mv, qvel_mv, act_mv = memoryview(qpos_arr), memoryview(qvel_arr), memoryview(data.act)
        read_qpos, read_qvel = qpos_mv.tolist, qvel_mv.tolist
        pack_command = struct.Struct("8d").pack
        c = controller_constants(vehicle, cfg.gains, cfg.control_dt)
        mc = self.mixer.constants
        compiled = resolve_engine(cfg.engine, steps=n) == "numba"
        if compiled:  # numba reads arrays; CPython is fastest on tuples and lists
            kernel, c, mc, integral = compiled_control_step(), np.array(c), np.array(mc), np.zeros(3)
        else:  # reference row k as a tuple, unpacked at step k (each step takes exactly one)
            next_ref = struct.Struct("14d").iter_unpack(table).__next__
            integral, ctrl = [0.0, 0.0, 0.0], memoryview(ctrl)
        xlo, xhi, ylo, yhi, zlo, zhi = self.world.bounds.tolist()
        v2max, w2max = cfg.max_speed**2, cfg.max_body_rate**2
        goal = table[-1, 0:3].tolist()
        k_goal = int(math.ceil(trajectory.duration / dt)) if stop_at_goal else n
        tol2, slow2 = cfg.goal_tolerance**2, cfg.goal_speed**2

        log = bytearray()  # rows of qpos, qvel, act and the command, as _build_log reads them
        status, message, collided = Status.TIMEOUT, "", None
        stopped, k = None, 0
        try:
            for k in range(n):
                qpos = read_qpos()
                qvel = read_qvel()
                x, y, z = qpos[0], qpos[1], qpos[2]
                vx, vy, vz, wx, wy, wz = qvel
                if data.ncon:
                    status, collided = Status.COLLISION, self._collision_geom(data)
                    message = end_message(status, k * dt, qpos, collided=collided)
                    break
                if not (xlo <= x <= xhi and ylo <= y <= yhi and zlo <= z <= zhi):
                    status = Status.DIVERGED if not all(map(math.isfinite, qpos)) else Status.OUT_OF_BOUNDS
                    message = end_message(status, k * dt, qpos)
                    break
                v2, w2 = vx * vx + vy * vy + vz * vz, wx * wx + wy * wy + wz * wz
                if not (v2 < v2max and w2 < w2max):
                    status = Status.DIVERGED
                    message = end_message(status, k * dt, speed=math.sqrt(v2), body_rate=math.sqrt(w2))
                    break
                if k >= k_goal:
                    dx, dy, dz = x - goal[0], y - goal[1], z - goal[2]
                    if dx * dx + dy * dy + dz * dz < tol2 and v2 < slow2:
                        status = Status.REACHED_GOAL
                        message = end_message(status, k * dt)
                        break
                log += qpos_mv
                log += qvel_mv
                log += act_mv
                if compiled:
                    log += pack_command(*kernel(c, integral, mc, qpos_arr, qvel_arr, table, k, ctrl))
                else:  # control_step's body
                    u1, mx, my, mz = se3_wrench(c, integral, qpos, qvel, next_ref())
                    f1, f2, f3, f4 = mix(mc, u1, mx, my, mz)
                    ctrl[0] = f1
                    ctrl[1] = f2
                    ctrl[2] = f3
                    ctrl[3] = f4
                    log += pack_command(u1, mx, my, mz, f1, f2, f3, f4)
                step(model, data, nstep)
            else:  # the reference and its settle time are over
                k = n
                if not stop_at_goal and self._settled(qpos_arr, qvel_arr, goal):
                    status, message = Status.REACHED_GOAL, RAN_TO_END
                else:
                    message = end_message(status, n * dt, settle_time=cfg.settle_time)
        except BaseException as e:  # Ctrl-C or a bug: keep what was flown, let the caller save it
            stopped = e
            what = "interrupted by the user" if isinstance(e, KeyboardInterrupt) else f"{type(e).__name__}: {e}"
            message = f"{what} at t={k * dt:.3f} s"
        log = self._build_log(times, table, log)
        # The state that ended the flight (not logged: no command was computed from it).
        flight = Flight(status, message, k * dt, qpos_arr[0:3].copy(), collided, log)
        if isinstance(stopped, KeyboardInterrupt):
            raise FlightInterrupted(flight) from stopped
        if stopped is not None:
            raise FlightError(flight) from stopped
        return flight

    def _settled(self, qpos, qvel, goal) -> bool:
        """Within goal_tolerance of `goal` and slower than goal_speed."""
        d = np.asarray(qpos[0:3]) - goal
        v = np.asarray(qvel[0:3])
        return bool(d @ d < self.config.goal_tolerance**2 and v @ v < self.config.goal_speed**2)

    def _collision_geom(self, data: mujoco.MjData) -> str:
        for c in data.contact[: data.ncon]:
            for g in (c.geom1, c.geom2):
                if g not in self._quad_geoms:
                    return self._geom_names[g]
        return "vehicle"

    def _build_log(self, times, table, log: bytearray) -> FlightLog:
        """The FlightLog of the whole rows in `log` (an interrupt or an error may fall inside a
        row): views of one copy of them, which leaves behind the slack a grown bytearray has."""
        nu = self.model.nu
        cols = 7 + 6 + nu + 8  # qpos, qvel, act, command
        n = len(log) // (8 * cols)
        rows = np.frombuffer(log, count=n * cols).reshape(n, cols).copy()
        return flight_log(times, table, rows[:, 0:7], rows[:, 7:13], rows[:, 13 + nu:], rows[:, 13:13 + nu],
                          self.vehicle)


def flight_log(times, table, qpos, qvel, commands, thrusts, vehicle: Vehicle) -> FlightLog:
    """The FlightLog of n logged steps: times (>= n,) s and reference table (>= n, 14) as
    reference_table gives them; qpos (n, 7), qvel (n, 6); commands (n, 8): u1, Mx, My, Mz and
    the four rotor commands; thrusts (n, 4) delivered by the motors. Takes ownership of the arrays."""
    n = len(qpos)
    return FlightLog(
        time=times[:n].copy(),
        position=qpos[:, 0:3],
        velocity=qvel[:, 0:3],
        attitude=qpos[:, 3:7],
        body_rates=qvel[:, 3:6],
        desired_position=table[:n, 0:3].copy(),
        desired_velocity=table[:n, 3:6].copy(),
        desired_acceleration=table[:n, 6:9].copy(),
        desired_yaw=table[:n, 12].copy(),
        thrust=commands[:, 0],
        moments=commands[:, 1:4],
        rotor_commands=commands[:, 4:8],
        rotor_thrusts=thrusts,
        rotor_speeds=vehicle.rotor_speeds(thrusts),
    )
