"""MuJoCo's stage timers while quadsim flies (quadsim.sim.timers): off during flights, the
same flights with them on, back afterwards, and a timer the user installed left alone."""

from __future__ import annotations

import contextlib
import threading

import mujoco
import numpy as np
import pytest

from quadsim.planning.trajectory import Circle, Hover
from quadsim.sim import SimConfig, Simulator, open_world, timers
from quadsim.sim.batch import fly_batch
from quadsim.sim.jit import numba_available

ENGINES = ["python"] + (["numba"] if numba_available() else [])
CIRCLE = Circle((0.0, 0.0, 1.5), 1.0, 1.5, laps=0.3)


def step_duration(model: mujoco.MjModel) -> float:
    """What MuJoCo's step timer adds up over 50 steps of a fresh data (0 with no clock set)."""
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, nstep=50)
    assert data.timer[mujoco.mjtTimer.mjTIMER_STEP].number == 50
    return data.timer[mujoco.mjtTimer.mjTIMER_STEP].duration


class TimerProbe:
    """A hover controller that, at each update, steps its own data and notes whether
    MuJoCo's step timer measured anything."""

    def __init__(self, vehicle, model):
        self.hover, self.model, self.timed = vehicle.mass * 9.81, model, []

    def reset(self):
        self.timed.clear()

    def update(self, t, state, reference):
        from quadsim.control.protocol import ThrustMoments

        self.timed.append(step_duration(self.model) > 0)
        return ThrustMoments(self.hover, (0.0, 0.0, 0.0))


def test_a_flight_steps_untimed_and_the_timers_come_back_after():
    sim = Simulator(open_world(), SimConfig())
    assert step_duration(sim.model) > 0  # the mujoco package's clock, on by default
    probe = TimerProbe(sim.vehicle, sim.model)
    flight = Simulator(open_world(), SimConfig(), controller=probe).run(Hover((0.0, 0.0, 1.5), 0.05))
    assert len(flight.log) > 10 and probe.timed and not any(probe.timed)
    assert step_duration(sim.model) > 0
    assert mujoco.get_mjcb_time() is None


@pytest.mark.parametrize("engine", ENGINES)
def test_flights_without_the_timers_are_the_flights_with_them(engine, monkeypatch):
    untimed = Simulator(open_world(), SimConfig(engine=engine)).run(CIRCLE)
    monkeypatch.setattr(timers, "off", contextlib.nullcontext)
    timed = Simulator(open_world(), SimConfig(engine=engine)).run(CIRCLE)
    assert timed.status == untimed.status and len(timed.log) == len(untimed.log) > 100
    for name in ("position", "velocity", "attitude", "body_rates", "rotor_commands", "rotor_thrusts"):
        assert np.array_equal(getattr(timed.log, name), getattr(untimed.log, name)), name


@pytest.mark.skipif(not numba_available(), reason="threaded batches fly the numba engine")
def test_threads_flying_at_once_give_the_timers_back_once_all_are_done():
    sim = Simulator(open_world(), SimConfig(engine="numba"))
    flights = fly_batch([sim] * 6, [CIRCLE] * 6, threads=3)
    assert len({len(f.log) for f in flights}) == 1
    assert step_duration(sim.model) > 0


def test_a_timer_the_user_installed_keeps_timing_the_flight():
    calls = []

    def clock():
        calls.append(1)
        return float(len(calls))

    mujoco.set_mjcb_time(clock)
    try:
        Simulator(open_world(), SimConfig(engine="python")).run(Hover((0.0, 0.0, 1.5), 0.02))
        assert mujoco.get_mjcb_time() is clock
    finally:
        mujoco.set_mjcb_time(None)
    assert len(calls) > 100
    assert step_duration(Simulator(open_world()).model) > 0  # None puts the package's clock back


def test_environment_steps_and_the_commander_step_untimed_and_give_the_timers_back():
    gym = pytest.importorskip("gymnasium")
    import quadsim.envs  # noqa: F401  (registers the environments)
    from quadsim.commander import SimCrazyflie

    model = Simulator(open_world()).model
    env = gym.make("quadsim/Hover-v0")
    env.reset(seed=0)
    for _ in range(5):
        env.step(env.action_space.sample())
    copies = env.unwrapped.copies
    stepped = copies._data
    assert stepped.timer[mujoco.mjtTimer.mjTIMER_STEP].number > 0
    assert stepped.timer[mujoco.mjtTimer.mjTIMER_STEP].duration == 0
    assert step_duration(model) > 0
    cf = SimCrazyflie(open_world())
    cf.high_level_commander.takeoff(1.0, 1.0)
    cf.sleep(0.2)
    assert cf.data.timer[mujoco.mjtTimer.mjTIMER_STEP].number > 0
    assert cf.data.timer[mujoco.mjtTimer.mjTIMER_STEP].duration == 0
    assert step_duration(model) > 0


def test_the_clock_comes_back_when_the_last_of_two_overlapping_flights_ends():
    """Thread a turns the timers off, then b; a ends while b still flies (still untimed), then b."""
    model = Simulator(open_world()).model
    a_in, a_out, b_out = threading.Event(), threading.Event(), threading.Event()
    seen = {}

    def a():
        with timers.off():
            a_in.set()
            a_out.wait()
        seen["after a"] = step_duration(model)
        b_out.set()

    def b():
        a_in.wait()
        with timers.off():
            a_out.set()
            b_out.wait()
        seen["after b"] = step_duration(model)

    threads = [threading.Thread(target=a), threading.Thread(target=b)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert seen["after a"] == 0 and seen["after b"] > 0


def test_an_interrupted_flight_gives_the_timers_back():
    class Interrupting(TimerProbe):
        def update(self, t, state, reference):
            if t > 0.01:
                raise KeyboardInterrupt
            return super().update(t, state, reference)

    sim = Simulator(open_world(), SimConfig())
    with pytest.raises(KeyboardInterrupt):
        Simulator(open_world(), SimConfig(), controller=Interrupting(sim.vehicle, sim.model)).run(
            Hover((0.0, 0.0, 1.5), 0.05))
    assert step_duration(sim.model) > 0
