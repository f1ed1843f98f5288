"""quadsim side by side with crazyflow, RotorPy and PyFlyt, and MuJoCo's own floors (issue 17).

    python benchmarks/bench_peers.py                          # N = 1, 16, 64; 3 rounds
    python benchmarks/bench_peers.py --ns 1 16 64 256 1024 --rounds 5 --core 1
    python benchmarks/bench_peers.py --python rotorpy=/tmp/peers-rotorpy/bin/python \\
        --python crazyflow=/tmp/peers-crazyflow/bin/python --python pyflyt=/tmp/peers-pyflyt/bin/python

The task: 10 s of a 1 m circle at 1.5 m/s about (0, 0, 1.5) m, started at rest at its first
point, 500 Hz control, each contender's own vehicle model and controller, one drone a world
and N worlds (a batch) where the contender has batches. Every contender runs in a subprocess
of its own interpreter (a venv per peer: their pins clash), pinned to one core
(os.sched_setaffinity), warmed up (compiled) untimed, then timed; rounds run the contenders
interleaved, in a rotated order, so machine load hits them alike. Printed per row: medians
with min/max of wall and CPU time, drone-seconds simulated per wall second (N x 10 s / wall),
and the tracking error, RMS distance to the analytic circle over 0-10 s and over 2-10 s (the
start, from rest onto a moving reference, is a transient each controller meets its own way).

The floors, in quadsim's scene (the open world's Crazyflie, hovering at the circle's start):
a bare `mj_step` Python loop, one `mj_step(nstep=5000)` call, and `mujoco.rollout` of N
worlds for 5000 steps in calls of 100 steps: physics and nothing else, what a closed loop can approach.
The rollout runs three ways: hovering (the floor the issue names), the same hover turned
0.5 rad about the vertical, and replaying quadsim's own rotor commands of the circle open loop
(the physics of this very flight, which costs MuJoCo more a step than a level hover: the fair
floor for a flying closed loop). Every floor steps the Simulator's model (sensors off, as the
flights step it) and is timed twice: with the mujoco package's default stage timers, which
read a clock ~20 times a step (the issue's floors had them, and sensors on), and with those
timers off (quadsim.sim.timers.off), as quadsim's own flights step: like for like.
PyFlyt, whose cost grows linearly with N, runs N <= SLOW_MAX_N only; RotorPy N = 1.
A contender whose interpreter is missing, or whose package is not installed there, is
reported as skipped with the reason; one that fails prints its error line.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

SECONDS, RADIUS, SPEED, HEIGHT, RATE = 10.0, 1.0, 1.5, 1.5, 500.0
STEPS = int(SECONDS * RATE)
SLOW_MAX_N = 16  # PyFlyt steps drones one by one in Python: N = 64 would take a minute a run
CONTENDERS = ("quadsim", "floors", "rotorpy", "crazyflow", "pyflyt")


# -- shared by the workers (each runs in its own interpreter; only the standard library and numpy)
def circle_error(t, position) -> tuple[float, float]:
    """RMS distance (cm) of `position` (n, 3) at times `t` (n,) to the analytic circle, over
    0-10 s and over 2-10 s."""
    import numpy as np

    t, p = np.asarray(t, dtype=float), np.asarray(position, dtype=float)
    keep = t <= SECONDS + 1e-9
    t, p = t[keep], p[keep]
    w = SPEED / RADIUS
    ref = np.stack([RADIUS * np.cos(w * t), RADIUS * np.sin(w * t), np.full_like(t, HEIGHT)], axis=1)
    d2 = ((p - ref) ** 2).sum(axis=1)
    late = t >= 2.0
    return float(np.sqrt(d2.mean()) * 100), float(np.sqrt(d2[late].mean()) * 100)


def timed(fn):
    """(wall s, cpu s, result) of one call."""
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - w, time.process_time() - c, out


def row(variant, n, wall, cpu, sim_seconds, rms=(float("nan"), float("nan")), **extra):
    return dict(variant=variant, n=n, wall=wall, cpu=cpu, sim_seconds=sim_seconds,
                rms_cm=rms[0], rms_late_cm=rms[1], **extra)


# -- workers: each yields rows; `repeats` timed runs after one untimed warm-up
def worker_quadsim(ns, repeats):
    from quadsim.planning.trajectory import Circle
    from quadsim.sim import SimConfig, Simulator, open_world
    from quadsim.sim.batch import fly_batch

    circle = Circle((0.0, 0.0, HEIGHT), RADIUS, SPEED, laps=SECONDS * SPEED / (2 * math.pi * RADIUS))
    world = open_world()
    for engine in ("numba", "python"):
        sim = Simulator(world, SimConfig(engine=engine))
        flight = sim.run(circle)  # warm-up: numba compiles or loads its cache
        rms = circle_error(flight.log.time, flight.log.position)
        del flight  # as for batches below: no log held while the next flight is timed
        for _ in range(repeats):
            w, c, f = timed(lambda: sim.run(circle))
            yield row(f"Simulator.run, engine {engine}", 1, w, c, len(f.log) / RATE, rms)
            del f
    sim = Simulator(world, SimConfig(engine="numba"))
    for n in ns:
        flights = fly_batch([sim] * n, [circle] * n, engine="numba")
        rms = circle_error(flights[0].log.time, flights[0].log.position)
        # Each batch's logs (~2.5 MB a flight) are let go before the next is timed, as a sweep
        # keeps metrics, not logs: memory the VM has never backed costs ~9 us a page to touch.
        del flights
        for _ in range(repeats):
            w, c, fs = timed(lambda: fly_batch([sim] * n, [circle] * n, engine="numba"))
            yield row("fly_batch, engine numba", n, w, c, sum(len(f.log) for f in fs) / RATE, rms)
            del fs
    yield from vector_env(ns, repeats)


def vector_env(ns, repeats):
    """quadsim/Hover-v0's vector env (one compiled call an env step over every copy): CTBR
    hover actions with seeded noise at 100 Hz, five 2 ms MuJoCo steps an env step, SECONDS of
    simulated time a copy (episodes that end are reset inside the step, as in training)."""
    import gymnasium as gym
    import numpy as np

    import quadsim.envs  # noqa: F401  (registers the envs)

    steps = round(SECONDS * 100)
    for n in ns:
        env = gym.make_vec("quadsim/Hover-v0", num_envs=n, vectorization_mode="vector_entry_point")
        env.reset(seed=0)
        rng = np.random.default_rng(0)
        actions = env.copies.actions.hover + rng.uniform(-0.05, 0.05, (steps, n, 4)).astype(np.float32)

        def episode():
            for action in actions:
                env.step(action)

        episode()
        for _ in range(repeats):
            w, c, _ = timed(episode)
            yield row("vector env Hover-v0, CTBR, 500 Hz physics", n, w, c, n * SECONDS)
        env.close()


def worker_floors(ns, repeats):
    import mujoco
    import mujoco.rollout
    import numpy as np

    from quadsim.planning.trajectory import Circle
    from quadsim.sim import Simulator, open_world, timers

    sim = Simulator(open_world())
    model = sim.model  # as the flights step it: sensors off
    data = mujoco.MjData(model)
    data.qpos[0:3] = (RADIUS, 0.0, HEIGHT)
    data.act[:] = data.ctrl[:] = sim.vehicle.hover_thrust
    mujoco.mj_forward(model, data)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state0, spec)
    steps_per_control = max(1, round(1.0 / (RATE * model.opt.timestep)))
    nstep = STEPS * steps_per_control

    def reset():
        mujoco.mj_setState(model, data, state0, spec)

    def loop():
        step = mujoco.mj_step
        for _ in range(nstep):
            step(model, data)

    def one_call():
        mujoco.mj_step(model, data, nstep=nstep)

    # As the mujoco package steps (its clock in mjcb_time), and as quadsim's flights step.
    timings = (("", contextlib.nullcontext), (", stage timers off", timers.off))
    for name, fn in (("bare mj_step loop", loop), (f"one mj_step(nstep={nstep}) call", one_call)):
        reset()
        fn()
        for _ in range(repeats):
            for suffix, timing in timings:  # alternated: load hits both alike
                reset()
                with timing():
                    w, c, _ = timed(fn)
                yield row(name + suffix, 1, w, c, SECONDS)
    roll = mujoco.rollout.Rollout(nthread=0)
    chunk = 100  # steps a rollout call: the whole flight's states of 1024 worlds would take 0.7 GB
    # The physics of the flight itself: quadsim's own rotor commands of the circle, replayed
    # open loop (a flying Crazyflie costs MuJoCo more a step than a hovering one).
    circle = Circle((0.0, 0.0, HEIGHT), RADIUS, SPEED, laps=SECONDS * SPEED / (2 * math.pi * RADIUS))
    flown = sim.run(circle, engine="python").log.rotor_commands[:nstep]
    hover = np.full((nstep, model.nu), sim.vehicle.hover_thrust)
    # The same hover turned about the vertical: a level body at rest takes MuJoCo's shortcuts
    # for the null quaternion (bench_physics.py), a turned one does not.
    yawed = state0.copy()
    yawed[1 + 3:1 + 7] = (math.cos(0.25), 0.0, 0.0, math.sin(0.25))  # 0.5 rad; the state's time comes first
    for name, commands, start in (("hovering", hover, state0), ("hovering, yawed 0.5 rad", hover, yawed),
                                  ("flown commands", flown, state0)):
        for n in ns:
            control = np.ascontiguousarray(np.broadcast_to(commands, (n, nstep, model.nu)))
            out = np.empty((n, chunk, len(state0)))
            sens = np.empty((n, chunk, model.nsensordata))
            datas = [mujoco.MjData(model)]

            def rollout():
                states = np.tile(start, (n, 1))
                for j in range(nstep // chunk):
                    roll.rollout([model] * n, datas, states, control[:, j * chunk:(j + 1) * chunk], nstep=chunk,
                                 state=out, sensordata=sens, skip_checks=True)
                    states = out[:, -1]

            rollout()
            for _ in range(repeats):
                for suffix, timing in timings:
                    with timing():
                        w, c, _ = timed(rollout)
                    yield row(f"mujoco.rollout, {chunk} steps a call, {name}{suffix}", n, w, c, n * SECONDS)


def circle_reference(n_steps: int = STEPS):
    """(n, 3) m, m/s, m/s^2 arrays: the circle's position, velocity and acceleration at the
    control steps k / RATE, k < n."""
    import numpy as np

    t = np.arange(n_steps) / RATE
    w = SPEED / RADIUS
    c, s = np.cos(w * t), np.sin(w * t)
    z = np.zeros_like(t)
    pos = np.stack([RADIUS * c, RADIUS * s, z + HEIGHT], axis=1)
    vel = np.stack([-RADIUS * w * s, RADIUS * w * c, z], axis=1)
    acc = np.stack([-RADIUS * w * w * c, -RADIUS * w * w * s, z], axis=1)
    return t, pos, vel, acc


def worker_rotorpy(ns, repeats):
    """RotorPy's Crazyflie (Multirotor, its defaults: drag, solve_ivp RK45 each step, motor
    lag) and SE3Control in its default Environment, one drone: RotorPy has no batch here."""
    import numpy as np
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.environments import Environment
    from rotorpy.vehicles.crazyflie_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor

    w = SPEED / RADIUS

    class CircleTrajectory:
        def update(self, t):
            c, s = math.cos(w * t), math.sin(w * t)
            r = RADIUS
            return {"x": np.array([r * c, r * s, HEIGHT]), "x_dot": np.array([-r * w * s, r * w * c, 0.0]),
                    "x_ddot": np.array([-r * w**2 * c, -r * w**2 * s, 0.0]),
                    "x_dddot": np.array([r * w**3 * s, -r * w**3 * c, 0.0]),
                    "x_ddddot": np.array([r * w**4 * c, r * w**4 * s, 0.0]), "yaw": 0.0, "yaw_dot": 0.0,
                    "yaw_ddot": 0.0}

    hover = math.sqrt(quad_params["mass"] * 9.81 / (4 * quad_params["k_eta"]))

    def fly():
        initial = {"x": np.array([RADIUS, 0.0, HEIGHT]), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]),
                   "w": np.zeros(3), "wind": np.zeros(3), "rotor_speeds": np.full(4, hover)}
        np.random.seed(0)
        env = Environment(vehicle=Multirotor(quad_params, initial_state=initial),
                          controller=SE3Control(quad_params), trajectory=CircleTrajectory(), sim_rate=RATE)
        return env.run(t_final=SECONDS, terminate=False)

    result = fly()
    rms = circle_error(result["time"], result["state"]["x"])
    for _ in range(repeats):
        wall, cpu, _ = timed(fly)
        yield row("Environment.run (SE3Control)", 1, wall, cpu, SECONDS, rms)


def worker_crazyflow(ns, repeats):
    """crazyflow's default drone and dynamics (its analytic model, JAX, float32) with its own
    state controller (Mellinger) run at 500 Hz: its usual per-step loop (set the command, step,
    read the state back) for one drone, and the whole flight as one jitted lax.scan for N worlds.
    Compile time is measured apart (the first call)."""
    import jax
    import jax.numpy as jnp
    import numpy as np
    from crazyflow.control import Control
    from crazyflow.sim import Sim
    from crazyflow.sim import functional as F

    _, pos, vel, acc = circle_reference()
    cmd = np.zeros((STEPS, 16), dtype=np.float32)
    cmd[:, 0:3], cmd[:, 3:6], cmd[:, 6:9], cmd[:, 12] = pos, vel, acc, 1.0
    t = np.arange(1, STEPS + 1) / RATE  # the state after step k

    def make(n):
        sim = Sim(n_worlds=n, n_drones=1, control=Control.state, freq=int(RATE), state_freq=int(RATE),
                  attitude_freq=int(RATE), device="cpu")
        start = jnp.tile(jnp.asarray([RADIUS, 0.0, HEIGHT], dtype=jnp.float32), (n, 1, 1))
        sim.default_data = sim.default_data.replace(states=sim.default_data.states.replace(pos=start))
        sim.reset()
        return sim

    sim = make(1)

    def per_step():
        sim.reset()
        out = np.empty((STEPS, 3))
        for k in range(STEPS):
            sim.state_control(cmd[k][None, None])
            sim.step(1)
            out[k] = np.asarray(sim.data.states.pos[0, 0])
        return out

    c0 = time.perf_counter()
    p = per_step()
    compile_s = time.perf_counter() - c0
    rms = circle_error(t, p)
    for _ in range(repeats):
        wall, cpu, _ = timed(per_step)
        yield row("per-step loop (state_control, step(1))", 1, wall, cpu, SECONDS, rms, first_call_s=compile_s)

    for n in ns:
        sim = make(n)
        step = sim._step
        cmds = jnp.asarray(np.broadcast_to(cmd[:, None, None, :], (STEPS, n, 1, 16)))

        def body(data, c):
            data = step(F.state_control(data, c), n_steps=1)
            return data, data.states.pos[:, 0]

        flight = jax.jit(lambda data, cmds: jax.lax.scan(body, data, cmds))

        def scan():
            data, traj = flight(sim.default_data, cmds)
            return np.asarray(jax.block_until_ready(traj))

        c0 = time.perf_counter()
        traj = scan()
        compile_s = time.perf_counter() - c0
        rms = circle_error(t, traj[:, 0])
        for _ in range(repeats):
            wall, cpu, _ = timed(scan)
            yield row("one jitted lax.scan of the flight", n, wall, cpu, n * SECONDS, rms, first_call_s=compile_s)


def worker_pyflyt(ns, repeats):
    """PyFlyt's QuadX (PyBullet physics at 500 Hz, its own cascaded PID position controller,
    mode 7: x, y, yaw rate, z setpoints, at 500 Hz); N drones share one Aviary (PyFlyt's only
    batch), 10 m apart, each flying the circle about its own centre. The Aviary is built
    inside the timed call (its reset is a rebuild)."""
    import numpy as np
    from PyFlyt.core import Aviary

    _, pos, _, _ = circle_reference()
    t = np.arange(1, STEPS + 1) / RATE

    def fly(n):
        offsets = np.zeros((n, 3))
        offsets[:, 0] = 10.0 * np.arange(n)
        env = Aviary(start_pos=offsets + (RADIUS, 0.0, HEIGHT), start_orn=np.zeros((n, 3)), drone_type="quadx",
                     drone_options={"control_hz": int(RATE)}, render=False, physics_hz=int(RATE))
        env.set_mode(7)
        out = np.empty((STEPS, 3))
        for k in range(STEPS):
            for i in range(n):
                x, y, z = pos[k] + offsets[i]
                env.set_setpoint(i, np.array([x, y, 0.0, z]))
            env.step()
            out[k] = env.state(0)[3]
        env.disconnect()
        return out

    for n in [n for n in ns if n <= SLOW_MAX_N]:
        rms = circle_error(t, fly(n))
        for _ in range(repeats):
            wall, cpu, _ = timed(lambda: fly(n))
            yield row("Aviary.step loop (mode 7)", n, wall, cpu, n * SECONDS, rms)


WORKERS = {"quadsim": worker_quadsim, "floors": worker_floors, "rotorpy": worker_rotorpy,
           "crazyflow": worker_crazyflow, "pyflyt": worker_pyflyt}


def worker(name: str, ns, repeats: int, core: int) -> None:
    """In the contender's own interpreter: pin, run, print one JSON line a row."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {core})
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    try:
        for r in WORKERS[name](ns, repeats):
            print(json.dumps(r), flush=True)
    except ImportError as e:
        print(json.dumps({"skipped": f"{name}: {e}"}), flush=True)


