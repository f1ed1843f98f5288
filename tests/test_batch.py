"""fly_batch against its reference, Simulator.run: same statuses, messages and logs, bit for bit."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from quadsim.sim import batch
from quadsim.sim.batch import fly_batch
from quadsim.control.se3 import Gains
from quadsim.flightlog import Status
from quadsim.jit import numba_available
from quadsim.sim import SimConfig, Simulator, open_world
from quadsim.trajectory import Circle, Hover, Setpoints, flat_outputs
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
    # The state that ended the flight comes out of the step in which a contact first acted; the
    # rollout solves that contact without MuJoCo's warm start, so it may differ in the last bits.
    # Every logged state before it is identical.
    assert np.allclose(batch.end_position, single.end_position, rtol=0, atol=1e-9)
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


@pytest.mark.parametrize("where", ["_end", "_keep"])
def test_ctrl_c_while_flights_end_keeps_every_flight_whole(open_sim, monkeypatch, where):
    """A Ctrl-C inside the bookkeeping of a step in which flights end (after the first ended
    flight is built, or while the arrays are cut to the flights left): the ended flights are
    theirs, the others stop "interrupted" with the rows they flew, bit for bit."""
    c = (0.0, 0.0, 1.5)
    trajectories = [Circle(c, 1.0, 1.5, 0.05 + 0.05 * (i % 3)) for i in range(6)]  # pairs end together
    real_flight, real_regroup = batch._flight, batch._Batch._regroup
    calls = {"_flight": 0, "_regroup": 0}

    def flight(*args):
        calls["_flight"] += 1
        out = real_flight(*args)
        if where == "_end" and calls["_flight"] == 2:  # the second of a pair that ends together
            raise KeyboardInterrupt  # built, not handed over: it counts as interrupted
        return out

    def regroup(self):
        calls["_regroup"] += 1
        if where == "_keep" and calls["_regroup"] == 2:  # the first is the batch's own set-up
            raise KeyboardInterrupt
        real_regroup(self)

    monkeypatch.setattr(batch, "_flight", flight)
    monkeypatch.setattr(batch._Batch, "_regroup", regroup)
    with pytest.raises(batch.BatchInterrupted) as stopped:
        fly_batch([open_sim] * 6, trajectories)
    flights = stopped.value.flights
    singles = [open_sim.run(t) for t in trajectories]
    assert all(f is not None for f in flights)
    interrupted = [f for f in flights if f.message.startswith("interrupted by the user")]
    assert 0 < len(interrupted) < len(flights)
    for f, single in zip(flights, singles):
        if f in interrupted:
            assert f.status is Status.INTERRUPTED and len(f.log) <= len(single.log)
            for field in dataclasses.fields(single.log):
                a, b = getattr(f.log, field.name), getattr(single.log, field.name)[:len(f.log)]
                assert np.array_equal(a, b), field.name
        else:
            assert_same_flight(f, single)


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
