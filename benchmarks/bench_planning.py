"""Planning speed: medians over repeats against the targets of the planner issue.

    python benchmarks/bench_planning.py            # everything (about a minute on 2 cores)
    python benchmarks/bench_planning.py --repeats 5

Prints, with targets:
  1. the whole pipeline (plan()) on every shipped map, default and report planners;
  2. A* alone on a 200 x 200 x 60 random forest (2.4 M voxels);
  3. minimum snap alone with 200 segments;
  4. planning time against voxel count, 1e4 to 1e7 voxels (the forest at finer resolutions);
  5. the same for every generated kind (quadsim generate) scaled up at 0.2 m, with a flight of
     each 1e7 voxel plan (`--generated` runs this part alone).
Wall times depend on the machine and its load; the numbers are medians, the first (cold)
run is shown separately where it differs (page faults on the first large allocation).
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from results import figure, save

from quadsim.errors import PlanningError
from quadsim.planning.astar import astar
from quadsim.planning.minsnap import minimum_snap
from quadsim.planning.occupancy import build_occupancy
from quadsim.planning.pipeline import PLANNERS, STAGES, _free_voxels, plan
from quadsim.world import load_world, shipped_maps, world_from_dict

PIPELINE_TARGET_MS = 50.0
ASTAR_TARGET_S = 0.3
MINSNAP_TARGET_MS = 2.0
FOREST_SIZE = (20.0, 20.0, 6.0)  # m; at 0.1 m this is the 200 x 200 x 60 grid
FOREST_TREES = 300  # square trunks 0.2-0.6 m wide, floor to ceiling: about 16% of the floor
FOREST_START, FOREST_GOAL = (0.5, 0.5, 1.0), (19.5, 19.5, 5.0)


def forest(resolution: float, seed: int = 0):
    """A seeded random forest World (margin 0.1 m), trunks kept clear of start and goal."""
    rng = np.random.default_rng(seed)
    blocks = []
    while len(blocks) < FOREST_TREES:
        w = rng.uniform(0.2, 0.6)
        x, y = rng.uniform(0, FOREST_SIZE[0] - w), rng.uniform(0, FOREST_SIZE[1] - w)
        if min(np.hypot(x - p[0], y - p[1]) for p in (FOREST_START, FOREST_GOAL)) < 1.5:
            continue
        blocks.append({"extents": [x, x + w, y, y + w, 0.0, FOREST_SIZE[2]]})
    return world_from_dict({"bounds": {"extents": [0, FOREST_SIZE[0], 0, FOREST_SIZE[1], 0, FOREST_SIZE[2]]},
                            "blocks": blocks, "start": list(FOREST_START), "goal": list(FOREST_GOAL),
                            "resolution": resolution, "margin": 0.1}, name="forest-bench")


def timed(fn, repeats: int):
    """(first run s, median of the following `repeats` runs s, last result)."""
    t0 = time.perf_counter()
    result = fn()
    first = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return first, statistics.median(times), result


def bench_pipeline(repeats: int) -> dict[str, tuple[str, float]]:
    """Prints the table; returns each planner's slowest map and its median total, ms."""
    print(f"1. whole pipeline, plan(world, 1.5 m/s): median of {repeats} (target <= {PIPELINE_TARGET_MS:g} ms)")
    print(f"   {'map':12s} {'planner':8s} {'voxels':>7s} {'total':>7s}  " +
          " ".join(f"{s:>9s}" for s in STAGES) + "  repairs ok")
    worst: dict[str, tuple[str, float]] = {}
    for path in shipped_maps():
        world = load_world(path)
        for name in PLANNERS:
            runs = [plan(world, 1.5, name) for _ in range(repeats + 1)][1:]
            med = {k: statistics.median(r.timings_ms[k] for r in runs) for k in runs[0].timings_ms}
            ok = "yes" if med["total"] <= PIPELINE_TARGET_MS else "NO"
            print(f"   {path.stem:12s} {name:8s} {np.prod(world.grid_shape()):7d} {med['total']:6.1f}ms "
                  + " ".join(f"{med[s]:9.1f}" for s in STAGES) + f"  {runs[0].repairs:7d} {ok}")
            if med["total"] > worst.get(name, ("", -1.0))[1]:
                worst[name] = (path.stem, med["total"])
    return worst


