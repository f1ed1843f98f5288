"""A blown-up simulation ends as diverged, with what MuJoCo reported, on every path: the python
and numba loops, a plug-in, the batch, the profiled loop, the environments and the commander.
MuJoCo used to answer a NaN or huge acceleration by resetting the vehicle to the model's
origin, and the flight then ran to a timeout. The reported inputs (wind [1e308, 0, 0] with drag,
payload 1e300 kg) are now refused at the profile's boundary; a gravity of 1e300 m/s^2 set on the
physics' model blows every path up instead."""

from __future__ import annotations

import json

import numpy as np
import pytest

import quadsim
from quadsim.control.se3 import SE3
from quadsim.errors import ProfileError
from quadsim.planning.trajectory import Hover
from quadsim.profiles import as_profile, load_profile
from quadsim.sim import SimConfig, Simulator, native, open_world
from quadsim.sim.batch import fly_batch

BLOWN = {"wind": {"steady": [1e308, 0.0, 0.0]}, "aero": {"rotor_drag": True}}
HEAVY = {"payload": {"mass": 1e300}}
ENGINES = ["python"] + (["numba"] if native.available() else [])


def _huge_gravity(sim: Simulator) -> Simulator:
    """The physics (not the controller's Vehicle) under a gravity of 1e300 m/s^2: MuJoCo's qacc is huge."""
    sim.model.opt.gravity[2] = -1e300
    return sim


def _is_blowup(flight) -> None:
    assert flight.status == "diverged", flight.message
    assert "MuJoCo: " in flight.message and "Nan, Inf or huge value in QACC" in flight.message
    assert flight.end_time < 0.01  # at the first control step after the blow-up, not a timeout seconds later


@pytest.mark.parametrize("engine", ENGINES)
def test_the_built_in_loops_end_a_blow_up_as_diverged(engine):
    sim = _huge_gravity(Simulator(open_world(), SimConfig(engine=engine)))
    _is_blowup(sim.run(Hover((0.0, 0.0, 1.5), 2.0)))


def test_a_plug_in_and_the_batch_end_a_blow_up_as_diverged():
    _is_blowup(_huge_gravity(Simulator(open_world(), SimConfig(), controller=SE3)).run(Hover((0.0, 0.0, 1.5), 2.0)))
    sims = [_huge_gravity(Simulator(open_world(), SimConfig(engine=e))) for e in ENGINES]
    for flight in fly_batch(sims, [Hover((0.0, 0.0, 1.5), 2.0)] * len(sims)):
        _is_blowup(flight)


@pytest.mark.parametrize("profile, key", [(BLOWN, "wind.steady"), (HEAVY, "payload.mass")])
def test_the_reported_blow_ups_are_refused_at_the_boundary(profile, key):
    with pytest.raises(ProfileError, match=rf"key '{key}' must be (in|<=) "):
        load_profile(profile)


@pytest.mark.parametrize("controller", [None, SE3], ids=["se3", "plug-in"])
def test_the_profiled_loop_ends_a_blow_up_as_diverged(tiny_map, controller):
    profile = load_profile("lab", {"wind": {"steady": [3.0, 0.0, 0.0]}})
    sim = _huge_gravity(Simulator(quadsim.load_world(tiny_map), SimConfig(), controller=controller, profile=profile))
    _is_blowup(sim.run(Hover((0.5, 0.5, 1.0), 2.0)))


def test_diverged_says_the_position_in_three_digits():
    flight = _huge_gravity(Simulator(open_world(), SimConfig())).run(Hover((0.0, 0.0, 1.5), 2.0))
    assert "e+" in flight.message and "QACC at DOF" in flight.message  # 1e301 m, not 300 digits
    assert len(flight.message) < 300


def test_fly_refuses_the_reported_profile_in_one_line(run_cli, tiny_map, tmp_path):
    profile = tmp_path / "blown.json"
    profile.write_text(json.dumps(BLOWN))
    code, out, err = run_cli("fly", tiny_map, "--profile", profile, "--json")
    assert code == 2 and len(err.strip().splitlines()) == 1 and "wind.steady" in err


@pytest.mark.parametrize("engine", ENGINES)
def test_an_environment_ends_a_blown_up_episode_as_diverged(engine):
    gym = pytest.importorskip("gymnasium")
    import quadsim.envs  # noqa: F401  (registers the environments)

    env = gym.make("quadsim/Hover-v0", profile={"wind": {"steady": [3.0, 0.0, 0.0]}},
                   config=SimConfig(engine=engine)).unwrapped
    assert env.copies.native == (engine == "numba")
    for model in env.copies.models:
        model.opt.gravity[2] = -1e300
    env.reset(seed=0)
    _, reward, terminated, truncated, info = env.step(env.copies.actions.hover.astype(np.float32))
    assert terminated and not truncated and info["status"] == "diverged", info
    assert "MuJoCo: Nan, Inf or huge value in QACC" in info["message"] and reward < 0
    env.reset(seed=1)  # the next episode starts afresh: the warning was told once, for the copy that blew up
    _, _, terminated, _, info = env.step(env.copies.actions.hover.astype(np.float32))
    assert terminated and "QACC" in info["message"]


def test_the_commander_ends_a_blow_up_as_diverged(tiny_map):
    from quadsim.commander import SimCrazyflie

    cf = SimCrazyflie(quadsim.load_world(tiny_map), profile=as_profile({"wind": {"steady": [3.0, 0.0, 0.0]}}))
    cf.model.opt.gravity[2] = -1e300
    cf.high_level_commander.takeoff(1.0, 2.0)
    cf.sleep(1.0)
    flight = cf.flight()
    assert flight.status == "diverged" and "QACC" in flight.message and flight.end_time < 0.01
