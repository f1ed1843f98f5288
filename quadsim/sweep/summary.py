"""A sweep's summary: per map, planner and controller, the highest speed without failure, the first
failure and the fastest flight (`summarize`), as Markdown (`summary_markdown`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

from quadsim.sweep.rows import OK


@dataclass(frozen=True)
class SweepSummary:
    """One map, planner and controller over a sweep; speeds in m/s, times in s, None when nothing qualifies.

    max_ok_speed: the highest requested speed at which every flight reached the goal.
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


def summarize(rows: Iterable[dict]) -> list[SweepSummary]:
    """A SweepSummary per (map, planner, controller), sorted; reads `rows` once, keeping speeds, not rows."""
    groups: dict[tuple, dict] = {}
    for r in rows:
        g = groups.setdefault((r["map"], r["planner"], r["controller"]), {"flights": 0, "ok": 0, "speeds": set(),
                                                         "failed": set(), "best": None})
        g["flights"] += 1
        g["speeds"].add(r["speed"])
        if r["status"] == OK:
            g["ok"] += 1
            g["best"] = min(g["best"] or (math.inf, math.inf), (r["flight_time"], r["speed"]))
        else:
            g["failed"].add(r["speed"])
    summaries = []
    for (map_name, planner, controller), g in sorted(groups.items()):
        ok_speeds = g["speeds"] - g["failed"]
        best = g["best"] or (None, None)
        summaries.append(SweepSummary(map_name, planner, controller, g["flights"], g["ok"],
                                      max(ok_speeds) if ok_speeds else None,
                                      min(g["failed"]) if g["failed"] else None, *best))
    return summaries


def summary_markdown(summaries: Sequence[SweepSummary]) -> str:
    """The summaries as a Markdown table (what `quadsim sweep` prints at the end)."""
    def num(v, fmt):
        return "-" if v is None else format(v, fmt)

    lines = ["| map | planner | controller | reached goal | highest speed without failure (m/s) | first failure (m/s) "
             "| fastest flight (s) | at speed (m/s) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    lines += [f"| {s.map} | {s.planner} | {s.controller} | {s.ok}/{s.flights} | {num(s.max_ok_speed, 'g')} | "
              f"{num(s.first_failure_speed, 'g')} | {num(s.fastest_time, '.3f')} | {num(s.fastest_speed, 'g')} |"
              for s in summaries]
    return "\n".join(lines)
