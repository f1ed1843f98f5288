"""Run a lab script: load SCRIPT.py, call its main(cf) with a SimCrazyflie, with `time.sleep`
advancing simulated time while it runs (the script's own `time.sleep` calls, and those of
anything it calls; restored afterwards)."""

from __future__ import annotations

import importlib.util
import sys
import time
import traceback
from pathlib import Path
from unittest import mock

from quadsim.atomic import check_input
from quadsim.commander.crazyflie import SimCrazyflie
from quadsim.errors import QuadsimError
from quadsim.sim import SimConfig
from quadsim.sim.flightlog import Flight, Status
from quadsim.sim.plugins import describe
from quadsim.world import World


def load_script(path: str | Path):
    """The module of SCRIPT.py, checked to have a main(cf); QuadsimError naming what is wrong."""
    path = check_input(path)
    if path.suffix != ".py":
        raise QuadsimError(f"{path}: not a Python file; pass the lab script SCRIPT.py that defines main(cf)")
    spec = importlib.util.spec_from_file_location(f"quadsim_script_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except Exception as e:
        raise QuadsimError(f"{path}: importing it raised {describe(e, '')}") from None
    if not callable(getattr(module, "main", None)):
        raise QuadsimError(f"{path}: defines no main(cf); the simulator calls main(cf) with the Crazyflie")
    return module


def _in_script(e: BaseException, path) -> str:
    """'QuadsimError: ... (at lab.py:12)': the exception and the script's line that led to it."""
    frames = [f for f in traceback.extract_tb(e.__traceback__) if Path(f.filename) == Path(path)]
    where = f" (at {Path(path).name}:{frames[-1].lineno})" if frames else ""
    return f"{type(e).__name__}: {e}{where}"


def run_script(path: str | Path, world: World, config: SimConfig = SimConfig(), realtime: bool = False,
               ) -> tuple[SimCrazyflie, Flight, float]:
    """(the Crazyflie, its Flight, wall seconds) after main(cf) of the script at `path` returns
    in `world`. An exception in the script ends the flight with status ERROR (the message
    names it and the line); Ctrl-C propagates."""
    module = load_script(path)
    cf = SimCrazyflie(world, config, realtime=realtime)
    wall = time.perf_counter()
    error = None
    with mock.patch("time.sleep", cf.sleep):
        try:
            module.main(cf)
        except Exception as e:  # the script's bug is the flight's result
            error = e
    wall = time.perf_counter() - wall
    flight = cf.flight()
    if error is not None:
        flight = Flight(Status.ERROR, f"the script raised {_in_script(error, path)} at t={cf.time:.3f} s",
                        flight.end_time, flight.end_position, flight.collided_with, flight.log)
    sys.modules.pop(module.__name__, None)
    return cf, flight, wall
