"""Two flights of one reference side by side: the time shift that aligns them, their per-axis
differences, and each one's Table I tracking errors and lag behind its own reference.

Either flight may be a recording or a cfclient log (their clocks start anywhere: a real log
starts at power-on); sim against sim is the diff of two runs, before and after a change.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from quadsim.atomic import replaced_atomically
from quadsim.errors import RecordingError
from quadsim.fit.data import FlightData, LogError
from quadsim.record.plots import plot_two_flights
from quadsim.record.recording import RECORDING, TIMELINE
from quadsim.record.replay import check_recording

MIN_OVERLAP = 1.0  # s the aligned flights must share
MAX_LAG = 1.0  # s a flight may trail its own reference
COARSE_STEP = 0.02  # s between the shifts the search tries first


@dataclass(frozen=True)
class Tracking:
    """One flight against its reference: mean absolute position and velocity errors, [x, y, z]
    m and m/s (the report's Table I), and the lag (s) that best aligns it with the reference."""

    position: tuple[float, float, float]
    velocity: tuple[float, float, float]
    lag: float


@dataclass(frozen=True)
class Comparison:
    """b against a. shift: s to add to a's clock to read b (b(t + shift) is a(t)); overlap: s of
    flight both cover after it. position_difference and velocity_difference: per axis [x, y, z],
    of b - a over the overlap: mean absolute, RMS and largest (m, m/s). tracking_a, tracking_b:
    each flight's Table I errors against its own reference (None without one)."""

    a: str
    b: str
    shift: float
    overlap: float
    position_mean_abs: tuple[float, float, float]
    position_rms: tuple[float, float, float]
    position_max: tuple[float, float, float]
    velocity_mean_abs: tuple[float, float, float]
    velocity_rms: tuple[float, float, float]
    tracking_a: Tracking | None
    tracking_b: Tracking | None

    def as_dict(self) -> dict:
        return asdict(self)


def compare_flights(a: FlightData, b: FlightData) -> Comparison:
    """Align b with a (the clock shift that best matches their positions) and measure them."""
    shift = time_shift(a, b)
    t, pa, pb = aligned(a, b, shift)
    if len(t) < 2 or t[-1] - t[0] < MIN_OVERLAP:
        raise LogError(f"{a.source} and {b.source} share {max(t[-1] - t[0], 0) if len(t) else 0:.2f} s of flight "
                       f"once aligned; compare needs {MIN_OVERLAP:g} s")
    va = np.column_stack([np.interp(t, a.time, _velocity(a)[:, i]) for i in range(3)])
    vb = np.column_stack([np.interp(t + shift, b.time, _velocity(b)[:, i]) for i in range(3)])
    dp, dv = pb - pa, vb - va

    def axes(x):
        return tuple(float(v) for v in x)

    return Comparison(a.source, b.source, float(shift), float(t[-1] - t[0]),
                      axes(np.abs(dp).mean(0)), axes(np.sqrt((dp ** 2).mean(0))), axes(np.abs(dp).max(0)),
                      axes(np.abs(dv).mean(0)), axes(np.sqrt((dv ** 2).mean(0))), tracking(a), tracking(b))


def tracking(data: FlightData) -> Tracking | None:
    """`data` against its own reference, or None when it has none."""
    if data.desired_position is None:
        return None
    rows = data.covered & np.isfinite(data.desired_position).all(axis=1)
    position = np.abs(data.position - data.desired_position)[rows].mean(0)
    velocity = (np.abs(_velocity(data) - data.desired_velocity)[rows].mean(0) if data.desired_velocity is not None
                else np.full(3, np.nan))
    reference = FlightData(data.source, data.time, data.desired_position, "reference", data.attitude)
    lag = _best_shift(reference, data, -MAX_LAG, MAX_LAG)
    return Tracking(tuple(map(float, position)), tuple(map(float, velocity)), float(lag))


def time_shift(a: FlightData, b: FlightData) -> float:
    """s to add to a's clock to read b: a coarse search over every shift that leaves
    MIN_OVERLAP s of both, then least_squares on the interpolated positions."""
    low, high = b.time[0] - a.time[-1] + MIN_OVERLAP, b.time[-1] - a.time[0] - MIN_OVERLAP
    if high < low:
        raise LogError(f"{a.source} ({a.duration:.2f} s) and {b.source} ({b.duration:.2f} s) are too short "
                       f"to align: compare needs {MIN_OVERLAP:g} s of each")
    return _best_shift(a, b, low, high)


def _best_shift(a: FlightData, b: FlightData, low: float, high: float) -> float:
    """The shift in [low, high] (s) that best matches b's positions to a's: a grid at COARSE_STEP
    on every few rows of a, then least_squares on all of them near the best."""
    step = max(min(a.period, b.period), 1e-3)
    sparse = a.rows(slice(None, None, max(int(COARSE_STEP / a.period), 1)))

    def cost(s: float) -> float:
        _, pa, pb = aligned(sparse, b, s)
        return float(np.mean(np.sum((pb - pa) ** 2, axis=1))) if len(pa) > 1 else math.inf

    coarse = np.arange(low, high + COARSE_STEP, COARSE_STEP)
    start = float(coarse[int(np.argmin([cost(s) for s in coarse]))])

    def residual(x):
        _, pa, pb = aligned(a, b, x[0], window=(start - 0.5, start + 0.5))
        return (pb - pa).reshape(-1)

    fit = least_squares(residual, [start], bounds=([start - COARSE_STEP], [start + COARSE_STEP]),
                        diff_step=1e-4, x_scale=[step])
    return float(fit.x[0])


def aligned(a: FlightData, b: FlightData, shift: float, window=None):
    """(times (n,) of a's clock, a's positions, b's positions read at times + shift), over the
    time both cover (and, with window (lo, hi), only where every shift in it would)."""
    lo, hi = (shift, shift) if window is None else window
    keep = (a.time + lo >= b.time[0]) & (a.time + hi <= b.time[-1]) & a.covered
    t = a.time[keep]
    pb = np.column_stack([np.interp(t + shift, b.time, b.position[:, i]) for i in range(3)])
    return t, a.position[keep], pb


def _velocity(data: FlightData) -> np.ndarray:
    return data.velocity if data.velocity is not None else np.gradient(data.position, data.time, axis=0)


def plot_comparison(a: FlightData, b: FlightData, comparison: Comparison, path: str | Path,
                    force: bool = False) -> Path:
    """x, y and z of both flights (b moved onto a's clock), a's reference and b - a, drawn to
    the PNG `path` (quadsim.record.plots; needs matplotlib, the plot extra); a file in the way
    that is not a PNG is refused unless `force`."""
    t, pa, pb = aligned(a, b, comparison.shift)
    reference = None if a.desired_position is None else \
        np.column_stack([np.interp(t, a.time, a.desired_position[:, i]) for i in range(3)])
    dx, dy, dz = comparison.position_mean_abs
    return plot_two_flights(t, pa, pb, reference, (f"a: {Path(a.source).name}",
                                                   f"b: {Path(b.source).name}, {comparison.shift:+.3f} s"),
                            f"mean |b - a|: x {dx:.4f}  y {dy:.4f}  z {dz:.4f} m", path, force)


def record_comparison(a: FlightData, b: FlightData, comparison: Comparison, path: str | Path,
                      force: bool = False) -> Path:
    """One rerun recording of both flights on a's clock (`sim_time`): a/ and b/ (position and
    velocity scalars, the 3D trail), a's reference and b - a. Written whole or not at all; a
    file in the way that is not a recording is refused unless `force`."""
    import rerun as rr

    t, pa, pb = aligned(a, b, comparison.shift)
    vb = np.column_stack([np.interp(t + comparison.shift, b.time, _velocity(b)[:, i]) for i in range(3)])
    va = np.column_stack([np.interp(t, a.time, _velocity(a)[:, i]) for i in range(3)])
    series = {"a/position": pa, "b/position": pb, "a/velocity": va, "b/velocity": vb, "difference/position": pb - pa,
              "difference/velocity": vb - va}
    if a.desired_position is not None:
        series["a/reference"] = np.column_stack([np.interp(t, a.time, a.desired_position[:, i]) for i in range(3)])
    path = Path(path)
    rec = rr.RecordingStream("quadsim-compare", send_properties=False)
    with replaced_atomically(path, RecordingError, kind=RECORDING, force=force) as tmp:
        rec.save(tmp)
        times = [rr.TimeColumn(TIMELINE, duration=np.round(t * 1e9).astype("timedelta64[ns]"))]
        for entity, values in series.items():
            rec.log(entity, rr.SeriesLines(names=list("xyz")), static=True)
            rec.send_columns(entity, indexes=times,
                             columns=rr.Scalars.columns(scalars=values.reshape(-1)).partition(np.full(len(t), 3)))
        for entity, points, color in (("scene/a", pa, (31, 119, 180)), ("scene/b", pb, (255, 127, 14))):
            rec.log(entity, rr.LineStrips3D([points], colors=[color], radii=0.005), static=True)
        rec.disconnect()
        check_recording(tmp)
    return path
