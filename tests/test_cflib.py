"""Lab scripts written for cflib run unchanged: `import cflib...` reaches quadsim.commander.cflib
while `quadsim run` runs them; cf.param and cf.log take the firmware's names as cflib does
(and refuse what it refuses); log callbacks come at their period in simulated time, with the
flight's own values; the trajectory memory takes Poly4D pieces."""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest

from quadsim.commander import SimCrazyflie, run_script
from quadsim.commander.cflib.crazyflie.log import LogConfig
from quadsim.control.mellinger import Mellinger
from quadsim.errors import QuadsimError
from quadsim.world import load_world

# The shape of cflib's examples/autonomy/autonomous_sequence_high_level.py, unchanged but for its
# trajectory (one 2 s piece: 0.5 m along x, at rest at both ends, x = 0.625 t^3 - 0.46875 t^4
# + 0.09375 t^5) and a logger
CFLIB_SCRIPT = '''
import sys
import time

import cflib.crtp
from cflib.crazyflie import Crazyflie
from cflib.crazyflie.log import LogConfig
from cflib.crazyflie.mem import MemoryElement
from cflib.crazyflie.mem import Poly4D
from cflib.crazyflie.syncCrazyflie import SyncCrazyflie
from cflib.utils import uri_helper
from cflib.utils.reset_estimator import reset_estimator

uri = uri_helper.uri_from_env(default='radio://0/80/2M/E7E7E7E7E7')

line = [[2.0, 0.0, 0.0, 0.0, 0.625, -0.46875, 0.09375, 0.0, 0.0] + [0.0] * 24]
received = []


def upload_trajectory(cf, trajectory_id, trajectory):
    trajectory_mem = cf.mem.get_mems(MemoryElement.TYPE_TRAJ)[0]
    trajectory_mem.trajectory = []
    total_duration = 0
    for row in trajectory:
        duration = row[0]
        x = Poly4D.Poly(row[1:9])
        y = Poly4D.Poly(row[9:17])
        z = Poly4D.Poly(row[17:25])
        yaw = Poly4D.Poly(row[25:33])
        trajectory_mem.trajectory.append(Poly4D(duration, x, y, z, yaw))
        total_duration += duration
    upload_result = trajectory_mem.write_data_sync()
    if not upload_result:
        print('Upload failed, aborting!')
        sys.exit(1)
    cf.high_level_commander.define_trajectory(trajectory_id, 0, len(trajectory_mem.trajectory))
    return total_duration


def log_callback(timestamp, data, logconf):
    received.append((timestamp, data))


def run_sequence(cf, trajectory_id, duration):
    commander = cf.high_level_commander
    cf.supervisor.send_arming_request(True)
    time.sleep(1.0)
    commander.takeoff(1.0, 2.0)
    time.sleep(3.0)
    commander.start_trajectory(trajectory_id, 1.0, relative_position=True)
    time.sleep(duration)
    commander.land(0.0, 2.0)
    time.sleep(2)
    commander.stop()


if __name__ == '__main__':
    cflib.crtp.init_drivers()
    with SyncCrazyflie(uri, cf=Crazyflie(rw_cache='./cache')) as scf:
        cf = scf.cf
        cf.param.set_value('commander.enHighLevel', '1')
        cf.param.set_value('stabilizer.controller', '2')
        trajectory_id = 1
        duration = upload_trajectory(cf, trajectory_id, line)
        reset_estimator(cf)
        config = LogConfig(name='Position', period_in_ms=100)
        config.add_variable('stateEstimate.x', 'float')
        config.add_variable('stateEstimate.z', 'float')
        config.add_variable('motor.m1')
        config.add_variable('stabilizer.pitch', 'float')
        cf.log.add_config(config)
        config.data_received_cb.add_callback(log_callback)
        config.start()
        run_sequence(cf, trajectory_id, duration)
    Path(__file__).with_suffix('.json').write_text(json.dumps(received))
'''.replace(
    "import sys\n", "import json\nimport sys\nfrom pathlib import Path\n", 1)


@pytest.fixture(scope="module")
def cflib_run(tmp_path_factory):
    script = tmp_path_factory.mktemp("cflib") / "autonomous_sequence.py"
    script.write_text(CFLIB_SCRIPT)
    cf, flight, _ = run_script(script, load_world("map1"))
    return cf, flight, json.loads(script.with_suffix(".json").read_text())


def test_a_cflib_script_runs_unchanged_and_flies_its_poly4d_trajectory(cflib_run):
    cf, flight, _ = cflib_run
    assert flight.status in ("reached_goal", "timeout") and "landed" in flight.message, flight.message
    assert isinstance(cf.sim.controller, Mellinger)  # stabilizer.controller 2
    end = cf.data.qpos  # landed where the 0.5 m line along x took it, from above the start
    np.testing.assert_allclose(end[0:2], load_world("map1").start[:2] + [0.5, 0.0], atol=0.02)
    t = flight.log.time
    assert t[-1] >= 5.0 + 1.0 + 3.0 + 2.0 + 2.0  # reset_estimator's 10 entries of 0.5 s, then the sequence
    assert "cflib" not in sys.modules  # the names were restored after the run


