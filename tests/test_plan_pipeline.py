"""plan(): contract over every configuration, safety on every shipped map, input errors."""

import numpy as np
import pytest
from conftest import TINY_MAP

from quadsim.errors import MapError, PlanningError, QuadsimError
from quadsim.planning import waypoints as prune
from quadsim.planning.astar import astar
from quadsim.planning.feasibility import DEFAULT_LIMITS, default_vehicle
from quadsim.planning.occupancy import build_occupancy
from quadsim.planning.pipeline import PLANNERS, STAGES, Plan, PlannerConfig, _free_voxels, plan
from quadsim.planning.timing import segment_durations
from quadsim.world import load_world, shipped_maps, world_from_dict

SHIPPED = shipped_maps()


@pytest.fixture
def tiny():
    return world_from_dict(TINY_MAP, name="tiny")


def half_diagonal(world) -> float:
    return 0.5 * float(np.linalg.norm(world.resolution))


def dense_positions(p: Plan, spacing: float = 0.002) -> np.ndarray:
    """Samples at most ~`spacing` m apart along the trajectory, from its own speed bound."""
    n = int(np.ceil(1.5 * p.max_speed * p.total_time / spacing)) + 2
    return p.trajectory.sample(np.linspace(0.0, p.total_time, n)).position


@pytest.mark.parametrize("name", sorted(PLANNERS))
def test_plan_contract(tiny, name):
    p = plan(tiny, speed=1.5, planner=name)
    m = len(p.segment_durations)
    assert p.planner == name
    assert p.path.shape[1] == 3 and p.waypoints.shape == (m + 1, 3)
    np.testing.assert_array_equal(p.path[0], tiny.start)
    np.testing.assert_array_equal(p.path[-1], tiny.goal)
    np.testing.assert_array_equal(p.waypoints[0], tiny.start)
    np.testing.assert_array_equal(p.waypoints[-1], tiny.goal)
    assert set(p.timings_ms) == set(STAGES) | {"total"}
    assert all(v >= 0 for v in p.timings_ms.values())
    assert p.timings_ms["total"] >= sum(p.timings_ms[s] for s in STAGES) * 0.99
    assert p.total_time == pytest.approx(p.segment_durations.sum())
    assert p.trajectory.duration == pytest.approx(p.total_time)
    np.testing.assert_allclose(p.trajectory.sample(p.trajectory.breaks).position, p.waypoints,
                               atol=1e-9)
    end = p.trajectory.sample(np.array([0.0, p.total_time]))
    np.testing.assert_allclose(end.velocity, 0, atol=1e-9)
    # Summaries: the arc length is at least the straight line, speeds are consistent.
    assert p.path_length >= np.linalg.norm(tiny.goal - tiny.start)
    assert p.path_length / p.total_time <= p.max_speed
    assert p.max_acceleration > 0
    # Waypoints lie on the A* polyline.
    assert p.astar_cost >= np.linalg.norm(tiny.goal - tiny.start) - 2 * half_diagonal(tiny)


@pytest.mark.parametrize("speed", [1.0, 3.0])
@pytest.mark.parametrize("path", SHIPPED, ids=[p.stem for p in SHIPPED])
def test_default_plan_keeps_the_margin_on_every_shipped_map(path, speed):
    world = load_world(path)
    p = plan(world, speed=speed)
    assert p.safety.clear
    pos = dense_positions(p)
    clearance = world.distance_to_obstacles(pos).min()
    assert clearance >= world.margin - half_diagonal(world), (
        f"{path.stem} at {speed} m/s comes {clearance:.4f} m from an obstacle")
    assert np.all(pos >= world.lower) and np.all(pos <= world.upper)


def test_report_configuration_is_the_reports_method(tiny):
    config = PLANNERS["report"]
    assert (config.heuristic, config.pruning, config.timing, config.alpha, config.repair) == \
        ("euclidean", "colinear+proximity", "eqn7", 1.2, False)
    p = plan(tiny, speed=2.0, planner="report")
    lengths = np.linalg.norm(np.diff(p.waypoints, axis=0), axis=1)
    np.testing.assert_allclose(p.segment_durations, np.sqrt(1.2 * lengths / 2.0))  # Eqn. 7
    assert p.repairs == 0
    # Waypoints are exactly co-linear pruning (capped) then proximity pruning of the A* path.
    grid = build_occupancy(tiny)
    u = prune.proximity(p.path, prune.colinear(p.path, config.colinear_cap),
                        config.proximity_voxels * float(np.max(grid.resolution)))
    np.testing.assert_allclose(p.waypoints, prune.at(p.path, u))


def test_default_repair_clears_a_colliding_trajectory(tiny):
    """With repair off the default pipeline's long segments may cut corners; with it on, the
    dense check is clear and the repair rounds are counted."""
    world = load_world(SHIPPED[0]) if SHIPPED else tiny
    results = {r: plan(world, 3.0, PlannerConfig(name=f"los-{r}", repair=r)) for r in (False, True)}
    assert results[True].safety.clear
    if not results[False].safety.clear:
        assert results[True].repairs > 0
        assert len(results[True].waypoints) > len(results[False].waypoints)


