"""Maps and profiles declared once: the JSON Schema `quadsim schema` prints is the one the loader
checks, and the doubtful inputs of the adversarial pass are decided (duplicate keys, blocks outside
the bounds, mesh files outside the map's folder, unbounded profile numbers, misspelt names), as is
the wind that did nothing."""

from __future__ import annotations

import json
import shutil
import warnings

import jsonschema
import numpy as np
import pytest
from conftest import TINY_MAP
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsim.cli import build_parser
from quadsim.cli.common import profile_from_args
from quadsim.errors import MapError, ProfileError
from quadsim.planning import occupancy
from quadsim.profiles import WIND_DRAG_SOURCE, load_profile, shipped_profiles, with_value
from quadsim.sim.experiments import step_response
from quadsim.world import load_world, shipped_maps, world_from_dict
from quadsim.world.schema import ALLOW_OUTSIDE_FILES_ENV
from quadsim.world.shapes import grid_window

ARCH = shipped_maps()[0].parent / "arch.stl"


def one_error_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "Traceback" not in err, err
    return lines[0]


@pytest.fixture
def schemas(run_cli):
    """{"map", "profile"}: a validator of what `quadsim schema KIND` prints."""
    out = {}
    for kind in ("map", "profile"):
        code, text, _ = run_cli("schema", kind)
        schema = json.loads(text)
        assert code == 0 and schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
        jsonschema.Draft202012Validator.check_schema(schema)
        out[kind] = jsonschema.Draft202012Validator(schema)
    return out


@pytest.mark.parametrize("path", shipped_maps(), ids=lambda p: p.stem)
def test_every_shipped_map_passes_the_printed_schema(schemas, path):
    schemas["map"].validate(json.loads(path.read_text()))


@pytest.mark.parametrize("path", shipped_profiles(), ids=lambda p: p.stem)
def test_every_shipped_profile_passes_the_printed_schema(schemas, path):
    schemas["profile"].validate(json.loads(path.read_text()))


def test_the_schema_says_types_units_ranges_and_defaults(schemas):
    profile = schemas["profile"].schema
    mass = profile["$defs"]["Payload"]["properties"]["mass"]
    assert (mass["unit"], mass["minimum"], mass["maximum"], mass["default"]) == ("kg", 0, 0.1, 0.0)
    assert "[kg]" in mass["description"]
    assert "aero.k_d" in profile["properties"]["sources"]["propertyNames"]["enum"]
    shipped = schemas["map"].schema
    assert shipped["properties"]["margin"]["default"] == 0.175 and shipped["properties"]["margin"]["unit"] == "m"
    assert {"bounds"} == set(shipped["required"]) and "drones" in shipped["properties"]


@pytest.mark.parametrize("bad", [
    {"bounds": {"extents": [0, 1, 0, 1]}},
    {"bounds": {"extents": [0, 1, 0, 1, 0, 1]}, "margin": -1},
    {"bounds": {"extents": [0, 1, 0, 1, 0, 1]}, "resolution": [0.1, 0.1]},
    {"bounds": {"extents": [0, 1, 0, 1, 0, 1]}, "blocks": [{"extents": [0, 1, 0, 1, 0, 1], "color": [2, 0, 0]}]},
    {"bounds": {"extents": [0, 1, 0, 1, 0, 1]}, "shapes": [{"type": "sphere", "center": [0, 0, 0]}]},
    {"bounds": {"extents": [0, 1, 0, 1, 0, 1]}, "shapes": [{"type": "torus"}]},
    {"bounds": {"extents": [0, 1, 0, 1, 0, 1]}, "drones": [{"name": "cf1", "start": [0, 0, 0]}]},
])
def test_what_the_schema_refuses_the_loader_refuses(schemas, bad):
    assert not schemas["map"].is_valid(bad)
    with pytest.raises(MapError):
        world_from_dict(bad, "bad.json")


def test_a_map_naming_its_schema_checks_without_a_warning(tmp_path, run_cli, schemas):
    path = tmp_path / "m.json"
    path.write_text(json.dumps({"$schema": "map.schema.json", **TINY_MAP}))
    code, out, err = run_cli("check", path)
    assert code == 0 and err == "" and "blocks      3" in out
    # A key the schema does not know is a warning (kept in World.extras) and fails the schema.
    path.write_text(json.dumps({**TINY_MAP, "marign": 0.2}))
    code, _, err = run_cli("check", path)
    assert code == 0 and "unknown key 'marign' ignored (did you mean 'margin'?)" in err
    assert not schemas["map"].is_valid(json.loads(path.read_text()))


