"""The golden flights fly as saved, within tolerances far above rounding and far below any change
of behaviour (tests/goldens.py says which flights, what is saved and how to regenerate it):
the built-in se3 controller on the six shipped maps at two speeds and a step response, both
engines against one saved flight, and six profiled flights with their sensed rows."""

from __future__ import annotations

from dataclasses import replace

import pytest

import goldens
from quadsim.control.rotation import quaternion_from_rotation_vector, quaternion_product
from quadsim.sim.jit import numba_available

SAVED = goldens.load()
ENGINES = ["python", pytest.param("numba", marks=pytest.mark.skipif(not numba_available(),
                                                                     reason="needs the fast extra"))]


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("name", goldens.MAPS)
def test_shipped_maps_fly_as_saved(name, engine):
    for speed in goldens.SPEEDS:
        goldens.check(f"{name}@{speed}", goldens.map_flight(name, speed, engine), SAVED)


@pytest.mark.parametrize("engine", ENGINES)
def test_step_response_flies_as_saved(engine):
    goldens.check("step", goldens.step_flight(engine), SAVED)


@pytest.mark.parametrize("name", goldens.PROFILED)
def test_profiled_flights_fly_as_saved(name):
    goldens.check(name, goldens.profiled_flight(name), SAVED)


def test_every_golden_flight_is_saved_and_checked():
    ends, series = SAVED
    flights = {f"{m}@{s}" for m in goldens.MAPS for s in goldens.SPEEDS} | {"step"} | set(goldens.PROFILED)
    assert set(ends) == set(series) == flights
    for key, end in ends.items():
        names = series[key].dtype.names
        assert len(series[key]) == len(goldens.sampled_rows(end["rows"])) and set(names) <= set(goldens.TOLERANCES)
        assert ("estimated_position" in names) == (key in goldens.PROFILED)


def test_a_flight_moved_beyond_a_tolerance_fails_and_one_within_it_passes():
    """The comparison itself, against a flight saved from itself: nudged well below each
    tolerance it passes, above it fails naming the series and the time, as does another end."""
    flight = goldens.profiled_flight("circle lab plug-in")
    rows = goldens.sampled_rows(len(flight.log))
    k = rows[1]  # a saved row
    saved = {"it": goldens.end_of(flight)}, {"it": goldens.series_of(flight, rows)}

    def nudged(series: str, by: float, column: int = 0):
        log, sensed = flight.log, flight.sensed
        if series == "attitude":  # turned by `by` rad about the body's z axis
            q = log.attitude.copy()
            q[k] = quaternion_product(*q[k], *quaternion_from_rotation_vector(0.0, 0.0, by))
            return replace(flight, log=replace(log, attitude=q))
        holder = sensed if series in goldens.SENSED_SERIES else log
        a = getattr(holder, series).copy()
        a[k, column] += by
        moved = replace(holder, **{series: a})
        return replace(flight, sensed=moved) if holder is sensed else replace(flight, log=moved)

    goldens.check("it", flight, saved)
    for series, tolerance in goldens.TOLERANCES.items():
        goldens.check("it", nudged(series, 0.1 * tolerance), saved)
        with pytest.raises(AssertionError, match=rf"it: {series} .* at t={flight.log.time[k]:.3f} s"):
            goldens.check("it", nudged(series, 10 * tolerance), saved)
    with pytest.raises(AssertionError, match="it: ended"):
        goldens.check("it", replace(flight, end_time=flight.end_time + 0.002), saved)
