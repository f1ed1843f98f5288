"""The simulation layer's contracts: SimConfig checked when built, the bound on a flight's
steps, the layouts named once, one engine vocabulary, fly_batch honouring the engine."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadsim.control import layout, mixer, se3
from quadsim.errors import SimConfigError
from quadsim.limits import MAX_STEPS
from quadsim.planning.trajectory import Circle, Hover
from quadsim.sim import SimConfig, Simulator, flightlog, open_world, termination
from quadsim.sim.batch import fly_batch
from quadsim.sim.jit import ENGINES, numba_available, resolve_engine


@pytest.mark.parametrize("field, value, fragment", [
    ("control_rate", 0, "SimConfig.control_rate 0: pass a finite number > 0 (default 500.0)"),
    ("control_rate", math.nan, "SimConfig.control_rate nan"),
    ("control_rate", -500.0, "SimConfig.control_rate -500.0"),
    ("control_rate", "500", "SimConfig.control_rate '500'"),
    ("control_rate", True, "SimConfig.control_rate True"),
    ("physics_timestep", 0.0, "SimConfig.physics_timestep 0.0"),
    ("goal_tolerance", math.inf, "SimConfig.goal_tolerance inf"),
    ("max_speed", -1.0, "SimConfig.max_speed"),
    ("settle_time", -1.0, "SimConfig.settle_time -1.0: pass the seconds"),
    ("settle_time", math.nan, "SimConfig.settle_time nan"),
    ("settle_time", 1e12, f"more than the {MAX_STEPS} control steps a flight may take; pass at most 4000 s"),
    ("engine", "cuda", "SimConfig.engine 'cuda': pass one of auto, python, numba"),
    ("gains", (13.0, 13.0, 13.0), "SimConfig.gains: pass a quadsim.Gains"),
])
def test_a_config_that_cannot_fly_is_refused_when_built(field, value, fragment):
    with pytest.raises(SimConfigError) as e:
        SimConfig(**{field: value})
    assert fragment in str(e.value)


def test_a_flight_too_long_to_allocate_is_refused_before_it_is():
    sim = Simulator(open_world())
    with pytest.raises(SimConfigError, match=f"more than the {MAX_STEPS} control steps"):
        sim.run(Hover((0.0, 0.0, 1.5), duration=1e7))  # 5e9 steps: ~1.5 TB of reference and log
    with pytest.raises(SimConfigError, match="control steps"):
        sim.run(Hover((0.0, 0.0, 1.5), duration=math.inf))
    assert SimConfig().flight_steps(MAX_STEPS / 500.0 - 6.0) <= MAX_STEPS


def test_engine_auto_everywhere():
    assert SimConfig().engine == "auto" and ENGINES == ("auto", "python", "numba")
    assert resolve_engine("auto", steps=10) in ("python", "numba")
    with pytest.raises(ValueError, match="engine must be one of"):
        resolve_engine("numpy")


def _locals(fn, first: int, count: int) -> tuple[str, ...]:
    """The names fn unpacks its constants into: its locals after its arguments, in order."""
    return fn.__code__.co_varnames[first:first + count]


def test_every_kernel_unpacks_the_layout_it_is_given():
    assert _locals(se3.se3_wrench, 5, len(layout.SE3_CONSTANTS)) == layout.SE3_CONSTANTS
    assert _locals(mixer.mix, 5, len(layout.MIXER_CONSTANTS)) == layout.MIXER_CONSTANTS
    assert _locals(termination.termination, 5, len(termination.LIMITS)) == termination.LIMITS
    vehicle = Simulator(open_world()).vehicle
    c = dict(zip(layout.SE3_CONSTANTS, se3.controller_constants(vehicle, se3.Gains(ki=(1.0, 2.0, 3.0)), 0.002)))
    assert (c["m"], c["jz"], c["kpx"], c["kdz"], c["kiy"], c["krz"], c["kwx"], c["dt"], c["integral_on"]) == \
        (vehicle.mass, vehicle.inertia[2], 13.0, 7.0, 2.0, 3000.0, 170.0, 0.002, 1.0)
    with pytest.raises(ValueError, match="missing or unknown"):
        layout.pack(termination.LIMITS, xlo=0.0)


def test_the_reference_row_and_the_log_row_round_trip():
    sim = Simulator(open_world())
    circle = Circle((0.0, 0.0, 1.5), 1.0, 1.5, 0.5)
    times, table = sim.reference_table(circle)
    s = circle.sample(times[:10])
    for name, cols in [("position", layout.REF_POSITION), ("velocity", layout.REF_VELOCITY),
                       ("acceleration", layout.REF_ACCELERATION), ("jerk", layout.REF_JERK),
                       ("snap", layout.REF_SNAP), ("yaw", layout.REF_YAW), ("yaw_rate", layout.REF_YAW_RATE)]:
        assert np.array_equal(table[:10, cols], getattr(s, name)), name
    row = flightlog.LogRow(4)
    assert (row.qpos, row.qvel, row.act, row.command, row.rotor_commands, row.columns) == \
        (slice(0, 7), slice(7, 13), slice(13, 17), slice(17, 21), slice(21, 25), 25)


@pytest.mark.parametrize("engine", ["python", "numba"])
def test_fly_batch_honours_the_engine_and_flies_plugins(engine):
    if engine == "numba" and not numba_available():
        pytest.skip("needs the fast extra")
    world = open_world()
    circles = [Circle((0.0, 0.0, 1.5), 1.0, 1.5, 0.1 * (i + 1)) for i in range(3)]
    plugin = Simulator(world, controller=se3.SE3)
    built_in = Simulator(world, SimConfig(engine=engine))
    flights = fly_batch([built_in, plugin, built_in], circles)
    singles = [built_in.run(circles[0]), plugin.run(circles[1]), built_in.run(circles[2])]
    for a, b in zip(flights, singles):
        assert (a.status, a.message) == (b.status, b.message)
        for name in a.log.__dataclass_fields__:
            assert np.array_equal(getattr(a.log, name), getattr(b.log, name)), name


def _termination_by_the_rules(lim, k, ncon, qpos, qvel):
    """termination's rules written out plainly, in their documented order."""
    d = dict(zip(termination.LIMITS, lim))
    x, y, z = qpos[0:3]
    if ncon:
        return termination.COLLISION
    inside = d["xlo"] <= x <= d["xhi"] and d["ylo"] <= y <= d["yhi"] and d["zlo"] <= z <= d["zhi"]
    if not inside:
        return termination.NOT_FINITE if not all(map(math.isfinite, qpos)) else termination.OUT_OF_BOUNDS
    v2, w2 = sum(v * v for v in qvel[0:3]), sum(w * w for w in qvel[3:6])
    if not (v2 < d["v2max"] and w2 < d["w2max"]):
        return termination.TOO_FAST
    near = sum((p - g) ** 2 for p, g in zip((x, y, z), (d["gx"], d["gy"], d["gz"]))) < d["tol2"]
    if k >= d["k_goal"] and near and v2 < d["slow2"]:
        return termination.AT_GOAL
    return termination.TIMED_OUT if k >= d["k_end"] else termination.FLYING


