"""The map file, declared once (the MEAM 620 flightsim / RotorPy schema and quadsim's shapes):
pydantic models whose JSON Schema `quadsim schema map` prints, and the check of a decoded map
into a World.

The models say what each key is: type, length, bounds, unit and default. world_from_dict adds
what one value cannot say about another: every block a box (checked for all blocks at once),
blocks inside the bounds (a warning), a resolution and a margin that the bounds can hold, start
and goal in free space, unique shape names, and mesh files that are closed surfaces inside the
map's folder. Every problem is one MapError naming the file, the field and the fix; a key the
declaration does not know is kept (World.extras) and warned about, with the closest known key.
"""

import math
import os
import warnings
from pathlib import Path
from typing import Annotated, Any, Literal, Optional, Union

import numpy as np
from annotated_types import Len
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, TypeAdapter, field_validator
from pydantic.functional_validators import AfterValidator
from typing_extensions import NotRequired, TypedDict

from quadsim.errors import MapError
from quadsim.world import shapes as sh
from quadsim.world.fields import (Box, Extents, Number, Text, described, did_you_mean, first_disordered, num, validated,
                                  vec)
from quadsim.world.model import DEFAULT_COLOR, DEFAULT_MARGIN, DEFAULT_RESOLUTION, MAX_VOXELS, World

# Set to 1 to let maps name mesh files outside their own folder (what --allow-outside-files does).
ALLOW_OUTSIDE_FILES_ENV = "QUADSIM_ALLOW_OUTSIDE_FILES"
# Geom names the scene gives other things; a shape may not take them.
RESERVED_NAMES = {"floor", "start_marker", "goal_marker"}

Point = vec(3, "m", "a point, world frame")
Length = num("m", "a length", gt=0)
Color = Annotated[tuple[Annotated[Number, Field(ge=0, le=1)], ...], Len(3, 4),
                  described("1", "RGB values in [0, 1]; the alpha of an RGBA (flightsim writes one) is ignored",
                            noun="RGB values")]


def _per_axis(value):
    """A single number stands for the same value on every axis."""
    return [value] * 3 if isinstance(value, (int, float)) and not isinstance(value, bool) else value


_Positive = Annotated[Number, Field(gt=0)]
PerAxis = Annotated[tuple[_Positive, ...], Len(3, 3), BeforeValidator(
    _per_axis, json_schema_input_type=Union[_Positive, Annotated[list[_Positive], Len(3, 3)]])]


def _direction(v: tuple) -> tuple:
    norm = math.hypot(*v)
    if not (norm > 0 and math.isfinite(norm)):
        raise ValueError(f"must be a non-zero direction [x, y, z], got [{', '.join(f'{x:g}' for x in v)}]")
    return tuple(x / norm for x in v)


def _quaternion(q: tuple) -> tuple:
    if not math.hypot(*q) > 0:
        raise ValueError(f"must be a non-zero quaternion [w, x, y, z], got [{', '.join(f'{x:g}' for x in q)}]")
    return q


Direction = Annotated[tuple[Number, ...], Len(3, 3), AfterValidator(_direction),
                      described("1", "a direction [x, y, z], world frame, any non-zero length")]


class Bounds(TypedDict):
    """The box the vehicle flies in."""

    extents: Extents


class Block(TypedDict):
    """An axis-aligned box obstacle."""

    extents: Box  # each min below its max: checked for every block at once (first_disordered)
    color: NotRequired[Color]


class _Shape(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)

    name: Optional[Annotated[Text, Field(pattern="^[^/]+$", description="a non-empty string without '/'")]] = Field(
        None, description="unique among the map's obstacles (default: the type and the index, sphere_3)")
    color: Color = tuple(DEFAULT_COLOR)


class Cylinder(_Shape):
    """A solid cylinder."""

    type: Literal["cylinder"]
    center: Point
    radius: Length
    height: num("m", "length along the axis", gt=0)
    axis: Direction = (0.0, 0.0, 1.0)


class Sphere(_Shape):
    """A solid ball."""

    type: Literal["sphere"]
    center: Point
    radius: Length


class Capsule(_Shape):
    """The points within `radius` of the segment from `from` to `to`."""

    type: Literal["capsule"]
    from_: Point = Field(alias="from")
    to: Point
    radius: Length

    @field_validator("to")
    @classmethod
    def _two_points(cls, to, info):
        if to == info.data.get("from_"):
            raise ValueError(f"is the same point as 'from' {list(to)}; use a sphere, or move one end")
        return to


