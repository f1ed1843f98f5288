"""A sweep's summary: per map, planner, controller and --vary value, the speed up to which every
flight reached the goal, the first speed with a failure and the fastest flight (`summarize`), as
Markdown (`summary_markdown`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

from quadsim.sweep.rows import COLUMNS, OK

LEGEND = ("all reached the goal up to: the highest requested speed at which, and at every slower speed of "
          "the sweep, every flight reached the goal; first failure: the slowest requested speed at which a "
          "flight did not (a faster speed may succeed again)")


@dataclass(frozen=True)
class SweepSummary:
    """One map, planner, controller and set of --vary values over a sweep; speeds in m/s, times in
    s, None when nothing qualifies.

    varied: ((profile key, value), ...) of the --vary columns, () without them.
    max_ok_speed: the highest requested speed at which every flight reached the goal, and at every
    slower speed of the sweep too: below first_failure_speed, always.
    first_failure_speed: the lowest requested speed at which some flight did not.
    fastest_time: the shortest flight time of a flight that reached the goal, at requested
    speed fastest_speed (the lower speed on a tie).
    """

    map: str
    planner: str
    controller: str
    flights: int
    ok: int
    max_ok_speed: float | None
    first_failure_speed: float | None
    fastest_time: float | None
    fastest_speed: float | None
    varied: tuple[tuple[str, float], ...] = ()


def summarize(rows: Iterable[dict]) -> list[SweepSummary]:
    """A SweepSummary per (map, planner, controller, --vary values), sorted; reads `rows` once,
    keeping speeds, not rows."""
    groups: dict[tuple, dict] = {}
    for r in rows:
        varied = tuple((c, r[c]) for c in r if c not in COLUMNS)
        g = groups.setdefault((r["map"], r["planner"], r["controller"], varied),
                              {"flights": 0, "ok": 0, "speeds": set(), "failed": set(), "best": None})
        g["flights"] += 1
        g["speeds"].add(r["speed"])
        if r["status"] == OK:
            g["ok"] += 1
            g["best"] = min(g["best"] or (math.inf, math.inf), (r["flight_time"], r["speed"]))
        else:
            g["failed"].add(r["speed"])
    summaries = []
    for (map_name, planner, controller, varied), g in sorted(groups.items()):
        first_failure = min(g["failed"], default=None)
        below = [v for v in g["speeds"] if first_failure is None or v < first_failure]
        best = g["best"] or (None, None)
        summaries.append(SweepSummary(map_name, planner, controller, g["flights"], g["ok"], max(below, default=None),
                                      first_failure, *best, varied=varied))
    return summaries


def summary_markdown(summaries: Sequence[SweepSummary]) -> str:
    """The summaries as a Markdown table, a column per --vary key after the controller, and the
    legend of its speed columns (what `quadsim sweep` prints at the end)."""
    def num(v, fmt):
        return "-" if v is None else format(v, fmt)

    keys = [k for k, _ in summaries[0].varied] if summaries else []
    lines = ["| map | planner | controller | " + "".join(f"{k} | " for k in keys)
             + "reached goal | all reached the goal up to (m/s) | first failure (m/s) | fastest flight (s) "
               "| at speed (m/s) |",
             "| --- " * (8 + len(keys)) + "|"]
    lines += [f"| {s.map} | {s.planner} | {s.controller} | " + "".join(f"{v:g} | " for _, v in s.varied)
              + f"{s.ok}/{s.flights} | {num(s.max_ok_speed, 'g')} | {num(s.first_failure_speed, 'g')} | "
                f"{num(s.fastest_time, '.3f')} | {num(s.fastest_speed, 'g')} |"
              for s in summaries]
    return "\n".join([*lines, "", LEGEND])
