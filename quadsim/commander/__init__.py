"""Lab scripts against the simulator: a Crazyflie with cflib's high-level commander, parameters,
log blocks and trajectory memory (quadsim.commander.crazyflie, telemetry, memory), the
firmware's planner (planner), cflib's modules on it (quadsim.commander.cflib), and running a
script in simulated time (script).
It imports the layers up to quadsim.sim."""

from quadsim.commander.crazyflie import HighLevelCommander, SimCrazyflie
from quadsim.commander.script import run_script

__all__ = ["HighLevelCommander", "SimCrazyflie", "run_script"]
