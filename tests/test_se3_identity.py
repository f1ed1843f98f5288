"""The built-in se3 controller flies bit-identically to the loop before the open-loop
redesign: logs of the six shipped maps at two speeds and a step response, both engines,
against the digests saved from that loop (tests/reference_logs.py)."""

from __future__ import annotations

import json

import pytest
import reference_logs as ref

SAVED = json.loads(ref.FIXTURE.read_text())
ENGINES = ["python", pytest.param("numba", marks=pytest.mark.skipif(
    not __import__("quadsim.sim.jit", fromlist=["numba_available"]).numba_available(), reason="needs the fast extra"))]


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("name", ref.MAPS)
def test_shipped_maps_fly_as_before(name, engine):
    for speed in ref.SPEEDS:
        assert ref.digest(ref.map_flight(name, speed, engine)) == SAVED[f"{name}@{speed}"]


@pytest.mark.parametrize("engine", ENGINES)
def test_step_response_flies_as_before(engine):
    assert ref.digest(ref.step_flight(engine)) == SAVED["step"]
