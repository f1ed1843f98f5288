"""Map validation: a decoded map (the flightsim / RotorPy schema) checked into a World.

Every problem becomes a `MapError` whose text names the file, the field and the fix; a
misspelt key gets the closest known one.
"""

from __future__ import annotations

import difflib
import json
import math
import warnings
from pathlib import Path

import numpy as np

from quadsim.errors import MapError
from quadsim.world import shapes as sh
from quadsim.world.model import DEFAULT_COLOR, DEFAULT_MARGIN, DEFAULT_RESOLUTION, MAX_VOXELS, World

KNOWN_KEYS = {"bounds", "blocks", "shapes", "start", "goal", "resolution", "margin"}
# Keys that peers (flightsim, RotorPy, our own maps) carry; accepted and kept, never used.
PEER_KEYS = {"features", "expected_path_length", "timeout", "algorithms", "name", "description",
             "map", "comment", "source"}

# The keys of each shape in the "shapes" list: required, then optional with their defaults.
SHAPE_KEYS = {
    "cylinder": (("center", "radius", "height"), {"axis": [0.0, 0.0, 1.0]}),
    "sphere": (("center", "radius"), {}),
    "capsule": (("from", "to", "radius"), {}),
    "hoop": (("center", "radius", "thickness", "normal"), {}),
    "mesh": (("file",), {"position": [0.0, 0.0, 0.0], "orientation": [1.0, 0.0, 0.0, 0.0], "scale": 1.0}),
}
SHAPE_COMMON_KEYS = ("type", "name", "color")
# Geom names the scene gives other things; a shape may not take them.
RESERVED_NAMES = {"floor", "start_marker", "goal_marker"}


def with_endpoints(world: World, start=None, goal=None) -> World:
    """A copy of `world` with start and/or goal replaced and validated (command-line overrides)."""
    s = world.start if start is None else _point(start, "start", world.name)
    g = world.goal if goal is None else _point(goal, "goal", world.name)
    w = World(world.bounds, world.blocks, world.colors, s, g, world.resolution, world.margin,
              world.name, world.extras, world.shapes)
    for key, p in (("start", s), ("goal", g)):
        if p is not None:
            _check_free(w, p, key, world.name)
    return w


def world_from_dict(data, source: str = "<map>", name: str = "world") -> World:
    """Validate a decoded map (a dict in the flightsim/RotorPy schema) into a World. Mesh files
    are read relative to the directory of `source` (the map file's path)."""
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

    shapes = _shapes(data.get("shapes", []), len(blocks), source)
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
        name=name, extras=extras, shapes=shapes,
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
                 margin, name, extras, shapes)


def did_you_mean(key: str, options) -> str:
    """' (did you mean 'X'?)' for the known key closest to a misspelt one, else ''."""
    close = difflib.get_close_matches(key, sorted(options), n=1)
    return f" (did you mean '{close[0]}'?)" if close else ""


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
    if len(world.blocks) + len(world.shapes) == 0:
        return
    d = world.obstacle_distances(p)[0]
    i = int(np.argmin(d))
    if d[i] <= world.margin:
        raise MapError(
            f"{source}: field '{where}' {p.tolist()} is inside {world.obstacle_label(i)} inflated by the "
            f"margin {world.margin:g} m (clearance {d[i]:.3f} m); move it into free space")


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    a.setflags(write=False)
    return a


