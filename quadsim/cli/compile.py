"""`quadsim compile MAP -o scene.xml`: write the MuJoCo scene of a map."""

from __future__ import annotations

from quadsim.atomic import write_atomically
from quadsim.cli.common import positive_float
from quadsim.cli.mapfile import add_map_args, world_from_args
from quadsim.world import resolve_map_path
from quadsim.world.scene import scene_xml


def add_parser(sub) -> None:
    p = sub.add_parser("compile", help="write the MJCF scene of a map",
                       description="Compile a map and the Crazyflie 2.0 into one self-contained MJCF file "
                                   "that loads in MuJoCo (python -m mujoco.viewer --mjcf scene.xml).")
    add_map_args(p)
    p.add_argument("-o", "--output", required=True, metavar="SCENE.xml", help="where to write the MJCF")
    p.add_argument("--timestep", type=positive_float, default=None, metavar="S",
                   help="physics timestep in seconds (default: the vehicle model's, 0.002)")
    p.set_defaults(run=run)


def run(args) -> int:
    world = world_from_args(args)
    xml = scene_xml(world, timestep=args.timestep)
    write_atomically(args.output, xml.encode(), inputs=[resolve_map_path(args.map)])
    print(f"wrote {args.output}: {len(world.blocks)} blocks, {len(world.shapes)} shapes, vehicle at {world.start.tolist() if world.start is not None else 'default start'}")
    return 0
