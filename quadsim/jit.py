"""Optional compilation of the per-step kernel with numba (the `fast` extra).

The controller and mixer are written once, in plain float arithmetic that both CPython and
numba run; `compile_kernel` compiles a kernel built on them, or says which extra to install.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
from pathlib import Path

ENGINES = ("auto", "python", "numba")


def numba_available() -> bool:
    return importlib.util.find_spec("numba") is not None


def resolve_engine(engine: str, steps: int | None = None) -> str:
    """The engine that runs a flight: 'auto' -> 'numba' when it is installed, else 'python'.
    steps: the flight's control steps when known (the simulator passes them), for a choice
    that weighs compile time against flight length. The one place engines are resolved."""
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    if engine == "auto":
        return "numba" if numba_available() else "python"
    if engine == "numba" and not numba_available():
        raise ImportError("engine 'numba' needs numba: pip install 'quadsim[fast]'")
    return engine


def cache_dir(functions) -> Path:
    """Where compiled kernels of `functions` are cached: a folder named by a digest of their
    source. numba's own cache notices edits to the kernel's file only, not to the functions it
    inlines from other files; with the digest in the path, any edit compiles afresh."""
    source = "".join(inspect.getsource(f) for f in functions)
    digest = hashlib.sha256(source.encode()).hexdigest()[:16]
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "quadsim" / "numba" / digest


def compile_kernel(fn, inlined=()):
    """numba.njit(fn) with the functions `inlined` (already register_jitable'd) compiled into
    it, cached on disk under cache_dir: ~1 s to compile once, ~0.1 s to load afterwards."""
    import numba

    previous = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = str(cache_dir((fn, *inlined)))  # read when caching is set up, below
    try:
        return numba.njit(cache=True, nogil=True)(fn)
    finally:
        numba.config.CACHE_DIR = previous
