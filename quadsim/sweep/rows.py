"""A sweep's rows: the statuses a row may carry, its columns, and the row of a flown or a
failed flight (what the worker returns and the table stores)."""

from __future__ import annotations

import re
from typing import TYPE_CHECKING

from quadsim.sim.flightlog import Status

if TYPE_CHECKING:
    from quadsim.sweep.tasks import SweepTask

OK = str(Status.REACHED_GOAL)
NO_PATH = "no_path"
ERROR = "error"
WALL_TIMEOUT = "wall_timeout"
BROKEN = (ERROR, WALL_TIMEOUT)  # statuses that say something is wrong, not how the vehicle flew

MESSAGE_LIMIT = 500  # characters of a failed row's message (Ray errors carry whole tracebacks)

# Columns of `FlightResult.as_dict()` that are [x, y, z] lists; a row splits them into _x, _y, _z.
VECTOR_COLUMNS = ("mean_abs_position_error", "mean_abs_velocity_error")
KEY_COLUMNS = ("map", "planner", "controller", "speed", "repeat")
WALL_TIME_COLUMNS = ("planning_time", "simulation_time", "wall_time")  # all that differs run to run
COLUMNS = (
    *KEY_COLUMNS, "status", "message", "collided_with",
    "flight_time", "path_length", "mean_speed", "max_speed", "min_clearance", "peak_rotor_saturation",
    "rotor_limit_steps",
    *(f"{name}_{axis}" for name in VECTOR_COLUMNS for axis in "xyz"),
    "planned_path_length", "planned_time", "planned_mean_speed", "speed_capped", *WALL_TIME_COLUMNS, "record",
    "settings",  # quadsim.sweep.tasks.settings_of: the profile and simulation settings flown
)
TEXT_COLUMNS = ("map", "planner", "controller", "status", "message", "collided_with", "record", "settings")
INT_COLUMNS = ("repeat", "speed_capped")  # speed_capped: 1 when the planner slowed an infeasible request


def row_from_result(result: dict, repeat: int) -> dict:
    """A table row from what `quadsim fly --json` prints (`FlightResult.as_dict()` plus
    "record"): the same values, with each [x, y, z] error split into _x, _y and _z columns."""
    flat = {"repeat": repeat}
    for name, value in result.items():
        if name in VECTOR_COLUMNS:
            flat.update({f"{name}_{axis}": float(v) for axis, v in zip("xyz", value)})
        elif isinstance(value, bool):
            flat[name] = int(value)
        else:
            flat[name] = value
    return {c: flat[c] for c in COLUMNS}


def failed_row(task: SweepTask, status: str, message: str, wall_time: float | None) -> dict:
    """The row of a flight that produced no result: metrics empty, the reason in `message`."""
    row = dict.fromkeys(COLUMNS)
    row.update(map=task.map_name, planner=task.planner, controller=task.controller, speed=task.speed, repeat=task.repeat,
               status=status, message=_one_line(message), wall_time=wall_time, settings=task.settings)
    row.update(task.varied)  # the --vary columns
    return row


def _one_line(text: str) -> str:
    """A message that fits a CSV cell on one line: no colour codes, no newlines, not too long."""
    text = " ".join(re.sub(r"\x1b\[[0-9;]*m", "", text).split())
    return text if len(text) <= MESSAGE_LIMIT else text[:MESSAGE_LIMIT - 3] + "..."
