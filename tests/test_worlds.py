"""Worlds beyond boxes, end to end: generated maps, the shipped hoop tunnel and arch, flights
that end on a hoop's rim or a mesh, and the shapes in the recording."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from quadsim import QuadsimError, Simulator, Status, fly, fly_batch, load_world, world_from_dict
from quadsim.planning.minsnap import minimum_snap
from quadsim.planning.occupancy import build_occupancy
from quadsim.planning.trajectory import Setpoints
from quadsim.world import MAPS_DIR
from quadsim.world.generate import GENERATORS, generate

ROOM = {"bounds": {"extents": [0, 4, 0, 4, 0, 3]}, "margin": 0.0}
HOOP = {"type": "hoop", "name": "big_hoop", "center": [2, 2, 1.5], "radius": 0.5, "thickness": 0.05,
        "normal": [1, 0, 0]}


def arch_mesh(width=3.0, height=2.5, depth=1.5, opening=1.0, spring=1.2, sections=16) -> trimesh.Trimesh:
    """The recipe of maps/arch.stl: a width x height x depth block (m) with an opening `opening`
    wide whose sides rise to `spring` and close in a half circle; x along the tunnel, y across."""
    r, y0, y1 = opening / 2, (width - opening) / 2, (width + opening) / 2
    c = np.array([width / 2, spring])  # the arch's centre, in the (y, z) profile
    corner = np.arctan2(height - spring, width / 2)
    phi = np.unique(np.r_[np.linspace(0, np.pi, sections + 1), corner, np.pi - corner])[::-1]
    d = np.column_stack([np.cos(phi), np.sin(phi)])
    with np.errstate(divide="ignore"):  # rays from c through the arch to the outer sides and top
        t = np.minimum(np.abs(width / 2 / d[:, 0]), np.where(d[:, 1] > 0, (height - spring) / d[:, 1], np.inf))
    n = len(phi) - 1
    v = np.vstack([c + r * d, c + t[:, None] * d, [[0, 0], [y0, 0], [y1, 0], [width, 0]]])
    faces = [f for k in range(n) for f in ([k, n + 1 + k, n + 2 + k], [k, n + 2 + k, k + 1])]
    f0 = 2 * n + 2
    faces += [[f0, f0 + 1, 0], [f0, 0, n + 1], [f0 + 2, f0 + 3, 2 * n + 1], [f0 + 2, 2 * n + 1, n]]
    faces = np.array(faces)
    e1, e2 = v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]]
    clockwise = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0] < 0
    faces[clockwise] = faces[clockwise][:, ::-1]
    mesh = trimesh.creation.extrude_triangulation(v, faces, depth)
    mesh.vertices = mesh.vertices[:, [2, 0, 1]]  # (y, z, x) -> (x, y, z): cyclic, keeps the winding
    return mesh


def test_the_shipped_arch_is_the_recipe_here():
    shipped = trimesh.load(MAPS_DIR / "arch.stl")
    made = arch_mesh()
    assert shipped.is_watertight and not shipped.is_convex
    assert abs(shipped.volume - made.volume) < 1e-6
    np.testing.assert_allclose(np.sort(shipped.vertices, axis=0), np.sort(made.vertices, axis=0), atol=1e-6)


def _crash(world, a, b):
    """Fly a straight rest-to-rest minimum-snap line from a to b in 3 s, by the Simulator and
    by the batch; both must agree."""
    sim = Simulator(world)
    trajectory = minimum_snap(np.array([a, b], dtype=float), np.array([3.0]))
    one = sim.run(trajectory)
    [batch] = fly_batch([sim], [trajectory])
    assert (batch.status, batch.collided_with) == (one.status, one.collided_with)
    return one


def test_a_flight_into_a_hoops_rim_is_a_collision_with_that_hoop():
    world = world_from_dict({**ROOM, "shapes": [HOOP]})
    top = _crash(world, (0.5, 2.0, 2.0), (3.5, 2.0, 2.0))  # level with the rim's top
    assert top.status is Status.COLLISION and top.collided_with == "big_hoop", top.message
    assert "big_hoop" in top.message
    assert abs(top.end_position[0] - 2.0) < 0.1  # stopped at the hoop's plane
    through = _crash(world, (0.5, 2.0, 1.5), (3.5, 2.0, 1.5))  # through the middle
    assert through.status is Status.REACHED_GOAL, through.message


def test_a_flight_into_a_mesh_is_a_collision_with_that_mesh():
    world = world_from_dict({**ROOM, "shapes": [{"type": "mesh", "name": "gate", "file": str(MAPS_DIR / "arch.stl"),
                                                 "position": [1.5, 0.5, 0]}]}, allow_outside_files=True)
    pillar = _crash(world, (0.5, 1.0, 0.8), (3.5, 1.0, 0.8))  # the left pillar: y 0.5 .. 1.5
    assert pillar.status is Status.COLLISION and pillar.collided_with == "gate", pillar.message
    assert 1.3 < pillar.end_position[0] < 1.6
    arch = _crash(world, (0.5, 2.0, 0.8), (3.5, 2.0, 0.8))  # through the opening: y 1.5 .. 2.5
    assert arch.status is Status.REACHED_GOAL, arch.message


@pytest.mark.parametrize("speed", [1.5, 3.0])
def test_the_hoop_tunnel_is_flown_through_every_hoop(speed):
    result = fly(load_world("hoops"), speed=speed)
    assert result.flight.status is Status.REACHED_GOAL, result.flight.message
    pos = result.flight.log.position
    hoops = [s for s in result.world.shapes if s.type == "hoop"]
    assert len(hoops) == 8
    for h in hoops:
        side = (pos - h.center) @ h.normal
        [k] = np.flatnonzero(np.diff(np.sign(side)) != 0)  # crosses each hoop's plane once
        off_centre = np.linalg.norm(pos[k] - h.center - side[k] * h.normal)
        assert off_centre < h.radius - h.thickness / 2 - 0.1
    assert result.metrics.min_clearance > 0.1


def test_the_arch_map_flies_through_the_arch():
    result = fly(load_world("arch"), speed=1.5)
    assert result.flight.status is Status.REACHED_GOAL, result.flight.message
    pos = result.flight.log.position
    inside = pos[(pos[:, 0] > 3.2) & (pos[:, 0] < 4.3)]  # inside the tunnel (x 3 .. 4.5)
    assert len(inside) and np.all(np.abs(inside[:, 1] - 1.5) < 0.5) and np.all(inside[:, 2] < 1.7)


SMALL = {"forest": (5, 4, 2), "maze": (4, 4, 2), "windows": (5, 3, 2.5), "hoops": (6, 3, 3), "city": (7, 7, 3)}


def _connected(world) -> bool:
    """Start and goal in one 26-connected region of free voxels: an A*-free reachability test."""
    grid = build_occupancy(world)
    labels, _ = ndimage.label(~grid.occupied, structure=np.ones((3, 3, 3)))
    (s, g) = grid.index_of(np.stack([world.start, world.goal]))
    return labels[tuple(s)] != 0 and labels[tuple(s)] == labels[tuple(g)]


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
@pytest.mark.parametrize("kind", list(GENERATORS))
def test_generated_maps_are_deterministic_and_solvable(kind, seed):
    options = {k: v[0] for k, v in GENERATORS[kind].OPTIONS.items()}
    if kind == "hoops":
        options["hoops"] = 2
    data = generate(kind, seed, size=SMALL[kind], **options)
    assert generate(kind, seed, size=SMALL[kind], **options) == data
    world = world_from_dict(json.loads(json.dumps(data)))  # what the file holds loads as a World
    assert world.start is not None and world.goal is not None
    assert world.distance_to_obstacles(np.stack([world.start, world.goal])).min() > world.margin
    assert _connected(world)
    assert len(world.blocks) + len(world.shapes) > 0


def test_different_seeds_give_different_maps_and_options_default():
    assert generate("forest", 1, density=0.3) != generate("forest", 2, density=0.3)
    with pytest.raises(QuadsimError, match="unknown option densty; a forest takes density, radius"):
        generate("forest", 1, densty=0.3)


def test_generate_cli_writes_the_same_file_for_the_same_seed(tmp_path, run_cli):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    for out in (a, b):
        code, stdout, err = run_cli("generate", "maze", "--seed", 7, "--size", 5, 5, 2, "-o", out)
        assert code == 0, err
    assert a.read_bytes() == b.read_bytes()
    assert "quadsim generate maze --seed 7 --size 5 5 2" in json.loads(a.read_text())["description"]
    code, out, err = run_cli("plan", a)
    assert code == 0, err


@pytest.mark.parametrize("args, message", [
    (["generate", "torus", "-o", "x.json"], "invalid choice: 'torus'"),
    (["generate", "maze", "--size", 1, 1, 2, "-o", "x.json"], "fewer than 2 x 2 cells"),
    (["generate", "forest", "--size", 6, 3, 2, "--density", 4, "--radius", 0.15, 0.25, "-o", "x.json"],
     "no solvable map in 3 draws"),
    (["generate", "maze", "-o", "no/such/dir/x.json"], "does not exist"),
    (["generate", "forest", "--seed", -1, "-o", "x.json"], "expected a whole number >= 0, got '-1'"),
    (["generate", "forest", "--radius", 0.3, 0.1, "-o", "x.json"], "the smallest comes first; give --radius 0.1 0.3"),
    (["generate", "city", "--height", 4, 1, "-o", "x.json"], "the lowest comes first; give --height 1 4"),
    # Settings no draw can meet are said at once, without the advice about obstacles.
    (["generate", "forest", "--margin", 3, "-o", "x.json"], "'margin' 3 m leaves no free space"),
])
def test_generate_bad_input_is_one_error_line(tmp_path, run_cli, args, message, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr("quadsim.world.generate.MAX_ATTEMPTS", 3)
    code, out, err = run_cli(*args)
    assert code == 2 and err.startswith("error:") and err.count("\n") == 1 and message in err, err
    assert ("no solvable map" in message) == ("fewer or smaller obstacles" in err)
    assert not (tmp_path / "x.json").exists()


def test_shapes_are_drawn_in_the_recording(tmp_path):
    from rerun.chunk import RrdReader

    from quadsim import record_flight

    world = world_from_dict({**ROOM, "shapes": [HOOP, {"type": "sphere", "center": [1, 1, 1], "radius": 0.2}]})
    flight = Simulator(world).run(Setpoints(((0.5, 2.0, 2.0), (3.5, 2.0, 2.0)), 1.0))
    path = record_flight(tmp_path / "f.rrd", world, flight)
    meshes = {c.entity_path for c in RrdReader(path).stream().to_chunks()
              if any("Mesh3D" in f.name for f in c.to_record_batch().schema)}
    assert meshes == {"/world/shapes/big_hoop", "/world/shapes/sphere_1"}


def test_the_shipped_hoop_tunnel_is_written_again_by_its_command(tmp_path, run_cli):
    shipped = json.loads((MAPS_DIR / "hoops.json").read_text())
    command = shipped["description"].split("Written by: ", 1)[1].rstrip(".").split()
    assert command[:3] == ["quadsim", "generate", "hoops"]
    code, _, err = run_cli(*command[1:], "-o", tmp_path / "again.json")
    assert code == 0, err
    again = json.loads((tmp_path / "again.json").read_text())
    assert all(again[k] == shipped[k] for k in ("bounds", "blocks", "shapes", "start", "goal"))
