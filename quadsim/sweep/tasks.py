"""What a sweep flies: `SweepTask`s, built by `make_tasks` from maps x planners x speeds x
repeats, the speed specs ('1,2,4' or '1:8:0.5') that `parse_speeds` reads, and the settings a
row was flown with (`settings_of`, `input_digests`), which a resumed sweep must match
(`resume_mismatch`)."""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.util
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Mapping, Sequence

from quadsim.atomic import open_input
from quadsim.control.plugins import DEFAULT as DEFAULT_CONTROLLER
from quadsim.errors import LimitError, MapError, SweepError
from quadsim.limits import MAX_SWEEP_FLIGHTS, check_count, check_speed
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
    record_every: its rows, one every n-th control step (see quadsim.record.recording.record_flight);
    force: the recording replaces a file of its name that is not a recording (--force).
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
    settings: str = ""  # the row's "settings" (see make_tasks): settings_of, then its input files' digests
    force: bool = False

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
    """What a sweep's rows depend on beyond their key columns and input files, the first part of
    a row's "settings" cell: the profile's names and seed, and a digest of its values and of the
    simulation settings (gains, rates, tolerances; not the engine, which flies the same flight)."""
    p = profile if profile is not None else Profile()
    values = repr((dataclasses.replace(config, engine="auto"), dataclasses.replace(p, names=())))
    return f"{'+'.join(p.names)} seed {p.seed} #{_digest(values.encode())}"


def _digest(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:12]


def file_digest(path: str | Path) -> str:
    """The digest of a file's content, as a row's settings cell records it."""
    try:
        with open_input(path, SweepError) as f:
            return _digest(f.read())
    except OSError as e:
        raise SweepError(f"{path}: cannot read it ({e.strerror or e})") from None


def plugin_file(spec: str) -> Path | None:
    """The Python file a plug-in spec (FILE.py:name or module:name) loads, or None (a built-in,
    or a module without a file)."""
    where, sep, _ = spec.rpartition(":")
    if not sep:
        return None
    if where.endswith(".py"):
        return Path(where)
    try:
        found = importlib.util.find_spec(where)
    except (ImportError, ValueError):
        return None
    return Path(found.origin) if found is not None and found.has_location and found.origin else None


def input_digests(labelled: Iterable[tuple[str, str | Path]]) -> str:
    """'LABEL (FILE) #digest; ...' of (label, file) pairs: the part of a settings cell that names
    the input files (map, meshes, profiles, plug-ins) and the content each had. A resumed sweep
    compares them by label and digest, not by the file's path, which may be spelt another way."""
    return "; ".join(f"{label} ({path}) #{file_digest(path)}" for label, path in labelled)


def _joined(*parts: str) -> str:
    return "; ".join(part for part in parts if part)


def settings_parts(cell: str | None) -> dict[str, tuple[str, str]]:
    """A settings cell split into {"settings": (its first part, ""), label: (digest, file), ...}."""
    first, *inputs = (cell or "none recorded").split("; ")
    parts = {"settings": (first, "")}
    for part in inputs:
        described, _, digest = part.rpartition(" #")
        label, _, file = described.rpartition(" (")
        parts[label] = (digest, file.removesuffix(")"))
    return parts


def resume_mismatch(rows: Iterable[dict], expected: Mapping[tuple[str, str, str], str]) -> str | None:
    """Why `rows` are not this sweep's, or None: `expected` is the settings cell of each (map,
    planner, controller) the sweep flies. A row of another map or plug-in keeps its file inputs
    unchecked (this sweep does not read them) but must share the simulation settings."""
    want_first = settings_parts(next(iter(expected.values()), None))["settings"]
    reasons: dict[str, None] = {}
    for row in rows:
        flown = settings_parts(row["settings"])
        key = (row["map"], row["planner"], row["controller"])
        want = settings_parts(expected[key]) if key in expected else {"settings": want_first}
        if flown["settings"] != want["settings"]:
            reasons[f"its rows were flown with other settings ({flown['settings'][0]}) than this sweep's "
                    f"({want['settings'][0]}): the profile, --seed, gains or rates differ"] = None
        for label in want.keys() - {"settings"}:
            digest, file = want[label]
            if label not in flown:
                reasons[f"{label} ({file}) is not among the inputs its rows record"] = None
            elif flown[label][0] != digest:
                reasons[f"{label} ({file}) changed since its rows were flown "
                        f"(#{flown[label][0]}, now #{digest})"] = None
    if not reasons:
        return None
    return "; ".join(reasons) + "; give the inputs and flags as they were, or choose another file"


