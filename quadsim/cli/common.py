"""Options and parsing that several commands share, checked once at the boundary.

Imports of the simulator stay inside the functions that need them: `compile` and `plan` use
this module too, and neither needs mujoco's simulator or the controller.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import TYPE_CHECKING

from quadsim.atomic import check_writable
from quadsim.cli.mapfile import add_map_args
from quadsim.errors import QuadsimError
from quadsim.sim.jit import ENGINES, resolve_engine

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


def whole_number(text: str, minimum: int = 1) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got '{text}'") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"expected a whole number >= {minimum}, got '{text}'")
    return value


def seed_number(text: str) -> int:
    """A random seed: a whole number >= 0."""
    return whole_number(text, minimum=0)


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


def non_negative_float(text: str) -> float:
    value = finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got '{text}'")
    return value


def planner_from_args(args):
    """--planner, with --tracking-error folded into a built-in planner's configuration."""
    if args.tracking_error is None:
        return args.planner
    from dataclasses import replace

    from quadsim.planning.pipeline import PLANNERS
    from quadsim.planning.robust import tracking_error_only

    if args.planner not in PLANNERS:
        raise QuadsimError(f"--tracking-error: applies to the built-in planners ({', '.join(sorted(PLANNERS))}), "
                           f"not to the user planner {args.planner}")
    return replace(PLANNERS[args.planner], tracking=tracking_error_only(args.tracking_error))


def planner_arg(text: str) -> str:
    """A built-in planner's name, or a user planner's spec whose function loads."""
    from quadsim.planning.pipeline import PLANNERS
    from quadsim.planning.plugin import is_spec, load_planner

    if is_spec(text):
        try:
            load_planner(text)
        except QuadsimError as e:
            raise argparse.ArgumentTypeError(str(e).removeprefix(f"--planner {text}: ")) from None
    elif text not in PLANNERS:
        raise argparse.ArgumentTypeError(f"unknown planner '{text}'; choose one of {', '.join(sorted(PLANNERS))}, "
                                         "or give FILE.py:function or module:function")
    return text


def writable_arg(path, flag: str, inputs=()) -> None:
    """Refuse, before any work, an output `flag` PATH that cannot be written (see
    quadsim.atomic.check_writable): found after a long flight or sweep it would cost the result."""
    try:
        check_writable(path, inputs=inputs)
    except QuadsimError as e:
        raise QuadsimError(f"{flag} {e}") from None


def add_plan_args(p: argparse.ArgumentParser) -> None:
    """MAP (and --allow-outside-files), --speed, --planner, --start and --goal: what `plan` and `fly` both take."""
    from quadsim.planning.pipeline import PLANNERS

    add_map_args(p)
    p.add_argument("--speed", type=positive_float, default=1.5, metavar="V",
                   help="v_avg in m/s: a segment's naive time is its length / V, before the planner's "
                        "Eqn. 7 scaling (default 1.5); for --planner fast, the mean speed. default and fast "
                        "cap it where the vehicle cannot fly it, and warn")
    p.add_argument("--planner", type=planner_arg, default="default", metavar="NAME|FILE.py:FUNC|MODULE:FUNC",
                   help=f"planner configuration, one of {', '.join(sorted(PLANNERS))} (default: default; 'report' "
                        "is the report's method, 'fast' minimum time), or a user planner: a function "
                        "(world, start, goal, speed) -> waypoints or Trajectory")
    p.add_argument("--tracking-error", type=non_negative_float, default=None, metavar="M",
                   help="tracking error measured on earlier flights, m: grows the margin the built-in planners "
                        "keep (A* grid and certified clearance) by M")
    p.add_argument("--start", type=finite_float, nargs=3, metavar=("X", "Y", "Z"),
                   help="start point in m, overriding the map's (needed for RotorPy worlds)")
    p.add_argument("--goal", type=finite_float, nargs=3, metavar=("X", "Y", "Z"),
                   help="goal point in m, overriding the map's")


def add_controller_args(p: argparse.ArgumentParser, several: bool = False) -> None:
    from quadsim.control.plugins import BUILTINS, DEFAULT
    from quadsim.sim import SimConfig

    g = p.add_argument_group("controller and simulation")
    g.add_argument("--controller", default=DEFAULT, metavar="SPEC" + (",SPEC" if several else ""),
                   help=f"the controller: a built-in ({', '.join(BUILTINS)}), FILE.py:Class or module:Class, "
                        "a class built as Class(vehicle) with reset() and update(t, state, reference) (see "
                        f"docs/controllers.md); default {DEFAULT}"
                        + ("; several, comma-separated, fly every setting with each" if several else ""))
    g.add_argument("--gain-scale", type=positive_float, default=1.0, metavar="K",
                   help="multiply the built-in se3's gains by K (the report flew its first lab at 0.7), and those "
                        "of the inner loops that fly a plug-in's CTBR and thrust + attitude commands; a plug-in's "
                        "own gains are its own. Default 1")
    g.add_argument("--integral", type=finite_float, default=0.0, metavar="KI",
                   help="the built-in se3's integral gain on position error, 1/s^3, every axis (default 0: off, as in "
                        "the report); a plug-in's own integral is its own")
    g.add_argument("--control-rate", type=positive_float, default=SimConfig.control_rate, metavar="HZ",
                   help=f"controller rate in Hz (default {SimConfig.control_rate:g})")
    g.add_argument("--engine", choices=ENGINES, default=SimConfig.engine,
                   help="run the built-in controller's step in CPython ('python'), compiled with numba "
                        "('numba', needs pip install 'quadsim[fast]'; ~8 s to compile the first time, then cached and "
                        "faster), or whichever finishes sooner ('auto', the default: numba once a flight is long "
                        "enough to pay for loading it, minutes of flight). A plug-in controller runs in CPython")
    g.add_argument("--physics-timestep", type=positive_float, default=None, metavar="S",
                   help="MuJoCo timestep in seconds; must divide the control period (default: the model's, 0.002)")


