"""Copies of one task stepped together: the one implementation behind the single and the
vector environment (the single one is a batch of one), so their transitions agree.

One agent step is `repeat` control steps (control rate / agent rate, 5 by default: the agent
acts at 100 Hz, the built-in inner loops run at the loop's 500 Hz). Each control step turns
every copy's command into rotor thrusts (quadsim.control.actuation), steps the physics of
all the copies in one `mujoco.rollout` call (the scene of quadsim.sim.batch, with its
contact-counting sensor), then asks quadsim.sim.termination whether each copy crashed. A
copy that ends inside an agent step stops there.

Observation (float32), in order:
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

from dataclasses import dataclass

import mujoco
import mujoco.rollout
import numpy as np

from quadsim.envs.actions import ActionMap
from quadsim.envs.tasks import Task
from quadsim.errors import QuadsimError
from quadsim.flightlog import Status
from quadsim.jit import resolve_engine
from quadsim.sim import SimConfig, Simulator
from quadsim.sim.batch import _scene as batch_scene
from quadsim.sim.termination import COLLISION, FLYING, failure_limits, outcome, termination

AGENT_RATE = 100.0
ATTITUDES = ("matrix", "quaternion")
_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
FLYING_STATUS = "flying"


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


class _Rows:
    """A copy's state as quadsim.control.protocol.State: views of its row of the state array."""

    __slots__ = ("position", "quaternion", "velocity", "angular_velocity", "rotor_thrusts")

    def __init__(self, row: np.ndarray, nu: int):
        # mjSTATE_FULLPHYSICS: time, qpos (7), qvel (6), act (nu), ...
        self.position, self.quaternion = row[1:4], row[4:8]
        self.velocity, self.angular_velocity = row[8:11], row[11:14]
        self.rotor_thrusts = row[14:14 + nu]


