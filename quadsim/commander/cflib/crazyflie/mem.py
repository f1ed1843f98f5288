"""cflib.crazyflie.mem: the trajectory memory's types."""

from quadsim.commander.memory import MemoryElement, Poly4D, TrajectoryMemory

__all__ = ["MemoryElement", "Poly4D", "TrajectoryMemory"]
