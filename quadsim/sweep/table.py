"""A sweep's results file (CSV, JSON Lines or parquet): `RowTable` appends rows as flights end
and resumes a killed sweep; `read_table` reads any of them back."""

from __future__ import annotations

import csv
import fcntl
import importlib
import io
import itertools
import json
import math
import os
from pathlib import Path
from typing import Callable, Iterable, Iterator, Mapping, Sequence

from quadsim.atomic import FileKind, check_input, check_target, replaced_atomically
from quadsim.errors import SweepError, WriteError
from quadsim.sweep.extras import require_extra
from quadsim.sweep.rows import COLUMNS, INT_COLUMNS, KEY_COLUMNS, TEXT_COLUMNS
from quadsim.sweep.tasks import SweepTask, resume_mismatch

FORMATS = (".csv", ".json", ".jsonl", ".parquet")
JOURNAL_SUFFIX = ".partial.csv"  # beside a .parquet file: the rows of a sweep still running


def _decode_csv(record: dict) -> dict:
    row = {}
    for c in record:  # COLUMNS, then any --vary columns (numbers)
        text = record[c]
        row[c] = None if text == "" else text if c in TEXT_COLUMNS else int(text) if c in INT_COLUMNS else float(text)
    return row


def extra_columns(row: dict) -> tuple[str, ...]:
    """The --vary columns of a row (profile keys), after COLUMNS."""
    return tuple(c for c in row if c not in COLUMNS)


def _json_safe(value):
    """NaN and infinities become null, as in `quadsim fly --json`: JSON has no spelling for them."""
    return None if isinstance(value, float) and not math.isfinite(value) else value


class _LineFile:
    """A CSV (header line first) or JSON Lines file that grows a row at a time, flushed per row."""

    def __init__(self, path: Path, extra: tuple[str, ...] = ()):
        self.path, self.csv = path, path.suffix not in (".json", ".jsonl")
        self.columns = (*COLUMNS, *extra)

    def encode(self, row: dict) -> str:
        if not self.csv:
            return json.dumps({c: _json_safe(row[c]) for c in self.columns}, allow_nan=False) + "\n"
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(["" if row[c] is None else row[c] for c in self.columns])
        return buf.getvalue()

    def header(self) -> str:
        return self.encode(dict(zip(self.columns, self.columns))) if self.csv else ""

    def read(self) -> Iterator[dict]:
        """The complete rows; a line still being written (no newline yet) is not one. A file
        that is not a sweep's, or a torn row inside it, is a SweepError naming the line."""
        with self.path.open(newline="", encoding="utf-8") as f:
            lines = (line for line in f if line.endswith("\n"))
            if self.csv:
                reader = csv.DictReader(lines)
                if tuple(reader.fieldnames or ())[:len(COLUMNS)] != COLUMNS:
                    raise SweepError(_not_these_columns(
                        self.path, reader.fieldnames or (), "its columns are not a quadsim sweep's"))
                for record in reader:
                    if None in record or None in record.values():  # more or fewer cells than columns
                        raise SweepError(f"{self.path}: the row on line {reader.line_num} is torn (not "
                                         f"{len(COLUMNS)} cells); delete that line and resume, its flight "
                                         "is flown again")
                    yield _decode_csv(record)
            else:
                for n, line in enumerate(lines, 1):
                    try:
                        row = json.loads(line)
                    except ValueError:
                        raise SweepError(f"{self.path}: not a quadsim sweep's results (line {n} is not JSON); "
                                         "choose another file") from None
                    if not isinstance(row, dict) or tuple(row)[:len(COLUMNS)] != COLUMNS:
                        raise SweepError(_not_these_columns(self.path, row if isinstance(row, dict) else (),
                                                            f"line {n} is not a quadsim sweep row"))
                    yield row

    def drop_partial_tail(self) -> None:
        """A sweep killed mid-write may leave half a line: cut it off, its flight will rerun.
        Only a sweep's own file (read first: `read_table` refuses a foreign one) is cut."""
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            keep = data.rfind(b"\n") + 1
            first = (self.header() if self.csv else '{"%s": ' % COLUMNS[0]).encode()
            if keep == 0 and not (first.startswith(data) or data.startswith(first)):
                raise SweepError(f"{self.path}: not a quadsim sweep's results; choose another file")
            with self.path.open("r+b") as f:
                f.truncate(keep)

    def write_all(self, rows: Iterable[dict]) -> None:
        _replace_atomically(self.path, lambda f: f.write("".join(
            itertools.chain([self.header()], map(self.encode, rows))).encode()))


