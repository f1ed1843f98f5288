"""The optional extras a sweep may need (plot, parquet, ray), imported at the point of use with
the pip line to install a missing one."""

from __future__ import annotations

import importlib

from quadsim.errors import SweepError

EXTRAS = {"plot": "matplotlib", "parquet": "pyarrow", "ray": "ray"}  # extra -> module it brings


def require_extra(extra: str, purpose: str):
    """Import the module that the optional extra `extra` installs, or say how to install it."""
    module = EXTRAS[extra]
    try:
        return importlib.import_module(module)
    except ImportError:
        raise SweepError(f"{purpose} needs {module}, which is not installed: "
                         f"pip install 'quadsim[{extra}]'") from None