class Copies:
    """n copies of `task`, each with its own state, goals and clock."""

    def __init__(self, task: Task, n: int, action_level: str = "ctbr", attitude: str = "matrix",
                 config: SimConfig = SimConfig(), agent_rate: float = AGENT_RATE, time_limit: float | None = None,
                 reward: Reward = Reward()):
        if attitude not in ATTITUDES:
            raise QuadsimError(f"attitude {attitude!r}: pass one of {', '.join(ATTITUDES)}")
        repeat = config.control_rate / agent_rate
        if round(repeat) < 1 or abs(repeat - round(repeat)) > 1e-9:
            raise QuadsimError(f"agent_rate {agent_rate:g} Hz must divide the control rate {config.control_rate:g} Hz")
        self.task, self.n, self.config, self.reward = task, int(n), config, reward
        self.repeat = int(round(repeat))
        self.dt = 1.0 / agent_rate
        self.max_steps = int(round((task.time_limit if time_limit is None else time_limit) * agent_rate))
        sim = Simulator(task.world, config)
        scene = batch_scene(sim)
        self.model, self.contacts_of, self.contact_adr = scene.model, scene.contacts, scene.contact_adr
        self.vehicle, self.actuation, self.substeps = sim.vehicle, sim.actuation, sim.substeps
        self.actions = ActionMap(self.vehicle, action_level)
        self.matrix = attitude == "matrix"
        self.lim = failure_limits(config, task.world.bounds.tolist())  # the env keeps its own clock and goals
        self.scratch = mujoco.MjData(self.model)
        nstate = mujoco.mj_stateSize(self.model, _FULL)
        self.state = np.zeros((self.n, nstate))
        self.pre = np.zeros((self.n, nstate))  # each copy's state before its last physics substep
        self.contacts = np.zeros(self.n)
        self.rows = [_Rows(self.state[i], self.model.nu) for i in range(self.n)]
        self._qpos = [memoryview(self.state[i, 1:8]) for i in range(self.n)]
        self._qvel = [memoryview(self.state[i, 8:14]) for i in range(self.n)]
        self._out = np.empty((self.n, self.substeps, nstate))  # rollout outputs when every copy steps
        self._sens = np.empty((self.n, self.substeps, self.model.nsensordata))
        self._ended_at = np.zeros(self.n, dtype=np.int64)  # the control step a copy's episode ended
        self._kernels = None
        if action_level in ("ctbr", "rotor_thrusts") and resolve_engine(config.engine) == "numba":
            from quadsim.envs.kernel import CTBR_LEVEL, ROTORS_LEVEL, kernel_constants, kernels

            self._kernels = kernels()
            self._level_code = CTBR_LEVEL if action_level == "ctbr" else ROTORS_LEVEL
            self._consts = kernel_constants(self.vehicle, config.gains)
            self._lim_array = np.array(self.lim)
        self.rollout = mujoco.rollout.Rollout(nthread=0)
        self.models, self.datas = [self.model] * self.n, [mujoco.MjData(self.model)]
        self.goals: list[np.ndarray] = [np.zeros((1, 3))] * self.n
        self.goal_index = np.zeros(self.n, dtype=np.int64)
        self.goal = np.zeros((self.n, 3))
        self.last_action = np.tile(self.actions.hover, (self.n, 1)).astype(np.float64)
        self.steps = np.zeros(self.n, dtype=np.int64)
        attitude_size = 9 if self.matrix else 4
        self.obs_size = 3 + attitude_size + 3 + 3 + 4 + task.readout_size

    # -- episodes -----------------------------------------------------------------------
    def reset(self, i: int, rng: np.random.Generator) -> None:
        """Start copy i's episode from task.sample(rng): that state, rotors at hover thrust."""
        start = self.task.sample(rng)
        d, v = self.scratch, self.vehicle
        mujoco.mj_resetData(self.model, d)
        d.qpos[0:3], d.qpos[3:7] = start.position, start.quaternion
        d.qvel[0:3], d.qvel[3:6] = start.velocity, start.angular_velocity
        d.act[v.actuator_ids] = v.hover_thrust
        mujoco.mj_forward(self.model, d)
        mujoco.mj_getState(self.model, d, self.state[i], _FULL)
        self.pre[i] = self.state[i]
        self.contacts[i] = 0.0
        self.goals[i] = np.asarray(start.goals, dtype=float)
        self.goal_index[i] = 0
        self.goal[i] = self.goals[i][0]
        self.last_action[i] = self.actions.hover
        self.steps[i] = 0

    # -- one agent step -----------------------------------------------------------------
    def step(self, actions: np.ndarray, cols: np.ndarray):
        """Step the copies `cols` (int indices) with their rows of actions (n, 4). Returns
        reward, terminated, truncated (n,) (zero/False outside cols), and per copy the status
        (FLYING_STATUS or a quadsim Status value), the end message and the geom hit (or None)."""
        n, cols = self.n, np.asarray(cols, dtype=np.int64)
        actions = np.clip(np.asarray(actions, dtype=np.float64).reshape(n, -1), -1.0, 1.0)
        status: list[str] = [FLYING_STATUS] * n
        message: list[str] = [""] * n
        collided: list[str | None] = [None] * n
        failed = np.zeros(n, dtype=bool)
        fly = self._fly_compiled if self._kernels is not None else self._fly_python
        for i, code in fly(self.actions.scale(actions), cols.tolist()):
            row = self.state[i]
            qpos, qvel = row[1:8].tolist(), row[8:14].tolist()
            hit = self._collided_with(i) if code == COLLISION else None
            k = self._ended_at[i]
            st, message[i] = outcome(code, k, self.config, qpos, qvel, hit, True)
            status[i], collided[i], failed[i] = st.value, hit, True
        self.steps[cols] += 1
        reward, reached = self._reward(actions, cols, failed)
        terminated = failed.copy()
        for i in np.flatnonzero(reached).tolist():
            if self.goal_index[i] + 1 < len(self.goals[i]):
                self.goal_index[i] += 1
                self.goal[i] = self.goals[i][self.goal_index[i]]
            elif self.task.final_goal_ends:
                terminated[i] = True
                status[i] = Status.REACHED_GOAL.value
                message[i] = f"reached the goal at t={self.steps[i] * self.dt:.3f} s"
        truncated = np.zeros(n, dtype=bool)
        truncated[cols] = (self.steps[cols] >= self.max_steps) & ~terminated[cols]
        for i in np.flatnonzero(truncated).tolist():
            status[i], message[i] = Status.TIMEOUT.value, f"time limit at t={self.steps[i] * self.dt:.3f} s"
        self.last_action[cols] = actions[cols]
        return reward, terminated, truncated, status, message, collided

    def _fly_python(self, scaled, alive: list[int]) -> list[tuple[int, int]]:
        """The agent step's control steps for the copies `alive` through Actuation; returns
        (copy, termination code) of those that ended (their control step in _ended_at)."""
        command = self.actions.command
        commands = {i: command(scaled[i].tolist()) for i in alive}
        actuate, rows, lim, check = self.actuation, self.rows, self.lim, termination
        qpos_of, qvel_of, contacts = self._qpos, self._qvel, self.contacts
        ended = []
        for j in range(self.repeat):
            if not alive:
                break
            self._physics(alive, np.array([actuate(commands[i], rows[i]) for i in alive])[:, 4:8])
            still = []
            for i in alive:
                code = check(lim, 0, contacts[i], qpos_of[i].tolist(), qvel_of[i].tolist())
                if code == FLYING:
                    still.append(i)
                else:
                    ended.append((i, code))
                    self._ended_at[i] = self.steps[i] * self.repeat + j + 1
            alive = still
        return ended

    def _fly_compiled(self, scaled, alive: list[int]) -> list[tuple[int, int]]:
        """_fly_python's work in two compiled calls a control step (quadsim.envs.kernel)."""
        actuate, terminate = self._kernels
        idx, ended = np.array(alive, dtype=np.int64), []
        lim = self._lim_array
        for j in range(self.repeat):
            if not len(idx):
                break
            ctrl = np.empty((len(idx), 4))
            actuate(self._level_code, self._consts, scaled, idx, self.state, ctrl)
            self._physics(idx.tolist(), ctrl)
            codes = np.zeros(len(idx), dtype=np.int64)
            terminate(lim, idx, self.contacts, self.state, codes)
            if codes.any():
                for i, code in zip(idx[codes != 0].tolist(), codes[codes != 0].tolist()):
                    ended.append((i, code))
                    self._ended_at[i] = self.steps[i] * self.repeat + j + 1
                idx = idx[codes == 0]
        return ended

    def _physics(self, alive: list[int], ctrl: np.ndarray) -> None:
        """One control step of physics for the copies `alive`, with their rotor thrusts ctrl
        (len(alive), 4) N, in one rollout call."""
        m, nstep = len(alive), self.substeps
        full = m == self.n
        idx = slice(None) if full else np.array(alive)
        s0 = self.state if full else self.state[idx]
        control = np.ascontiguousarray(np.broadcast_to(ctrl[:, None, :], (m, nstep, ctrl.shape[1])))
        out, sens = (self._out, self._sens) if full else (np.empty((m, nstep, self.state.shape[1])),
                                                          np.empty((m, nstep, self.model.nsensordata)))
        self.rollout.rollout(self.models[:m], self.datas, s0, control, skip_checks=True, nstep=nstep,
                             state=out, sensordata=sens)
        self.pre[idx] = s0 if nstep == 1 else out[:, -2]
        self.state[idx] = out[:, -1]
        self.contacts[idx] = sens[:, -1, self.contact_adr]

    def _collided_with(self, i: int) -> str:
        """The geom copy i's last substep touched: contacts of the state it started from."""
        mujoco.mj_setState(self.model, self.scratch, self.pre[i], _FULL)
        mujoco.mj_forward(self.model, self.scratch)
        return self.contacts_of.collided_with(self.scratch)

    def _reward(self, actions, cols, failed):
        w = self.reward
        p, rates = self.state[cols, 1:4], self.state[cols, 11:14]
        d = np.linalg.norm(p - self.goal[cols], axis=1)
        change = np.sum((actions[cols] - self.last_action[cols]) ** 2, axis=1)
        reward = np.zeros(self.n)
        r = w.alive - w.distance * d - w.body_rate * np.linalg.norm(rates, axis=1) - w.action_change * change
        reached = np.zeros(self.n, dtype=bool)
        reached[cols] = (d < self.task.goal_radius) & ~failed[cols]
        r = r + w.goal * reached[cols] - w.crash * failed[cols]
        reward[cols] = np.nan_to_num(r, nan=-w.crash, posinf=-w.crash, neginf=-w.crash)
        return reward, reached

    # -- observation --------------------------------------------------------------------
    def observe(self) -> np.ndarray:
        """(n, obs_size) float32 observations of every copy (module docstring)."""
        s = self.state
        q = s[:, 4:8]
        att = rotation_matrices(q).reshape(self.n, 9) if self.matrix else q
        parts = [s[:, 1:4] - self.goal, att, s[:, 8:11], s[:, 11:14], self.last_action]
        if self.task.readout_size:
            parts.append(self.task.readout(s[:, 1:4]))
        obs = np.concatenate(parts, axis=1).astype(np.float32)
        return np.nan_to_num(obs, nan=0.0, posinf=1e6, neginf=-1e6)

    def info(self, i: int, status: str, message: str, collided: str | None) -> dict:
        return {"status": status, "message": message, "collided_with": collided,
                "goal": self.goal[i].copy(), "goal_index": int(self.goal_index[i]),
                "time": float(self.steps[i] * self.dt)}


def rotation_matrices(q: np.ndarray) -> np.ndarray:
    """(n, 3, 3) body-to-world rotation matrices of (n, 4) quaternions [w, x, y, z] (normalised)."""
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    return np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                     2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                     2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1).reshape(-1, 3, 3)
