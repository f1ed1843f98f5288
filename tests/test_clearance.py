"""Clearance certificates against a brute-force distance computation on random trajectories."""

from __future__ import annotations

import numpy as np
import pytest

from quadsim.planning.clearance import certify, distance_to_map, speed_bounds
from quadsim.planning.minsnap import minimum_snap
from quadsim.world import world_from_dict


def _random_world(rng):
    blocks = []
    for _ in range(6):
        lo = rng.uniform([0, 0, 0], [4, 4, 2])
        blocks.append({"extents": [lo[0], lo[0] + rng.uniform(0.1, 1), lo[1], lo[1] + rng.uniform(0.1, 1),
                                   lo[2], lo[2] + rng.uniform(0.1, 1)]})
    return world_from_dict({"bounds": {"extents": [0, 5, 0, 5, 0, 3]}, "blocks": blocks}, "random")


def _brute_distance(world, points):
    """Nearest point of each block by clamping, and the bounds' faces one by one."""
    best = np.full(len(points), np.inf)
    for b in world.blocks:
        nearest = np.clip(points, b[0::2], b[1::2])
        best = np.minimum(best, np.linalg.norm(points - nearest, axis=1))
    for axis in range(3):
        best = np.minimum(best, points[:, axis] - world.lower[axis])
        best = np.minimum(best, world.upper[axis] - points[:, axis])
    return best


@pytest.mark.parametrize("seed", range(8))
def test_certificate_is_a_lower_bound_and_tight(seed):
    rng = np.random.default_rng(seed)
    world = _random_world(rng)
    waypoints = rng.uniform([0.3, 0.3, 0.3], [4.7, 4.7, 2.7], size=(rng.integers(2, 7), 3))
    traj = minimum_snap(waypoints, rng.uniform(0.3, 2.0, size=len(waypoints) - 1))
    t = np.linspace(0, traj.duration, 200_001)
    p = traj.evaluate(t)[:, :3]
    brute = _brute_distance(world, p)
    np.testing.assert_allclose(distance_to_map(world, p), brute, atol=1e-12)
    cert = certify(traj, world, required=0.0, tolerance=0.01)
    assert cert.lower_bound <= brute.min() + 1e-12
    assert cert.lower_bound >= brute.min() - 2 * 0.01  # slack at most the tolerance (+ brute's own)
    # The speed bound really bounds the speed.
    speed = np.linalg.norm(traj.evaluate(t, 1)[:, :3], axis=1)
    piece = np.clip(np.searchsorted(traj.breaks, t, side="right") - 1, 0, traj.pieces - 1)
    assert np.all(speed <= speed_bounds(traj)[piece] + 1e-9)


def test_certificate_names_the_pieces_that_come_too_near():
    world = world_from_dict({"bounds": {"extents": [0, 4, 0, 2, 0, 2]},
                             "blocks": [{"extents": [1.9, 2.1, 0, 0.95, 0, 2]}]}, "wall")
    traj = minimum_snap(np.array([[0.5, 1, 1], [2, 1.05, 1], [3.5, 1, 1]]), np.array([1.0, 1.0]))
    cert = certify(traj, world, required=0.175)
    assert not cert.clear and 0.0 < cert.lower_bound < 0.1
    assert set(cert.pieces.tolist()) <= {0, 1} and cert.first.point[0] == pytest.approx(2.0, abs=0.2)
    assert certify(traj, world, required=0.05).clear


def test_a_start_just_outside_the_margin_lowers_what_is_required():
    """A start validated at 0.18 m from a wall (margin 0.175 m) can only be certified to 0.17 m
    there, and the default plan flies from it."""
    import quadsim

    world = quadsim.load_world("map1")
    p = quadsim.plan(world, 2.0, start=[0.18, 0.6, 1.0])
    assert p.clearance.required == pytest.approx(0.18 - 0.01)
    assert p.clearance.clear
    far = certify(p.trajectory, world, required=world.margin)
    assert not far.clear and far.lower_bound < world.margin
