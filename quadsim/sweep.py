"""Benchmark sweeps: many flights over maps x planners x speeds x repeats, one table row each.

A sweep is a list of small frozen `SweepTask`s, flown by one top-level function (`run_work`:
`run_task` for one, `run_chunk` for a chunk), so a local process pool and a Ray cluster run
the same code and give the same rows. Rows stream into a table file as flights finish, so an
interrupted sweep keeps what it flew and a resumed one skips it.

Flights go to the workers in chunks (`run_chunk`): a chunk's tasks are planned one by one and
flown together by one `fly_batch` call, whose flights equal `Simulator.run`'s bit for bit, so
its rows equal the per-flight path's (`run_task`) but for the wall times. By default
(`chunk_size`) sweeps batch only where it is faster: chunks of at least BATCH_BREAK_EVEN
flights, and with the numba engine enough flights a worker to pay for its compilation.

A flight that raises or overruns its wall-time limit becomes a row too, and the sweep goes
on. Only rows are kept, never flight logs.

Row statuses: the simulator's outcomes (`reached_goal`, `collision`, `out_of_bounds`,
`diverged`, `timeout`: the vehicle never settled at the goal), plus `no_path` (the planner
found none), `error` (the flight raised, or its worker died) and `wall_timeout` (the flight
ran past its wall-time limit; named apart from the simulator's `timeout`).
"""

from __future__ import annotations

import concurrent.futures
import csv
import importlib
import io
import itertools
import json
import logging
import math
import multiprocessing
import os
import re
import signal
import socket
import statistics
import tempfile
import time
import traceback
import warnings
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Iterator, Sequence, Sized

from quadsim.batch import fly_batch
from quadsim.errors import PlanningError, QuadsimError
from quadsim.flightlog import Status
from quadsim.jit import numba_available
from quadsim.metrics import flight_metrics
from quadsim.mission import FlightResult, fly
from quadsim.planning.pipeline import PLANNERS, Plan, plan
from quadsim.sim import SimConfig, Simulator
from quadsim.world import World, load_world, resolve_map_path, world_from_dict

OK = str(Status.REACHED_GOAL)
NO_PATH = "no_path"
ERROR = "error"
WALL_TIMEOUT = "wall_timeout"
BROKEN = (ERROR, WALL_TIMEOUT)  # statuses that say something is wrong, not how the vehicle flew

DEFAULT_FLIGHT_TIMEOUT = 120.0  # s of wall time; flights take ~0.1-1 s, planning included
MAX_SPEEDS = 10_000  # speeds one SPEC may expand to (guards against a typo like 1:8:1e-9)
RAY_CONNECT_TIMEOUT = 5.0  # s to wait for a Ray head at HOST:PORT to answer
MESSAGE_LIMIT = 500  # characters of a failed row's message (Ray errors carry whole tracebacks)
RANGE_TOLERANCE = 1e-9  # steps: a range's stop within this of the grid counts as on it
SPEED_DIGITS = 12  # a range's speeds are rounded to this many decimals (1 + 3 * 0.1 -> 1.3)
# Flights a chunk flies together, per fly_batch engine. Measured on planned flights of the
# shipped maps, 64 flights on one core (benchmarks/bench_sweep.py has the sweep-level figures):
# one at a time 3.0 s; numba chunks of 16: 1.7 s; numpy chunks of 16: 3.7 s, of 32: 2.8 s. The
# numba kernel compiles once in each worker process (~2 s, it is not cached on disk), which a
# worker earns back only after about JIT_FLIGHTS flights.
BATCH_BREAK_EVEN = {"numba": 4, "numpy": 32}  # smallest chunk faster than single flights
DEFAULT_BATCH = {"numba": 16, "numpy": 32}
JIT_FLIGHTS = 100  # flights a worker, at least, before the default batches with numba

