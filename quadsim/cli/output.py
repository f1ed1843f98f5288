"""Files the CLI writes appear whole under their final name or not at all."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from quadsim.errors import QuadsimError


def write_atomically(path: str | Path, data: bytes) -> None:
    """Write `data` to a temporary file beside `path`, then rename it into place."""
    path = Path(path)
    if path.parent and not path.parent.exists():
        raise QuadsimError(f"{path}: directory {path.parent} does not exist")
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