# -- the driver
def run_worker(python: str, name: str, ns, repeats: int, core: int, timeout: float) -> list[dict]:
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1",
               XLA_FLAGS="--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1",
               JAX_PLATFORMS="cpu")
    cmd = [python, os.path.abspath(__file__), "--worker", name, "--repeats", str(repeats),
           "--core", str(core), "--ns", *map(str, ns)]
    try:
        # In a scratch directory: MuJoCo writes MUJOCO_LOG.TXT into the working directory on warnings.
        with tempfile.TemporaryDirectory() as scratch:
            p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=scratch)
    except (OSError, subprocess.TimeoutExpired) as e:
        return [{"skipped": f"{name}: {e}"}]
    rows = [json.loads(line) for line in p.stdout.splitlines() if line.startswith("{")]
    if p.returncode != 0:
        last = (p.stderr.strip().splitlines() or ["no output"])[-1]
        rows.append({"skipped": f"{name}: exit {p.returncode}: {last}"})
    for r in rows:
        r.setdefault("contender", name)
    return rows


def spread(xs) -> str:
    return f"{statistics.median(xs):8.3f} ({min(xs):.3f}-{max(xs):.3f})"


def report(rows: list[dict]) -> dict[tuple, float]:
    """Prints the table; returns drone-seconds a CPU second of each (contender, variant, N)."""
    skipped = sorted({r["skipped"] for r in rows if "skipped" in r})
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        if "skipped" not in r:
            groups.setdefault((r["contender"], r["variant"], r["n"]), []).append(r)
    print(f"{'contender / variant':80s} {'N':>5s} {'wall s, median (min-max)':>26s} {'cpu s':>8s} "
          f"{'drone-s/s wall':>15s} {'by cpu':>8s} {'RMS cm':>7s} {'2-10 s':>7s}")
    for (contender, variant, n), rs in groups.items():
        wall, cpu = [r["wall"] for r in rs], [r["cpu"] for r in rs]
        sim_s = rs[0]["sim_seconds"]
        print(f"{contender + ': ' + variant:80s} {n:5d} {spread(wall):>26s} {statistics.median(cpu):8.3f} "
              f"{sim_s / statistics.median(wall):15.0f} {sim_s / statistics.median(cpu):8.0f} "
              f"{rs[0]['rms_cm']:7.2f} {rs[0]['rms_late_cm']:7.2f}")
    for (contender, variant, n), rs in groups.items():
        if "first_call_s" in rs[0]:
            print(f"{contender}: {variant}, N = {n}: first call (compile included) {rs[0]['first_call_s']:.2f} s")
    for s in skipped:
        print(f"skipped: {s}")
    return {key: rs[0]["sim_seconds"] / statistics.median([r["cpu"] for r in rs]) for key, rs in groups.items()}