# Columns of `FlightResult.as_dict()` that are [x, y, z] lists; a row splits them into _x, _y, _z.
VECTOR_COLUMNS = ("mean_abs_position_error", "mean_abs_velocity_error")
KEY_COLUMNS = ("map", "planner", "speed", "repeat")
WALL_TIME_COLUMNS = ("planning_time", "simulation_time", "wall_time")  # all that differs run to run
COLUMNS = (
    *KEY_COLUMNS, "status", "message", "collided_with",
    "flight_time", "path_length", "mean_speed", "max_speed", "min_clearance", "peak_rotor_saturation",
    *(f"{name}_{axis}" for name in VECTOR_COLUMNS for axis in "xyz"),
    "planned_path_length", "planned_time", *WALL_TIME_COLUMNS, "record",
)
TEXT_COLUMNS = ("map", "planner", "status", "message", "collided_with", "record")
INT_COLUMNS = ("repeat",)
FORMATS = (".csv", ".json", ".jsonl", ".parquet")
JOURNAL_SUFFIX = ".partial.csv"  # beside a .parquet file: the rows of a sweep still running
EXTRAS = {"plot": "matplotlib", "parquet": "pyarrow", "ray": "ray"}  # extra -> module it brings


class SweepError(QuadsimError, ValueError):
    """A sweep's settings or its results file are unusable; the message says which and the fix."""


def require_extra(extra: str, purpose: str):
    """Import the module that the optional extra `extra` installs, or say how to install it."""
    module = EXTRAS[extra]
    try:
        return importlib.import_module(module)
    except ImportError:
        raise SweepError(f"{purpose} needs {module}, which is not installed: "
                         f"pip install 'quadsim[{extra}]'") from None


# --- what to fly --------------------------------------------------------------------------

def parse_speeds(spec: str) -> tuple[float, ...]:
    """Speeds in m/s from 'A,B,C' or a range 'START:STOP:STEP'; a range includes STOP when STOP
    falls on its grid. Duplicates are dropped, order is kept."""
    text = spec.strip()
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise SweepError(f"speeds '{spec}': a range is START:STOP:STEP in m/s, e.g. 1:8:0.5")
        start, stop, step = (_number(p, spec) for p in parts)
        if step <= 0:
            raise SweepError(f"speeds '{spec}': the step must be positive, got {step:g}")
        if stop < start:
            raise SweepError(f"speeds '{spec}': the stop {stop:g} is below the start {start:g}")
        n = math.floor((stop - start) / step + RANGE_TOLERANCE) + 1
        if n > MAX_SPEEDS:
            raise SweepError(f"speeds '{spec}': {n} speeds is more than {MAX_SPEEDS}; use a larger step")
        speeds = [round(start + i * step, SPEED_DIGITS) for i in range(n)]
    else:
        speeds = [_number(p, spec) for p in text.split(",")]
    for v in speeds:
        if v <= 0:
            raise SweepError(f"speeds '{spec}': speeds must be positive m/s, got {v:g}")
    return tuple(dict.fromkeys(speeds))


