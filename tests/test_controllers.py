"""Plug-in controllers in the real loop: every command level, the protocol's contract, failures."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quadsim.control import CTBR, RotorSpeeds, RotorThrusts, ThrustAttitude, ThrustMoments
from quadsim.control.inner import attitude_error
from quadsim.control.se3 import SE3
from quadsim.errors import ControllerError
from quadsim.planning.trajectory import Circle
from quadsim.sim import SimConfig, Simulator, open_world
from quadsim.sim.flightlog import Status
from quadsim.sim.jit import numba_available

CENTER = (0.0, 0.0, 1.5)
KP, KD = 13.0, 7.0  # 1/s^2, 1/s: the position loop of every test controller
K_ATT, K_RATE = 4000.0, 170.0  # 1/s^2, 1/s: their attitude loop (times the inertia), as the report's


class PositionPD:
    """A user's controller written from scratch with numpy: a PD position loop with the
    reference's acceleration fed forward gives the desired force; its direction and the yaw
    give the desired attitude. `level` says which command it returns."""

    level = "ThrustMoments"

    def __init__(self, vehicle):
        self.m, self.g = vehicle.mass, vehicle.gravity
        self.J = np.asarray(vehicle.inertia)
        self.A_inv = np.linalg.inv(vehicle.allocation_matrix())
        self.k_thrust = vehicle.k_thrust

    def reset(self):
        pass

    def update(self, t, state, reference):
        force = self.m * (reference.acceleration + KP * (reference.position - state.position)
                          + KD * (reference.velocity - state.velocity) + [0.0, 0.0, self.g])
        w, x, y, z = state.quaternion
        R = Rotation.from_quat([x, y, z, w]).as_matrix()
        thrust = float(force @ R[:, 2])
        b3 = force / np.linalg.norm(force)
        b2 = np.cross(b3, [np.cos(reference.yaw), np.sin(reference.yaw), 0.0])
        b2 /= np.linalg.norm(b2)
        Rd = np.column_stack([np.cross(b2, b3), b2, b3])
        qx, qy, qz, qw = Rotation.from_matrix(Rd).as_quat()
        desired = (qw, qx, qy, qz)
        if self.level == "ThrustAttitude":
            return ThrustAttitude(thrust, desired)
        e_r = np.array(attitude_error(desired, tuple(state.quaternion)))
        if self.level == "CTBR":
            return CTBR(thrust, -(K_ATT / K_RATE) * e_r)
        omega = state.angular_velocity
        moments = self.J * (-K_ATT * e_r - K_RATE * omega) + np.cross(omega, self.J * omega)
        if self.level == "ThrustMoments":
            return ThrustMoments(thrust, moments)
        thrusts = self.A_inv @ [thrust, *moments]
        if self.level == "RotorThrusts":
            return RotorThrusts(thrusts)
        return RotorSpeeds(np.sqrt(np.maximum(thrusts, 0.0) / self.k_thrust))


ENGINES = ["python", pytest.param("numba", marks=pytest.mark.skipif(
    not numba_available(), reason="needs the fast extra"))]


LEVELS = ["RotorThrusts", "RotorSpeeds", "ThrustMoments", "CTBR", "ThrustAttitude"]


@pytest.mark.parametrize("level", LEVELS)
def test_every_command_level_flies_a_circle_to_2_cm(level):
    controller = type(f"PD{level}", (PositionPD,), {"level": level})
    circle = Circle(CENTER, radius=1.0, speed=1.5, laps=2.0)
    flight = Simulator(open_world(), SimConfig(), controller=controller).run(circle)
    assert flight.status is Status.REACHED_GOAL, flight.message
    log = flight.log
    lap = 2 * np.pi * 1.0 / 1.5
    second = (log.time > lap) & (log.time <= circle.duration)
    error = np.linalg.norm(log.position[second] - log.desired_position[second], axis=1).mean()
    assert error < 0.02, f"{level}: mean position error {error * 100:.2f} cm after the first lap"
    # The log holds the command for every level: the wrench the rotor commands make, as the mixer sees it.
    wrench = np.column_stack([log.thrust, log.moments])
    assert np.all(np.isfinite(wrench))
    if level.startswith("Rotor"):
        A = Simulator(open_world()).vehicle.allocation_matrix()
        assert np.allclose(wrench, log.rotor_commands @ A.T, rtol=0, atol=1e-12)


# A user's controller as a file outside the package: the reference's example, so that it stays true.
CONTROLLERS_PAGE = (Path(__file__).resolve().parents[1] / "docs" / "controllers.md").read_text()
USER_CONTROLLER = CONTROLLERS_PAGE.split("## Your own controller", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]


def test_a_controller_in_a_file_flies_map1_from_the_cli(tmp_path, run_cli):
    path = tmp_path / "my_controller.py"
    path.write_text(USER_CONTROLLER)
    assert "--controller my_controller.py:PD" in CONTROLLERS_PAGE
    code, out, err = run_cli("fly", "map1", "--controller", f"{path}:PD", "--json")
    result = json.loads(out)
    assert code == 0 and err == "" and result["status"] == "reached_goal", result["message"]
    assert result["controller"] == f"{path}:PD"
    assert max(result["mean_abs_position_error"]) < 0.05


BAD_PLUGINS = {
    "missing file": ("{dir}/nowhere.py:PD", "does not exist"),
    "no such class": ("{dir}/ctl.py:Pd", "has no 'Pd'; did you mean 'PD'?"),
    "no such name": ("mellinge", "did you mean 'mellinger'?"),
    "no such module": ("no_such_module_here:PD", "no module named 'no_such_module_here'"),
    "not a controller": ("{dir}/ctl.py:NotOne", "is not a controller: it needs reset() and update("),
    "wrong command type": ("{dir}/ctl.py:Tuple", "update() returned tuple; return one of RotorThrusts"),
    "NaN command": ("{dir}/ctl.py:NaN", "': update() returned a non-finite command: ThrustMoments(thrust=nan"),
    "wrong length": ("{dir}/ctl.py:ThreeRotors", "unusable RotorThrusts"),
    "raises when built": ("{dir}/ctl.py:Broken", "building it as Broken(vehicle) raised KeyError"),
    "raises on its first update": ("{dir}/ctl.py:FirstUpdate", "its first update raised ZeroDivisionError"),
    "file that raises": ("{dir}/raises.py:PD", "running"),
}
BAD_CONTROLLERS = USER_CONTROLLER + '''
from quadsim.control import RotorThrusts, ThrustMoments


class NotOne:
    def __init__(self, vehicle):
        pass


class Tuple(PD):
    def update(self, t, state, reference):
        return (0.3, 0.0, 0.0, 0.0)


class NaN(PD):
    def update(self, t, state, reference):
        return ThrustMoments(float("nan"), (0.0, 0.0, 0.0))


class ThreeRotors(PD):
    def update(self, t, state, reference):
        return RotorThrusts((0.07, 0.07, 0.07))


class Broken(PD):
    def __init__(self, vehicle):
        raise KeyError("mass")


class FirstUpdate(PD):
    def update(self, t, state, reference):
        return 1 / 0
'''


@pytest.mark.parametrize("case, command", [(case, "fly") for case in sorted(BAD_PLUGINS)]
                         + [(case, command) for case in ("missing file", "wrong command type")
                            for command in ("step", "waypoints", "sweep")])
def test_a_bad_plugin_is_one_error_line_before_anything_flies(tmp_path, run_cli, case, command):
    (tmp_path / "ctl.py").write_text(BAD_CONTROLLERS)
    (tmp_path / "raises.py").write_text("raise ImportError('needs torch')\n")
    spec, fragment = BAD_PLUGINS[case]
    spec = spec.format(dir=tmp_path)
    args = {"fly": ["fly", "map1"], "step": ["step"], "waypoints": ["waypoints", "0,0,1", "0,0,1.5"],
            "sweep": ["sweep", "map1", "--speeds", "1.5", "--out", tmp_path / "rows.csv"]}[command]
    code, out, err = run_cli(*args, "--controller", spec)
    assert code == 2 and out == ""
    assert err.startswith("error: --controller: ") and fragment in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "rows.csv").exists()


def test_a_controller_that_raises_in_flight_ends_it_as_error_with_its_log(tmp_path, run_cli):
    source = USER_CONTROLLER + '''

class LosesTheRadio(PD):
    def update(self, t, state, reference):
        if t >= 1.0:
            raise RuntimeError("radio lost")
        return super().update(t, state, reference)
'''
    (tmp_path / "ctl.py").write_text(source)
    line = source.splitlines().index("            raise RuntimeError(\"radio lost\")") + 1
    out = tmp_path / "partial.rrd"
    code, stdout, err = run_cli("fly", "map1", "--controller", f"{tmp_path}/ctl.py:LosesTheRadio", "--json",
                                "--record", out)
    result = json.loads(stdout)
    assert code == 1 and result["status"] == "error"
    assert result["message"] == f"the controller raised RuntimeError: radio lost (at ctl.py:{line}) at t=1.000 s"
    assert result["flight_time"] == 1.0
    from rerun.chunk import RrdReader

    rows = sum(chunk.num_rows for chunk in RrdReader(str(out)).stream().to_chunks()
               if chunk.entity_path == "/vehicle" and not chunk.is_static)
    assert rows == 500  # t = 0 .. 0.998 s: the step that raised has no command


@pytest.mark.parametrize("engine", ENGINES)
def test_a_wrong_or_nan_command_after_the_first_ends_the_flight_as_error(engine):
    class Drifts(PositionPD):
        def update(self, t, state, reference):
            return "full throttle" if t > 0.2 else super().update(t, state, reference)

    class Diverges(PositionPD):
        def update(self, t, state, reference):
            return RotorSpeeds((np.nan,) * 4) if t > 0.2 else super().update(t, state, reference)

    for controller, fragment in ((Drifts, "returned str"), (Diverges, "non-finite command")):
        flight = Simulator(open_world(), SimConfig(engine=engine), controller=controller).run(
            Circle(CENTER, 1.0, 1.5, 1.0))
        assert flight.status is Status.ERROR and fragment in flight.message and len(flight.log) == 101
        assert np.all(np.isfinite(flight.log.rotor_commands))


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("level", ["RotorThrusts", "CTBR"])
def test_both_plugin_loops_give_the_same_flight(engine, level):
    controller = type(f"PD{level}", (PositionPD,), {"level": level})
    circle = Circle(CENTER, 1.0, 1.5, 0.3)
    a = Simulator(open_world(), SimConfig(engine="python"), controller=controller).run(circle)
    b = Simulator(open_world(), SimConfig(engine=engine), controller=controller).run(circle)
    for name in a.log.__dataclass_fields__:
        assert np.array_equal(getattr(a.log, name), getattr(b.log, name)), name


@pytest.mark.parametrize("engine", ENGINES)
def test_the_se3_plugin_flies_the_built_in_flight_bit_for_bit(engine):
    """The general path (views, update, the handlers, the mixer; in CPython or compiled around
    the plug-in) changes nothing of the numbers: the se3 law as a plug-in gives the log of the
    built-in's fast paths."""
    circle = Circle(CENTER, 1.0, 2.0, 0.5)
    built_in = Simulator(open_world(), SimConfig(engine="python")).run(circle)
    plugin = Simulator(open_world(), SimConfig(engine=engine), controller=SE3).run(circle)
    assert (plugin.status, plugin.message) == (built_in.status, built_in.message)
    for name in built_in.log.__dataclass_fields__:
        assert np.array_equal(getattr(plugin.log, name), getattr(built_in.log, name)), name