def _shapes(value, n_blocks: int, source: str) -> tuple:
    """The "shapes" list: each an object with a known "type" and exactly that type's keys."""
    if not isinstance(value, list):
        raise MapError(f"{source}: field 'shapes' must be a list of {{\"type\": ...}} objects, got {_kind(value)}")
    taken = {*RESERVED_NAMES, *(f"block_{i}" for i in range(n_blocks))}
    shapes = []
    for i, obj in enumerate(value):
        where = f"shapes[{i}]"
        if not isinstance(obj, dict) or "type" not in obj:
            raise MapError(f"{source}: field '{where}' must be an object with a 'type' "
                           f"({', '.join(SHAPE_KEYS)}), got {_kind(obj)}")
        kind = obj["type"]
        if kind not in SHAPE_KEYS:
            close = difflib.get_close_matches(str(kind), list(SHAPE_KEYS), n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise MapError(f"{source}: field '{where}.type' {_kind(kind)} is not a shape type{hint}; "
                           f"use one of {', '.join(SHAPE_KEYS)}")
        required, optional = SHAPE_KEYS[kind]
        allowed = [*required, *optional, *SHAPE_COMMON_KEYS]
        for key in obj:
            if key not in allowed:
                close = difflib.get_close_matches(key, allowed, n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                raise MapError(f"{source}: field '{where}.{key}' is not a key of a {kind}{hint}; "
                               f"a {kind} takes {', '.join(allowed)}")
        for key in required:
            if key not in obj:
                raise MapError(f"{source}: field '{where}' ({kind}) is missing '{key}'; "
                               f"a {kind} needs {', '.join(required)}")
        name = obj.get("name", f"{kind}_{i}")
        if not isinstance(name, str) or not name or "/" in name:
            raise MapError(f"{source}: field '{where}.name' must be a non-empty string without '/', "
                           f"got {_kind(name)}")
        if name in taken:
            raise MapError(f"{source}: field '{where}.name' '{name}' is already the name of another "
                           f"obstacle or of the scene's {name}; give it a unique name")
        taken.add(name)
        color = _color(obj.get("color", DEFAULT_COLOR), f"{where}.color", source)
        keys = {**optional, **obj}
        shapes.append(_SHAPE_PARSERS[kind](keys, name, color, where, source))
    return tuple(shapes)


def _positive(value, where: str, source: str) -> float:
    x = _number(value, where, source)
    if x <= 0:
        raise MapError(f"{source}: field '{where}' must be positive metres, got {x:g}")
    return x


def _direction(value, where: str, source: str) -> np.ndarray:
    v = _numbers(value, 3, where, source)
    norm = float(np.linalg.norm(v))
    if not norm > 0 or not math.isfinite(norm):
        raise MapError(f"{source}: field '{where}' must be a non-zero direction [x, y, z], got {value}")
    return _frozen(v / norm)


def _cylinder(k: dict, name, color, where, source):
    return sh.Cylinder(name, color, _point(k["center"], f"{where}.center", source),
                       _positive(k["radius"], f"{where}.radius", source),
                       _positive(k["height"], f"{where}.height", source),
                       _direction(k["axis"], f"{where}.axis", source))


def _sphere(k: dict, name, color, where, source):
    return sh.Sphere(name, color, _point(k["center"], f"{where}.center", source),
                     _positive(k["radius"], f"{where}.radius", source))


def _capsule(k: dict, name, color, where, source):
    a, b = _point(k["from"], f"{where}.from", source), _point(k["to"], f"{where}.to", source)
    if np.array_equal(a, b):
        raise MapError(f"{source}: field '{where}.to' is the same point as 'from' {a.tolist()}; "
                       f"use a sphere, or move one end")
    return sh.Capsule(name, color, a, b, _positive(k["radius"], f"{where}.radius", source))


def _hoop(k: dict, name, color, where, source):
    radius = _positive(k["radius"], f"{where}.radius", source)
    thickness = _positive(k["thickness"], f"{where}.thickness", source)
    if thickness >= 2 * radius:
        raise MapError(f"{source}: field '{where}.thickness' {thickness:g} m leaves no hole in a hoop of "
                       f"radius {radius:g} m (the tube's diameter must be less than {2 * radius:g})")
    return sh.Hoop(name, color, _point(k["center"], f"{where}.center", source), radius, thickness,
                   _direction(k["normal"], f"{where}.normal", source))


def _mesh(k: dict, name, color, where, source):
    import trimesh
    from scipy.spatial.transform import Rotation

    file = k["file"]
    if not isinstance(file, str) or not file:
        raise MapError(f"{source}: field '{where}.file' must be the path of an STL or OBJ file, got {_kind(file)}")
    path = Path(file) if Path(file).is_absolute() else Path(source).parent / file
    if not path.exists():
        raise MapError(f"{source}: field '{where}.file': no such file {path} (paths are relative to the map file)")
    if not path.is_file():
        raise MapError(f"{source}: field '{where}.file': {path} is not a regular file; give an STL or OBJ file")
    try:
        mesh = trimesh.load(path, force="mesh", process=True)
    except Exception as e:  # trimesh raises many kinds for unreadable files
        raise MapError(f"{source}: field '{where}.file': cannot read {path} as a mesh ({e})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MapError(f"{source}: field '{where}.file': {path} holds no triangles")
    if not sh.is_closed(mesh):
        raise MapError(f"{source}: field '{where}.file': {path} is not a closed surface (watertight, "
                       f"consistently wound); the planner needs its inside: repair it (e.g. "
                       f"trimesh.repair.fill_holes) or use primitive shapes")
    scale = k["scale"]
    scale = np.full(3, _number(scale, f"{where}.scale", source)) if not isinstance(scale, list) \
        else _numbers(scale, 3, f"{where}.scale", source)
    if np.any(scale <= 0):
        raise MapError(f"{source}: field '{where}.scale' must be positive (a number or [sx, sy, sz]), got {k['scale']}")
    q = _numbers(k["orientation"], 4, f"{where}.orientation", source)
    if not np.linalg.norm(q) > 0:
        raise MapError(f"{source}: field '{where}.orientation' must be a non-zero quaternion [w, x, y, z], got {k['orientation']}")
    rotation = Rotation.from_quat(q, scalar_first=True).as_matrix()
    position = _point(k["position"], f"{where}.position", source)
    local = np.asarray(mesh.vertices) * scale
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if mesh.volume * np.prod(scale) < 0:  # inward-wound: flip so the winding number is +1 inside
        faces = faces[:, ::-1]
    return sh.Mesh(name, color, str(path), _frozen(local @ rotation.T + position), _frozen_int(faces),
                   _frozen(local), _frozen(rotation), position)


_SHAPE_PARSERS = {"cylinder": _cylinder, "sphere": _sphere, "capsule": _capsule, "hoop": _hoop, "mesh": _mesh}


def _frozen_int(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.int64)
    a.setflags(write=False)
    return a
