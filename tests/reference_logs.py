"""Digests of the built-in se3 controller's flight logs, saved from the loop before the
open-loop redesign (issue 11), so the redesigned loop can be shown to fly bit-identically.

    python tests/reference_logs.py            # rewrite tests/data/se3_reference_logs.json

A digest is the SHA-256 of every FlightLog array's bytes, in field order, plus the status,
end time and message: equal digests mean identical flights, bit for bit.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np

from quadsim.planning.pipeline import plan
from quadsim.planning.polynomial import PiecewisePolynomial
from quadsim.sim.flightlog import FlightLog
from quadsim.world import load_world

MAPS = ("map1", "map2", "map3", "forest", "over_under", "switchback")
SPEEDS = (1.5, 3.0)
STEP = ("z", 0.5, 2.0)  # axis, size m, duration s
ROOT = Path(__file__).resolve().parents[1]
FIXTURE = Path(__file__).with_name("data") / "se3_reference_logs.json"
TRAJECTORIES = FIXTURE.with_suffix(".npz")  # the planned trajectories, so a planner change cannot move them


def digest(flight) -> dict:
    h = hashlib.sha256()
    for name in FlightLog.__dataclass_fields__:
        h.update(np.ascontiguousarray(getattr(flight.log, name), dtype=np.float64).tobytes())
    return {"sha256": h.hexdigest(), "rows": len(flight.log), "status": str(flight.status),
            "end_time": flight.end_time, "message": flight.message}


def planned(name: str, speed: float) -> PiecewisePolynomial:
    """The saved trajectory of map `name` at `speed` (planned afresh when nothing is saved)."""
    key = f"{name}@{speed}"
    if TRAJECTORIES.exists():
        with np.load(TRAJECTORIES) as saved:
            return PiecewisePolynomial(saved[key + ":durations"], saved[key + ":coefficients"])
    return plan(load_world(ROOT / "maps" / f"{name}.json"), speed=speed).trajectory


def map_flight(name: str, speed: float, engine: str):
    from quadsim.sim import SimConfig, Simulator

    world = load_world(ROOT / "maps" / f"{name}.json")
    return Simulator(world, SimConfig(engine=engine)).run(planned(name, speed))


def step_flight(engine: str):
    from quadsim.sim import SimConfig
    from quadsim.sim.experiments import step_response

    axis, size, duration = STEP
    flight, _ = step_response(axis, size, duration, SimConfig(engine=engine))
    return flight


def all_digests(engine: str) -> dict:
    out = {f"{m}@{s}": digest(map_flight(m, s, engine)) for m in MAPS for s in SPEEDS}
    out["step"] = digest(step_flight(engine))
    return out


if __name__ == "__main__":
    TRAJECTORIES.unlink(missing_ok=True)
    trajectories = {f"{m}@{s}": planned(m, s) for m in MAPS for s in SPEEDS}
    np.savez_compressed(TRAJECTORIES, **{f"{k}:{a}": getattr(t, a) for k, t in trajectories.items()
                                         for a in ("durations", "coefficients")})
    python, numba = all_digests("python"), all_digests("numba")
    if python != numba:
        sys.exit("the python and numba engines disagree; fix that before saving references")
    FIXTURE.write_text(json.dumps(python, indent=1) + "\n")
    print(f"wrote {len(python)} digests to {FIXTURE}")
