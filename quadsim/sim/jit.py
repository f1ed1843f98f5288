"""Optional compilation of the per-step kernel with numba (the `fast` extra).

The controller and mixer are written once, in plain float arithmetic that both CPython and
numba run; `compile_kernel` compiles a kernel built on them, or says which extra to install.
Engine "auto" weighs what numba costs before its first step (import, then the kernel loaded
from the disk cache or compiled) against what it saves a step, for the flight at hand.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
from pathlib import Path

from quadsim.atomic import cache_folder

ENGINES = ("auto", "python", "numba")

# What the numba engine costs and saves, s (benchmarks/bench_startup.py --part engine writes
# what it measures to benchmarks/results/bench_startup_engine.json): a control step is this much faster compiled; before
# the first one a process pays the import and the kernel, loaded from the cache or compiled.
NUMBA_STEP_SAVING = 3.9e-6
NUMBA_LOAD_CACHED = 0.30
NUMBA_LOAD_COMPILE = 7.7

_kernels = []  # every dispatcher compile_kernel made in this process
_registered = set()  # functions register_inlined has made jitable in this process


def numba_available() -> bool:
    return importlib.util.find_spec("numba") is not None


def resolve_engine(engine: str, steps: int | None = None) -> str:
    """The engine that runs a flight: 'auto' -> 'numba' when it is installed and pays for itself
    over `steps` control steps (None: not known, so only a kernel this process already loaded
    pays), else 'python'. A one-off flight of minutes or less flies sooner in CPython. Single
    flights, batches and environments resolve their engine here; a sweep's chunks fly numba
    whenever it is installed (quadsim.sweep.worker.batch_engine)."""
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    if engine == "auto":
        return "numba" if numba_available() and _numba_pays(steps) else "python"
    if engine == "numba" and not numba_available():
        raise ImportError("engine 'numba' needs numba: pip install 'quadsim[fast]'")
    return engine


def _numba_pays(steps: int | None) -> bool:
    if any(k.signatures for k in _kernels):  # compiled here already: costs nothing more
        return True
    if steps is None:
        return False
    # A kernel cached by an older source counts too: then one flight compiles afresh.
    cached = any(_cache_base().glob("*/*/*.nbi"))
    return steps * NUMBA_STEP_SAVING > (NUMBA_LOAD_CACHED if cached else NUMBA_LOAD_COMPILE)


def _cache_base() -> Path:
    return cache_folder("numba")


def cache_dir(functions) -> Path:
    """Where compiled kernels of `functions` are cached: a folder named by a digest of their
    source. numba's own cache notices edits to the kernel's file only, not to the functions it
    inlines from other files; with the digest in the path, any edit compiles afresh."""
    source = "".join(inspect.getsource(f) for f in functions)
    return _cache_base() / hashlib.sha256(source.encode()).hexdigest()[:16]


def register_inlined(functions, inline=()) -> None:
    """Make plain-float `functions` callable from compiled kernels (once per process): those in
    `inline` inlined into their callers, the rest compiled as calls. A function that takes
    arrays pays a reference-count update per array argument when called, and nothing inlined,
    for seconds more compile time once per machine; float-only helpers stay calls. The first
    registration of a function in a process is the one that holds."""
    from numba.extending import register_jitable

    for fn in functions:
        if fn not in _registered:
            register_jitable(inline="always" if fn in inline else "never")(fn)
            _registered.add(fn)


def compile_kernel(fn, inlined=()):
    """numba.njit(fn) with the functions `inlined` (already register_inlined) compiled into
    it, cached on disk under cache_dir: seconds to compile once, ~0.1 s to load afterwards."""
    import numba

    previous = numba.config.CACHE_DIR
    # How the inlined functions are registered and the options below shape the machine code
    # too: they are digested.
    numba.config.CACHE_DIR = str(cache_dir((fn, *inlined, register_inlined, compile_kernel)))  # read when caching is set up
    try:
        # error_model "numpy": a float division by zero gives inf or NaN (which termination
        # catches) rather than a test and a branch before every division (~50 ns a control
        # step of the se3 law and mixer); the kernels divide only by guarded non-zero values.
        kernel = numba.njit(cache=True, nogil=True, error_model="numpy")(fn)
        _kernels.append(kernel)
        return kernel
    finally:
        numba.config.CACHE_DIR = previous