def _number(text: str, spec: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise SweepError(f"speeds '{spec}': '{text}' is not a number; use a list (1,2,4) "
                         "or a range (1:8:0.5)") from None
    if not math.isfinite(value):
        raise SweepError(f"speeds '{spec}': '{text}' is not a finite number")
    return value


@dataclass(frozen=True)
class SweepTask:
    """One flight of a sweep: small, picklable, and self-contained (the map travels as its
    text, so a Ray node needs no copy of the file).

    map_name: the row's map (the file's stem). map_source: where the map came from (messages).
    map_text: the map file's JSON. speed: requested average speed, m/s. repeat: 0-based index.
    config: controller and simulation settings. record_dir: where to write a .rrd, or None.
    """

    map_name: str
    map_source: str
    map_text: str
    planner: str
    speed: float
    repeat: int = 0
    config: SimConfig = SimConfig()
    record_dir: str | None = None

    @property
    def key(self) -> tuple:
        """The row's identity in a table: (map, planner, speed, repeat)."""
        return (self.map_name, self.planner, self.speed, self.repeat)

    @property
    def record_name(self) -> str:
        return f"{self.map_name}_{self.planner}_v{self.speed:g}_r{self.repeat}.rrd"


def make_tasks(maps: Sequence[str | Path], speeds: Sequence[float], planners: Sequence[str] = ("default",),
               repeat: int = 1, config: SimConfig = SimConfig(),
               record_dir: str | Path | None = None) -> list[SweepTask]:
    """Every map x planner x speed x repeat, in that nesting order. Maps are files or shipped
    map names, loaded and validated here (MapError names the file); each must have its own start
    and goal, and no two may share a name (the row's `map`)."""
    unknown = [p for p in planners if p not in PLANNERS]
    if unknown:
        raise SweepError(f"planner '{','.join(unknown)}' is not known; choose from {', '.join(sorted(PLANNERS))}")
    if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 1:
        raise SweepError(f"repeat must be a whole number of flights >= 1, got {repeat!r}")
    for v in speeds:
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise SweepError(f"speeds must be positive finite m/s, got {v!r}")
    if not maps or not speeds or not planners:
        raise SweepError("a sweep needs at least one map, one planner and one speed")
    loaded: dict[str, tuple[str, str]] = {}
    for m in maps:
        path = resolve_map_path(m)
        world = load_world(path)
        for end in ("start", "goal"):
            if getattr(world, end) is None:
                raise SweepError(f"{path}: the map has no '{end}'; a sweep flies each map's own start "
                                 "and goal, so add one to the file")
        if world.name in loaded and loaded[world.name][0] != str(path):
            raise SweepError(f"{path}: another map in the sweep is also named '{world.name}' "
                             f"({loaded[world.name][0]}); rename one, rows are keyed by map name")
        loaded[world.name] = (str(path), path.read_text())
    folder = None if record_dir is None else str(record_dir)
    return [SweepTask(name, source, text, planner, float(v), r, config, folder)
            for name, (source, text) in loaded.items() for planner in planners
            for v in speeds for r in range(repeat)]


# --- flying one task (runs in a worker) -----------------------------------------------------

def row_from_result(result: dict, repeat: int) -> dict:
    """A table row from what `quadsim fly --json` prints (`FlightResult.as_dict()` plus
    "record"): the same values, with each [x, y, z] error split into _x, _y and _z columns."""
    flat = {"repeat": repeat}
    for name, value in result.items():
        if name in VECTOR_COLUMNS:
            flat.update({f"{name}_{axis}": float(v) for axis, v in zip("xyz", value)})
        else:
            flat[name] = value
    return {c: flat[c] for c in COLUMNS}


def failed_row(task: SweepTask, status: str, message: str, wall_time: float | None) -> dict:
    """The row of a flight that produced no result: metrics empty, the reason in `message`."""
    row = dict.fromkeys(COLUMNS)
    row.update(map=task.map_name, planner=task.planner, speed=task.speed, repeat=task.repeat,
               status=status, message=_one_line(message), wall_time=wall_time)
    return row


def _one_line(text: str) -> str:
    """A message that fits a CSV cell on one line: no colour codes, no newlines, not too long."""
    text = " ".join(re.sub(r"\x1b\[[0-9;]*m", "", text).split())
    return text if len(text) <= MESSAGE_LIMIT else text[:MESSAGE_LIMIT - 3] + "..."


def _task_world(task: SweepTask):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the driver showed the map's warnings when it loaded it
        return world_from_dict(json.loads(task.map_text), task.map_source, name=task.map_name)


def fly_task(task: SweepTask) -> dict:
    """Plan and fly one task (recording it if asked) and return its row."""
    result = fly(_task_world(task), speed=task.speed, planner=task.planner, config=task.config)
    return _result_row(task, result)


def _result_row(task: SweepTask, result: FlightResult) -> dict:
    """The row of a flown task, recording the flight first if the task asks."""
    record = None
    if task.record_dir is not None:
        from quadsim.recording import record_flight

        folder = Path(task.record_dir)
        folder.mkdir(parents=True, exist_ok=True)  # here, so it exists on whichever node flew
        record = str(record_flight(folder / task.record_name, result.world, result.flight, result.plan))
    return row_from_result({**result.as_dict(), "record": record}, task.repeat)


class _WallTimeout(BaseException):
    """Raised by the alarm; a BaseException so no `except Exception` on the way swallows it."""


def _raise_wall_timeout(signum, frame):
    raise _WallTimeout


def run_task(task: SweepTask, flight_timeout: float = DEFAULT_FLIGHT_TIMEOUT,
             flight: Callable[[SweepTask], dict] = fly_task) -> dict:
    """Fly `task` with `flight` within `flight_timeout` seconds of wall time and return its row,
    whatever happens: no path, an exception and an overrun become rows with status no_path,
    error and wall_timeout. Ctrl-C (KeyboardInterrupt) passes through.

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
        t0 = time.perf_counter()
        try:  # as mission.fly: plan, then the flown world and its Simulator
            world = _task_world(task)
            tp = time.perf_counter()  # planning_time starts here, as in mission.fly
            the_plan = plan(world, speed=task.speed, planner=task.planner)
            t1 = time.perf_counter()
            key = (task.map_name, task.map_source, task.map_text, task.config)
            scene = next((s for s in scenes if s[0] == key), None)
            if scene is None:
                flown_world = world.with_endpoints(None, None)
                scene = (key, flown_world, Simulator(flown_world, task.config))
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
    flights = fly_batch([p.simulator for p in planned], [p.plan.trajectory for p in planned])
    simulation_time = build_time + time.perf_counter() - t2
    steps = sum(len(f.log.time) for f in flights)
    for p, flown in zip(planned, flights):
        task = tasks[p.index]
        try:
            metrics = flight_metrics(flown.log, p.world, p.simulator.vehicle)
            share = simulation_time * len(flown.log.time) / steps if steps else simulation_time / len(flights)
            result = FlightResult(p.world, p.plan, flown, metrics, task.speed, p.planning_time, share)
            rows[p.index] = _result_row(task, result)
        except Exception as e:
            rows[p.index] = failed_row(task, ERROR, _describe(e), time.perf_counter() - p.started)
    return rows


def run_work(work: SweepTask | tuple[SweepTask, ...], flight_timeout: float,
             flight: Callable[[SweepTask], dict]) -> dict | list[dict]:
    """What a worker runs: a task's row (`run_task`), or a chunk's rows (`run_chunk`)."""
    if isinstance(work, tuple):
        return run_chunk(work, flight_timeout, flight)
    return run_task(work, flight_timeout, flight)


def chunk_size(batch: int | None, flights: int | None, workers: int) -> int:
    """Flights a worker task carries: at most `batch`, fewer when the sweep's `flights` (None:
    unknown, taken as many) would not give every worker a chunk.

    batch None picks what is fastest here: chunks of DEFAULT_BATCH for fly_batch's engine,
    or single flights (1) when the chunks would be smaller than BATCH_BREAK_EVEN, or, with
    numba, when a worker would fly fewer than JIT_FLIGHTS flights (too few to pay for the
    kernel's compilation)."""
    engine = "numba" if numba_available() else "numpy"
    size = DEFAULT_BATCH[engine] if batch is None else batch
    if flights is not None:
        size = max(min(size, math.ceil(flights / workers)), 1)
    if batch is None:
        few = flights is not None and engine == "numba" and flights < JIT_FLIGHTS * workers
        if few or size < BATCH_BREAK_EVEN[engine]:
            size = 1
    return size


# --- flying many tasks -----------------------------------------------------------------------

def default_workers() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _check_reachable(address: str) -> None:
    """Fail fast on a HOST:PORT that nothing listens on (Ray itself retries for minutes)."""
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not (sep and port.isdigit()):
        return
    try:
        socket.create_connection((host, int(port)), timeout=RAY_CONNECT_TIMEOUT).close()
    except OSError as e:
        raise SweepError(f"ray address '{address}': nothing answers there ({e.strerror or e}); start the "
                         "cluster's head with 'ray start --head' and give its address") from None


class _PoolBackend:
    """This machine's cores: a process pool started with "spawn" (MuJoCo and fork do not mix)."""

    def __init__(self, workers: int):
        self.workers = workers
        self.pool = self._start()

    def _start(self) -> concurrent.futures.ProcessPoolExecutor:
        return concurrent.futures.ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"))

    def submit(self, work, flight_timeout: float, flight):
        try:
            return self.pool.submit(run_work, work, flight_timeout, flight)
        except BrokenProcessPool:  # a worker died (a crash in native code): carry on in a fresh pool
            self.pool.shutdown(wait=False, cancel_futures=True)
            self.pool = self._start()
            return self.pool.submit(run_work, work, flight_timeout, flight)

    def wait(self, handles) -> Iterable:
        done, _ = concurrent.futures.wait(handles, return_when=concurrent.futures.FIRST_COMPLETED)
        return done

    def result(self, handle) -> dict:
        return handle.result()

    def close(self, pending) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)


