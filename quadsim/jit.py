"""Optional compilation of the per-step kernel with numba (the `fast` extra).

The controller and mixer are written once, in plain float arithmetic that both CPython and
numba run. `jitable` marks a function numba may inline into compiled code (it is returned
unchanged, so CPython callers see the same function); `compile_kernel` compiles the
simulator's step kernel, or says which extra to install.
"""

from __future__ import annotations

import importlib.util

ENGINES = ("auto", "python", "numba")


def numba_available() -> bool:
    return importlib.util.find_spec("numba") is not None


def jitable(fn):
    """Mark `fn` as callable from numba-compiled code; CPython keeps calling it as is."""
    if numba_available():
        from numba.extending import register_jitable

        return register_jitable(fn)
    return fn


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
    """numba.njit(fn), cached on disk so that each process compiles it once at most."""
    import numba

    return numba.njit(cache=True, nogil=True)(fn)
