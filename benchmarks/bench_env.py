"""Environment steps a second: quadsim's native vector env beside RotorPy's Gymnasium env.

    python benchmarks/bench_env.py                                  # 1, 16, 64, 256 copies
    python benchmarks/bench_env.py --copies 64 --repeats 5 --rotorpy-python /tmp/rotorpy/bin/python

Both step a hover task with collective thrust and body-rate actions (hover thrust plus small
seeded noise) at 100 Hz, 0.01 s of simulated time an env step: quadsim/Hover-v0 through
`gymnasium.make_vec(..., vectorization_mode="vector_entry_point")` at two physics rates
(`physics_rate=`: 500 Hz, the default, five MuJoCo steps an env step with the rate loop at
500 Hz; and 100 Hz, one MuJoCo step an env step with the rate loop at 100 Hz, as RotorPy's
env integrates one 0.01 s step with its rate loop at 100 Hz), and RotorPy's QuadrotorEnv
(Quadrotor-v0, its batched torch env, torch on one thread). RotorPy needs torch, so it runs
in its own venv (`python -m venv /tmp/rotorpy && /tmp/rotorpy/bin/pip install
'rotorpy[batched]' gymnasium stable-baselines3 torch`), called from here as a subprocess, the
measurements interleaved. Printed: medians over the repeats of env steps (copies x steps) per
wall second and per CPU second of the process ("per core": both run on one thread).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

DEFAULT_ROTORPY = "/tmp/rotorpy/bin/python"
STEPS_NOISE = 0.05


def measure(step, seconds: float, n: int) -> dict:
    """Call step() for at least `seconds` of wall time; env steps per wall and CPU second."""
    step()  # warm up (first call allocations)
    k, w, c = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - w < seconds:
        step()
        k += 1
    wall, cpu = time.perf_counter() - w, time.process_time() - c
    return {"wall": n * k / wall, "cpu": n * k / max(cpu, 1e-9)}


def quadsim_rate(n: int, seconds: float, physics_rate: float = 500.0) -> dict:
    """CTBR actions, the rate loop and MuJoCo at physics_rate Hz."""
    import gymnasium as gym

    import quadsim.envs  # noqa: F401  (registers the envs)

    env = gym.make_vec("quadsim/Hover-v0", num_envs=n, vectorization_mode="vector_entry_point",
                       physics_rate=physics_rate)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = env.copies.actions.hover + rng.uniform(-STEPS_NOISE, STEPS_NOISE, (64, n, 4)).astype(np.float32)
    i = [0]

    def step():
        env.step(actions[i[0] % 64])
        i[0] += 1

    return measure(step, seconds, n)


def rotorpy_rate(n: int, seconds: float) -> dict:
    """Run inside RotorPy's venv."""
    import torch

    torch.set_num_threads(1)
    from rotorpy.learning.quadrotor_environments import QuadrotorEnv
    from rotorpy.vehicles.crazyflie_params import quad_params

    hover_speed = float(np.sqrt(quad_params["mass"] * 9.81 / (4 * quad_params["k_eta"])))
    x0 = {"x": torch.zeros(n, 3).double(), "v": torch.zeros(n, 3).double(),
          "q": torch.tensor([0, 0, 0, 1]).repeat(n, 1).double(), "w": torch.zeros(n, 3).double(),
          "wind": torch.zeros(n, 3).double(), "rotor_speeds": torch.full((n, 4), hover_speed).double()}
    env = QuadrotorEnv(n, initial_states=x0, control_mode="cmd_ctbr", quad_params=dict(quad_params))
    env.reset()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-STEPS_NOISE, STEPS_NOISE, (64, n, 4)).astype(np.float32)
    i = [0]

    def step():
        env.step(actions[i[0] % 64])
        i[0] += 1

    return measure(step, seconds, n)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--copies", default="1,16,64,256")
    ap.add_argument("--seconds", type=float, default=1.5, help="wall seconds a measurement")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rotorpy-python", default=DEFAULT_ROTORPY)
    ap.add_argument("--rotorpy-worker", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.rotorpy_worker is not None:
        print(json.dumps(rotorpy_rate(args.rotorpy_worker, args.seconds)))
        return
    from bench_loop import machine
    from results import figure, save

    print(machine())
    have_rotorpy = os.path.exists(args.rotorpy_python)
    if not have_rotorpy:
        print(f"RotorPy: {args.rotorpy_python} not found (see this file's docstring); quadsim only")
    rows = []
    for n in map(int, args.copies.split(",")):
        ours, coarse, theirs = [], [], []
        for _ in range(args.repeats):
            ours.append(quadsim_rate(n, args.seconds))
            coarse.append(quadsim_rate(n, args.seconds, physics_rate=100.0))
            if have_rotorpy:
                out = subprocess.run([args.rotorpy_python, __file__, "--rotorpy-worker", str(n),
                                      "--seconds", str(args.seconds)], capture_output=True, text=True, check=True)
                theirs.append(json.loads(out.stdout.strip().splitlines()[-1]))
        med = lambda xs, key: float(np.median([x[key] for x in xs])) if xs else float("nan")  # noqa: E731
        rows.append((n, med(ours, "wall"), med(ours, "cpu"), med(theirs, "wall"), med(theirs, "cpu"),
                     med(coarse, "cpu")))
        print(f"{n} copies done", file=sys.stderr)
    print("\n| copies | quadsim steps/s (wall) | quadsim steps/s (per CPU s) | RotorPy steps/s (wall) "
          "| RotorPy steps/s (per CPU s) | ratio per CPU s | quadsim 100 Hz physics (per CPU s) "
          "| its ratio |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for n, ow, oc, rw, rc, cc in rows:
        print(f"| {n} | {ow:,.0f} | {oc:,.0f} | {rw:,.0f} | {rc:,.0f} | {oc / rc:.1f}x | {cc:,.0f} | {cc / rc:.1f}x |")
    figures = []
    for n, ow, oc, rw, rc, cc in rows:
        figures.append(figure(f"vector env, {n} copies, 500 Hz physics", oc, "env steps per CPU s"))
        if have_rotorpy:
            figures.append(figure(f"vector env, {n} copies, 100 Hz physics, against RotorPy's Quadrotor-v0",
                                  cc / rc, "x (per CPU s)", target=">= 20" if n == 64 else None,
                                  met=cc / rc >= 20 if n == 64 else None))
    save("bench_env", figures)


if __name__ == "__main__":
    main()