def bench_astar(repeats: int) -> dict[str, float]:
    """Prints the table; returns the median seconds of each planner's search."""
    world = forest(0.1)
    t0 = time.perf_counter()
    grid = _free_voxels(build_occupancy(world), np.stack([world.start, world.goal]))
    build = time.perf_counter() - t0
    print(f"\n2. A* on a {' x '.join(map(str, grid.shape))} forest ({grid.occupied.size / 1e6:.1f} M voxels, "
          f"{1 - grid.free_fraction:.0%} occupied after inflation; grid built in {build:.2f} s), "
          f"median of {repeats} (target <= {ASTAR_TARGET_S} s)")
    seconds = {}
    for heuristic, cutting, who in (("octile", False, "default planner"),
                                    ("octile", True, "plain 26-connected"),
                                    ("euclidean", True, "report planner")):
        first, med, path = timed(lambda: astar(grid, world.start, world.goal, heuristic, cutting),
                                 repeats)
        print(f"   {heuristic:9s} corner cutting {'on ' if cutting else 'off'} ({who:18s}) "
              f"median {med:.3f} s (first run {first:.3f} s), {path.expansions:7d} expansions, "
              f"cost {path.cost:.2f} m  {'yes' if med <= ASTAR_TARGET_S else 'NO'}")
        seconds[who] = med
    return seconds


def bench_minsnap(repeats: int) -> float:
    rng = np.random.default_rng(0)
    waypoints = np.cumsum(rng.uniform(-1, 1, (201, 3)), axis=0)
    durations = rng.uniform(0.3, 2.0, 200)
    _, med, _ = timed(lambda: minimum_snap(waypoints, durations), 20 * repeats)
    print(f"\n3. minimum snap, 200 segments (1600 x 1600 banded system): median {med * 1e3:.2f} ms  "
          f"target <= {MINSNAP_TARGET_MS:g} ms: {'yes' if med * 1e3 <= MINSNAP_TARGET_MS else 'NO'}")
    return med * 1e3


def bench_scaling(repeats: int) -> None:
    print("\n4. planning time vs voxel count (the forest above at finer resolutions, default "
          f"planner, 1.5 m/s), median of {repeats} (1 run from 3e6 voxels)")
    print(f"   {'voxels':>9s} {'res m':>6s} {'total':>9s}  " + " ".join(f"{s:>9s}" for s in STAGES)
          + f" {'waypoints':>9s}")
    volume = float(np.prod(FOREST_SIZE))
    for target in (1e4, 3e4, 1e5, 3e5, 1e6, 3e6, 1e7):
        res = (volume / target) ** (1 / 3)
        world = forest(res)
        n = 1 if target >= 3e6 else repeats
        try:
            runs = [plan(world, 1.5) for _ in range(n + (1 if n > 1 else 0))][-n:]
        except PlanningError as e:  # voxels as wide as the gaps: no trajectory certifiably clear
            print(f"   {np.prod(world.grid_shape()):9d} {res:6.3f}  no plan: {e}")
            continue
        med = {k: statistics.median(r.timings_ms[k] for r in runs) for k in runs[0].timings_ms}
        print(f"   {np.prod(world.grid_shape()):9d} {res:6.3f} {med['total']:7.0f}ms  "
              + " ".join(f"{med[s]:9.1f}" for s in STAGES) + f" {len(runs[0].waypoints):9d}")


