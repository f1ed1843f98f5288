"""The `quadsim` command: a thin shell over the library; the only place errors become exit codes.

Each subcommand lives in its own module with `add_parser(subparsers)` and `run(args) -> int`.
Start-up imports only the module of the command on the command line, and that module imports
the heavy libraries its command needs, so `quadsim --help` costs no numpy, scipy or mujoco.
Exit codes: 0 success, 1 the flight failed, 2 bad input or usage, 3 no path.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings
from collections.abc import Iterable

from quadsim import __version__
from quadsim.errors import MapError, PlanningError, QuadsimError

# name -> the line `quadsim --help` lists without importing the command's module, which repeats
# it in its own add_parser (tests/test_cli_startup.py keeps the two equal).
COMMANDS = {
    "check": "validate a map file and print a summary",
    "compile": "write the MJCF scene of a map",
    "fly": "plan a map and fly it in MuJoCo (the main job)",
    "plan": "plan a trajectory (A* + pruning + minimum snap) and print it",
    "replay": "open a flight recording (.rrd) in the rerun viewer",
    "step": "fly a step response and report rise, overshoot, settling",
    "sweep": "benchmark: fly maps x planners x speeds in parallel, a table row a flight",
    "waypoints": "step through a list of setpoints and report each step",
}

EXIT_OK, EXIT_FLIGHT_FAILED, EXIT_BAD_INPUT, EXIT_NO_PATH, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


class _Parser(argparse.ArgumentParser):
    """argparse, with a usage mistake reported on one line (plus where to read more)."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"error: {message} (see '{self.prog} --help')\n")


def build_parser(commands: Iterable[str] = COMMANDS) -> argparse.ArgumentParser:
    """The parser, with every option of `commands` (their modules imported) and only the name
    and summary line of the others."""
    parser = _Parser(
        prog="quadsim",
        description="MuJoCo testbed for quadrotor planning and control: load a maze map, plan "
                    "(A* + minimum snap), fly a Crazyflie 2.0 with a geometric SE(3) controller, "
                    "record to rerun.",
        epilog="Exit codes: 0 success, 1 flight failed, 2 bad input, 3 no path. "
               "Run 'quadsim COMMAND --help' for a command's options.")
    parser.add_argument("--version", action="version", version=f"quadsim {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    full = set(commands)
    for name, summary in COMMANDS.items():
        if name in full:
            importlib.import_module(f"quadsim.cli.{name}").add_parser(sub)
        else:
            sub.add_parser(name, help=summary)
    return parser


def command_of(argv: list[str]) -> str | None:
    """The subcommand named on a command line: the first word that is not an option (the
    top-level options, --help and --version, take no value)."""
    return next((a for a in argv if not a.startswith("-")), None)


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"warning: {message}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    if argv is None:  # run as the program, not called from Python
        argv = sys.argv[1:]
        # Start-up costs a command pays for nothing (a user's own settings stand): no command
        # draws through MuJoCo's OpenGL (replay renders in rerun's viewer), and without a GL
        # back end `import mujoco` skips loading GLFW, ~50 ms; the arrays are far too small for
        # BLAS threads, which numpy's and scipy's OpenBLAS each start at import, ~50 ms more.
        os.environ.setdefault("MUJOCO_GL", "disable")
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    args = build_parser([command_of(argv)]).parse_args(argv)
    with warnings.catch_warnings():
        warnings.simplefilter("default")
        warnings.showwarning = _show_warning
        return _dispatch(args)


def _dispatch(args) -> int:
    try:
        return args.run(args)
    except MapError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except PlanningError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_NO_PATH
    except QuadsimError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # `quadsim ... | head`: the reader left; not an error of ours
        sys.stdout = open(os.devnull, "w")
        return EXIT_OK
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
