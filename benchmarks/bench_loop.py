"""Single-flight closed loop against a bare mj_step loop on the same scene (issue target 1).

    python benchmarks/bench_loop.py                     # map1 at 1.5 m/s, 7 repeats
    python benchmarks/bench_loop.py --map forest --repeats 11

Prints medians over repeats (each repeat runs every variant once, interleaved, so machine
load hits them alike), with targets:
  1. bare `mj_step` in a Python loop, hovering in the map's scene: us a step;
  2. `Simulator.run` on the planned map flight, recording off, for each engine available
     ("python"; "numba" with the fast extra): us a control step (the whole flight, reference
     table and log built included), real-time factor, and its ratio to (1);
  3. a per-step profile of the python engine: the loop of Simulator.run rebuilt from its
     parts with a clock around each, so the parts add up to the step (timer cost removed).
Wall times on a shared 2-core machine move with its load: read the ratios, which are measured
side by side. CPU time (process_time) is printed beside wall time; it ignores time spent
waiting for a core.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import struct
import time

import mujoco
import numpy as np

from quadsim.planning.pipeline import plan
from quadsim.sim import SimConfig, Simulator
from quadsim.world import load_world, resolve_map_path

REALTIME_TARGET = 100.0  # x real time, single flight, recording off
RATIO_TARGET = 3.0  # closed loop / bare mj_step loop


def machine() -> str:
    """One line naming the machine and the versions the numbers depend on."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "?"
    return (f"{cpu}, {os.cpu_count()} cores, load average {load}; Python {platform.python_version()}, "
            f"numpy {np.__version__}, mujoco {mujoco.__version__}")


def timed(fn, *args):
    """(wall s, cpu s, result) of one call."""
    w, c = time.perf_counter(), time.process_time()
    out = fn(*args)
    return time.perf_counter() - w, time.process_time() - c, out


def median(xs) -> float:
    return statistics.median(xs)


def engines() -> list[str]:
    try:
        import numba  # noqa: F401
    except ImportError:
        return ["python"]
    return ["python", "numba"]


def bare_loop(sim: Simulator, n: int) -> None:
    """n bare mj_step calls hovering at the map's start (no contacts), as a Python loop."""
    model = sim.model
    data = mujoco.MjData(model)
    data.qpos[0:3] = sim.world.start if sim.world.start is not None else model.qpos0[0:3]
    data.act[:] = data.ctrl[:] = sim.vehicle.hover_thrust
    mujoco.mj_forward(model, data)
    step = mujoco.mj_step
    for _ in range(n):
        step(model, data)


