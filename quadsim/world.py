"""Maze maps: the JSON schema of MEAM 620 flightsim / RotorPy worlds, loaded and validated.

A map is checked once, here, at the boundary; everything downstream trusts a `World`.
Every problem becomes a `MapError` whose text names the file, the field and the fix.
"""

from __future__ import annotations

import difflib
import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from quadsim.errors import MapError

DEFAULT_RESOLUTION = 0.2  # m, the report's voxel size
DEFAULT_MARGIN = 0.175  # m, the report's safety margin
DEFAULT_COLOR = [0.55, 0.55, 0.6]
# A* needs about 34 bytes a voxel (occupancy, costs, parents, open set); 1e8 voxels is ~3.4 GB.
MAX_VOXELS = 100_000_000

KNOWN_KEYS = {"bounds", "blocks", "start", "goal", "resolution", "margin"}
# Keys that peers (flightsim, RotorPy, our own maps) carry; accepted and kept, never used.
PEER_KEYS = {"features", "expected_path_length", "timeout", "algorithms", "name", "description",
             "map", "comment", "source"}

MAPS_DIR = Path(__file__).parent / "maps"


@dataclass(frozen=True, eq=False)
class World:
    """An axis-aligned box world.

    bounds: (6,) [xmin, xmax, ymin, ymax, zmin, zmax] metres.
    blocks: (N, 6) obstacle extents, same layout, metres.
    colors: (N, 3) RGB in [0, 1], one per block.
    start, goal: (3,) world-frame metres, or None (RotorPy worlds have none).
    resolution: (3,) voxel size per axis, metres.
    margin: safety distance kept from every block and from the bounds, metres.
    """

    bounds: np.ndarray
    blocks: np.ndarray
    colors: np.ndarray
    start: np.ndarray | None
    goal: np.ndarray | None
    resolution: np.ndarray
    margin: float
    name: str = "world"
    extras: dict = field(default_factory=dict)

    @property
    def lower(self) -> np.ndarray:
        return self.bounds[0::2]

    @property
    def upper(self) -> np.ndarray:
        return self.bounds[1::2]

    def grid_shape(self, resolution: np.ndarray | None = None) -> tuple[int, int, int]:
        """Voxels per axis that cover the bounds at `resolution` (default: the map's)."""
        res = self.resolution if resolution is None else np.broadcast_to(resolution, (3,))
        return tuple(int(n) for n in np.maximum(np.ceil((self.upper - self.lower) / res - 1e-9), 1))

    def with_endpoints(self, start=None, goal=None) -> "World":
        """A copy with start and/or goal replaced and validated (command-line overrides)."""
        s = self.start if start is None else _point(start, "start", self.name)
        g = self.goal if goal is None else _point(goal, "goal", self.name)
        w = World(self.bounds, self.blocks, self.colors, s, g, self.resolution, self.margin,
                  self.name, self.extras)
        for key, p in (("start", s), ("goal", g)):
            if p is not None:
                _check_free(w, p, key, self.name)
        return w

    def block_distances(self, points: np.ndarray) -> np.ndarray:
        """(N, B) Euclidean distance from each of (N, 3) points to each block (0 inside)."""
        points = np.atleast_2d(points)
        lo, hi = self.blocks[:, 0::2], self.blocks[:, 1::2]  # (B, 3)
        d = np.maximum(np.maximum(lo[None] - points[:, None], points[:, None] - hi[None]), 0.0)
        return np.sqrt((d * d).sum(-1))

    def distance_to_blocks(self, points: np.ndarray) -> np.ndarray:
        """(N,) distance from each of (N, 3) points to the nearest block, metres (inf if none)."""
        points = np.atleast_2d(points)
        if len(self.blocks) == 0:
            return np.full(len(points), np.inf)
        return self.block_distances(points).min(axis=1)


def resolve_map_path(name: str | Path) -> Path:
    """A path as given, or the name of a shipped map (`map1`, `map1.json`)."""
    return resolve_shipped(name, MAPS_DIR, "map", MapError)


def resolve_shipped(name: str | Path, folder: Path, what: str, error: type[Exception]) -> Path:
    """A path as given, or the name of a JSON file shipped in `folder`; else `error` saying
    which `what`s are shipped."""
    path = Path(name)
    if path.exists():
        return path
    shipped = folder / (path.name if path.suffix == ".json" else f"{path.name}.json")
    if path.parent == Path(".") and shipped.exists():
        return shipped
    known = ", ".join(sorted(p.stem for p in folder.glob("*.json")))
    raise error(f"{name}: no such file or shipped {what} (shipped {what}s: {known})")


