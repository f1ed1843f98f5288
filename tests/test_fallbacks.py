"""What quadsim reads of MuJoCo's and numba's internals, each taken away in turn (as a future
release might): the bindings' private `_address`, the library's mj_step and mjcb_time symbols,
numba compiling the intrinsics. Each time the fast path steps aside and the flights, and the
environments' transitions, are the same, bit for bit."""

from __future__ import annotations

import ctypes
import dataclasses

import mujoco
import numpy as np
import pytest

from quadsim.planning.trajectory import Circle, Hover, Setpoints
from quadsim.sim import SimConfig, Simulator, native, open_world, timers
from quadsim.sim.jit import numba_available
from quadsim.world import world_from_dict

WALL = {"bounds": {"extents": [0, 4, 0, 3, 0, 2.5]}, "blocks": [{"extents": [1.5, 1.7, 0, 3, 0, 2.5]}],
        "start": [0.5, 1.5, 1.0], "goal": [3.5, 1.5, 1.0], "margin": 0.1}
ENGINES = ["python"] + (["numba"] if numba_available() else [])
PROBES = (native._library, native.ncon_offset, native.mj_step_address, native.available, timers._slot)


def _forget():
    """The probes' per-process answers forgotten: asked again, they look afresh."""
    for probe in PROBES:
        probe.cache_clear()


@pytest.fixture
def probes_afresh(monkeypatch):
    """monkeypatch, with the probes forgotten before the test and after its patches are undone."""
    _forget()
    yield monkeypatch
    monkeypatch.undo()
    _forget()


def _flights(engine):
    """A circle to its end and a flight into a wall (its end read from the contact count)."""
    circle = Simulator(open_world(), SimConfig(engine=engine)).run(Circle((0.0, 0.0, 1.5), 1.0, 1.5, 0.2))
    crash = Simulator(world_from_dict(WALL, name="wall"), SimConfig(engine=engine)).run(
        Setpoints(((0.5, 1.5, 1.0), (3.5, 1.5, 1.0)), 2.0))
    assert crash.status.value == "collision" and crash.collided_with == "block_0"
    return circle, crash


def _fast_flights(engine):
    """_flights on the fast path: ncon read at its byte offset, and compiled where numba is."""
    assert native.ncon_offset() is not None and native.available() == numba_available()
    return _flights(engine)


def _assert_same(a, b):
    assert (a.status, a.message, a.collided_with, a.end_time) == (b.status, b.message, b.collided_with, b.end_time)
    for field in dataclasses.fields(a.log):
        assert np.array_equal(getattr(a.log, field.name), getattr(b.log, field.name)), field.name


def _without_address(monkeypatch):
    monkeypatch.delattr(mujoco.MjData, "_address")
    monkeypatch.delattr(mujoco.MjModel, "_address")
    _forget()


@pytest.mark.parametrize("engine", ENGINES)
def test_without_the_bindings_private_address_the_flights_are_the_same(engine, probes_afresh):
    fast = _fast_flights(engine)
    _without_address(probes_afresh)
    assert native.address(mujoco.MjData(Simulator(open_world()).model)) is None
    assert native.ncon_offset() is None and not native.available()
    for a, b in zip(fast, _flights(engine)):
        _assert_same(a, b)


@pytest.mark.parametrize("engine", ENGINES)
def test_a_library_without_mj_step_and_mjcb_time_flies_the_same_and_keeps_the_timers(engine, probes_afresh):
    fast = _fast_flights(engine)
    # The interpreter's own symbols: a library that loads but holds neither symbol.
    probes_afresh.setattr(native, "_library", lambda: ctypes.CDLL(None))
    _forget()
    assert native.mj_step_address() is None and timers._slot() is None and not native.available()
    for a, b in zip(fast, _flights(engine)):
        _assert_same(a, b)
    # off() does nothing then: MuJoCo's step timer still measures inside a flight.
    sim = Simulator(open_world(), SimConfig(engine=engine))
    data = mujoco.MjData(sim.model)
    with timers.off():
        mujoco.mj_step(sim.model, data, nstep=20)
    timer = data.timer[mujoco.mjtTimer.mjTIMER_STEP]
    assert timer.number == 20 and timer.duration > 0
    assert sim.run(Hover((0.0, 0.0, 1.5), 0.05)).status.value == "reached_goal"


@pytest.mark.skipif(not numba_available(), reason="the compiled probe needs numba")
def test_when_numba_cannot_compile_the_probe_the_per_step_loop_flies_the_same(probes_afresh):
    fast = _fast_flights("numba")

    def broken():
        raise ImportError("cannot import name 'cgutils' from 'numba.core'")  # a numba that moved its internals

    probes_afresh.setattr(native, "_probe_kernel", broken)
    _forget()
    assert not native.available()
    for a, b in zip(fast, _flights("numba")):
        _assert_same(a, b)


@pytest.mark.skipif(not numba_available(), reason="the environments' compiled step needs numba")
def test_without_the_private_address_the_environments_step_the_same(probes_afresh):
    gym = pytest.importorskip("gymnasium")
    import quadsim.envs  # noqa: F401  (registers the environments)

    def run():
        vec = gym.make_vec("quadsim/Hover-v0", num_envs=2, vectorization_mode="vector_entry_point",
                           profile={"aero": {"rotor_drag": True}, "wind": {"steady": [1.0, 0.0, 0.0]}})
        obs, _ = vec.reset(seed=0)
        rng, out = np.random.default_rng(0), [obs]
        for _ in range(40):
            obs, reward, *_ = vec.step(rng.uniform(-0.3, 0.3, (2, 4)) + vec.copies.actions.hover)
            out += [obs, reward]
        return vec.copies.native, out

    compiled, expected = run()
    _without_address(probes_afresh)
    fallback, got = run()
    assert compiled and not fallback
    for a, b in zip(expected, got, strict=True):
        np.testing.assert_array_equal(a, b)
