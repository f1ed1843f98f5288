"""The `quadsim` command: a thin shell over the library; the only place errors become exit codes.

Each subcommand lives in its own module with `add_parser(subparsers)` and `run(args) -> int`.
Start-up imports only the module of the command on the command line, and that module imports
the heavy libraries its command needs, so `quadsim --help` costs no numpy, scipy or mujoco.
Exit codes: 0 success, 1 the flight failed, 2 bad input or usage, 3 no path, 4 a file (or
stdout) could not be written in full, 130 interrupted (Ctrl-C or SIGTERM).
It may import every other package.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading
import warnings
from collections.abc import Iterable

from quadsim import __version__
from quadsim.errors import MapError, PlanningError, QuadsimError, WriteError

# name -> the line `quadsim --help` lists without importing the command's module, which repeats
# it in its own add_parser (tests/test_cli_startup.py keeps the two equal).
COMMANDS = {
    "check": "validate a map file and print a summary",
    "compile": "write the MJCF scene of a map",
    "fly": "plan a map and fly it in MuJoCo (the main job)",
    "generate": "write a generated map (forest, maze, windows, hoops, city)",
    "plan": "plan a trajectory (A* + pruning + minimum snap) and print it",
    "profiles": "list the shipped profiles (payload, aero, wind, motors, battery, sensors)",
    "replay": "open a flight recording (.rrd) in the rerun viewer",
    "run": "run a Crazyflie lab script (cflib high-level commander) in simulation",
    "schema": "print the JSON Schema of a map or profile file",
    "step": "fly a step response and report rise, overshoot, settling",
    "sweep": "benchmark: fly maps x planners x speeds in parallel, a table row a flight",
    "view": "open MuJoCo's interactive viewer on a map and fly it there",
    "waypoints": "step through a list of setpoints and report each step",
}

EXIT_OK, EXIT_FLIGHT_FAILED, EXIT_BAD_INPUT, EXIT_NO_PATH, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
EXIT_WRITE_FAILED = 4  # a file or stdout could not be written in full; nothing half-written was left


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
        epilog=f"Exit codes: 0 success, 1 flight failed, 2 bad input, 3 no path, {EXIT_WRITE_FAILED} a write "
               f"failed (disk full...), {EXIT_INTERRUPTED} interrupted. "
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
    main_thread = threading.current_thread() is threading.main_thread()  # signals go to it alone
    previous = signal.signal(signal.SIGTERM, _interrupt) if main_thread else None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            warnings.showwarning = _show_warning
            output = sys.stdout = _Output(sys.stdout)
            code = _dispatch(args, output)
            try:
                output.flush()  # here, so a full disk is an exit code, not a message at exit
            except OSError as e:
                return _stdout_failed(e, output)
            return code
    finally:
        if isinstance(sys.stdout, _Output):
            sys.stdout = sys.stdout.stream
        if main_thread:
            signal.signal(signal.SIGTERM, previous)


def _interrupt(signum, frame):
    """SIGTERM (kill, a job scheduler) stops a command as Ctrl-C does: what is done is kept."""
    raise KeyboardInterrupt


def _stdout_failed(e: OSError, output: "_Output") -> int:
    print(f"error: cannot write the output to stdout ({e.strerror or e})", file=sys.stderr)
    try:  # what is still buffered goes nowhere, silently, when Python flushes it at exit
        os.dup2(os.open(os.devnull, os.O_WRONLY), output.stream.fileno())
    except (OSError, ValueError):
        pass  # no file descriptor behind it (captured output)
    return EXIT_WRITE_FAILED


class _Output:
    """sys.stdout, remembering whether a write to it failed: that OSError is the output's
    (`fly --json > /dev/full`), any other is a bug."""

    def __init__(self, stream):
        self.stream, self.failed = stream, False

    def write(self, text: str) -> int:
        try:
            return self.stream.write(text)
        except OSError:
            self.failed = True
            raise

    def flush(self) -> None:
        try:
            self.stream.flush()
        except OSError:
            self.failed = True
            raise

    def __getattr__(self, name):
        return getattr(self.stream, name)


def _dispatch(args, output: _Output) -> int:
    try:
        return args.run(args)
    except MapError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except PlanningError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_NO_PATH
    except WriteError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_WRITE_FAILED
    except QuadsimError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:  # `quadsim ... | head`: the reader left; not an error of ours
        sys.stdout = open(os.devnull, "w")
        return EXIT_OK
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as e:
        if not output.failed:
            raise  # not the output: a bug, the traceback helps
        return _stdout_failed(e, output)
