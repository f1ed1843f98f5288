"""Typed exceptions for misuse; `cli.py` alone turns them into exit codes. Also how an exception
out of user code is told (`user_exit`, `describe`) from a real Ctrl-C (`on_interrupt`)."""

import signal
import sysconfig
import traceback
from pathlib import Path

_STDLIB = sysconfig.get_paths()["stdlib"]


class QuadsimError(Exception):
    """Base of every error quadsim raises on purpose."""


class MapError(QuadsimError, ValueError):
    """A map file or map override is invalid; the message names the file, field and fix (exit 2)."""


class PlanningError(QuadsimError):
    """No collision-free path or trajectory exists between start and goal (exit 3)."""


class RecordingError(QuadsimError, ValueError):
    """A recording file is missing or is not a rerun .rrd file (exit 2)."""


class SweepError(QuadsimError, ValueError):
    """A sweep's settings or its results file are unusable; the message says which and the fix."""


class SimConfigError(QuadsimError, ValueError):
    """A SimConfig field is unusable (zero or non-finite rate, a flight too long to allocate...);
    the message names the field and what to pass (exit 2)."""


class ControllerError(QuadsimError, ValueError):
    """A controller plug-in cannot be loaded or built, or its first command is unusable; the
    message names the plug-in and the fix (exit 2)."""


class WriteError(QuadsimError):
    """A file could not be written in full (a full disk, a file-size limit, an I/O error);
    nothing was left under its final name (exit 4)."""


class LimitError(QuadsimError, ValueError):
    """A number is outside what one flight may cost (quadsim.limits); the message names the
    input and the limit (exit 2)."""


class ProfileError(QuadsimError, ValueError):
    """A profile file or override is invalid; the message names the file, the key and the fix (exit 2)."""


class EnvError(QuadsimError, ValueError):
    """A Gymnasium environment's constructor argument or action is unusable: a ValueError, as
    gymnasium's own checks raise; the message names the argument and what to pass."""


class UserCodeError(QuadsimError):
    """User code (a controller plug-in, a planner, a lab script) raised or tried to end the
    program; the message names the code, the exception and its line (exit 2 before anything
    flew; a flight it ends is a failed flight, status error)."""


class Interrupted(KeyboardInterrupt):
    """A real interruption: Ctrl-C or SIGTERM, raised by `on_interrupt`, never by user code."""


def on_interrupt(signum, frame):
    """The handler of SIGINT and SIGTERM that the CLI installs: it raises Interrupted, so that a
    KeyboardInterrupt user code raises itself (or a sys.exit it calls) is told from the user's
    Ctrl-C (`user_exit`); Ctrl-C and SIGTERM then stop a command alike, keeping what is done."""
    raise Interrupted


def user_exit(e: BaseException) -> bool:
    """Whether `e`, out of user code, is that code ending the program (sys.exit(), exit(),
    raise SystemExit or KeyboardInterrupt) rather than a real interruption. Not when a real
    interruption led to it (a script that catches Ctrl-C and calls sys.exit was interrupted).
    A KeyboardInterrupt is the code's own only under on_interrupt (the CLI's handler): under
    Python's default one it cannot be told from Ctrl-C, and stays an interruption.
    os._exit() cannot be caught: it ends the process at once, as SIGKILL does."""
    if not isinstance(e, (SystemExit, KeyboardInterrupt)):
        return False
    told = signal.getsignal(signal.SIGINT) is on_interrupt
    seen: BaseException | None = e
    while seen is not None:
        if isinstance(seen, Interrupted) or (isinstance(seen, KeyboardInterrupt) and not told):
            return False
        seen = seen.__context__
    return True


def describe(e: BaseException, skip: int = 0, path=None) -> str:
    """'ValueError: boom (at my_controller.py:12)': the exception and the line that raised it,
    the innermost outside Python's standard library (for exit(), argparse's error(), ...) or,
    given `path`, the innermost in that file (a script's line that led to it), leaving out the
    first `skip` frames (the caller's own: none left, no line is named); sys.exit(code) as
    'SystemExit: sys.exit(code)'."""
    frames = traceback.extract_tb(e.__traceback__)[skip:]
    if path is not None:
        mine = [f for f in frames if Path(f.filename).resolve() == Path(path).resolve()]
    else:
        mine = [f for f in frames if not _in_stdlib(f.filename)] or frames
    where = f" (at {Path(mine[-1].filename).name}:{mine[-1].lineno})" if mine else ""
    text = f"sys.exit({e.code!r})" if isinstance(e, SystemExit) else str(e)
    return f"{type(e).__name__}: {text}{where}" if text else f"{type(e).__name__}{where}"


def _in_stdlib(filename: str) -> bool:
    return filename.startswith("<frozen ") or (filename.startswith(_STDLIB) and "site-packages" not in filename)


def user_failure(e: BaseException) -> bool:
    """Whether `e`, out of user code, is that code's failure: any Exception, or its own exit
    (user_exit). False for a real interruption, which must pass on."""
    return isinstance(e, Exception) or user_exit(e)


def interruption(e: BaseException) -> BaseException:
    """What to raise for `e`, out of user code, when it is no user_failure: the real
    interruption it stems from (a script that answers Ctrl-C with sys.exit was interrupted),
    else `e` itself."""
    seen: BaseException | None = e
    while seen is not None:
        if isinstance(seen, KeyboardInterrupt):
            return seen
        seen = seen.__context__
    return e


def pass_interruption(e: BaseException) -> None:
    """Raise `e`'s interruption unless `e`, out of user code, is that code's failure (then
    return, for the caller to say so): the first line of `except BaseException as e:` around
    user code."""
    if not user_failure(e):
        raise interruption(e)
