"""The CPython loops read MuJoCo's contact count through a view of its slot in mjData
(quadsim.sim.native finds it), or through MjData's getter where the slot is not found: a
flight into a wall ends the same either way, on both CPython paths."""

from __future__ import annotations

import numpy as np
import pytest

from quadsim.control.se3 import SE3
from quadsim.planning.trajectory import Circle
from quadsim.sim import SimConfig, Simulator, native
from quadsim.sim.flightlog import Status
from quadsim.world import world_from_dict

WALL = {"bounds": {"extents": [-3, 3, -3, 3, 0, 3]}, "margin": 0.0,
        "blocks": [{"extents": [-0.2, 0.2, 0.8, 1.5, 0, 3]}]}


@pytest.mark.parametrize("controller", [None, SE3], ids=["built-in se3", "plug-in"])
def test_a_flight_into_a_wall_ends_the_same_with_the_slot_or_the_getter(monkeypatch, controller):
    sim = Simulator(world_from_dict(WALL), SimConfig(engine="python"), controller=controller)
    circle = Circle((0.0, 0.0, 1.5), radius=1.0, speed=1.0, laps=1)
    assert native.ncon_offset() is not None  # the slot is found here: the view is what flies
    by_slot = sim.run(circle)
    monkeypatch.setattr(native, "ncon_offset", lambda: None)
    by_getter = sim.run(circle)
    for flight in (by_slot, by_getter):
        assert flight.status is Status.COLLISION and flight.collided_with == "block_0", flight.message
    assert by_slot.end_time == by_getter.end_time
    assert np.array_equal(by_slot.log.position, by_getter.log.position)
