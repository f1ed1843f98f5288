"""Optional compilation of the per-step kernel with numba (the `fast` extra).

The controller and mixer are written once, in plain float arithmetic that both CPython and
numba run; `compile_kernel` compiles a kernel built on them, or says which extra to install.
"""

from __future__ import annotations

import importlib.util

ENGINES = ("auto", "python", "numba")


def numba_available() -> bool:
    return importlib.util.find_spec("numba") is not None


def resolve_engine(engine: str) -> str:
    """'auto' -> 'numba' when it is installed, else 'python'."""
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    if engine == "auto":
        return "numba" if numba_available() else "python"
    if engine == "numba" and not numba_available():
        raise ImportError("engine 'numba' needs numba: pip install 'quadsim[fast]'")
    return engine


def compile_kernel(fn):
    """numba.njit(fn), compiled in each process (~0.4 s). Not cached on disk: numba's cache
    only notices edits to the kernel's own file, not to the controller and mixer it inlines,
    so a cached kernel could silently run an old control law."""
    import numba

    return numba.njit(nogil=True)(fn)
