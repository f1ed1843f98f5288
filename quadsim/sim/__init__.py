"""The simulation layer: SimConfig (config), the closed loop (loop), how flights end
(termination), the compiled flight step (kernels) and many flights at once (batch)."""

from quadsim.sim.config import MAX_STEPS, SimConfig
from quadsim.sim.loop import FlightError, FlightInterrupted, FlightStopped, Simulator, flight_log, open_world

__all__ = ["MAX_STEPS", "SimConfig", "Simulator", "FlightError", "FlightInterrupted", "FlightStopped",
           "flight_log", "open_world"]
