"""The report's hardware beside quadsim `ideal` and `lab` (issue 12): Table I and the step response.

    python benchmarks/bench_profiles.py              # the README's tables, plus the lab's speed
    python benchmarks/bench_profiles.py --repeats 5  # more timing repeats

Table I: the report's maps at 1.5 m/s with the default planner and the report's gains (its lab
experiment 2 flew them unaltered), mean absolute position and velocity error per axis. Step:
the report's Fig. 1, a 0.5 m z step from hover with every gain scaled by 0.7 (its lab
experiment 1); rise (10-90%) and settling (2%) are measured against the value the response
settles at, as a hardware plot is read, and the steady-state error against the target. A lab
figure that misses the report's by more than MISS (30%) is flagged; each map also says in
what fraction of control steps a rotor is commanded to its thrust limit. Gyro delay: that
fraction on map1 under lab with a gyro delay (imu.latency) put back, at the report's gains and
at 0.7x. Speed: the lab profile's map flight against ideal's on the same plan, in CPU time
(medians of interleaved runs; the machine may be shared).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from bench_loop import machine, median
from results import figure, save

from quadsim.control.se3 import Gains
from quadsim.planning.pipeline import plan
from quadsim.profiles import load_profile
from quadsim.record.metrics import flight_metrics
from quadsim.sim import SimConfig, Simulator
from quadsim.sim.experiments import HOVER_POINT, step_metrics, waypoint_response
from quadsim.world import load_world

MISS = 0.30
# The report's Table I: mean absolute tracking error, position (m) and velocity (m/s), x y z.
TABLE_I = {
    "map1": ((0.0427, 0.0589, 0.1261), (0.0030, 0.0115, 0.0332)),
    "map2": ((0.0073, 0.0122, 0.1192), (0.0007, 0.0077, 0.0339)),
    "map3": ((0.0074, 0.0430, 0.1015), (0.0056, 0.0054, 0.0015)),
}
# The report's Fig. 1 (section II): rise ~0.75 s, steady-state error ~0.25 m, damping ~0.97, settling ~3.5 s.
STEP = {"rise_time": 0.75, "settling_time": 3.5, "steady_state_error": 0.25}
SPEED, STEP_SIZE, GAIN_SCALE = 1.5, 0.5, 0.7
GYRO_DELAYS = (0.0, 0.002, 0.004)  # s: none, one control step (what the loop read before), two


def flag(lab: float, report: float) -> str:
    return " (!)" if abs(lab - report) > MISS * abs(report) else ""


def saturated_fraction(sim, flight) -> float:
    """Fraction of control steps in which some rotor is commanded to its thrust limit."""
    commands = flight.log.rotor_commands
    at_limit = (commands >= sim.vehicle.thrust_max.min()) | (commands <= sim.vehicle.thrust_min.max())
    return float(at_limit.any(axis=1).mean())


def table_i(profiles) -> list[str]:
    lines = ["| map | error | axis | report (hardware) | ideal | lab |", "| --- | --- | --- | --- | --- | --- |"]
    for name, (pos, vel) in TABLE_I.items():
        world = load_world(name)
        trajectory = plan(world, speed=SPEED).trajectory
        got = {}
        for label, profile in profiles.items():
            sim = Simulator(world, SimConfig(), profile=profile)
            flight = sim.run(trajectory)
            m = flight_metrics(flight, world, sim.vehicle)
            got[label] = (m.mean_abs_position_error, m.mean_abs_velocity_error, str(flight.status),
                          saturated_fraction(sim, flight))
        for what, report, i in (("position (m)", pos, 0), ("velocity (m/s)", vel, 1)):
            for axis, ref in zip("xyz", report):
                a = "xyz".index(axis)
                ideal, lab = got["ideal"][i][a], got["lab"][i][a]
                lines.append(f"| {name} | {what} | {axis} | {ref:.4f} | {ideal:.4f} | {lab:.4f}{flag(lab, ref)} |")
        lines.append(f"| {name} | status | | reached the goal | {got['ideal'][2]} | {got['lab'][2]} |")
        lines.append(f"| {name} | rotor at a limit (% of steps) | | | {100 * got['ideal'][3]:.1f} | "
                     f"{100 * got['lab'][3]:.1f} |")
    return lines


def step(profile) -> dict:
    start = np.array(HOVER_POINT)
    target = start + [0.0, 0.0, STEP_SIZE]
    config = SimConfig(gains=Gains().scaled(GAIN_SCALE))
    dwell = 6.0
    flight, _ = waypoint_response([start, target], dwell, config, profile=profile)
    log = flight.log
    window = log.time >= dwell
    t, p = log.time[window] - dwell, log.position[window]
    before = log.position[~window][-1]  # where it hovered before the step (sagged under a payload)
    m = step_metrics(t, p, before, p[-1])  # against the value it settles at
    return {"rise_time": m.rise_time, "settling_time": m.settling_time,
            "steady_state_error": float(np.linalg.norm(p[-1] - target)), "damping_ratio": m.damping_ratio}


def step_table(profiles) -> list[str]:
    got = {label: step(p) for label, p in profiles.items()}
    lines = ["| step (z, 0.5 m, gains x 0.7) | report (hardware) | ideal | lab |", "| --- | --- | --- | --- |"]
    for key, unit in (("rise_time", "s"), ("settling_time", "s"), ("steady_state_error", "m")):
        lab = got["lab"][key]
        lines.append(f"| {key.replace('_', ' ')} ({unit}) | {STEP[key]:g} | {got['ideal'][key]:.3f} | "
                     f"{lab:.3f}{flag(lab, STEP[key])} |")
    lines.append(f"| fitted damping ratio | 0.97 | {got['ideal']['damping_ratio']:.3f} | "
                 f"{got['lab']['damping_ratio']:.3f} |")
    return lines


def gyro_delay_table() -> list[str]:
    world = load_world("map1")
    trajectory = plan(world, speed=SPEED).trajectory
    lines = ["| gyro delay (imu.latency) | gains x 1 | gains x 0.7 |", "| --- | --- | --- |"]
    for delay in GYRO_DELAYS:
        cells = []
        for scale in (1.0, GAIN_SCALE):
            sim = Simulator(world, SimConfig(gains=Gains().scaled(scale)),
                            profile=load_profile("lab", {"imu": {"latency": delay}}))
            flight = sim.run(trajectory)
            cells.append(f"{100 * saturated_fraction(sim, flight):.1f}% ({flight.status})")
        lines.append(f"| {delay * 1e3:g} ms | {cells[0]} | {cells[1]} |")
    return lines


def speed(profiles, repeats: int) -> tuple[list[str], list[dict]]:
    world = load_world("map1")
    trajectory = plan(world, speed=SPEED).trajectory
    sims = {label: Simulator(world, SimConfig(engine="python"), profile=p) for label, p in profiles.items()}
    cpu = {label: [] for label in sims}
    flown = {}
    for _ in range(repeats):  # interleaved, so load hits both alike
        for label, sim in sims.items():
            t0 = time.process_time()
            flown[label] = sim.run(trajectory)
            cpu[label].append(time.process_time() - t0)
    lines = []
    for label in sims:
        rt = flown[label].end_time / median(cpu[label])
        lines.append(f"{label}: map1 at {SPEED} m/s, {median(cpu[label]) * 1e3:.1f} ms CPU for "
                     f"{flown[label].end_time:.2f} s of flight, {rt:.0f}x real time (engine python, median of {repeats})")
    lines.append(f"lab / ideal CPU time: {median(cpu['lab']) / median(cpu['ideal']):.2f}")
    figures = [figure(f"one map flight (map1) under profile {label}, engine python",
                      flown[label].end_time / median(cpu[label]), "x real time (CPU time)",
                      target=">= 100" if label == "lab" else None,
                      met=flown[label].end_time / median(cpu[label]) >= 100 if label == "lab" else None)
               for label in sims]
    return lines, figures


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    profiles = {"ideal": load_profile("ideal"), "lab": load_profile("lab")}
    print(machine())
    print(f"\nTable I: mean absolute tracking error at {SPEED} m/s, default planner, the report's gains "
          f"((!): lab misses the report by more than {MISS:.0%})\n")
    print("\n".join(table_i(profiles)))
    print("\nStep response (the report's Fig. 1, its first lab)\n")
    print("\n".join(step_table(profiles)))
    print("\nRotor at a limit on map1 under lab, with a gyro delay put back (% of control steps)\n")
    print("\n".join(gyro_delay_table()))
    print("\nSpeed\n")
    lines, figures = speed(profiles, args.repeats)
    print("\n".join(lines))
    save("bench_profiles", figures)


if __name__ == "__main__":
    main()
