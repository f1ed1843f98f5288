"""Golden flights: saved flights that a change of the loop, controller, mixer or profiles must
not move (tests/test_goldens.py), compared with tolerances, never bit for bit: another CPU,
BLAS kernel, libm or MuJoCo build rounds differently.

    python tests/goldens.py            # rewrite tests/data/goldens.json and goldens.npz
    python tests/goldens.py --replan   # plan the maps' trajectories afresh first

The flights: the built-in se3 controller on the six shipped maps at 1.5 and 3 m/s (their
planned trajectories saved in tests/data/golden_trajectories.npz, so that a planner change
cannot move them) and a 0.5 m z step, each flown by both engines against one saved flight;
and six profiled flights through every branch of the profiled loop (offboard and onboard,
each estimator, motor dead time and noise, dropout, IMU bias, body drag, wind zones, a plug-in).

Saved: each flight's end (status, collided object, end time, rows) in goldens.json; its
position, attitude and rotor speeds, and a profiled flight's sensed rows (estimate, wind,
mocap), every SAMPLE_EVERY control steps and at its last row, in goldens.npz.

TOLERANCES: OpenBLAS's Haswell, SkylakeX, Sandybridge, Prescott and Nehalem kernels move these
flights apart by at most 4e-14 m, 2e-13 rad, 3e-9 rad/s (a rotor near zero thrust, where
speed = sqrt(thrust / k_f) magnifies rounding) and 3e-12 m/s of wind; the tolerances sit 300
times above that (rotor speeds, wind) to 25000 times (position), and far below any change of
behaviour (a flipped sign in the controller moves these flights by mm). A flight outside them
has changed: regenerate only for a deliberate change, in its own commit, saying why.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from quadsim.atomic import replaced_atomically, write_atomically
from quadsim.planning.pipeline import plan
from quadsim.planning.polynomial import PiecewisePolynomial
from quadsim.world import load_world

MAPS = ("map1", "map2", "map3", "forest", "over_under", "switchback")
SPEEDS = (1.5, 3.0)
STEP = ("z", 0.5, 2.0)  # axis, size m, duration s
# Profiled flights by name: (what is flown, the profiles layered in order).
PROFILED = {
    "map1 lab": ("map1", ["lab"]),
    "map1 windy": ("map1", ["windy"]),
    "map1 low_battery": ("map1", ["low_battery"]),
    "circle lab kalman_imu onboard": ("circle", ["lab", {"estimator": "kalman_imu", "architecture": "onboard"}]),
    "circle lab truth, every effect": ("circle", ["lab", "windy", {
        "estimator": "truth", "motors": {"delay": 0.004, "noise_std": 5.0, "thrust_scale": [1, 0.98, 1, 1]},
        "mocap": {"dropout": 0.2}, "imu": {"gyro_bias": [0.01, -0.02, 0.0], "latency": 0.002},
        "aero": {"body_drag": [0.01, 0.01, 0.02]},
        "battery": {"voltage_start": 4.1, "sag_rate": 0.01, "compensated": True},
        "wind": {"zones": [{"extents": [-1, 0.2, -1, 1, 0, 3]}]}}]),
    "circle lab plug-in": ("circle plug-in", ["lab"]),
}
SAMPLE_EVERY = 250  # control steps (0.5 s at 500 Hz) between saved rows
# The largest difference from the saved flight that still counts as the same flight, a series:
# position m, attitude rad (the angle between the saved and the flown attitude), rotor speeds
# rad/s; the sensed rows m and m/s.
TOLERANCES = {"position": 1e-9, "attitude": 1e-9, "rotor_speeds": 1e-6,
              "estimated_position": 1e-9, "estimated_velocity": 1e-9, "wind": 1e-9, "mocap_position": 1e-9}
UNITS = {"attitude": "rad", "rotor_speeds": "rad/s", "estimated_velocity": "m/s", "wind": "m/s"}
LOG_SERIES = ("position", "attitude", "rotor_speeds")
SENSED_SERIES = ("estimated_position", "estimated_velocity", "wind", "mocap_position")

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).with_name("data")
ENDS, SERIES, TRAJECTORIES = DATA / "goldens.json", DATA / "goldens.npz", DATA / "golden_trajectories.npz"
REGENERATE = "python tests/goldens.py"


def planned(name: str, speed: float) -> PiecewisePolynomial:
    """The saved trajectory of map `name` at `speed`."""
    key = f"{name}@{speed}"
    with np.load(TRAJECTORIES) as saved:
        return PiecewisePolynomial(saved[key + ":durations"], saved[key + ":coefficients"])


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


def profiled_flight(name: str):
    from quadsim.control.se3 import SE3
    from quadsim.planning.trajectory import Circle
    from quadsim.profiles import load_profile
    from quadsim.sim import SimConfig, Simulator, open_world

    what, profiles = PROFILED[name]
    profile = load_profile(*profiles)
    if what == "map1":
        world = load_world(ROOT / "maps" / "map1.json")
        return Simulator(world, SimConfig(), profile=profile).run(planned("map1", 1.5))
    controller = SE3 if what.endswith("plug-in") else None
    sim = Simulator(open_world(), SimConfig(settle_time=0.0), controller=controller, profile=profile)
    return sim.run(Circle(center=(0.0, 0.0, 1.5), radius=0.5, speed=1.5, laps=0.5), stop_at_goal=False)


def sampled_rows(n: int) -> np.ndarray:
    """The rows of an n-row log that are saved: every SAMPLE_EVERY-th and the last."""
    return np.unique(np.r_[np.arange(0, n, SAMPLE_EVERY), n - 1])


def end_of(flight) -> dict:
    return {"status": str(flight.status), "collided_with": flight.collided_with, "end_time": flight.end_time,
            "rows": len(flight.log)}


def series_of(flight, rows) -> np.ndarray:
    """The flight's saved series at `rows`: a structured array, a field a series (LOG_SERIES, and
    SENSED_SERIES for a profiled flight), a row a saved row."""
    arrays = {name: getattr(flight.log, name)[rows] for name in LOG_SERIES}
    if flight.sensed is not None:
        arrays.update({name: getattr(flight.sensed, name)[rows] for name in SENSED_SERIES})
    out = np.empty(len(rows), dtype=[(name, float, a.shape[1:]) for name, a in arrays.items()])
    for name, a in arrays.items():
        out[name] = a
    return out


def attitude_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The angle (rad) of the rotation between the attitudes a and b, (N, 4) [w, x, y, z] each."""
    w = np.abs(np.sum(a * b, axis=1))  # the scalar part of conj(a) b; q and -q are one attitude
    v = np.linalg.norm(a[:, :1] * b[:, 1:] - b[:, :1] * a[:, 1:] - np.cross(a[:, 1:], b[:, 1:]), axis=1)
    return 2.0 * np.arctan2(v, w)


