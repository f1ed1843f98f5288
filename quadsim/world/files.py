"""Map files: shipped maps by name, and JSON read with every failure one line.

A file is read at most MAX_MAP_BYTES deep, so a device such as /dev/zero is refused, not read
forever; a key written twice in one object is refused (JSON readers disagree on which one
wins); every problem is one error naming the file and the fix.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from quadsim.errors import MapError
from quadsim.world.fields import closest
from quadsim.world.model import World
from quadsim.world.schema import world_from_dict

MAX_MAP_BYTES = 64 * 2**20  # what load_world reads of a file; a 100,000-block map is ~7 MB
MAX_INT_DIGITS = 308  # a JSON integer longer than this is past what a float holds

MAPS_DIR = Path(__file__).parents[1] / "maps"


def resolve_map_path(name: str | Path) -> Path:
    """A path as given, or the name of a shipped map (`map1`, `map1.json`)."""
    return resolve_shipped(name, MAPS_DIR, "map", MapError)


def resolve_shipped(name: str | Path, folder: Path, what: str, error: type[Exception]) -> Path:
    """A path as given, or the name of a JSON file shipped in `folder`; else `error` saying
    which `what`s are shipped."""
    path = Path(name)
    try:
        if path.exists():
            return path
    except OSError as e:  # a folder on the way that may not be searched
        raise error(f"{name}: cannot look at it ({e.strerror}); check the permissions of its folders") from None
    shipped = folder / (path.name if path.suffix == ".json" else f"{path.name}.json")
    if path.parent == Path(".") and shipped.exists():
        return shipped
    known = sorted(p.stem for p in folder.glob("*.json"))
    close = closest(path.stem, known) if path.parent == Path(".") else None
    hint = f"; did you mean '{close}'?" if close else ""
    raise error(f"{name}: no such file or shipped {what} (shipped {what}s: {', '.join(known)}){hint}")


def shipped_maps() -> list[Path]:
    return sorted(MAPS_DIR.glob("*.json"))


def load_world(path: str | Path, *, allow_outside_files: bool | None = None) -> World:
    """Read and validate a map file; raises MapError naming the file, the field and the fix.
    At most MAX_MAP_BYTES are read (a device such as /dev/zero is refused, not read forever).
    Mesh files outside the map's folder are refused unless `allow_outside_files` (None: the
    QUADSIM_ALLOW_OUTSIDE_FILES environment variable) allows them."""
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"load_world() takes a map file or a shipped map's name; got {type(path).__name__}"
                        + (": for a decoded map, use world_from_dict(data)" if isinstance(path, dict) else ""))
    path = resolve_map_path(path)
    data = read_json_file(path, MapError, "maps", 'a map needs at least {"bounds": {"extents": [...]}}')
    return world_from_dict(data, str(path), name=path.stem, allow_outside_files=allow_outside_files)


def read_json_file(path: Path, error: type[Exception], what: str, empty_fix: str):
    """The decoded JSON of `path`; any problem (unreadable, too large, not UTF-8, empty,
    invalid, a key twice in one object, NaN or Infinity, an integer no float holds, nesting too
    deep) is one `error` naming the file and the fix, and for an empty file `empty_fix`."""
    text = _read_text(path, error, what)
    if not text.strip():
        raise error(f"{path}: the file is empty; {empty_fix}")
    return parse_json(text, str(path), error, what)


def parse_json(text: str, source: str, error: type[Exception], what: str):
    """`text` decoded as read_json_file decodes a file; every problem one `error` naming `source`."""
    try:
        return json.loads(text, parse_constant=lambda token: _reject_constant(token, what), parse_int=_parse_int,
                          object_pairs_hook=_unique_keys)
    except json.JSONDecodeError as e:
        raise error(f"{source}: invalid JSON at line {e.lineno}, column {e.colno}: {e.msg}") from None
    except ValueError as e:
        raise error(f"{source}: {e}") from None
    except RecursionError:
        raise error(f"{source}: the JSON nests too deeply to read ({what} nest a few levels)") from None


def _unique_keys(pairs: list) -> dict:
    obj = dict(pairs)
    if len(obj) < len(pairs):
        seen = set()
        twice = next(k for k, _ in pairs if k in seen or seen.add(k))
        raise ValueError(f"the key '{twice}' appears twice in one object; keep one (JSON readers disagree on "
                         f"which one wins)")
    return obj


def _read_text(path: Path, error: type[Exception], what: str) -> str:
    """The file's UTF-8 text, read up to MAX_MAP_BYTES; every failure a one-line `error`."""
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_MAP_BYTES + 1)
    except OSError as e:
        raise error(f"{path}: cannot read the file ({e.strerror or e})") from None
    if len(data) > MAX_MAP_BYTES:
        raise error(f"{path}: more than {MAX_MAP_BYTES / 2**20:g} MiB (quadsim.world.files.MAX_MAP_BYTES); "
                    f"{what} are small JSON files")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise error(f"{path}: not UTF-8 text ({e.reason} at byte {e.start}); {what} are JSON files") from None


def _parse_int(text: str) -> int:
    """A JSON integer, refused when no float holds it (a 400-digit number)."""
    if len(text.lstrip("-")) > MAX_INT_DIGITS:
        raise ValueError(f"the integer {text[:12]}... has {len(text.lstrip('-'))} digits; a number in a "
                         f"JSON file of quadsim's has at most {MAX_INT_DIGITS}")
    return int(text)


def _reject_constant(token: str, what: str = "maps"):
    raise ValueError(f"'{token}' is not a finite number; JSON {what} need finite numbers")
