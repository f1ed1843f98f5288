"""The whole mission: plan a world, fly the plan in MuJoCo, measure the flight."""

from __future__ import annotations

import time
from dataclasses import dataclass

from quadsim.flightlog import Flight
from quadsim.metrics import FlightMetrics, flight_metrics
from quadsim.planning.pipeline import Plan, plan
from quadsim.sim import FlightError, FlightInterrupted, SimConfig, Simulator
from quadsim.world import World, require_world


@dataclass(frozen=True, eq=False)
class FlightResult:
    """A planned and flown mission. planning_time, simulation_time: wall-clock seconds."""

    world: World
    plan: Plan
    flight: Flight
    metrics: FlightMetrics
    speed: float
    planning_time: float
    simulation_time: float

    @property
    def ok(self) -> bool:
        return self.flight.ok

    def as_dict(self) -> dict:
        """The machine-readable result that `quadsim fly --json` prints (SI units)."""
        return {
            "map": self.world.name,
            "planner": self.plan.planner,
            "speed": self.speed,
            "status": str(self.flight.status),
            "message": self.flight.message,
            "collided_with": self.flight.collided_with,
            **self.metrics.as_dict(),
            "planned_path_length": self.plan.path_length,
            "planned_time": self.plan.total_time,
            "planning_time": self.planning_time,
            "simulation_time": self.simulation_time,
            "wall_time": self.planning_time + self.simulation_time,
        }


def fly(world: World, speed: float = 1.5, planner: str = "default", start=None, goal=None,
        config: SimConfig = SimConfig()) -> FlightResult:
    """Plan `world` at average `speed` (m/s) with `planner`, fly it, and measure the flight.
    A failed flight is a result (see `result.flight.status`); no path raises PlanningError."""
    require_world(world, "fly")
    flown_world = world.with_endpoints(start, goal)  # validated once, planned and flown
    t0 = time.perf_counter()
    the_plan = plan(flown_world, speed=speed, planner=planner)
    t1 = time.perf_counter()
    simulator = Simulator(flown_world, config)
    try:
        flight = simulator.run(the_plan.trajectory)
    except (FlightInterrupted, FlightError) as e:  # hand the caller what it needs to save the partial flight
        e.world, e.plan = flown_world, the_plan
        raise
    t2 = time.perf_counter()
    return FlightResult(flown_world, the_plan, flight, flight_metrics(flight, flown_world, simulator.vehicle),
                        speed, t1 - t0, t2 - t1)
