"""`plan()`: World -> occupancy -> A* -> pruning -> timing -> minimum snap -> safety ->
feasibility -> Plan.

`PLANNERS` names the configurations: "report" is the report's method exactly (Euclidean
A*, co-linear + proximity pruning, Eqn. 7 timing, no repair, no limits); "default" goes past it
where the report says it fell short: octile A* without corner cutting on a grid inflated beyond
the margin where the map allows it, line-of-sight pruning, Eqn. 7 timing, insertion repair until
the clearance certificate holds the margin (`clearance.py`), and a slow-down until the rotor
thrusts, tilt and body rates are within the vehicle's limits (`feasibility.py`, `allocation.py`);
"fast" is default with minimum-time durations instead of Eqn. 7 (`allocation.minimum_time`), its
speed the requested mean speed. A user planner (`plugin.py`) may replace A* and pruning.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy import ndimage

from quadsim.errors import MapError, PlanningError, QuadsimError
from quadsim.limits import check_flight_time, check_speed
from quadsim.planning import waypoints as prune
from quadsim.planning.allocation import minimum_time, retimed, slow_to_feasible, split_durations
from quadsim.planning.astar import HEURISTICS, astar
from quadsim.planning.clearance import ClearanceCertificate, certify
from quadsim.planning.feasibility import (DEFAULT_LIMITS, FAST_LIMITS, Feasibility, FeasibilityLimits, assess,
                                          default_vehicle)
from quadsim.planning.minsnap import MinSnapTrajectory, minimum_snap
from quadsim.planning.occupancy import OccupancyGrid, build_occupancy
from quadsim.planning.plugin import is_spec, load_planner, user_waypoints_or_trajectory
from quadsim.planning.polynomial import PiecewisePolynomial
from quadsim.planning.robust import TrackingProfile
from quadsim.planning.safety import MAX_REPAIR_ROUNDS, SafetyReport, check, repair
from quadsim.planning.timing import METHODS, REPORT_ALPHA, segment_durations
from quadsim.planning.trajectory import Trajectory
from quadsim.world import World, require_world, with_endpoints

PRUNERS = ("colinear+proximity", "line_of_sight")
ALLOCATIONS = ("request", "minimum_time")
STAGES = ("occupancy", "astar", "prune", "timing", "minsnap", "safety", "feasibility")
_SEARCH_REPAIR_ROUNDS = 3  # insertion rounds the minimum-time search may spend on one candidate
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
    repair: insert waypoints until the trajectory is clear (certified, or the dense check).
    certified: A* on a grid inflated beyond the margin (by the first of `extra_inflation`, in
        half voxel diagonals, that still connects start and goal, else not: at 1, every point of
        a free voxel is more than the margin from every block, so repairs converge), and repair
        until the clearance certificate holds the margin; off, the dense grid check decides.
    feasible: slow the trajectory until `limits` hold (per segment, then uniformly); off, the
        plan is reported against the limits but flown as timed.
    allocation: "request" (durations from `timing` at the requested speed) or "minimum_time"
        (the shortest feasible durations, then slowed uniformly to the requested mean speed).
    limits: rotor headroom, tilt and body-rate limits of the feasibility check.
    tracking: a TrackingProfile measured on earlier flights (planning/robust.py): its mean error
        grows the margin, and segments that pass where tracking was worse get more time (the
        "request" allocation; "minimum_time" takes only the margin). None: neither.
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
    certified: bool = True
    feasible: bool = True
    allocation: str = "request"
    limits: FeasibilityLimits = DEFAULT_LIMITS
    extra_inflation: tuple[float, ...] = (1.0, 0.5)
    tracking: TrackingProfile | None = None

    def __post_init__(self):
        for field, value, allowed in (("heuristic", self.heuristic, HEURISTICS),
                                      ("pruning", self.pruning, PRUNERS),
                                      ("timing", self.timing, METHODS),
                                      ("allocation", self.allocation, ALLOCATIONS)):
            if value not in allowed:
                raise ValueError(f"PlannerConfig.{field} must be one of {allowed}, got {value!r}")


PLANNERS: dict[str, PlannerConfig] = {
    "default": PlannerConfig(name="default"),
    "fast": PlannerConfig(name="fast", allocation="minimum_time", extra_inflation=(), limits=FAST_LIMITS),
    "report": PlannerConfig(name="report", heuristic="euclidean", corner_cutting=True,
                            pruning="colinear+proximity", timing="eqn7", repair=False,
                            certified=False, feasible=False),
}


@dataclass(frozen=True, eq=False)
class Plan:
    """The planner's output.

    path: (K, 3) m, the A* path: start, voxel centres, goal (a user planner's waypoints).
    waypoints: (m + 1, 3) m, what the trajectory passes through.
    segment_durations: (m,) s.
    trajectory: the minimum-snap trajectory (Trajectory protocol; a user planner's own object).
    safety: the check the planner applied: for "report", the dense collision check against the
        inflated grid (a SafetyReport); for the others, `clearance`. None for a trajectory that
        is not piecewise polynomial.
    clearance: the certified clearance from the map's blocks and bounds (None likewise).
    feasibility: peak rotor thrust, tilt and body rate against the limits, and the binding one.
    repairs: repair rounds run (0 if none were needed or the planner does not repair).
    time_stretch: the uniform slow-down factor (>= 1) of the last feasibility step (1: none).
    speed_capped: the requested speed was infeasible and the trajectory was slowed.
    controller_limits: the flying controller's limits the plan was fitted within (besides the
        planner's), or None: none declared, or a planner that fits nothing (report, a user's
        trajectory) flew its timing as it was.
    requested_speed: m/s, what was asked for.
    timed_speed: m/s, the mean speed of the trajectory as the planner's timing gave it from the
        requested speed, before it was slowed to the vehicle (Eqn. 7 gives long segments more
        than the requested v_avg); None when it was not slowed.
    astar_cost: m, length of the A* voxel-centre chain (what A* minimised).
    timings_ms: wall time of each stage in STAGES, plus "total"; "safety" includes repairs,
        "feasibility" the slow-down or minimum-time search.
    planner: the configuration's name (or the user planner's spec).
    """

    path: np.ndarray
    waypoints: np.ndarray
    segment_durations: np.ndarray
    trajectory: Trajectory
    safety: SafetyReport | ClearanceCertificate | None
    clearance: ClearanceCertificate | None
    feasibility: Feasibility
    repairs: int
    time_stretch: float
    speed_capped: bool
    requested_speed: float
    astar_cost: float
    timings_ms: dict[str, float]
    planner: str
    controller_limits: FeasibilityLimits | None = None
    timed_speed: float | None = None

    @property
    def total_time(self) -> float:
        """s, the trajectory's duration."""
        return float(self.trajectory.duration)

    @property
    def path_length(self) -> float:
        """m, the arc length of the trajectory (what is flown), not of the waypoint polyline."""
        return self._summary[0]

    @property
    def mean_speed(self) -> float:
        """m/s, the planned mean speed: path_length / total_time (what a cap caps)."""
        return self.path_length / self.total_time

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
        return _summary(self.trajectory)

    def cap_message(self) -> str | None:
        """The warning line for a capped plan, or None."""
        if not self.speed_capped:
            return None
        declared = "" if self.controller_limits is None else self.controller_limits.describe()
        within = f"; the controller's limits: {declared}" if declared else ""
        who = "the vehicle and its controller" if declared else "the vehicle"
        slowed = (f"slowed the trajectory to a mean of {self.mean_speed:.2f} m/s ({self.total_time:.2f} s; "
                  f"binding: {self.feasibility.binding}{within})")
        if self.timed_speed is not None and self.timed_speed > _TIMED_FASTER * self.requested_speed:
            return (f"planner '{self.planner}' timed its path from the requested v_avg of {self.requested_speed:g} m/s "
                    f"to a mean of {self.timed_speed:.2f} m/s (Eqn. 7 gives a segment of length L sqrt(alpha L / v), "
                    f"not L / v, so long segments fly faster), beyond what {who} can fly here; it {slowed}")
        return (f"the requested speed {self.requested_speed:g} m/s is beyond what {who} can fly "
                f"here; planner '{self.planner}' {slowed}")


