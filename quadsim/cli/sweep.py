"""`quadsim sweep MAP... --speeds SPEC`: fly maps x planners x speeds x repeats in parallel,
headless, a row a flight, with a progress bar, a summary and an optional plot."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tqdm import tqdm

from quadsim import sweep
from quadsim.cli import EXIT_WRITE_FAILED
from quadsim.cli.common import (add_controller_args, add_force_arg, add_profile_args, add_record_rate_arg,
                                controllers_from_args, planner_arg, positive_float, profile_files_from_args,
                                profile_from_args, record_every_from_args, sim_config_from_args, whole_number,
                                writable_arg)
from quadsim.errors import QuadsimError, WriteError
from quadsim.planning.pipeline import PLANNERS
from quadsim.planning.plugin import is_spec
from quadsim.record.plots import PNG

EXIT_OK, EXIT_BROKEN_FLIGHTS, EXIT_INTERRUPTED = 0, 1, 130


def speeds_arg(text: str) -> tuple[float, ...]:
    try:
        return sweep.parse_speeds(text)
    except sweep.SweepError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def vary_arg(text: str) -> tuple[str, tuple[float, ...]]:
    """KEY=SPEC: a dotted numeric profile key (an index for a vector element) and its values."""
    key, eq, spec = text.partition("=")
    if not eq or not key.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUES (e.g. wind.steady.0=0:6:1), got '{text}'")
    try:
        return key.strip(), sweep.parse_values(spec, key.strip())
    except sweep.SweepError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def planners_arg(text: str) -> tuple[str, ...]:
    """Built-in planner names and user planner specs (FILE.py:function, module:function)."""
    names = tuple(dict.fromkeys(n.strip() for n in text.split(",")))
    unknown = [n for n in names if n not in PLANNERS and not is_spec(n)]
    for n in names:
        if is_spec(n):
            planner_arg(n)  # a user planner that does not load is refused here, with the reason
    if unknown:
        raise argparse.ArgumentTypeError(f"unknown planner '{','.join(unknown)}'; choose from "
                                         f"{', '.join(sorted(PLANNERS))} (comma-separated for several)")
    return names


def add_parser(sub) -> None:
    p = sub.add_parser(
        "sweep", help="benchmark: fly maps x planners x speeds in parallel, a table row a flight",
        description="Fly every MAP with every planner at every speed (and --repeat times), in parallel on "
                    "this machine's cores or on a Ray cluster. Each flight becomes a row (the values "
                    "'quadsim fly --json' prints, plus the repeat) written to --out as it finishes, so an "
                    "interrupted sweep keeps what it flew and --resume skips it. Statuses: the simulator's "
                    f"({sweep.OK}, collision, out_of_bounds, diverged, timeout: never settled at the goal), "
                    f"{sweep.NO_PATH}, {sweep.ERROR} (the flight raised) and {sweep.WALL_TIMEOUT} (past "
                    "--flight-timeout). At the end: a summary per map, planner and controller. Exit 0 when the sweep "
                    f"finished, 1 when some flight ended as {sweep.ERROR} or {sweep.WALL_TIMEOUT}, 2 on bad "
                    f"input, {EXIT_WRITE_FAILED} when a row or recording cannot be written, 130 when "
                    "interrupted (Ctrl-C or SIGTERM).")
    p.add_argument("maps", nargs="+", metavar="MAP", help="map files or shipped map names (e.g. map1 maps/*.json)")
    p.add_argument("--speeds", type=speeds_arg, required=True, metavar="SPEC",
                   help="requested average speeds, m/s: a list (1,2,4) or START:STOP:STEP (1:8:0.5, "
                        "which includes STOP when it falls on the grid)")
    p.add_argument("--planner", type=planners_arg, default=("default",), metavar="A,B",
                   help=f"planner configurations, comma-separated, from {', '.join(sorted(PLANNERS))} "
                        "(default: default)")
    p.add_argument("--repeat", type=whole_number, default=1, metavar="N",
                   help="fly each setting N times (flights are deterministic: repeats measure wall time); default 1")
    p.add_argument("--workers", type=whole_number, default=None, metavar="N",
                   help=f"flights at once (default: the cores, {sweep.default_workers()} here; with --ray, "
                        "the cluster's CPUs)")
    engine = sweep.batch_engine()
    p.add_argument("--batch", type=whole_number, default=None, metavar="N",
                   help="flights a worker flies together with the batched simulator (same rows, faster); "
                        "1 flies each on its own. Default: what is faster here, chunks of "
                        f"{sweep.DEFAULT_BATCH[engine]} with the {engine} engine when every worker gets "
                        f"chunks of at least {sweep.BATCH_BREAK_EVEN[engine]}"
                        + (f" and {sweep.JIT_FLIGHTS} flights" if engine == "numba" else "")
                        + ", else single flights. A chunk's wall-time limit is --flight-timeout times its "
                          "size; past it, its flights are flown again one by one")
    p.add_argument("--out", default="sweep.csv", metavar="FILE",
                   help="results file, a row a flight: .csv, .json (JSON Lines, as is .jsonl) or .parquet "
                        "(needs quadsim[parquet]); default sweep.csv")
    p.add_argument("--resume", action="store_true",
                   help="continue the sweep in --out: skip every setting that already has a row (refused when "
                        "its rows were flown with other settings, or with a map, mesh, profile or plug-in file "
                        "whose content has changed since)")
    p.add_argument("--flight-timeout", type=positive_float, default=sweep.DEFAULT_FLIGHT_TIMEOUT, metavar="S",
                   help=f"wall-time limit of one flight, s, after which its row says {sweep.WALL_TIMEOUT} "
                        f"(default {sweep.DEFAULT_FLIGHT_TIMEOUT:g})")
    p.add_argument("--record-dir", metavar="DIR",
                   help="record every flight to DIR/MAP_PLANNER_vSPEED_rREPEAT.rrd (on a Ray cluster, on "
                        "the node that flew it)")
    add_record_rate_arg(p, needs="--record-dir")
    p.add_argument("--plot", metavar="FILE.png",
                   help="plot success and flight time against speed (needs quadsim[plot])")
    p.add_argument("--ray", metavar="ADDRESS",
                   help="fly on Ray instead of local processes: 'auto' (the running cluster), HOST:PORT, or "
                        "'local' (a private Ray instance here); needs quadsim[ray]")
    p.add_argument("--quiet", action="store_true",
                   help="no progress bar and no summary; the exit code tells how the sweep ended")
    add_force_arg(p, "--out, --plot and the recordings; for --out, start its table over instead of refusing one "
                     "that holds rows (not with --resume)")
    add_controller_args(p, several=True)
    add_profile_args(p)
    p.add_argument("--vary", type=vary_arg, action="append", default=[], metavar="KEY=SPEC",
                   help="fly every setting at each value of a numeric profile key, a list or START:STOP:STEP "
                        "(wind.steady.0=0:6:1, payload.mass=0:0.01:0.002, mocap.latency=0,0.01,0.03); repeat for "
                        "a grid. Each key becomes a column, and --plot draws success and tracking error against "
                        "the first")
    p.set_defaults(run=run)


def _check_outputs(args, inputs: list[str]) -> None:
    """Every file the sweep will write can be written, and none is one of its maps."""
    writable_arg(args.out, "--out", inputs)
    if args.plot is not None:
        writable_arg(args.plot, "--plot", inputs, PNG, args.force)
    if args.record_dir is not None:
        folder = Path(args.record_dir)
        if folder.exists() and not folder.is_dir():
            raise QuadsimError(f"--record-dir {folder}: is a file, not a folder; give a folder for the recordings")
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise QuadsimError(f"--record-dir {folder}: cannot create the folder ({e.strerror})") from None
        writable_arg(folder / "recording.rrd", "--record-dir")


class _Progress:
    """The live bar on stderr: flights done, ETA, and running counts of the outcomes."""

    def __init__(self, total: int, skipped: int, quiet: bool):
        self.counts = {"ok": 0, "failed": 0, "errors": 0}  # failed: short of the goal, a result
        desc = f"sweep ({skipped} done before)" if skipped else "sweep"
        self.bar = tqdm(total=total, desc=desc, unit="flight", file=sys.stderr, disable=quiet,
                        dynamic_ncols=True)
        self._show()

    def update(self, row: dict) -> None:
        status = row["status"]
        self.counts["errors" if status in sweep.BROKEN else "ok" if status == sweep.OK else "failed"] += 1
        self._show()
        self.bar.update()

    def _show(self) -> None:
        self.bar.set_postfix_str(", ".join(f"{k} {v}" for k, v in self.counts.items()), refresh=False)


def _results_table(args, inputs, tasks) -> sweep.RowTable:
    """--out opened for this sweep, its error naming the CLI's ways to resume or start over."""
    from quadsim.sweep.table import TableNotEmpty

    try:
        return sweep.RowTable(args.out, resume=args.resume, inputs=inputs, extra=tuple(k for k, _ in args.vary),
                              settings={(t.map_name, t.planner, t.controller): t.settings for t in tasks},
                              force=args.force)
    except TableNotEmpty as e:
        raise TableNotEmpty(e.path, e.rows, fix="--resume", restart="--force") from None


