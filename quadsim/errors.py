"""Typed exceptions for misuse; `cli.py` alone turns them into exit codes."""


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
