"""Memory: a 60 s flight's log, and memory over many flights (issue target 5).

    python benchmarks/bench_memory.py                 # 60 s flight; 120 fly() calls; 3 batches of 64
    python benchmarks/bench_memory.py --flights 300

Each phase runs in a fresh Python process, so that peak RSS (getrusage ru_maxrss, the high
water mark of the whole process) belongs to that phase alone:
  1. flight60: a 60 s flight (a circle, 30,000 control steps at 500 Hz) by Simulator.run:
     FlightLog.nbytes, the peak of Python/numpy allocations during the run (tracemalloc,
     in a second run: tracing slows it), and peak RSS over the RSS before the run;
  2. sweep: fly(world, speed) called --flights times in a row over the shipped maps and
     speeds, keeping one small row per flight as a sweep does; RSS after each flight, and
     the slope of RSS over the second half (what "does not grow" means: ~0 MB per 100 flights);
  3. batches: fly_batch of 64 planned flights, three times in a row, keeping only rows: peak
     RSS and RSS after each batch (a batch holds its 64 logs until it returns).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
import tracemalloc

import numpy as np

LOG_TARGET_MB = 50.0
GROWTH_TARGET_MB = 10.0  # a 100-flight slope; one flight's log kept by mistake would add ~100 MB
MB = 1024 * 1024


def rss() -> float:
    """Current resident set size, bytes (Linux /proc; psutil elsewhere)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        import psutil

        return psutil.Process().memory_info().rss


