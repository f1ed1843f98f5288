"""Default and fast plans are flyable at any requested speed: capped where needed, never failed."""

from __future__ import annotations

import json

import pytest

import quadsim
from quadsim.planning.feasibility import DEFAULT_LIMITS, FeasibilityLimits, assess


@pytest.mark.parametrize("planner", ["default", "fast"])
@pytest.mark.parametrize("name", ["map1", "forest", "over_under"])
def test_any_speed_flies_to_the_goal(name, planner):
    world = quadsim.load_world(name)
    results = {v: quadsim.fly(world, speed=v, planner=planner) for v in (2.0, 16.0, 1e3)}
    for v, r in results.items():
        assert r.flight.status == quadsim.Status.REACHED_GOAL, (v, r.flight.message)
        assert r.plan.feasibility.feasible and r.plan.clearance.clear
        assert r.metrics.min_clearance >= world.margin - 0.02  # tracking error within 2 cm
    fastest = results[1e3]
    assert fastest.plan.speed_capped and fastest.plan.mean_speed < 16.0
    assert fastest.as_dict()["speed_capped"] is True
    # A request beyond the cap is flown at the cap: the same plan whatever the excess.
    assert results[16.0].plan.total_time == pytest.approx(fastest.plan.total_time, rel=0.02)


def test_the_report_planner_is_reported_not_slowed():
    p = quadsim.plan(quadsim.load_world("map1"), 8.0, "report")
    assert not p.speed_capped and not p.feasibility.feasible and p.feasibility.utilisation > 1
    assert p.feasibility.binding in ("rotor_max", "rotor_min", "tilt", "body_rate")


def test_a_tighter_headroom_slows_the_plan():
    from dataclasses import replace

    from quadsim.planning.pipeline import PLANNERS

    world = quadsim.load_world("map1")
    loose = quadsim.plan(world, 1e3, "default")
    tight_limits = FeasibilityLimits(rotor_max_fraction=0.6)
    tight = quadsim.plan(world, 1e3, replace(PLANNERS["default"], name="tight", limits=tight_limits))
    assert tight.total_time > loose.total_time
    assert tight.feasibility.peaks["rotor_fraction"] <= 0.6 + 1e-9
    assert not assess(tight.trajectory, limits=FeasibilityLimits(rotor_max_fraction=0.55)).feasible


def test_plan_json_reports_the_peaks_the_binding_constraint_and_the_cap(run_cli):
    code, out, err = run_cli("plan", "map1", "--speed", "1000", "--json")
    assert code == 0
    d = json.loads(out)
    assert d["speed_capped"] is True and 0 < d["mean_speed"] < 16
    f = d["feasibility"]
    assert f["feasible"] and f["binding"] in ("rotor_max", "rotor_min", "tilt", "body_rate")
    assert 0 < f["peak_rotor_fraction"] <= DEFAULT_LIMITS.rotor_max_fraction + 1e-9
    assert f["peak_tilt"] <= DEFAULT_LIMITS.max_tilt and f["peak_body_rate"] <= DEFAULT_LIMITS.max_body_rate
    assert d["clearance_certified"] and d["certified_clearance"] >= 0.175
    assert err.startswith("warning: the requested speed 1000 m/s is beyond what the vehicle can fly")
    assert len(err.strip().splitlines()) == 1
    code, out, err = run_cli("fly", "map1", "--speed", "1000", "--planner", "fast", "--json")
    assert code == 0 and json.loads(out)["speed_capped"] is True and err.startswith("warning:")
