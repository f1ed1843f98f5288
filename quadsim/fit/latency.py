"""The mocap frames a log holds, measured: their latency, noise, rate and lost frames.

Against the true state (a recording): a frame arriving at row k is the position of row k - D
plus noise, so D is the delay that leaves the smallest residual, and the residual is the noise
(quadsim's latency is whole control steps, so D is exact). Against an accelerometer (a
cfclient log): the mocap position's second difference, shifted by L, matches the specific force
turned to the world less gravity (lag-free onboard), so L is the shift that fits best; the pose a
log holds is the last frame received, which adds half a frame of hold on average, taken off.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import butter, savgol_coeffs, savgol_filter, sosfiltfilt
from scipy.spatial.transform import Rotation

from quadsim.fit.data import FlightData
from quadsim.fit.estimates import Estimate

MAX_LATENCY = 0.1  # s searched
MIN_FRAMES = 20
MIN_CONTRAST = 1.5  # the best delay's residual must beat its neighbours' by this factor: the vehicle moved
BAND = (0.5, 4.0)  # Hz: the manoeuvres' frequencies, where both the mocap and the integrated accelerometer are good
GRAVITY = 9.81  # m/s^2, the accelerometer's g
NOISE_WINDOW, NOISE_ORDER = 9, 3  # the local cubic the noise is measured against (cfclient logs)


def frames_against_truth(data: FlightData) -> dict[str, Estimate]:
    """mocap.latency, mocap.position_noise, mocap.rate and mocap.dropout of a recording's frames."""
    h = data.period
    m = data.mocap_position
    seen = np.isfinite(m).all(axis=1)
    new = seen.copy()
    new[1:] &= ~seen[:-1] | np.any(m[1:] != m[:-1], axis=1)
    arrivals = np.nonzero(new)[0]
    out: dict[str, Estimate] = {}
    if len(arrivals) < MIN_FRAMES:
        reason = f"not identified: {len(arrivals)} mocap frames; needs at least {MIN_FRAMES}"
        return {k: Estimate(k, None, None, False, reason) for k in ("mocap.latency", "mocap.position_noise")}
    delays = np.arange(0, min(int(MAX_LATENCY / h), arrivals[0]) + 1)
    scores = np.array([np.mean((m[arrivals] - data.position[arrivals - d]) ** 2) for d in delays])
    best = int(np.argmin(scores))
    neighbours = [scores[i] for i in (best - 1, best + 1) if 0 <= i < len(scores)]
    moved = bool(neighbours) and min(neighbours) > MIN_CONTRAST * scores[best]
    where = f"{len(arrivals)} mocap frames against the true position"
    out["mocap.latency"] = Estimate("mocap.latency", float(delays[best] * h), h / math.sqrt(12), moved,
                                    f"{where}: the frames are the positions of {delays[best]} control steps before "
                                    "they arrive" + ("" if moved else "; not identified: the vehicle barely moves"))
    noise = math.sqrt(scores[best])
    out["mocap.position_noise"] = Estimate("mocap.position_noise", noise, noise / math.sqrt(6 * len(arrivals)), True,
                                           f"{where}: the residual at that delay, RMS of each axis")
    gaps = np.diff(arrivals)
    interval = int(np.median(gaps))
    if interval > 1 or not data.steps:
        rate = 1.0 / (interval * h)
        out["mocap.rate"] = Estimate("mocap.rate", rate, 0.0, interval > 1,
                                     f"{where}: a frame every {interval} rows" if interval > 1 else
                                     "not identified: a frame every logged row (the rate is at least the log's)")
    else:
        out["mocap.rate"] = Estimate("mocap.rate", None, 0.0, True, f"{where}: a frame every control step")
    expected = (arrivals[-1] - arrivals[0]) / interval + 1
    lost = max(0.0, 1.0 - len(arrivals) / expected)
    out["mocap.dropout"] = Estimate("mocap.dropout", lost, math.sqrt(max(lost * (1 - lost), 1e-12) / expected), True,
                                    f"{where}: {len(arrivals)} frames of the {expected:.0f} a frame every "
                                    f"{interval * h * 1e3:g} ms brings")
    return out