def _replace_atomically(path: Path, write: Callable, kind: FileKind | None = None, force: bool = False) -> None:
    """Write through `write(binary_file)` beside `path`, then rename into place: readers see the
    old file or the new one, never half of one (`kind`, `force`: quadsim.atomic.check_target)."""
    with replaced_atomically(path, SweepError, kind=kind, force=force) as tmp, open(tmp, "wb") as f:
        write(f)


def _sort_key(row: dict) -> tuple:
    return tuple(row[c] for c in (*KEY_COLUMNS, *extra_columns(row)))


def _arrow_schema(pa, columns):
    kind = {c: pa.string() for c in TEXT_COLUMNS} | {c: pa.int64() for c in INT_COLUMNS}
    return pa.schema([(c, kind.get(c, pa.float64())) for c in columns])


def _pyarrow():
    """(pyarrow, pyarrow.parquet), or the line that says to install the parquet extra."""
    pa = require_extra("parquet", "a .parquet results file")
    return pa, importlib.import_module("pyarrow.parquet")


def _not_these_columns(path, columns, foreign: str) -> str:
    """Why a file with these columns is no sweep table of this version: another version's (it
    starts with the key columns) names what differs; anything else is `foreign`."""
    columns = tuple(columns)
    if columns[:len(KEY_COLUMNS)] != KEY_COLUMNS:
        return f"{path}: {foreign}; choose another file"
    missing = ", ".join(c for c in COLUMNS if c not in columns)
    extra = ", ".join(c for c in columns if c not in COLUMNS)
    differ = "; ".join(part for part in (missing and f"missing {missing}", extra and f"unknown {extra}") if part)
    return (f"{path}: another quadsim version's sweep table ({differ or 'columns in another order'}); "
            "resume it with that version, or choose another file")


def _read_parquet(path: Path) -> Iterator[dict]:
    pa, pq = _pyarrow()
    try:
        parquet = pq.ParquetFile(path)
        if tuple(parquet.schema_arrow.names) != COLUMNS:
            raise SweepError(_not_these_columns(path, parquet.schema_arrow.names,
                                                "its columns are not a quadsim sweep's"))
        for batch in parquet.iter_batches():
            yield from batch.to_pylist()
    except pa.ArrowException as e:
        raise SweepError(f"{path}: not a readable parquet file ({str(e).splitlines()[0]}); "
                         "choose another file") from None


def _write_parquet(path: Path, rows: list[dict]) -> None:
    pa, pq = _pyarrow()
    columns = (*COLUMNS, *extra_columns(rows[0]))
    table = pa.Table.from_pydict({c: [r[c] for r in rows] for c in columns}, schema=_arrow_schema(pa, columns))
    _replace_atomically(path, lambda f: pq.write_table(table, f))


class TableNotEmpty(SweepError):
    """A results file already holds rows and the table was not opened to resume. `fix` and
    `restart` name the ways to resume and to start over in the caller's terms (the CLI says
    --resume and --force)."""

    def __init__(self, path: Path, rows: int, fix: str = "RowTable(path, resume=True)",
                 restart: str = "RowTable(path, force=True)"):
        super().__init__(f"{path} already holds {rows} rows; resume the sweep ({fix}) to skip them, "
                         f"or start it over ({restart})")
        self.path, self.rows = path, rows


