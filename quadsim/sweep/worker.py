"""Flying tasks, in a worker process: one task (`run_task`) or a chunk of them through one
`fly_batch` call (`run_chunk`), each within a wall-time limit, every outcome a row.

`run_work` is what the pool and Ray workers run; it and the `flight` hooks are pickled by
qualified name, so they stay top-level functions.
"""

from __future__ import annotations

import ctypes
import json
import os
import signal
import sys
import threading
import time
import traceback
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

from threadpoolctl import threadpool_limits

from quadsim.control.plugins import controller_limits
from quadsim.errors import PlanningError, WriteError
from quadsim.mission import FlightResult, fly
from quadsim.planning.pipeline import Plan, plan
from quadsim.record.metrics import flight_metrics
from quadsim.sim import Simulator
from quadsim.sim.batch import fly_batch
from quadsim.sim.jit import numba_available
from quadsim.sweep.rows import ERROR, NO_PATH, WALL_TIMEOUT, failed_row, row_from_result
from quadsim.sweep.tasks import SweepTask
from quadsim.world import World, world_from_dict

DEFAULT_FLIGHT_TIMEOUT = 120.0  # s of wall time; flights take ~0.1-1 s, planning included


def batch_engine() -> str:
    """The engine a sweep's chunks fly: numba when it is installed, since a worker flies
    enough flights to pay for loading its kernel (a single flight's "auto" could not know)."""
    return "numba" if numba_available() else "python"


PARENT_POLL = 1.0  # s between a worker's looks at whether the sweep that started it still runs
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent(parent: int) -> None:
    """Pool worker initializer: end this worker when the sweep process `parent` dies (kill -9
    included), so no orphan flies on for minutes holding the sweep's stdout open. Linux kills
    it at once (PR_SET_PDEATHSIG); elsewhere a thread notices the new parent within PARENT_POLL."""
    if sys.platform.startswith("linux"):
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True, name="watch-parent").start()


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:  # checked first: the parent may have died before prctl
        time.sleep(PARENT_POLL)
    os._exit(1)


def _task_world(task: SweepTask):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the driver showed the map's warnings when it loaded it
        return world_from_dict(json.loads(task.map_text), task.map_source, name=task.map_name)


def fly_task(task: SweepTask) -> dict:
    """Plan and fly one task (recording it if asked) and return its row."""
    result = fly(_task_world(task), speed=task.speed, planner=task.planner, config=task.config,
                 controller=task.controller, profile=task.profile)
    return _result_row(task, result)


def _result_row(task: SweepTask, result: FlightResult) -> dict:
    """The row of a flown task, recording the flight first if the task asks."""
    record = None
    if task.record_dir is not None:
        from quadsim.record.recording import record_flight

        folder = Path(task.record_dir)
        folder.mkdir(parents=True, exist_ok=True)  # here, so it exists on whichever node flew
        record = str(record_flight(folder / task.record_name, result.world, result.flight, result.plan,
                                   every=task.record_every))
    return {**row_from_result({**result.as_dict(), "record": record, "settings": task.settings}, task.repeat),
            **dict(task.varied)}


class _WallTimeout(BaseException):
    """Raised by the alarm; a BaseException so no `except Exception` on the way swallows it."""


def _raise_wall_timeout(signum, frame):
    raise _WallTimeout


def run_task(task: SweepTask, flight_timeout: float = DEFAULT_FLIGHT_TIMEOUT,
             flight: Callable[[SweepTask], dict] = fly_task) -> dict:
    """Fly `task` with `flight` within `flight_timeout` seconds of wall time and return its row,
    whatever happens: no path, an exception and an overrun become rows with status no_path,
    error and wall_timeout. Ctrl-C (KeyboardInterrupt) and a recording that could not be
    written (WriteError: no row may point at a file that is not there) pass through.

    Must run in a process's main thread (pool and Ray workers do): the limit is a SIGALRM
    timer, which interrupts Python code between bytecodes, so a single long C call ends first.
    `flight` is what the tests swap for one that raises or hangs; it must be a top-level function.
    """
    t0 = time.perf_counter()
    previous = signal.signal(signal.SIGALRM, _raise_wall_timeout)
    signal.setitimer(signal.ITIMER_REAL, flight_timeout)
    try:
        return flight(task)
    except _WallTimeout:
        return failed_row(task, WALL_TIMEOUT, f"ran past the flight time limit of {flight_timeout:g} s "
                                              "of wall time", time.perf_counter() - t0)
    except PlanningError as e:
        return failed_row(task, NO_PATH, str(e), time.perf_counter() - t0)
    except WriteError:
        raise  # a full disk stops the sweep: the flight gets no row, so --resume flies it again
    except Exception as e:
        return failed_row(task, ERROR, _describe(e), time.perf_counter() - t0)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _describe(e: BaseException) -> str:
    """'TypeError: ... (at minsnap.py:42)': the exception and the line that raised it."""
    frames = traceback.extract_tb(e.__traceback__)
    where = f" (at {Path(frames[-1].filename).name}:{frames[-1].lineno})" if frames else ""
    return f"{type(e).__name__}: {e}{where}"


