"""The MAP argument that several commands take, and the flag that lets a map read files outside
its folder. Light: `quadsim check` imports it without the simulator."""

from __future__ import annotations

import argparse

from quadsim.world import World, load_world
from quadsim.world.schema import ALLOW_OUTSIDE_FILES_ENV


def add_map_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("map", metavar="MAP", help="map file, or the name of a shipped map (e.g. map1)")
    p.add_argument("--allow-outside-files", action="store_true",
                   help="let the map read mesh files outside its own folder (../, absolute paths, links out of "
                        f"it), refused by default: a shared map may not read your files ({ALLOW_OUTSIDE_FILES_ENV}=1 "
                        "does the same for every command)")


def world_from_args(args) -> World:
    """The map of MAP, checked; outside files as --allow-outside-files or the environment say."""
    return load_world(args.map, allow_outside_files=args.allow_outside_files or None)
