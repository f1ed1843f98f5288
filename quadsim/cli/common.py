"""Options and parsing that several commands share, checked once at the boundary.

Imports of the simulator stay inside the functions that need them: `compile` and `plan` use
this module too, and neither needs mujoco's simulator or the controller.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import TYPE_CHECKING

from quadsim.errors import QuadsimError
from quadsim.jit import ENGINES, resolve_engine

if TYPE_CHECKING:
    from quadsim.sim import SimConfig


def finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got '{text}'") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got '{text}'")
    return value


def positive_float(text: str) -> float:
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a positive number, got '{text}'")
    return value


def point(text: str) -> tuple[float, float, float]:
    """'X,Y,Z' in metres."""
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected X,Y,Z (three comma-separated metres), got '{text}'")
    return tuple(finite_float(p) for p in parts)


def add_plan_args(p: argparse.ArgumentParser) -> None:
    """MAP, --speed, --planner, --start and --goal: what `plan` and `fly` both take."""
    from quadsim.planning.pipeline import PLANNERS

    p.add_argument("map", metavar="MAP", help="map file, or the name of a shipped map (e.g. map1)")
    p.add_argument("--speed", type=positive_float, default=1.5, metavar="V",
                   help="v_avg in m/s: a segment's naive time is its length / V, before the planner's "
                        "Eqn. 7 scaling (default 1.5)")
    p.add_argument("--planner", choices=sorted(PLANNERS), default="default",
                   help="planner configuration (default: default; 'report' is the report's method)")
    p.add_argument("--start", type=finite_float, nargs=3, metavar=("X", "Y", "Z"),
                   help="start point in m, overriding the map's (needed for RotorPy worlds)")
    p.add_argument("--goal", type=finite_float, nargs=3, metavar=("X", "Y", "Z"),
                   help="goal point in m, overriding the map's")


def add_controller_args(p: argparse.ArgumentParser) -> None:
    from quadsim.sim import SimConfig

    g = p.add_argument_group("controller and simulation")
    g.add_argument("--gain-scale", type=positive_float, default=1.0, metavar="K",
                   help="multiply every controller gain by K (the report flew its first lab at 0.7); default 1")
    g.add_argument("--integral", type=finite_float, default=0.0, metavar="KI",
                   help="integral gain on position error, 1/s^3, every axis (default 0: off, as in the report)")
    g.add_argument("--control-rate", type=positive_float, default=SimConfig.control_rate, metavar="HZ",
                   help=f"controller rate in Hz (default {SimConfig.control_rate:g})")
    g.add_argument("--engine", choices=ENGINES, default=SimConfig.engine,
                   help="run the control step in CPython ('python', the default), compiled with numba "
                        "('numba', needs pip install 'quadsim[fast]'; ~1 s to compile the first time, then cached and faster), or "
                        "whichever finishes sooner ('auto': numba once a flight is long enough to pay for loading it, "
                        "minutes of flight)")
    g.add_argument("--physics-timestep", type=positive_float, default=None, metavar="S",
                   help="MuJoCo timestep in seconds; must divide the control period (default: the model's, 0.002)")


def add_record_rate_arg(p: argparse.ArgumentParser, needs: str) -> None:
    p.add_argument("--record-rate", type=positive_float, metavar="HZ",
                   help=f"rows a second in the recording (with {needs}; default: every control step). It must "
                        "divide the control rate; at 100 of 500 Hz a 30 s flight records in half the time "
                        "into a file a quarter the size")


def record_every_from_args(args, recording: bool, needs: str) -> int:
    """Control steps a recording row stands for, from --record-rate (1: every step)."""
    from quadsim.recording import steps_between_rows

    if args.record_rate is not None and not recording:
        raise QuadsimError(f"--record-rate {args.record_rate:g}: there is nothing to record; add {needs}")
    try:
        return steps_between_rows(args.record_rate, args.control_rate)
    except QuadsimError as e:
        raise QuadsimError(f"--record-rate {args.record_rate:g}: {e}") from None


def sim_config_from_args(args) -> SimConfig:
    from quadsim.control.se3 import Gains
    from quadsim.scene import vehicle_timestep
    from quadsim.sim import SimConfig

    gains = Gains(ki=(args.integral,) * 3).scaled(args.gain_scale)
    try:
        resolve_engine(args.engine)
    except ImportError as e:
        raise QuadsimError(f"--engine {args.engine}: {e}") from None
    physics = args.physics_timestep or vehicle_timestep()
    ratio = (1.0 / args.control_rate) / physics
    if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-6:
        raise QuadsimError(f"--control-rate {args.control_rate:g} Hz: its period {1 / args.control_rate:g} s must "
                           f"be a whole number of physics steps of {physics:g} s (--physics-timestep)")
    return SimConfig(control_rate=args.control_rate, physics_timestep=args.physics_timestep, gains=gains,
                     engine=args.engine)


def add_plot_arg(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--plot", metavar="FILE.png", help=f"draw {what} to a PNG (needs pip install 'quadsim[plot]')")


def check_plot_arg(path: str | None) -> None:
    """--plot, checked before anything flies: a .png in a directory that exists, and matplotlib."""
    if path is None:
        return
    if not path.lower().endswith(".png"):
        raise QuadsimError(f"--plot {path}: the plot is a PNG; give a file ending in .png")
    if not Path(path).parent.is_dir():
        raise QuadsimError(f"--plot {path}: directory {Path(path).parent} does not exist")
    from quadsim.plots import require_matplotlib

    require_matplotlib("--plot")


def _json_safe(obj):
    """NaN and infinities become null: JSON has no spelling for them."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    return obj


def print_json(obj) -> None:
    print(json.dumps(_json_safe(obj), indent=2, allow_nan=False))