def make_tasks(maps: Sequence[str | Path], speeds: Sequence[float], planners: Sequence[str] = ("default",),
               repeat: int = 1, config: SimConfig = SimConfig(),
               record_dir: str | Path | None = None, record_every: int = 1,
               controllers: Sequence[str] = (DEFAULT_CONTROLLER,),
               profile: Profile | None = None, profile_files: Sequence[str | Path] = (),
               force: bool = False) -> list[SweepTask]:
    """Every map x planner x controller x speed x repeat, in that nesting order (controllers:
    specs, checked by the caller: quadsim.control.plugins.check_controller). Maps are files or shipped
    map names, loaded and validated here (MapError names the file); each must have its own start
    and goal, and no two may share a name (the row's `map`). profile_files: the files `profile`
    was loaded from. force: recordings replace files of their names of another kind. Each
    task's `settings` records the simulation settings and the content of every file its row
    depends on: its map, the meshes the map names, the profile files and its plug-in planner's
    and controller's files. At most MAX_SWEEP_FLIGHTS flights (LimitError)."""
    unknown = [p for p in planners if p not in PLANNERS and not is_spec(p)]
    if unknown:
        raise SweepError(f"planner '{','.join(unknown)}' is not known; choose from {', '.join(sorted(PLANNERS))}")
    if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 1:
        raise SweepError(f"repeat must be a whole number of flights >= 1, got {repeat!r}")
    for what, value in (("maps", maps), ("speeds", speeds), ("planners", planners), ("controllers", controllers)):
        if isinstance(value, (str, Path)):
            raise TypeError(f"make_tasks() takes a list of {what}, got the single {value!r}: pass [{value!r}]"
                            + (" or parse_speeds(spec)" if what == "speeds" else ""))
    check_count(len(maps) * len(planners) * len(controllers) * len(speeds) * repeat, MAX_SWEEP_FLIGHTS,
                f"{len(maps)} maps x {len(planners)} planners x {len(controllers)} controllers x {len(speeds)} "
                f"speeds x {repeat} repeats", "flights", "MAX_SWEEP_FLIGHTS")
    speeds = [check_speed(v, "a sweep's speed") for v in speeds]
    if not all(isinstance(c, str) for c in controllers):
        raise SweepError("controllers are specs (a name, FILE.py:Class or module:Class), so that every "
                         f"worker loads its own; got {[type(c).__name__ for c in controllers]}")
    if not maps or not speeds or not planners or not controllers:
        raise SweepError("a sweep needs at least one map, one planner, one controller and one speed")
    loaded: dict[str, tuple[str, str, str]] = {}  # name -> (source, text, its inputs' digests)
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
        with open_input(path, MapError) as f:
            data = f.read()  # what the workers fly and the digest covers: one read
        meshes = input_digests((f"mesh {s.name}", s.file) for s in world.shapes if s.type == "mesh")
        loaded[world.name] = (str(path), data.decode(), _joined(f"map {world.name} ({path}) #{_digest(data)}", meshes))
    base = _joined(settings_of(config, profile), input_digests((f"profile {Path(f).stem}", f) for f in profile_files))
    plugins = {spec: input_digests([(f"{kind} {spec}", file)]) for kind, specs in (("planner", planners),
               ("controller", controllers)) for spec in specs if (file := plugin_file(spec)) is not None}

    def settings(inputs: str, planner: str, controller: str) -> str:
        return _joined(base, inputs, plugins.get(planner, ""), plugins.get(controller, ""))

    folder = None if record_dir is None else str(record_dir)
    return [SweepTask(name, source, text, planner, float(v), r, config, folder, record_every, controller, profile,
                      settings=settings(inputs, planner, controller), force=force)
            for name, (source, text, inputs) in loaded.items() for planner in planners for controller in controllers
            for v in speeds for r in range(repeat)]


def vary_tasks(tasks: Sequence[SweepTask], grid: Sequence[tuple[str, Sequence[float]]]) -> list[SweepTask]:
    """Each task once per combination of the `grid`'s values ((dotted profile key, values), as
    `--vary` gives them), its profile with those values set (quadsim.profiles.with_value; a bad
    key or value raises ProfileError before anything flies)."""
    from dataclasses import replace
    from itertools import product

    from quadsim.profiles import load_profile, with_value

    check_count(len(tasks) * math.prod(len(v) for _, v in grid), MAX_SWEEP_FLIGHTS,
                f"{len(tasks)} flights x " + " x ".join(f"{len(v)} values of --vary {k}" for k, v in grid),
                "flights", "MAX_SWEEP_FLIGHTS")
    out = []
    for task in tasks:
        for values in product(*(v for _, v in grid)):
            profile = task.profile if task.profile is not None else load_profile()
            for (key, _), value in zip(grid, values):
                profile = with_value(profile, key, value)
            out.append(replace(task, profile=profile, varied=tuple((k, v) for (k, _), v in zip(grid, values))))
    return out