_TIMED_FASTER = 1.05  # a timed mean this far above the request is the timing's doing, said so in cap_message


def _summary(trajectory) -> tuple[float, float, float]:
    """Arc length (m), largest speed (m/s) and acceleration (m/s^2), from dense samples."""
    pieces = getattr(trajectory, "pieces", 1)
    n = max(int(math.ceil(trajectory.duration * _SUMMARY_RATE)), 100 * pieces) + 1
    t = np.linspace(0.0, trajectory.duration, n)
    s = trajectory.sample(t)
    speed = np.linalg.norm(s.velocity, axis=1)
    length = float(np.sum(0.5 * (speed[1:] + speed[:-1]) * np.diff(t)))
    return length, float(speed.max()), float(np.linalg.norm(s.acceleration, axis=1).max())


def plan(world: World, speed: float = 1.5, planner: str | PlannerConfig | Callable = "default",
         start=None, goal=None, limits: FeasibilityLimits | None = None) -> Plan:
    """Plan a collision-free minimum-snap trajectory from start to goal that the vehicle can fly.

    speed: m/s, at most quadsim.limits.MAX_SPEED, and slow enough that the trajectory lasts at
        most MAX_FLIGHT_TIME (LimitError, before anything is sampled). For "report" and
        "default", the report's v_avg: naive durations are L_i / speed, before any Eqn. 7
        scaling (which slows short segments and speeds up long ones, so the flown mean speed
        differs). For "fast", the mean speed asked for. Either is capped (and the plan says so)
        where the vehicle cannot fly it, except by "report".
    planner: a name in PLANNERS, a PlannerConfig, a user planner's spec ('FILE.py:function',
        'module:function') or the function itself (see quadsim.planning.plugin).
    start, goal: (3,) m overriding the world's (validated like the map's own).
    limits: what the controller that will fly the plan can follow (its `feasibility_limits`,
        quadsim.control.protocol): the trajectory is fitted within each limit it declares, where
        stricter than the planner's own (FeasibilityLimits.tightened). A planner that does not fit to the vehicle ("report")
        flies as timed, and reports its feasibility against them.
    Raises MapError for bad input, QuadsimError for a bad planner and PlanningError when no path
    or no clear trajectory exists.
    """
    t_begin = time.perf_counter()
    user = planner if callable(planner) and not isinstance(planner, PlannerConfig) else \
        load_planner(planner) if isinstance(planner, str) and is_spec(planner) else None
    config = PLANNERS["default"] if user is not None else _config(planner)
    if limits is not None:
        config = dataclasses.replace(config, limits=config.limits.tightened(limits))
    speed = check_speed(speed)
    require_world(world, "plan")
    if start is not None or goal is not None:
        world = with_endpoints(world, start, goal)
    for name, p in (("start", world.start), ("goal", world.goal)):
        if p is None:
            raise MapError(f"{world.name}: the map has no '{name}'; pass --{name} X Y Z "
                           f"(or {name}= to plan())")
    if np.array_equal(world.start, world.goal):
        raise MapError(f"{world.name}: start and goal are the same point "
                       f"{world.start.tolist()}; nothing to plan")
    if config.tracking is not None:  # plan, and certify, against the margin grown by the error
        world = dataclasses.replace(world, margin=world.margin + config.tracking.mean_error)
    timings: dict[str, float] = {}
    clock = _Clock(timings)
    if user is not None:
        label = planner if isinstance(planner, str) else getattr(user, "__name__", "user planner")
        return _user_plan(world, speed, user, label, config, clock, t_begin, limits if config.feasible else None)

    ends = np.stack([world.start, world.goal])
    grid = _free_voxels(build_occupancy(world), ends)
    search = _widest_connected(world, grid, ends, config.extra_inflation) if config.certified else grid
    clock.lap("occupancy")
    found = astar(search, world.start, world.goal, config.heuristic, config.corner_cutting)
    path = found.points
    clock.lap("astar")
    if config.pruning == "line_of_sight":
        u = prune.line_of_sight(path, search)
    else:
        u = prune.colinear(path, config.colinear_cap)
        u = prune.proximity(path, u, config.proximity_voxels * float(np.max(grid.resolution)))
    clock.lap("prune")

    def timed(points: np.ndarray) -> np.ndarray:
        durations = segment_durations(points, speed, config.timing, config.alpha)
        if config.tracking is not None and config.allocation == "request":
            durations = durations * config.tracking.segment_stretch(points)
        return durations

    points = prune.at(path, u)
    durations = timed(points)
    clock.lap("timing")
    trajectory = minimum_snap(points, durations)
    check_flight_time(trajectory.duration, f"speed {speed:g} m/s")  # before anything samples it in time
    clock.lap("minsnap")

    def verify(t: MinSnapTrajectory):
        return certify(t, world) if config.certified else check(t, grid)

    report = verify(trajectory)
    rounds = 0
    if config.repair and not report.clear:
        u, trajectory, report, rounds = repair(
            path, u, trajectory, report, grid,
            lambda w: minimum_snap(w, timed(w)), config.max_repair_rounds, verify)
    clock.lap("safety")

    def make_clear(candidate: MinSnapTrajectory, u_candidate: np.ndarray):
        """The candidate if clear, else repaired by insertion (its durations split), else None."""
        report = verify(candidate)
        if report.clear:
            return candidate, u_candidate
        if not config.repair:
            return None
        try:
            u_new, repaired, _, _ = repair(
                path, u_candidate, candidate, report, grid,
                lambda w: minimum_snap(w, split_durations(candidate.waypoints, candidate.durations, w)),
                _SEARCH_REPAIR_ROUNDS, verify)
        except PlanningError:
            return None
        return repaired, u_new

    trajectory, stretch, capped, timed_speed = _fit_to_vehicle(trajectory, speed, config, verify, make_clear, u)
    feasibility = assess(trajectory, default_vehicle(), config.limits)
    clock.lap("feasibility")
    return _plan(path, trajectory, grid, world, feasibility, rounds, stretch, capped, speed,
                 found.cost, timings, config.name, t_begin, config.certified, limits if config.feasible else None,
                 timed_speed)