def add_profile_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("profile (the world the flight meets; see 'quadsim profiles', 'quadsim schema profile')")
    g.add_argument("--profile", action="append", default=[], metavar="NAME|FILE|JSON",
                   help="shipped profile name, JSON file or inline JSON ('{\"wind\": {\"steady\": [2, 0, 0]}}'); "
                        "repeat to compose (later ones override): --profile lab --profile wind.json (default: ideal)")
    g.add_argument("--wind", type=finite_float, nargs=3, metavar=("VX", "VY", "VZ"),
                   help="steady wind in m/s, world frame, over the profiles: what --profile '{\"wind\": "
                        "{\"steady\": [VX, VY, VZ]}}' sets last (wind brings rotor drag unless a profile sets "
                        "aero.rotor_drag or aero.body_drag)")
    g.add_argument("--seed", type=seed_number, metavar="N",
                   help="seed of the flight's random generator, a whole number >= 0 (default: the profile's)")


def profile_from_args(args):
    """The Profile of --profile (merged in order), --wind and --seed."""
    from dataclasses import replace

    from quadsim.profiles import load_profile

    wind = [json.dumps({"wind": {"steady": args.wind}})] if args.wind else []
    profile = load_profile(*args.profile, *wind)
    if args.seed is not None:
        profile = replace(profile, seed=args.seed)
    return profile


def add_record_rate_arg(p: argparse.ArgumentParser, needs: str) -> None:
    p.add_argument("--record-rate", type=positive_float, metavar="HZ",
                   help=f"rows a second in the recording (with {needs}; default: every control step). It must "
                        "divide the control rate; at 100 of 500 Hz a 30 s flight records in half the time "
                        "into a file a quarter the size")


def record_every_from_args(args, recording: bool, needs: str) -> int:
    """Control steps a recording row stands for, from --record-rate (1: every step)."""
    from quadsim.record.recording import steps_between_rows

    if args.record_rate is not None and not recording:
        raise QuadsimError(f"--record-rate {args.record_rate:g}: there is nothing to record; add {needs}")
    try:
        return steps_between_rows(args.record_rate, args.control_rate)
    except QuadsimError as e:
        raise QuadsimError(f"--record-rate {args.record_rate:g}: {e}") from None


def controllers_from_args(args) -> tuple[str, ...]:
    """The --controller specs (comma-separated), each loaded, built and asked for one command
    on a hover state here, so that a bad plug-in is one error line before anything flies."""
    from quadsim.control.plugins import check_controller, is_builtin_se3
    from quadsim.errors import ControllerError
    from quadsim.sim import open_world
    from quadsim.world.scene import compile_scene
    from quadsim.world.vehicle import vehicle_from_model

    specs = tuple(dict.fromkeys(s.strip() for s in args.controller.split(",")))
    if all(map(is_builtin_se3, specs)):
        return specs
    vehicle = vehicle_from_model(compile_scene(open_world(half_size=2.0)))
    for spec in specs:
        try:
            check_controller(spec, vehicle)
        except ControllerError as e:
            raise QuadsimError(f"--controller: {e}") from None
    return specs


def controller_from_args(args) -> str:
    """The one --controller spec of a command that flies one controller, checked."""
    specs = controllers_from_args(args)
    if len(specs) != 1:
        raise QuadsimError(f"--controller {args.controller}: this command flies one controller; "
                           "give one spec (several are for sweep)")
    return specs[0]


def sim_config_from_args(args) -> SimConfig:
    from quadsim.control.se3 import Gains
    from quadsim.sim import SimConfig
    from quadsim.world.scene import vehicle_timestep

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
    """--plot, checked before anything flies: a .png that may be written, and matplotlib."""
    if path is None:
        return
    if not path.lower().endswith(".png"):
        raise QuadsimError(f"--plot {path}: the plot is a PNG; give a file ending in .png")
    writable_arg(path, "--plot")
    from quadsim.record.plots import require_matplotlib

    require_matplotlib("--plot")


def json_safe(obj):
    """NaN and infinities become null: JSON has no spelling for them."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj


def print_json(obj) -> None:
    print(json.dumps(json_safe(obj), indent=2, allow_nan=False))