def profile(sim: Simulator, trajectory, repeats: int) -> dict[str, float]:
    """us per control step in each part of Simulator.run's loop, medians over repeats.

    The loop below is Simulator.run's, step for step, with a clock read between parts; the
    cost of a clock read is measured and taken off each part. Engine "python" times the
    reference row, the controller, the mixer and the ctrl writes apart (the calls the loop
    makes inline); engine "numba" times the compiled kernel as one part."""
    from quadsim.control.mixer import mix
    from quadsim.control.se3 import controller_constants, se3_wrench
    from quadsim.sim import compiled_control_step

    cfg, model, vehicle = sim.config, sim.model, sim.vehicle
    compiled = cfg.engine == "numba"
    clock = time.perf_counter_ns
    t0 = clock()
    for _ in range(100_000):
        clock()
    tick = (clock() - t0) / 100_000  # ns a clock read
    samples = {p: [] for p in PROFILE_PARTS + ONCE_PARTS + ("loop total",)}
    for _ in range(repeats):
        acc = dict.fromkeys(PROFILE_PARTS, 0)
        t_ref = clock()
        times, table = sim.reference_table(trajectory)
        t_setup = clock()
        data = mujoco.MjData(model)
        sim.start_hovering(model, data, table)
        c = controller_constants(vehicle, cfg.gains, cfg.control_dt)
        mc = sim.mixer.constants
        qpos_arr, qvel_arr, ctrl = data.qpos, data.qvel, data.ctrl
        qpos_mv, qvel_mv, act_mv = memoryview(qpos_arr), memoryview(qvel_arr), memoryview(data.act)
        read_qpos, read_qvel = qpos_mv.tolist, qvel_mv.tolist
        pack_command = struct.Struct("8d").pack
        if compiled:
            kernel, c, mc, integral = compiled_control_step(), np.array(c), np.array(mc), np.zeros(3)
        else:
            next_ref = struct.Struct("14d").iter_unpack(table).__next__
            integral, ctrl = [0.0, 0.0, 0.0], memoryview(ctrl)
        xlo, xhi, ylo, yhi, zlo, zhi = sim.world.bounds.tolist()
        v2max, w2max = cfg.max_speed**2, cfg.max_body_rate**2
        goal = table[-1, 0:3].tolist()
        k_goal = int(math.ceil(trajectory.duration / cfg.control_dt))
        tol2, slow2 = cfg.goal_tolerance**2, cfg.goal_speed**2
        log = bytearray()
        step, nstep = mujoco.mj_step, sim.substeps
        n = 0
        loop0 = clock()
        for k in range(len(table)):
            a = clock()
            qpos = read_qpos()
            qvel = read_qvel()
            b = clock()
            acc["read state"] += b - a
            x, y, z = qpos[0], qpos[1], qpos[2]
            vx, vy, vz, wx, wy, wz = qvel
            if data.ncon:
                break
            if not (xlo <= x <= xhi and ylo <= y <= yhi and zlo <= z <= zhi):
                break
            v2, w2 = vx * vx + vy * vy + vz * vz, wx * wx + wy * wy + wz * wz
            if not (v2 < v2max and w2 < w2max):
                break
            if k >= k_goal:
                dx, dy, dz = x - goal[0], y - goal[1], z - goal[2]
                if dx * dx + dy * dy + dz * dz < tol2 and v2 < slow2:
                    break
            a = clock()
            acc["termination checks"] += a - b
            log += qpos_mv
            log += qvel_mv
            log += act_mv
            b = clock()
            acc["log appends"] += b - a
            if compiled:
                out = kernel(c, integral, mc, qpos_arr, qvel_arr, table, k, ctrl)
                a = clock()
                acc["controller"] += a - b
                log += pack_command(*out)
                b = clock()
                acc["log appends"] += b - a
            else:
                ref = next_ref()
                a = clock()
                acc["reference row"] += a - b
                u1, mx, my, mz = se3_wrench(c, integral, qpos, qvel, ref)
                b = clock()
                acc["controller"] += b - a
                f1, f2, f3, f4 = mix(mc, u1, mx, my, mz)
                a = clock()
                acc["mixer"] += a - b
                ctrl[0] = f1
                ctrl[1] = f2
                ctrl[2] = f3
                ctrl[3] = f4
                b = clock()
                acc["write ctrl"] += b - a
                log += pack_command(u1, mx, my, mz, f1, f2, f3, f4)
                a = clock()
                acc["log appends"] += a - b
                b = a  # mj_step's clock starts here, as in the numba branch
            step(model, data, nstep)
            a = clock()
            acc["mj_step"] += a - b
            n += 1
        loop1 = clock()
        sim._build_log(times, table, log)
        t_built = clock()
        for p in PROFILE_PARTS:
            samples[p].append(max(acc[p] / n - tick * INTERVALS.get(p, 1), 0.0) / 1e3 if acc[p] else 0.0)
        samples["reference table"].append((t_setup - t_ref) / n / 1e3)
        samples["build log"].append((t_built - loop1) / n / 1e3)
        samples["loop total"].append((loop1 - loop0) / n / 1e3)
    return {p: median(v) for p, v in samples.items()}


PROFILE_PARTS = ("read state", "termination checks", "log appends", "reference row", "controller", "mixer",
                 "write ctrl", "mj_step")
ONCE_PARTS = ("reference table", "build log")
INTERVALS = {"log appends": 2}  # clock intervals a step, where not one: each holds a clock read