class Hoop(_Shape):
    """A torus: a tube of diameter `thickness` around the circle of `radius` (to the tube's centre
    line) about `center`, in the plane normal to `normal`."""

    type: Literal["hoop"]
    center: Point
    radius: num("m", "from the centre to the tube's centre line", gt=0)
    thickness: num("m", "the tube's diameter, less than twice the radius", gt=0)
    normal: Direction

    @field_validator("thickness")
    @classmethod
    def _has_a_hole(cls, thickness, info):
        radius = info.data.get("radius")
        if radius is not None and thickness >= 2 * radius:
            raise ValueError(f"is {thickness:g} m, which leaves no hole in a hoop of radius {radius:g} m (the "
                             f"tube's diameter must be less than {2 * radius:g})")
        return thickness


class MeshShape(_Shape):
    """A closed triangle mesh from an STL or OBJ file, placed by position, orientation and scale."""

    type: Literal["mesh"]
    file: Annotated[Text, Field(min_length=1, description="STL or OBJ file, relative to the map's folder and "
                                                         "inside it (unless outside files are allowed)")]
    position: Point = (0.0, 0.0, 0.0)
    orientation: Annotated[tuple[Number, ...], Len(4, 4), AfterValidator(_quaternion),
                           described("1", "a rotation quaternion [w, x, y, z], any non-zero length")] = \
        (1.0, 0.0, 0.0, 0.0)
    scale: Annotated[PerAxis, described("1", "a factor, or one per axis [sx, sy, sz]")] = (1.0, 1.0, 1.0)


Shape = Annotated[Union[Cylinder, Sphere, Capsule, Hoop, MeshShape], Field(discriminator="type")]


