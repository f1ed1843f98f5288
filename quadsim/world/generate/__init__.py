"""Map generators: `generate(kind, seed, **options)` -> a map dict in the map format.

Every generator is a function `(rng, size, **options) -> dict` of bounds, blocks, shapes, start
and goal, and says first how many obstacles (or cells) it would draw, `draws(size, **options)`:
a map past MAX_GENERATED_OBSTACLES, or whose planner grid would pass MAX_VOXELS, is refused
before anything is drawn. `generate` draws it from `numpy.random.default_rng(seed)` (the same seed gives the same
map), validates it as a World, and keeps it only if A* finds a path on the planner's own grid
(the default planner's connectivity, at the map's resolution and margin); otherwise it draws
again from the same stream, up to MAX_ATTEMPTS times. Start and goal sit at voxel centres, so a
free start or goal point is a free voxel.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from quadsim.errors import MapError, PlanningError, QuadsimError
from quadsim.limits import MAX_GENERATED_OBSTACLES, MAX_VOXELS, check_count
from quadsim.planning.astar import astar
from quadsim.planning.occupancy import build_occupancy
from quadsim.planning.pipeline import PLANNERS
from quadsim.world import DEFAULT_MARGIN, DEFAULT_RESOLUTION, World, world_from_dict
from quadsim.world.generate import city, forest, hoops, maze, windows

MAX_ATTEMPTS = 25
RANGE_WORDS = ("smallest and largest", "lowest and highest")  # an option's help that makes it a (low, high) pair
DECIMALS = 4  # coordinates are written to 0.1 mm

# kind -> its module: KIND, DESCRIPTION, DEFAULT_SIZE (m), OPTIONS {name: (default, help)},
# draws(size, **options) -> obstacles or cells it draws, and
# build(rng, size, margin, **options) -> map dict (its bounds may trim `size` to whole cells).
GENERATORS = {m.KIND: m for m in (forest, maze, windows, hoops, city)}


def generate(kind: str, seed: int, size=None, resolution: float = DEFAULT_RESOLUTION,
             margin: float = DEFAULT_MARGIN, **options) -> dict:
    """A solvable map of `kind` from `seed`. size: (3,) m of the bounds (default the kind's);
    options: the kind's (see its OPTIONS; the rest take their defaults). Raises QuadsimError
    for an unknown kind or option, or when MAX_ATTEMPTS draws all fail."""
    if kind not in GENERATORS:
        raise QuadsimError(f"unknown map kind '{kind}'; choose one of {', '.join(GENERATORS)}")
    module = GENERATORS[kind]
    unknown = sorted(set(options) - set(module.OPTIONS))
    if unknown:
        raise QuadsimError(f"generate {kind}: unknown option {', '.join(unknown)}; "
                           f"a {kind} takes {', '.join(module.OPTIONS)}")
    options = {**{name: default for name, (default, _) in module.OPTIONS.items()}, **options}
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise QuadsimError(f"generate {kind}: the seed is a whole number >= 0, got {seed!r}")
    for name, (default, text) in module.OPTIONS.items():
        if text.startswith(RANGE_WORDS) and options[name][0] > options[name][1]:
            low, high = options[name]
            raise QuadsimError(f"generate {kind}: --{name} {low:g} {high:g}: the {text.split(' and ')[0]} comes "
                               f"first; give --{name} {high:g} {low:g}")
    size = np.asarray(module.DEFAULT_SIZE if size is None else size, dtype=float)
    _check_cost(kind, seed, size, resolution, margin, options)
    rng = np.random.default_rng(seed)
    last = ""
    for _ in range(MAX_ATTEMPTS):
        data = _rounded(module.build(rng, size, margin=margin, **options))
        data.update(resolution=resolution, margin=margin)
        upper = np.asarray(data["bounds"]["extents"][1::2])
        data["start"], data["goal"] = (_voxel_centre(data[k], upper, resolution).tolist() for k in ("start", "goal"))
        if data["start"] == data["goal"]:
            raise QuadsimError(f"generate {kind}: --size {' '.join(f'{v:g}' for v in size)} puts the start and the "
                               "goal in one voxel; give a larger size")
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                world = world_from_dict(data, f"generated {kind} map", name=f"{kind}_{seed}")
            if has_path(world):
                return {"name": f"{kind}_{seed}", "description": _command(kind, seed, size, resolution, margin, options),
                        **data}
            last = "no path from start to goal"
        except (MapError, PlanningError) as e:
            if not _fails_for_obstacles(data, kind):  # the settings, not this draw: every draw fails
                raise QuadsimError(f"generate {kind}: {e}") from None
            last = str(e)
    raise QuadsimError(f"generate {kind} --seed {seed}: no solvable map in {MAX_ATTEMPTS} draws "
                       f"(last: {last}); use fewer or smaller obstacles")


def _check_cost(kind: str, seed: int, size: np.ndarray, resolution: float, margin: float, options: dict) -> None:
    """LimitError before any draw when the map would hold more than MAX_GENERATED_OBSTACLES
    obstacles, or its planner grid more than MAX_VOXELS voxels."""
    command = _command(kind, seed, size, resolution, margin, options)
    voxels = math.prod(float(s) / resolution for s in size)
    check_count(voxels, MAX_VOXELS, f"{command}: its planner grid", "voxels", "MAX_VOXELS")
    check_count(GENERATORS[kind].draws(size, **options), MAX_GENERATED_OBSTACLES, command, "obstacles",
                "MAX_GENERATED_OBSTACLES")


def _fails_for_obstacles(data: dict, kind: str) -> bool:
    """Whether the draw `data` becomes a valid map without its obstacles (so its error came
    from where they fell, and another draw may pass)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            world_from_dict({**data, "blocks": [], "shapes": []}, f"generated {kind} map")
    except (MapError, PlanningError):
        return False
    return True


def has_path(world: World) -> bool:
    """A* with the default planner's connectivity finds a path on the world's own grid."""
    config = PLANNERS["default"]
    try:
        astar(build_occupancy(world), world.start, world.goal, config.heuristic, config.corner_cutting)
    except PlanningError:
        return False
    return True


def _command(kind: str, seed: int, size, resolution: float, margin: float, options: dict) -> str:
    """The `quadsim generate` command line that writes this map again."""
    def text(v):
        return " ".join(f"{x:g}" for x in v) if isinstance(v, (list, tuple, np.ndarray)) else f"{v:g}"
    flags = {"size": size, "resolution": resolution, "margin": margin, **options}
    return f"quadsim generate {kind} --seed {seed} " + " ".join(
        (f"--{k}" if v else f"--no-{k}") if isinstance(v, bool) else f"--{k} {text(v)}" for k, v in flags.items())


def _voxel_centre(p, upper: np.ndarray, resolution: float) -> np.ndarray:
    """The centre of the voxel holding `p` (generated bounds run from the origin to `upper`)."""
    idx = np.clip(np.floor(np.asarray(p) / resolution), 0, np.ceil(upper / resolution - 1e-9) - 1)
    return np.round((idx + 0.5) * resolution, DECIMALS)


def _rounded(obj):
    if isinstance(obj, dict):
        return {k: _rounded(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [_rounded(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return round(float(obj), DECIMALS)
    if isinstance(obj, np.integer):
        return int(obj)
    return obj

