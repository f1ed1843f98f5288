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

The package, a module a job (this file only re-exports their public names):
    tasks    what to fly: `SweepTask`, `make_tasks`, `parse_speeds`, `parse_values`, `vary_tasks`
    rows     a row's statuses and columns; the row of a flown or a failed flight
    worker   flying one task or a chunk, in a worker process: `run_task`, `run_chunk`, `run_work`
    runner   the process pool and Ray backends: `run_tasks`, `chunk_size`, `run_sweep`
    table    the results file, CSV, JSON Lines or parquet, with resume: `RowTable`, `read_table`
    summary  per map, planner, controller and --vary value: `summarize`, `summary_markdown`
    plot     `plot_sweep`
    extras   `require_extra`: the optional extras, with the pip line for a missing one

It imports every layer up to quadsim.mission (a sweep row is a mission's result).
"""

from quadsim.errors import SweepError
from quadsim.sim.jit import numba_available
from quadsim.sweep.extras import EXTRAS, require_extra
from quadsim.sweep.plot import plot_sweep
from quadsim.sweep.rows import (BROKEN, COLUMNS, ERROR, INT_COLUMNS, KEY_COLUMNS, MESSAGE_LIMIT, NO_PATH, OK,
                                TEXT_COLUMNS, VECTOR_COLUMNS, WALL_TIME_COLUMNS, WALL_TIMEOUT, failed_row,
                                row_from_result)
from quadsim.sweep.runner import (BATCH_BREAK_EVEN, DEFAULT_BATCH, JIT_FLIGHTS, RAY_CONNECT_TIMEOUT, chunk_size,
                                  default_workers, run_sweep, run_tasks)
from quadsim.sweep.summary import SweepSummary, summarize, summary_markdown
from quadsim.sweep.table import FORMATS, JOURNAL_SUFFIX, RowTable, read_table
from quadsim.sweep.tasks import (MAX_SPEEDS, RANGE_TOLERANCE, SPEED_DIGITS, SweepTask, make_tasks, parse_speeds,
                                 parse_values, vary_tasks)
from quadsim.sweep.worker import DEFAULT_FLIGHT_TIMEOUT, batch_engine, fly_task, run_chunk, run_task, run_work

__all__ = [
    "SweepError", "numba_available", "EXTRAS", "require_extra", "plot_sweep",
    "BROKEN", "COLUMNS", "ERROR", "INT_COLUMNS", "KEY_COLUMNS", "MESSAGE_LIMIT", "NO_PATH", "OK",
    "TEXT_COLUMNS", "VECTOR_COLUMNS", "WALL_TIME_COLUMNS", "WALL_TIMEOUT", "failed_row", "row_from_result",
    "BATCH_BREAK_EVEN", "DEFAULT_BATCH", "JIT_FLIGHTS", "RAY_CONNECT_TIMEOUT", "chunk_size",
    "default_workers", "run_sweep", "run_tasks",
    "SweepSummary", "summarize", "summary_markdown",
    "FORMATS", "JOURNAL_SUFFIX", "RowTable", "read_table",
    "MAX_SPEEDS", "RANGE_TOLERANCE", "SPEED_DIGITS", "SweepTask", "make_tasks", "parse_speeds", "parse_values",
    "vary_tasks",
    "DEFAULT_FLIGHT_TIMEOUT", "batch_engine", "fly_task", "run_chunk", "run_task", "run_work",
]