class RowTable:
    """A sweep's results file, chosen by its suffix, that rows are appended to as flights end.

    .csv: a header, then a row a line, flushed per row. .json or .jsonl: JSON Lines (an
    object a line, non-finite numbers as null), flushed per row. .parquet: rows go to a CSV
    journal beside it (OUT.parquet.partial.csv) as they finish, and into the parquet file when
    the table closes; a killed sweep leaves the journal, which `resume` reads and folds in.
    On close every format is rewritten atomically in (map, planner, speed, repeat) order, so
    the same sweep gives the same file. Use as a context manager.

    The table is the file, whatever name reaches it: a symlink's target is the file (its lock
    and journal sit beside it), so two sweeps on two names of one file are one table and the
    second is refused; a file with several names (hard links) is refused, as rewriting it under
    one name would split them.

    inputs: the files the sweep reads (its maps), which the table refuses to write over.
    extra: the --vary columns (dotted profile keys) each row carries after COLUMNS, part of its
    key and of its sort order. settings: the settings cell each (map, planner, controller) of the
    sweep writes (SweepTask.settings); a resumed table whose rows were flown with other settings
    or other input files is refused, naming what differs (quadsim.sweep.tasks.resume_mismatch).
    None: not checked. force: the file's rows, or whatever else it holds, are replaced by this
    sweep's (not with resume).
    done: keys (map, planner, controller, speed, repeat, *extra values) of the rows already in the file.
    """

    def __init__(self, path: str | Path, resume: bool = False, inputs: Sequence[str | Path] = (),
                 extra: tuple[str, ...] = (), settings: Mapping[tuple[str, str, str], str] | None = None,
                 force: bool = False):
        self.path = Path(path)
        if self.path.suffix not in FORMATS:
            raise SweepError(f"{self.path}: a results file ends in {', '.join(FORMATS)}")
        if resume and force:
            raise SweepError(f"{self.path}: resume keeps the rows in it and force replaces them; choose one")
        self.file = check_target(self.path, SweepError, inputs)  # a symlink's target: the table itself
        self.parquet = self.path.suffix == ".parquet"
        if self.parquet:
            _pyarrow()
        self.force = force
        self.lines = _LineFile(Path(f"{self.file}{JOURNAL_SUFFIX}") if self.parquet else self.file, tuple(extra))
        check_target(self.lines.path, SweepError, inputs)
        self._lock = _Lock(self.file, self.path)
        try:
            _check_one_name(self.path, self.file)
            rows = [] if force else list(read_table(self.file))  # refuses a foreign file, cuts nothing
            if rows and extra_columns(rows[0]) != tuple(extra):
                raise SweepError(f"{self.path}: its --vary columns {list(extra_columns(rows[0]))} are not this "
                                 f"sweep's {list(extra)}; choose another file")
            mismatch = resume_mismatch(rows, settings) if resume and settings is not None else None
            if mismatch is not None:
                raise SweepError(f"{self.path}: {mismatch}")
            self.done = {_sort_key(r) for r in rows}
            if not force and self.lines.path.exists():
                self.lines.drop_partial_tail()
        except BaseException:
            self._lock.release()
            raise
        if self.done and not resume:
            self._lock.release()
            raise TableNotEmpty(self.path, len(self.done))
        self._file = None  # opened at the first row, so a sweep that never starts leaves no file
        self._closed = False

    def pending(self, tasks: Iterable[SweepTask]) -> list[SweepTask]:
        """The tasks with no row in the table yet."""
        return [t for t in tasks if t.key not in self.done]

    def write(self, row: dict) -> None:
        """Append `row`; a failed write (a full disk) is a WriteError, the rows before it kept."""
        try:
            if self._file is None:
                fresh = self.force or not _has_rows(self.lines.path)
                self._file = self.lines.path.open("w" if fresh else "a", newline="", encoding="utf-8")
                if fresh:
                    self._file.write(self.lines.header())
            self._file.write(self.lines.encode(row))
            self._file.flush()
        except OSError as e:
            raise WriteError(f"{self.lines.path}: cannot add a row ({e.strerror or e})") from None
        self.done.add(_sort_key(row))

    def close(self) -> None:
        """Finish the file, if there is one: sorted, and for parquet, written from the journal."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._file is not None:
                try:
                    self._file.close()
                except OSError:
                    pass  # the row it failed on was reported by `write`; the file keeps the ones before
            if not self.done or (self.parquet and not self.lines.path.exists()):
                return  # nothing flown, or a finished parquet table resumed with nothing left to fly
            rows = sorted(self.lines.read() if self.force else read_table(self.file), key=_sort_key)
            if self.parquet:
                _write_parquet(self.file, rows)
                self.lines.path.unlink()
            else:
                self.lines.write_all(rows)
        finally:
            self._lock.release()

    def __enter__(self) -> "RowTable":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _Lock:
    """One sweep at a time on a results file: an exclusive lock on a hidden file beside it
    (.NAME.lock, holding the sweep's pid), released, and the file removed, when the sweep
    ends; the kernel releases it when the process dies, so a killed sweep never blocks one.
    `file` is the table's own file (a symlink resolved), so every name of it shares one lock;
    `name` is what the messages call it."""

    def __init__(self, file: Path, name: Path):
        self.path = file.with_name(f".{file.name}.lock")
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            except OSError as e:
                raise SweepError(f"{name}: cannot create its lock file {self.path} ({e.strerror})") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                holder = os.read(fd, 32).decode(errors="replace").strip() or "?"
                os.close(fd)
                shown = "" if file == name else f" (the file {file})"
                raise SweepError(f"{name}: another sweep (pid {holder}) is writing it{shown}; wait for it to "
                                 "finish, or give this one another --out") from None
            try:  # the file we locked may have been removed by the sweep that just finished
                current = os.stat(self.path).st_ino
            except FileNotFoundError:
                current = None
            if current == os.fstat(fd).st_ino:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self.fd: int | None = fd

    def release(self) -> None:
        if self.fd is not None:
            self.path.unlink(missing_ok=True)  # before unlocking: a newcomer then locks a new file
            os.close(self.fd)
            self.fd = None


def _check_one_name(name: Path, file: Path) -> None:
    """SweepError when the table's file has more than one name (hard links)."""
    try:
        links = os.stat(file).st_nlink
    except FileNotFoundError:
        return
    if links > 1:
        raise SweepError(f"{name}: the file has {links} names (hard links); a sweep rewrites its table under one "
                         "name, which would part it from the others: give the sweep a file of its own")


def _has_rows(path: Path) -> bool:
    return next(iter(read_table(path)), None) is not None


def read_table(path: str | Path) -> Iterator[dict]:
    """The rows of a sweep's results file (any format in FORMATS), with a parquet file's
    journal of a sweep still running or killed, as dicts keyed by COLUMNS. A journal row that
    the parquet file holds too (a sweep killed after writing it, before removing the journal)
    is read once. A file that cannot be read, or is not a sweep's, is a one-line SweepError."""
    path = Path(path)
    try:
        in_parquet: set = set()
        if path.suffix == ".parquet":
            if os.path.lexists(path):
                for row in _read_parquet(check_input(path, SweepError)):
                    in_parquet.add(_sort_key(row))
                    yield row
            path = Path(f"{path}{JOURNAL_SUFFIX}")
        if os.path.lexists(path) and check_input(path, SweepError).stat().st_size > 0:
            yield from (r for r in _LineFile(path).read() if _sort_key(r) not in in_parquet)
    except SweepError:
        raise  # already one line naming the file
    except UnicodeDecodeError:
        raise SweepError(f"{path}: not text (a quadsim sweep's results are UTF-8); choose another file") from None
    except OSError as e:
        raise SweepError(f"{path}: cannot read it ({e.strerror or e})") from None
    except ValueError as e:  # a cell that is not a number
        raise SweepError(f"{path}: not a quadsim sweep's results ({e}); choose another file") from None
