"""A sweep's results file (CSV, JSON Lines or parquet): `RowTable` appends rows as flights end
and resumes a killed sweep; `read_table` reads any of them back."""

from __future__ import annotations

import csv
import importlib
import io
import itertools
import json
import math
from pathlib import Path
from typing import Callable, Iterable, Iterator

from quadsim.atomic import replaced_atomically
from quadsim.errors import SweepError
from quadsim.sweep.extras import require_extra
from quadsim.sweep.rows import COLUMNS, INT_COLUMNS, KEY_COLUMNS, TEXT_COLUMNS
from quadsim.sweep.tasks import SweepTask

FORMATS = (".csv", ".json", ".jsonl", ".parquet")
JOURNAL_SUFFIX = ".partial.csv"  # beside a .parquet file: the rows of a sweep still running


def _decode_csv(record: dict) -> dict:
    row = {}
    for c in COLUMNS:
        text = record[c]
        row[c] = None if text == "" else text if c in TEXT_COLUMNS else int(text) if c in INT_COLUMNS else float(text)
    return row


def _json_safe(value):
    """NaN and infinities become null, as in `quadsim fly --json`: JSON has no spelling for them."""
    return None if isinstance(value, float) and not math.isfinite(value) else value


class _LineFile:
    """A CSV (header line first) or JSON Lines file that grows a row at a time, flushed per row."""

    def __init__(self, path: Path):
        self.path, self.csv = path, path.suffix not in (".json", ".jsonl")

    def encode(self, row: dict) -> str:
        if not self.csv:
            return json.dumps({c: _json_safe(row[c]) for c in COLUMNS}, allow_nan=False) + "\n"
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(["" if row[c] is None else row[c] for c in COLUMNS])
        return buf.getvalue()

    def header(self) -> str:
        return self.encode(dict(zip(COLUMNS, COLUMNS))) if self.csv else ""

    def read(self) -> Iterator[dict]:
        """The complete rows; a line still being written (no newline yet) is not one."""
        with self.path.open(newline="") as f:
            lines = (line for line in f if line.endswith("\n"))
            if self.csv:
                reader = csv.DictReader(lines)
                if tuple(reader.fieldnames or ()) != COLUMNS:
                    raise SweepError(f"{self.path}: its columns are not a quadsim sweep's; choose another file")
                yield from map(_decode_csv, reader)
            else:
                for n, line in enumerate(lines, 1):
                    row = json.loads(line)
                    if tuple(row) != COLUMNS:
                        raise SweepError(f"{self.path}: line {n} is not a quadsim sweep row; choose another file")
                    yield row

    def drop_partial_tail(self) -> None:
        """A sweep killed mid-write may leave half a line: cut it off, its flight will rerun."""
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            with self.path.open("r+b") as f:
                f.truncate(data.rfind(b"\n") + 1)

    def write_all(self, rows: Iterable[dict]) -> None:
        _replace_atomically(self.path, lambda f: f.write("".join(
            itertools.chain([self.header()], map(self.encode, rows))).encode()))


def _replace_atomically(path: Path, write: Callable) -> None:
    """Write through `write(binary_file)` beside `path`, then rename into place: readers see the
    old file or the new one, never half of one."""
    with replaced_atomically(path, SweepError) as tmp, open(tmp, "wb") as f:
        write(f)


def _sort_key(row: dict) -> tuple:
    return tuple(row[c] for c in KEY_COLUMNS)


def _arrow_schema(pa):
    kind = {c: pa.string() for c in TEXT_COLUMNS} | {c: pa.int64() for c in INT_COLUMNS}
    return pa.schema([(c, kind.get(c, pa.float64())) for c in COLUMNS])


def _pyarrow():
    """(pyarrow, pyarrow.parquet), or the line that says to install the parquet extra."""
    pa = require_extra("parquet", "a .parquet results file")
    return pa, importlib.import_module("pyarrow.parquet")


def _read_parquet(path: Path) -> Iterator[dict]:
    _, pq = _pyarrow()
    for batch in pq.ParquetFile(path).iter_batches():
        yield from batch.to_pylist()


