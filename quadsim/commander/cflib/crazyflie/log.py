"""cflib.crazyflie.log: LogConfig, a block of the firmware's log variables sent at a period."""

from quadsim.commander.telemetry import LogConfig, LogVariable

__all__ = ["LogConfig", "LogVariable"]
