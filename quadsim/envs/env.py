"""quadsim's Gymnasium environments: one task, one copy (quadsim.envs.core, a batch of one)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from quadsim.envs.core import ACTION_SIZE, AGENT_RATE, Copies, Reward, checked_actions
from quadsim.envs.tasks import TASKS
from quadsim.errors import EnvError
from quadsim.sim import SimConfig


def make_copies(task: str, n: int, action_level: str = "ctbr", attitude: str = "matrix",
                config: SimConfig | None = None, agent_rate: float = AGENT_RATE, time_limit: float | None = None,
                reward: Reward | None = None, physics_rate: float | None = None, profile=None,
                randomize: dict | None = None, **task_args) -> Copies:
    """The Copies of a task by name ("hover", "waypoints", "maze"); task_args go to its
    constructor (e.g. map="map2" for the maze)."""
    if task not in TASKS:
        raise EnvError(f"task {task!r}: pass one of {', '.join(TASKS)}")
    return Copies(TASKS[task](**task_args), n, action_level, attitude, config or SimConfig(), agent_rate,
                  time_limit, reward or Reward(), physics_rate, profile, randomize)


def spaces(copies: Copies) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    """(observation space, action space) of one copy."""
    obs = gym.spaces.Box(-np.inf, np.inf, (copies.obs_size,), dtype=np.float32)
    return obs, gym.spaces.Box(-1.0, 1.0, (ACTION_SIZE,), dtype=np.float32)


class QuadEnv(gym.Env):
    """A Crazyflie in MuJoCo on a task (quadsim.envs.tasks), acting at agent_rate Hz through an
    action level (quadsim.envs.actions); observation, reward and ends: quadsim.envs.core.

    Arguments: task, action_level ("ctbr" default, "rotor_thrusts", "thrust_attitude"),
    attitude ("matrix" or "quaternion"), config (SimConfig: limits, gains, engine), agent_rate,
    physics_rate (Hz of the inner loops and MuJoCo; None: config's, 500; 100 as RotorPy's
    environment), time_limit (s, default the task's), reward (Reward weights), profile and
    randomize (quadsim.envs.disturbances), and the task's own arguments."""

    metadata = {"render_modes": []}

    def __init__(self, task: str = "hover", **kwargs):
        self.copies = make_copies(task, 1, **kwargs)
        self.observation_space, self.action_space = spaces(self.copies)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.copies.reset(0, self.np_random)
        return self.copies.obs[0].copy(), self.copies.info(0, "flying", "", "")

    def step(self, action):
        c = self.copies
        reward, terminated, truncated, status, message, collided = c.step(checked_actions(action, (ACTION_SIZE,))[None],
                                                                          [0])
        return (c.obs[0].copy(), float(reward[0]), bool(terminated[0]), bool(truncated[0]),
                c.info(0, status[0], message[0], collided[0]))
