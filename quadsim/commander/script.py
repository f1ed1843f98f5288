"""Run a lab script against a SimCrazyflie, in simulated time.

The script runs as `__main__` (its `if __name__ == "__main__":` block too), with `import cflib...`
resolving to quadsim.commander.cflib (cflib's modules on the simulated vehicle: its
SyncCrazyflie connects to it) and `time.sleep` advancing simulated time (the script's own calls
and those of anything it calls); both are restored afterwards. A script that opens no link and
defines main(cf) gets main(cf) called with the vehicle (quadsim's own form); main() with no
parameter is called as it is.

What the script raises, or a sys.exit in it, ends the flight with status error (the message
names the exception and the script's line); before anything flew it is one error line
(QuadsimError). A sleep past the run's time limit is refused in one line; Ctrl-C propagates.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import runpy
import sys
import time
import traceback
from pathlib import Path
from unittest import mock

from quadsim.atomic import check_input
from quadsim.commander import cflib as cflib_shim
from quadsim.commander.cflib import crtp
from quadsim.commander.crazyflie import SimCrazyflie
from quadsim.errors import LimitError, QuadsimError, UserCodeError, describe, pass_interruption
from quadsim.limits import SCRIPT_TIME
from quadsim.sim import SimConfig
from quadsim.sim.flightlog import Flight, Status
from quadsim.world import World


def check_script(path: str | Path) -> Path:
    """`path` as a Path, if it names a Python file; QuadsimError naming what is wrong (a FIFO or
    a device is refused without being opened)."""
    path = check_input(path, lambda message: QuadsimError(f"{message}; pass the lab script SCRIPT.py"))
    if path.suffix != ".py":
        raise QuadsimError(f"{path}: not a Python file; pass the lab script SCRIPT.py")
    return path


def cflib_modules() -> dict:
    """{'cflib...': module} of every module of quadsim.commander.cflib, under cflib's names."""
    found = {"cflib": cflib_shim}
    for info in pkgutil.walk_packages(cflib_shim.__path__, prefix=cflib_shim.__name__ + "."):
        found["cflib" + info.name.removeprefix(cflib_shim.__name__)] = importlib.import_module(info.name)
    return found


def run_script(path: str | Path, world: World, config: SimConfig = SimConfig(), realtime: bool = False,
               controller=None, profile=None, max_time: float = SCRIPT_TIME,
               ) -> tuple[SimCrazyflie, Flight, float]:
    """(the Crazyflie, its Flight, wall seconds) once the script at `path` has run in `world`
    (controller, profile, max_time: as SimCrazyflie takes them)."""
    path = check_script(path)
    cf = SimCrazyflie(world, config, realtime=realtime, controller=controller, profile=profile, max_time=max_time)
    aliases = cflib_modules()
    saved = {name: sys.modules.get(name) for name in aliases}
    wall = time.perf_counter()
    try:
        sys.modules.update(aliases)
        with mock.patch("time.sleep", cf.sleep), crtp.air(cf):
            error = _run(path, cf)
    finally:
        for name, module in saved.items():
            if module is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = module
    wall = time.perf_counter() - wall
    flight = cf.flight()
    if error is not None:
        flight = Flight(Status.ERROR, f"the script raised {describe(error, path=path)} at t={cf.time:.3f} s",
                        flight.end_time, flight.end_position, flight.collided_with, flight.log, flight.sensed)
    return cf, flight, wall


def _run(path: Path, cf: SimCrazyflie) -> BaseException | None:
    """Run the script as __main__, then main(cf) (or main()) unless it connected by itself;
    return what the script raised once it flew (its bug, or exit, is the flight's result).
    Before that (no link opened, main not called) it is a UserCodeError; a sleep past the
    time limit a LimitError naming the script's line; a real interruption passes on."""
    try:
        try:
            namespace = runpy.run_path(str(path), run_name="__main__")
        except BaseException as e:
            pass_interruption(e)
            if cf.links_opened or isinstance(e, LimitError):
                raise
            raise UserCodeError(f"{path}: running it raised {_said(e, path)}") from None
        if cf.links_opened:
            return None
        main = namespace.get("main")
        if not callable(main):
            raise UserCodeError(f"{path}: defines no main(cf) and opens no SyncCrazyflie link; the simulator calls "
                                "main(cf) with the Crazyflie")
        takes = [p for p in inspect.signature(main).parameters.values()
                 if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) and p.default is p.empty]
        main(cf) if takes else main()
    except LimitError as e:  # a cost refused before it was spent: the script's input, one line
        raise LimitError(f"{path}:{_line(e, path)}: {e}") from None
    except UserCodeError:
        raise
    except BaseException as e:
        pass_interruption(e)
        return e
    return None


def _said(e: BaseException, path: Path) -> str:
    """The exception and the script's line; a cflib module quadsim does not simulate, by name."""
    if isinstance(e, ModuleNotFoundError) and (e.name or "").split(".")[0] == "cflib":
        return f"{describe(e, path=path)}: quadsim.commander.cflib simulates {', '.join(sorted(cflib_modules()))}"
    return describe(e, path=path)


def _line(e: BaseException, path: Path) -> str:
    """The script's line that led to `e` ('?' if none)."""
    frames = [f for f in traceback.extract_tb(e.__traceback__) if Path(f.filename).resolve() == path.resolve()]
    return str(frames[-1].lineno) if frames else "?"
