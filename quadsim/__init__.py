"""quadsim: a MuJoCo testbed for quadrotor planning and control.

The public names below load their module on first use (PEP 562), so `import quadsim` and the
CLI's start-up pay for numpy, scipy and mujoco only when a command or script needs them.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_HOMES = {  # public name -> the module that defines it ("sweep" is the subpackage itself)
    "World": "quadsim.world", "load_world": "quadsim.world", "world_from_dict": "quadsim.world",
    "compile_scene": "quadsim.world.scene", "scene_xml": "quadsim.world.scene",
    "plan": "quadsim.planning.pipeline", "Plan": "quadsim.planning.pipeline",
    "PLANNERS": "quadsim.planning.pipeline",
    "fly": "quadsim.mission", "FlightResult": "quadsim.mission",
    "Flight": "quadsim.sim.flightlog", "FlightLog": "quadsim.sim.flightlog", "Status": "quadsim.sim.flightlog",
    "Simulator": "quadsim.sim", "SimConfig": "quadsim.sim", "Gains": "quadsim.control.se3",
    "fly_batch": "quadsim.sim.batch", "record_flight": "quadsim.record.recording", "sweep": "quadsim.sweep",
    "MapError": "quadsim.errors", "PlanningError": "quadsim.errors", "QuadsimError": "quadsim.errors",
}

__all__ = list(_HOMES)


def __getattr__(name: str):
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'quadsim' has no attribute {name!r}")
    module = importlib.import_module(home)
    value = module if home == f"quadsim.{name}" else getattr(module, name)
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
