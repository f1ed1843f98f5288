"""What recording a flight to .rrd adds to the flight's wall time.

    python benchmarks/bench_recording.py [--seconds 30] [--repeats 21] [--phases] [--scaling]

Flies a `--seconds` long circle (1 m radius, 1.5 m/s) in an open world, then, interleaved so that
machine noise hits both alike, times `Simulator.run` and `record_flight` (warm: rerun already
imported and used once in this process), recording every control step (the default) and every
5th (`--record-rate 100`), and prints medians, 10th/90th percentiles and the ratios.
It also times, in a fresh subprocess, `import rerun` and the first `record_flight` of a process
(what a single `quadsim fly --record` pays). `--phases` splits a warm recording into its stages
(stream and blueprint setup, static scene, time series, event, flush, close) using the module's
internal helpers, to show where the time goes. `--scaling` records circles of 1 to 60 s and
fits the cost of a recording as a fixed part plus a part per logged control step.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pickle
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np
from results import figure, save

from quadsim.planning.trajectory import Circle
from quadsim.record.recording import record_flight
from quadsim.sim import Simulator, open_world

EVERY = (1, 5)  # recorded rows: every control step (the default), and every 5th (--record-rate 100)


def circle(seconds: float) -> Circle:
    radius, speed = 1.0, 1.5
    return Circle(center=(0.0, 0.0, 1.5), radius=radius, speed=speed,
                  laps=seconds * speed / (2 * math.pi * radius))


def stats(ms: list[float]) -> str:
    p10, p50, p90 = np.percentile(ms, [10, 50, 90])
    return f"median {p50:7.2f} ms   (p10 {p10:7.2f}, p90 {p90:7.2f}, n={len(ms)})"


def cold(pickled: str, out_dir: str) -> None:
    """In a fresh process: time `import rerun` and the first record_flight; print JSON."""
    with open(pickled, "rb") as f:
        world, flight = pickle.load(f)
    t0 = time.perf_counter()
    import rerun  # noqa: F401
    import rerun.blueprint  # noqa: F401
    t1 = time.perf_counter()
    record_flight(Path(out_dir) / "cold.rrd", world, flight)
    t2 = time.perf_counter()
    record_flight(Path(out_dir) / "second.rrd", world, flight)
    t3 = time.perf_counter()
    print(json.dumps({"import_ms": (t1 - t0) * 1e3, "first_ms": (t2 - t1) * 1e3,
                      "second_ms": (t3 - t2) * 1e3, "pandas_loaded": "pandas" in sys.modules}))


def phases(world, flight, out_dir: Path, repeats: int) -> None:
    """record_flight's steps, timed one by one (they use the module's internal helpers)."""
    import rerun as rr

    from quadsim.record import recording as R

    names = ["stream + open file", "time series (9 entities)", "event", "static scene",
             "blueprint", "close (flush + footer)", "rename"]
    rows = []
    for i in range(repeats + 1):
        path, tmp = out_dir / f"p{i}.rrd", out_dir / f".p{i}.rrd.part"
        t = [time.perf_counter()]
        rec = rr.RecordingStream("quadsim", recording_id=uuid.uuid4(), send_properties=False)
        rec.save(tmp)
        t.append(time.perf_counter())
        R._log_states(rec, [R._time_column(flight.log.time)], flight.log)
        t.append(time.perf_counter())
        R._log_event(rec, flight)
        t.append(time.perf_counter())
        rec.send_recording_name(world.name)
        R._log_world(rec, world)
        R._log_vehicle_model(rec, True)
        t.append(time.perf_counter())
        rec.send_blueprint(R.default_blueprint(world), make_active=True, make_default=True)
        t.append(time.perf_counter())
        rec.disconnect()
        t.append(time.perf_counter())
        os.replace(tmp, path)
        t.append(time.perf_counter())
        path.unlink()
        if i:  # the first is a warm-up
            rows.append(np.diff(t) * 1e3)
    med = np.median(rows, axis=0)
    print("\nwarm record_flight by step (medians; rerun encodes in its own threads meanwhile, "
          "so the close waits for what is left):")
    for name, ms in zip(names, med):
        print(f"  {name:28s} {ms:6.2f} ms")
    print(f"  {'sum':28s} {med.sum():6.2f} ms")


def scaling(world, sim: Simulator, out_dir: Path, repeats: int) -> None:
    """Warm record_flight against flight length: a least-squares line through the medians."""
    steps, ms = [], []
    print("\nwarm record_flight against flight length:")
    for seconds in (1.0, 10.0, 30.0, 60.0):
        flight = sim.run(circle(seconds))
        times = []
        for i in range(repeats):
            t0 = time.perf_counter()
            path = record_flight(out_dir / f"s{i}.rrd", world, flight)
            times.append((time.perf_counter() - t0) * 1e3)
            path.unlink()
        steps.append(len(flight.log))
        ms.append(float(np.median(times)))
        print(f"  {seconds:4.0f} s, {steps[-1]:6d} steps: {ms[-1]:6.2f} ms")
    per_step, fixed = np.polyfit(steps, ms, 1)
    print(f"  fit: {fixed:.1f} ms a recording + {per_step * 1e3:.2f} us a logged control step")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=30.0, help="reference duration, s (default 30)")
    ap.add_argument("--repeats", type=int, default=21, help="timed repeats (default 21)")
    ap.add_argument("--phases", action="store_true", help="also split a warm recording into stages")
    ap.add_argument("--scaling", action="store_true", help="also fit the cost against flight length")
    ap.add_argument("--cold", nargs=2, metavar=("PICKLE", "DIR"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.cold:
        cold(*args.cold)
        return 0

    world, trajectory = open_world(), circle(args.seconds)
    t0 = time.perf_counter()
    sim = Simulator(world)
    compile_ms = (time.perf_counter() - t0) * 1e3
    flight = sim.run(trajectory)
    log = flight.log
    print(f"flight: {trajectory.duration:.1f} s circle, {len(log)} control steps, {flight.status}; "
          f"scene compile {compile_ms:.1f} ms")

    with tempfile.TemporaryDirectory(prefix="bench_recording_") as d:
        out = Path(d)
        record_flight(out / "warmup.rrd", world, flight)  # rerun's one-off start-up, measured below
        sim_ms, rec_ms, sizes = [], {n: [] for n in EVERY}, {}
        for i in range(args.repeats):
            t0 = time.perf_counter()
            sim.run(trajectory)
            sim_ms.append((time.perf_counter() - t0) * 1e3)
            for every in EVERY:
                t1 = time.perf_counter()
                path = record_flight(out / f"f{i}.rrd", world, flight, every=every)
                rec_ms[every].append((time.perf_counter() - t1) * 1e3)
                sizes[every] = path.stat().st_size
                path.unlink()
        print(f"Simulator.run                 {stats(sim_ms)}")
        figures = []
        for every in EVERY:
            ratio = np.median(rec_ms[every]) / np.median(sim_ms)
            rate = sim.config.control_rate / every
            print(f"record_flight, {rate:3.0f} Hz rows  {stats(rec_ms[every])}   file {sizes[every] / 1e6:.2f} MB, "
                  f"{ratio:.1%} of the flight (target <= 10%)")
            figures.append(figure(f"recording a {args.seconds:g} s flight at {rate:g} Hz, added to its flight time",
                                  100 * ratio, "%", target="<= 10", met=ratio <= 0.10))
        save("bench_recording", figures)

        pickled = out / "flight.pkl"
        with open(pickled, "wb") as f:
            pickle.dump((world, flight), f)
        res = subprocess.run([sys.executable, __file__, "--cold", str(pickled), d],
                             capture_output=True, text=True, check=True)
        c = json.loads(res.stdout.strip().splitlines()[-1])
        print(f"fresh process: import rerun {c['import_ms']:.0f} ms, first record_flight "
              f"{c['first_ms']:.0f} ms, second {c['second_ms']:.0f} ms"
              + (" (pyarrow imported pandas on first use)" if c["pandas_loaded"] else ""))
        if args.phases:
            phases(world, flight, out, args.repeats)
        if args.scaling:
            scaling(world, sim, out, args.repeats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