class Drone(BaseModel):
    """One vehicle of a swarm (quadsim.world.swarm gives it its meaning)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: Annotated[Text, Field(min_length=1, description="unique among the drones")]
    start: Point
    goal: Point
    profile: Optional[Union[Text, dict[str, Any]]] = Field(
        None, description="a shipped profile's name, a profile file, or a profile object (default: the flight's)")
    controller: Optional[Text] = Field(None, description="a controller spec: a built-in, FILE.py:Class or "
                                                          "module:Class (default: the flight's)")


_PEER = "kept in World.extras, not used by quadsim (a key that flightsim, RotorPy or quadsim's own maps carry)"


class MapFile(BaseModel):
    """A quadsim map: an axis-aligned world of blocks and shapes, with its start, goal and
    planning grid. Extents are [xmin, xmax, ymin, ymax, zmin, zmax] in metres, world frame, z up."""

    model_config = ConfigDict(extra="allow", frozen=True, populate_by_name=True, title="quadsim map",
                              # A key beyond these is accepted with a warning: the schema, which an
                              # editor checks, does not accept it, so a map that passes it loads quietly.
                              json_schema_extra={"additionalProperties": False})

    schema_: Optional[Text] = Field(None, alias="$schema", description="URL or path of this JSON Schema (from "
                                    "`quadsim schema map`), for an editor to check and complete the map")
    bounds: Bounds = Field(examples=[{"extents": [0, 5, 0, 5, 0, 3]}],
                           description="the box the vehicle flies in; leaving it ends the flight")
    blocks: list[Block] = Field([], description="axis-aligned box obstacles")
    shapes: list[Shape] = Field([], description="other obstacles: cylinders, spheres, capsules, hoops, meshes")
    start: Optional[Point] = Field(None, description="where the vehicle starts hovering (RotorPy worlds have none: "
                                                     "give --start)")
    goal: Optional[Point] = Field(None, description="where the flight ends (RotorPy worlds have none: give --goal)")
    resolution: Annotated[PerAxis, described("m", "voxel size of the planner's grid, or one per axis")] = \
        (DEFAULT_RESOLUTION,) * 3
    margin: num("m", "distance the planner keeps from every obstacle and from the bounds", ge=0) = DEFAULT_MARGIN
    drones: Optional[list[Drone]] = Field(None, description="a swarm: one vehicle each, instead of start and goal")
    features: Any = Field(None, description=_PEER)
    expected_path_length: Any = Field(None, description=_PEER)
    timeout: Any = Field(None, description=_PEER)
    algorithms: Any = Field(None, description=_PEER)
    name: Any = Field(None, description=_PEER)
    description: Any = Field(None, description=_PEER)
    map: Any = Field(None, description=_PEER)
    comment: Any = Field(None, description=_PEER)
    source: Any = Field(None, description=_PEER)


MAP = TypeAdapter(MapFile)
KEYS = {f.alias or name for name, f in MapFile.model_fields.items()}
# The keys quadsim reads: a misspelt key is told the closest of these.
CORE_KEYS = {"bounds", "blocks", "shapes", "start", "goal", "resolution", "margin", "drones"}


class _Endpoints(TypedDict, total=False):
    start: Point
    goal: Point


_ENDPOINTS = TypeAdapter(_Endpoints)


def world_from_dict(data, source: str = "<map>", name: str = "world", *,
                    allow_outside_files: bool | None = None) -> World:
    """Validate a decoded map (a dict in the flightsim/RotorPy schema) into a World. Mesh files
    are read relative to the folder of `source` (the map file's path) and must lie inside it
    unless `allow_outside_files` (None: the QUADSIM_ALLOW_OUTSIDE_FILES environment variable, 1
    allows) says otherwise."""
    m = validated(MAP, data, source, MapError, "field")
    for key in [k for k in data if k not in KEYS]:
        warnings.warn(f"{source}: unknown key '{key}' ignored{did_you_mean(key, CORE_KEYS)}", stacklevel=2)
    bounds = _frozen(m.bounds["extents"])
    blocks = _frozen(np.array([b["extents"] for b in m.blocks], dtype=float).reshape(-1, 6))
    problem = first_disordered(blocks)
    if problem:
        raise MapError(f"{source}: field 'blocks[{problem[0]}].extents': {problem[1]}")
    _warn_outside(blocks, bounds, source)
    colors = _frozen(np.array([b.get("color", DEFAULT_COLOR)[:3] for b in m.blocks], dtype=float).reshape(-1, 3))
    if allow_outside_files is None:
        allow_outside_files = os.environ.get(ALLOW_OUTSIDE_FILES_ENV) == "1"
    shapes = _shapes(m.shapes, len(blocks), Path(source).parent, source, allow_outside_files)

    resolution = _frozen(m.resolution)
    size = bounds[1::2] - bounds[0::2]
    for axis, res, extent in zip("xyz", resolution, size):
        if res > extent:
            raise MapError(f"{source}: field 'resolution': {res:g} m on {axis} is coarser than the bounds "
                           f"({extent:g} m); use at most {extent:g}")
    if m.margin >= size.min() / 2:
        raise MapError(f"{source}: field 'margin' {m.margin:g} m leaves no free space in bounds "
                       f"{size.min():g} m across; use less than {size.min() / 2:g}")
    with np.errstate(over="ignore"):  # in floats: a fine grid may overflow int, giving inf
        voxels = float(np.prod(np.ceil(size / resolution)))
    if not voxels <= MAX_VOXELS:
        raise MapError(f"{source}: field 'resolution': {voxels:.3g} voxels would not fit in memory "
                       f"(limit {MAX_VOXELS:.0e}); use a coarser resolution")

    extras = {k: v for k, v in data.items() if k not in CORE_KEYS}
    if m.drones is not None:  # validated; their meaning is quadsim.world.swarm's
        extras["drones"] = [d.model_dump(exclude_none=True) for d in m.drones]
    world = World(bounds, blocks, colors, None, None, resolution, m.margin, name, extras, shapes)
    return with_endpoints(world, m.start, m.goal, source)


def with_endpoints(world: World, start=None, goal=None, source: str | None = None) -> World:
    """A copy of `world` with start and/or goal replaced, validated as a map's are (command-line
    overrides); `source` names them in errors (default: the world's name)."""
    source = world.name if source is None else source
    given = {k: _plain(v) for k, v in (("start", start), ("goal", goal)) if v is not None}
    points = validated(_ENDPOINTS, given, source, MapError, "field")
    ends = {k: _frozen(points[k]) if k in points else getattr(world, k) for k in ("start", "goal")}
    out = World(world.bounds, world.blocks, world.colors, ends["start"], ends["goal"], world.resolution, world.margin,
                world.name, world.extras, world.shapes)
    for key in points:
        _check_free(out, ends[key], key, source)
    return out


def _plain(value):
    """A point given in Python (a tuple, a numpy array) as the list a JSON map would hold."""
    return value.tolist() if isinstance(value, np.ndarray) else list(value) if isinstance(value, tuple) else value


def _warn_outside(blocks: np.ndarray, bounds: np.ndarray, source: str) -> None:
    """One warning for the blocks that reach outside the bounds: a part there is never flown."""
    out = np.flatnonzero(np.any((blocks[:, 0::2] < bounds[0::2]) | (blocks[:, 1::2] > bounds[1::2]), axis=1))
    if len(out):
        i, n = int(out[0]), len(out)
        warnings.warn(f"{source}: {n} block{'s reach' if n > 1 else ' reaches'} outside the bounds {_fmt(bounds)} "
                      f"(the first: 'blocks[{i}]' {_fmt(blocks[i])}); what lies outside is never flown: move "
                      f"{'them' if n > 1 else 'it'} inside or widen 'bounds'", stacklevel=3)


def _fmt(v) -> str:
    return "[" + ", ".join(f"{x:g}" for x in v) + "]"


def _check_free(world: World, p: np.ndarray, where: str, source: str) -> None:
    """A start or goal must lie inside the bounds shrunk by the margin and clear of inflated obstacles."""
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


def _frozen(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _shapes(models: list, n_blocks: int, folder: Path, source: str, allow_outside_files: bool) -> tuple:
    """The validated shapes as quadsim.world.shapes objects, each with a unique name."""
    taken = {*RESERVED_NAMES, *(f"block_{i}" for i in range(n_blocks))}
    out = []
    for i, m in enumerate(models):
        name = m.name or f"{m.type}_{i}"
        if name in taken:
            raise MapError(f"{source}: field 'shapes[{i}].name' '{name}' is already the name of another "
                           f"obstacle or of the scene's {name}; give it a unique name")
        taken.add(name)
        color = _frozen(m.color[:3])
        if isinstance(m, Cylinder):
            out.append(sh.Cylinder(name, color, _frozen(m.center), m.radius, m.height, _frozen(m.axis)))
        elif isinstance(m, Sphere):
            out.append(sh.Sphere(name, color, _frozen(m.center), m.radius))
        elif isinstance(m, Capsule):
            out.append(sh.Capsule(name, color, _frozen(m.from_), _frozen(m.to), m.radius))
        elif isinstance(m, Hoop):
            out.append(sh.Hoop(name, color, _frozen(m.center), m.radius, m.thickness, _frozen(m.normal)))
        else:
            out.append(_mesh(m, name, color, f"shapes[{i}].file", folder, source, allow_outside_files))
    return tuple(out)


def _mesh(m: MeshShape, name: str, color: np.ndarray, where: str, folder: Path, source: str,
          allow_outside_files: bool) -> sh.Mesh:
    import trimesh
    from scipy.spatial.transform import Rotation

    path = folder / m.file  # an absolute file stays absolute
    if not path.exists():
        raise MapError(f"{source}: field '{where}': no such file {path} (paths are relative to the map file)")
    real, home = path.resolve(), folder.resolve()
    if not allow_outside_files and not real.is_relative_to(home):
        raise MapError(f"{source}: field '{where}': {m.file} is {real}, outside the map's folder {home}; a map "
                       f"shared with you may not read your files: copy the mesh beside the map, or pass "
                       f"--allow-outside-files ({ALLOW_OUTSIDE_FILES_ENV}=1) if you trust the map")
    if not path.is_file():
        raise MapError(f"{source}: field '{where}': {path} is not a regular file; give an STL or OBJ file")
    try:
        mesh = trimesh.load(path, force="mesh", process=True)
    except Exception as e:  # trimesh raises many kinds for unreadable files
        raise MapError(f"{source}: field '{where}': cannot read {path} as a mesh ({e})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MapError(f"{source}: field '{where}': {path} holds no triangles")
    if not sh.is_closed(mesh):
        raise MapError(f"{source}: field '{where}': {path} is not a closed surface (watertight, "
                       f"consistently wound); the planner needs its inside: repair it (e.g. "
                       f"trimesh.repair.fill_holes) or use primitive shapes")
    scale = np.array(m.scale)
    rotation = Rotation.from_quat(m.orientation, scalar_first=True).as_matrix()
    position = _frozen(m.position)
    local = np.asarray(mesh.vertices) * scale
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if mesh.volume * np.prod(scale) < 0:  # inward-wound: flip so the winding number is +1 inside
        faces = faces[:, ::-1]
    return sh.Mesh(name, color, str(path), _frozen(local @ rotation.T + position), _frozen_int(faces),
                   _frozen(local), _frozen(rotation), position)


def _frozen_int(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.int64)
    a.setflags(write=False)
    return a