def test_log_callbacks_come_at_their_period_with_the_flights_values(cflib_run):
    cf, flight, received = cflib_run
    stamps = np.array([r[0] for r in received])
    assert np.all(np.diff(stamps) == 100)  # every 100 ms of simulated time
    log = flight.log
    for stamp, data in received[::10]:
        k = int(round(stamp / 1000 / cf.dt)) - 1  # the step the entry reports
        assert data["stateEstimate.z"] == pytest.approx(log.position[k, 2], abs=1e-6)  # float32 of the truth
        assert data["motor.m1"] == round(65535 * math.sqrt(max(log.rotor_commands[k, 0], 0) /
                                                         cf.vehicle.thrust_max[0]))
    # accelerating along +x the vehicle pitches nose down: the firmware logs that as negative pitch
    speeding = [d["stabilizer.pitch"] for s, d in received if 9300 <= s <= 9900]  # the line's first second
    assert speeding and max(speeding) < 0 and min(speeding) < -1.0


def test_param_takes_the_firmwares_names_and_refuses_as_cflib_does():
    cf = SimCrazyflie(load_world("map1"))
    assert cf.param.get_value("stabilizer.controller") == "5"  # Lee: quadsim's se3
    seen = []
    cf.param.add_update_callback(group="stabilizer", name="controller", cb=lambda *a: seen.append(a))
    cf.param.set_value("stabilizer.controller", 2)
    assert isinstance(cf.sim.controller, Mellinger) and seen == [("stabilizer.controller", "2")]
    with pytest.raises(KeyError, match="stabilizer.nosuch not in param TOC"):
        cf.param.set_value("stabilizer.nosuch", "1")
    with pytest.raises(ValueError):
        cf.param.set_value("stabilizer.controller", "1.5")  # int(), as cflib converts an int parameter
    with pytest.raises(QuadsimError, match=r"3 \(INDI\) is not simulated"):
        cf.param.set_value("stabilizer.controller", "3")
    cf.param.set_value("kalman.resetEstimation", "1")
    assert cf.param.get_value("kalman.resetEstimation") == "0"  # the firmware clears it
    cf.high_level_commander.takeoff(1.0, 1.0)
    cf.sleep(0.5)
    with pytest.raises(QuadsimError, match="before the script's first sleep"):
        cf.param.set_value("stabilizer.controller", "5")
    cf.param.set_value("stabilizer.stop", "1")  # the motors stop at once
    cf.sleep(0.05)
    assert np.all(cf.flight().log.rotor_commands[-5:] == 0)


def test_log_configs_are_checked_as_cflib_checks_them():
    cf = SimCrazyflie(load_world("map1"))
    unknown = LogConfig("x", 100)
    unknown.add_variable("stateEstimate.w")
    with pytest.raises(KeyError, match="Variable stateEstimate.w not in TOC"):
        cf.log.add_config(unknown)
    big = LogConfig("big", 100)
    for name in ("x", "y", "z", "vx", "vy", "vz", "roll"):  # 7 floats: 28 bytes, over a packet's 26
        big.add_variable(f"stateEstimate.{name}")
    with pytest.raises(AttributeError, match="too large or has an invalid parameter"):
        cf.log.add_config(big)
    for period in (5, 2600):  # cflib's 10 ms units must be 1..254
        slow = LogConfig("slow", period)
        slow.add_variable("pm.vbat")
        with pytest.raises(AttributeError):
            cf.log.add_config(slow)


def test_a_cflib_module_quadsim_does_not_simulate_is_one_line(tmp_path, run_cli):
    script = tmp_path / "swarm.py"
    script.write_text("from cflib.crazyflie.swarm import Swarm\n")
    code, out, err = run_cli("run", script, "--map", "map1")
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "No module named 'cflib.crazyflie.swarm'" in err and "cflib.crazyflie.syncLogger" in err


def test_a_second_vehicle_or_the_low_level_commander_is_refused(tmp_path, run_cli):
    script = tmp_path / "two.py"
    script.write_text("from cflib.crazyflie.syncCrazyflie import SyncCrazyflie\n"
                      "with SyncCrazyflie('radio://0/80/2M/E7E7E7E7E7') as a:\n"
                      "    with SyncCrazyflie('radio://0/80/2M/E7E7E7E7E8') as b:\n        pass\n")
    code, out, _ = run_cli("run", script, "--map", "map1", "--json")
    assert code == 1 and "simulates one Crazyflie" in json.loads(out)["message"]
    script.write_text("def main(cf):\n    cf.commander.send_setpoint(0, 0, 0, 0)\n")
    code, out, _ = run_cli("run", script, "--map", "map1", "--json")
    assert code == 1 and "quadsim simulates cflib's high_level_commander" in json.loads(out)["message"]
