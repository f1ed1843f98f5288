"""cflib.crazyflie.high_level_commander: the firmware's planner's commands."""

from quadsim.commander.crazyflie import HighLevelCommander

__all__ = ["HighLevelCommander"]