def scaled_map(kind: str, voxels: float, seed: int = 0) -> dict:
    """A generated map of `kind` at 0.2 m with about `voxels` voxels: the kind's default map
    scaled by k in every direction, its obstacle count growing with it (density, lots and cells
    stay; walls and hoops grow k-fold, hoops k times as large)."""
    from quadsim.world.generate import GENERATORS, generate

    module = GENERATORS[kind]
    size = np.asarray(module.DEFAULT_SIZE)
    k = (voxels / (np.prod(size) / 0.2**3)) ** (1 / 3)
    options = {name: default for name, (default, _) in module.OPTIONS.items()}
    if kind == "windows":
        options["walls"] = max(1, round(options["walls"] * k))
    if kind == "hoops":
        options.update(hoops=max(1, round(options["hoops"] * k)), radius=options["radius"] * k,
                       bend=options["bend"] * k)
    return generate(kind, seed, size=size * k, **options)


def bench_generated(repeats: int) -> None:
    from quadsim.sim import Simulator
    from quadsim.world.generate import GENERATORS

    print(f"\n5. generated maps at 0.2 m, default planner at 1.5 m/s: generation (with its A* check), "
          f"planning (median of {repeats}, 1 run from 3e6 voxels) and, at 1e7, one flight")
    print(f"   {'kind':8s} {'voxels':>9s} {'obstacles':>9s} {'generate':>9s} {'plan':>8s} {'occupancy':>9s} "
          f"{'astar':>8s} {'flight':>32s}")
    for kind in GENERATORS:
        for target in (1e5, 1e6, 1e7):
            t0 = time.perf_counter()
            world = world_from_dict(scaled_map(kind, target), name=kind)
            gen = time.perf_counter() - t0
            n = 1 if target >= 3e6 else repeats
            runs = [plan(world, 1.5) for _ in range(n)]
            med = {k: statistics.median(r.timings_ms[k] for r in runs) for k in runs[0].timings_ms}
            flown = ""
            if target == 1e7:
                t0 = time.perf_counter()
                flight = Simulator(world).run(runs[0].trajectory)
                flown = f"{flight.status} {flight.end_time:.0f} s in {time.perf_counter() - t0:.1f} s"
            print(f"   {kind:8s} {np.prod(world.grid_shape()):9d} {len(world.blocks) + len(world.shapes):9d} "
                  f"{gen:8.2f}s {med['total'] / 1e3:7.2f}s {med['occupancy'] / 1e3:8.2f}s "
                  f"{med['astar'] / 1e3:7.2f}s {flown:>32s}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=7, help="timed runs per case (median)")
    parser.add_argument("--generated", action="store_true", help="only part 5, the generated maps")
    parser.add_argument("--quick", action="store_true", help="parts 1-3 only (the ones with targets)")
    args = parser.parse_args()
    if args.generated:
        bench_generated(max(1, args.repeats // 2))
        return
    worst = bench_pipeline(args.repeats)
    astar_s = bench_astar(args.repeats)
    minsnap_ms = bench_minsnap(args.repeats)
    figures = [figure(f"planning, slowest shipped map, planner {name} ({where})", ms, "ms",
                      target=f"<= {PIPELINE_TARGET_MS:g}", met=ms <= PIPELINE_TARGET_MS)
               for name, (where, ms) in worst.items()]
    figures += [figure(f"A* on a 200 x 200 x 60 forest, {who}", s, "s", target=f"<= {ASTAR_TARGET_S:g}",
                       met=s <= ASTAR_TARGET_S) for who, s in astar_s.items() if who != "plain 26-connected"]
    figures.append(figure("minimum snap, 200 segments", minsnap_ms, "ms", target=f"<= {MINSNAP_TARGET_MS:g}",
                          met=minsnap_ms <= MINSNAP_TARGET_MS))
    save("bench_planning", figures)
    if not args.quick:
        bench_scaling(max(1, args.repeats // 2))
        bench_generated(max(1, args.repeats // 2))


if __name__ == "__main__":
    main()
