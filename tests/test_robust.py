"""Robust margins: a measured tracking error grows the margin; bad tracking slows a segment."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

import quadsim
from quadsim.errors import QuadsimError
from quadsim.planning.pipeline import PLANNERS
from quadsim.planning.robust import TrackingProfile, profile_from_flights, tracking_error_only
from quadsim.planning.timing import segment_durations


def test_the_tracking_error_grows_the_certified_margin():
    world = quadsim.load_world("map1")
    plain = quadsim.plan(world, 1.0)
    robust = quadsim.plan(world, 1.0, replace(PLANNERS["default"], tracking=tracking_error_only(0.04)))
    assert robust.clearance.required == pytest.approx(world.margin + 0.04)
    assert robust.clearance.clear and robust.clearance.lower_bound >= world.margin + 0.04
    assert plain.clearance.required == pytest.approx(world.margin)


def test_segments_where_tracking_was_bad_are_slowed(tiny_map):
    world = quadsim.load_world(tiny_map)
    plain = quadsim.plan(world, 0.5, "default")
    assert not plain.speed_capped
    w = plain.waypoints
    # One bad point at the middle of the first segment, 8x the target error: that segment gets
    # sqrt(8) times its Eqn. 7 duration; segments farther than the radius keep theirs.
    mid = 0.5 * (w[0] + w[1])
    profile = TrackingProfile(0.0, mid[None], np.array([0.16]), target=0.02, radius=0.05)
    stretch = profile.segment_stretch(w)
    assert stretch[0] == pytest.approx(np.sqrt(8))
    far = [i for i in range(len(stretch)) if np.linalg.norm(0.5 * (w[i] + w[i + 1]) - mid) > 1.0]
    assert far and np.all(stretch[far] == 1.0)
    robust = quadsim.plan(world, 0.5, replace(PLANNERS["default"], tracking=profile))
    if np.array_equal(robust.waypoints, w):  # no repair changed the segments
        np.testing.assert_allclose(robust.segment_durations,
                                   segment_durations(w, 0.5) * stretch)
    assert robust.total_time > plain.total_time


def test_a_profile_from_a_flight():
    world = quadsim.load_world("map1")
    flown = quadsim.fly(world, 2.0).flight
    profile = profile_from_flights([flown])
    error = np.linalg.norm(flown.log.position - flown.log.desired_position, axis=1)
    assert profile.mean_error == pytest.approx(error[::10].mean())
    assert len(profile.points) == len(profile.errors) == len(error[::10])
    with pytest.raises(QuadsimError, match="tracking error must be"):
        tracking_error_only(-1.0)


def test_the_cli_option(run_cli):
    code, out, err = run_cli("plan", "map1", "--tracking-error", "0.05", "--json")
    assert code == 0, err
    assert json.loads(out)["certified_clearance"] >= 0.175 + 0.05
    code, _, err = run_cli("plan", "map1", "--tracking-error", "0.05", "--planner", "json:dumps")
    assert code == 2 and err.startswith("error:")
