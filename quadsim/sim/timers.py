"""MuJoCo's stage timers switched off while quadsim steps.

MuJoCo times each stage of a step through the C global `mjcb_time` when it is set, and the
mujoco package sets it to a clock of its own (`set_mjcb_time(None)` puts that clock back,
`get_mjcb_time()` then says None). Nothing in quadsim reads `mjData.timer`, yet the clock is
read twice a stage, some twenty times a step: a large share of a Crazyflie step's cost
(benchmarks/bench_physics.py measures it). `with off():` sets the global to NULL, which
MuJoCo's timer macros test before every call, and puts the package's clock back when the last
block that turned it off (on any thread) ends. The physics is bit for bit the same. The global
is the process's: while any flight runs, every `mj_step` in the process (another thread's, a
plug-in controller's own) is untimed too. A timer callback the user installed is left alone,
unless another thread installs it between a flight's check and its switch.
"""

from __future__ import annotations

import ctypes
import functools
import threading

import mujoco

from quadsim.sim import native

_lock = threading.Lock()
_depth = 0  # blocks (on any thread) inside off(); the clock is put back when it drops to 0
_clock: int | None = None  # the package's clock, the slot's value whenever get_mjcb_time() is None


@functools.cache
def _slot() -> ctypes.c_void_p | None:
    """libmujoco's mjcb_time, or None where the library or the symbol cannot be found."""
    library = native._library()
    try:
        return None if library is None else ctypes.c_void_p.in_dll(library, "mjcb_time")
    except ValueError:
        return None


class _Off:
    """The context `off()` returns: re-entrant and shared by threads (a module-level count)."""

    def __enter__(self) -> None:
        global _depth, _clock
        slot = _slot()
        if slot is None:
            return
        with _lock:
            _depth += 1  # first: an interrupt after it leaves the count right, and __exit__ restores
            if _depth == 1 and mujoco.get_mjcb_time() is None and slot.value is not None:
                _clock, slot.value = slot.value, None  # only the package's own clock goes

    def __exit__(self, *exc) -> None:
        global _depth
        slot = _slot()
        if slot is None:
            return
        with _lock:
            _depth -= 1
            # Unless someone set a callback of their own meanwhile (the slot is not NULL then).
            if _depth == 0 and slot.value is None and _clock is not None and mujoco.get_mjcb_time() is None:
                slot.value = _clock


_OFF = _Off()


def off() -> _Off:
    """MuJoCo's stage timers off for a `with` block."""
    return _OFF
