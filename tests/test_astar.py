"""A* against a scipy Dijkstra reference on the same 26-connected grid."""

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from quadsim.errors import PlanningError
from quadsim.planning.astar import HEURISTICS, _heuristic, astar
from quadsim.planning.occupancy import OccupancyGrid

STEPS = [d for d in itertools.product((-1, 0, 1), repeat=3) if any(d)]


def grid_of(occupied, resolution=(1.0, 1.0, 1.0)):
    return OccupancyGrid(occupied=np.asarray(occupied, dtype=bool), origin=np.zeros(3),
                         resolution=np.asarray(resolution, dtype=float), margin=0.0)


def box_free(free, idx, d) -> bool:
    """Every voxel of the step's box (idx plus any subset of d's components) is free."""
    for mask in itertools.product(*[(0, 1) if c else (0,) for c in d]):
        if not free[tuple(np.add(idx, np.multiply(mask, d)))]:
            return False
    return True


def dijkstra_cost(grid, start_vox, goal_vox, corner_cutting=True) -> float:
    """Reference: the same graph built edge by edge, solved by scipy's Dijkstra."""
    shape = grid.shape
    free = ~grid.occupied
    rows, cols, w = [], [], []
    for idx in zip(*np.nonzero(free)):
        for d in STEPS:
            n = tuple(np.add(idx, d))
            if all(0 <= n[a] < shape[a] for a in range(3)) and free[n] and (
                    corner_cutting or box_free(free, idx, d)):
                rows.append(np.ravel_multi_index(idx, shape))
                cols.append(np.ravel_multi_index(n, shape))
                w.append(float(np.linalg.norm(np.multiply(d, grid.resolution))))
    size = int(np.prod(shape))
    graph = coo_matrix((w, (rows, cols)), shape=(size, size)).tocsr()
    dist = dijkstra(graph, indices=np.ravel_multi_index(tuple(start_vox), shape))
    return float(dist[np.ravel_multi_index(tuple(goal_vox), shape)])


@st.composite
def grids(draw):
    shape = tuple(draw(st.integers(1, 7)) for _ in range(3))
    seed = draw(st.integers(0, 2**31 - 1))
    density = draw(st.sampled_from([0.0, 0.2, 0.4, 0.6]))
    resolution = draw(st.sampled_from([(1.0, 1.0, 1.0), (0.2, 0.2, 0.2), (0.1, 0.3, 0.2)]))
    rng = np.random.default_rng(seed)
    occupied = rng.random(shape) < density
    free = np.argwhere(~occupied)
    if len(free) == 0:
        occupied[0, 0, 0] = False
        free = np.array([[0, 0, 0]])
    s, g = free[rng.integers(len(free))], free[rng.integers(len(free))]
    return grid_of(occupied, resolution), s, g, rng


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(grids(), st.sampled_from(HEURISTICS), st.booleans())
def test_astar_cost_equals_dijkstra(case, heuristic, corner_cutting):
    grid, s, g, rng = case
    # Exact start/goal points anywhere inside their voxels.
    start = grid.center_of(s) + (rng.random(3) - 0.5) * 0.9 * grid.resolution
    goal = grid.center_of(g) + (rng.random(3) - 0.5) * 0.9 * grid.resolution
    reference = dijkstra_cost(grid, s, g, corner_cutting)
    if not np.isfinite(reference):
        with pytest.raises(PlanningError, match="no path from start"):
            astar(grid, start, goal, heuristic, corner_cutting)
        return
    path = astar(grid, start, goal, heuristic, corner_cutting)
    assert path.cost == pytest.approx(reference, rel=1e-9, abs=1e-12)
    # The path is a chain of free, 26-adjacent voxels whose length is the reported cost.
    steps = np.diff(path.voxels, axis=0)
    assert np.all(np.abs(steps) <= 1) and np.all(np.abs(steps).sum(axis=1) > 0)
    assert not grid.occupied[tuple(path.voxels.T)].any()
    assert np.linalg.norm(steps * grid.resolution, axis=1).sum() == pytest.approx(path.cost)
    np.testing.assert_array_equal(path.voxels[0], s)
    np.testing.assert_array_equal(path.voxels[-1], g)
    if not corner_cutting:
        free = ~grid.occupied
        assert all(box_free(free, a, b - a) for a, b in zip(path.voxels[:-1], path.voxels[1:]))


