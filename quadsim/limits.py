"""What one flight may cost, checked at the boundary (CLI flags, public API arguments) before
anything is allocated.

A flight's memory and time grow with its simulated duration (a log row and a reference row a
control step, plus the planner's samples), so an absurd number (`--speed 1e-9`, `step
--duration 1e7`) is refused with one line naming the limit instead of allocating tens of GB;
and a speed past MAX_SPEED gives segment times so short that the minimum-snap solve loses
every digit (NaN waypoints) instead of flying.
"""

from __future__ import annotations

import math
import numbers

from quadsim.errors import LimitError

# s of simulated flight: a Crazyflie's battery lasts about 7 minutes. At the default 500 Hz
# that is 300,000 control steps, about 100 MB of log and reference.
MAX_FLIGHT_TIME = 600.0
# s of simulated time a lab script may sleep in all unless its run asks for more, up to
# MAX_FLIGHT_TIME (quadsim run --max-time): the profiled loop the commander flies draws its
# sensors' noise for the whole of it up front (~0.1 s of set-up for 120 s at 500 Hz, 0.6 s for
# 600 s), and lab scripts fly for tens of seconds.
SCRIPT_TIME = 120.0
# m/s requested: three times the speed of sound, far past any quadrotor; beyond ~1e100 the
# report's timing gives segments of 1e-50 s, whose 7th powers underflow.
MAX_SPEED = 1000.0


def check_speed(speed, what: str = "speed") -> float:
    """`speed` (m/s; any real number: int, float, numpy scalar) as a float; TypeError for a
    non-number, LimitError unless it is finite, positive and at most MAX_SPEED."""
    if isinstance(speed, bool) or not isinstance(speed, numbers.Real):
        raise TypeError(f"{what} must be a number of m/s, got {type(speed).__name__} {speed!r}")
    value = float(speed)
    if not (math.isfinite(value) and 0 < value <= MAX_SPEED):
        raise LimitError(f"{what} must be a positive finite number of m/s, at most {MAX_SPEED:g} "
                         f"(quadsim.limits.MAX_SPEED), got {speed!r}")
    return value


def check_flight_time(seconds: float, what: str) -> None:
    """LimitError unless a flight of `seconds` (simulated) is within MAX_FLIGHT_TIME; `what`
    names the input that set it, e.g. "--duration 1e+07"."""
    if not seconds <= MAX_FLIGHT_TIME:
        raise LimitError(f"{what}: the flight would last {seconds:.3g} s, more than the {MAX_FLIGHT_TIME:g} s "
                         "one flight may (quadsim.limits.MAX_FLIGHT_TIME)")
