"""Shapes beyond boxes: voxelised exactly (checked against independent point-in-shape tests),
compiled to MuJoCo, and rejected with one line when malformed."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from quadsim.errors import MapError
from quadsim.planning.occupancy import build_occupancy
from quadsim.world import world_from_dict

BOUNDS = [0.0, 4.0, 0.0, 4.0, 0.0, 4.0]
SETTINGS = settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

coord = st.floats(1.2, 2.8)
point = st.tuples(coord, coord, coord)
direction = st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: np.linalg.norm(v) > 0.2)
margin = st.floats(0.0, 0.3)
resolution = st.floats(0.08, 0.2)


def _samples(world, rng, n=2000):
    """Voxel centres, half at random in the grid and half near the shape, away from the
    bounds' inflation, and whether each is occupied."""
    grid = build_occupancy(world)
    lo, hi = world.shapes[0].bounding_box()
    pad = world.margin + grid.resolution
    near = grid.index_of(rng.uniform(lo - pad, hi + pad, (n, 3)))
    idx = np.concatenate([np.stack([rng.integers(0, s, n) for s in grid.shape], axis=1), near])
    centres = grid.center_of(idx)
    inner = np.all((centres > world.lower + world.margin) & (centres < world.upper - world.margin), axis=1)
    return centres[inner], grid.occupied[tuple(idx[inner].T)]


def _agree(world, inflated_distance, seed, tol):
    """Occupancy equals `inflated_distance(points) <= margin` except within tol of the boundary."""
    centres, occupied = _samples(world, np.random.default_rng(seed))
    d = inflated_distance(centres)
    sure = np.abs(d - world.margin) > tol
    assert sure.mean() > 0.9
    np.testing.assert_array_equal(occupied[sure], (d <= world.margin)[sure])


def _world(shape, m, res, source="<map>"):
    return world_from_dict({"bounds": {"extents": BOUNDS}, "shapes": [shape], "margin": m,
                            "resolution": res}, source)


@SETTINGS
@given(c=point, r=st.floats(0.05, 1.0), m=margin, res=resolution, seed=st.integers(0, 9))
def test_sphere_voxels_are_the_points_within_the_margin(c, r, m, res, seed):
    w = _world({"type": "sphere", "center": list(c), "radius": r}, m, res)
    _agree(w, lambda p: np.linalg.norm(p - c, axis=1) - r, seed, 1e-9)


@SETTINGS
@given(c=point, r=st.floats(0.05, 0.8), h=st.floats(0.05, 2.0), axis=direction, m=margin,
       res=resolution, seed=st.integers(0, 9))
def test_cylinder_voxels_match_a_minkowski_sum_test_in_its_own_frame(c, r, h, axis, m, res, seed):
    w = _world({"type": "cylinder", "center": list(c), "radius": r, "height": h, "axis": list(axis)}, m, res)
    rot, _ = Rotation.align_vectors([axis], [[0, 0, 1]])  # local z -> axis
    local = rot.inv().apply(np.zeros(3))

    def within(p):
        q = rot.inv().apply(p - np.array(c)) + local
        rho, z = np.hypot(q[:, 0], q[:, 1]), np.abs(q[:, 2])
        # The inflated cylinder: a fatter one, a taller one and a torus on each rim.
        inside = ((rho <= r + m) & (z <= h / 2)) | ((rho <= r) & (z <= h / 2 + m)) | \
                 (np.hypot(rho - r, z - h / 2) <= m)
        # A signed stand-in for a distance: only its side of the margin and its gap to it matter.
        gap = np.min(np.abs(np.stack([rho - r - m, z - h / 2 - m, np.hypot(rho - r, z - h / 2) - m])), axis=0)
        return np.where(inside, m - gap, m + gap)
    _agree(w, within, seed, 1e-9)


def _dense_distance(curve: np.ndarray):
    """Distance to the nearest of many points sampled along a curve."""
    tree = cKDTree(curve)
    return lambda p: tree.query(p)[0]


@SETTINGS
@given(a=point, b=point, r=st.floats(0.05, 0.5), m=margin, res=resolution, seed=st.integers(0, 9))
def test_capsule_voxels_match_a_densely_sampled_segment(a, b, r, m, res, seed):
    a, b = np.array(a), np.array(b)
    if np.array_equal(a, b):
        return
    w = _world({"type": "capsule", "from": a.tolist(), "to": b.tolist(), "radius": r}, m, res)
    segment = a + np.linspace(0, 1, 5001)[:, None] * (b - a)
    _agree(w, lambda p: _dense_distance(segment)(p) - r, seed, 1e-3)