def run_chunk(tasks: Sequence[SweepTask], flight_timeout: float = DEFAULT_FLIGHT_TIMEOUT,
              flight: Callable[[SweepTask], dict] = fly_task) -> list[dict]:
    """The rows of `tasks`, in order, each equal to `run_task(task, flight_timeout, flight)`'s
    but for the wall times: planned one by one, flown together by one `fly_batch` call.

    Failures stay one row each: a task that finds no path is a no_path row, one that raises
    while it is planned or measured an error row. If the batch itself raises, or the chunk
    runs past its wall-time limit (flight_timeout x its size, planning included), the chunk's
    tasks are flown again one by one by `run_task`, each with its own limit, so only the
    culprit ends as error or wall_timeout. Flights with physics substeps (where `fly_batch`
    agrees with `Simulator.run` only to the solver's tolerance), and every task when `flight`
    is not `fly_task` (the tests' hooks), are flown by `run_task` too.

    Wall times: planning_time is each task's own; the chunk's simulation time (building its
    Simulators and the `fly_batch` call) is shared among its flights in proportion to their
    control steps, so the column still sums to the time spent.
    Must run in a process's main thread, as `run_task` must.
    """
    tasks = list(tasks)
    rows: list[dict | None] = [None] * len(tasks)
    if flight is fly_task and len(tasks) > 1:
        previous = signal.signal(signal.SIGALRM, _raise_wall_timeout)
        signal.setitimer(signal.ITIMER_REAL, flight_timeout * len(tasks))
        try:
            rows = _fly_chunk(tasks)
        except WriteError:
            raise
        except (_WallTimeout, Exception):
            rows = [None] * len(tasks)
        finally:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, previous)
    return [run_task(task, flight_timeout, flight) if row is None else row for task, row in zip(tasks, rows)]


@dataclass
class _Planned:
    """A chunk's task that has a plan and a Simulator, waiting for the batch."""

    index: int
    world: World
    plan: Plan
    simulator: Simulator
    planning_time: float
    started: float  # perf_counter when the task began


def _fly_chunk(tasks: list[SweepTask]) -> list[dict | None]:
    """`run_chunk`'s batched path: a row per task, None for a task to fly alone. Raises when
    the batch does."""
    rows: list[dict | None] = [None] * len(tasks)
    planned: list[_Planned] = []
    scenes: list[tuple[tuple, World, Simulator]] = []  # (map and config, world, Simulator), shared
    build_time = 0.0
    for i, task in enumerate(tasks):
        if task.profile is not None and not task.profile.is_ideal:
            continue  # a profile's effects fly the profiled loop, alone: left None
        t0 = time.perf_counter()
        try:  # as mission.fly: plan, then the flown world and its Simulator
            world = _task_world(task)
            tp = time.perf_counter()  # planning_time starts here, as in mission.fly
            the_plan = plan(world, speed=task.speed, planner=task.planner,
                            limits=controller_limits(task.controller))
            t1 = time.perf_counter()
            key = (task.map_name, task.map_source, task.map_text, task.config, task.controller, task.profile)
            scene = next((s for s in scenes if s[0] == key), None)
            if scene is None:  # an ideal profile may still set the goal tolerance: the Simulator applies it
                scene = (key, world, Simulator(world, task.config, task.controller, task.profile))
                scenes.append(scene)
            build_time += time.perf_counter() - t1
        except PlanningError as e:
            rows[i] = failed_row(task, NO_PATH, str(e), time.perf_counter() - t0)
            continue
        except Exception as e:
            rows[i] = failed_row(task, ERROR, _describe(e), time.perf_counter() - t0)
            continue
        if scene[2].substeps > 1:
            continue  # flown alone: left None
        planned.append(_Planned(i, scene[1], the_plan, scene[2], t1 - tp, t0))
    if not planned:
        return rows
    t2 = time.perf_counter()
    # A chunk exists because the runner found that batching pays over this worker's many flights.
    auto = all(p.simulator.config.engine == "auto" for p in planned)
    flights = fly_batch([p.simulator for p in planned], [p.plan.trajectory for p in planned],
                        engine=batch_engine() if auto else None)
    simulation_time = build_time + time.perf_counter() - t2
    steps = sum(len(f.log.time) for f in flights)
    for p, flown in zip(planned, flights):
        task = tasks[p.index]
        try:
            metrics = flight_metrics(flown, p.world, p.simulator.vehicle)
            share = simulation_time * len(flown.log.time) / steps if steps else simulation_time / len(flights)
            result = FlightResult(p.world, p.plan, flown, metrics, task.speed, p.planning_time, share,
                                  task.controller)
            rows[p.index] = _result_row(task, result)
        except WriteError:
            raise
        except Exception as e:
            rows[p.index] = failed_row(task, ERROR, _describe(e), time.perf_counter() - p.started)
    return rows


def run_work(work: SweepTask | tuple[SweepTask, ...], flight_timeout: float,
             flight: Callable[[SweepTask], dict]) -> dict | list[dict]:
    """What a worker runs: a task's row (`run_task`), or a chunk's rows (`run_chunk`).

    A worker has a core to itself (a pool has a worker a core, Ray a CPU a task): the BLAS and
    OpenMP libraries loaded so far (numpy's, scipy's, CoACD's) get one thread each. Their own
    pools, a thread a core, spin on the other workers' cores for no gain here (CHANGELOG.md,
    0.2.0). Set at every call (~0.3 ms): a task may load another library."""
    threadpool_limits(1)
    if isinstance(work, tuple):
        return run_chunk(work, flight_timeout, flight)
    return run_task(work, flight_timeout, flight)