@pytest.mark.parametrize("what", ["map", "profile"])
def test_a_key_written_twice_is_refused_naming_it(tmp_path, run_cli, what):
    path = tmp_path / "twice.json"
    if what == "map":
        path.write_text('{"bounds": {"extents": [0, 4, 0, 3, 0, 2]}, "margin": 0.1,\n'
                        ' "bounds": {"extents": [0, 9, 0, 9, 0, 9]}}')
        code, _, err = run_cli("check", path)
    else:
        path.write_text('{"payload": {"mass": 0.01, "mass": 0.02}}')
        code, _, err = run_cli("profiles", path)
    assert code == 2
    assert f"{path}: the key '{'bounds' if what == 'map' else 'mass'}' appears twice" in one_error_line(err)


def test_blocks_outside_the_bounds_warn_once_with_the_count_and_the_first(tmp_path, run_cli):
    data = {**TINY_MAP, "blocks": [*TINY_MAP["blocks"], {"extents": [3.9, 4.5, 0, 1, 0, 1]},
                                   {"extents": [10, 11, 10, 11, 0, 1]}]}
    path = tmp_path / "out.json"
    path.write_text(json.dumps(data))
    code, _, err = run_cli("check", path)
    assert code == 0
    [line] = err.strip().splitlines()
    assert ("2 blocks reach outside the bounds [0, 4, 0, 3, 0, 2] (the first: 'blocks[3]' [3.9, 4.5, 0, 1, 0, 1])"
            in line)
    with pytest.warns(UserWarning, match="2 blocks reach outside"):
        assert np.array_equal(load_world(path).blocks[4], [10, 11, 10, 11, 0, 1])  # kept: a warning, not an error


def _map_with_mesh(folder, file) -> str:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "m.json"
    arch = json.loads((ARCH.parent / "arch.json").read_text())
    path.write_text(json.dumps({**arch, "shapes": [{**arch["shapes"][0], "file": str(file)}]}))
    return path


@pytest.mark.parametrize("how", ["parent", "absolute", "link"])
def test_a_mesh_outside_the_maps_folder_is_refused_unless_allowed(tmp_path, run_cli, monkeypatch, how):
    shutil.copy(ARCH, tmp_path / "arch.stl")
    if how == "link":
        (tmp_path / "maps").mkdir()
        (tmp_path / "maps" / "gate.stl").symlink_to(tmp_path / "arch.stl")
    file = {"parent": "../arch.stl", "absolute": tmp_path / "arch.stl", "link": "gate.stl"}[how]
    path = _map_with_mesh(tmp_path / "maps", file)
    code, _, err = run_cli("check", path)
    assert code == 2
    line = one_error_line(err)
    assert f"field 'shapes[0].file': {file} is {tmp_path / 'arch.stl'}, outside the map's folder" in line
    assert "--allow-outside-files" in line
    code, _, err = run_cli("compile", path, "-o", tmp_path / "scene.xml")  # not built into a shared scene
    assert code == 2 and not (tmp_path / "scene.xml").exists()
    code, out, err = run_cli("check", path, "--allow-outside-files")
    assert code == 0 and "shapes      1 mesh" in out, err
    monkeypatch.setenv(ALLOW_OUTSIDE_FILES_ENV, "1")
    assert load_world(path).shapes[0].type == "mesh"


def test_a_mesh_in_the_maps_folder_or_linked_within_it_loads(tmp_path):
    (tmp_path / "meshes").mkdir()
    shutil.copy(ARCH, tmp_path / "meshes" / "arch.stl")
    (tmp_path / "gate.stl").symlink_to(tmp_path / "meshes" / "arch.stl")
    for file in ("meshes/arch.stl", "gate.stl", tmp_path / "meshes" / "arch.stl", "meshes/../gate.stl"):
        assert load_world(_map_with_mesh(tmp_path, file)).shapes[0].type == "mesh"
    assert load_world("arch").shapes[0].type == "mesh"  # the shipped map and its mesh


@pytest.mark.parametrize("layer, says", [
    ({"goal_tolerance": 1e9}, "key 'goal_tolerance' must be <= 5 m, got 1e+09"),
    ({"wind": {"steady": [1e308, 0, 0]}}, r"key 'wind.steady' must be in [-30, 30] m/s, got [1e+308, 0, 0]"),
    ({"wind": {"gusts": {"rate": 1e9}}}, "key 'wind.gusts.rate' must be <= 10 1/s, got 1e+09"),
    ({"payload": {"mass": 1e300}}, "key 'payload.mass' must be <= 0.1 kg, got 1e+300"),
    ({"mocap": {"rate": 1e9}}, "key 'mocap.rate' must be <= 10000 Hz, got 1e+09"),
    ({"aero": {"body_drag": [0, -1, 0]}}, "key 'aero.body_drag' must be in [0, 1] N/(m/s)^2, got [0, -1, 0]"),
])
def test_a_profiles_physical_numbers_are_bounded(tmp_path, run_cli, layer, says):
    path = tmp_path / "p.json"
    path.write_text(json.dumps(layer))
    code, _, err = run_cli("profiles", path)
    assert code == 2 and one_error_line(err) == f"error: {path}: {says}"