class _RayBackend:
    """A Ray cluster: the same `run_work`, one CPU a task or chunk. Uses an existing `ray.init()`
    connection as it is; otherwise connects to `address` and disconnects at the end."""

    def __init__(self, address: str, workers: int | None):
        ray = require_extra("ray", "a Ray sweep (--ray)")
        self.ray, self.owns = ray, not ray.is_initialized()
        if self.owns:
            quiet = dict(logging_level=logging.WARNING, log_to_driver=False)
            _check_reachable(address)
            try:
                if address == "local":
                    ray.init(address="local", num_cpus=workers or default_workers(), include_dashboard=False, **quiet)
                else:
                    ray.init(address=address, **quiet)
            except (ConnectionError, RuntimeError, ValueError) as e:
                first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
                raise SweepError(f"ray address '{address}': cannot connect ({first}); start a cluster with "
                                 "'ray start --head', or use 'local' for a Ray instance on this machine") from None
        self.workers = workers or max(int(ray.cluster_resources().get("CPU", 1)), 1)
        self.remote = ray.remote(num_cpus=1, max_retries=0)(run_work)

    def submit(self, work, flight_timeout: float, flight):
        return self.remote.remote(work, flight_timeout, flight)

    def wait(self, handles) -> Iterable:
        ready, _ = self.ray.wait(list(handles), num_returns=1)
        return ready

    def result(self, handle) -> dict:
        return self.ray.get(handle)

    def close(self, pending) -> None:
        for handle in pending:
            self.ray.cancel(handle, force=True)
        if self.owns:
            self.ray.shutdown()


