"""The built-in controllers on every shipped map: at the goal, flight time, planned mean speed, error.

    python benchmarks/bench_controllers.py              # 1.5 m/s asked (about a minute on one core)
    python benchmarks/bench_controllers.py --speed 3

Each map is flown with `quadsim.fly(world, speed, controller=..., planner=...)` by se3,
mellinger and pid on the default planner, and pid on the fast one. The plan keeps within the
limits a controller declares (pid: 1 m/s, 15 degrees), so a cell marked * was slowed below
the request. Prints (Markdown) one table, maps by controller: flight time, planned mean speed,
mean distance from the reference and largest distance from the planned path
(quadsim.record.metrics.path_deviation), or the status of a failed flight, then the CPU
seconds each column took (planning and flying; the machine, printed first, may be shared).
Flight results are deterministic; times are not.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from bench_planners import machine
from results import figure, save

import quadsim
from quadsim.record.metrics import path_deviation
from quadsim.sim.flightlog import Status
from quadsim.world import shipped_maps

COLUMNS = (("se3", "default"), ("mellinger", "default"), ("pid", "default"), ("pid", "fast"))


def fly_cell(name: str, speed: float, controller: str, planner: str) -> tuple[str, bool, float]:
    """(the table cell, reached the goal, CPU seconds) of one flight."""
    t0 = time.process_time()
    result = quadsim.fly(quadsim.load_world(name), speed=speed, controller=controller, planner=planner)
    cpu = time.process_time() - t0
    log = result.flight.log
    error = np.linalg.norm(log.position - log.desired_position, axis=1) * 100.0
    if result.flight.status is not Status.REACHED_GOAL:
        return f"{result.flight.status} at {log.time[-1]:.1f} s", False, cpu
    capped = "*" if result.plan.speed_capped else ""
    off_path = path_deviation(log.position, result.plan.trajectory).max() * 100.0
    return (f"{log.time[-1]:.1f} s, {result.plan.mean_speed:.2f} m/s{capped}, {error.mean():.1f} cm, "
            f"{off_path:.1f} cm"), True, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speed", type=float, default=1.5, help="requested speed, m/s (default 1.5)")
    args = parser.parse_args()
    print(machine())
    print()
    names = [path.stem for path in shipped_maps()]
    cells = {(name, column): fly_cell(name, args.speed, *column) for name in names for column in COLUMNS}
    header = [f"`{c}`" + ("" if p == "default" else f" (`--planner {p}`)") for c, p in COLUMNS]
    print(f"Asked for {args.speed:g} m/s; each cell: flight time, planned mean speed (* slowed below the "
          "request to the vehicle's and controller's limits), mean distance from the reference (where the "
          "trajectory is now), largest distance from the planned path (anywhere along it).\n")
    print("| map | " + " | ".join(header) + " |")
    print("| --- |" + " --- |" * len(COLUMNS))
    for name in names:
        print(f"| {name} | " + " | ".join(cells[name, column][0] for column in COLUMNS) + " |")
    reached = [sum(cells[name, column][1] for name in names) for column in COLUMNS]
    print("| at the goal | " + " | ".join(f"{n}/{len(names)}" for n in reached) + " |")
    cpu = [sum(cells[name, column][2] for name in names) for column in COLUMNS]
    print("| CPU s (all maps) | " + " | ".join(f"{s:.1f}" for s in cpu) + " |")
    save("bench_controllers", [
        figure(f"controller {c}" + ("" if p == "default" else f", planner {p}") + f": maps reached at {args.speed:g} m/s",
               n, f"of {len(names)}", target=f"{len(names)}", met=n == len(names))
        for (c, p), n in zip(COLUMNS, reached)])


if __name__ == "__main__":
    main()
