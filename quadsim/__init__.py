"""quadsim: a MuJoCo testbed for quadrotor planning and control."""

__version__ = "0.1.0"

from quadsim.sim.batch import fly_batch  # noqa: E402
from quadsim.control.se3 import Gains  # noqa: E402
from quadsim.errors import MapError, PlanningError, QuadsimError  # noqa: E402
from quadsim.flightlog import Flight, FlightLog, Status  # noqa: E402
from quadsim.mission import FlightResult, fly  # noqa: E402
from quadsim.planning.pipeline import PLANNERS, Plan, plan  # noqa: E402
from quadsim.recording import record_flight  # noqa: E402
from quadsim.scene import compile_scene, scene_xml  # noqa: E402
from quadsim.sim import SimConfig, Simulator  # noqa: E402
from quadsim import sweep  # noqa: E402
from quadsim.world import World, load_world, world_from_dict  # noqa: E402

__all__ = ["World", "load_world", "world_from_dict", "compile_scene", "scene_xml",
           "plan", "Plan", "PLANNERS", "fly", "FlightResult", "Flight", "FlightLog", "Status",
           "Simulator", "SimConfig", "Gains", "fly_batch", "record_flight", "sweep",
           "MapError", "PlanningError", "QuadsimError"]
