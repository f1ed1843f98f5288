"""The world layer: maps as data, from a JSON file to a MuJoCo scene.

It owns the map model and its distance queries (model), map files and shipped maps (files), the
map's declaration and its validation (schema, with the field types and error messages it shares
with the profiles' declaration in fields), obstacles beyond boxes (shapes), the compiled MuJoCo
scene with its Crazyflie (scene), the vehicle's parameters read from that scene (vehicle) and
map generators (generate). It imports only quadsim.errors, quadsim.atomic and quadsim.limits;
quadsim.world.generate alone also imports quadsim.planning, to keep a generated map only when
A* finds a path through it.
"""

from quadsim.world.files import MAPS_DIR, load_world, resolve_map_path, shipped_maps
from quadsim.world.model import DEFAULT_MARGIN, DEFAULT_RESOLUTION, World, require_world
from quadsim.world.schema import with_endpoints, world_from_dict

__all__ = ["DEFAULT_MARGIN", "DEFAULT_RESOLUTION", "MAPS_DIR", "World", "load_world", "require_world",
           "resolve_map_path", "shipped_maps", "with_endpoints", "world_from_dict"]
