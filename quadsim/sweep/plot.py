"""A sweep's plot: success fraction and median flight time against speed (or success and tracking
error against a --vary key), a PNG (`plot_sweep`)."""

from __future__ import annotations

import math
import statistics
from pathlib import Path
from typing import Iterable

from quadsim.record.plots import PNG
from quadsim.sweep.extras import require_extra
from quadsim.sweep.rows import OK
from quadsim.sweep.table import _replace_atomically, extra_columns


def plot_sweep(rows: Iterable[dict], path: str | Path, force: bool = False) -> Path:
    """A PNG at `path`: per map a row of two panels against requested speed, a line a planner:
    the fraction of flights that reached the goal and the median flight time of those that did.
    A sweep with --vary columns is drawn against the first of them instead (robustness curves),
    its second panel the median tracking error |(e_x, e_y, e_z)| (Table I's mean absolute errors).
    An existing file that is not a PNG is left alone unless `force`."""
    require_extra("plot", "plot_sweep")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rows = list(rows)
    varied = extra_columns(rows[0]) if rows else ()
    x_key = varied[0] if varied else "speed"
    cells: dict[tuple, list] = {}  # (map, planner, x) -> [flights, the second panel's values]
    for r in rows:
        cell = cells.setdefault((r["map"], r["planner"], r[x_key]), [0, []])
        cell[0] += 1
        if varied:
            errors = [r[f"mean_abs_position_error_{a}"] for a in "xyz"]
            if None not in errors:
                cell[1].append(math.sqrt(sum(e * e for e in errors)))
        elif r["status"] == OK:
            cell[1].append(r["flight_time"])
    maps = sorted({m for m, _, _ in cells})
    planners = sorted({p for _, p, _ in cells})
    fig = Figure(figsize=(10, 2.6 * max(len(maps), 1)), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(max(len(maps), 1), 2, squeeze=False, sharex=True)
    for (ax_ok, ax_time), map_name in zip(axes, maps):
        for planner in planners:
            xs = sorted(v for m, p, v in cells if m == map_name and p == planner)
            stats = [cells[(map_name, planner, v)] for v in xs]
            ok = [sum(r["status"] == OK for r in rows if (r["map"], r["planner"], r[x_key]) == (map_name, planner, v))
                  for v in xs] if varied else [len(values) for _, values in stats]
            ax_ok.plot(xs, [k / n for k, (n, _) in zip(ok, stats)], "o-", label=planner)
            flown = [(v, statistics.median(values)) for v, (_, values) in zip(xs, stats) if values]
            ax_time.plot([v for v, _ in flown], [t for _, t in flown], "o-", label=planner)
        ax_ok.set(title=f"{map_name}: reached the goal", ylabel="fraction of flights", ylim=(-0.05, 1.05))
        if varied:
            ax_time.set(title=f"{map_name}: tracking error", ylabel="m")
        else:
            ax_time.set(title=f"{map_name}: flight time (successful flights)", ylabel="s")
        for ax in (ax_ok, ax_time):
            ax.set_xlabel(x_key if varied else "requested speed (m/s)")
            ax.grid(alpha=0.3)
        ax_ok.legend(loc="lower left")
    path = Path(path)
    _replace_atomically(path, lambda f: fig.savefig(f, format="png", dpi=100), PNG, force)
    return path
