"""A sweep's plot: success fraction and median flight time against speed, a PNG (`plot_sweep`)."""

from __future__ import annotations

import statistics
from pathlib import Path
from typing import Iterable

from quadsim.sweep.extras import require_extra
from quadsim.sweep.rows import OK
from quadsim.sweep.table import _replace_atomically

def plot_sweep(rows: Iterable[dict], path: str | Path) -> Path:
    """A PNG at `path`: per map a row of two panels, the fraction of flights that reached the
    goal and the median flight time of those that did, against requested speed, a line a planner."""
    require_extra("plot", "plot_sweep")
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
