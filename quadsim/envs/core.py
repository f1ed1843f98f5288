"""Copies of one task stepped together: the one implementation behind the single and the
vector environment (the single one is a batch of one), so their transitions agree.

One agent step is `repeat` control steps (control rate / agent rate, 5 by default: the agent
acts at 100 Hz, the built-in inner loops and MuJoCo run at 500 Hz; physics_rate=100 runs
both at 100 Hz, one physics step an agent step, as RotorPy's environment integrates). Each
control step turns a copy's command into rotor thrusts (quadsim.envs.kernel), steps its
physics with the profile's drag (quadsim.envs.disturbances), then asks
quadsim.sim.termination whether it crashed; a copy that ends inside an agent step stops
there. All of it, for every copy, is one compiled call (quadsim.envs.native) where
quadsim.sim.native.available(); otherwise (no numba, engine="python", or a MuJoCo whose
layout the probe does not know) the same plain-float functions run in CPython around MuJoCo's
mj_step, in the compiled step's order: the same transitions, profiles and randomisation
included, slower.

Observation (float32), in order (position and attitude with the profile's mocap noise, if any):
    position - goal (3,) m, world frame
    attitude: rotation matrix body to world (9,), row-major, or quaternion [w, x, y, z] (4,)
    velocity (3,) m/s, world frame
    body rates (3,) rad/s, body frame
    last action (4,) (the hover action after a reset)
    task readout (Maze: local occupancy, quadsim.envs.tasks.Maze)

Reward, each agent step (weights in Reward):
    alive - distance * |position - goal| - body_rate * |body rates| - action_change * |a - a_last|^2
    + goal in a step that ends within the task's goal_radius of the goal (waypoints: then the
    next goal is the goal; maze: the episode ends; hover: every such step, its goal stays),
    - crash when the episode ends in a collision, out of the bounds or diverged.

Terminated: collision (info "collided_with" names the geom, e.g. block_3 or floor), out of
bounds, diverged (quadsim.sim.termination's limits), or the task's last goal reached.
Truncated: the task's time limit (simulated seconds).
"""

from __future__ import annotations

import copy
import math
import numbers
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from quadsim.control.se3 import Gains
from quadsim.envs import kernel
from quadsim.envs.actions import ActionMap
from quadsim.envs.disturbances import Disturbances, drag_row
from quadsim.envs.tasks import Task
from quadsim.errors import EnvError
from quadsim.physics.actuation import PAYLOAD_BODY, set_motor_lag
from quadsim.physics.wind import wind_series
from quadsim.sim import SimConfig, Simulator, native, timers
from quadsim.sim.flightlog import Status
from quadsim.sim.jit import resolve_engine
from quadsim.sim.profiled import profiled_model
from quadsim.sim.termination import (COLLISION, Contacts, blowup_warnings, clear_warnings, failure_limits, keep_blowups,
                                     outcome, termination)

AGENT_RATE = 100.0
ATTITUDES = ("matrix", "quaternion")
_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
FLYING_STATUS = "flying"
# info["status"] of an episode ended by a NaN or infinite action: it is not stepped, the
# episode terminates with the crash penalty (a finite action out of [-1, 1] is clipped).
BAD_ACTION_STATUS = "non_finite_action"
ACTION_SIZE = 4
REPORT_RATE = 500.0  # Hz the report's inner-loop gains are for
# K_R 1/s^2, K_w 1/s: at 100 Hz a 0.2 rad attitude step holds 0.200 +- 0.006 rad and a 1 rad/s
# rate step 0.99 +- 0.04 rad/s (tests/test_envs.py)
LOW_RATE_GAINS = {"k_rot": (600.0, 600.0, 600.0), "k_rate": (40.0, 40.0, 40.0)}
TRAINING_STEPS = 10**7  # control steps an environment is stepped for: numba pays for itself (quadsim.sim.jit)


@dataclass(frozen=True)
class Reward:
    """Weights of the reward terms (see the module docstring): per step, per m, per rad/s,
    per squared action change, per goal reached, per crash."""

    alive: float = 1.0
    distance: float = 1.0
    body_rate: float = 0.1
    action_change: float = 0.1
    goal: float = 10.0
    crash: float = 10.0


