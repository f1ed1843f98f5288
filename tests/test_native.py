"""The compiled flight loop (quadsim.sim.native: control and MuJoCo's physics in one compiled
call) against the per-step loop it replaces (one kernel call, one mj_step call a step):
the same flights, bit for bit, however they end."""

from __future__ import annotations

import ctypes
import dataclasses

import mujoco
import numpy as np
import pytest

from quadsim.planning.trajectory import Circle, Setpoints
from quadsim.sim import SimConfig, Simulator, native, open_world
from quadsim.sim.jit import numba_available
from quadsim.world import world_from_dict

pytestmark = pytest.mark.skipif(not numba_available(), reason="the compiled loop needs numba")

WALL = {"bounds": {"extents": [0, 4, 0, 3, 0, 2.5]}, "blocks": [{"extents": [1.5, 1.7, 0, 3, 0, 2.5]}],
        "start": [0.5, 1.5, 1.0], "goal": [3.5, 1.5, 1.0], "margin": 0.1}


def per_step(sim, trajectory, monkeypatch, stop_at_goal=True):
    with monkeypatch.context() as m:
        m.setattr(native, "available", lambda: False)
        return sim.run(trajectory, stop_at_goal, engine="numba")


def assert_identical(a, b):
    assert (a.status, a.message, a.collided_with, a.end_time) == (b.status, b.message, b.collided_with, b.end_time)
    assert np.array_equal(a.end_position, b.end_position)
    for field in dataclasses.fields(a.log):
        assert np.array_equal(getattr(a.log, field.name), getattr(b.log, field.name)), field.name


def test_the_probe_finds_ncon_and_steps_like_the_bindings():
    assert native.available()
    model = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><geom type='plane' size='5 5 .1'/><body pos='0 0 0.05'><freejoint/>"
        "<geom type='box' size='.1 .1 .1'/></body></worldbody></mujoco>")
    data = mujoco.MjData(model)
    slot = ctypes.c_int32.from_address(data._address + native.ncon_offset())
    for z, contacts in ((0.05, 4), (1.0, 0), (0.05, 4)):  # no reset between: not a high-water mark
        data.qpos[2] = z
        mujoco.mj_forward(model, data)
        assert data.ncon == contacts  # a box resting on a plane: one contact a corner
        assert slot.value == contacts


@pytest.mark.parametrize("case", ["circle", "crash", "substeps", "timeout"])
def test_compiled_loop_flies_the_per_step_loop_bit_for_bit(case, monkeypatch):
    if case == "crash":  # a contact ends it: the contact count is read in the compiled loop
        sim = Simulator(world_from_dict(WALL, name="wall"))
        trajectory = Setpoints(((0.5, 1.5, 1.0), (3.5, 1.5, 1.0)), 2.0)
    elif case == "substeps":  # 250 Hz control over 500 Hz physics
        sim = Simulator(open_world(), SimConfig(control_rate=250.0))
        trajectory = Circle((0.0, 0.0, 1.5), 1.0, 2.0, 0.4)
    else:
        sim = Simulator(open_world())
        trajectory = Circle((0.0, 0.0, 1.5), 1.0, 1.5, 0.3)
    stop = case != "timeout"
    compiled = sim.run(trajectory, stop, engine="numba")
    assert_identical(compiled, per_step(sim, trajectory, monkeypatch, stop))
    if case == "crash":
        assert compiled.status.value == "collision" and compiled.collided_with == "block_0"
    if case == "substeps":
        assert sim.substeps == 2


def test_a_flight_longer_than_a_compiled_call_is_one_flight(monkeypatch):
    from quadsim.sim import loop

    sim = Simulator(open_world())
    trajectory = Circle((0.0, 0.0, 1.5), 1.0, 1.5, 0.3)
    whole = sim.run(trajectory, engine="numba")
    monkeypatch.setattr(loop, "NATIVE_CHUNK", 7)  # a chunk boundary inside every few steps
    assert_identical(sim.run(trajectory, engine="numba"), whole)
