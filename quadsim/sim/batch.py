"""Many independent flights: `fly_batch(flights, trajectories) -> [Flight]`, each exactly
`Simulator.run` (tests/test_batch.py compares them bit for bit).

A sweep's flights share nothing but the code that runs them. With the compiled flight loop
(quadsim.sim.native), one built-in flight already runs inside MuJoCo's stepping at close to
its cost, so flights are flown one after another rather than stepped side by side (which
cost a Python round trip a control step: CHANGELOG.md, 0.2.0). What a batch adds:

- each distinct Simulator or World's scene is compiled once;
- the engine is resolved once for the whole batch: "auto" weighs numba's one-off load
  against every flight's steps, not one flight's;
- with threads > 1, the numba flights of the built-in se3 spread over that many threads
  (the compiled loop runs without the GIL); plug-in and profiled flights, and the python
  engine, fly on the calling thread;
- Ctrl-C keeps every flight flown so far (BatchInterrupted).
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from quadsim.planning.trajectory import Trajectory
from quadsim.sim.config import SimConfig
from quadsim.sim.flightlog import Flight, Status
from quadsim.sim.jit import resolve_engine
from quadsim.sim.loop import FlightInterrupted, Simulator, flight_log
from quadsim.world import World


class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C during `fly_batch`; `flights` holds every flight up to that moment, in order
    (the ones still flying end with status INTERRUPTED)."""

    def __init__(self, flights: list[Flight]):
        super().__init__("batch interrupted by the user")
        self.flights = flights


def fly_batch(flights: Sequence[Simulator | World], trajectories: Sequence[Trajectory],
              config: SimConfig | None = None, stop_at_goal: bool | Sequence[bool] = True,
              threads: int = 0, engine: str | None = None) -> list[Flight]:
    """Fly `trajectories[i]` with `flights[i]` for every i; return the Flights in order, each
    equal to `Simulator(...).run(trajectories[i], stop_at_goal)`.

    flights: Simulators (each with its own world, config and controller) or Worlds (flown
        with `config`, default SimConfig()); flights may differ in world, gains, rates and
        length. The same Simulator or World object may appear many times: its scene is
        compiled once.
    stop_at_goal: one bool for all flights or one per flight (see Simulator.run).
    threads: 0 or 1 flies every flight on the calling thread (one core); n > 1 flies the
        built-in se3's numba flights on n threads at once.
    engine: one of quadsim.sim.jit.ENGINES; None: each flight's config.engine. "auto" is resolved
        against the steps of the whole batch.
    A KeyboardInterrupt raises BatchInterrupted carrying the flights so far.
    """
    flights, trajectories = list(flights), list(trajectories)
    if len(flights) != len(trajectories):
        raise ValueError(f"fly_batch needs one trajectory per flight: got {len(flights)} flights "
                         f"and {len(trajectories)} trajectories")
    if isinstance(stop_at_goal, (bool, np.bool_)):
        stops = [bool(stop_at_goal)] * len(flights)
    else:
        stops = [bool(s) for s in stop_at_goal]
        if len(stops) != len(flights):
            raise ValueError(f"stop_at_goal: expected one bool or {len(flights)}, got {len(stops)}")
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 0:
        raise ValueError(f"threads must be a non-negative integer, got {threads!r}")
    if engine is not None:
        resolve_engine(engine)  # a bad name fails before anything flies
    if config is not None and not isinstance(config, SimConfig):
        raise TypeError(f"config must be a SimConfig, got {type(config).__name__}")
    sims: dict[int, Simulator] = {}
    for item in flights:
        if id(item) not in sims:
            if isinstance(item, Simulator):
                sims[id(item)] = item
            elif isinstance(item, World):
                sims[id(item)] = Simulator(item, config if config is not None else SimConfig())
            else:
                raise TypeError(f"fly_batch flies Simulators or Worlds, got {type(item).__name__}")
    jobs = [(sims[id(item)], trajectory, stop) for item, trajectory, stop in zip(flights, trajectories, stops)]
    steps = sum(sim.config.flight_steps(t.duration) for sim, t, _ in jobs)
    engines = [resolve_engine(engine or sim.config.engine, steps=steps) for sim, _, _ in jobs]
    results: list[Flight | None] = [None] * len(jobs)
    pooled = [i for i, (sim, _, _) in enumerate(jobs)
              if threads > 1 and engines[i] == "numba" and sim.controller is None and sim.profile is None]
    pool = ThreadPoolExecutor(threads) if pooled else None
    futures, current = {}, None
    try:
        futures = {i: pool.submit(_run, *jobs[i], engines[i]) for i in pooled}
        for i, job in enumerate(jobs):
            if i not in futures:
                current = i
                results[i] = _run(*job, engines[i])
        for i, future in futures.items():
            results[i] = future.result()
    except KeyboardInterrupt as e:
        if pool is not None:  # flights already flying finish (a compiled call is not interruptible)
            pool.shutdown(wait=True, cancel_futures=True)
            for i, future in futures.items():
                if future.done() and not future.cancelled():
                    results[i] = future.result()
        if isinstance(e, FlightInterrupted) and results[current] is None:
            results[current] = e.flight
        raise BatchInterrupted(_interrupted(results, jobs)) from e
    finally:
        if pool is not None:
            pool.shutdown()
    return results


def _run(sim: Simulator, trajectory: Trajectory, stop: bool, engine: str) -> Flight:
    return sim.run(trajectory, stop, engine=engine)


def _interrupted(results, jobs) -> list[Flight]:
    """results with the flights not flown yet as empty INTERRUPTED flights."""
    out = []
    for r, (sim, trajectory, _) in zip(results, jobs):
        if r is None:
            times, table = sim.reference_table(trajectory)
            empty = np.empty((0, sim.row.columns))
            r = Flight(Status.INTERRUPTED, "interrupted by the user at t=0.000 s", 0.0, table[0, 0:3].copy(), None,
                       flight_log(times, table, empty, sim.row, sim.vehicle, sim.actuation))
        out.append(r)
    return out
