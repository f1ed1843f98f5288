"""The single-flight loop of another copy of quadsim against this one, alternated in one run.

    git archive REV quadsim | tar -x -C /tmp/old            # the code to compare with
    python benchmarks/bench_compare.py /tmp/old --rounds 5 --repeats 5

Each round runs one process on the other copy (PYTHONPATH=DIR) and one on this one; each
process times `--repeats` times, interleaved: a bare mj_step loop hovering in an open world,
`Simulator.run` of a 1 m circle at 1.5 m/s there (two laps, to the goal) with each engine,
the same flight in both copies whatever their planners, and the loop alone (a 10 s hover
with mj_step swapped for a no-op: the same work every step, no physics and none of its
noise; the swap reaches only loops that call mj_step from Python: the numba engine's
compiled loop, where quadsim.sim.native can step MuJoCo itself, still runs the physics in its
"alone"). Printed per process: CPU us a control step (process_time, which ignores time spent
waiting for a core; wall beside it), the median ratio to the bare loop, and the loop alone;
then the medians over rounds of each copy, and this copy / the other. Only the API both
copies share is used (Simulator, SimConfig, open_world, Circle, Hover).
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

ENGINES = ("python", "numba")


def _no_step(model, data, nstep=1) -> None:
    pass


def child(repeats: int) -> dict:
    import mujoco

    import quadsim
    from quadsim.planning.trajectory import Circle, Hover
    from quadsim.sim import SimConfig, Simulator, open_world

    world, start = open_world(), (0.0, 0.0, 1.5)
    trajectory = Circle(start, radius=1.0, speed=1.5, laps=2.0)
    hover = Hover(start, 10.0)
    sims = {e: Simulator(world, SimConfig(engine=e)) for e in ENGINES}
    for sim in sims.values():
        sim.run(trajectory)  # numba compiles or loads its cache here
    wall = {k: [] for k in ("bare", *ENGINES)}
    cpu = {k: [] for k in ("bare", *ENGINES, *(e + " alone" for e in ENGINES))}
    real_step = mujoco.mj_step
    for _ in range(repeats):
        sim = sims["python"]
        data = mujoco.MjData(sim.model)
        data.qpos[0:3] = start
        data.act[:] = data.ctrl[:] = sim.vehicle.hover_thrust
        mujoco.mj_forward(sim.model, data)
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(3000):
            mujoco.mj_step(sim.model, data)
        wall["bare"].append((time.perf_counter() - t0) / 3000 * 1e6)
        cpu["bare"].append((time.process_time() - c0) / 3000 * 1e6)
        for e, sim in sims.items():
            t0, c0 = time.perf_counter(), time.process_time()
            n = n_flight = len(sim.run(trajectory).log)
            wall[e].append((time.perf_counter() - t0) / n * 1e6)
            cpu[e].append((time.process_time() - c0) / n * 1e6)
        mujoco.mj_step = _no_step  # the loop looks mj_step up when a flight starts
        try:
            for e, sim in sims.items():
                c0 = time.process_time()
                n = len(sim.run(hover, stop_at_goal=False).log)
                cpu[e + " alone"].append((time.process_time() - c0) / n * 1e6)
        finally:
            mujoco.mj_step = real_step
    out = {"quadsim": str(Path(quadsim.__file__).parent), "steps": n_flight}
    for k, v in cpu.items():
        out[k] = statistics.median(v)
    for e in ENGINES:
        out[e + " wall"] = statistics.median(wall[e])
        out[e + " / bare"] = statistics.median(a / b for a, b in zip(cpu[e], cpu["bare"]))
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
    print(f"load average {', '.join(f'{x:.2f}' for x in os.getloadavg())}; CPU us a control step, "
          f"medians of {args.repeats} repeats a process")
    rows = []
    for _ in range(args.rounds):
        for path in (args.other, None):
            env = dict(os.environ, PYTHONPATH=path) if path else dict(os.environ)
            out = subprocess.run([sys.executable, __file__, "--child", "--repeats", str(args.repeats)], env=env,
                                 capture_output=True, text=True, check=True)
            rows.append(json.loads(out.stdout))
            r = rows[-1]
            print(f"{r['quadsim']:36s} bare {r['bare']:5.2f}" + "".join(
                f"  {e} {r[e]:5.2f} ({r[e + ' wall']:5.2f} wall, {r[e + ' / bare']:.2f}x bare, "
                f"alone {r[e + ' alone']:.2f})" for e in ENGINES))
    medians = {}
    for who in (rows[0]["quadsim"], rows[1]["quadsim"]):
        mine = [r for r in rows if r["quadsim"] == who]
        medians[who] = {k: statistics.median(r[k] for r in mine) for k in mine[0] if k != "quadsim"}
        m = medians[who]
        print(f"median over rounds, {who} ({m['steps']:.0f} control steps): " + ", ".join(
            f"{e} {m[e]:.2f} us ({m[e + ' / bare']:.2f}x bare), alone {m[e + ' alone']:.2f} us" for e in ENGINES))
    old, new = medians[rows[0]["quadsim"]], medians[rows[1]["quadsim"]]
    print("this copy / the other: " + ", ".join(
        f"{e} {new[e] / old[e]:.3f} (x bare {new[e + ' / bare'] / old[e + ' / bare']:.3f}), "
        f"alone {new[e + ' alone'] / old[e + ' alone']:.3f}" for e in ENGINES))


if __name__ == "__main__":
    main()
