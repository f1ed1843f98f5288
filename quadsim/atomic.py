"""Files appear whole under their final name or not at all, and only where a file may go.

Every file quadsim writes goes through `replaced_atomically`: the target is checked before
anything is touched (`check_target`), the data goes to a temporary beside it, which is
flushed to the disk and renamed into place. The writer holds a lock on its temporary, so the
temporaries of a killed writer (kill -9, a power cut) are told from live ones by the next
writer of the same name, which removes them: they never pile up.

What quadsim can rebuild (compiled kernels, mesh decompositions) it keeps under
`cache_folder(kind)`.
"""

from __future__ import annotations

import fcntl
import os
import stat
import time
import uuid
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from quadsim.errors import QuadsimError, WriteError

PART_SUFFIX = ".part"
STALE_AFTER = 10.0  # s: an unlocked temporary this old is a dead writer's (younger: one just starting)

_KINDS = ((stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"))


def check_target(path: str | Path, error: type[QuadsimError] = QuadsimError,
                 inputs: Sequence[str | Path] = ()) -> Path:
    """The regular file that writing `path` replaces, checked before anything is touched:
    a symlink's target (so the link stays and the file it points to is written), refused with
    `error` when it is a directory, a device, a FIFO or a socket, when it is one of `inputs`
    (files the same command reads), or when its folder does not exist."""
    path = Path(path)
    target = Path(os.path.realpath(path)) if path.is_symlink() else path
    try:
        st = target.stat()
    except FileNotFoundError:
        st = None
    except OSError as e:
        raise error(f"{path}: cannot look at it ({e.strerror})") from None
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise error(f"{path}: is a directory, not a file name")
        for is_kind, kind in _KINDS:
            if is_kind(st.st_mode):
                raise error(f"{path}: is {kind}, not a regular file; quadsim writes only regular files")
        for source in inputs:
            try:
                same = os.path.samestat(st, os.stat(source))
            except OSError:
                continue
            if same:
                raise error(f"{path}: is {source}, which this command reads; write to another file")
    if not target.parent.is_dir():
        raise error(f"{path}: directory {target.parent} does not exist")
    return target


def check_writable(path: str | Path, error: type[QuadsimError] = QuadsimError,
                   inputs: Sequence[str | Path] = ()) -> Path:
    """`check_target`, and a file can be created in its folder (not read-only, not denied):
    what a command checks before the work whose result it will write."""
    target = check_target(path, error, inputs)
    fd, tmp = _create(target, error)
    os.close(fd)
    tmp.unlink()
    return target


@contextmanager
def replaced_atomically(path: str | Path, error: type[QuadsimError] = QuadsimError,
                        inputs: Sequence[str | Path] = ()) -> Iterator[Path]:
    """Yield a new empty temporary file beside the file `path` names (see `check_target`,
    whose refusals raise `error`) for the caller to fill; when the block ends normally it is
    flushed to the disk and renamed into place, on any error (KeyboardInterrupt too) it is
    removed and the old file, if any, is left as it was. An OSError in the block or while
    finishing (a full disk, a file-size limit) becomes a WriteError. The file gets the usual
    permissions (0666 less the umask)."""
    target = check_target(path, error, inputs)
    remove_stale_parts(target)
    fd, tmp = _create(target, error)
    try:
        yield tmp
        os.fsync(fd)  # a write error the kernel defers to the flush surfaces here, not after the rename
        os.replace(tmp, target)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise WriteError(f"{path}: cannot write the file ({e.strerror or e}); "
                         f"{'it was left as it was' if target.exists() else 'nothing was written'}") from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        os.close(fd)


def write_atomically(path: str | Path, data: bytes, inputs: Sequence[str | Path] = ()) -> None:
    """Write `data` to `path` through a temporary file beside it (see `replaced_atomically`)."""
    with replaced_atomically(path, inputs=inputs) as tmp:
        tmp.write_bytes(data)


def _part_prefix(target: Path) -> str:
    return f".{target.name}."


def _create(target: Path, error: type[QuadsimError]) -> tuple[int, Path]:
    """A new temporary beside `target`, locked for as long as its fd stays open (see
    `remove_stale_parts`): (fd, path)."""
    tmp = target.with_name(f"{_part_prefix(target)}{uuid.uuid4().hex[:12]}{PART_SUFFIX}")
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except OSError as e:
        raise error(f"{target}: cannot create a file in {target.parent} ({e.strerror})") from None
    fcntl.flock(fd, fcntl.LOCK_EX)
    return fd, tmp


def remove_stale_parts(target: Path) -> int:
    """Remove the temporaries of `target` that no live writer holds (a killed writer's);
    returns how many. A temporary is live while its writer's lock on it lasts; one younger
    than STALE_AFTER is left too (its writer may not have locked it yet)."""
    prefix, removed = _part_prefix(target), 0
    try:
        entries = [e for e in os.scandir(target.parent)
                   if e.name.startswith(prefix) and e.name.endswith(PART_SUFFIX)]
    except OSError:
        return 0
    for entry in entries:
        try:
            fd = os.open(entry.path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            if time.time() - os.fstat(fd).st_mtime >= STALE_AFTER:
                os.unlink(entry.path)
                removed += 1
        except OSError:
            pass  # locked: a writer is at work on it
        finally:
            os.close(fd)
    return removed


def cache_folder(kind: str) -> Path:
    """Where quadsim keeps the files of `kind` that it can rebuild: $XDG_CACHE_HOME/quadsim/KIND,
    else ~/.cache/quadsim/KIND (not created here)."""
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "quadsim" / kind
