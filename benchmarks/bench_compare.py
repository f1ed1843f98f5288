"""The single-flight loop of another copy of quadsim against this one, alternated in one run.

    git archive REV quadsim | tar -x -C /tmp/old            # the code to compare with
    python benchmarks/bench_compare.py /tmp/old --rounds 5 --repeats 5

Each round runs one process on the other copy (PYTHONPATH=DIR) and one on this one; each
process times `--repeats` times, interleaved: a bare mj_step loop hovering in map1's scene,
then `Simulator.run` on map1 planned at 1.5 m/s with each engine. Printed per process: us a
control step (wall) and the median ratio to the bare loop, the figure machine load moves
least. Only the API both copies share is used (Simulator, SimConfig, load_world, plan).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def child(repeats: int) -> dict:
    import mujoco

    import quadsim
    from quadsim.planning.pipeline import plan
    from quadsim.sim import SimConfig, Simulator
    from quadsim.world import load_world

    world = load_world(ROOT / "maps" / "map1.json")
    trajectory = plan(world, speed=1.5).trajectory
    sims = {e: Simulator(world, SimConfig(engine=e)) for e in ("python", "numba")}
    for sim in sims.values():
        sim.run(trajectory)  # numba compiles or loads its cache here
    times = {"bare": [], **{e: [] for e in sims}}
    for _ in range(repeats):
        sim = sims["python"]
        data = mujoco.MjData(sim.model)
        data.qpos[0:3] = world.start
        data.act[:] = data.ctrl[:] = sim.vehicle.hover_thrust
        mujoco.mj_forward(sim.model, data)
        t0 = time.perf_counter()
        for _ in range(3000):
            mujoco.mj_step(sim.model, data)
        times["bare"].append((time.perf_counter() - t0) / 3000 * 1e6)
        for e, sim in sims.items():
            t0 = time.perf_counter()
            flight = sim.run(trajectory)
            times[e].append((time.perf_counter() - t0) / len(flight.log) * 1e6)
    out = {"quadsim": str(Path(quadsim.__file__).parent)}
    for e in ("bare", *sims):
        out[e] = statistics.median(times[e])
        if e != "bare":
            out[e + " / bare"] = statistics.median(a / b for a, b in zip(times[e], times["bare"]))
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("other", nargs="?", help="folder holding the other copy's quadsim package")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(child(args.repeats)))
        return
    rows = []
    for _ in range(args.rounds):
        for path in (args.other, None):
            env = dict(os.environ, PYTHONPATH=path) if path else dict(os.environ)
            out = subprocess.run([sys.executable, __file__, "--child", "--repeats", str(args.repeats)], env=env,
                                 capture_output=True, text=True, check=True)
            rows.append(json.loads(out.stdout))
            r = rows[-1]
            print(f"{r['quadsim']:40s} bare {r['bare']:5.2f} us  python {r['python']:6.2f} us "
                  f"({r['python / bare']:.2f}x bare)  numba {r['numba']:6.2f} us ({r['numba / bare']:.2f}x bare)")
    for who in (rows[0]["quadsim"], rows[1]["quadsim"]):
        mine = [r for r in rows if r["quadsim"] == who]
        print(f"median over rounds, {who}: python {statistics.median(r['python / bare'] for r in mine):.2f}x bare, "
              f"numba {statistics.median(r['numba / bare'] for r in mine):.2f}x bare")


if __name__ == "__main__":
    main()
