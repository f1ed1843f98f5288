"""MuJoCo's stage timers switched off while quadsim steps.

MuJoCo times each stage of a step through the C global `mjcb_time` when it is set, and the
mujoco package sets it to a clock of its own (`set_mjcb_time(None)` puts that clock back,
`get_mjcb_time()` then says None). Nothing in quadsim reads `mjData.timer`, yet the clock is
read twice a stage, some twenty times a step: a third of a Crazyflie step's cost on our VM
(benchmarks/README.md, bench_physics.py). `off()` sets the global to NULL, which MuJoCo's
timer macros test before every call, and puts the clock back when the last flight that turned
it off ends: the physics is bit for bit the same, and code outside quadsim's flights (a
viewer, a profiler) keeps its timers. A timer callback the user installed is left alone.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import threading

import mujoco

from quadsim.sim import native

_lock = threading.Lock()
_depth = 0  # flights (on any thread) inside off(); the clock is restored when it drops to 0
_saved: int | None = None


@functools.cache
def _slot() -> ctypes.c_void_p | None:
    """libmujoco's mjcb_time, or None where the library cannot be opened."""
    library = native._library()
    return None if library is None else ctypes.c_void_p.in_dll(library, "mjcb_time")


@contextlib.contextmanager
def off():
    """MuJoCo's stage timers off for the block (re-entrant, and shared by threads: the clock
    comes back when every block that turned it off has ended)."""
    global _depth, _saved
    slot = _slot()
    if slot is None:
        yield
        return
    with _lock:
        if _depth == 0:
            # Only the package's own clock goes: a callback the user set is theirs.
            _saved = slot.value if mujoco.get_mjcb_time() is None else None
            if _saved is not None:
                slot.value = None
        _depth += 1
    try:
        yield
    finally:
        with _lock:
            _depth -= 1
            if _depth == 0 and _saved is not None:
                if slot.value is None:  # not set by anyone else meanwhile
                    slot.value = _saved
                _saved = None
