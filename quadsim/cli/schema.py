"""`quadsim schema map|profile`: print the JSON Schema of a map or profile file."""

from __future__ import annotations

import json

from quadsim.cli import EXIT_OK
from quadsim.world.fields import json_schema


def add_parser(sub) -> None:
    p = sub.add_parser("schema", help="print the JSON Schema of a map or profile file",
                       description="Print the JSON Schema (draft 2020-12) that map or profile files follow: every "
                                   "key with its type, unit, range and default, as quadsim checks them. Save it "
                                   "and name it in a file's \"$schema\" (e.g. quadsim schema map > "
                                   "map.schema.json, then \"$schema\": \"map.schema.json\") for an editor to "
                                   "check and complete the file.")
    p.add_argument("kind", choices=("map", "profile"), help="which file's schema")
    p.set_defaults(run=run)


def run(args) -> int:
    if args.kind == "map":
        from quadsim.world.schema import MAP as declaration
    else:
        from quadsim.profiles.schema import PROFILE as declaration
    print(json.dumps(json_schema(declaration), indent=2))
    return EXIT_OK
