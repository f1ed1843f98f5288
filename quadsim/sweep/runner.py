"""Flying many tasks in parallel: the local process pool and the Ray backends, the stream that
keeps them busy, the chunk size, and `run_sweep`, which writes each row to a table."""

from __future__ import annotations

import concurrent.futures
import itertools
import logging
import math
import multiprocessing
import os
import socket
from concurrent.futures.process import BrokenProcessPool
from typing import Callable, Iterable, Iterator, Sized

from quadsim.errors import SweepError, WriteError
from quadsim.limits import MAX_FLIGHT_WALL_TIME, MAX_WORKERS_PER_CORE, check_count
from quadsim.sweep.extras import require_extra
from quadsim.sweep.rows import ERROR, failed_row
from quadsim.sweep.table import RowTable
from quadsim.sweep.tasks import SweepTask
from quadsim.sweep.worker import DEFAULT_FLIGHT_TIMEOUT, batch_engine, die_with_parent, fly_task, run_work

RAY_CONNECT_TIMEOUT = 5.0  # s to wait for a Ray head at HOST:PORT to answer
# Flights a chunk flies together, per fly_batch engine (with engine python fly_batch flies one
# by one, so chunks buy nothing). Measured on planned flights of the shipped maps, 64 flights on
# one core (benchmarks/bench_sweep.py has the sweep-level figures): one at a time 1.9 s; numba
# chunks of 12: 2.1 s, of 16: 1.8 s, of 32: 1.4 s. The whole
# sweep of bench_sweep on one worker: 15.1-15.6 s one at a time, 12.0-12.5 s in numba chunks of
# 16, 11.3-11.5 s of 32. The numba kernels cost each worker process ~0.5 s (the control step
# loads from its disk cache, ~2 s when it must compile first; the batch loop around it
# compiles, ~0.2 s), which a worker earns back only after some tens of flights; JIT_FLIGHTS was
# chosen against the uncached ~2 s.
BATCH_BREAK_EVEN = {"numba": 16, "python": 1}  # smallest chunk not slower than single flights
DEFAULT_BATCH = {"numba": 32, "python": 1}  # python: fly_batch flies one by one
JIT_FLIGHTS = 100  # flights a worker, at least, before the default batches with numba


def chunk_size(batch: int | None, flights: int | None, workers: int) -> int:
    """Flights a worker task carries: at most `batch`, fewer when the sweep's `flights` (None:
    unknown, taken as many) would not give every worker a chunk.

    batch None picks what is fastest here: chunks of DEFAULT_BATCH for fly_batch's engine,
    or single flights (1) when the chunks would be smaller than BATCH_BREAK_EVEN, or, with
    numba, when a worker would fly fewer than JIT_FLIGHTS flights (too few to pay for the
    kernel's compilation)."""
    engine = batch_engine()
    size = DEFAULT_BATCH[engine] if batch is None else batch
    if flights is not None:
        size = max(min(size, math.ceil(flights / workers)), 1)
    if batch is None:
        few = flights is not None and engine == "numba" and flights < JIT_FLIGHTS * workers
        if few or size < BATCH_BREAK_EVEN[engine]:
            size = 1
    return size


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
        return concurrent.futures.ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                                      initializer=die_with_parent, initargs=(os.getpid(),))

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

    def close(self, pending, abort: bool = False) -> None:
        """Stop the pool; `abort` (Ctrl-C, SIGTERM, a failed write): kill the flights in the air."""
        if abort:
            for process in list((self.pool._processes or {}).values()):  # no public way to stop running work
                process.kill()
        self.pool.shutdown(wait=True, cancel_futures=True)


class _RayBackend:
    """A Ray cluster: the same `run_work`, one CPU a task or chunk. Uses an existing `ray.init()`
    connection as it is; otherwise connects to `address` and disconnects at the end."""

    def __init__(self, address: str, workers: int | None):
        ray = require_extra("ray", "a Ray sweep (ray_address)")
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

    def close(self, pending, abort: bool = False) -> None:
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
    if ray_address is None and workers is not None:
        check_count(workers, MAX_WORKERS_PER_CORE * default_workers(), f"workers {workers} on {default_workers()} "
                    f"cores (--workers)", "worker processes", "MAX_WORKERS_PER_CORE times the cores")
    if not (isinstance(flight_timeout, (int, float)) and 0 < flight_timeout <= MAX_FLIGHT_WALL_TIME):
        raise SweepError(f"the flight timeout must be a positive number of seconds, at most {MAX_FLIGHT_WALL_TIME:g} "
                         f"(quadsim.limits.MAX_FLIGHT_WALL_TIME), got {flight_timeout!r}")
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
                except WriteError:
                    raise  # a full disk: the sweep stops (see run_task)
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
    finally:  # pending is left only when interrupted, a write failed, or the caller stopped reading
        backend.close(pending, abort=bool(pending))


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