def print_profile(engine: str, prof: dict[str, float], bare: float) -> None:
    label = "controller+mixer+ctrl (one compiled kernel call)" if engine == "numba" else None
    print(f"\nper-step profile, engine {engine} (us a control step, medians; clock cost removed):")
    total = sum(prof[p] for p in PROFILE_PARTS)
    once = sum(prof[p] for p in ONCE_PARTS)
    for p in PROFILE_PARTS:
        if engine == "numba" and p in ("reference row", "mixer", "write ctrl"):
            continue
        name = label if (label and p == "controller") else p
        print(f"  {name:50s} {prof[p]:6.2f}  {100 * prof[p] / (total + once):5.1f}%")
    print(f"  {'once a flight, per flown step:':50s}")
    for p in ONCE_PARTS:
        print(f"    {p:48s} {prof[p]:6.2f}  {100 * prof[p] / (total + once):5.1f}%")
    print(f"  {'sum':50s} {total + once:6.2f}   (loop timed whole: {prof['loop total']:.2f}, clock reads included)")
    print(f"  Python around mj_step: {total + once - prof['mj_step']:.2f} us a step; the {RATIO_TARGET:g}x "
          f"target allows {(RATIO_TARGET - 1) * bare:.2f}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--map", default="map1")
    ap.add_argument("--speed", type=float, default=1.5, help="planned mean speed, m/s")
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args(argv)

    world = load_world(resolve_map_path(args.map))
    trajectory = plan(world, speed=args.speed).trajectory
    print(f"machine: {machine()}")
    sims = {e: Simulator(world, SimConfig(engine=e)) for e in engines()}
    for sim in sims.values():
        sim.run(trajectory)  # warm up (numba compiles or loads its cache here)
    first = next(iter(sims.values()))
    n_steps = len(first.run(trajectory).log)
    dt = first.config.control_dt
    print(f"flight: {args.map} at {args.speed} m/s planned, {n_steps} control steps at "
          f"{1 / dt:g} Hz ({n_steps * dt:.2f} s simulated), physics dt {first.model.opt.timestep} s, "
          f"{first.substeps} substep(s); {args.repeats} repeats\n")

    bare_w, bare_c = [], []
    run_w = {e: [] for e in sims}
    run_c = {e: [] for e in sims}
    ratios = {e: [] for e in sims}
    for _ in range(args.repeats):
        w, c, _ = timed(bare_loop, first, n_steps)
        bare_w.append(w / n_steps * 1e6)
        bare_c.append(c / n_steps * 1e6)
        for e, sim in sims.items():
            w, c, flight = timed(sim.run, trajectory)
            assert len(flight.log) == n_steps, "the flight changed length between runs"
            run_w[e].append(w / n_steps * 1e6)
            run_c[e].append(c / n_steps * 1e6)
            ratios[e].append(run_w[e][-1] / bare_w[-1])
    print(f"{'':34s} {'wall us/step':>12s} {'cpu us/step':>12s} {'x real time':>12s} {'/ bare':>8s}")
    print(f"{'bare mj_step loop':34s} {median(bare_w):12.2f} {median(bare_c):12.2f} "
          f"{dt * 1e6 / median(bare_w):12.0f}")
    for e in sims:
        rt = dt * 1e6 / median(run_w[e])
        print(f"{'Simulator.run, engine ' + e:34s} {median(run_w[e]):12.2f} {median(run_c[e]):12.2f} "
              f"{rt:12.0f} {median(ratios[e]):8.2f}")
    print(f"targets: >= {REALTIME_TARGET:g}x real time; closed loop <= {RATIO_TARGET:g}x bare mj_step\n")
    for e in sims:
        rt = dt * 1e6 / median(run_w[e])
        print(f"  engine {e}: real time {'MET' if rt >= REALTIME_TARGET else 'MISSED'} ({rt:.0f}x), "
              f"ratio {'MET' if median(ratios[e]) <= RATIO_TARGET else 'MISSED'} ({median(ratios[e]):.2f}x)")

    for e, sim in sims.items():
        print_profile(e, profile(sim, trajectory, args.repeats), median(bare_w))


if __name__ == "__main__":
    main()
