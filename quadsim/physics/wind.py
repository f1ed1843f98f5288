"""Wind over a flight: steady + discrete gusts + Dryden turbulence, sampled once before the loop.

The time series (N, 3) is drawn from the flight's generator in one go, so the loop only reads
row k (and checks the zones, boxes outside which the air is still).

Dryden turbulence (MIL-F-8785C; also RotorPy's DrydenWind): the longitudinal component u has
the spectrum of H_u(s) = 1 / (1 + T_u s), the lateral and vertical ones of
H(s) = (1 + sqrt(3) T s) / (1 + T s)^2, with T = L / V (length scale over the airspeed at which
the frozen field passes). Each filter is sampled exactly: its stationary covariance P solves
A P + P A^T + B B^T = 0, the discrete step is x' = e^{A dt} x + n with n ~ N(0, P - Ad P Ad^T),
and the output is scaled so that its variance is sigma^2 whatever the spectral convention. The u
axis points along the steady wind (world x when there is none), w is vertical.

Gusts: Poisson arrivals at `rate` a second; each is a 1-cosine pulse (the discrete-gust shape
of MIL-F-8785C), peak `speed`, `duration` long, in a uniformly random horizontal direction.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy.linalg import expm, solve_continuous_lyapunov

from quadsim.limits import MAX_STEPS, MAX_WIND_ZONES, check_count
from quadsim.profiles.schema import Dryden, Gusts, Wind

BURN_IN = 12.0  # correlation times of turbulence drawn and dropped before the flight starts


def check_wind_cost(wind: Wind, n: int, dt: float) -> None:
    """LimitError, naming the profile key, when drawing `wind` for n steps of dt seconds would
    take more than MAX_STEPS turbulence samples an axis (its burn-in, BURN_IN correlation times
    L / V, included), or when it blows in more than MAX_WIND_ZONES zones (each looked up every
    step): estimated before anything is drawn. Gusts need no check: the profile bounds their
    rate, so a flight of MAX_FLIGHT_TIME draws a few thousand at most."""
    check_count(len(wind.zones), MAX_WIND_ZONES, "profile wind.zones", "zones", "MAX_WIND_ZONES")
    if wind.dryden.active:
        airspeed = _airspeed(wind.dryden, wind.steady)
        for axis, (sigma, scale) in zip("uvw", zip(wind.dryden.intensity, wind.dryden.length_scale)):
            if sigma:
                check_count(n + _burn_in(scale, airspeed, dt), MAX_STEPS,
                            f"profile wind.dryden: a correlation time L_{axis} / V = {scale:g} m / {airspeed:g} m/s "
                            f"at {1 / dt:g} Hz", "turbulence samples", "MAX_STEPS")


def _airspeed(d: Dryden, steady) -> float:
    """m/s, the speed the frozen turbulence field passes at."""
    return d.airspeed if d.airspeed is not None else max(math.sqrt(sum(s * s for s in steady)), 1.0)


def _burn_in(length_scale: float, airspeed: float, dt: float) -> float:
    """Samples of a Dryden axis drawn and dropped before the flight: BURN_IN correlation times."""
    return math.ceil(BURN_IN * length_scale / airspeed / dt)


def wind_series(wind: Wind, n: int, dt: float, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) world-frame wind (m/s) at t = k dt, k = 0..n-1 (zones not applied); refused first
    when it would cost too much (check_wind_cost)."""
    check_wind_cost(wind, n, dt)
    out = np.empty((n, 3))
    out[:] = wind.steady
    if wind.gusts.active:
        out += gust_series(wind.gusts, n, dt, rng)
    if wind.dryden.active:
        out += dryden_series(wind.dryden, wind.steady, n, dt, rng)
    return out


