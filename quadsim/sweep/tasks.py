"""What a sweep flies: `SweepTask`s, built by `make_tasks` from maps x planners x speeds x
repeats, and the speed specs ('1,2,4' or '1:8:0.5') that `parse_speeds` reads."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from quadsim.control.plugins import DEFAULT as DEFAULT_CONTROLLER
from quadsim.errors import SweepError
from quadsim.planning.pipeline import PLANNERS
from quadsim.sim import SimConfig
from quadsim.world import load_world, resolve_map_path

MAX_SPEEDS = 10_000  # speeds one SPEC may expand to (guards against a typo like 1:8:1e-9)
RANGE_TOLERANCE = 1e-9  # steps: a range's stop within this of the grid counts as on it
SPEED_DIGITS = 12  # a range's speeds are rounded to this many decimals (1 + 3 * 0.1 -> 1.3)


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
    config: controller and simulation settings. controller: the controller's spec (a string,
    so that a worker on any node resolves it: quadsim.control.plugins). record_dir: where to write a .rrd, or None;
    record_every: its rows, one every n-th control step (see quadsim.recording.record_flight).
    """

    map_name: str
    map_source: str
    map_text: str
    planner: str
    speed: float
    repeat: int = 0
    config: SimConfig = SimConfig()
    record_dir: str | None = None
    record_every: int = 1
    controller: str = DEFAULT_CONTROLLER

    @property
    def key(self) -> tuple:
        """The row's identity in a table: (map, planner, controller, speed, repeat)."""
        return (self.map_name, self.planner, self.controller, self.speed, self.repeat)

    @property
    def record_name(self) -> str:
        who = "" if self.controller == DEFAULT_CONTROLLER else "_" + re.sub(r"[^A-Za-z0-9.]+", "-", self.controller)
        return f"{self.map_name}_{self.planner}{who}_v{self.speed:g}_r{self.repeat}.rrd"


def make_tasks(maps: Sequence[str | Path], speeds: Sequence[float], planners: Sequence[str] = ("default",),
               repeat: int = 1, config: SimConfig = SimConfig(),
               record_dir: str | Path | None = None, record_every: int = 1,
               controllers: Sequence[str] = (DEFAULT_CONTROLLER,)) -> list[SweepTask]:
    """Every map x planner x controller x speed x repeat, in that nesting order (controllers:
    specs, checked by the caller: quadsim.control.plugins.check_controller). Maps are files or shipped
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
    if not all(isinstance(c, str) for c in controllers):
        raise SweepError("controllers are specs (a name, FILE.py:Class or module:Class), so that every "
                         f"worker loads its own; got {[type(c).__name__ for c in controllers]}")
    if not maps or not speeds or not planners or not controllers:
        raise SweepError("a sweep needs at least one map, one planner, one controller and one speed")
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
    return [SweepTask(name, source, text, planner, float(v), r, config, folder, record_every, controller)
            for name, (source, text) in loaded.items() for planner in planners for controller in controllers
            for v in speeds for r in range(repeat)]
