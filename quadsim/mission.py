"""The whole mission: plan a world, fly the plan in MuJoCo, measure the flight."""

from __future__ import annotations

import time
from dataclasses import dataclass

from quadsim.control.plugins import controller_label, controller_limits
from quadsim.limits import check_speed
from quadsim.planning.pipeline import Plan, plan
from quadsim.profiles import as_profile
from quadsim.record.metrics import FlightMetrics, flight_metrics
from quadsim.sim import FlightStopped, SimConfig, Simulator
from quadsim.sim.flightlog import Flight
from quadsim.world import World, require_world, with_endpoints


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
    controller: str = "se3"  # the controller's spec or class name

    @property
    def ok(self) -> bool:
        return self.flight.ok

    def as_dict(self) -> dict:
        """The machine-readable result that `quadsim fly --json` prints (SI units)."""
        return {
            "map": self.world.name,
            "planner": self.plan.planner,
            "controller": self.controller,
            "speed": self.speed,
            "status": str(self.flight.status),
            "message": self.flight.message,
            "collided_with": self.flight.collided_with,
            **self.metrics.as_dict(),
            "planned_path_length": self.plan.path_length,
            "planned_time": self.plan.total_time,
            "planned_mean_speed": self.plan.mean_speed,
            "speed_capped": self.plan.speed_capped,
            "planning_time": self.planning_time,
            "simulation_time": self.simulation_time,
            "wall_time": self.planning_time + self.simulation_time,
        }


def fly(world: World, speed: float = 1.5, planner: str = "default", start=None, goal=None,
        config: SimConfig = SimConfig(), controller=None, profile=None) -> FlightResult:
    """Plan `world` at average `speed` (m/s) with `planner`, fly it with `controller` (None or
    "se3": the built-in; a name, 'FILE.py:Class' or 'module:Class' spec, a class or an
    instance: see Simulator), and measure the flight. A failed flight is a result (see
    `result.flight.status`); no path raises PlanningError, a bad controller ControllerError,
    Ctrl-C FlightInterrupted (with the partial flight, the world and the plan). The plan keeps
    within the controller's declared `feasibility_limits` (quadsim.control.protocol), if any:
    `result.plan.speed_capped` says when that slowed the request. `profile`: the
    world the flight meets (quadsim.profiles.as_profile: a name such as "lab", a file, a dict,
    a list of them, or a Profile; None is ideal)."""
    require_world(world, "fly")
    speed = check_speed(speed)  # a float from here on: numpy scalars too print as JSON
    flown_world = with_endpoints(world, start, goal)  # validated once, planned and flown
    t0 = time.perf_counter()
    the_plan = plan(flown_world, speed=speed, planner=planner, limits=controller_limits(controller))
    t1 = time.perf_counter()
    simulator = Simulator(flown_world, config, controller, as_profile(profile))
    try:
        flight = simulator.run(the_plan.trajectory)
    except FlightStopped as e:  # hand the caller what it needs to save the partial flight
        raise e.with_plan(the_plan) from e.__cause__
    t2 = time.perf_counter()
    return FlightResult(flown_world, the_plan, flight, flight_metrics(flight, flown_world, simulator.vehicle),
                        speed, t1 - t0, t2 - t1, controller_label(controller))
