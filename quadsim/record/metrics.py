"""What a flight achieved, computed from its FlightLog: the report's Table I and the rest."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from quadsim.sim.flightlog import Flight
from quadsim.world import World
from quadsim.world.vehicle import Vehicle


@dataclass(frozen=True)
class FlightMetrics:
    """flight_time: s. path_length: m flown, through the logged control steps to the state that
    ended the flight (at a low control rate the vehicle moves far between steps). mean_speed:
    path_length / flight_time, m/s. max_speed: m/s, the largest logged speed or mean speed between
    two of those positions. min_clearance: m from the vehicle's centre to the nearest obstacle
    over those positions. peak_rotor_saturation:
    largest commanded rotor thrust as a fraction of its limit (1 = saturated).
    rotor_limit_steps: the fraction of control steps with a rotor commanded at the thrust limit
    or floor the mixer clips to (the tightest rotor's): the mixer gave up part of the wrench, or
    a rotor-level command was clipped. All four at the floor is motors off, not counted.
    mean_abs_position_error, mean_abs_velocity_error: [x, y, z] m and m/s (Table I)."""

    flight_time: float
    path_length: float
    mean_speed: float
    max_speed: float
    min_clearance: float
    peak_rotor_saturation: float
    rotor_limit_steps: float
    mean_abs_position_error: tuple[float, float, float]
    mean_abs_velocity_error: tuple[float, float, float]

    def as_dict(self) -> dict:
        return asdict(self)


def min_clearance(world: World, positions: np.ndarray) -> float:
    """Smallest distance (m) from any of (N, 3) positions to any obstacle, block or shape (inf
    with none); World.distance_to_blocks keeps its memory bounded however many blocks."""
    if len(world.blocks) + len(world.shapes) == 0 or len(positions) == 0:
        return float("inf")
    return float(world.distance_to_obstacles(positions).min())


def flight_metrics(flight: Flight, world: World, vehicle: Vehicle) -> FlightMetrics:
    """Metrics of `flight` in `world`; flight_time is when it ended, the rest come from its log."""
    log = flight.log
    if len(log) == 0:  # ended before its first control step
        zero = (0.0, 0.0, 0.0)
        return FlightMetrics(0.0, 0.0, 0.0, 0.0, float("inf"), 0.0, 0.0, zero, zero)
    path = np.vstack([log.position, flight.end_position])  # the last state: no command came from it, so no log row
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    times = np.append(log.time, flight.end_time)
    moving = np.diff(times) > 0
    length, end_time = float(steps.sum()), float(flight.end_time)
    return FlightMetrics(
        flight_time=end_time,
        path_length=length,
        mean_speed=length / end_time if end_time > 0 else 0.0,
        max_speed=float(max(np.linalg.norm(log.velocity, axis=1).max(),
                            (steps[moving] / np.diff(times)[moving]).max(initial=0.0))),
        min_clearance=min_clearance(world, path),
        peak_rotor_saturation=float((log.rotor_commands / vehicle.thrust_max).max()),
        rotor_limit_steps=rotor_limit_steps(log.rotor_commands, vehicle),
        mean_abs_position_error=tuple(np.abs(log.position - log.desired_position).mean(axis=0).tolist()),
        mean_abs_velocity_error=tuple(np.abs(log.velocity - log.desired_velocity).mean(axis=0).tolist()),
    )


def rotor_limit_steps(rotor_commands: np.ndarray, vehicle: Vehicle) -> float:
    """FlightMetrics.rotor_limit_steps of (N, 4) rotor commands, N."""
    # The mixer and the rotor levels clip to exactly these bounds (quadsim.control.mixer).
    at_floor = rotor_commands <= vehicle.thrust_min.max()
    at_limit = (rotor_commands >= vehicle.thrust_max.min()) | at_floor
    return float((at_limit.any(axis=1) & ~at_floor.all(axis=1)).mean())


def path_deviation(positions: np.ndarray, trajectory, rate: float = 1000.0) -> np.ndarray:
    """(N,) m: each of `positions` ((N, 3) m, world)'s distance to the nearest point of the
    trajectory's curve sampled at `rate` Hz, whenever it is there. Unlike the tracking error
    (to where the reference is now), a controller that trails its reference along the curve
    scores near zero: it is what the planner's clearance assumes."""
    from scipy.spatial import cKDTree

    t = np.linspace(0.0, trajectory.duration, max(int(trajectory.duration * rate), 1) + 1)
    distance, _ = cKDTree(trajectory.sample(t).position).query(positions)
    return distance