def _fit_to_vehicle(trajectory: MinSnapTrajectory, speed: float, config: PlannerConfig, verify,
                    make_clear, tag=None):
    """(trajectory, uniform stretch, capped, timed speed): the configuration's timing made
    feasible, and when that slowed it, the mean speed (m/s) the timing had asked of the vehicle
    (the requested one for "minimum_time", which times to it). verify(trajectory) -> a report
    with `clear`; make_clear(candidate, tag): see allocation.minimum_time."""
    if not config.feasible:
        return trajectory, 1.0, False, None
    vehicle = default_vehicle()
    if config.allocation == "minimum_time":
        fastest = minimum_time(trajectory, vehicle, config.limits, make_clear, tag)
        k = _summary(fastest)[0] / speed / fastest.duration  # the requested mean speed's stretch
        return (retimed(fastest, k), k, False, None) if k >= 1 else (fastest, 1.0, True, speed)
    allocation = slow_to_feasible(trajectory, vehicle, config.limits, lambda t: verify(t).clear)
    timed = _summary(trajectory)[0] / trajectory.duration if allocation.slowed else None
    return allocation.trajectory, allocation.uniform_scale, allocation.slowed, timed


def _plan(path, trajectory, grid, world, feasibility, rounds, stretch, capped, speed, cost, timings,
          name, t_begin, certified: bool = True, controller_limits: FeasibilityLimits | None = None,
          timed_speed: float | None = None) -> Plan:
    check_flight_time(trajectory.duration, f"speed {speed:g} m/s")  # as fitted to the vehicle, or the user's
    polynomial = isinstance(trajectory, PiecewisePolynomial)
    clearance = certify(trajectory, world) if polynomial else None
    safety = clearance if certified or not polynomial else check(trajectory, grid)
    timings["total"] = (time.perf_counter() - t_begin) * 1e3
    waypoints = getattr(trajectory, "waypoints", path[[0, -1]])
    durations = trajectory.durations if polynomial else np.array([float(trajectory.duration)])
    return Plan(path=path, waypoints=waypoints, segment_durations=durations, trajectory=trajectory,
                safety=safety, clearance=clearance, feasibility=feasibility, repairs=rounds,
                time_stretch=stretch, speed_capped=capped, requested_speed=float(speed), astar_cost=cost,
                timings_ms=timings, planner=name, controller_limits=controller_limits, timed_speed=timed_speed)