def test_state_and_reference_are_what_the_protocol_says():
    seen = []

    class Spy(PositionPD):
        def update(self, t, state, reference):
            seen.append((t, state.position.copy(), state.velocity.copy(), state.quaternion.copy(),
                         state.angular_velocity.copy(), state.rotor_thrusts.copy(), reference.position.copy(),
                         reference.snap.copy(), reference.yaw, reference.yaw_rate))
            return super().update(t, state, reference)

    circle = Circle(CENTER, 1.0, 1.5, 0.2)
    flight = Simulator(open_world(), controller=Spy).run(circle)
    log, k = flight.log, 50
    t, p, v, q, w, thrusts, rp, snap, yaw, yaw_rate = seen[k]
    assert t == log.time[k]
    assert np.array_equal(p, log.position[k]) and np.array_equal(v, log.velocity[k])
    assert np.array_equal(q, log.attitude[k]) and np.array_equal(w, log.body_rates[k])
    assert np.array_equal(thrusts, log.rotor_thrusts[k]) and np.array_equal(rp, log.desired_position[k])
    assert np.allclose(snap, circle.sample(np.array([t])).snap[0]) and np.linalg.norm(snap) > 1.0
    assert (yaw, yaw_rate) == (0.0, 0.0) and isinstance(yaw, float)


def test_a_controller_instance_class_or_spec_and_reset_before_each_flight():
    resets = []

    class Counting(PositionPD):
        def reset(self):
            resets.append(1)

    sim = Simulator(open_world(), controller=Counting(Simulator(open_world()).vehicle))
    hover = Circle(CENTER, 1.0, 1.5, 0.05)
    assert sim.run(hover).ok and sim.run(hover).ok and len(resets) == 2
    assert Simulator(open_world(), controller="quadsim.control.se3:SE3").run(hover).ok
    with pytest.raises(ControllerError, match="not a controller"):
        Simulator(open_world(), controller=object())


def test_interrupted_flight_is_interrupted_with_its_log(monkeypatch):
    import quadsim.sim.loop as loop

    class CtrlC(PositionPD):
        def update(self, t, state, reference):
            if t >= 0.1:
                raise KeyboardInterrupt
            return super().update(t, state, reference)

    with pytest.raises(loop.FlightInterrupted) as stopped:
        Simulator(open_world(), controller=CtrlC).run(Circle(CENTER, 1.0, 1.5, 1.0))
    flight = stopped.value.flight
    assert flight.status is Status.INTERRUPTED and len(flight.log) == 50
    assert flight.message == "interrupted by the user at t=0.100 s"
