"""The native vector environment: every copy stepped in one call an agent step (quadsim.envs.core).

Built by `gymnasium.make_vec("quadsim/Hover-v0", num_envs=n, vectorization_mode="vector_entry_point")`.
Copy i seeded with seed + i (as SyncVectorEnv seeds), so copy i's transitions are those of
the single environment reset with seed + i. Auto-reset is Gymnasium's default NEXT_STEP: the
step after a copy ends resets it (its action ignored, reward 0) and returns its first
observation.

infos: "status" (n,) str (quadsim.envs.core: "flying" or how the episode ended), "message",
"collided_with" (the geom hit, "" if none), "goal_index" (n,) int, each with its "_" mask.
"""

from __future__ import annotations

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from quadsim.envs.core import ACTION_SIZE, checked_actions
from quadsim.envs.env import make_copies, spaces


class QuadVectorEnv(VectorEnv):
    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, task: str = "hover", **kwargs):
        self.copies = make_copies(task, num_envs, **kwargs)  # num_envs checked there
        self.num_envs = self.copies.n
        self.single_observation_space, self.single_action_space = spaces(self.copies)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.rngs = [seeding.np_random()[0] for _ in range(self.num_envs)]
        self._ended = np.zeros(self.num_envs, dtype=bool)
        self._every = np.arange(self.num_envs)
        self._all = np.ones(self.num_envs, dtype=bool)  # the infos' masks: every key is set for every copy

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        n = self.num_envs
        seeds = [None] * n if seed is None else [seed + i for i in range(n)] if isinstance(seed, int) else list(seed)
        if len(seeds) != n:
            raise ValueError(f"reset(seed=...): expected one int or {n} seeds, got {len(seeds)}")
        self.rngs = [seeding.np_random(s)[0] for s in seeds]
        for i in range(n):
            self.copies.reset(i, self.rngs[i])
        self._ended[:] = False
        c = self.copies
        return c.observe(), self._infos(c._flying.copy(), c._blank.copy(), c._blank.copy())

    def step(self, actions):
        c = self.copies
        actions = checked_actions(actions, (self.num_envs, ACTION_SIZE))
        if self._ended.any():
            for i in np.flatnonzero(self._ended).tolist():
                c.reset(i, self.rngs[i])
            cols = np.flatnonzero(~self._ended)
        else:
            cols = self._every
        reward, terminated, truncated, status, message, collided = c.step(actions, cols)
        self._ended = terminated | truncated
        return c.observe(), reward, terminated, truncated, self._infos(status, message, collided)

    def _infos(self, status, message, collided) -> dict:
        every = self._all
        return {"status": status, "_status": every, "message": message, "_message": every,
                "collided_with": collided, "_collided_with": collided != "",
                "goal_index": self.copies.goal_index.copy(), "_goal_index": every}