def peak_rss() -> float:
    """Peak RSS of this process so far, bytes (ru_maxrss is KiB on Linux, bytes on macOS)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak if sys.platform == "darwin" else peak * 1024


def phase_flight60() -> dict:
    from quadsim.planning.trajectory import Circle
    from quadsim.sim import SimConfig, Simulator, open_world

    circle = Circle((0.0, 0.0, 1.5), radius=1.0, speed=1.5, laps=60.0 * 1.5 / (2 * np.pi))
    sim = Simulator(open_world(), SimConfig(settle_time=0.0))
    sim.run(Circle((0.0, 0.0, 1.5), 1.0, 1.5, 0.1))  # warm up
    before = rss()
    t = time.perf_counter()
    flight = sim.run(circle, stop_at_goal=False)
    wall = time.perf_counter() - t
    peak = peak_rss()
    log = flight.log
    steps, nbytes = len(log), log.nbytes
    del flight, log
    tracemalloc.start()
    sim.run(circle, stop_at_goal=False)
    _, traced_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return {"steps": steps, "simulated_s": steps * sim.config.control_dt, "wall_s": wall,
            "log_mb": nbytes / MB, "bytes_per_step": nbytes / steps,
            "traced_peak_mb": traced_peak / MB, "rss_before_mb": before / MB,
            "peak_rss_mb": peak / MB, "peak_over_before_mb": (peak - before) / MB}


def phase_sweep(n: int) -> dict:
    from quadsim.mission import fly
    from quadsim.world import load_world, shipped_maps

    worlds = [load_world(p) for p in shipped_maps()]
    speeds = (1.0, 1.5, 2.0)
    rows, trace = [], []
    start = rss()
    for i in range(n):
        result = fly(worlds[i % len(worlds)], speed=speeds[(i // len(worlds)) % len(speeds)])
        rows.append({"map": result.world.name, "status": str(result.flight.status),
                     "flight_time": result.metrics.flight_time})
        del result
        trace.append(rss() / MB)
    half = np.arange(n // 2, n)
    slope = float(np.polyfit(half, np.asarray(trace)[half], 1)[0]) * 100 if n >= 4 else float("nan")
    marks = sorted({min(n, m) for m in (1, 10, 25, 50, 100, 200, n)})
    return {"flights": n, "rss_start_mb": start / MB, "rss_after": {m: trace[m - 1] for m in marks},
            "slope_mb_per_100_flights": slope, "peak_rss_mb": peak_rss() / MB,
            "ok": sum(r["status"] == "reached_goal" for r in rows)}


def phase_batches(repeats: int) -> dict:
    from bench_batch import workload

    from quadsim.sim import Simulator
    from quadsim.sim.batch import fly_batch

    jobs = workload(64)
    sims = {id(w): Simulator(w) for w, _ in jobs}
    start = rss()
    after, rows = [], []
    for _ in range(repeats):
        flights = fly_batch([sims[id(w)] for w, _ in jobs], [t for _, t in jobs])
        rows += [str(f.status) for f in flights]
        logs_mb = sum(f.log.nbytes for f in flights) / MB
        del flights
        after.append(rss() / MB)
    return {"rss_start_mb": start / MB, "rss_after_each_mb": after, "peak_rss_mb": peak_rss() / MB,
            "logs_of_one_batch_mb": logs_mb, "flights": len(rows)}


def run_phase(name: str, *extra: str) -> dict:
    here = os.path.dirname(os.path.abspath(__file__))
    out = subprocess.run([sys.executable, os.path.abspath(__file__), "--phase", name, *extra],
                         capture_output=True, text=True, cwd=here, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--flights", type=int, default=120, help="fly() calls in the sweep phase")
    ap.add_argument("--batches", type=int, default=3)
    ap.add_argument("--phase", choices=("flight60", "sweep", "batches"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.phase:
        result = {"flight60": phase_flight60, "sweep": lambda: phase_sweep(args.flights),
                  "batches": lambda: phase_batches(args.batches)}[args.phase]()
        print(json.dumps(result))
        return

    from bench_loop import machine
    from results import figure, save

    print(f"machine: {machine()}\n")
    f = run_phase("flight60")
    print(f"60 s flight ({f['steps']} control steps, {f['wall_s']:.2f} s wall):")
    print(f"  FlightLog.nbytes           {f['log_mb']:8.2f} MB ({f['bytes_per_step']:.0f} bytes a step)  "
          f"target < {LOG_TARGET_MB:g} MB: {'MET' if f['log_mb'] < LOG_TARGET_MB else 'MISSED'}")
    print(f"  tracemalloc peak, the run  {f['traced_peak_mb']:8.2f} MB (the log's bytes and the reference table)")
    print(f"  peak RSS                   {f['peak_rss_mb']:8.2f} MB ({f['peak_over_before_mb']:.2f} MB over the "
          f"{f['rss_before_mb']:.1f} MB before the run)")

    s = run_phase("sweep", "--flights", str(args.flights))
    marks = ", ".join(f"{k}: {v:.1f}" for k, v in s["rss_after"].items())
    print(f"\nsweep: {s['flights']} fly() calls in a row ({s['ok']} reached the goal)")
    print(f"  RSS MB after flight n      {marks}  (start {s['rss_start_mb']:.1f})")
    print(f"  RSS slope, second half     {s['slope_mb_per_100_flights']:+.2f} MB per 100 flights; "
          f"peak RSS {s['peak_rss_mb']:.1f} MB")

    b = run_phase("batches", "--batches", str(args.batches))
    after = ", ".join(f"{x:.1f}" for x in b["rss_after_each_mb"])
    print(f"\nfly_batch of 64 flights, {args.batches} times ({b['flights']} flights)")
    print(f"  RSS MB after each batch    {after}  (start {b['rss_start_mb']:.1f}); peak RSS "
          f"{b['peak_rss_mb']:.1f} MB; one batch's 64 logs {b['logs_of_one_batch_mb']:.1f} MB")
    save("bench_memory", [
        figure("a 60 s flight's log (FlightLog.nbytes)", f["log_mb"], "MB", target=f"< {LOG_TARGET_MB:g}",
               met=f["log_mb"] < LOG_TARGET_MB),
        figure(f"memory over {s['flights']} fly() calls in a row (slope of RSS)", s["slope_mb_per_100_flights"],
               "MB per 100 flights", target=f"< {GROWTH_TARGET_MB:g} (a leaked log is ~1 MB a flight)",
               met=s["slope_mb_per_100_flights"] < GROWTH_TARGET_MB)])


if __name__ == "__main__":
    main()