def test_termination_applies_its_rules_in_order_on_every_kind_of_state():
    config = SimConfig()
    lim = termination.limits(config, [-1.0, 1.0, -1.0, 1.0, 0.0, 2.0], [0.5, 0.5, 1.0], 50, 80)
    assert (lim[-2], lim[-1]) == (50, 80) and all(type(v) is int for v in lim[-2:])  # compared with int steps
    rng = np.random.default_rng(3)
    codes = set()
    for _ in range(4000):
        qpos = [*rng.uniform([-1.2, -1.2, -0.2], [1.2, 1.2, 2.2]), 1.0, 0.0, 0.0, 0.0]
        if rng.random() < 0.3:  # at the goal, slow or not
            qpos[0:3] = np.array([0.5, 0.5, 1.0]) + rng.normal(0.0, 0.02, 3)
        qvel = list(rng.normal(0.0, rng.choice([0.01, 0.1, 10.0]), 6) * rng.choice([1.0, 10.0], 6))
        if rng.random() < 0.05:
            (qpos if rng.random() < 0.5 else qvel)[rng.integers(3)] = rng.choice([math.nan, math.inf])
        k, ncon = int(rng.integers(0, 100)), int(rng.random() < 0.05)
        expected = _termination_by_the_rules(lim, k, ncon, qpos, qvel)
        assert termination.termination(lim, k, ncon, tuple(qpos), tuple(qvel)) == expected
        codes.add(expected)
    assert codes == set(range(7))  # every code came up
    with pytest.raises(ValueError, match="k_goal 9 > k_end 8"):
        termination.limits(config, [-1.0, 1.0, -1.0, 1.0, 0.0, 2.0], [0.5, 0.5, 1.0], 9, 8)
