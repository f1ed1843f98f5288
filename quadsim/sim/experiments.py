"""The report's controller experiments: a step response (its Fig. 1) and a waypoint sequence
(its Fig. 2), flown in an open world, measured as a control engineer would."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np
from scipy.optimize import least_squares

from quadsim.planning.trajectory import Setpoints
from quadsim.profiles import as_profile
from quadsim.sim import SimConfig, Simulator, open_world

AXES = {"x": 0, "y": 1, "z": 2}
HOVER_POINT = (0.0, 0.0, 1.0)  # m, where step experiments start
SETTLING_BAND = 0.02  # fraction of the settled change
SETTLED_TAIL = 0.1  # the last fraction of a response's samples whose mean is its settled value
MIN_SETTLED = 0.05  # fraction of the step: a response that settles nearer its start did not respond


@dataclass(frozen=True)
class StepMetrics:
    """A step response measured from where it starts to where it settles, as a control engineer
    reads one (a response offset from its command, before and after, still has a rise and a
    settling time): rise_time: s from 10% to 90% of the settled change. overshoot: the peak beyond the
    settled value, as a fraction of the settled change. settling_time: s until it stays within
    2% of the settled change around the settled value (NaN if it never does).
    steady_state_error: m, the offset of the settled position from the command. settled: the
    settled change as a fraction of the commanded step (1: it moved as far as asked). damping_ratio and
    natural_frequency (rad/s): of the second-order model (with its own gain) fitted to the
    response. A response that does not move (settled below MIN_SETTLED of the step) has NaN
    times, overshoot and fit."""

    rise_time: float
    overshoot: float
    settling_time: float
    steady_state_error: float
    damping_ratio: float
    natural_frequency: float
    settled: float = 1.0

    def as_dict(self) -> dict:
        return asdict(self)


def second_order_step(t: np.ndarray, wn: float, zeta: float) -> np.ndarray:
    """Unit step response of wn^2 / (s^2 + 2 zeta wn s + wn^2) at times t (s)."""
    if abs(zeta - 1.0) < 1e-6:
        return 1.0 - (1.0 + wn * t) * np.exp(-wn * t)
    root = np.sqrt(complex(zeta * zeta - 1.0))
    s1, s2 = wn * (-zeta + root), wn * (-zeta - root)
    return np.real(1.0 - (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s2 - s1))


def step_progress(positions: np.ndarray, start, target) -> np.ndarray:
    """(N,) the response `positions` (N, 3) m as a fraction of the step from `start` to
    `target` (m): its projection on the step direction, 0 at the start, 1 at the target."""
    start, target = np.asarray(start, float), np.asarray(target, float)
    step = target - start
    return (positions - start) @ step / (step @ step)


def first_reaching(t: np.ndarray, progress: np.ndarray, level: float) -> float:
    """The first time (s, from `t`) at which `progress` reaches `level`; NaN if it never does."""
    hit = progress >= level
    return float(t[np.argmax(hit)]) if hit.any() else math.nan


def step_metrics(t: np.ndarray, positions: np.ndarray, start, target) -> StepMetrics:
    """Metrics of the response `positions` (N, 3) at times `t` (N,) s from the step, commanded
    from `start` to `target` (m), measured from its first sample to its settled value (the mean
    of its last SETTLED_TAIL of samples), along the step direction."""
    target = np.asarray(target, float)
    progress = step_progress(positions, start, target)
    tail = max(1, int(round(SETTLED_TAIL * len(t))))
    settled = float(progress[-tail:].mean() - progress[0])
    error = float(np.linalg.norm(positions[-tail:].mean(axis=0) - target))
    if not abs(settled) >= MIN_SETTLED:  # it did not move (or NaN): nothing to time
        return StepMetrics(math.nan, math.nan, math.nan, error, math.nan, math.nan, settled)
    response = (progress - progress[0]) / settled  # 0 where it starts, 1 where it settles
    t10, t90 = first_reaching(t, response, 0.1), first_reaching(t, response, 0.9)
    outside = np.nonzero(np.abs(response - 1.0) > SETTLING_BAND)[0]
    if len(outside) == 0:
        settling = 0.0
    elif outside[-1] + 1 < len(t):
        settling = float(t[outside[-1] + 1])
    else:
        settling = math.nan
    fit = least_squares(lambda p: p[2] * second_order_step(t, p[0], p[1]) - response, x0=[2.0, 0.8, 1.0],
                        bounds=([1e-3, 0.05, 0.5], [1e3, 20.0, 2.0]))
    return StepMetrics(
        rise_time=float(t90 - t10),
        overshoot=float(max(response.max() - 1.0, 0.0)),
        settling_time=settling,
        steady_state_error=error,
        damping_ratio=float(fit.x[1]),
        natural_frequency=float(fit.x[0]),
        settled=settled,
    )


def waypoint_response(points, dwell: float = 5.0, config: SimConfig = SimConfig(), controller=None,
                      profile=None):
    """Hover at points[0], then hold each next point for `dwell` s with `controller` (see
    Simulator; None: the built-in se3). Returns the Flight (it
    reaches the goal only if settled at the last point when its dwell ends) and one
    StepMetrics per step (len(points) - 1). `profile`: as quadsim.fly takes it."""
    config = replace(config, settle_time=0.0)  # measured within the dwells, judged at their end
    points = [tuple(float(c) for c in p) for p in points]
    world = open_world(center=np.mean(points, axis=0),
                       half_size=10.0 + float(np.ptp(np.asarray(points), axis=0).max()))
    flight = Simulator(world, config, controller, as_profile(profile)).run(Setpoints(tuple(points), dwell),
                                                                          stop_at_goal=False)
    log, metrics = flight.log, []
    for i in range(1, len(points)):
        window = (log.time >= i * dwell) & (log.time < (i + 1) * dwell)
        if not np.any(window):
            break
        metrics.append(step_metrics(log.time[window] - i * dwell, log.position[window],
                                    points[i - 1], points[i]))
    return flight, metrics


def step_response(axis: str = "z", size: float = 0.5, duration: float = 5.0,
                  config: SimConfig = SimConfig(), controller=None, profile=None):
    """A `size` (m) step along `axis` from hover at HOVER_POINT; returns (Flight, StepMetrics)."""
    start = np.array(HOVER_POINT)
    target = start.copy()
    target[AXES[axis]] += size
    flight, metrics = waypoint_response([start, target], duration, config, controller, profile)
    return flight, metrics[0]