@pytest.mark.parametrize("command, says, closest", [
    (("fly", "mapp1"), "mapp1: no such file or shipped map (shipped maps: arch, ", "map1"),
    (("fly", "map1", "--profile", "labb"), "labb: no such file or shipped profile (shipped profiles: ideal, lab, ",
     "lab"),
])
def test_a_misspelt_shipped_name_gets_the_closest(run_cli, command, says, closest):
    code, out, err = run_cli(*command)
    line = one_error_line(err)
    assert code == 2 and out == "" and says in line and line.endswith(f"; did you mean '{closest}'?")


def test_wind_alone_brings_rotor_drag_unless_the_profile_says_otherwise(recwarn):
    windy = load_profile({"wind": {"steady": [3, 0, 0]}})
    assert windy.aero.rotor_drag and windy.aero.k_d == 1.0251e-6 and windy.aero.k_z == 7.553e-7  # RotorPy's
    assert windy.sources["aero.rotor_drag"] == WIND_DRAG_SOURCE
    assert not [w for w in recwarn if "changes nothing" in str(w.message)]
    assert not load_profile({"wind": {"steady": [3, 0, 0]}, "aero": {"body_drag": [0.01, 0.01, 0.01]}}).aero.rotor_drag
    with pytest.warns(UserWarning, match="changes nothing"):
        assert not load_profile({"wind": {"steady": [3, 0, 0]}}, {"aero": {"rotor_drag": False}}).aero.rotor_drag
    assert not load_profile("ideal").aero.rotor_drag and not load_profile({"payload": {"mass": 0.001}}).aero.rotor_drag
    assert load_profile("lab", {"wind": {"steady": [0, 2, 0]}}).aero.ground_effect  # lab's aero kept
    # Varying the wind of a still, drag-free profile brings drag at every value, 0 included.
    assert all(with_value(load_profile(), "wind.steady.1", v).aero.rotor_drag for v in (0.0, 2.0))
    explicit = load_profile({"wind": {"steady": [1, 0, 0]}, "aero": {"rotor_drag": False}})
    assert not with_value(explicit, "wind.steady.0", 2.0).aero.rotor_drag


def test_the_wind_shortcut_and_inline_json_are_profile_layers():
    parser = build_parser(["fly"])
    args = parser.parse_args(["fly", "map1", "--profile", "lab", "--profile", '{"payload": {"mass": 0.002}}',
                              "--wind", "0", "2.5", "0"])
    profile = profile_from_args(args)
    assert profile.wind.steady == (0.0, 2.5, 0.0) and profile.payload.mass == 0.002
    assert profile.architecture == "offboard" and profile.names[0] == "lab" and len(profile.names) == 3
    assert profile_from_args(parser.parse_args(["fly", "map1", "--wind", "1", "0", "0"])).aero.rotor_drag


@pytest.mark.parametrize("spec, says", [('{"wind": ', "inline profile: invalid JSON at line 1, column 10"),
                                        ('{"wnd": {}}', "unknown key 'wnd' (did you mean 'wind'?)")])
def test_bad_inline_json_is_one_line_before_any_flight(run_cli, spec, says):
    code, out, err = run_cli("fly", "map1", "--profile", spec)
    assert code == 2 and out == "" and says in one_error_line(err)


def test_the_wind_acts_through_the_drag_it_brings():
    """A 2 m/s side wind pushes a hovering vehicle off its line when the profile gets drag by the
    rule; with drag explicitly off it flies as in still air."""
    def off_line(profile) -> float:
        flight, _ = step_response("x", 0.3, 1.5, profile=profile)
        return float(np.abs(flight.log.position[:, 1]).max())

    still = off_line(None)
    assert off_line({"wind": {"steady": [0, 2, 0]}}) > still + 0.005
    with pytest.warns(UserWarning, match="changes nothing"):
        no_drag = off_line({"wind": {"steady": [0, 2, 0]}, "aero": {"rotor_drag": False}})
    assert no_drag == pytest.approx(still, abs=1e-6)