def frames_against_accelerometer(data: FlightData, frame_rate: float | None) -> dict[str, Estimate]:
    """mocap.latency and mocap.position_noise of a log's mocap pose (locSrv), against its
    accelerometer (acc): the position the accelerometer's world acceleration integrates to and the
    mocap position, both band-passed to the manoeuvres' frequencies (which takes the integration's
    drift and the accelerometer's bias away), agree when the mocap is moved back by its age.
    frame_rate: Hz of the mocap frames (None: the log's rate), for the hold."""
    h = data.period
    t, m = data.time, data.mocap_position
    ok = np.isfinite(m).all(axis=1) & data.covered
    world = Rotation.from_quat(data.attitude[:, [1, 2, 3, 0]]).apply(data.specific_force) - [0.0, 0.0, GRAVITY]
    velocity = np.concatenate([[np.zeros(3)], np.cumsum(0.5 * (world[1:] + world[:-1]) * h, axis=0)])
    integrated = np.concatenate([[np.zeros(3)], np.cumsum(0.5 * (velocity[1:] + velocity[:-1]) * h, axis=0)])
    sos = butter(2, [BAND[0] / (0.5 / h), min(BAND[1], 0.3 / h) / (0.5 / h)], btype="band", output="sos")
    reference = sosfiltfilt(sos, integrated, axis=0)
    edge = int(round(0.6 / BAND[0] / h))  # the band-pass settles
    rows = np.nonzero(ok)[0]
    rows = rows[(rows > edge) & (rows < len(t) - edge)]
    if len(rows) < MIN_FRAMES:
        reason = f"not identified: {len(rows) * h:.1f} s of mocap and accelerometer; needs {2 * edge * h:.0f} s more"
        return {k: Estimate(k, None, None, False, reason) for k in ("mocap.latency", "mocap.position_noise")}

    def residual(x):
        shifted = np.column_stack([np.interp(t + x[0], t[ok], m[ok, i]) for i in range(3)])
        return (sosfiltfilt(sos, shifted, axis=0) - reference)[rows].reshape(-1)

    grid = np.arange(-0.02, MAX_LATENCY, h / 4)
    start = grid[int(np.argmin([np.sum(residual([g]) ** 2) for g in grid]))]
    fit = least_squares(residual, [start], bounds=([-0.05], [MAX_LATENCY + 0.05]), diff_step=1e-3)
    inflation = (1.0 / h) / (2 * min(BAND[1], 0.3 / h))
    s2 = float(np.sum(fit.fun ** 2)) / max(len(fit.fun) - 1, 1)
    sigma = math.sqrt(s2 * inflation / max(float((fit.jac.T @ fit.jac)[0, 0]), 1e-30))
    frame = 1.0 / (frame_rate or 1.0 / h)
    age = float(fit.x[0])
    latency = max(age - 0.5 * frame, 0.0)
    where = (f"the mocap pose (locSrv) against the accelerometer over {len(rows) * h:.1f} s: it is {age * 1e3:.1f} ms "
             f"old when logged, less half a frame of hold ({0.5 * frame * 1e3:.1f} ms)")
    spread = math.sqrt(sigma ** 2 + frame ** 2 / 12)  # the log's phase against the frames is unknown
    out = {"mocap.latency": Estimate("mocap.latency", latency, spread, sigma < 0.003, where)}
    t_raw, m_raw = data.mocap_samples if data.mocap_samples is not None else (t[ok], m[ok])
    inside = (t_raw > t[rows[0]]) & (t_raw < t[rows[-1]])
    centre = savgol_coeffs(NOISE_WINDOW, NOISE_ORDER)[NOISE_WINDOW // 2]
    smooth = savgol_filter(m_raw[inside], NOISE_WINDOW, NOISE_ORDER, axis=0)
    noise = float(np.sqrt(np.mean((m_raw[inside] - smooth) ** 2) / (1.0 - centre)))
    out["mocap.position_noise"] = Estimate(
        "mocap.position_noise", noise, noise / math.sqrt(6 * len(rows)), True,
        f"the mocap pose's scatter about a local cubic ({NOISE_WINDOW} rows), RMS of each axis")
    return out
