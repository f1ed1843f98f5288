"""The simulation layer: a controller flown against MuJoCo physics, and the log it leaves.

It owns the settings of a flight (config), the closed loop (loop), the loop with a profile's
effects on (profiled), sensors and estimators between physics and controller (sensors), a
plug-in controller's views and failures (plugins), how flights end (termination), the log
(flightlog), the compiled flight step and loop (kernels, native, native_jit), engines and
numba compilation (jit), MuJoCo's stage timers switched off while flying (timers), many flights
at once (batch) and the report's step and waypoint experiments (experiments). It imports the
layers before it: world, planning, control, profiles and physics.
"""

from quadsim.sim.config import SimConfig
from quadsim.sim.loop import FlightError, FlightInterrupted, FlightStopped, Simulator, flight_log, open_world

__all__ = ["SimConfig", "Simulator", "FlightError", "FlightInterrupted", "FlightStopped",
           "flight_log", "open_world"]
