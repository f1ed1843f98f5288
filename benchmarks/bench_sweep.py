"""Sweep throughput on 1 and 2 workers, and the full sweep over every shipped map.

    python benchmarks/bench_sweep.py                      # both parts (about 4 minutes on 2 cores)
    python benchmarks/bench_sweep.py --part throughput --repeats 5
    python benchmarks/bench_sweep.py --part sweep --out sweep.csv --plot sweep.png

1. Throughput: the same 360 flights (every shipped map, 1 to 8 m/s in steps of 0.5, both
   planners, twice) flown by a pool of 1 worker and of 2, each one flight at a time
   (--batch 1) and batched (the default: chunks through fly_batch), interleaved,
   `--repeats` times each; prints the median flights a second of each, over the whole run
   (pool start-up included) and from the first row to the last (steady state), batched
   against per flight, and 2 workers against 1 against the target (two workers on two
   cores: at least 1.7x one).
2. The sweep: every shipped map at 1 to 8 m/s in steps of 0.5, report and default planners,
   on all cores; prints the summary table per map and planner (the README now shows
   bench_planners.py's, over report, default and fast at 1 to 16 m/s).
Wall times depend on the machine and its load (printed: on a shared machine, other work
takes cores from the 2-worker runs); the numbers are medians.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from results import figure, save

from quadsim import sweep
from quadsim.world import shipped_maps

THROUGHPUT_TARGET = 1.7  # two workers against one, on two cores
THROUGHPUT_SPEEDS = "1:8:0.5"
THROUGHPUT_REPEAT = 2  # flights a setting: enough flights that pool start-up (~0.5 s) is a few %
SWEEP_SPEEDS = "1:8:0.5"
PLANNERS = ("report", "default")
BATCHES = (1, None)  # --batch 1 (each flight on its own) and the default (batched where faster)
BATCH_NAMES = {1: "per flight", None: "batched"}


def throughput(repeats: int) -> list[dict]:
    """Prints the throughput table; returns 2 workers against 1 as figures (whole run)."""
    tasks = sweep.make_tasks(shipped_maps(), sweep.parse_speeds(THROUGHPUT_SPEEDS), PLANNERS, THROUGHPUT_REPEAT)
    load_before = os.getloadavg()[0]
    runs = [(w, b) for w in (1, 2) for b in BATCHES]
    whole: dict[tuple, list[float]] = {run: [] for run in runs}  # flights/s over the whole run
    steady: dict[tuple, list[float]] = {run: [] for run in runs}  # flights/s from the first row to the last
    for _ in range(repeats):
        for workers, batch in runs:
            t0 = time.perf_counter()
            done = [time.perf_counter() for _ in sweep.run_tasks(tasks, workers=workers, batch=batch)]
            whole[workers, batch].append(len(done) / (done[-1] - t0))
            steady[workers, batch].append((len(done) - 1) / (done[-1] - done[0]))
    sizes = {b: sweep.chunk_size(b, len(tasks), w) for w, b in runs}
    print(f"throughput: {len(tasks)} flights ({len(shipped_maps())} maps x speeds {THROUGHPUT_SPEEDS} x "
          f"{len(PLANNERS)} planners x {THROUGHPUT_REPEAT}), medians of {repeats} runs, flights/s; "
          f"load average {load_before:.2f} before (other work takes cores from the 2-worker runs); "
          f"per flight: --batch 1; batched: the default (chunks of {sizes[None]})")
    figures = []
    for name, rates in (("whole run, pool start-up included", whole), ("steady state, first row to last", steady)):
        med = {run: statistics.median(r) for run, r in rates.items()}
        print(f"  {name}:")
        for workers in (1, 2):
            one, many = med[workers, 1], med[workers, None]
            print(f"    {workers} worker{'s' if workers > 1 else ''}: per flight {one:.2f}, batched {many:.2f}: "
                  f"{many / one:.2f}x")
        for batch in BATCHES:
            one, two = med[1, batch], med[2, batch]
            verdict = "meets" if two / one >= THROUGHPUT_TARGET else "misses"
            best = max(rates[2, batch]) / max(rates[1, batch])  # the runs least disturbed by other work
            print(f"    {BATCH_NAMES[batch]}, 2 workers against 1: {two / one:.2f}x ({verdict} the target of "
                  f"{THROUGHPUT_TARGET}x; best runs {best:.2f}x)")
            if rates is whole:
                figures.append(figure(f"sweep of {len(tasks)} flights, {BATCH_NAMES[batch]}: 2 workers against 1",
                                      two / one, "x", target=f">= {THROUGHPUT_TARGET:g}",
                                      met=two / one >= THROUGHPUT_TARGET))
        for run, r in rates.items():
            print(f"    runs, {run[0]} worker{'s' if run[0] > 1 else ''}, {BATCH_NAMES[run[1]]}: "
                  f"{', '.join(f'{x:.2f}' for x in r)}")
    return figures


def full_sweep(out: Path, plot: Path | None) -> None:
    tasks = sweep.make_tasks(shipped_maps(), sweep.parse_speeds(SWEEP_SPEEDS), PLANNERS)
    t0 = time.perf_counter()
    with sweep.RowTable(out) as table:
        sweep.run_sweep(tasks, table)
    elapsed = time.perf_counter() - t0
    rows = list(sweep.read_table(out))
    print(f"\nsweep: {len(rows)} flights (every shipped map x speeds {SWEEP_SPEEDS} x {', '.join(PLANNERS)}) "
          f"in {elapsed:.1f} s on {sweep.default_workers()} workers; rows in {out}\n")
    print(sweep.summary_markdown(sweep.summarize(rows)))
    statuses: dict[str, int] = {}
    for r in rows:
        statuses[r["status"]] = statuses.get(r["status"], 0) + 1
    print("\nstatuses: " + ", ".join(f"{k} {v}" for k, v in sorted(statuses.items())))
    if plot is not None:
        print(f"plot in {sweep.plot_sweep(rows, plot)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--part", choices=("throughput", "sweep", "all"), default="all")
    parser.add_argument("--repeats", type=int, default=3, help="throughput runs per worker count (default 3)")
    parser.add_argument("--out", type=Path, default=None,
                        help="rows of the full sweep (default: a temporary CSV)")
    parser.add_argument("--plot", type=Path, default=None, help="plot the full sweep to this PNG")
    args = parser.parse_args()
    if args.part in ("throughput", "all"):
        save("bench_sweep", throughput(args.repeats))
    if args.part in ("sweep", "all"):
        with tempfile.TemporaryDirectory() as tmp:
            full_sweep(args.out or Path(tmp) / "sweep.csv", args.plot)


if __name__ == "__main__":
    main()