def gust_series(g: Gusts, n: int, dt: float, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) sum of 1-cosine gusts arriving as a Poisson process."""
    t = np.arange(n) * dt
    out = np.zeros((n, 3))
    start = rng.exponential(1.0 / g.rate)
    while start < n * dt:
        heading = rng.uniform(0.0, 2.0 * math.pi)
        k0, k1 = int(math.ceil(start / dt)), min(n, int(math.ceil((start + g.duration) / dt)))
        shape = 0.5 * g.speed * (1.0 - np.cos(2.0 * math.pi * (t[k0:k1] - start) / g.duration))
        out[k0:k1, 0] += shape * math.cos(heading)
        out[k0:k1, 1] += shape * math.sin(heading)
        start += rng.exponential(1.0 / g.rate)
    return out


def dryden_filters(length_scale: float, airspeed: float, lateral: bool):
    """(A, P, C) of the Dryden shaping filter for one axis: dx/dt = A x + B n (n unit white
    noise), y = C x, with P the stationary covariance of x and C scaled to unit variance of y."""
    T = length_scale / airspeed
    if lateral:  # (1 + sqrt(3) T s) / (T s + 1)^2 in controllable canonical form
        A = np.array([[0.0, 1.0], [-1.0 / T**2, -2.0 / T]])
        B = np.array([[0.0], [1.0]])
        C = np.array([1.0 / T**2, math.sqrt(3.0) / T])
    else:  # 1 / (T s + 1)
        A, B, C = np.array([[-1.0 / T]]), np.array([[1.0]]), np.array([1.0 / T])
    P = solve_continuous_lyapunov(A, -B @ B.T)
    return A, P, C / math.sqrt(C @ P @ C)


def dryden_series(d: Dryden, steady, n: int, dt: float, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) world-frame Dryden turbulence. Each axis is the exact discretisation of its filter
    run as a linear recursion (lfilter) over a burn-in of BURN_IN correlation times, which leaves
    it stationary to e^-BURN_IN."""
    from scipy.signal import lfilter  # ~0.4 s to import: only a Dryden profile pays it

    airspeed = _airspeed(d, steady)
    heading = math.atan2(steady[1], steady[0]) if steady[0] or steady[1] else 0.0
    uvw = np.zeros((n, 3))
    for axis, (sigma, scale) in enumerate(zip(d.intensity, d.length_scale)):
        if sigma == 0:
            continue
        noise_sqrt, numerators, denominator = _dryden_recursion(scale, airspeed, axis > 0, dt)
        burn = _burn_in(scale, airspeed, dt)
        noise = rng.standard_normal((burn + n, len(noise_sqrt))) @ noise_sqrt.T  # x_{k+1} = Ad x_k + noise_k
        y = np.zeros(burn + n)
        for i, num in enumerate(numerators):
            y += lfilter(num, denominator, noise[:, i])
        uvw[:, axis] = sigma * y[burn:]
    c, s = math.cos(heading), math.sin(heading)
    return np.column_stack([c * uvw[:, 0] - s * uvw[:, 1], s * uvw[:, 0] + c * uvw[:, 1], uvw[:, 2]])


@functools.lru_cache(maxsize=32)
def _dryden_recursion(length_scale: float, airspeed: float, lateral: bool, dt: float):
    """(noise square root, per-state numerators, denominator) of one axis' exact discretisation,
    kept: every flight of a profile (a sweep, a benchmark) asks for the same ones."""
    A, P, C = dryden_filters(length_scale, airspeed, lateral)
    Ad = expm(A * dt)
    return _sqrtm(P - Ad @ P @ Ad.T), _numerators(Ad, C), _denominator(Ad)


def _denominator(Ad: np.ndarray) -> list[float]:
    """det(I - Ad z^-1) as coefficients of z^0, z^-1, ... (one or two states)."""
    if len(Ad) == 1:
        return [1.0, -Ad[0, 0]]
    return [1.0, -np.trace(Ad), np.linalg.det(Ad)]


def _numerators(Ad: np.ndarray, C: np.ndarray) -> list[list[float]]:
    """Per state i, the numerator of y from noise_i (entering x_i one step later): C adj(zI - Ad) e_i z^-order."""
    if len(Ad) == 1:
        return [[0.0, C[0]]]
    (a11, a12), (a21, a22) = Ad
    c0, c1 = C
    return [[0.0, c0, -c0 * a22 + c1 * a21], [0.0, c1, c0 * a12 - c1 * a11]]


def _sqrtm(cov: np.ndarray) -> np.ndarray:
    """A square root S (S S^T = cov) of a covariance that rounding may leave a hair indefinite."""
    vals, vecs = np.linalg.eigh(cov)
    return vecs * np.sqrt(np.clip(vals, 0.0, None))


def in_zones(zones, x: float, y: float, z: float) -> bool:
    """True when no zones are given, or (x, y, z) lies in one of the boxes."""
    if not zones:
        return True
    for xlo, xhi, ylo, yhi, zlo, zhi in zones:
        if xlo <= x <= xhi and ylo <= y <= yhi and zlo <= z <= zhi:
            return True
    return False
