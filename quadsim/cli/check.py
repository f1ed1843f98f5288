"""`quadsim check MAP`: validate a map and summarise it."""

from __future__ import annotations

import warnings
from collections import Counter

from quadsim.cli.mapfile import add_map_args, world_from_args
from quadsim.planning.occupancy import build_occupancy


def add_parser(sub) -> None:
    p = sub.add_parser("check", help="validate a map file and print a summary",
                       description="Validate a JSON map (flightsim/RotorPy schema; 'quadsim schema map' prints "
                                   "it as a JSON Schema) and print its bounds, blocks, shapes, start, goal, "
                                   "resolution, margin and the free-space fraction after inflating the blocks by "
                                   "the margin. Exit 2 on any error.")
    add_map_args(p)
    p.set_defaults(run=run)


def _fmt(v) -> str:
    return "none" if v is None else "[" + ", ".join(f"{x:g}" for x in v) + "]"


def _shape_counts(world) -> str:
    counts = Counter(s.type for s in world.shapes)
    return ", ".join(f"{n} {kind}" for kind, n in counts.items()) or "0"


def run(args) -> int:
    world = world_from_args(args)
    grid = build_occupancy(world)
    nx, ny, nz = grid.shape
    print(f"map         {args.map}")
    print(f"bounds      {_fmt(world.bounds)} m")
    print(f"blocks      {len(world.blocks)}")
    print(f"shapes      {_shape_counts(world)}")
    print(f"start       {_fmt(world.start)}")
    print(f"goal        {_fmt(world.goal)}")
    print(f"resolution  {_fmt(world.resolution)} m ({nx} x {ny} x {nz} voxels)")
    print(f"margin      {world.margin:g} m")
    print(f"free space  {grid.free_fraction:.1%} after inflation")
    if grid.free_fraction == 0:
        warnings.warn(f"{args.map}: no voxel is free after inflating the blocks by the margin; "
                      "no path can be planned (lower 'margin' or use a finer 'resolution')", stacklevel=1)
    return 0
