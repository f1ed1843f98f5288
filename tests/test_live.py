"""Live view: `fly --view --connect` streams to a real rerun server process, which saves what
it receives; without a display, --view and `quadsim view` say so in one line."""

import json
import os
import signal
import socket
import subprocess
import time

import numpy as np
import pytest

import quadsim


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def rerun_server(tmp_path):
    """A `rerun --serve-grpc` process saving the stream it receives: (url, saved file)."""
    port, saved = _free_port(), tmp_path / "received.rrd"
    proc = subprocess.Popen(["rerun", "--serve-grpc", "--port", str(port), "--save", str(saved)],
                            start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 20
    while time.time() < deadline:  # until it listens
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                break
        time.sleep(0.1)
    yield f"rerun+http://127.0.0.1:{port}/proxy", saved, proc
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait(20)


def _rows(path, entity):
    from rerun.chunk import RrdReader

    chunks = [c for c in RrdReader(str(path)).stream().to_chunks() if c.entity_path == entity]
    return len(chunks), sum(c.num_rows for c in chunks)


def test_fly_view_streams_the_flight_to_a_running_rerun_server(rerun_server, run_cli, tmp_path):
    url, saved, proc = rerun_server
    recorded = tmp_path / "recorded.rrd"
    code, out, err = run_cli("fly", "map1", "--view", "--connect", url, "--record", recorded, "--json")
    assert code == 0, err
    _, plain, _ = run_cli("fly", "map1", "--json")
    viewed, plain = json.loads(out), json.loads(plain)
    for key in ("status", "controller", "flight_time", "mean_abs_position_error", "min_clearance"):
        assert viewed[key] == plain[key], key  # the streamed flight is fly's flight
    time.sleep(0.5)
    os.killpg(proc.pid, signal.SIGINT)  # the server ends its file on Ctrl-C
    proc.wait(20)
    steps = len(quadsim.fly(quadsim.load_world("map1")).flight.log)
    for entity in ("/vehicle", "/world/obstacles", "/world/goal"):
        assert _rows(saved, entity)[1] == _rows(recorded, entity)[1] > 0, entity  # what a recording holds
    assert _rows(saved, "/events")[1] >= 2  # the flight's end arrived
    messages, rows = _rows(saved, "/flight/trail")
    assert rows >= steps and messages > steps * 0.002 / 0.1  # every control step, a chunk every 0.1 s


def test_realtime_paces_the_flight_and_streams_it_as_flown(rerun_server):
    from quadsim.planning.polynomial import PiecewisePolynomial
    from quadsim.record.live import LiveStream, open_stream
    from quadsim.sim import SimConfig, Simulator, open_world

    url, saved, proc = rerun_server
    hold = PiecewisePolynomial(np.array([0.4]), np.zeros((1, 8, 4)))
    hold.coefficients[0, 0, :3] = [0.0, 0.0, 1.5]  # hover 0.4 s at the open world's centre
    config, world = SimConfig(settle_time=0.5), open_world()
    live = LiveStream(open_stream(url), world, realtime=True)
    sent = []
    live.send = lambda send=live.send: (sent.append(len(live.rows)), send())  # chunks handed over in flight
    start = time.perf_counter()
    flight = Simulator(world, config, controller=live.controller(None, config)).run(hold)
    elapsed = time.perf_counter() - start
    live.finish(flight)
    assert flight.status == "reached_goal" and flight.end_time == pytest.approx(0.4, abs=0.01)
    assert elapsed >= flight.end_time - 0.01  # held to the wall clock
    assert sum(sent) == len(flight.log) and len([n for n in sent if n]) >= 4  # 0.1 s chunks while flying
    reference = Simulator(world, config).run(hold)  # the built-in se3: the same flight
    np.testing.assert_array_equal(flight.log.position, reference.log.position)


def test_without_a_display_view_and_fly_view_say_so_in_one_line(monkeypatch, run_cli):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    code, out, err = run_cli("fly", "map1", "--view")
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert err.startswith("error: --view: there is no display here") and "--record FILE.rrd" in err
    code, out, err = run_cli("view", "map1")
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert err.startswith("error: quadsim view: there is no display here") and "quadsim replay" in err


def test_connect_and_realtime_need_view(run_cli):
    code, _, err = run_cli("fly", "map1", "--connect", "rerun+http://127.0.0.1:1/proxy")
    assert code == 2 and err.strip() == "error: --connect needs --view"


def test_connect_to_nothing_or_a_bad_url_is_one_line_before_flying(run_cli):
    port = _free_port()  # nothing listens there
    code, out, err = run_cli("fly", "map1", "--view", "--connect", f"rerun+http://127.0.0.1:{port}/proxy")
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert err.startswith(f"error: --connect rerun+http://127.0.0.1:{port}/proxy: nothing answers at 127.0.0.1:")
    code, out, err = run_cli("fly", "map1", "--view", "--connect", "notaurl")
    assert code == 2 and err.strip() == "error: --connect notaurl: expected rerun+http://HOST:PORT/proxy"