@SETTINGS
@given(c=point, r=st.floats(0.2, 1.0), t=st.floats(0.02, 0.3), n=direction, m=margin, res=resolution,
       seed=st.integers(0, 9))
def test_hoop_voxels_match_a_densely_sampled_circle(c, r, t, n, m, res, seed):
    t = min(t, r)
    w = _world({"type": "hoop", "center": list(c), "radius": r, "thickness": t, "normal": list(n)}, m, res)
    rot, _ = Rotation.align_vectors([n], [[0, 0, 1]])
    phi = np.linspace(0, 2 * np.pi, 10000, endpoint=False)
    circle = np.array(c) + rot.apply(np.stack([r * np.cos(phi), r * np.sin(phi), 0 * phi], axis=1))
    _agree(w, lambda p: _dense_distance(circle)(p) - t / 2, seed, 1e-3)


def l_prism() -> trimesh.Trimesh:
    """An L-shaped prism, the union of boxes [0,1]x[0,0.4]x[0,0.8] and [0,0.4]x[0,1]x[0,0.8]."""
    outline = np.array([[0, 0], [1, 0], [1, 0.4], [0.4, 0.4], [0.4, 1], [0, 1]], dtype=float)
    return trimesh.creation.extrude_triangulation(outline, [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]], 0.8)


def _box_distance(p, lo, hi):
    return np.linalg.norm(np.maximum(np.maximum(lo - p, p - hi), 0.0), axis=1)


@SETTINGS
@given(pos=st.tuples(*[st.floats(1.0, 2.0)] * 3), q=st.tuples(*[st.floats(-1, 1)] * 4).filter(
    lambda q: np.linalg.norm(q) > 0.2), s=st.floats(0.5, 1.5), m=st.floats(0.02, 0.3), res=resolution,
    seed=st.integers(0, 9))
def test_mesh_voxels_match_the_union_of_boxes_it_was_built_from(tmp_path, pos, q, s, m, res, seed):
    l_prism().export(tmp_path / "l.stl")
    w = _world({"type": "mesh", "file": "l.stl", "position": list(pos), "orientation": list(q), "scale": s},
               m, res, str(tmp_path / "map.json"))
    rot = Rotation.from_quat(np.roll(q, -1))  # scipy is x, y, z, w

    def distance(p):  # unsigned (0 inside), so the margin is kept off 0
        local = rot.inv().apply(p - np.array(pos)) / s
        return s * np.minimum(_box_distance(local, np.zeros(3), np.array([1, 0.4, 0.8])),
                              _box_distance(local, np.zeros(3), np.array([0.4, 1, 0.8])))
    _agree(w, distance, seed, 1e-9)


def test_shapes_compile_to_named_geoms_and_a_hoop_to_a_ring_of_capsules(tmp_path):
    import mujoco

    from quadsim.world.scene import compile_scene, geom_obstacle

    l_prism().export(tmp_path / "l.stl")
    w = world_from_dict({"bounds": {"extents": BOUNDS}, "shapes": [
        {"type": "hoop", "name": "ring", "center": [2, 2, 2], "radius": 0.5, "thickness": 0.04, "normal": [1, 0, 0]},
        {"type": "cylinder", "center": [1, 1, 1], "radius": 0.1, "height": 1},
        {"type": "capsule", "from": [3, 3, 1], "to": [3, 3, 2], "radius": 0.1},
        {"type": "sphere", "center": [1, 3, 1], "radius": 0.2},
        {"type": "mesh", "name": "L", "file": "l.stl", "position": [2.5, 0.5, 0.1]}]}, str(tmp_path / "m.json"))
    model = compile_scene(w)
    names = [model.geom(i).name for i in range(model.ngeom)]
    ring = [i for i, n in enumerate(names) if geom_obstacle(n) == "ring"]
    assert len(ring) >= 24 and all(model.geom_type[i] == mujoco.mjtGeom.mjGEOM_CAPSULE for i in ring)
    for i in ring:  # every capsule runs along the hoop's circle
        assert abs(np.hypot(*(model.geom_pos[i][1:] - 2)) - 0.5) < 0.01
    assert {"cylinder_1", "capsule_2", "sphere_3"} <= set(names)
    pieces = [i for i, n in enumerate(names) if n.startswith("L/")]
    assert len(pieces) >= 2  # the L is not convex: decomposed
    assert all(model.geom_contype[i] == 0 and model.geom_conaffinity[i] == 1 for i in ring + pieces)


