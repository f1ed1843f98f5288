"""The `quadsim` command: a thin shell over the library; the only place errors become exit codes.

Each subcommand lives in its own module with `add_parser(subparsers)` and `run(args) -> int`.
Exit codes: 0 success, 1 the flight failed, 2 bad input or usage, 3 no path.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings

from quadsim import __version__
from quadsim.errors import MapError, PlanningError, QuadsimError

COMMANDS = ["check", "compile", "fly", "plan", "replay", "run", "step", "sweep", "view", "waypoints"]

EXIT_OK, EXIT_FLIGHT_FAILED, EXIT_BAD_INPUT, EXIT_NO_PATH, EXIT_INTERRUPTED = 0, 1, 2, 3, 130


class _Parser(argparse.ArgumentParser):
    """argparse, with a usage mistake reported on one line (plus where to read more)."""

    def error(self, message: str):
        self.exit(EXIT_BAD_INPUT, f"error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="quadsim",
        description="MuJoCo testbed for quadrotor planning and control: load a maze map, plan "
                    "(A* + minimum snap), fly a Crazyflie 2.0 with a geometric SE(3) controller, "
                    "record to rerun.",
        epilog="Exit codes: 0 success, 1 flight failed, 2 bad input, 3 no path. "
               "Run 'quadsim COMMAND --help' for a command's options.")
    parser.add_argument("--version", action="version", version=f"quadsim {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        importlib.import_module(f"quadsim.cli.{name}").add_parser(sub)
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"warning: {message}", file=sys.stderr)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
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
