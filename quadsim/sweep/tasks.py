"""What a sweep flies: `SweepTask`s, built by `make_tasks` from maps x planners x speeds x
repeats, and the speed specs ('1,2,4' or '1:8:0.5') that `parse_speeds` reads."""

from __future__ import annotations

import dataclasses
import hashlib
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from quadsim.control.plugins import DEFAULT as DEFAULT_CONTROLLER
from quadsim.errors import LimitError, SweepError
from quadsim.limits import check_speed
from quadsim.planning.pipeline import PLANNERS
from quadsim.planning.plugin import is_spec
from quadsim.profiles import Profile
from quadsim.sim import SimConfig
from quadsim.world import load_world, resolve_map_path

MAX_SPEEDS = 10_000  # speeds one SPEC may expand to (guards against a typo like 1:8:1e-9)
RANGE_TOLERANCE = 1e-9  # steps: a range's stop within this of the grid counts as on it
SPEED_DIGITS = 12  # a range's speeds are rounded to this many decimals (1 + 3 * 0.1 -> 1.3)


def parse_speeds(spec: str) -> tuple[float, ...]:
    """Speeds in m/s from 'A,B,C' or a range 'START:STOP:STEP'; a range includes STOP when STOP
    falls on its grid. Duplicates are dropped, order is kept."""
    speeds = parse_values(spec, "speeds", " in m/s")
    for v in speeds:
        try:
            check_speed(v)
        except LimitError as e:
            raise SweepError(f"speeds '{spec}': {e}") from None
    return speeds


def parse_values(spec: str, what: str = "values", unit: str = "") -> tuple[float, ...]:
    """Numbers from 'A,B,C' or a range 'START:STOP:STEP' (STOP included when on the grid), as
    parse_speeds reads them but of any sign; errors name `what` (speeds, a --vary key)."""
    text = spec.strip()
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise SweepError(f"{what} '{spec}': a range is START:STOP:STEP{unit}, e.g. 1:8:0.5")
        start, stop, step = (_number(p, spec, what) for p in parts)
        if step <= 0:
            raise SweepError(f"{what} '{spec}': the step must be positive, got {step:g}")
        if stop < start:
            raise SweepError(f"{what} '{spec}': the stop {stop:g} is below the start {start:g}")
        n = math.floor((stop - start) / step + RANGE_TOLERANCE) + 1
        if n > MAX_SPEEDS:
            raise SweepError(f"{what} '{spec}': {n} {what} is more than {MAX_SPEEDS}; use a larger step")
        values = [round(start + i * step, SPEED_DIGITS) for i in range(n)]
    else:
        values = [_number(p, spec, what) for p in text.split(",")]
    return tuple(dict.fromkeys(values))