def shipped_maps() -> list[Path]:
    return sorted(MAPS_DIR.glob("*.json"))


def load_world(path: str | Path) -> World:
    """Read and validate a map file; raises MapError naming the file, the field and the fix."""
    path = resolve_map_path(path)
    data = read_json_file(path, MapError, "maps", 'a map needs at least {"bounds": {"extents": [...]}}')
    return world_from_dict(data, str(path), name=path.stem)


def read_json_file(path: Path, error: type[Exception], what: str, empty_fix: str):
    """The decoded JSON of `path`; any problem (unreadable, empty, invalid, NaN or Infinity) is
    one `error` naming the file, the line and column, and for an empty file `empty_fix`."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise error(f"{path}: cannot read the file ({e})") from None
    if not text.strip():
        raise error(f"{path}: the file is empty; {empty_fix}")
    try:
        return json.loads(text, parse_constant=lambda token: _reject_constant(token, what))
    except json.JSONDecodeError as e:
        raise error(f"{path}: invalid JSON at line {e.lineno}, column {e.colno}: {e.msg}") from None
    except ValueError as e:
        raise error(f"{path}: {e}") from None


def world_from_dict(data, source: str = "<map>", name: str = "world") -> World:
    """Validate a decoded map (a dict in the flightsim/RotorPy schema) into a World."""
    if not isinstance(data, dict):
        raise MapError(f"{source}: the top level must be a JSON object, got {_kind(data)}")
    for key in data:
        if key not in KNOWN_KEYS and key not in PEER_KEYS:
            warnings.warn(f"{source}: unknown key '{key}' ignored{did_you_mean(key, KNOWN_KEYS)}", stacklevel=2)
    if "bounds" not in data:
        raise MapError(f"{source}: missing field 'bounds'; add \"bounds\": {{\"extents\": [xmin, xmax, ymin, ymax, zmin, zmax]}}")
    bounds_obj = data["bounds"]
    if not isinstance(bounds_obj, dict) or "extents" not in bounds_obj:
        raise MapError(f"{source}: field 'bounds' must be an object with 'extents', got {_kind(bounds_obj)}")
    bounds = _extents(bounds_obj["extents"], "bounds.extents", source)

    blocks_raw = data.get("blocks", [])
    if not isinstance(blocks_raw, list):
        raise MapError(f"{source}: field 'blocks' must be a list of {{\"extents\": [...]}} objects, got {_kind(blocks_raw)}")
    blocks, colors = [], []
    for i, b in enumerate(blocks_raw):
        where = f"blocks[{i}]"
        if not isinstance(b, dict) or "extents" not in b:
            raise MapError(f"{source}: field '{where}' must be an object with 'extents', got {_kind(b)}")
        blocks.append(_extents(b["extents"], f"{where}.extents", source))
        colors.append(_color(b.get("color", DEFAULT_COLOR), f"{where}.color", source))

    resolution = _resolution(data.get("resolution", DEFAULT_RESOLUTION), source)
    size = bounds[1::2] - bounds[0::2]
    for axis, res, extent in zip("xyz", resolution, size):
        if res > extent:
            raise MapError(f"{source}: field 'resolution': {res:g} m on {axis} is coarser than the bounds "
                           f"({extent:g} m); use at most {extent:g}")
    margin = _number(data.get("margin", DEFAULT_MARGIN), "margin", source)
    if margin < 0:
        raise MapError(f"{source}: field 'margin' must be >= 0 metres, got {margin}")
    if margin >= size.min() / 2:
        raise MapError(f"{source}: field 'margin' {margin:g} m leaves no free space in bounds "
                       f"{size.min():g} m across; use less than {size.min() / 2:g}")

    extras = {k: v for k, v in data.items() if k not in KNOWN_KEYS}
    world = World(
        bounds=_frozen(bounds),
        blocks=_frozen(np.array(blocks, dtype=float).reshape(-1, 6)),
        colors=_frozen(np.array(colors, dtype=float).reshape(-1, 3)),
        start=None, goal=None, resolution=_frozen(resolution), margin=margin,
        name=name, extras=extras,
    )
    with np.errstate(over="ignore"):  # in floats: a fine grid may overflow int, giving inf
        voxels = float(np.prod(np.ceil(size / resolution)))
    if not voxels <= MAX_VOXELS:
        raise MapError(
            f"{source}: field 'resolution': {voxels:.3g} voxels would not fit in memory "
            f"(limit {MAX_VOXELS:.0e}); use a coarser resolution")
    start = _point(data["start"], "start", source) if data.get("start") is not None else None
    goal = _point(data["goal"], "goal", source) if data.get("goal") is not None else None
    for key, p in (("start", start), ("goal", goal)):
        if p is not None:
            _check_free(world, p, key, source)
    return World(world.bounds, world.blocks, world.colors, start, goal, world.resolution,
                 margin, name, extras)


def did_you_mean(key: str, options) -> str:
    """' (did you mean 'X'?)' for the known key closest to a misspelt one, else ''."""
    close = difflib.get_close_matches(key, sorted(options), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _reject_constant(token: str, what: str = "maps"):
    raise ValueError(f"'{token}' is not a finite number; JSON {what} need finite numbers")


def _kind(value) -> str:
    if isinstance(value, bool):
        return f"boolean {json.dumps(value)}"
    if value is None:
        return "null"
    if isinstance(value, (int, float)):
        return f"number {value}"
    if isinstance(value, str):
        return f"string {json.dumps(value)}"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    return "an object"


def _number(value, where: str, source: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MapError(f"{source}: field '{where}' must be a number, got {_kind(value)}")
    if not math.isfinite(value):
        raise MapError(f"{source}: field '{where}' must be finite, got {value}")
    return float(value)


def _numbers(value, n: int, where: str, source: str) -> np.ndarray:
    if not isinstance(value, list) or len(value) != n:
        raise MapError(f"{source}: field '{where}' must be a list of {n} numbers, got {_kind(value)}")
    return np.array([_number(v, f"{where}[{i}]", source) for i, v in enumerate(value)])


def _extents(value, where: str, source: str) -> np.ndarray:
    e = _numbers(value, 6, where, source)
    for axis, (lo, hi) in zip("xyz", e.reshape(3, 2)):
        if lo >= hi:
            raise MapError(f"{source}: field '{where}': {axis}min {lo:g} must be less than {axis}max {hi:g}")
        if not math.isfinite(float(hi) - float(lo)):
            raise MapError(f"{source}: field '{where}': the {axis} extent {lo:g} .. {hi:g} is too large to measure")
    return e


def _color(value, where: str, source: str) -> np.ndarray:
    """RGB, or RGBA with the alpha dropped (flightsim maps carry both)."""
    n = 4 if isinstance(value, list) and len(value) == 4 else 3
    c = _numbers(value, n, where, source)[:3]
    if np.any(c < 0) or np.any(c > 1):
        raise MapError(f"{source}: field '{where}' must be RGB values in [0, 1], got {value}")
    return c


def _resolution(value, source: str) -> np.ndarray:
    res = np.full(3, _number(value, "resolution", source)) if not isinstance(value, list) \
        else _numbers(value, 3, "resolution", source)
    if np.any(res <= 0):
        raise MapError(f"{source}: field 'resolution' must be positive metres, got {value}")
    return res


def _point(value, where: str, source: str) -> np.ndarray:
    if isinstance(value, np.ndarray):
        value = value.tolist()
    return _frozen(_numbers(list(value) if isinstance(value, tuple) else value, 3, where, source))


def _check_free(world: World, p: np.ndarray, where: str, source: str) -> None:
    """A start or goal must lie inside the bounds shrunk by the margin and clear of inflated blocks."""
    lo, hi = world.lower + world.margin, world.upper - world.margin
    if np.any(p < lo) or np.any(p > hi):
        raise MapError(
            f"{source}: field '{where}' {p.tolist()} is outside the bounds shrunk by the margin "
            f"{world.margin:g} m ({lo.tolist()} to {hi.tolist()}); move it inside")
    if len(world.blocks) == 0:
        return
    d = world.block_distances(p)[0]
    i = int(np.argmin(d))
    if d[i] <= world.margin:
        raise MapError(
            f"{source}: field '{where}' {p.tolist()} is inside block {i} inflated by the margin "
            f"{world.margin:g} m (clearance {d[i]:.3f} m); move it into free space")


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    a.setflags(write=False)
    return a
