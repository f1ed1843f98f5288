"""Scale: `quadsim check`, `plan` and `fly` of a map of 100,000 blocks (issue 26, "Scale").

    python benchmarks/bench_scale.py                  # writes the map to a temporary folder
    python benchmarks/bench_scale.py --blocks 20000 --keep big.json

The map: bounds 100 x 100 x 6 m at the default 0.2 m resolution (7.5 M voxels), BLOCKS boxes of
0.1-0.2 m a side scattered uniformly (seed 0), none within 1 m of the start [1, 1, 3] or the goal
[99, 99, 3], so the planner threads a 140 m path through them. Each command runs as a user
runs it, `python -m quadsim ...` in a process of its own; the table gives its wall time, its CPU
time (user + sys) and its peak RSS (the child's own rusage: ru_utime, ru_stime, ru_maxrss). Ends
by writing benchmarks/results/bench_scale.json (benchmarks/results.py).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

START, GOAL = (1.0, 1.0, 3.0), (99.0, 99.0, 3.0)
KEEP_CLEAR = 1.0  # m from start and goal to the nearest block


def scattered_map(blocks: int, seed: int = 0) -> dict:
    """The benchmark's map: `blocks` random boxes (fewer: those near start and goal are dropped)."""
    rng = np.random.default_rng(seed)
    lo = rng.uniform([0, 0, 0], [99.8, 99.8, 5.8], size=(blocks, 3))
    hi = np.minimum(lo + rng.uniform(0.1, 0.2, size=(blocks, 3)), [100, 100, 6])
    keep = np.ones(blocks, bool)
    for p in (START, GOAL):
        keep &= np.linalg.norm(np.maximum(np.maximum(lo - p, np.asarray(p) - hi), 0), axis=1) > KEEP_CLEAR
    extents = np.round(np.column_stack([lo[:, 0], hi[:, 0], lo[:, 1], hi[:, 1], lo[:, 2], hi[:, 2]])[keep], 3)
    return {"bounds": {"extents": [0, 100, 0, 100, 0, 6]}, "blocks": [{"extents": e} for e in extents.tolist()],
            "start": list(START), "goal": list(GOAL), "resolution": 0.2, "margin": 0.175}


def timed(*args: str) -> tuple[float, float, float, int]:
    """(wall s, CPU s, peak RSS MB, exit code) of `python -m quadsim ARGS` in a process of its own."""
    t = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "quadsim", *args], stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)  # this child's own rusage: ru_maxrss in KiB on Linux
    proc.returncode = os.waitstatus_to_exitcode(status)
    return time.perf_counter() - t, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024, proc.returncode


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--blocks", type=int, default=100_000)
    parser.add_argument("--keep", metavar="MAP.json", help="write the map here and keep it")
    args = parser.parse_args()
    from results import figure, save

    figures = []
    with tempfile.TemporaryDirectory() as folder:
        path = Path(args.keep or Path(folder) / "scattered.json")
        data = scattered_map(args.blocks)
        path.write_text(json.dumps(data))
        print(f"map: {len(data['blocks'])} blocks, {path.stat().st_size / 1e6:.1f} MB\n")
        print("| command | wall (s) | CPU (s) | peak RSS (MB) | exit |")
        print("| --- | --- | --- | --- | --- |")
        peaks, codes = [], []
        for command in (["check", str(path)], ["plan", str(path)], ["fly", str(path)]):
            wall, cpu, peak, code = timed(*command)
            peaks.append(peak)
            codes.append(code)
            print(f"| quadsim {command[0]} | {wall:.1f} | {cpu:.1f} | {peak:.0f} | {code} |")
            what = f"`quadsim {command[0]}` of {len(data['blocks']):,} random blocks, whole process"
            # issue 26: a map of 100k blocks should check in a few seconds; plan and fly have no target
            target = "a few s (issue 26)" if command[0] == "check" else None
            figures += [figure(f"{what} (wall)", wall, "s", target=target), figure(f"{what} (CPU)", cpu, "s")]
        figures += [figure("check, plan and fly of that map: the largest peak RSS", max(peaks), "MB"),
                    figure("check, plan and fly of that map: every one exited 0", all(c == 0 for c in codes),
                           "(1 = yes)", target="1", met=all(c == 0 for c in codes))]
    save("bench_scale", figures)


if __name__ == "__main__":
    main()
