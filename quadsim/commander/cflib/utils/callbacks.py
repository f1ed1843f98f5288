"""cflib.utils.callbacks: Caller."""

from quadsim.commander.telemetry import Caller

__all__ = ["Caller"]
