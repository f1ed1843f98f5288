"""Start-up and whole-process times of the CLI (issue 18), and what the engines cost a flight.

    python benchmarks/bench_startup.py                  # --part startup: each command 9 times
    python benchmarks/bench_startup.py --part engine    # the numbers behind engine 'auto'
    python benchmarks/bench_startup.py --runs 15
    python benchmarks/bench_startup.py --exe "env PYTHONPATH=/tmp/old python -m quadsim"  # another checkout

--part startup runs each command as a new process (the venv's `quadsim`, as a user types it)
`--runs` times, interleaved so machine load hits them alike, and prints the median wall time and
the median CPU time (user + sys of the child, from wait4), against the targets: `quadsim --help`
and `quadsim check map1` <= 0.3 s wall, `quadsim fly map1` <= 0.8 s wall. CPU time ignores time
spent waiting for a core, so it moves less on a shared machine.

--part engine measures, each in fresh processes (median of --runs, CPU time of the flight
itself): the control step of each engine on the map1 flight, the time numba takes before its
first step with its kernel in the disk cache and with an empty cache, and prints the flight
length from which numba pays for itself, beside quadsim.sim.jit's constants that engine "auto"
decides with.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from results import figure, save

STARTUP = [  # (command line after `quadsim`, target wall s)
    (["--help"], 0.3),
    (["check", "map1"], 0.3),
    (["fly", "map1"], 0.8),
    (["fly", "map1", "--engine", "auto"], 0.8),
    (["fly", "map1", "--engine", "numba"], None),
]

# One engine in a fresh process, the map1 flight flown twice (CPU s): the first flight of the
# numba engine imports numba and loads or compiles its kernel, the second is steady.
ENGINE_PROBE = """
import json, sys, time
from quadsim.planning.pipeline import plan
from quadsim.sim import SimConfig, Simulator
from quadsim.world import load_world
world = load_world("map1")
trajectory = plan(world, 1.5).trajectory
out = {}
for label in ("first", "second"):
    sim = Simulator(world, SimConfig(engine=sys.argv[1]))
    t = time.process_time()
    flight = sim.run(trajectory)
    out[label] = time.process_time() - t
out["steps"] = len(flight.log.time)
print(json.dumps(out))
"""


def quadsim_executable() -> str:
    found = Path(sys.executable).with_name("quadsim")
    return str(found) if found.exists() else shutil.which("quadsim") or "quadsim"


def machine() -> str:
    cpu = platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    return f"{cpu}, {os.cpu_count()} cores, load average {load}; Python {platform.python_version()}"


def run_timed(argv: list[str], env=None) -> tuple[float, float, str]:
    """(wall s, cpu s = user + sys of the child and its children, stdout) of one process."""
    start = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env, text=True)
    out = proc.stdout.read()
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode not in (0, 1):
        raise SystemExit(f"{' '.join(argv)} exited with {proc.returncode}")
    return wall, usage.ru_utime + usage.ru_stime, out


def part_startup(runs: int, exe: list[str]) -> list[dict]:
    walls = {i: [] for i in range(len(STARTUP))}
    cpus = {i: [] for i in range(len(STARTUP))}
    for _ in range(runs):
        for i, (args, _target) in enumerate(STARTUP):
            wall, cpu, _ = run_timed([*exe, *args])
            walls[i].append(wall)
            cpus[i].append(cpu)
    print(f"\nwhole process, median of {runs} runs (min-max wall in brackets)\n")
    print("| command | target (wall) | wall | CPU (user+sys) |")
    print("| --- | --- | --- | --- |")
    figures = []
    for i, (args, target) in enumerate(STARTUP):
        w, c = statistics.median(walls[i]), statistics.median(cpus[i])
        verdict = "-" if target is None else f"<= {target:g} s"
        met = "" if target is None else (" met" if w <= target else " MISSED")
        print(f"| `quadsim {' '.join(args)}` | {verdict} | {w:.3f} s{met} "
              f"({min(walls[i]):.2f}-{max(walls[i]):.2f}) | {c:.3f} s |")
        if target is not None:  # CPU time beside: what the machine's other work moves least
            figures.append(figure(f"`quadsim {' '.join(args)}`, whole process (wall)", w, "s",
                                  target=f"<= {target:g}", met=w <= target))
            figures.append(figure(f"`quadsim {' '.join(args)}`, whole process (CPU)", c, "s"))
    return figures


def part_engine(runs: int, exe: list[str]) -> list[dict]:
    from quadsim.sim import jit

    samples = {"python": [], "numba": [], "cold": []}
    for _ in range(runs):
        for engine in ("python", "numba"):
            _, _, out = run_timed([sys.executable, "-c", ENGINE_PROBE, engine])
            samples[engine].append(json.loads(out))
        with tempfile.TemporaryDirectory() as cache:  # an empty kernel cache: numba compiles
            _, _, out = run_timed([sys.executable, "-c", ENGINE_PROBE, "numba"],
                                  env=dict(os.environ, XDG_CACHE_HOME=cache))
            samples["cold"].append(json.loads(out))
    steps = samples["python"][0]["steps"]

    def med(engine, key):
        return statistics.median(s[key] for s in samples[engine])

    py_step, nb_step = med("python", "second") / steps, med("numba", "second") / steps
    saving = py_step - nb_step
    load = med("numba", "first") - med("numba", "second")
    compile_ = med("cold", "first") - med("cold", "second")
    print(f"\nengines on the map1 flight ({steps} control steps), CPU time, median of {runs} fresh processes\n")
    print("| quantity | measured | quadsim.sim.jit |")
    print("| --- | --- | --- |")
    print(f"| control step, python engine | {py_step * 1e6:.2f} us | |")
    print(f"| control step, numba engine | {nb_step * 1e6:.2f} us | |")
    print(f"| saved a step by numba | {saving * 1e6:.2f} us | {jit.NUMBA_STEP_SAVING * 1e6:.2f} us |")
    print(f"| numba before its first step, kernel cached (import + load) | {load:.3f} s "
          f"| {jit.NUMBA_LOAD_CACHED:.2f} s |")
    print(f"| numba before its first step, empty cache (import + compile) | {compile_:.3f} s "
          f"| {jit.NUMBA_LOAD_COMPILE:.2f} s |")
    if saving > 0:
        for label, cost in (("cached", load), ("empty cache", compile_)):
            n = cost / saving
            print(f"| numba pays from ({label}) | {n:,.0f} steps = {n / 500:,.0f} s of flight at 500 Hz | |")
    return [figure("control step saved by the numba engine (map1)", saving * 1e6, "us",
                   target=f"quadsim.sim.jit assumes {jit.NUMBA_STEP_SAVING * 1e6:.2f}"),
            figure("numba before its first step, kernel cached", load, "s",
                   target=f"quadsim.sim.jit assumes {jit.NUMBA_LOAD_CACHED:.2f}")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--part", choices=("startup", "engine"), default="startup")
    ap.add_argument("--runs", type=int, default=9)
    ap.add_argument("--exe", help="the command that runs quadsim, split on spaces (default: this venv's quadsim)")
    args = ap.parse_args()
    print(machine())
    exe = args.exe.split() if args.exe else [quadsim_executable()]
    figures = {"startup": part_startup, "engine": part_engine}[args.part](args.runs, exe)
    save("bench_startup" if args.part == "startup" else "bench_startup_engine", figures)


if __name__ == "__main__":
    main()