def _number(text: str, spec: str, what: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise SweepError(f"{what} '{spec}': '{text}' is not a number; use a list (1,2,4) "
                         "or a range (1:8:0.5)") from None
    if not math.isfinite(value):
        raise SweepError(f"{what} '{spec}': '{text}' is not a finite number")
    return value


@dataclass(frozen=True)
class SweepTask:
    """One flight of a sweep: small, picklable, and self-contained (the map travels as its
    text, so a Ray node needs no copy of the file).

    map_name: the row's map (the file's stem). map_source: where the map came from (messages).
    map_text: the map file's JSON. speed: requested average speed, m/s. repeat: 0-based index.
    config: controller and simulation settings. controller: the controller's spec (a string,
    so that a worker on any node resolves it: quadsim.control.plugins). profile: the world the
    flight meets (quadsim.profiles; None is ideal). record_dir: where to write a .rrd, or None;
    record_every: its rows, one every n-th control step (see quadsim.record.recording.record_flight).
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
    profile: Profile | None = None
    varied: tuple[tuple[str, float], ...] = ()  # (profile key, value) set by --vary, a row column each
    settings: str = ""  # settings_of(config, profile) of the sweep, before --vary: the row's "settings"

    @property
    def key(self) -> tuple:
        """The row's identity in a table: (map, planner, controller, speed, repeat, *varied values)."""
        return (self.map_name, self.planner, self.controller, self.speed, self.repeat, *(v for _, v in self.varied))

    @property
    def record_name(self) -> str:
        planner = re.sub(r"[^A-Za-z0-9_.-]", "_", self.planner)  # a user planner's spec holds / and :
        who = "" if self.controller == DEFAULT_CONTROLLER else "_" + re.sub(r"[^A-Za-z0-9.]+", "-", self.controller)
        varied = "".join(f"_{k}={v:g}" for k, v in self.varied)
        return f"{self.map_name}_{planner}{who}_v{self.speed:g}{varied}_r{self.repeat}.rrd"


def settings_of(config: SimConfig, profile: Profile | None) -> str:
    """What a sweep's rows depend on beyond their key columns, as a row's "settings" cell: the
    profile's names and seed, and a digest of its values and of the simulation settings
    (gains, rates, tolerances; not the engine, which flies the same flight). A resumed sweep
    must have the same."""
    p = profile if profile is not None else Profile()
    values = repr((dataclasses.replace(config, engine="auto"), dataclasses.replace(p, names=())))
    return f"{'+'.join(p.names)} seed {p.seed} #{hashlib.sha256(values.encode()).hexdigest()[:12]}"


def make_tasks(maps: Sequence[str | Path], speeds: Sequence[float], planners: Sequence[str] = ("default",),
               repeat: int = 1, config: SimConfig = SimConfig(),
               record_dir: str | Path | None = None, record_every: int = 1,
               controllers: Sequence[str] = (DEFAULT_CONTROLLER,),
               profile: Profile | None = None) -> list[SweepTask]:
    """Every map x planner x controller x speed x repeat, in that nesting order (controllers:
    specs, checked by the caller: quadsim.control.plugins.check_controller). Maps are files or shipped
    map names, loaded and validated here (MapError names the file); each must have its own start
    and goal, and no two may share a name (the row's `map`)."""
    unknown = [p for p in planners if p not in PLANNERS and not is_spec(p)]
    if unknown:
        raise SweepError(f"planner '{','.join(unknown)}' is not known; choose from {', '.join(sorted(PLANNERS))}")
    if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 1:
        raise SweepError(f"repeat must be a whole number of flights >= 1, got {repeat!r}")
    for what, value in (("maps", maps), ("speeds", speeds), ("planners", planners), ("controllers", controllers)):
        if isinstance(value, (str, Path)):
            raise TypeError(f"make_tasks() takes a list of {what}, got the single {value!r}: pass [{value!r}]"
                            + (" or parse_speeds(spec)" if what == "speeds" else ""))
    speeds = [check_speed(v, "a sweep's speed") for v in speeds]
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
    folder, settings = None if record_dir is None else str(record_dir), settings_of(config, profile)
    return [SweepTask(name, source, text, planner, float(v), r, config, folder, record_every, controller, profile,
                      settings=settings)
            for name, (source, text) in loaded.items() for planner in planners for controller in controllers
            for v in speeds for r in range(repeat)]


def vary_tasks(tasks: Sequence[SweepTask], grid: Sequence[tuple[str, Sequence[float]]]) -> list[SweepTask]:
    """Each task once per combination of the `grid`'s values ((dotted profile key, values), as
    `--vary` gives them), its profile with those values set (quadsim.profiles.with_value; a bad
    key or value raises ProfileError before anything flies)."""
    from dataclasses import replace
    from itertools import product

    from quadsim.profiles import load_profile, with_value

    out = []
    for task in tasks:
        for values in product(*(v for _, v in grid)):
            profile = task.profile if task.profile is not None else load_profile()
            for (key, _), value in zip(grid, values):
                profile = with_value(profile, key, value)
            out.append(replace(task, profile=profile, varied=tuple((k, v) for (k, _), v in zip(grid, values))))
    return out
