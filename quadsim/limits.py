"""What one flight, one sweep or one generated map may cost, checked at the boundary (CLI flags,
public API arguments, profiles) from an estimate made before anything is allocated.

A flight's memory and time grow with its simulated duration (a log row and a reference row a
control step, plus the planner's samples) and its physics steps, a sweep's with its flights, a
generated map's with its obstacles and voxels. So an absurd number (`--speed 1e-9`, `step
--duration 1e7`, `sweep --repeat 1e9`, `--physics-timestep 1e-9`, a gust rate of 1e9 a second)
is refused with one line naming the input and the limit, instead of allocating tens of GB or
stepping for days; and a speed past MAX_SPEED gives segment times so short that the minimum-snap
solve loses every digit (NaN waypoints) instead of flying.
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
# MuJoCo steps of one flight: the longest flight (MAX_FLIGHT_TIME) at a 10 us timestep, a
# two-hundredth of the vehicle model's 2 ms. A finer step resolves nothing of a Crazyflie (its
# fastest dynamics, the motors, take ~10 ms) and would step for hours.
MAX_PHYSICS_STEPS = 60_000_000
# Control steps one flight may take: its reference table and log are allocated up front, at
# ~0.3 kB a step, so this caps a flight at ~0.6 GB (67 min at 500 Hz). The wind a flight meets is
# drawn up front too, at most this many samples an axis, a turbulence filter's burn-in included.
MAX_STEPS = 2_000_000
# boxes where a profile's wind blows (wind.zones): each control step looks the vehicle up in
# every one, in Python, so a hundred already doubles a step's cost; a few are the use.
MAX_WIND_ZONES = 100
# flights one sweep may hold: its tasks, table keys and rows stay in memory (~3 kB a flight), so
# a sweep stays under ~300 MB; a larger benchmark is several sweeps (or --resume'd ones).
MAX_SWEEP_FLIGHTS = 100_000
# voxels of a planner grid: A* needs about 34 bytes a voxel (occupancy, costs, parents, open
# set), so 1e8 voxels is ~3.4 GB.
MAX_VOXELS = 100_000_000
# s of wall time one flight of a sweep may be given (--flight-timeout): a day; the timer that
# enforces it cannot be set much further (setitimer overflows past ~1e9 s).
MAX_FLIGHT_WALL_TIME = 86_400.0
# local sweep workers a core (--workers): a worker process costs its memory (MuJoCo, numpy,
# the flight) and past the cores adds no speed.
MAX_WORKERS_PER_CORE = 4
# obstacles a map generator may draw: the largest maps quadsim flies in reasonable time.
MAX_GENERATED_OBSTACLES = 100_000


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


def check_count(count: float, limit: int, what: str, unit: str, name: str) -> None:
    """LimitError unless `count` (of `unit`, from the inputs `what` names, e.g. "--repeat 1e+09")
    is at most `limit`, the constant quadsim.limits.`name`."""
    if not count <= limit:
        shown = f"{int(count):,}" if math.isfinite(count) and count == int(count) and count < 1e15 else f"{count:.3g}"
        raise LimitError(f"{what}: {shown} {unit}, more than the {limit:,} allowed (quadsim.limits.{name})")