def test_a_swarms_drones_are_declared_and_kept_for_the_swarm(tmp_path, run_cli):
    drones = [{"name": "cf1", "start": [0.5, 0.5, 1], "goal": [3.5, 2.5, 1], "profile": "lab"},
              {"name": "cf2", "start": [0.5, 2.5, 1], "goal": [3.5, 0.5, 1], "controller": "pid",
               "profile": {"wind": {"steady": [1, 0, 0]}}}]
    path = tmp_path / "swarm.json"
    path.write_text(json.dumps({**TINY_MAP, "drones": drones}))
    code, _, err = run_cli("check", path)
    assert code == 0 and err == ""
    kept = load_world(path).extras["drones"]
    assert [d["name"] for d in kept] == ["cf1", "cf2"] and kept[0]["start"] == (0.5, 0.5, 1.0)
    assert kept[1]["profile"] == {"wind": {"steady": [1, 0, 0]}} and "controller" not in kept[0]
    path.write_text(json.dumps({**TINY_MAP, "drones": [{**drones[0], "gaol": [1, 1, 1]}]}))
    code, _, err = run_cli("check", path)
    assert code == 2 and "unknown field 'drones[0].gaol' (did you mean 'drones[0].goal'?)" in one_error_line(err)


@settings(max_examples=30, deadline=None)
@given(st.sampled_from(["bounds", "blocks", "shapes", "start", "goal", "resolution", "margin", "drones"]),
       st.one_of(st.text(max_size=3), st.booleans(), st.lists(st.integers(), max_size=7),
                 st.dictionaries(st.sampled_from(["extents", "type", "x"]), st.integers(), max_size=2)))
def test_a_wrong_value_of_any_key_is_one_line_naming_the_key(key, value):
    data = {**TINY_MAP, key: value}
    try:
        world_from_dict(data, "m.json")
    except MapError as e:
        text = str(e)
        assert text.startswith("m.json: ") and "\n" not in text and f"'{key}" in text


def _occupancy_block_by_block(world):
    """The obvious rasterisation: each block's window of voxel centres, one block at a time."""
    res, margin = world.resolution, world.margin
    shape = world.grid_shape()
    axes = [world.lower[a] + (np.arange(shape[a]) + 0.5) * res[a] for a in range(3)]
    out = np.zeros(shape, dtype=bool)
    for block in world.blocks:
        sl = grid_window(axes, block[0::2] - margin, block[1::2] + margin)
        if sl is not None:
            d2 = [np.maximum(np.maximum(block[2 * a] - axes[a][sl[a]], axes[a][sl[a]] - block[2 * a + 1]), 0.0) ** 2
                  for a in range(3)]
            out[sl] |= d2[0][:, None, None] + d2[1][None, :, None] + d2[2][None, None, :] <= margin * margin
    return out, axes


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 300), st.sampled_from([0.0, 0.05, 0.2]),
       st.sampled_from([1, 7, 1 << 21]))
def test_blocks_marked_together_equal_blocks_marked_one_by_one(seed, n, margin, chunk):
    """Blocks grouped by window shape (and cut into chunks) mark exactly the voxels the per-block
    loop marks, bit for bit, blocks reaching outside the bounds and thin ones between centres included."""
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-1, 5, (n, 3))
    boxes = np.stack([lo, lo + rng.uniform(0.001, 2.0, (n, 3))], axis=2).reshape(n, 6)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # blocks outside the bounds
        world = world_from_dict({"bounds": {"extents": [0, 4, 0, 4, 0, 4]}, "margin": margin, "resolution": 0.15,
                                 "blocks": [{"extents": b.tolist()} for b in boxes]})
    expected, axes = _occupancy_block_by_block(world)
    got = np.zeros_like(expected)
    saved, occupancy._BLOCK_CHUNK = occupancy._BLOCK_CHUNK, chunk
    try:
        occupancy._mark_blocks(got, axes, world.blocks, margin)
    finally:
        occupancy._BLOCK_CHUNK = saved
    assert np.array_equal(got, expected)


def test_only_1_in_the_environment_allows_outside_files_and_the_argument_wins(tmp_path, monkeypatch):
    shutil.copy(ARCH, tmp_path / "arch.stl")
    path = _map_with_mesh(tmp_path / "maps", "../arch.stl")
    monkeypatch.setenv(ALLOW_OUTSIDE_FILES_ENV, "yes")
    with pytest.raises(MapError, match="outside the map's folder"):
        load_world(path)
    assert load_world(path, allow_outside_files=True).shapes[0].type == "mesh"
    monkeypatch.setenv(ALLOW_OUTSIDE_FILES_ENV, "1")
    with pytest.raises(MapError, match="outside the map's folder"):
        load_world(path, allow_outside_files=False)


def test_a_profile_file_may_not_name_its_names():
    with pytest.raises(ProfileError, match="unknown key 'names'"):
        load_profile({"names": ["x"]})