def _write_parquet(path: Path, rows: list[dict]) -> None:
    pa, pq = _pyarrow()
    table = pa.Table.from_pydict({c: [r[c] for r in rows] for c in COLUMNS}, schema=_arrow_schema(pa))
    _replace_atomically(path, lambda f: pq.write_table(table, f))


class TableNotEmpty(SweepError):
    """A results file already holds rows and the table was not opened to resume. `fix` names
    the way to resume in the caller's terms (the CLI says --resume)."""

    def __init__(self, path: Path, rows: int, fix: str = "RowTable(path, resume=True)"):
        super().__init__(f"{path} already holds {rows} rows; resume the sweep ({fix}) to skip them, "
                         "or remove the file")
        self.path, self.rows = path, rows


class RowTable:
    """A sweep's results file, chosen by its suffix, that rows are appended to as flights end.

    .csv: a header, then a row a line, flushed per row. .json or .jsonl: JSON Lines (an
    object a line, non-finite numbers as null), flushed per row. .parquet: rows go to a CSV
    journal beside it (OUT.parquet.partial.csv) as they finish, and into the parquet file when
    the table closes; a killed sweep leaves the journal, which `resume` reads and folds in.
    On close every format is rewritten atomically in (map, planner, speed, repeat) order, so
    the same sweep gives the same file. Use as a context manager.

    done: keys (map, planner, speed, repeat) of the rows already in the file.
    """

    def __init__(self, path: str | Path, resume: bool = False):
        self.path = Path(path)
        if self.path.suffix not in FORMATS:
            raise SweepError(f"{self.path}: a results file ends in {', '.join(FORMATS)}")
        if not self.path.parent.is_dir():
            raise SweepError(f"{self.path}: directory {self.path.parent} does not exist")
        self.parquet = self.path.suffix == ".parquet"
        if self.parquet:
            _pyarrow()
        self.lines = _LineFile(Path(f"{self.path}{JOURNAL_SUFFIX}") if self.parquet else self.path)
        if self.lines.path.exists():
            self.lines.drop_partial_tail()
        self.done = {_sort_key(r) for r in read_table(self.path)}
        if self.done and not resume:
            raise TableNotEmpty(self.path, len(self.done))
        self._file = None  # opened at the first row, so a sweep that never starts leaves no file
        self._closed = False

    def pending(self, tasks: Iterable[SweepTask]) -> list[SweepTask]:
        """The tasks with no row in the table yet."""
        return [t for t in tasks if t.key not in self.done]

    def write(self, row: dict) -> None:
        if self._file is None:
            fresh = not _has_rows(self.lines.path)
            self._file = self.lines.path.open("w" if fresh else "a", newline="")
            if fresh:
                self._file.write(self.lines.header())
        self._file.write(self.lines.encode(row))
        self._file.flush()
        self.done.add(_sort_key(row))

    def close(self) -> None:
        """Finish the file, if there is one: sorted, and for parquet, written from the journal."""
        if self._closed:
            return
        self._closed = True
        if self._file is not None:
            self._file.close()
        if not self.done:
            return
        rows = sorted(read_table(self.path), key=_sort_key)
        if self.parquet:
            _write_parquet(self.path, rows)
            self.lines.path.unlink()
        else:
            self.lines.write_all(rows)

    def __enter__(self) -> "RowTable":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _has_rows(path: Path) -> bool:
    return next(iter(read_table(path)), None) is not None


def read_table(path: str | Path) -> Iterator[dict]:
    """The rows of a sweep's results file (any format in FORMATS), with a parquet file's
    journal of a sweep still running or killed, as dicts keyed by COLUMNS."""
    path = Path(path)
    if path.suffix == ".parquet":
        if path.exists():
            yield from _read_parquet(path)
        path = Path(f"{path}{JOURNAL_SUFFIX}")
    if path.exists() and path.stat().st_size > 0:
        yield from _LineFile(path).read()
