"""Many flights at once: fly_batch against one Simulator.run after another (issue target 3).

    python benchmarks/bench_batch.py                   # 64 planned map flights, 3 repeats
    python benchmarks/bench_batch.py --flights 64 --repeats 5 --threads 2

The workload: every shipped map at 1.0, 1.5 and 2.0 m/s, cycled to --flights flights (planned
once, untimed), so flights differ in scene and length and end on their own. Each repeat runs,
interleaved: fly_batch on one core (threads=0), then each flight by Simulator.run, for every
engine installed. Printed: medians of wall and CPU time, the aggregate real-time factor
(simulated seconds of all flights / wall seconds), and, from the first repeat, a check that
the batch's flights equal Simulator.run's (statuses, messages, every log array bit for bit).
Then the batch size at which fly_batch overtakes Simulator.run, for sweeps to pick a path.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
from bench_loop import engines, machine, median, timed
from results import figure, save

from quadsim.planning.pipeline import plan
from quadsim.sim import SimConfig, Simulator
from quadsim.sim.batch import fly_batch
from quadsim.world import load_world, shipped_maps

REALTIME_TARGET = 300.0  # x real time per core, aggregated over 64 flights
SPEEDS = (1.0, 1.5, 2.0)


def workload(n: int, maps=None):
    """n (world, trajectory) pairs cycling over maps x SPEEDS."""
    paths = shipped_maps() if maps is None else maps
    worlds = [load_world(p) for p in paths]
    pairs = [(w, s) for s in SPEEDS for w in worlds]
    plans = {}
    out = []
    for i in range(n):
        w, s = pairs[i % len(pairs)]
        key = (w.name, s)
        if key not in plans:
            plans[key] = plan(w, speed=s).trajectory
        out.append((w, plans[key]))
    return out


def same(a, b) -> bool:
    if (a.status, a.message, a.collided_with, a.end_time) != (b.status, b.message, b.collided_with, b.end_time):
        return False
    return all(np.array_equal(getattr(a.log, f.name), getattr(b.log, f.name))
               for f in dataclasses.fields(a.log))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--flights", type=int, default=64)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=0, help="also time fly_batch with this many threads")
    ap.add_argument("--no-crossover", action="store_true", help="skip the batch-size scan")
    args = ap.parse_args(argv)

    print(f"machine: {machine()}")
    jobs = workload(args.flights)
    worlds = list({id(w): w for w, _ in jobs}.values())
    sims = {e: {id(w): Simulator(w, SimConfig(engine=e)) for w in worlds} for e in engines()}
    py = sims["python"]
    for e in sims:  # warm up: numba compiles or loads its cache
        sims[e][id(jobs[0][0])].run(jobs[0][1])

    batch_engines = ["numba"] if "numba" in sims else []  # engine python: fly_batch flies one by one

    def batch(threads=0, engine="numba"):
        return fly_batch([py[id(w)] for w, _ in jobs], [t for _, t in jobs], threads=threads, engine=engine)

    def sequential(engine):
        return [sims[engine][id(w)].run(t) for w, t in jobs]

    reference = sequential("python")
    identical = {}
    for e in batch_engines:
        flights = batch(engine=e)
        identical[e] = all(same(a, b) for a, b in zip(flights, reference))
    flights = reference
    steps = sum(len(f.log) for f in flights)
    sim_seconds = sum(len(f.log) * py[id(w)].config.control_dt for f, (w, _) in zip(flights, jobs))
    statuses = {}
    for f in flights:
        statuses[str(f.status)] = statuses.get(str(f.status), 0) + 1
    print(f"workload: {len(jobs)} flights over {len(worlds)} maps x {len(SPEEDS)} speeds; {steps} control "
          f"steps, {sim_seconds:.1f} s simulated; lengths {min(len(f.log) for f in flights)}.."
          f"{max(len(f.log) for f in flights)} steps; {statuses}")
    for e in batch_engines:
        print(f"fly_batch (engine {e}) equals Simulator.run flight for flight (status, message, every log "
              f"array bit for bit): {identical[e]}")
    print()

    variants = [(f"fly_batch {e}, 1 core", lambda e=e: batch(0, e)) for e in batch_engines]
    if args.threads > 1:
        variants += [(f"fly_batch {e}, threads={args.threads}", lambda e=e: batch(args.threads, e))
                     for e in batch_engines]
    variants += [(f"Simulator.run x{len(jobs)}, engine {e}", lambda e=e: sequential(e)) for e in sims]
    wall = {name: [] for name, _ in variants}
    cpu = {name: [] for name, _ in variants}
    for _ in range(args.repeats):
        for name, fn in variants:
            w, c, _ = timed(fn)
            wall[name].append(w)
            cpu[name].append(c)
    print(f"{'':36s} {'wall s':>8s} {'cpu s':>8s} {'x real time':>12s} {'us/flight-step':>15s}")
    for name, _ in variants:
        w = median(wall[name])
        print(f"{name:36s} {w:8.3f} {median(cpu[name]):8.3f} {sim_seconds / w:12.0f} {w / steps * 1e6:15.2f}")
    print(f"target: >= {REALTIME_TARGET:g}x real time per core over 64 flights:")
    for e in batch_engines:
        rt = sim_seconds / median(wall[f"fly_batch {e}, 1 core"])
        rt_cpu = sim_seconds / median(cpu[f"fly_batch {e}, 1 core"])
        print(f"  engine {e}: {'MET' if rt >= REALTIME_TARGET else 'MISSED'} ({rt:.0f}x wall, {rt_cpu:.0f}x by CPU time)")
    figures = [figure(f"{len(jobs)} flights by fly_batch, engine {e}, one core",
                      sim_seconds / median(cpu[f"fly_batch {e}, 1 core"]), "x real time (CPU time)",
                      target=f">= {REALTIME_TARGET:g}",
                      met=sim_seconds / median(cpu[f"fly_batch {e}, 1 core"]) >= REALTIME_TARGET)
               for e in batch_engines]
    figures += [figure(f"fly_batch engine {e}: flights equal Simulator.run's bit for bit", float(identical[e]),
                       "(1 = yes)", target="1", met=identical[e]) for e in batch_engines]
    save("bench_batch", figures)

    if args.no_crossover:
        return
    print("\nbatch size scan, one map (map1, 1.5 m/s), wall us per flight-step (medians):")
    map1 = next(p for p in shipped_maps() if p.stem == "map1")
    world = load_world(map1)
    trajectory = plan(world, speed=1.5).trajectory
    sim = Simulator(world)
    n_steps = len(sim.run(trajectory).log)
    heads = "".join(f" {'fly_batch ' + e:>16s}" for e in batch_engines)
    print(f"  {'flights':>8s}{heads} {'Simulator.run':>14s}   (python engine)")
    for n in (1, 2, 4, 8, 16, 32, 64, 128):
        b = {e: [] for e in batch_engines}
        s = []
        for _ in range(args.repeats):
            for e in batch_engines:
                b[e].append(timed(lambda: fly_batch([sim] * n, [trajectory] * n, engine=e))[0])
            s.append(timed(lambda: [sim.run(trajectory) for _ in range(n)])[0])
        per = lambda xs: median(xs) / (n * n_steps) * 1e6  # noqa: E731
        cells = "".join(f" {per(b[e]):16.2f}" for e in batch_engines)
        print(f"  {n:8d}{cells} {per(s):14.2f}")


if __name__ == "__main__":
    main()
