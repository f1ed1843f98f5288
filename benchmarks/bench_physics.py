"""What MuJoCo itself spends a step on bench_peers' circle: flown, hovering level, hovering yawed.

    python benchmarks/bench_physics.py               # 15 interleaved rounds
    python benchmarks/bench_physics.py --rounds 25

Replays, open loop in a Python `mj_step` loop on quadsim's open-world scene, (a) the rotor
commands of the circle flight of bench_peers (1 m, 1.5 m/s, 11 s with settling), (b) hover
thrust from rest at the identity attitude (bench_peers' hovering floor), (c) the same hover
yawed by 0.5 rad. Prints CPU us a step (median of the rounds) and MuJoCo's stage timers
(`data.timer`, us a step) for each: why the hovering floor is cheaper than any flight. Each
replay runs twice, as the mujoco package steps (its clock in mjcb_time, which the stage timers
read ~20 times a step) and with the timers off as quadsim's flights step (quadsim.sim.timers):
the difference is what the timers themselves cost.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import mujoco
import numpy as np
from results import figure, save

from quadsim.planning.trajectory import Circle
from quadsim.sim import SimConfig, Simulator, open_world, timers


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=15)
    args = ap.parse_args()
    sim = Simulator(open_world(), SimConfig(engine="python"))
    model, data = sim.model, mujoco.MjData(sim.model)
    circle = Circle((0.0, 0.0, 1.5), 1.0, 1.5, laps=10 * 1.5 / (2 * math.pi))
    flown = np.ascontiguousarray(sim.run(circle).log.rotor_commands)
    n = len(flown)
    hover = np.tile(sim.vehicle.hover_thrust, (n, 1))
    _, table = sim.reference_table(circle)
    cases = {"flown commands": (flown, 0.0), "hovering, level": (hover, 0.0), "hovering, yawed 0.5 rad": (hover, 0.5)}

    stages = [t for t in dir(mujoco.mjtTimer) if t.startswith("mjTIMER_")]

    def replay(commands, yaw):
        """(CPU s, {stage: us a step}) of one replay."""
        sim.start_hovering(model, data, table)
        data.qpos[3:7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        mujoco.mj_forward(model, data)
        for t in data.timer:
            t.duration, t.number = 0.0, 0
        ctrl, step = data.ctrl, mujoco.mj_step
        c = time.process_time()
        for k in range(n):
            ctrl[:] = commands[k]
            step(model, data)
        c = time.process_time() - c
        return c, {t: data.timer[int(getattr(mujoco.mjtTimer, t))].duration / n * 1e6 for t in stages}

    cpu: dict[str, list[float]] = {name: [] for name in cases}
    untimed: dict[str, list[float]] = {name: [] for name in cases}
    stage_times: dict[str, list[dict]] = {name: [] for name in cases}
    for _ in range(args.rounds):
        for name, (commands, yaw) in cases.items():
            c, stage_us = replay(commands, yaw)
            cpu[name].append(c)
            stage_times[name].append(stage_us)
            with timers.off():
                untimed[name].append(replay(commands, yaw)[0])
    print(f"{n} steps a replay, {args.rounds} rounds; CPU us a step, median (min-max), "
          "stage timers on | off:")
    for name in cases:
        on, off = ([x / n * 1e6 for x in xs] for xs in (cpu[name], untimed[name]))
        print(f"  {name:26s} {statistics.median(on):.3f} ({min(on):.3f}-{max(on):.3f}) | "
              f"{statistics.median(off):.3f} ({min(off):.3f}-{max(off):.3f})")
    print("MuJoCo's timers, us a step, median of the rounds: " + " | ".join(cases))
    for t in stages:
        values = [statistics.median(r[t] for r in stage_times[name]) for name in cases]
        if any(values):
            print(f"  {t[8:]:16s} " + "  ".join(f"{v:6.3f}" for v in values))
    save("bench_physics", [figure(f"mj_step, {name}, stage timers off", statistics.median(untimed[name]) / n * 1e6,
                                  "us a step (CPU)") for name in cases])

if __name__ == "__main__":
    main()
