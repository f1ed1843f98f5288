"""Gymnasium environments on quadsim's loop, registered on import:

    quadsim/Hover-v0, quadsim/Waypoints-v0, quadsim/Maze-v0

`gymnasium.make(ID, action_level=..., attitude=...)` builds one (quadsim.envs.env.QuadEnv);
`gymnasium.make_vec(ID, num_envs=n, vectorization_mode="vector_entry_point")` builds the
native vector environment (quadsim.envs.vector.QuadVectorEnv). Needs the `gym` extra.
It imports the layers up to quadsim.sim (its own loop reuses the simulator's pieces).
"""

from __future__ import annotations

try:
    import gymnasium
except ImportError as e:  # said here, at the point of use
    raise ImportError("quadsim.envs needs gymnasium: pip install 'quadsim[gym]'") from e

from quadsim.envs.actions import ACTION_LEVELS
from quadsim.envs.core import Reward
from quadsim.envs.env import QuadEnv
from quadsim.envs.vector import QuadVectorEnv

ENV_IDS = {"quadsim/Hover-v0": "hover", "quadsim/Waypoints-v0": "waypoints", "quadsim/Maze-v0": "maze"}

for _id, _task in ENV_IDS.items():
    if _id not in gymnasium.registry:
        gymnasium.register(id=_id, entry_point="quadsim.envs.env:QuadEnv",
                           vector_entry_point="quadsim.envs.vector:QuadVectorEnv", kwargs={"task": _task})

__all__ = ["ACTION_LEVELS", "ENV_IDS", "QuadEnv", "QuadVectorEnv", "Reward"]