def run(args) -> int:
    if args.plot is not None:
        if not args.plot.endswith(".png"):
            raise QuadsimError(f"--plot {args.plot}: the plot is a PNG; give a file ending in .png")
        sweep.require_extra("plot", "--plot")
    if args.ray is not None:
        sweep.require_extra("ray", "--ray")
    if args.resume and args.force:
        raise QuadsimError("--resume keeps the rows in --out and --force starts it over; give one")
    every = record_every_from_args(args, args.record_dir is not None, needs="--record-dir")
    tasks = sweep.make_tasks(args.maps, args.speeds, args.planner, args.repeat, sim_config_from_args(args),
                             args.record_dir, every, controllers_from_args(args), profile_from_args(args),
                             profile_files_from_args(args), force=args.force)
    if args.vary:
        keys = [k for k, _ in args.vary]
        if len(set(keys)) != len(keys):
            raise QuadsimError(f"--vary: each key once, got {', '.join(keys)}")
        tasks = sweep.vary_tasks(tasks, args.vary)
    inputs = sorted({t.map_source for t in tasks})
    _check_outputs(args, inputs)  # now, not after the sweep
    with _results_table(args, inputs, tasks) as table:
        todo = table.pending(tasks)
        flights = sweep.run_tasks(todo, args.workers, args.ray, args.flight_timeout,  # connects, or says why not
                                  batch=args.batch)
        progress = _Progress(len(todo), len(tasks) - len(todo), args.quiet)

        def kept() -> str:
            return f"{len(table.done)} rows kept in {args.out}; run the same command with --resume to finish"

        try:
            for row in flights:
                table.write(row)
                progress.update(row)
        except KeyboardInterrupt:
            progress.bar.close()
            print(f"interrupted: {kept()}", file=sys.stderr)
            return EXIT_INTERRUPTED
        except WriteError as e:
            progress.bar.close()
            print(f"error: {e}; the sweep stopped: {kept()} once there is room",
                  file=sys.stderr)
            return EXIT_WRITE_FAILED
        finally:
            flights.close()  # the workers stop now, not when the generator is collected
            progress.bar.close()
    rows = list(sweep.read_table(args.out))
    if not args.quiet:
        print(sweep.summary_markdown(sweep.summarize(rows)))
        print(f"\n{len(rows)} rows in {args.out}")
    if args.plot is not None:
        sweep.plot_sweep(rows, args.plot, force=args.force)
        if not args.quiet:
            print(f"plot in {args.plot}")
    broken = sum(r["status"] in sweep.BROKEN for r in rows)
    if broken:
        print(f"warning: {broken} flights ended as {sweep.ERROR} or {sweep.WALL_TIMEOUT}; see their "
              f"'message' in {args.out}", file=sys.stderr)
    return EXIT_BROKEN_FLIGHTS if broken else EXIT_OK