BAD = [
    ({"type": "hoop", "center": [2, 2, 2], "radius": 0, "thickness": 0.05, "normal": [1, 0, 0]},
     r"'shapes\[0\].radius' must be positive"),
    ({"type": "hoop", "center": [2, 2, 2], "radius": 0.5, "thickness": 1.0, "normal": [1, 0, 0]},
     r"'shapes\[0\].thickness' .* leaves no hole"),
    ({"type": "hoop", "center": [2, 2, 2], "radius": 0.5, "thickness": 0.05, "normal": [0, 0, 0]},
     r"'shapes\[0\].normal' must be a non-zero direction"),
    ({"type": "torus", "center": [2, 2, 2]}, r"'shapes\[0\].type' string \"torus\" is not a shape type; use one of"),
    ({"type": "cylindre", "center": [2, 2, 2]}, "did you mean 'cylinder'"),
    ({"type": "sphere", "center": [2, 2, 2], "raduis": 0.3}, r"'shapes\[0\].raduis' is not a key of a sphere \(did you mean 'radius'\?\)"),
    ({"type": "sphere", "center": [2, 2, 2]}, r"'shapes\[0\]' \(sphere\) is missing 'radius'"),
    ({"type": "capsule", "from": [1, 1, 1], "to": [1, 1, 1], "radius": 0.1}, "same point as 'from'"),
    ({"type": "mesh", "file": "nowhere.stl"}, r"'shapes\[0\].file': no such file .*nowhere.stl"),
    ({"type": "mesh", "file": "."}, r"'shapes\[0\].file': .* is a directory, not a file"),  # the map's folder
    ({"type": "sphere", "name": "floor", "center": [2, 2, 2], "radius": 0.1}, r"'shapes\[0\].name' 'floor'"),
]


@pytest.mark.parametrize("shape, message", BAD)
def test_bad_shapes_get_one_line_naming_the_file_and_field(tmp_path, run_cli, shape, message):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"bounds": {"extents": BOUNDS}, "shapes": [shape]}))
    with pytest.raises(MapError, match=message):
        world_from_dict(json.loads(path.read_text()), str(path))
    code, out, err = run_cli("check", path)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith(f"error: {path}: field 'shapes[0]")


def test_an_open_mesh_is_refused_because_its_inside_is_undefined(tmp_path, run_cli):
    open_box = trimesh.creation.box()
    open_box.update_faces(np.arange(len(open_box.faces)) > 1)  # drop one side
    open_box.export(tmp_path / "open.stl")
    path = tmp_path / "m.json"
    path.write_text(json.dumps({"bounds": {"extents": BOUNDS}, "shapes": [{"type": "mesh", "file": "open.stl"}]}))
    code, _, err = run_cli("check", path)
    assert code == 2 and "'shapes[0].file'" in err and "not a closed surface" in err and err.count("\n") == 1


def test_a_start_inside_an_inflated_shape_names_it():
    with pytest.raises(MapError, match="'start' .* inside hoop 'h' inflated by the margin"):
        world_from_dict({"bounds": {"extents": BOUNDS}, "start": [2, 2.5, 2], "shapes": [
            {"type": "hoop", "name": "h", "center": [2, 2, 2], "radius": 0.5, "thickness": 0.05, "normal": [1, 0, 0]}]})


def test_a_non_convex_mesh_without_coacd_is_one_line_naming_the_extra(tmp_path, run_cli, monkeypatch):
    from quadsim.world import decompose

    l_prism().export(tmp_path / "l.stl")
    path = tmp_path / "m.json"
    path.write_text(json.dumps({"bounds": {"extents": BOUNDS}, "shapes": [{"type": "mesh", "file": "l.stl"}]}))
    monkeypatch.setitem(__import__("sys").modules, "coacd", None)  # import coacd raises ImportError
    monkeypatch.setattr(decompose, "user_folder", lambda: tmp_path / "pieces")  # no entry cached for it
    code, out, err = run_cli("compile", path, "-o", tmp_path / "scene.xml")
    assert code == 2 and err.count("\n") == 1
    assert "mesh shape 'mesh_0' is not convex" in err and "pip install 'quadsim[meshes]'" in err
    assert not (tmp_path / "scene.xml").exists()
    code, _, err = run_cli("plan", path, "--start", 3, 3, 3, "--goal", 3.5, 3.5, 1)  # planning needs no coacd
    assert code == 0, err