def test_slow_down_keeps_the_rotors_within_their_limits():
    """A 2 m drop between walls at 6 m/s asks for more than free fall unless it is slowed."""
    world = world_from_dict({"bounds": {"extents": [0, 4, 0, 1, 0, 3]},
                             "blocks": [{"extents": [1.0, 1.2, 0, 1, 0, 2.2]},
                                        {"extents": [2.8, 3.0, 0, 1, 0.8, 3]}],
                             "start": [0.4, 0.5, 2.6], "goal": [3.6, 0.5, 0.4]})
    unlimited = plan(world, 6.0, PlannerConfig(name="free", feasible=False))
    limited = plan(world, 6.0)
    t = np.linspace(0, unlimited.total_time, 5000)
    assert unlimited.trajectory.sample(t).acceleration[:, 2].min() < -9.81  # needs negative thrust
    assert not unlimited.feasibility.feasible and not unlimited.speed_capped
    assert limited.feasibility.feasible and limited.speed_capped
    assert limited.total_time > unlimited.total_time
    floor = DEFAULT_LIMITS.rotor_min_fraction * default_vehicle().thrust_max.min()
    assert limited.feasibility.peaks["rotor_thrust_min"] >= floor * 0.99
    assert limited.cap_message().startswith("the requested speed 6 m/s is beyond")


def test_colinear_cap_limits_successive_pruned_points():
    path = np.column_stack([np.arange(10.0), np.zeros(10), np.zeros(10)])
    np.testing.assert_array_equal(prune.colinear(path, cap=3), [0, 4, 8, 9])
    np.testing.assert_array_equal(prune.colinear(path, cap=100), [0, 9])
    np.testing.assert_array_equal(prune.colinear(path, cap=0), np.arange(10))


def test_proximity_merges_a_corner_group_and_keeps_the_ends():
    path = np.array([[0, 0, 0], [2, 0, 0], [2.1, 0.1, 0], [2.2, 0.2, 0], [2.2, 2, 0], [2.2, 2.05, 0]])
    u = prune.proximity(path, np.arange(6.0), distance=0.5)
    np.testing.assert_array_equal(u, [0, 2, 5])


def test_line_of_sight_shortcuts_only_through_free_voxels(tiny):
    grid = _free_voxels(build_occupancy(tiny), np.stack([tiny.start, tiny.goal]))
    path = astar(grid, tiny.start, tiny.goal).points
    u = prune.line_of_sight(path, grid)
    pts = prune.at(path, u)
    assert len(pts) < len(path)
    assert prune.segments_clear(grid, pts[:-1], pts[1:]).all()
    # Samples along each kept segment are all in free voxels (an independent check).
    s = np.linspace(0, 1, 2000)[:, None, None]
    samples = (pts[:-1][None] * (1 - s) + pts[1:][None] * s).reshape(-1, 3)
    assert not grid.is_occupied(samples).any()


def test_segments_clear_sees_a_wall():
    world = world_from_dict({"bounds": {"extents": [0, 3, 0, 1, 0, 1]},
                             "blocks": [{"extents": [1.4, 1.6, 0, 1, 0, 1]}],
                             "resolution": 0.1, "margin": 0.0})
    grid = build_occupancy(world)
    a = np.array([[0.5, 0.5, 0.5], [0.5, 0.5, 0.5]])
    b = np.array([[2.5, 0.5, 0.5], [1.2, 0.9, 0.2]])
    np.testing.assert_array_equal(prune.segments_clear(grid, a, b), [False, True])


def test_timing_eqn7_and_naive():
    w = np.array([[0, 0, 0], [1.2, 0, 0], [1.2, 4.8, 0]], dtype=float)
    np.testing.assert_allclose(segment_durations(w, 1.0, "naive"), [1.2, 4.8])
    # alpha = 1.2 s is the naive duration left unchanged; others move towards it.
    np.testing.assert_allclose(segment_durations(w, 1.0, "eqn7"), [1.2, np.sqrt(1.2 * 4.8)])


def test_start_and_goal_overrides(tiny):
    p = plan(tiny, start=[0.5, 2.5, 1.0], goal=[3.5, 0.3, 1.5])
    np.testing.assert_array_equal(p.waypoints[0], [0.5, 2.5, 1.0])
    np.testing.assert_array_equal(p.waypoints[-1], [3.5, 0.3, 1.5])
    with pytest.raises(MapError, match="'goal'.*inside block"):
        plan(tiny, goal=[1.6, 1.0, 1.0])


def test_world_without_endpoints_asks_for_them():
    world = world_from_dict({"bounds": {"extents": [0, 2, 0, 2, 0, 2]}}, name="bare")
    with pytest.raises(MapError, match=r"bare: the map has no 'start'; pass --start X Y Z"):
        plan(world)
    p = plan(world, start=[0.5, 0.5, 0.5], goal=[1.5, 1.5, 1.5])
    assert p.safety.clear


def test_same_start_and_goal_is_refused(tiny):
    with pytest.raises(MapError, match="same point"):
        plan(tiny, start=[0.5, 0.5, 1.0], goal=[0.5, 0.5, 1.0])


@pytest.mark.parametrize("speed", [0, -1.0, float("nan"), float("inf")])
def test_bad_speed_is_refused(tiny, speed):
    with pytest.raises(QuadsimError, match="speed must be a positive finite number"):
        plan(tiny, speed=speed)


def test_unknown_planner_lists_the_known_ones(tiny):
    with pytest.raises(QuadsimError, match="unknown planner 'quick'; choose one of default, fast, report"):
        plan(tiny, planner="quick")


def test_no_path_is_a_planning_error():
    world = world_from_dict({"bounds": {"extents": [0, 3, 0, 2, 0, 2]},
                             "blocks": [{"extents": [1.4, 1.6, 0, 2, 0, 2]}],
                             "start": [0.5, 1, 1], "goal": [2.5, 1, 1]})
    with pytest.raises(PlanningError, match=r"no path from start \[0\.5, 1, 1\] to goal \[2\.5, 1, 1\]"):
        plan(world)
