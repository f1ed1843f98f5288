"""Planners against each other: every shipped map, report / default / fast, 1 to 16 m/s.

    python benchmarks/bench_planners.py                 # both parts (a few minutes on 2 cores)
    python benchmarks/bench_planners.py --part sweep --out planners.csv
    python benchmarks/bench_planners.py --part planning --repeats 9

1. The sweep: every shipped map x planners report, default, fast x requested speeds 1..16 m/s
   (step 1), flown headless on every core. Prints (Markdown) a summary per map and planner
   (flights at the goal, highest speed without failure, the fastest safe flight with its
   requested and achieved mean speed, and its ratio to the report planner's fastest safe flight),
   then the full table: per map and planner, each speed's flight time and achieved mean speed,
   or the status of a failed flight, and a * where the request was capped.
2. Planning time of the fast planner on every shipped map: median of --repeats runs (the first,
   cold run excluded), against the 100 ms target.
Wall times depend on the machine and its load (printed first); flight results do not.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

from results import figure, save

from quadsim import sweep
from quadsim.planning.pipeline import plan
from quadsim.world import load_world, shipped_maps

PLANNERS = ("report", "default", "fast")
SPEEDS = "1:16:1"
PLANNING_TARGET_MS = 100.0
RATIO_TARGET_MEAN, RATIO_TARGET_EACH = 0.6, 0.75  # fast's fastest safe flight against report's


def machine() -> str:
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    cpu = next((line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                if line.startswith("model name")), platform.processor()) if Path("/proc/cpuinfo").exists() else ""
    return (f"commit {commit or '?'}, {cpu}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}, "
            f"Python {platform.python_version()}")


def run_sweep(out: Path) -> list[dict]:
    tasks = sweep.make_tasks(shipped_maps(), sweep.parse_speeds(SPEEDS), PLANNERS)
    t0 = time.perf_counter()
    with sweep.RowTable(out) as table:
        sweep.run_sweep(tasks, table)
    rows = list(sweep.read_table(out))
    print(f"sweep: {len(rows)} flights (every shipped map x {', '.join(PLANNERS)} x speeds {SPEEDS} m/s) in "
          f"{time.perf_counter() - t0:.0f} s on {sweep.default_workers()} workers; rows in {out}\n")
    print(summary_table(rows))
    print()
    print(full_table(rows))
    return rows


def sweep_figures(rows) -> list[dict]:
    """Failures of default and fast, and fast's fastest safe flight against report's."""
    groups = _groups(rows)
    figures = []
    for planner in ("default", "fast"):
        failed = sum(r["status"] != sweep.OK for r in rows if r["planner"] == planner)
        n = sum(r["planner"] == planner for r in rows)
        figures.append(figure(f"planner {planner}: failed flights of {n} at 1-16 m/s", failed, "flights",
                              target="0", met=failed == 0))
    ratios = []
    for (map_name, planner), group in groups.items():
        best, report = _fastest(group), _fastest(groups.get((map_name, "report"), []))
        if planner == "fast" and best and report:
            ratios.append(best["flight_time"] / report["flight_time"])
    if ratios:
        figures.append(figure("planner fast: fastest safe flight / report's, mean over maps", statistics.mean(ratios),
                              "x", target=f"<= {RATIO_TARGET_MEAN:g}", met=statistics.mean(ratios) <= RATIO_TARGET_MEAN))
        figures.append(figure("planner fast: fastest safe flight / report's, worst map", max(ratios), "x",
                              target=f"<= {RATIO_TARGET_EACH:g}", met=max(ratios) <= RATIO_TARGET_EACH))
    return figures


def _groups(rows):
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["map"], r["planner"]), []).append(r)
    return {k: sorted(v, key=lambda r: r["speed"]) for k, v in sorted(groups.items())}


def _fastest(rows) -> dict | None:
    ok = [r for r in rows if r["status"] == sweep.OK]
    return min(ok, key=lambda r: (r["flight_time"], r["speed"])) if ok else None


def summary_table(rows) -> str:
    groups = _groups(rows)
    lines = ["| map | planner | reached goal | failed | highest speed without failure (m/s) | fastest safe flight (s) "
             "| requested (m/s) | achieved mean (m/s) | / report's |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    ratios: dict[str, list[float]] = {}
    for (map_name, planner), group in groups.items():
        best, report = _fastest(group), _fastest(groups.get((map_name, "report"), []))
        failed = [r for r in group if r["status"] != sweep.OK]
        ok_speeds = [r["speed"] for r in group if r["speed"] < min((f["speed"] for f in failed), default=1e9)]
        ratio = best["flight_time"] / report["flight_time"] if best and report else None
        if ratio is not None:
            ratios.setdefault(planner, []).append(ratio)
        lines.append(f"| {map_name} | {planner} | {len(group) - len(failed)}/{len(group)} | {len(failed)} | "
                     f"{max(ok_speeds) if ok_speeds else '-'} | "
                     + (f"{best['flight_time']:.2f} | {best['speed']:g} | {best['mean_speed']:.2f} | {ratio:.2f} |"
                        if best else "- | - | - | - |"))
    lines.append("")
    for planner, r in ratios.items():
        if planner == "report":
            continue
        line = f"{planner}: fastest safe flight / report's: mean {statistics.mean(r):.3f}, worst {max(r):.3f}"
        if planner == "fast":
            verdict = "meets" if statistics.mean(r) <= RATIO_TARGET_MEAN and max(r) <= RATIO_TARGET_EACH else "misses"
            line += f" ({verdict} the target: <= {RATIO_TARGET_MEAN} on average, <= {RATIO_TARGET_EACH} on every map)"
        lines.append(line)
    return "\n".join(lines)


def full_table(rows) -> str:
    groups = _groups(rows)
    speeds = sorted({r["speed"] for r in rows})
    lines = ["| map | planner | " + " | ".join(f"{v:g} m/s" for v in speeds) + " |",
             "| --- | --- | " + " | ".join("---" for _ in speeds) + " |"]
    for (map_name, planner), group in groups.items():
        by_speed = {r["speed"]: r for r in group}
        cells = []
        for v in speeds:
            r = by_speed.get(v)
            if r is None:
                cells.append("")
            elif r["status"] == sweep.OK:
                capped = "*" if r.get("speed_capped") else ""
                cells.append(f"{r['flight_time']:.2f} s, {r['mean_speed']:.2f}{capped}")
            else:
                cells.append(f"**{r['status']}**")
        lines.append(f"| {map_name} | {planner} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def planning_time(repeats: int) -> list[dict]:
    print(f"\nplanning time, fast planner at 16 m/s, median of {repeats} runs after a cold one, ms of wall "
          f"and of CPU time (on a loaded machine, wall time includes waiting for a core; target "
          f"{PLANNING_TARGET_MS:g} ms):")
    worst = {"wall": 0.0, "cpu": 0.0}
    for path in shipped_maps():
        world = load_world(path)
        plan(world, 16.0, "fast")
        wall, cpu = [], []
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            plan(world, 16.0, "fast")
            wall.append((time.perf_counter() - t0) * 1e3)
            cpu.append((time.process_time() - c0) * 1e3)
        medians = {"wall": statistics.median(wall), "cpu": statistics.median(cpu)}
        worst = {k: max(worst[k], v) for k, v in medians.items()}
        print(f"  {path.stem:12s} wall {medians['wall']:6.1f} (min {min(wall):.1f}), cpu {medians['cpu']:6.1f}")
    for kind, value in worst.items():
        print(f"  worst median, {kind}: {value:.1f} ms: {'meets' if value <= PLANNING_TARGET_MS else 'misses'} "
              "the target")
    return [figure("planner fast: planning a shipped map, slowest median (wall)", worst["wall"], "ms",
                   target=f"<= {PLANNING_TARGET_MS:g}", met=worst["wall"] <= PLANNING_TARGET_MS)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--part", choices=("sweep", "planning", "all"), default="all")
    parser.add_argument("--repeats", type=int, default=7, help="planning runs per map (default 7)")
    parser.add_argument("--out", type=Path, default=None, help="rows of the sweep (default: a temporary CSV)")
    args = parser.parse_args()
    print(machine() + "\n")
    figures = []
    if args.part in ("sweep", "all"):
        with tempfile.TemporaryDirectory() as tmp:
            figures += sweep_figures(run_sweep(args.out or Path(tmp) / "planners.csv"))
    if args.part in ("planning", "all"):
        figures += planning_time(args.repeats)
    save("bench_planners" if args.part == "all" else f"bench_planners_{args.part}", figures)


if __name__ == "__main__":
    main()
