"""Map loading and validation: every bad-input class gets one line naming the file and field."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
from conftest import TINY_MAP
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsim.errors import MapError
from quadsim.planning.occupancy import build_occupancy
from quadsim.world import load_world, shipped_maps, world_from_dict
from quadsim.world.model import MAX_VOXELS

BAD_INPUTS = {
    "invalid json": ('{"bounds": {"extents": [0, 1, 0, 1, 0, 1]},\n "blocks": [}', r"line 2, column \d+"),
    "empty": ("   \n", "empty"),
    "not an object": ("[1, 2, 3]", "top level must be a JSON object"),
    "missing bounds": ('{"blocks": []}', "missing field 'bounds'"),
    "bounds not object": ('{"bounds": [0, 1, 0, 1, 0, 1]}', "'bounds' must be an object"),
    "extents five": ('{"bounds": {"extents": [0, 1, 0, 1, 0]}}', r"'bounds.extents' must be a list of 6"),
    "min >= max": ('{"bounds": {"extents": [0, 1, 2, 2, 0, 1]}}', "ymin 2 must be less than ymax 2"),
    "string": ('{"bounds": {"extents": [0, "1", 0, 1, 0, 1]}}', r"'bounds.extents\[1\]' must be a number, got string"),
    "boolean": ('{"bounds": {"extents": [0, true, 0, 1, 0, 1]}}', r"'bounds.extents\[1\]' must be a number, got boolean"),
    "nan": ('{"bounds": {"extents": [0, NaN, 0, 1, 0, 1]}}', "'NaN' is not a finite number"),
    "infinity": ('{"bounds": {"extents": [0, Infinity, 0, 1, 0, 1]}}', "'Infinity' is not a finite number"),
    "huge number": ('{"bounds": {"extents": [0, 1e999, 0, 1, 0, 1]}}', "must be finite"),
    "zero resolution": ('{"bounds": {"extents": [0, 1, 0, 1, 0, 1]}, "resolution": 0}', "'resolution' must be positive"),
    "negative resolution": ('{"bounds": {"extents": [0, 1, 0, 1, 0, 1]}, "resolution": [0.1, -0.1, 0.1]}',
                            "'resolution' must be positive"),
    "negative margin": ('{"bounds": {"extents": [0, 1, 0, 1, 0, 1]}, "margin": -0.1}', "'margin' must be >= 0"),
    "blocks not list": ('{"bounds": {"extents": [0, 1, 0, 1, 0, 1]}, "blocks": {"extents": [0, 1, 0, 1, 0, 1]}}',
                        "'blocks' must be a list"),
    "block without extents": ('{"bounds": {"extents": [0, 1, 0, 1, 0, 1]}, "blocks": [{"color": [1, 0, 0]}]}',
                              r"'blocks\[0\]' must be an object with 'extents'"),
    "malformed color": ('{"bounds": {"extents": [0, 1, 0, 1, 0, 1]}, "blocks": [{"extents": [0, 0.1, 0, 0.1, 0, 0.1], '
                        '"color": "red"}]}', r"'blocks\[0\].color' must be a list of 3"),
    "color out of range": ('{"bounds": {"extents": [0, 1, 0, 1, 0, 1]}, "blocks": [{"extents": [0, 0.1, 0, 0.1, 0, 0.1], '
                           '"color": [255, 0, 0]}]}', r"'blocks\[0\].color' must be RGB values in \[0, 1\]"),
    "start two numbers": ('{"bounds": {"extents": [0, 1, 0, 1, 0, 1]}, "start": [0.5, 0.5]}', "'start' must be a list of 3"),
    "goal string": ('{"bounds": {"extents": [0, 1, 0, 1, 0, 1]}, "goal": "home"}', "'goal' must be a list of 3"),
    "start outside": ('{"bounds": {"extents": [0, 1, 0, 1, 0, 1]}, "margin": 0.1, "start": [2, 0.5, 0.5]}',
                      "'start' .* outside the bounds"),
    "goal in inflated block": ('{"bounds": {"extents": [0, 4, 0, 4, 0, 2]}, "margin": 0.2, '
                               '"blocks": [{"extents": [1, 2, 1, 2, 0, 2]}], "goal": [2.1, 1.5, 1]}',
                               "'goal' .* inside block 0 inflated by the margin"),
    "too many voxels": ('{"bounds": {"extents": [0, 1000, 0, 1000, 0, 100]}, "resolution": 0.01}',
                        "would not fit in memory"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_map_is_one_clear_line_and_exit_2(case, tmp_path, run_cli):
    text, pattern = BAD_INPUTS[case]
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(MapError, match=pattern):
        load_world(path)
    code, out, err = run_cli("check", path)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert str(path) in lines[0]
    assert "Traceback" not in err


def test_missing_file_exit_2(run_cli, tmp_path):
    code, _, err = run_cli("check", tmp_path / "nope.json")
    assert code == 2 and "no such file" in err and len(err.strip().splitlines()) == 1


def test_unknown_key_warns_with_closest_known_key(tmp_path, run_cli):
    path = tmp_path / "typo.json"
    path.write_text(json.dumps({"bounds": {"extents": [0, 1, 0, 1, 0, 1]}, "resolutoin": 0.1}))
    with pytest.warns(UserWarning, match="unknown key 'resolutoin'.*did you mean 'resolution'"):
        load_world(path)
    code, out, err = run_cli("check", path)
    assert code == 0 and "resolutoin" in err


def test_peer_keys_accepted_silently(recwarn):
    world = world_from_dict({"bounds": {"extents": [0, 1, 0, 1, 0, 1]}, "expected_path_length": 3.0,
                             "timeout": 10, "features": {}, "algorithms": ["astar"]})
    assert not [w for w in recwarn if "unknown key" in str(w.message)]
    assert world.start is None and world.goal is None and world.extras["timeout"] == 10


def test_rotorpy_world_defaults():
    world = world_from_dict({"bounds": {"extents": [-2, 2, -2, 2, 0, 3]},
                             "blocks": [{"extents": [0, 1, 0, 1, 0, 1], "color": [1, 0, 0, 1]}]})
    assert np.allclose(world.resolution, 0.2) and math.isclose(world.margin, 0.175)
    assert np.allclose(world.colors[0], [1, 0, 0])


def test_scalar_and_vector_resolution():
    w = world_from_dict({"bounds": {"extents": [0, 1, 0, 2, 0, 3]}, "resolution": [0.1, 0.2, 0.5]})
    assert w.grid_shape() == (10, 10, 6)


def test_check_summary(tiny_map, run_cli):
    code, out, err = run_cli("check", tiny_map)
    assert code == 0, err
    assert "blocks      3" in out and "20 x 15 x 10 voxels" in out and "free space" in out


def test_shipped_map_by_name(run_cli):
    code, out, _ = run_cli("check", "map1")
    assert code == 0 and "map1" in out


def test_grid_refused_before_allocation():
    w = world_from_dict({"bounds": {"extents": [0, 10, 0, 10, 0, 10]}, "resolution": 1.0})
    with pytest.raises(MapError, match="would not fit in memory"):
        build_occupancy(w, resolution=10 / (MAX_VOXELS ** (1 / 3) * 1.1))


@pytest.mark.parametrize("path", shipped_maps(), ids=lambda p: p.stem)
def test_shipped_maps_validate(path):
    world = load_world(path)
    assert world.start is not None and world.goal is not None and len(world.blocks) + len(world.shapes) > 0
    assert "description" in world.extras


@pytest.mark.filterwarnings("ignore:.*outside the bounds")
@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 3.8), st.floats(0, 2.8), st.floats(0, 1.8),
                          st.floats(0.01, 1), st.floats(0.01, 1), st.floats(0.01, 1)), max_size=4),
       st.floats(0, 0.3), st.floats(0.05, 0.5))
def test_occupancy_matches_pointwise_distance(boxes, margin, res):
    """A voxel is occupied exactly when its centre lies within the margin of a block or the bounds."""
    blocks = [{"extents": [x, x + dx, y, y + dy, z, z + dz]} for x, y, z, dx, dy, dz in boxes]
    world = world_from_dict({"bounds": {"extents": [0, 4, 0, 3, 0, 2]}, "blocks": blocks,
                             "resolution": res, "margin": margin})
    grid = build_occupancy(world)
    idx = np.argwhere(np.ones(grid.shape, bool))
    centres = grid.center_of(idx)
    near_block = world.distance_to_blocks(centres) <= margin
    near_bounds = np.any((centres < world.lower + margin) | (centres > world.upper - margin), axis=1)
    expected = (near_block | near_bounds).reshape(grid.shape)
    # Points within 1e-9 of the margin may round either way.
    boundary = np.abs(world.distance_to_blocks(centres) - margin).reshape(grid.shape) < 1e-9
    assert np.array_equal(grid.occupied[~boundary], expected[~boundary])


def test_tiny_map_fixture_loads():
    assert len(world_from_dict(TINY_MAP).blocks) == 3


@pytest.mark.parametrize("text, pattern", [
    ('{"bounds": {"extents": [0, 5, 0, 5, 0, 3]}, "resolution": 1e-320}', "would not fit in memory"),
    ('{"bounds": {"extents": [-1e308, 1e308, 0, 5, 0, 3]}}', "too large to measure"),
    ('{"bounds": {"extents": [0, 5, 0, 5, 0, 3]}, "resolution": [0.2, 0.2, 1e308]}', "coarser than the bounds"),
    ('{"bounds": {"extents": [0, 5, 0, 5, 0, 3]}, "margin": 100}', "leaves no free space"),
])
def test_extreme_grids_and_margins_are_refused(text, pattern, tmp_path, run_cli):
    path = tmp_path / "extreme.json"
    path.write_text(text)
    code, _, err = run_cli("check", path)
    assert code == 2 and re.search(pattern, err) and len(err.strip().splitlines()) == 1, err


def test_check_warns_when_nothing_is_free(tmp_path, run_cli):
    path = tmp_path / "full.json"
    path.write_text(json.dumps({"bounds": {"extents": [0, 1, 0, 1, 0, 1]},
                                "blocks": [{"extents": [0, 1, 0, 1, 0, 1]}]}))
    code, out, err = run_cli("check", path)
    assert code == 0 and "free space  0.0%" in out and "no voxel is free" in err


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(65, 400), st.sampled_from([1, 7, 300, 2000]))
def test_nearest_block_distance_equals_the_minimum_over_every_block(seed, blocks, points):
    """The pruned search over many blocks (runs of points) gives the brute-force minimum, bit for
    bit, for scattered and for trajectory-like (ordered, local) points."""
    rng = np.random.default_rng(seed)
    lo = rng.uniform(0, 20, (blocks, 3))
    boxes = np.stack([lo, lo + rng.uniform(0.05, 2.0, (blocks, 3))], axis=2).reshape(blocks, 6)
    world = world_from_dict({"bounds": {"extents": [-1, 23, -1, 23, -1, 23]}, "blocks": [{"extents": b.tolist()} for b in boxes]})
    walk = np.cumsum(rng.normal(0, 0.05, (points, 3)), axis=0) + rng.uniform(0, 20, 3)
    for p in (rng.uniform(-1, 23, (points, 3)), walk):
        assert np.array_equal(world.distance_to_blocks(p), world.block_distances(p).min(axis=1))
        assert np.array_equal(world.distance_to_obstacles(p), world.obstacle_distances(p).min(axis=1))