def figures_of(rates: dict[tuple, float], ns: list[int]) -> list[dict]:
    """The issue's targets, from the rates that were measured (a peer not installed drops its own)."""
    from results import figure

    one = rates.get(("quadsim", "Simulator.run, engine numba", 1))
    out = [figure(f"quadsim: {v}, N = {n}", r, "drone-s per CPU s") for (c, v, n), r in rates.items() if c == "quadsim"]
    scan = rates.get(("crazyflow", "one jitted lax.scan of the flight", 1))
    if one and scan:
        out.append(figure("one flight (numba) against crazyflow's jitted scan", one / scan, "x", target=">= 1.5",
                          met=one / scan >= 1.5))
    bare = rates.get(("floors", "bare mj_step loop, stage timers off", 1))
    if one and bare:
        out.append(figure("one flight (numba): time against a bare mj_step loop", bare / one, "x", target="<= 1.3",
                          met=bare / one <= 1.3))
    for n in ns:
        batch = rates.get(("quadsim", "fly_batch, engine numba", n))
        floor = rates.get(("floors", "mujoco.rollout, 100 steps a call, hovering, stage timers off", n))
        if batch and floor and n > 1:
            out.append(figure(f"fly_batch against the rollout floor (level hover), N = {n}", batch / floor, "x",
                              target=">= 0.85", met=batch / floor >= 0.85))
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ns", type=int, nargs="+", default=[1, 16, 64], help="batch sizes (worlds)")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds, one subprocess a contender")
    ap.add_argument("--repeats", type=int, default=1, help="timed runs a variant in each round")
    ap.add_argument("--core", type=int, default=0, help="the core every contender is pinned to")
    ap.add_argument("--only", nargs="+", choices=CONTENDERS, default=list(CONTENDERS))
    ap.add_argument("--python", action="append", default=[], metavar="NAME=PATH",
                    help="the interpreter a contender runs in (default: /tmp/peers-NAME/bin/python "
                         "for peers, this one for quadsim and the floors)")
    ap.add_argument("--timeout", type=float, default=1800.0, help="s a worker may take")
    ap.add_argument("--worker", choices=CONTENDERS, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        worker(args.worker, args.ns, args.repeats, args.core)
        return

    pythons = {name: (sys.executable if name in ("quadsim", "floors") else f"/tmp/peers-{name}/bin/python")
               for name in CONTENDERS}
    for item in args.python:
        name, _, path = item.partition("=")
        if name not in pythons or not path:
            sys.exit(f"error: --python {item!r}: pass NAME=PATH with NAME one of {', '.join(CONTENDERS)}")
        pythons[name] = path
    from bench_startup import machine  # the standard library only, as the driver here

    print(f"machine: {machine()}; every contender pinned to core {args.core}")
    rows: list[dict] = []
    order = list(args.only)
    for k in range(args.rounds):
        for name in order[k % len(order):] + order[:k % len(order)]:
            rows += run_worker(pythons[name], name, args.ns, args.repeats, args.core, args.timeout)
    print(f"load average after: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    from results import save

    save("bench_peers", figures_of(report(rows), args.ns))


if __name__ == "__main__":
    main()
