"""Lab scripts against the simulator: a Crazyflie with cflib's high-level commander
(quadsim.commander.crazyflie), the firmware's planner (planner), and running a script's
main(cf) in simulated time (script).
It imports the layers up to quadsim.sim."""

from quadsim.commander.crazyflie import HighLevelCommander, SimCrazyflie
from quadsim.commander.script import run_script

__all__ = ["HighLevelCommander", "SimCrazyflie", "run_script"]