def deviation(name: str, saved: np.ndarray, flown: np.ndarray) -> np.ndarray:
    """Per saved row, how far `flown` is from `saved` (NaN where one has NaN and the other not:
    inf; both NaN, as a mocap row before the first frame: 0)."""
    if name == "attitude":
        d = attitude_angle(saved, flown)
    else:
        d = np.max(np.abs(flown - saved), axis=1)
    both_nan = np.isnan(saved).all(axis=1) & np.isnan(flown).all(axis=1)
    return np.where(both_nan, 0.0, np.where(np.isnan(d), np.inf, d))


def load() -> tuple[dict, dict[str, np.ndarray]]:
    """(the saved ends, the saved series (series_of), by flight)."""
    with np.load(SERIES) as series:
        return json.loads(ENDS.read_text()), dict(series)


def check(key: str, flight, saved=None) -> None:
    """Raise AssertionError naming the first difference of `flight` from the saved flight `key`
    beyond TOLERANCES: its end, or a series at a saved row."""
    ends, series = saved or load()
    end, expected = end_of(flight), ends[key]
    if end != expected:
        raise AssertionError(f"{key}: ended {end}, saved {expected} (deliberate? regenerate: {REGENERATE})")
    rows = sampled_rows(end["rows"])
    t = flight.log.time[rows]
    flown, saved_series = series_of(flight, rows), series[key]
    if flown.dtype != saved_series.dtype:
        raise AssertionError(f"{key}: flew the series {flown.dtype}, saved {saved_series.dtype}")
    for name in flown.dtype.names:
        d = deviation(name, saved_series[name], flown[name])
        worst = int(np.argmax(d))
        if d[worst] > TOLERANCES[name]:
            raise AssertionError(
                f"{key}: {name} {d[worst]:.3g} {UNITS.get(name, 'm')} from the saved flight at t={t[worst]:.3f} s "
                f"(tolerance {TOLERANCES[name]:g}); deliberate? regenerate: {REGENERATE}")


def fly_all(engine: str) -> dict:
    flights = {f"{m}@{s}": map_flight(m, s, engine) for m in MAPS for s in SPEEDS}
    flights["step"] = step_flight(engine)
    return flights


def _same_bits(a, b) -> bool:
    return end_of(a) == end_of(b) and all(
        np.array_equal(getattr(a.log, f), getattr(b.log, f)) for f in a.log.__dataclass_fields__)


def _save_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    with replaced_atomically(path) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(f, **arrays)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--replan", action="store_true", help="plan the maps' trajectories afresh and save them first")
    args = ap.parse_args(argv)
    if args.replan:
        trajectories = {f"{m}@{s}": plan(load_world(ROOT / "maps" / f"{m}.json"), speed=s).trajectory
                        for m in MAPS for s in SPEEDS}
        _save_npz(TRAJECTORIES, {f"{k}:{a}": getattr(t, a) for k, t in trajectories.items()
                                 for a in ("durations", "coefficients")})
    flights = fly_all("python")
    if not all(_same_bits(flights[k], f) for k, f in fly_all("numba").items()):
        sys.exit("the python and numba engines disagree; fix that before saving goldens")
    flights.update({name: profiled_flight(name) for name in PROFILED})
    ends = {k: end_of(f) for k, f in flights.items()}
    series = {k: series_of(f, sampled_rows(len(f.log))) for k, f in flights.items()}
    write_atomically(ENDS, (json.dumps(ends, indent=1) + "\n").encode())
    _save_npz(SERIES, series)
    print(f"wrote {len(ends)} golden flights to {ENDS.name} and {SERIES.name} ({SERIES.stat().st_size} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
