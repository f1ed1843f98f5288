"""`quadsim generate KIND --seed N -o map.json [options]`: write a generated, solvable map."""

from __future__ import annotations

import argparse
import json

from quadsim.atomic import FileKind, write_atomically
from quadsim.cli.common import add_force_arg, positive_float, seed_number, whole_number, writable_arg
from quadsim.errors import QuadsimError
from quadsim.world import DEFAULT_MARGIN, DEFAULT_RESOLUTION
from quadsim.world.files import MAX_MAP_BYTES


def _is_map(head: bytes) -> bool:
    """Whether a file's bytes are a map's JSON: an object with bounds (what load_world needs)."""
    try:
        data = json.loads(head)
    except ValueError:  # not JSON, not UTF-8, or longer than a map may be
        return False
    return isinstance(data, dict) and "bounds" in data


MAP = FileKind("a map (a JSON object with bounds)", owns=_is_map, probe=MAX_MAP_BYTES)  # what -o replaces


def add_parser(sub) -> None:
    from quadsim.world.generate import GENERATORS, MAX_ATTEMPTS, RANGE_WORDS

    p = sub.add_parser("generate", help="write a generated map (forest, maze, windows, hoops, city)",
                       description="Generate a map from a seed (the same seed gives the same map) and write it "
                                   "as JSON. Every map written has a start and a goal in free space and a path "
                                   f"between them on the planner's grid (checked with A*; up to {MAX_ATTEMPTS} "
                                   "draws). Run 'quadsim generate KIND --help' for a kind's options.")
    kinds = p.add_subparsers(dest="kind", metavar="KIND", required=True)
    for kind, module in GENERATORS.items():
        k = kinds.add_parser(kind, help=module.DESCRIPTION, description=module.DESCRIPTION)
        k.add_argument("--seed", type=seed_number, default=0, metavar="N", help="random seed, a whole number >= 0 (default 0)")
        k.add_argument("-o", "--output", required=True, metavar="MAP.json", help="where to write the map")
        k.add_argument("--size", type=positive_float, nargs=3, metavar=("X", "Y", "Z"),
                       default=module.DEFAULT_SIZE, help="bounds in m (default %(default)s)")
        k.add_argument("--resolution", type=positive_float, default=DEFAULT_RESOLUTION, metavar="M",
                       help="voxel size of the map, m (default %(default)s)")
        k.add_argument("--margin", type=positive_float, default=DEFAULT_MARGIN, metavar="M",
                       help="safety margin of the map, m (default %(default)s)")
        for name, (default, text) in module.OPTIONS.items():
            flag = f"--{name}"
            if isinstance(default, tuple):
                k.add_argument(flag, type=positive_float, nargs=len(default), default=default,
                               metavar=("MIN", "MAX") if text.startswith(RANGE_WORDS) else None,
                               help=f"{text} (default {' '.join(map(str, default))})")
            elif isinstance(default, bool):
                k.add_argument(flag, action=argparse.BooleanOptionalAction, default=default,
                               help=f"{text} (default {'on' if default else 'off'})")
            elif isinstance(default, int):
                k.add_argument(flag, type=whole_number, default=default, metavar="N", help=f"{text} (default {default})")
            else:
                k.add_argument(flag, type=positive_float, default=default, metavar="X",
                               help=f"{text} (default {default})")
        add_force_arg(k, "-o")
        k.set_defaults(run=run, options=list(module.OPTIONS))


def run(args) -> int:
    from quadsim.world.generate import generate

    if args.output.endswith("/"):
        raise QuadsimError(f"--output {args.output}: give a file name, not a directory")
    writable_arg(args.output, "--output", kind=MAP, force=args.force)  # before the draws
    options = {name: getattr(args, name) for name in args.options}
    data = generate(args.kind, args.seed, size=args.size, resolution=args.resolution,
                    margin=args.margin, **options)
    write_atomically(args.output, (json.dumps(data, indent=1) + "\n").encode(), kind=MAP, force=args.force)
    print(f"wrote {args.output}: {args.kind} seed {args.seed}, {len(data.get('blocks', []))} blocks, "
          f"{len(data.get('shapes', []))} shapes, start {data['start']}, goal {data['goal']}")
    return 0