def test_corner_cutting_is_what_lets_a_path_squeeze_between_diagonal_voxels():
    occupied = np.zeros((2, 2, 1), dtype=bool)
    occupied[1, 0, 0] = occupied[0, 1, 0] = True
    grid = grid_of(occupied)
    start, goal = grid.center_of([0, 0, 0]), grid.center_of([1, 1, 0])
    assert astar(grid, start, goal, corner_cutting=True).cost == pytest.approx(np.sqrt(2))
    with pytest.raises(PlanningError):
        astar(grid, start, goal, corner_cutting=False)


def test_path_begins_at_start_ends_at_goal_through_voxel_centres():
    grid = grid_of(np.zeros((6, 5, 4)), (0.2, 0.2, 0.2))
    start, goal = np.array([0.13, 0.05, 0.11]), np.array([1.07, 0.93, 0.71])
    path = astar(grid, start, goal)
    np.testing.assert_array_equal(path.points[0], start)
    np.testing.assert_array_equal(path.points[-1], goal)
    np.testing.assert_allclose(path.points[1:-1], grid.center_of(path.voxels))


def test_start_at_its_voxel_centre_is_not_repeated():
    grid = grid_of(np.zeros((4, 4, 4)))
    path = astar(grid, np.array([0.5, 0.5, 0.5]), np.array([3.5, 3.5, 0.5]))
    assert len(path.points) == 4  # start (= centre), two more centres, goal (= centre)
    assert np.all(np.linalg.norm(np.diff(path.points, axis=0), axis=1) > 0)


def test_no_path_names_start_and_goal():
    occupied = np.zeros((5, 5, 5), dtype=bool)
    occupied[2] = True  # a wall across x
    with pytest.raises(PlanningError, match=r"no path from start \[0\.5, 0\.5, 0\.5\] to goal \[4\.5, 4\.5, 4\.5\]"):
        astar(grid_of(occupied), np.array([0.5, 0.5, 0.5]), np.array([4.5, 4.5, 4.5]))


def test_occupied_start_voxel_is_refused():
    occupied = np.zeros((3, 3, 3), dtype=bool)
    occupied[0, 0, 0] = True
    with pytest.raises(PlanningError, match="start .* occupied voxel"):
        astar(grid_of(occupied), np.array([0.5, 0.5, 0.5]), np.array([2.5, 2.5, 2.5]))


@pytest.mark.parametrize("resolution", [(0.2, 0.2, 0.2), (0.1, 0.25, 0.4)])
def test_octile_heuristic_is_the_free_space_distance(resolution):
    """On an empty grid the octile heuristic equals the optimal cost (tight and admissible)."""
    shape = (7, 5, 6)
    grid = grid_of(np.zeros(shape), resolution)
    rng = np.random.default_rng(3)
    for _ in range(10):
        s, g = rng.integers(0, shape), rng.integers(0, shape)
        h = _heuristic("octile", shape, g, np.asarray(resolution))[tuple(s)]
        assert h == pytest.approx(dijkstra_cost(grid, s, g))


def test_octile_expands_fewer_nodes_than_euclidean():
    rng = np.random.default_rng(0)
    occupied = rng.random((30, 30, 10)) < 0.2
    occupied[0, 0, 0] = occupied[-1, -1, -1] = False
    grid = grid_of(occupied, (0.1, 0.1, 0.1))
    start, goal = grid.center_of([0, 0, 0]), grid.center_of([29, 29, 9])
    octile, euclid = astar(grid, start, goal, "octile"), astar(grid, start, goal, "euclidean")
    assert octile.cost == pytest.approx(euclid.cost)
    assert octile.expansions < euclid.expansions
