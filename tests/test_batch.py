"""fly_batch against its reference, Simulator.run: same statuses, messages and logs, bit for bit."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsim.control.se3 import Gains
from quadsim.planning.trajectory import Circle, Hover, Setpoints, flat_outputs
from quadsim.sim import SimConfig, Simulator, batch, open_world
from quadsim.sim.batch import fly_batch
from quadsim.sim.flightlog import Status
from quadsim.sim.jit import numba_available
from quadsim.world import world_from_dict

ENGINES = ["python"] + (["numba"] if numba_available() else [])
engines = pytest.mark.parametrize("engine", ENGINES)

WALL_MAP = {
    "bounds": {"extents": [0, 4, 0, 3, 0, 2.5]},
    "blocks": [{"extents": [1.5, 1.7, 0, 3, 0, 2.5]}],
    "start": [0.5, 1.5, 1.0],
    "goal": [3.5, 1.5, 1.0],
    "margin": 0.1,
}


@dataclass(frozen=True)
class YawingCircle:
    """A circle flown while yawing at `yaw_rate` (rad/s): exercises cos/sin of a varying yaw."""

    circle: Circle
    yaw_rate: float = 0.8

    @property
    def duration(self) -> float:
        return self.circle.duration

    def sample(self, t):
        s = self.circle.sample(t)
        tt = np.minimum(np.atleast_1d(t), self.duration)
        moving = (np.atleast_1d(t) <= self.duration).astype(float)
        return flat_outputs(s.position, s.velocity, s.acceleration, s.jerk, s.snap,
                            yaw=self.yaw_rate * tt, yaw_rate=self.yaw_rate * moving)


def assert_same_flight(batch, single):
    assert (batch.status, batch.message, batch.collided_with) == \
        (single.status, single.message, single.collided_with)
    assert batch.end_time == single.end_time
    assert np.array_equal(batch.end_position, single.end_position)
    for field in dataclasses.fields(single.log):
        a, b = getattr(batch.log, field.name), getattr(single.log, field.name)
        assert a.shape == b.shape, field.name
        assert np.array_equal(a, b), f"{field.name}: max difference {np.max(np.abs(a - b))}"


def fly_both(simulators, trajectories, stop_at_goal=True, engine="auto"):
    stops = stop_at_goal if isinstance(stop_at_goal, list) else [stop_at_goal] * len(trajectories)
    batch = fly_batch(simulators, trajectories, stop_at_goal=stop_at_goal, engine=engine)
    singles = [s.run(t, stop) for s, t, stop in zip(simulators, trajectories, stops)]
    for b, s in zip(batch, singles):
        assert_same_flight(b, s)
    return batch


@pytest.fixture(scope="module")
def open_sim():
    return Simulator(open_world())


@pytest.fixture(scope="module")
def wall_sim():
    return Simulator(world_from_dict(WALL_MAP, name="wall"))


@engines
def test_mixed_flights_of_different_lengths_match_simulator_run(open_sim, wall_sim, engine):
    """Every ending, several scenes, different lengths, in one batch."""
    c = (0.0, 0.0, 1.5)
    sims = [open_sim, open_sim, open_sim, open_sim, wall_sim, wall_sim, open_sim, open_sim]
    trajectories = [
        Circle(c, 1.0, 1.5, 0.5),                                   # reached goal
        YawingCircle(Circle(c, 0.8, 1.2, 0.5)),                     # yaw and yaw rate
        Hover(c, 1.0),                                              # short
        Setpoints((c, (2.0, 0.0, 1.5), (2.0, 2.0, 3.0)), 1.5),      # saturates thrust and mixer
        Setpoints(((0.5, 1.5, 1.0), (3.5, 1.5, 1.0)), 3.0),         # through the wall: collision
        Setpoints(((0.5, 1.5, 1.0), (0.5, 1.5, -0.5)), 3.0),        # into the floor: collision
        Setpoints((c, (25.0, 0.0, 1.5)), 4.0),                      # out of bounds
        Circle(c, 1.0, 1.5, 0.25),
    ]
    flights = fly_both(sims, trajectories, engine=engine)
    statuses = [f.status for f in flights]
    assert statuses.count(Status.REACHED_GOAL) == 5
    assert statuses[4:7] == [Status.COLLISION, Status.COLLISION, Status.OUT_OF_BOUNDS]
    assert flights[4].collided_with == "block_0" and flights[5].collided_with == "floor"
    assert len({len(f.log) for f in flights}) == len(flights)


@engines
def test_run_to_the_end_and_timeout_match(open_sim, engine):
    impossible = Simulator(open_world(), SimConfig(goal_tolerance=1e-12, settle_time=0.5))
    c = (0.0, 0.0, 1.5)
    flights = fly_both([open_sim, impossible, open_sim], [Hover(c, 1.0), Circle(c, 1.0, 1.5, 0.25), Hover(c, 0.5)],
                       stop_at_goal=[False, True, True], engine=engine)
    assert flights[0].message == "ran to the end of the reference"
    assert flights[1].status is Status.TIMEOUT


@engines
def test_divergence_integral_gains_and_substeps_match(engine):
    """Per-flight configs: a speed limit that trips, the integral term on, gains scaled, and
    control at 250 Hz over 500 Hz physics (two substeps a control step)."""
    world = open_world()
    c = (0.0, 0.0, 1.5)
    slow = Simulator(world, SimConfig(max_speed=1.0))
    integral = Simulator(world, SimConfig(gains=Gains(ki=(2.0, 2.0, 4.0))))
    soft = Simulator(world, SimConfig(gains=Gains().scaled(0.7)))
    coarse = Simulator(world, SimConfig(control_rate=250.0))
    flights = fly_both([slow, integral, soft, coarse],
                       [Setpoints((c, (3.0, 0.0, 1.5)), 3.0), Circle(c, 1.0, 1.5, 0.5),
                        Circle(c, 1.0, 1.5, 0.5), Circle(c, 1.0, 1.5, 0.5)], engine=engine)
    assert flights[0].status is Status.DIVERGED and "speed" in flights[0].message
    assert coarse.substeps == 2


@pytest.mark.skipif(not numba_available(), reason="the compiled flight loop needs numba")
def test_ctrl_c_inside_a_flight_keeps_every_flight_whole(open_sim, monkeypatch):
    """A Ctrl-C between two compiled calls of the third flight: the first two flights are
    whole, the third stops "interrupted" with the rows it flew, bit for bit, the rest are
    empty and interrupted."""
    from quadsim.sim import loop, native

    c = (0.0, 0.0, 1.5)
    trajectories = [Circle(c, 1.0, 1.5, 0.25) for _ in range(5)]
    singles = [open_sim.run(t, engine="numba") for t in trajectories]
    real, calls = native.flight_kernel(), [0]

    def interrupted_kernel(*args):
        calls[0] += 1
        code = real(*args)
        if calls[0] == 2 * 3 + 1:  # 3 calls a flight (chunks of 500 steps, 1032 steps)
            raise KeyboardInterrupt  # as Python raises it when the call returns
        return code

    monkeypatch.setattr(loop, "NATIVE_CHUNK", 500)
    monkeypatch.setattr(native, "flight_kernel", lambda: interrupted_kernel)
    with pytest.raises(batch.BatchInterrupted) as stopped:
        fly_batch([open_sim] * 5, trajectories, engine="numba")
    flights = stopped.value.flights
    assert [f.status for f in flights[:2]] == [s.status for s in singles[:2]]
    for f, single in zip(flights[:2], singles):
        assert_same_flight(f, single)
    third = flights[2]
    assert third.status is Status.INTERRUPTED and len(third.log) == 500
    for field in dataclasses.fields(singles[2].log):
        assert np.array_equal(getattr(third.log, field.name), getattr(singles[2].log, field.name)[:500]), field.name
    assert [(f.status, len(f.log)) for f in flights[3:]] == [(Status.INTERRUPTED, 0)] * 2


def test_worlds_are_flown_with_the_given_config():
    world = open_world()
    config = SimConfig(goal_tolerance=0.02)
    trajectory = Circle((0.0, 0.0, 1.5), 1.0, 1.5, 0.25)
    (flight,) = fly_batch([world], [trajectory], config)
    assert_same_flight(flight, Simulator(world, config).run(trajectory))


def test_threads_give_the_same_flights(open_sim):
    c = (0.0, 0.0, 1.5)
    trajectories = [Circle(c, 1.0, 1.0 + 0.25 * i, 0.25) for i in range(4)]
    one = fly_batch([open_sim] * 4, trajectories)
    two = fly_batch([open_sim] * 4, trajectories, threads=2)
    for a, b in zip(one, two):
        assert_same_flight(a, b)


@engines
@settings(max_examples=8, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(0.3, 4)), min_size=1, max_size=3),
       st.floats(0.3, 1.5))
def test_random_setpoint_flights_match(open_sim, engine, points, dwell):
    start = (0.0, 0.0, 1.5)
    trajectories = [Setpoints((start, *points), dwell), Setpoints((start, *points[::-1]), dwell / 2)]
    fly_both([open_sim, open_sim], trajectories, engine=engine)


def test_bad_arguments_are_rejected(open_sim):
    hover = Hover((0.0, 0.0, 1.5), 1.0)
    assert fly_batch([], []) == []
    with pytest.raises(ValueError, match="one trajectory per flight"):
        fly_batch([open_sim, open_sim], [hover])
    with pytest.raises(ValueError, match="stop_at_goal"):
        fly_batch([open_sim], [hover], stop_at_goal=[True, False])
    with pytest.raises(TypeError, match="Simulators or Worlds"):
        fly_batch(["map1"], [hover])
    with pytest.raises(ValueError, match="engine must be one of"):
        fly_batch([open_sim], [hover], engine="cuda")
    with pytest.raises(ValueError, match="threads"):
        fly_batch([open_sim], [hover], threads=-1)