def _user_plan(world, speed, user, label, config, clock, t_begin, controller_limits) -> Plan:
    """A user planner's plan: its waypoints timed, min-snapped and fitted to the vehicle like the
    default planner's (no repair: there is no A* path to insert from), or its trajectory as is.
    Its call is timed as the "astar" stage, the search it replaces."""
    ends = np.stack([world.start, world.goal])
    grid = _free_voxels(build_occupancy(world), ends)
    clock.lap("occupancy")
    kind, out = user_waypoints_or_trajectory(user, label, world, speed)
    clock.lap("astar")  # the user's search stands in for A*
    clock.lap("prune")
    if kind == "trajectory":
        for stage in STAGES[3:-1]:
            clock.lap(stage)
        feasibility = assess(out, default_vehicle(), config.limits)
        clock.lap("feasibility")
        return _plan(ends, out, grid, world, feasibility, 0, 1.0, False, speed, 0.0, clock.timings, label, t_begin)
    points = _with_ends(out, world)
    durations = segment_durations(points, speed, config.timing, config.alpha)
    clock.lap("timing")
    trajectory = minimum_snap(points, durations)
    check_flight_time(trajectory.duration, f"speed {speed:g} m/s")  # before anything samples it in time
    clock.lap("minsnap")
    clock.lap("safety")

    def verify(t: MinSnapTrajectory):
        return certify(t, world)

    trajectory, stretch, capped, timed_speed = _fit_to_vehicle(
        trajectory, speed, config, verify, lambda t, tag: (t, tag) if verify(t).clear else None)
    feasibility = assess(trajectory, default_vehicle(), config.limits)
    clock.lap("feasibility")
    cost = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
    return _plan(points, trajectory, grid, world, feasibility, 0, stretch, capped, speed, cost,
                 clock.timings, label, t_begin, controller_limits=controller_limits, timed_speed=timed_speed)


def _with_ends(points: np.ndarray, world: World) -> np.ndarray:
    """The user's waypoints from the exact start to the exact goal, repeated points dropped."""
    points = np.vstack([world.start, points, world.goal])
    keep = np.concatenate([[True], np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-9])
    points = points[keep]
    if np.linalg.norm(points[-1] - world.goal) > 0:  # the goal was within 1e-9 of the last point
        points[-1] = world.goal
    return points


def _widest_connected(world: World, grid: OccupancyGrid, ends: np.ndarray,
                      extra_inflation: tuple[float, ...]) -> OccupancyGrid:
    """The grid inflated by the first of `extra_inflation` (half voxel diagonals beyond the
    margin) that keeps start and goal connected through face-adjacent free voxels (what A*
    without corner cutting needs), else `grid` (the margin's)."""
    h = 0.5 * float(np.linalg.norm(world.resolution))
    for extra in extra_inflation:
        wide = _free_voxels(build_occupancy(world, margin=world.margin + extra * h), ends)
        labels, _ = ndimage.label(~wide.occupied)
        a, b = wide.index_of(ends)
        if labels[tuple(a)] and labels[tuple(a)] == labels[tuple(b)]:
            return wide
    return grid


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
