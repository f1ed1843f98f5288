"""`plan()`: World -> occupancy -> A* -> pruning -> timing -> minimum snap -> safety -> Plan.

`PLANNERS` names the configurations: "report" is the report's method exactly (Euclidean
A*, co-linear + proximity pruning, Eqn. 7 timing, no repair); "default" goes past it where
the report says it fell short (octile A* without corner cutting, line-of-sight pruning, the
same Eqn. 7 timing, insertion repair until the dense check is clear, and a time stretch that
keeps the demanded descent within what a quadrotor can do).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from quadsim.errors import MapError, QuadsimError
from quadsim.planning import waypoints as prune
from quadsim.planning.astar import HEURISTICS, astar
from quadsim.planning.minsnap import MinSnapTrajectory, minimum_snap
from quadsim.planning.occupancy import OccupancyGrid, build_occupancy
from quadsim.planning.safety import MAX_REPAIR_ROUNDS, SafetyReport, check, repair
from quadsim.planning.timing import METHODS, REPORT_ALPHA, descent_stretch, segment_durations
from quadsim.world import World

PRUNERS = ("colinear+proximity", "line_of_sight")
STAGES = ("occupancy", "astar", "prune", "timing", "minsnap", "safety", "feasibility")
GRAVITY = 9.81  # m/s^2
# Samples per second of trajectory for the Plan's speed/acceleration/length summaries.
_SUMMARY_RATE = 1000.0


@dataclass(frozen=True)
class PlannerConfig:
    """A planner configuration.

    heuristic: A* heuristic, "octile" or "euclidean" (same path cost, different effort).
    corner_cutting: A* may take diagonal steps past an occupied voxel's edge or corner
        (plain 26-connectivity, the report's); off, the path keeps a gap a smooth trajectory
        can use, which the repair needs to converge.
    pruning: "colinear+proximity" (the report's) or "line_of_sight".
    colinear_cap: most successive co-linear points dropped (report's manual parameter).
    proximity_voxels: proximity pruning merges points closer than this many largest voxel
        edges (1.75, just over sqrt(3), merges neighbouring voxels in any direction).
    timing: "naive" (L / v) or "eqn7" (sqrt(alpha L / v)); alpha in seconds.
    repair: insert waypoints until the dense collision check is clear.
    max_descent_g: the largest downward acceleration the trajectory may demand, in g; all
        durations are stretched alike until it holds (None: no limit). At 1 the vehicle
        would free-fall with zero thrust; 0.8 keeps a fifth of hover thrust to steer with.
    """

    name: str
    heuristic: str = "octile"
    corner_cutting: bool = False
    pruning: str = "line_of_sight"
    colinear_cap: int = 3
    proximity_voxels: float = 1.75
    timing: str = "eqn7"
    alpha: float = REPORT_ALPHA
    repair: bool = True
    max_repair_rounds: int = MAX_REPAIR_ROUNDS
    max_descent_g: float | None = 0.8

    def __post_init__(self):
        for field, value, allowed in (("heuristic", self.heuristic, HEURISTICS),
                                      ("pruning", self.pruning, PRUNERS),
                                      ("timing", self.timing, METHODS)):
            if value not in allowed:
                raise ValueError(f"PlannerConfig.{field} must be one of {allowed}, got {value!r}")


PLANNERS: dict[str, PlannerConfig] = {
    "default": PlannerConfig(name="default"),
    "report": PlannerConfig(name="report", heuristic="euclidean", corner_cutting=True,
                            pruning="colinear+proximity", timing="eqn7", repair=False,
                            max_descent_g=None),
}


@dataclass(frozen=True, eq=False)
class Plan:
    """The planner's output.

    path: (K, 3) m, the A* path: start, voxel centres, goal.
    waypoints: (m + 1, 3) m, what the trajectory passes through.
    segment_durations: (m,) s.
    trajectory: the minimum-snap trajectory (Trajectory protocol).
    safety: the dense collision check of `trajectory` against the inflated grid.
    repairs: repair rounds run (0 if none were needed or the planner does not repair).
    time_stretch: factor (>= 1) applied to every duration for the descent limit.
    astar_cost: m, length of the A* voxel-centre chain (what A* minimised).
    timings_ms: wall time of each stage in STAGES, plus "total"; "safety" includes repairs.
    planner: the configuration's name.
    """

    path: np.ndarray
    waypoints: np.ndarray
    segment_durations: np.ndarray
    trajectory: MinSnapTrajectory
    safety: SafetyReport
    repairs: int
    time_stretch: float
    astar_cost: float
    timings_ms: dict[str, float]
    planner: str

    @property
    def total_time(self) -> float:
        """s, the trajectory's duration."""
        return self.trajectory.duration

    @property
    def path_length(self) -> float:
        """m, the arc length of the trajectory (what is flown), not of the waypoint polyline."""
        return self._summary[0]

    @property
    def max_speed(self) -> float:
        """m/s, the largest speed along the trajectory."""
        return self._summary[1]

    @property
    def max_acceleration(self) -> float:
        """m/s^2, the largest acceleration magnitude along the trajectory (gravity excluded)."""
        return self._summary[2]

    @cached_property
    def _summary(self) -> tuple[float, float, float]:
        n = max(int(math.ceil(self.total_time * _SUMMARY_RATE)), 100 * self.trajectory.pieces) + 1
        t = np.linspace(0.0, self.total_time, n)
        s = self.trajectory.sample(t)
        speed = np.linalg.norm(s.velocity, axis=1)
        length = float(np.sum(0.5 * (speed[1:] + speed[:-1]) * np.diff(t)))
        return length, float(speed.max()), float(np.linalg.norm(s.acceleration, axis=1).max())


def plan(world: World, speed: float = 1.5, planner: str | PlannerConfig = "default",
         start=None, goal=None) -> Plan:
    """Plan a collision-free minimum-snap trajectory from start to goal.

    speed: m/s, the report's v_avg: naive durations are L_i / speed, before any Eqn. 7 scaling
        (which slows short segments and speeds up long ones, so the flown mean speed differs).
    planner: a name in PLANNERS or a PlannerConfig.
    start, goal: (3,) m overriding the world's (validated like the map's own).
    Raises MapError for bad input and PlanningError when no path or no clear trajectory exists.
    """
    t_begin = time.perf_counter()
    config = _config(planner)
    if isinstance(speed, bool) or not isinstance(speed, (int, float)) \
            or not math.isfinite(speed) or speed <= 0:
        raise QuadsimError(f"speed must be a positive finite number of m/s, got {speed!r}")
    if start is not None or goal is not None:
        world = world.with_endpoints(start, goal)
    for name, p in (("start", world.start), ("goal", world.goal)):
        if p is None:
            raise MapError(f"{world.name}: the map has no '{name}'; pass --{name} X Y Z "
                           f"(or {name}= to plan())")
    if np.array_equal(world.start, world.goal):
        raise MapError(f"{world.name}: start and goal are the same point "
                       f"{world.start.tolist()}; nothing to plan")
    timings: dict[str, float] = {}
    clock = _Clock(timings)

    grid = _free_voxels(build_occupancy(world), np.stack([world.start, world.goal]))
    clock.lap("occupancy")
    found = astar(grid, world.start, world.goal, config.heuristic, config.corner_cutting)
    path = found.points
    clock.lap("astar")
    if config.pruning == "line_of_sight":
        u = prune.line_of_sight(path, grid)
    else:
        u = prune.colinear(path, config.colinear_cap)
        u = prune.proximity(path, u, config.proximity_voxels * float(np.max(grid.resolution)))
    clock.lap("prune")

    def timed(points: np.ndarray) -> np.ndarray:
        return segment_durations(points, speed, config.timing, config.alpha)

    points = prune.at(path, u)
    durations = timed(points)
    clock.lap("timing")
    trajectory = minimum_snap(points, durations)
    clock.lap("minsnap")
    report = check(trajectory, grid)
    rounds = 0
    if config.repair and not report.clear:
        u, trajectory, report, rounds = repair(
            path, u, trajectory, report, grid,
            lambda w: minimum_snap(w, timed(w)), config.max_repair_rounds)
    clock.lap("safety")
    stretch = 1.0
    if config.max_descent_g is not None:
        stretch = descent_stretch(trajectory, config.max_descent_g * GRAVITY)
        if stretch > 1.0:
            trajectory = minimum_snap(trajectory.waypoints, trajectory.durations * stretch)
    clock.lap("feasibility")
    timings["total"] = (time.perf_counter() - t_begin) * 1e3
    return Plan(path=path, waypoints=trajectory.waypoints,
                segment_durations=trajectory.durations, trajectory=trajectory, safety=report,
                repairs=rounds, time_stretch=stretch, astar_cost=found.cost, timings_ms=timings, planner=config.name)


def _config(planner: str | PlannerConfig) -> PlannerConfig:
    if isinstance(planner, PlannerConfig):
        return planner
    if planner not in PLANNERS:
        raise QuadsimError(f"unknown planner {planner!r}; choose one of {', '.join(PLANNERS)}")
    return PLANNERS[planner]


def _free_voxels(grid: OccupancyGrid, points: np.ndarray) -> OccupancyGrid:
    """The grid with the voxels holding `points` ((N, 3) m) marked free.

    The start and goal are validated to be more than the margin from every block, but their
    voxels' centres may not be (a point can sit up to half a voxel diagonal from its centre);
    freeing those two voxels lets the path begin and end at the exact points.
    """
    occupied = grid.occupied.copy()
    idx = grid.index_of(points)
    occupied[idx[:, 0], idx[:, 1], idx[:, 2]] = False
    return OccupancyGrid(occupied=occupied, origin=grid.origin, resolution=grid.resolution,
                         margin=grid.margin)


class _Clock:
    """Records the milliseconds since the previous lap under a stage name."""

    def __init__(self, timings: dict[str, float]):
        self.timings, self.last = timings, time.perf_counter()

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self.timings[stage] = (now - self.last) * 1e3
        self.last = now
