"""Files appear whole under their final name or not at all."""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from quadsim.errors import QuadsimError


@contextmanager
def replaced_atomically(path: str | Path, error: type[QuadsimError] = QuadsimError) -> Iterator[Path]:
    """Yield a new empty temporary file beside `path` for the caller to fill; when the block
    ends normally it is renamed to `path`, on any error (KeyboardInterrupt too) it is removed.
    The file gets the usual permissions (0666 less the umask). A path that cannot be written
    raises `error`."""
    path = Path(path)
    if not path.parent.is_dir():
        raise error(f"{path}: directory {path.parent} does not exist")
    if path.is_dir():
        raise error(f"{path}: is a directory, not a file name")
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:12]}.part")
    try:
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    except OSError as e:
        raise error(f"{path}: cannot create a file in {path.parent} ({e.strerror})") from None
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_atomically(path: str | Path, data: bytes) -> None:
    """Write `data` to `path` through a temporary file beside it."""
    with replaced_atomically(path) as tmp:
        tmp.write_bytes(data)
