"""Single-flight closed loop against a bare mj_step loop on the same scene (issue target 1).

    python benchmarks/bench_loop.py                     # map1 at 1.5 m/s, 7 repeats
    python benchmarks/bench_loop.py --map forest --repeats 11
    python benchmarks/bench_loop.py --levels            # the plug-in loop at each command level only

Prints medians over repeats (each repeat runs every variant once, interleaved, so machine
load hits them alike), with targets:
  1. bare `mj_step` in a Python loop, hovering in the map's scene as the flights step it
     (sensors off): us a step, with the mujoco package's default stage timers (its clock in
     mjcb_time) and with them off, as quadsim's flights step (quadsim.sim.timers): like for like;
  2. `Simulator.run` on the planned map flight, recording off, for each engine available
     ("python"; "numba" with the fast extra): us a control step (the whole flight, reference
     table and log built included), real-time factor, and its ratios to both loops of (1);
  3. `Simulator.run` with a plug-in controller that returns a constant command, and what
     the general path costs a step beyond that controller's own code (run - untimed bare - update),
     then the loop alone (mj_step a no-op) with a constant command at each command level;
  4. a cProfile of the real `Simulator.run` for each: us a step in each function it calls.
Wall times on a shared 2-core machine move with its load: read the ratios, which are measured
side by side. CPU time (process_time) is printed beside wall time; it ignores time spent
waiting for a core.
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import os
import platform
import pstats
import statistics
import time
from pathlib import Path

import mujoco
import numpy as np
from results import figure, save

import quadsim
from quadsim.control import CTBR, RotorSpeeds, RotorThrusts, ThrustAttitude, ThrustMoments
from quadsim.planning.pipeline import plan
from quadsim.planning.trajectory import Hover
from quadsim.sim import SimConfig, Simulator, timers
from quadsim.world import load_world, resolve_map_path

REALTIME_TARGET = 100.0  # x real time, single flight, recording off
RATIO_TARGET = 3.0  # closed loop / bare mj_step loop
PLUGIN_TARGET = 2.0  # us a control step a plug-in controller costs beyond its own code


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


def bare_loop(sim: Simulator, n: int, timing=contextlib.nullcontext) -> None:
    """n bare mj_step calls hovering at the map's start (no contacts), as a Python loop; within
    `timing` (timers.off: MuJoCo's stage timers off, as the flights step)."""
    model = sim.model
    data = mujoco.MjData(model)
    data.qpos[0:3] = sim.world.start if sim.world.start is not None else model.qpos0[0:3]
    data.act[:] = data.ctrl[:] = sim.vehicle.hover_thrust
    mujoco.mj_forward(model, data)
    step = mujoco.mj_step
    with timing():
        for _ in range(n):
            step(model, data)


class ConstantCommand:
    """A plug-in controller that returns one precomputed hover command: what it costs to fly
    is the general path's own cost (state and reference views, the call, the command turned
    into rotor thrusts, termination, log), with next to nothing of a controller's."""

    def __init__(self, vehicle):
        self.command = ThrustMoments(vehicle.mass * vehicle.gravity, (0.0, 0.0, 0.0))

    def reset(self) -> None:
        pass

    def update(self, t, state, reference):
        return self.command


def update_cost(sim: Simulator, n: int = 100_000) -> float:
    """us a call of ConstantCommand.update alone, with the loop around it: its "own code"."""
    controller, state, ref = sim.controller, object(), object()
    update = controller.update
    t0 = time.perf_counter()
    for k in range(n):
        update(k * 0.002, state, ref)
    return (time.perf_counter() - t0) / n * 1e6


def constant(command_of):
    """A ConstantCommand whose command is command_of(vehicle): one a command level."""
    return type(f"Constant{command_of.__name__}", (ConstantCommand,),
                {"__init__": lambda self, vehicle: setattr(self, "command", command_of(vehicle))})


# The hover command at each level, as a constant controller returns it (bench_loop's per-level table).
LEVELS = {
    "RotorThrusts (four clips)": lambda v: RotorThrusts((v.hover_thrust,) * len(v.thrust_max)),
    "RotorSpeeds (thrust = k w^2, clips)": lambda v: RotorSpeeds(
        (float(v.rotor_speeds(v.hover_thrust)),) * len(v.thrust_max)),
    "ThrustMoments (the mixer)": lambda v: ThrustMoments(v.mass * v.gravity, (0.0, 0.0, 0.0)),
    "CTBR (rate loop, mixer)": lambda v: CTBR(v.mass * v.gravity, (0.0, 0.0, 0.0)),
    "ThrustAttitude (attitude loop, mixer)": lambda v: ThrustAttitude(v.mass * v.gravity, (1.0, 0.0, 0.0, 0.0)),
}


def _no_step(model, data, nstep=1) -> None:
    pass


def loop_cost(sim: Simulator, repeats: int, seconds: float = 15.0) -> float:
    """Least CPU us a control step of `sim` hovering for `seconds` with mj_step swapped for a
    no-op: the loop without the physics and its noise (the state never changes, so every
    step takes the same path), once-a-flight costs included, the no-op call taken off."""
    hover = Hover(tuple(sim.world.start if sim.world.start is not None else (0.0, 0.0, 1.0)), seconds)
    real, costs = mujoco.mj_step, []
    mujoco.mj_step = _no_step  # the loop looks mj_step up when a flight starts
    try:
        for _ in range(repeats):
            c = time.process_time()
            n = len(sim.run(hover, stop_at_goal=False).log)
            costs.append((time.process_time() - c) / n * 1e6)
    finally:
        mujoco.mj_step = real
    c = time.process_time()
    for _ in range(n):
        _no_step(None, None, 1)
    return min(costs) - (time.process_time() - c) / n * 1e6


def profile(sim: Simulator, trajectory, repeats: int) -> list[tuple[str, float, int]]:
    """us per control step spent in each function Simulator.run calls (its own time, callees
    excluded), medians over repeats, from cProfile around the real Simulator.run. cProfile
    adds its own cost to every call it sees, so the parts sum to more than the unprofiled
    step; read them as shares."""
    samples: dict[str, list[float]] = {}
    calls: dict[str, float] = {}
    for _ in range(repeats):
        prof = cProfile.Profile()
        prof.enable()
        flight = sim.run(trajectory)
        prof.disable()
        n = len(flight.log)
        for (filename, line, name), (_, ncalls, tottime, _, _) in pstats.Stats(prof).stats.items():
            label = f"{name} ({os.path.basename(filename)})" if line else name
            samples.setdefault(label, []).append(tottime / n * 1e6)
            calls[label] = ncalls / n
    parts = [(label, median(v), calls[label]) for label, v in samples.items()]
    return sorted(parts, key=lambda p: -p[1])


def print_profile(engine: str, parts, top: int = 10) -> None:
    total = sum(p[1] for p in parts)
    print(f"\ncProfile of Simulator.run, {engine} (us a control step, own time; profiler cost included):")
    for label, us, ncalls in parts[:top]:
        print(f"  {label[:58]:58s} {us:6.2f}  {100 * us / total:5.1f}%  {ncalls:6.2f} calls/step")
    rest = sum(p[1] for p in parts[top:])
    print(f"  {'everything else':58s} {rest:6.2f}  {100 * rest / total:5.1f}%")
    print(f"  {'sum':58s} {total:6.2f}")


def print_levels(world, own: float, repeats: int) -> dict[str, float]:
    """The loop alone at each command level, `own` (the update call, us) taken off; the levels
    interleaved in each repeat, so that a burst of load on the shared machine hits them alike."""
    print("  the loop alone (mj_step a no-op, hovering; least CPU time; the update call's least taken off), "
          "a command level a row:")
    sims = {label: Simulator(world, controller=constant(command_of)) for label, command_of in LEVELS.items()}
    costs = {label: [] for label in sims}
    for _ in range(repeats):
        for label, sim in sims.items():
            costs[label].append(loop_cost(sim, 1) - own)
    for label, c in costs.items():
        print(f"    {label:38s} {min(c):.2f} us a control step {'MET' if min(c) <= PLUGIN_TARGET else 'MISSED'}")
    return {label: min(c) for label, c in costs.items()}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--map", default="map1")
    ap.add_argument("--speed", type=float, default=1.5, help="planned mean speed, m/s")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--levels", action="store_true",
                    help="only the plug-in loop at each command level (seconds; PYTHONPATH=DIR times another copy)")
    args = ap.parse_args(argv)

    world = load_world(resolve_map_path(args.map))
    if args.levels:
        print(f"machine: {machine()}; quadsim from {Path(quadsim.__file__).parent}")
        constant_sim = Simulator(world, controller=ConstantCommand)
        print_levels(world, min(update_cost(constant_sim, 50_000) for _ in range(5)), args.repeats)
        return
    trajectory = plan(world, speed=args.speed).trajectory
    print(f"machine: {machine()}")
    sims = {f"engine {e}": Simulator(world, SimConfig(engine=e)) for e in engines()}
    sims["plug-in, constant command"] = Simulator(world, controller=ConstantCommand)  # CPython, any engine
    for sim in sims.values():
        sim.run(trajectory)  # warm up (numba compiles or loads its cache here)
    first = next(iter(sims.values()))
    n_steps = len(first.run(trajectory).log)
    dt = first.config.control_dt
    print(f"flight: {args.map} at {args.speed} m/s planned, {n_steps} control steps at "
          f"{1 / dt:g} Hz ({n_steps * dt:.2f} s simulated), physics dt {first.model.opt.timestep} s, "
          f"{first.substeps} substep(s); {args.repeats} repeats\n")

    # The bare loop with the package's default stage timers (its clock read ~20 times a step)
    # and untimed, as the flights step: the like-for-like floor.
    bare_w, bare_c, untimed_w, untimed_c, own = [], [], [], [], []
    run_w = {e: [] for e in sims}
    run_c = {e: [] for e in sims}
    ratios = {e: [] for e in sims}
    untimed_ratios = {e: [] for e in sims}
    for _ in range(args.repeats):
        w, c, _ = timed(bare_loop, first, n_steps)
        bare_w.append(w / n_steps * 1e6)
        bare_c.append(c / n_steps * 1e6)
        w, c, _ = timed(bare_loop, first, n_steps, timers.off)
        untimed_w.append(w / n_steps * 1e6)
        untimed_c.append(c / n_steps * 1e6)
        for e, sim in sims.items():
            w, c, flight = timed(sim.run, trajectory)  # the plug-in hovers where it starts: its own steps
            run_w[e].append(w / len(flight.log) * 1e6)
            run_c[e].append(c / len(flight.log) * 1e6)
            ratios[e].append(run_w[e][-1] / bare_w[-1])
            untimed_ratios[e].append(run_w[e][-1] / untimed_w[-1])
        own.append(update_cost(sims["plug-in, constant command"], n_steps))
    print(f"{'':38s} {'wall us/step':>12s} {'cpu us/step':>12s} {'x real time':>12s} {'/ bare':>8s} "
          f"{'/ untimed':>10s}")
    print(f"{'bare mj_step loop':38s} {median(bare_w):12.2f} {median(bare_c):12.2f} "
          f"{dt * 1e6 / median(bare_w):12.0f}")
    print(f"{'bare mj_step loop, stage timers off':38s} {median(untimed_w):12.2f} {median(untimed_c):12.2f} "
          f"{dt * 1e6 / median(untimed_w):12.0f}")
    for e in sims:
        rt = dt * 1e6 / median(run_w[e])
        print(f"{'Simulator.run, ' + e:38s} {median(run_w[e]):12.2f} {median(run_c[e]):12.2f} "
              f"{rt:12.0f} {median(ratios[e]):8.2f} {median(untimed_ratios[e]):10.2f}")
    print(f"targets: >= {REALTIME_TARGET:g}x real time; closed loop <= {RATIO_TARGET:g}x bare mj_step\n")
    for e in sims:
        rt = dt * 1e6 / median(run_w[e])
        verdicts = [f"{'MET' if median(r) <= RATIO_TARGET else 'MISSED'} ({median(r):.2f}x {what})"
                    for r, what in ((untimed_ratios[e], "like for like, both untimed"),
                                    (ratios[e], "the loop with default timers"))]
        print(f"  {e}: real time {'MET' if rt >= REALTIME_TARGET else 'MISSED'} ({rt:.0f}x), "
              f"ratio {verdicts[0]}; {verdicts[1]}")
    print(f"\nplug-in path beyond its controller's own code (run - untimed bare - update; target <= {PLUGIN_TARGET:g} us "
          f"a control step; the constant controller's update call itself: {min(own):.2f} us, least of {len(own)}):")
    name = "plug-in, constant command"
    # Against the untimed loop: the flight steps untimed too.
    wall = median([p - b - o for p, b, o in zip(run_w[name], untimed_w, own)])
    cpu = median([p - b - o for p, b, o in zip(run_c[name], untimed_c, own)])
    least = min(run_c[name]) - min(untimed_c) - min(own)
    print(f"  {wall:.2f} us wall, {cpu:.2f} us CPU (medians), {least:.2f} us CPU (least of each)")
    levels = print_levels(world, min(own), args.repeats)
    print(f"    {'built-in se3, engine python':38s} {loop_cost(sims['engine python'], args.repeats):.2f} us "
          "(controller and mixer included)")

    for e, sim in sims.items():
        print_profile(e, profile(sim, trajectory, args.repeats))

    # CPU time (process_time): what the machine's other work moves least.
    figures = []
    for e in (e for e in sims if e.startswith("engine")):
        rt = dt * 1e6 / median(run_c[e])
        figures.append(figure(f"one map flight ({args.map}), {e}", rt, "x real time (CPU time)",
                              target=f">= {REALTIME_TARGET:g}", met=rt >= REALTIME_TARGET))
        r = median(run_c[e]) / median(untimed_c)
        figures.append(figure(f"closed loop / bare mj_step loop (both untimed), {e}", r, "x (CPU time)",
                              target=f"<= {RATIO_TARGET:g}", met=r <= RATIO_TARGET))
    figures.append(figure("plug-in controller: the loop beyond its own code", cpu, "us a control step (CPU)",
                          target=f"<= {PLUGIN_TARGET:g}", met=cpu <= PLUGIN_TARGET))
    worst = max(levels, key=levels.get)
    figures.append(figure(f"plug-in loop alone, slowest level: {worst.split(' (')[0]}", levels[worst],
                          "us a control step (CPU)", target=f"<= {PLUGIN_TARGET:g}", met=levels[worst] <= PLUGIN_TARGET))
    save("bench_loop", figures)


if __name__ == "__main__":
    main()