def physics_config(config: SimConfig, physics_rate: float | None) -> SimConfig:
    """config with the inner loops and MuJoCo both at physics_rate Hz (None: config as it is).
    Below 500 Hz the report's inner-loop gains (K_R 4000/4000/3000 1/s^2, K_w 170/170/325 1/s)
    are unstable with the 15 ms motor lag (at 100 Hz body rates ring up to 5-7 rad/s), so
    unless config sets its own, the loops fly LOW_RATE_GAINS there (tests/test_envs.py)."""
    if physics_rate is None:
        return config
    if isinstance(physics_rate, bool) or not isinstance(physics_rate, (int, float)) or not (
            math.isfinite(physics_rate) and physics_rate > 0):
        raise EnvError(f"physics_rate {physics_rate!r}: pass a rate in Hz > 0 (500 the default, 100 as "
                           "RotorPy's environment)")
    gains = config.gains
    if physics_rate < REPORT_RATE and (gains.k_rot, gains.k_rate) == (Gains().k_rot, Gains().k_rate):
        gains = replace(gains, **LOW_RATE_GAINS)
    return replace(config, control_rate=float(physics_rate), physics_timestep=1.0 / float(physics_rate), gains=gains)


class Copies:
    """n copies of `task`, each with its own state, goals, clock and episode disturbances."""

    def __init__(self, task: Task, n: int, action_level: str = "ctbr", attitude: str = "matrix",
                 config: SimConfig = SimConfig(), agent_rate: float = AGENT_RATE, time_limit: float | None = None,
                 reward: Reward = Reward(), physics_rate: float | None = None, profile=None,
                 randomize: dict | None = None):
        if attitude not in ATTITUDES:
            raise EnvError(f"attitude {attitude!r}: pass one of {', '.join(ATTITUDES)}")
        if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1:
            raise EnvError(f"num_envs {n!r}: pass a whole number of copies >= 1")
        _positive("agent_rate", agent_rate, "Hz")
        if time_limit is not None:
            _positive("time_limit", time_limit, "s of simulated time")
        config = physics_config(config, physics_rate)
        repeat = config.control_rate / agent_rate
        if round(repeat) < 1 or abs(repeat - round(repeat)) > 1e-9:
            raise EnvError(f"agent_rate {agent_rate:g} Hz must divide the control rate {config.control_rate:g} Hz")
        self.task, self.n, self.config, self.reward = task, int(n), config, reward
        self.repeat = int(round(repeat))
        self.dt = 1.0 / agent_rate
        self.max_steps = int(round((task.time_limit if time_limit is None else time_limit) * agent_rate))
        self.disturbances = dist = Disturbances(profile, randomize)
        sim = Simulator(task.world, config)
        self.vehicle, self.substeps = sim.vehicle, sim.substeps
        self.actions = ActionMap(self.vehicle, action_level)
        self.level = kernel.LEVEL_CODES[action_level]
        self.consts = kernel.kernel_constants(self.vehicle, config.gains)
        self.matrix = attitude == "matrix"
        self.lim = failure_limits(config, task.world.bounds.tolist())  # the env keeps its own clock and goals
        self.native = resolve_engine(config.engine, TRAINING_STEPS) == "numba" and native.available()
        # No sensors: both steps read ncon, and sensors cost a step and change nothing.
        self.model = profiled_model(task.world, config.physics_timestep, dist.model_profile())
        self.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_SENSOR.value
        self.contacts_of = Contacts(self.model, self.vehicle.body_id)
        # No warm start: the step that makes contact (the episode's last) then depends on the state alone,
        # not on what the one mjData the copies share solved before.
        self.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_WARMSTART.value
        keep_blowups(self.model)  # a copy that blows up ends diverged (quadsim.sim.termination)
        self.models = [copy.deepcopy(self.model) for _ in range(self.n)] if dist.per_copy_model else [self.model] * self.n
        self._lag = self.model.actuator_dynprm[:, 0].copy()
        self.payload_id = self.model.body(PAYLOAD_BODY).id if dist.payload else -1
        self.scratch = mujoco.MjData(self.model)
        nstate = mujoco.mj_stateSize(self.model, _FULL)
        self.state = np.zeros((self.n, nstate))
        self.pre = np.zeros((self.n, nstate))  # each copy's state before its last physics step
        self._ended_at = np.zeros(self.n, dtype=np.int64)  # the control step a copy's episode ended
        self.goals = np.zeros((self.n, 1, 3))  # padded to the most goals an episode had
        self.n_goals = np.ones(self.n, dtype=np.int64)
        self.goal_index = np.zeros(self.n, dtype=np.int64)
        self.goal = np.zeros((self.n, 3))
        self.last_action = np.tile(self.actions.hover, (self.n, 1)).astype(np.float64)
        self.steps = np.zeros(self.n, dtype=np.int64)
        self.rotor_scale = np.ones((self.n, 4))
        self.drag = np.zeros((self.n, 5))
        self.wind = np.zeros((self.n, self.max_steps * self.repeat + 1 if dist.gusty else 1, 3))
        self.noise = np.zeros((self.n, self.max_steps + 1 if dist.noise else 0, 6))
        self.drawn: list[dict] = [{} for _ in range(self.n)]  # each copy's randomised values this episode
        self.obs_size = 3 + (9 if self.matrix else 4) + 3 + 3 + 4 + task.readout_size
        self.obs = np.zeros((self.n, self.obs_size), dtype=np.float32)
        self._flying, self._blank = np.full(self.n, FLYING_STATUS, dtype=object), np.full(self.n, "", dtype=object)
        self._readout = task.readout_arrays()
        self._task = np.array([task.goal_radius, 1.0 if task.final_goal_ends else 0.0])
        w = reward
        self._weights = np.array([w.alive, w.distance, w.body_rate, w.action_change, w.goal, w.crash])
        self._data = d = mujoco.MjData(self.model)  # the one mjData every copy steps in
        if self.native:  # its addresses in quadsim.envs.native.DATA_AT's order
            self._ptrs = np.array([native.address(d), d.qpos.ctypes.data, d.qvel.ctypes.data, d.act.ctypes.data,
                                   d.ctrl.ctypes.data, d.xfrc_applied[self.vehicle.body_id].ctypes.data], dtype=np.int64)
            self._model_at = np.array([native.address(m) for m in self.models], dtype=np.int64)
            from quadsim.envs.native import kernels

            self._step_kernel, self._observe_kernel = kernels()
            self._scratch = np.empty((2, 4))  # the compiled step's action and command
            self._lim_array = np.array(self.lim)

    # -- episodes -----------------------------------------------------------------------
    def reset(self, i: int, rng: np.random.Generator) -> None:
        """Start copy i's episode from task.sample(rng) (that state, rotors at hover thrust),
        then draw its disturbances from rng (quadsim.envs.disturbances)."""
        start = self.task.sample(rng)
        profile, self.drawn[i] = self.disturbances.episode(rng)
        self._disturb(i, profile, rng)
        d, v, model = self.scratch, self.vehicle, self.models[i]
        mujoco.mj_resetData(model, d)
        d.qpos[0:3], d.qpos[3:7] = start.position, start.quaternion
        d.qvel[0:3], d.qvel[3:6] = start.velocity, start.angular_velocity
        d.act[v.actuator_ids] = v.hover_thrust
        mujoco.mj_forward(model, d)
        mujoco.mj_getState(model, d, self.state[i], _FULL)
        self.pre[i] = self.state[i]
        goals = np.asarray(start.goals, dtype=float)
        if len(goals) > self.goals.shape[1]:
            self.goals = np.concatenate([self.goals, np.zeros((self.n, len(goals) - self.goals.shape[1], 3))], axis=1)
        self.goals[i, :len(goals)] = goals
        self.n_goals[i], self.goal_index[i] = len(goals), 0
        self.goal[i] = goals[0]
        self.last_action[i] = self.actions.hover
        self.steps[i] = 0
        self.observe_rows([i])

    def _disturb(self, i: int, p, rng: np.random.Generator) -> None:
        """Copy i's episode profile p into its model and rows (wind and noise drawn from rng)."""
        if self.disturbances.per_copy_model:
            m = self.models[i]
            if self.payload_id >= 0:
                m.body_mass[self.payload_id] = p.payload.mass
                m.body_pos[self.payload_id] = p.payload.offset
            set_motor_lag(m, p.motors, self._lag)
            mujoco.mj_setConst(m, self.scratch)
        self.rotor_scale[i] = p.motors.thrust_scale
        self.drag[i] = drag_row(p)
        if self.disturbances.gusty:
            self.wind[i] = wind_series(p.wind, self.wind.shape[1], self.config.control_dt, rng)
        else:
            self.wind[i, 0] = p.wind.steady
        if self.noise.shape[1]:
            shape = (self.noise.shape[1], 3)
            self.noise[i, :, 0:3] = rng.normal(0.0, p.mocap.position_noise, shape)
            self.noise[i, :, 3:6] = rng.normal(0.0, p.mocap.attitude_noise, shape)

    # -- one agent step -----------------------------------------------------------------
    def step(self, actions: np.ndarray, cols: np.ndarray):
        """Step the copies `cols` (int indices) with their rows of `actions` (n, 4), as
        checked_actions gives them; a copy whose action is not finite is not stepped: its
        episode terminates, status BAD_ACTION_STATUS. Returns
        reward, terminated, truncated (n,) (zero/False outside cols), and per copy (object
        arrays (n,)) the status (FLYING_STATUS or a quadsim Status value), the end message and
        the geom hit ("" if none)."""
        n, cols = self.n, np.asarray(cols, dtype=np.int64)
        actions = np.asarray(actions, dtype=np.float64).reshape(n, ACTION_SIZE)
        bad = np.zeros(n, dtype=bool)
        bad[cols] = ~np.isfinite(actions[cols]).all(axis=1)
        if bad.any():
            cols = cols[~bad[cols]]
        codes = np.zeros(n, dtype=np.int64)
        reward, done = np.zeros(n), np.zeros(n, dtype=bool)
        with timers.off():
            (self._step_native if self.native else self._step_python)(actions, cols, codes, reward, done)
        status, message, collided = self._flying.copy(), self._blank.copy(), self._blank.copy()
        failed = codes != 0
        terminated = failed | done | bad
        for i in np.flatnonzero(bad).tolist():
            reward[i] = -self.reward.crash
            status[i] = BAD_ACTION_STATUS
            message[i] = f"the action {actions[i].tolist()} is not finite at t={self.steps[i] * self.dt:.3f} s"
        truncated = np.zeros(n, dtype=bool)
        truncated[cols] = (self.steps[cols] >= self.max_steps) & ~terminated[cols]
        if terminated.any() or truncated.any():  # the rare step: say how the episodes that ended did
            blowup = self._blowup() if failed.any() else ""
            for i in np.flatnonzero(failed).tolist():
                row = self.state[i]
                hit = self._collided_with(i) if codes[i] == COLLISION else ""
                st, message[i] = outcome(int(codes[i]), int(self._ended_at[i]), self.config, row[1:8].tolist(),
                                         row[8:14].tolist(), hit or None, True, blowup="" if hit else blowup)
                status[i], collided[i] = st.value, hit
            for i in np.flatnonzero(done & ~failed).tolist():
                status[i] = Status.REACHED_GOAL.value
                message[i] = f"reached the goal at t={self.steps[i] * self.dt:.3f} s"
            for i in np.flatnonzero(truncated).tolist():
                status[i], message[i] = Status.TIMEOUT.value, f"time limit at t={self.steps[i] * self.dt:.3f} s"
        return reward, terminated, truncated, status, message, collided

    def _step_native(self, actions, cols, codes, reward, done):
        occupied, origin, resolution, shape, radius, offsets = self._readout
        self._step_kernel(native.mj_step_address(), native.ncon_offset(), self._model_at, self._ptrs,
                          self.level, self.consts, actions, self.actions.gain, self.actions.offset, cols, self.repeat,
                          self.substeps, self.model.opt.timestep, self._lim_array, self.state, self.pre,
                          self.rotor_scale, self.disturbances.drag, self.drag, self.wind, self._ended_at, codes,
                          reward, done, self._task, self._weights, self.last_action, self.goals, self.n_goals,
                          self.goal_index, self.goal, self.steps, self.matrix, self.noise, occupied, origin,
                          resolution, shape, radius, offsets, self.obs, self._scratch)

    def _step_python(self, actions, cols, codes, reward, done):
        """quadsim.envs.native.env_step in CPython: each copy's state row into the shared
        mjData, its control steps (rotor thrusts, drag in the wind, mj_step, termination on
        ncon), its state back, then its reward and observation."""
        model_of, d, body = self.models, self._data, self.vehicle.body_id
        step, get_state, set_state = mujoco.mj_step, mujoco.mj_getState, mujoco.mj_setState
        c, drag_on, last_wind = self.consts, self.disturbances.drag, self.wind.shape[1] - 1
        a = np.clip(actions, -1.0, 1.0)
        cmd = self.actions.scale(a)
        for i in cols.tolist():
            model, s, pre = model_of[i], self.state[i], self.pre[i]
            set_state(model, d, s, _FULL)
            command, scale, code = cmd[i].tolist(), self.rotor_scale[i].tolist(), 0
            for r in range(self.repeat):
                f = kernel.rotor_thrusts(self.level, c, command, s.tolist())
                d.ctrl[:] = [f[k] * scale[k] for k in range(4)]
                for _ in range(self.substeps):
                    if drag_on:
                        wind = self.wind[i, min(self.steps[i] * self.repeat + r, last_wind)]
                        d.xfrc_applied[body] = kernel.aero_force(c, self.drag[i], wind, s.tolist())
                    pre[:] = s
                    step(model, d)
                    get_state(model, d, s, _FULL)
                row = s.tolist()
                code = termination(self.lim, 0, d.ncon, row[1:8], row[8:14])
                if code:
                    self._ended_at[i] = self.steps[i] * self.repeat + r + 1
                    break
            codes[i] = code
            reward[i], done[i] = kernel.finish(i, code != 0, self._task, self._weights, s, a[i], self.last_action,
                                               self.goals, self.n_goals, self.goal_index, self.goal, self.steps,
                                               self.matrix, self.noise, self._readout, self.obs)

    def _blowup(self) -> str:
        """What MuJoCo reported of a blow-up since the last report, in the mjData the copies step
        in (quadsim.sim.termination.blowup_warnings), then forgotten: told once, for the copies
        that ended in that step."""
        said = blowup_warnings(self._data)
        clear_warnings(self._data)
        return said

    def _collided_with(self, i: int) -> str:
        """The geom copy i's last physics step touched: contacts of the state it started from."""
        mujoco.mj_setState(self.models[i], self.scratch, self.pre[i], _FULL)
        mujoco.mj_forward(self.models[i], self.scratch)
        return self.contacts_of.collided_with(self.scratch)

    # -- observation --------------------------------------------------------------------
    def observe_rows(self, rows) -> None:
        """Recompute the observations of copies `rows` from their state rows (after a reset,
        or after a state row was changed by hand)."""
        rows = np.asarray(rows, dtype=np.int64)
        if self.native:
            self._observe_kernel(rows, self.state, self.goal, self.last_action, self.matrix, self.noise, self.steps,
                                 *self._readout, self.obs)
        else:
            for i in rows.tolist():
                kernel.observe(i, self.state[i], self.goal, self.last_action, self.matrix, self.noise,
                               self.steps[i], self._readout, self.obs)

    def observe(self) -> np.ndarray:
        """(n, obs_size) float32 observations of every copy (module docstring)."""
        return self.obs.copy()

    def info(self, i: int, status: str, message: str, collided: str) -> dict:
        return {"status": status, "message": message, "collided_with": collided or None,
                "goal": self.goal[i].copy(), "goal_index": int(self.goal_index[i]),
                "time": float(self.steps[i] * self.dt), "randomized": dict(self.drawn[i])}



def _positive(name: str, value, unit: str) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (math.isfinite(value) and value > 0):
        raise EnvError(f"{name} {value!r}: pass a finite number > 0 ({unit})")


def checked_actions(actions, shape: tuple[int, ...]) -> np.ndarray:
    """`actions` as a float64 array of `shape` ((4,) for the single environment, (n, 4) for the
    vector one), as gymnasium's convention asks: a wrong shape is an EnvError (a ValueError),
    what is not an array of numbers a TypeError; nothing is padded or cut."""
    a = None if actions is None else np.asarray(actions)
    if a is None or a.dtype.kind not in "biuf":
        got = "None" if a is None else f"{type(actions).__name__} of dtype {a.dtype}"
        raise TypeError(f"action: expected an array of numbers of shape {shape}, got {got}")
    if a.shape != shape:
        raise EnvError(f"action: expected shape {shape}, got {a.shape}")
    return a.astype(np.float64)
