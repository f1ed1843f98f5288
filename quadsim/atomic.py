"""The file system at quadsim's edge: what it reads is a regular file, what it writes appears
whole under its final name or not at all, only where a file may go, and never over a file of
another kind.

Every file quadsim reads is checked by `check_input` (or opened by `open_input`) first: a FIFO,
a device, a socket or a directory is refused in one line without being opened for reading (a
FIFO blocks its reader until a writer comes; a device may never end).

Every file quadsim writes goes through `replaced_atomically`: the target is checked before
anything is touched (`check_target`), the data goes to a temporary beside it, which is
flushed to the disk and renamed into place. A writer names the `FileKind` it writes, and an
existing file that is not of that kind (a text file where a recording goes, a mesh where a map
goes) is refused unless the caller forces it (`force`, the CLI's --force). The writer holds a
lock on its temporary, so the temporaries of a killed writer (kill -9, a power cut) are told
from live ones by the next writer of the same name, which removes them: they never pile up.

What quadsim can rebuild (compiled kernels, mesh decompositions) it keeps under
`cache_folder(kind)`.
"""

from __future__ import annotations

import fcntl
import os
import stat
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from quadsim.errors import QuadsimError, WriteError

PART_SUFFIX = ".part"
STALE_AFTER = 10.0  # s: an unlocked temporary this old is a dead writer's (younger: one just starting)

_KINDS = ((stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"))


def _special(mode: int) -> str | None:
    """What a file of st_mode `mode` is when it is neither a regular file nor a directory."""
    return next((kind for is_kind, kind in _KINDS if is_kind(mode)), None)


def check_input(path: str | Path, error: Callable[[str], Exception] = QuadsimError) -> Path:
    """`path` when it names a regular file (through symlinks), else `error(message)` raised, one
    line: no such file, a directory, a device, a FIFO or a socket. Looked at with os.stat, never
    opened: for readers that take a path (trimesh, importlib, rerun, pyarrow). `error` is an
    exception class or a function that words the message for its caller."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    except OSError as e:
        raise error(f"{path}: cannot look at it ({e.strerror})") from None
    _check_regular(path, st.st_mode, error)
    return path


def _check_regular(path: Path, mode: int, error: Callable[[str], Exception]) -> None:
    if stat.S_ISDIR(mode):
        raise error(f"{path}: is a directory, not a file")
    if not stat.S_ISREG(mode):
        raise error(f"{path}: is {_special(mode) or 'not a regular file'}, not a regular file; quadsim reads "
                    "only regular files")


def open_input(path: str | Path, error: Callable[[str], Exception] = QuadsimError) -> BinaryIO:
    """The regular file `path`, open for reading in binary (see `check_input` for what is
    refused). It is opened without blocking (O_NONBLOCK) and checked on the open descriptor, so
    a FIFO put in its place after a look cannot hang the reader either. An OSError of the open
    (permissions) propagates for the caller to word."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise error(f"{path}: no such file") from None
    try:
        _check_regular(path, os.fstat(fd).st_mode, error)
        os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    return os.fdopen(fd, "rb")


@dataclass(frozen=True)
class FileKind:
    """What one writer's files hold, told from an existing file's first bytes (`probe` of them,
    and at least the whole `magic`): its `magic` prefix, or `owns(head)` when a prefix cannot
    tell (a map's JSON). `name` says it in messages ("a rerun recording")."""

    name: str
    magic: bytes = b""
    owns: Callable[[bytes], bool] | None = None
    probe: int = 64

    def holds(self, head: bytes) -> bool:
        return self.owns(head) if self.owns is not None else head.startswith(self.magic)


def check_target(path: str | Path, error: type[QuadsimError] = QuadsimError,
                 inputs: Sequence[str | Path] = (), kind: FileKind | None = None, force: bool = False) -> Path:
    """The regular file that writing `path` replaces, checked before anything is touched:
    a symlink's target (so the link stays and the file it points to is written), refused with
    `error` when it is a directory, a device, a FIFO or a socket, when it is one of `inputs`
    (files the same command reads), when its folder does not exist, or when it exists, holds
    data and is not of the writer's `kind` (a file of another program's; `force` replaces it
    all the same). An empty file, or any file when `kind` is None, may be replaced."""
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
        special = _special(st.st_mode)
        if special is not None:
            raise error(f"{path}: is {special}, not a regular file; quadsim writes only regular files")
        for source in inputs:
            try:
                same = os.path.samestat(st, os.stat(source))
            except OSError:
                continue
            if same:
                raise error(f"{path}: is {source}, which this command reads; write to another file")
        if kind is not None and not force and st.st_size > 0 and not kind.holds(_head(target, max(kind.probe, len(kind.magic)), error)):
            raise error(f"{path}: exists and is not {kind.name}, so quadsim leaves it alone; give another "
                        "file name, or --force (force=True in Python) to replace it")
    if not target.parent.is_dir():
        raise error(f"{path}: directory {target.parent} does not exist")
    return target


def _head(path: Path, size: int, error: type[QuadsimError]) -> bytes:
    """The first `size` bytes of the regular file `path`."""
    try:
        with open_input(path, error) as f:
            return f.read(size)
    except OSError as e:
        raise error(f"{path}: cannot read it to see what it holds ({e.strerror or e})") from None


def check_writable(path: str | Path, error: type[QuadsimError] = QuadsimError,
                   inputs: Sequence[str | Path] = (), kind: FileKind | None = None, force: bool = False) -> Path:
    """`check_target`, and a file can be created in its folder (not read-only, not denied):
    what a command checks before the work whose result it will write."""
    target = check_target(path, error, inputs, kind, force)
    fd, tmp = _create(target, error)
    os.close(fd)
    tmp.unlink()
    return target


@contextmanager
def replaced_atomically(path: str | Path, error: type[QuadsimError] = QuadsimError,
                        inputs: Sequence[str | Path] = (), kind: FileKind | None = None,
                        force: bool = False) -> Iterator[Path]:
    """Yield a new empty temporary file beside the file `path` names (see `check_target`,
    whose refusals raise `error`; `kind` and `force` as there) for the caller to fill; when
    the block ends normally it is flushed to the disk and renamed into place, on any error (KeyboardInterrupt too) it is
    removed and the old file, if any, is left as it was. An OSError in the block or while
    finishing (a full disk, a file-size limit) becomes a WriteError. The file gets the usual
    permissions (0666 less the umask)."""
    target = check_target(path, error, inputs, kind, force)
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


def write_atomically(path: str | Path, data: bytes, inputs: Sequence[str | Path] = (),
                     kind: FileKind | None = None, force: bool = False) -> None:
    """Write `data` to `path` through a temporary file beside it (see `replaced_atomically`)."""
    with replaced_atomically(path, inputs=inputs, kind=kind, force=force) as tmp:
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