def run_tasks(tasks: Iterable[SweepTask], workers: int | None = None, ray_address: str | None = None,
              flight_timeout: float = DEFAULT_FLIGHT_TIMEOUT,
              flight: Callable[[SweepTask], dict] = fly_task, batch: int | None = None) -> Iterator[dict]:
    """Fly `tasks` in parallel; the returned iterator yields each row as its flight finishes
    (completion order; a chunk's rows together). The pool or cluster starts here, so a bad
    address fails at the call.

    workers: flights at once (default: this machine's cores; with Ray, the cluster's CPUs).
    ray_address: None for the local process pool; "local" (a private Ray instance on this
    machine), "auto" (the running cluster) or "HOST:PORT" for Ray.
    flight_timeout: s of wall time a flight may take before its row says wall_timeout (a chunk
    may take its size times that; see `run_chunk`).
    batch: flights a worker flies together (see `chunk_size`; None: the default for this
    machine, 1: each flight on its own with `run_task`).
    """
    if batch is not None and (isinstance(batch, bool) or not isinstance(batch, int) or batch < 1):
        raise SweepError(f"batch must be a whole number of flights >= 1, got {batch!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise SweepError(f"workers must be a whole number >= 1, got {workers!r}")
    if not (isinstance(flight_timeout, (int, float)) and math.isfinite(flight_timeout) and flight_timeout > 0):
        raise SweepError(f"the flight timeout must be a positive number of seconds, got {flight_timeout!r}")
    flights = len(tasks) if isinstance(tasks, Sized) else None
    backend = _PoolBackend(workers or default_workers()) if ray_address is None else _RayBackend(ray_address, workers)
    size = chunk_size(batch, flights, backend.workers)
    return _stream(backend, iter(tasks), float(flight_timeout), flight, size)


def _stream(backend, tasks: Iterator[SweepTask], flight_timeout: float, flight, size: int = 1) -> Iterator[dict]:
    """Keep twice `backend.workers` tasks (size 1) or chunks of `size` tasks in the air, so no
    worker waits and memory stays flat.

    When a pool worker dies (a crash in native code), every flight in the air with it fails
    alike, so each is flown again alone: the one that breaks the pool alone is the culprit."""
    pending: dict = {}  # handle -> (task or chunk, flown alone)
    suspects: list[SweepTask] = []
    work = iter(tasks) if size == 1 else iter(lambda: tuple(itertools.islice(tasks, size)), ())
    try:
        while True:
            if suspects:
                if not pending:
                    task = suspects.pop()
                    pending[backend.submit(task, flight_timeout, flight)] = (task, True)
            else:
                for item in itertools.islice(work, 2 * backend.workers - len(pending)):
                    pending[backend.submit(item, flight_timeout, flight)] = (item, False)
            if not pending:
                return
            for handle in backend.wait(pending):
                item, alone = pending.pop(handle)
                chunk = item if isinstance(item, tuple) else (item,)
                try:
                    rows = backend.result(handle)
                except BrokenProcessPool:
                    if not alone:
                        suspects.extend(reversed(chunk))  # popped from the end: flown in order
                        continue
                    rows = failed_row(item, ERROR, "the worker process died during this flight "
                                                   "(BrokenProcessPool: a crash in native code?)", None)
                except Exception as e:  # the worker itself failed, so run_task could not say why
                    rows = [failed_row(t, ERROR, f"the worker failed: {type(e).__name__}: {e}", None)
                            for t in chunk]
                yield from [rows] if isinstance(rows, dict) else rows
    finally:
        backend.close(pending)


# --- the results table -------------------------------------------------------------------

def _decode_csv(record: dict) -> dict:
    row = {}
    for c in COLUMNS:
        text = record[c]
        row[c] = None if text == "" else text if c in TEXT_COLUMNS else int(text) if c in INT_COLUMNS else float(text)
    return row


def _json_safe(value):
    """NaN and infinities become null, as in `quadsim fly --json`: JSON has no spelling for them."""
    return None if isinstance(value, float) and not math.isfinite(value) else value


class _LineFile:
    """A CSV (header line first) or JSON Lines file that grows a row at a time, flushed per row."""

    def __init__(self, path: Path):
        self.path, self.csv = path, path.suffix not in (".json", ".jsonl")

    def encode(self, row: dict) -> str:
        if not self.csv:
            return json.dumps({c: _json_safe(row[c]) for c in COLUMNS}, allow_nan=False) + "\n"
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(["" if row[c] is None else row[c] for c in COLUMNS])
        return buf.getvalue()

    def header(self) -> str:
        return self.encode(dict(zip(COLUMNS, COLUMNS))) if self.csv else ""

    def read(self) -> Iterator[dict]:
        """The complete rows; a line still being written (no newline yet) is not one."""
        with self.path.open(newline="") as f:
            lines = (line for line in f if line.endswith("\n"))
            if self.csv:
                reader = csv.DictReader(lines)
                if tuple(reader.fieldnames or ()) != COLUMNS:
                    raise SweepError(f"{self.path}: its columns are not a quadsim sweep's; choose another file")
                yield from map(_decode_csv, reader)
            else:
                for n, line in enumerate(lines, 1):
                    row = json.loads(line)
                    if tuple(row) != COLUMNS:
                        raise SweepError(f"{self.path}: line {n} is not a quadsim sweep row; choose another file")
                    yield row

    def drop_partial_tail(self) -> None:
        """A sweep killed mid-write may leave half a line: cut it off, its flight will rerun."""
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            with self.path.open("r+b") as f:
                f.truncate(data.rfind(b"\n") + 1)

    def write_all(self, rows: Iterable[dict]) -> None:
        _replace_atomically(self.path, lambda f: f.write("".join(
            itertools.chain([self.header()], map(self.encode, rows))).encode()))


def _replace_atomically(path: Path, write: Callable) -> None:
    """Write through `write(binary_file)` beside `path`, then rename into place: readers see the
    old file or the new one, never half of one."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _sort_key(row: dict) -> tuple:
    return tuple(row[c] for c in KEY_COLUMNS)


def _arrow_schema(pa):
    kind = {c: pa.string() for c in TEXT_COLUMNS} | {c: pa.int64() for c in INT_COLUMNS}
    return pa.schema([(c, kind.get(c, pa.float64())) for c in COLUMNS])


def _pyarrow():
    """(pyarrow, pyarrow.parquet), or the line that says to install the parquet extra."""
    pa = require_extra("parquet", "a .parquet results file")
    return pa, importlib.import_module("pyarrow.parquet")


def _read_parquet(path: Path) -> Iterator[dict]:
    _, pq = _pyarrow()
    for batch in pq.ParquetFile(path).iter_batches():
        yield from batch.to_pylist()


def _write_parquet(path: Path, rows: list[dict]) -> None:
    pa, pq = _pyarrow()
    table = pa.Table.from_pydict({c: [r[c] for r in rows] for c in COLUMNS}, schema=_arrow_schema(pa))
    _replace_atomically(path, lambda f: pq.write_table(table, f))


class RowTable:
    """A sweep's results file, chosen by its suffix, that rows are appended to as flights end.

    .csv: a header, then a row a line, flushed per row. .json or .jsonl: JSON Lines (an
    object a line, non-finite numbers as null), flushed per row. .parquet: rows go to a CSV
    journal beside it (OUT.parquet.partial.csv) as they finish, and into the parquet file when
    the table closes; a killed sweep leaves the journal, which `resume` reads and folds in.
    On close every format is rewritten atomically in (map, planner, speed, repeat) order, so
    the same sweep gives the same file. Use as a context manager.

    done: keys (map, planner, speed, repeat) of the rows already in the file.
    """

    def __init__(self, path: str | Path, resume: bool = False):
        self.path = Path(path)
        if self.path.suffix not in FORMATS:
            raise SweepError(f"{self.path}: a results file ends in {', '.join(FORMATS)}")
        if not self.path.parent.is_dir():
            raise SweepError(f"{self.path}: directory {self.path.parent} does not exist")
        self.parquet = self.path.suffix == ".parquet"
        if self.parquet:
            _pyarrow()
        self.lines = _LineFile(Path(f"{self.path}{JOURNAL_SUFFIX}") if self.parquet else self.path)
        if self.lines.path.exists():
            self.lines.drop_partial_tail()
        self.done = {_sort_key(r) for r in read_table(self.path)}
        if self.done and not resume:
            raise SweepError(f"{self.path} already holds {len(self.done)} rows; resume the sweep (--resume) "
                             "to skip them, or remove the file")
        self._file = None  # opened at the first row, so a sweep that never starts leaves no file
        self._closed = False

    def pending(self, tasks: Iterable[SweepTask]) -> list[SweepTask]:
        """The tasks with no row in the table yet."""
        return [t for t in tasks if t.key not in self.done]

    def write(self, row: dict) -> None:
        if self._file is None:
            fresh = not _has_rows(self.lines.path)
            self._file = self.lines.path.open("w" if fresh else "a", newline="")
            if fresh:
                self._file.write(self.lines.header())
        self._file.write(self.lines.encode(row))
        self._file.flush()
        self.done.add(_sort_key(row))

    def close(self) -> None:
        """Finish the file, if there is one: sorted, and for parquet, written from the journal."""
        if self._closed:
            return
        self._closed = True
        if self._file is not None:
            self._file.close()
        if not self.done:
            return
        rows = sorted(read_table(self.path), key=_sort_key)
        if self.parquet:
            _write_parquet(self.path, rows)
            self.lines.path.unlink()
        else:
            self.lines.write_all(rows)

    def __enter__(self) -> "RowTable":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _has_rows(path: Path) -> bool:
    return next(iter(read_table(path)), None) is not None


def read_table(path: str | Path) -> Iterator[dict]:
    """The rows of a sweep's results file (any format in FORMATS), with a parquet file's
    journal of a sweep still running or killed, as dicts keyed by COLUMNS."""
    path = Path(path)
    if path.suffix == ".parquet":
        if path.exists():
            yield from _read_parquet(path)
        path = Path(f"{path}{JOURNAL_SUFFIX}")
    if path.exists() and path.stat().st_size > 0:
        yield from _LineFile(path).read()


# --- the whole sweep ---------------------------------------------------------------------

def run_sweep(tasks: Iterable[SweepTask], table: RowTable, *, workers: int | None = None,
              ray_address: str | None = None, flight_timeout: float = DEFAULT_FLIGHT_TIMEOUT,
              on_row: Callable[[dict], None] | None = None,
              flight: Callable[[SweepTask], dict] = fly_task, batch: int | None = None) -> int:
    """Fly the tasks that `table` has no row for (see `run_tasks`), writing each row as its
    flight finishes and then calling `on_row(row)`. Returns the number of flights flown.
    The caller closes the table (use it as a context manager), so Ctrl-C keeps every row."""
    flown = 0
    for row in run_tasks(table.pending(tasks), workers, ray_address, flight_timeout, flight, batch):
        table.write(row)
        flown += 1
        if on_row is not None:
            on_row(row)
    return flown


@dataclass(frozen=True)
class SweepSummary:
    """One map and planner over a sweep; speeds in m/s, times in s, None when nothing qualifies.

    max_ok_speed: the highest requested speed at which every flight reached the goal.
    first_failure_speed: the lowest requested speed at which some flight did not.
    fastest_time: the shortest flight time of a flight that reached the goal, at requested
    speed fastest_speed (the lower speed on a tie).
    """

    map: str
    planner: str
    flights: int
    ok: int
    max_ok_speed: float | None
    first_failure_speed: float | None
    fastest_time: float | None
    fastest_speed: float | None


def summarize(rows: Iterable[dict]) -> list[SweepSummary]:
    """A SweepSummary per (map, planner), sorted; reads `rows` once, keeping speeds, not rows."""
    groups: dict[tuple, dict] = {}
    for r in rows:
        g = groups.setdefault((r["map"], r["planner"]), {"flights": 0, "ok": 0, "speeds": set(),
                                                         "failed": set(), "best": None})
        g["flights"] += 1
        g["speeds"].add(r["speed"])
        if r["status"] == OK:
            g["ok"] += 1
            g["best"] = min(g["best"] or (math.inf, math.inf), (r["flight_time"], r["speed"]))
        else:
            g["failed"].add(r["speed"])
    summaries = []
    for (map_name, planner), g in sorted(groups.items()):
        ok_speeds = g["speeds"] - g["failed"]
        best = g["best"] or (None, None)
        summaries.append(SweepSummary(map_name, planner, g["flights"], g["ok"],
                                      max(ok_speeds) if ok_speeds else None,
                                      min(g["failed"]) if g["failed"] else None, *best))
    return summaries


def summary_markdown(summaries: Sequence[SweepSummary]) -> str:
    """The summaries as a Markdown table (what `quadsim sweep` prints at the end)."""
    def num(v, fmt):
        return "-" if v is None else format(v, fmt)

    lines = ["| map | planner | reached goal | highest speed without failure (m/s) | first failure (m/s) "
             "| fastest flight (s) | at speed (m/s) |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    lines += [f"| {s.map} | {s.planner} | {s.ok}/{s.flights} | {num(s.max_ok_speed, 'g')} | "
              f"{num(s.first_failure_speed, 'g')} | {num(s.fastest_time, '.3f')} | {num(s.fastest_speed, 'g')} |"
              for s in summaries]
    return "\n".join(lines)


def plot_sweep(rows: Iterable[dict], path: str | Path) -> Path:
    """A PNG at `path`: per map a row of two panels, the fraction of flights that reached the
    goal and the median flight time of those that did, against requested speed, a line a planner."""
    require_extra("plot", "plotting (--plot)")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cells: dict[tuple, list] = {}  # (map, planner, speed) -> [flights, flight times of ok flights]
    for r in rows:
        cell = cells.setdefault((r["map"], r["planner"], r["speed"]), [0, []])
        cell[0] += 1
        if r["status"] == OK:
            cell[1].append(r["flight_time"])
    maps = sorted({m for m, _, _ in cells})
    planners = sorted({p for _, p, _ in cells})
    fig = Figure(figsize=(10, 2.6 * max(len(maps), 1)), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(max(len(maps), 1), 2, squeeze=False, sharex=True)
    for (ax_ok, ax_time), map_name in zip(axes, maps):
        for planner in planners:
            speeds = sorted(v for m, p, v in cells if m == map_name and p == planner)
            stats = [cells[(map_name, planner, v)] for v in speeds]
            ax_ok.plot(speeds, [len(times) / n for n, times in stats], "o-", label=planner)
            flown = [(v, statistics.median(times)) for v, (_, times) in zip(speeds, stats) if times]
            ax_time.plot([v for v, _ in flown], [t for _, t in flown], "o-", label=planner)
        ax_ok.set(title=f"{map_name}: reached the goal", ylabel="fraction of flights", ylim=(-0.05, 1.05))
        ax_time.set(title=f"{map_name}: flight time (successful flights)", ylabel="s")
        for ax in (ax_ok, ax_time):
            ax.set_xlabel("requested speed (m/s)")
            ax.grid(alpha=0.3)
        ax_ok.legend(loc="lower left")
    path = Path(path)
    _replace_atomically(path, lambda f: fig.savefig(f, format="png", dpi=100))
    return path
