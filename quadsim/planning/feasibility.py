"""Can the vehicle fly this trajectory? Rotor thrusts, tilt and body rates from differential flatness.

A quadrotor is differentially flat in position and yaw (Mellinger & Kumar, ICRA 2011): the
acceleration fixes the thrust direction z_B = (a + g e3) / |a + g e3| and the collective thrust
m |a + g e3|; the jerk fixes the body rates and the snap the angular acceleration, hence the
moments M = J dw/dt + w x J w. The rotor thrusts are the allocation matrix (read from the
compiled model) inverted on [u1, M]. The body frame is the controller's: y_B = z_B x x_C
normalised, x_C = [cos psi, sin psi, 0], x_B = y_B x z_B; yaw acceleration is taken as zero
(the planners hold yaw constant).

A trajectory is feasible when, at samples every piece, every rotor stays between its floor and
ceiling (fractions of its limit: the ceiling below 1 leaves the attitude loop room to correct
errors, the floor above 0 keeps the vehicle steerable while it pulls down), and the tilt,
body-rate norm and speed stay within their limits. Each constraint's utilisation is 0 at hover and 1 at
its limit, so a trajectory is feasible when the largest is <= 1. Retiming by a factor k
divides velocity by k, acceleration by k^2, jerk by k^3 and snap by k^4 along the same curve, which is how
`global_time_scale` finds the smallest uniform slow-down that makes a trajectory feasible.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from functools import cached_property

import mujoco
import numpy as np

from quadsim.planning.polynomial import PiecewisePolynomial
from quadsim.planning.trajectory import FlatOutputs
from quadsim.world.scene import VEHICLE_XML
from quadsim.world.vehicle import Vehicle, vehicle_from_model

CONSTRAINTS = ("rotor_max", "rotor_min", "tilt", "body_rate", "speed")
SAMPLES_PER_PIECE = 48
_OTHER_RATE = 500.0  # Hz, samples of a trajectory that is not piecewise polynomial
_SCALE_STEPS = 12
_MAX_SCALE = 1e6  # a slow-down beyond this means the limits cannot be met even near hover


@dataclass(frozen=True)
class FeasibilityLimits:
    """rotor_max_fraction, rotor_min_fraction: each rotor's ceiling and floor, fractions of its
    thrust limit. max_tilt: rad between body z and world z. max_body_rate: rad/s, norm of w.
    max_speed: m/s, norm of the velocity (none by default: a controller that caps its velocity
    setpoint declares it, quadsim.control.protocol). The default ceiling (0.85) keeps 15% of
    every rotor for the attitude loop to correct errors with (the controller itself caps
    collective demand at 0.9); the floor (0.1) keeps a tenth."""

    rotor_max_fraction: float = 0.85
    rotor_min_fraction: float = 0.1
    max_tilt: float = math.radians(60.0)
    max_body_rate: float = 20.0
    max_speed: float = math.inf

    def __post_init__(self):
        if not 0 <= self.rotor_min_fraction < self.rotor_max_fraction <= 1:
            raise ValueError("FeasibilityLimits needs 0 <= rotor_min_fraction < rotor_max_fraction <= 1, "
                             f"got {self.rotor_min_fraction} and {self.rotor_max_fraction}")
        if not (0 < self.max_tilt < math.pi and self.max_body_rate > 0 and self.max_speed > 0):
            raise ValueError("FeasibilityLimits.max_tilt must be in (0, pi) rad, max_body_rate > 0 rad/s "
                             "and max_speed > 0 m/s")

    def declared(self) -> dict[str, float]:
        """The limits that differ from the defaults (SI: rad, rad/s, m/s), by field name."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if getattr(self, f.name) != f.default}

    def describe(self) -> str:
        """The declared limits in words: 'max_tilt 15 deg, max_speed 1 m/s' ('' for the defaults)."""
        units = {"max_tilt": (180.0 / math.pi, " deg"), "max_body_rate": (1.0, " rad/s"), "max_speed": (1.0, " m/s")}
        parts = []
        for name, value in self.declared().items():
            factor, unit = units.get(name, (1.0, ""))
            parts.append(f"{name} {value * factor:.3g}{unit}")
        return ", ".join(parts)

    def tightened(self, other: "FeasibilityLimits | None") -> "FeasibilityLimits":
        """These limits with each that `other` declares (sets away from its default: a
        controller's) taken where it is stricter; None: these."""
        if other is None:
            return self
        changes = {}
        for name, value in other.declared().items():
            stricter = max if name == "rotor_min_fraction" else min
            changes[name] = stricter(getattr(self, name), value)
        return dataclasses.replace(self, **changes)


DEFAULT_LIMITS = FeasibilityLimits()
# The fast planner's: a tenth of every rotor left for the attitude loop (what the controller's own
# collective cap leaves), and tilt to 70 degrees. Flown on every shipped map with mm tracking errors.
FAST_LIMITS = FeasibilityLimits(rotor_max_fraction=0.9, max_tilt=math.radians(70.0))


@dataclass(frozen=True, eq=False)
class FlatState:
    """What flying the flat outputs at N samples takes. collective: (N,) N. rotor_thrusts: (N, r) N.
    tilt: (N,) rad. body_rates: (N, 3) rad/s, body frame. angular_acceleration: (N, 3) rad/s^2.
    moments: (N, 3) N m, body frame. rotation: (N, 3, 3) world_from_body."""

    collective: np.ndarray
    rotor_thrusts: np.ndarray
    tilt: np.ndarray
    body_rates: np.ndarray
    angular_acceleration: np.ndarray
    moments: np.ndarray
    rotation: np.ndarray


@dataclass(frozen=True, eq=False)
class _Samples:
    flat: FlatOutputs  # at scale 1
    piece: np.ndarray  # (N,) piece of each sample
    pieces: int


@dataclass(frozen=True, eq=False)
class Feasibility:
    """utilisation: the largest, over samples and constraints (feasible when <= 1). binding: the
    constraint that reaches it (one of CONSTRAINTS). peaks: the largest rotor thrust (N), the
    smallest (N), the largest rotor thrust as a fraction of its limit, the largest tilt (rad) and
    body-rate norm (rad/s) and speed (m/s). piece_utilisation: (m,) the largest per piece. The searches read only
    `utilisation` of most evaluations, so the rest is computed when asked for."""

    utilisation: float
    samples: _Samples
    util: np.ndarray  # (N, constraints)
    state: FlatState
    speed: np.ndarray  # (N,) m/s
    thrust_max: np.ndarray

    @property
    def feasible(self) -> bool:
        return self.utilisation <= 1.0

    @cached_property
    def binding(self) -> str:
        return CONSTRAINTS[int(np.argmax(self.util)) % len(CONSTRAINTS)]

    @cached_property
    def peaks(self) -> dict[str, float]:
        thrusts = self.state.rotor_thrusts
        return {"rotor_thrust": float(thrusts.max()), "rotor_thrust_min": float(thrusts.min()),
                "rotor_fraction": float(np.max(thrusts / self.thrust_max)),
                "tilt": float(self.state.tilt.max()),
                "body_rate": float(np.linalg.norm(self.state.body_rates, axis=1).max()),
                "speed": float(self.speed.max())}

    @cached_property
    def piece_utilisation(self) -> np.ndarray:
        per_piece = np.full(self.samples.pieces, -np.inf)
        np.maximum.at(per_piece, self.samples.piece, self.util.max(axis=1))
        return per_piece

    def as_dict(self) -> dict:
        return {"feasible": self.feasible, "utilisation": self.utilisation, "binding": self.binding,
                **{f"peak_{k}": v for k, v in self.peaks.items()}}


@functools.cache
def default_vehicle() -> Vehicle:
    """The Crazyflie as the shipped model defines it (compiled once)."""
    return vehicle_from_model(mujoco.MjModel.from_xml_path(str(VEHICLE_XML)))


def flat_state(flat: FlatOutputs, vehicle: Vehicle) -> FlatState:
    """Collective thrust, rotor thrusts, tilt, body rates and angular acceleration from the flat
    outputs (position derivatives to snap, yaw and yaw rate), vectorised over the N samples."""
    f = flat.acceleration + np.array([0.0, 0.0, vehicle.gravity])  # specific thrust, m/s^2
    fn = np.maximum(np.linalg.norm(f, axis=1), 1e-9)[:, None]
    j, s = flat.jerk, flat.snap
    z = f / fn
    zj = _dot(z, j)
    zd = (j - zj * z) / fn
    zdd = (s - (_dot(zd, j) + _dot(z, s)) * z - zj * zd) / fn - zd * zj / fn
    c, sn, rate = np.cos(flat.yaw), np.sin(flat.yaw), flat.yaw_rate
    zero = np.zeros_like(c)
    xc = np.stack([c, sn, zero], axis=1)
    n = _cross(z, xc)
    nd = _cross(zd, xc)
    ndd = _cross(zdd, xc)
    if np.any(rate):  # the yaw terms (the planners hold yaw constant, so usually skipped)
        xcd = rate[:, None] * np.stack([-sn, c, zero], axis=1)
        xcdd = -(rate ** 2)[:, None] * xc
        nd = nd + _cross(z, xcd)
        ndd = ndd + 2 * _cross(zd, xcd) + _cross(z, xcdd)
    nn = np.linalg.norm(n, axis=1)[:, None]
    y = n / nn
    q = nd - _dot(y, nd) * y
    yd = q / nn
    qd = ndd - (_dot(yd, nd) + _dot(y, ndd)) * y - _dot(y, nd) * yd
    ydd = qd / nn - q * _dot(y, nd) / nn ** 2
    x = _cross(y, z)
    xd = _cross(yd, z) + _cross(y, zd)
    xdd = _cross(ydd, z) + 2 * _cross(yd, zd) + _cross(y, zdd)
    # w^ = R^T dR/dt with R = [x y z]: w = (z . y', x . z', y . x'); alpha is its derivative.
    w = np.concatenate([_dot(z, yd), _dot(x, zd), _dot(y, xd)], axis=1)
    alpha = np.concatenate([_dot(zd, yd) + _dot(z, ydd), _dot(xd, zd) + _dot(x, zdd),
                            _dot(yd, xd) + _dot(y, xdd)], axis=1)
    inertia = vehicle.inertia
    moments = alpha * inertia + _cross(w, w * inertia)
    collective = vehicle.mass * fn[:, 0]
    wrench = np.concatenate([collective[:, None], moments], axis=1)
    thrusts = wrench @ _thrusts_from_wrench(vehicle)
    return FlatState(collective=collective, rotor_thrusts=thrusts, tilt=np.arccos(np.clip(z[:, 2], -1, 1)),
                     body_rates=w, angular_acceleration=alpha, moments=moments,
                     rotation=np.stack([x, y, z], axis=2))


def assess(trajectory, vehicle: Vehicle | None = None,
           limits: FeasibilityLimits = DEFAULT_LIMITS, scale: float = 1.0) -> Feasibility:
    """Feasibility of `trajectory` (a PiecewisePolynomial, or any Trajectory) retimed by `scale`
    (every duration times it; 1: as it is), from SAMPLES_PER_PIECE samples a piece, ends included."""
    return _assess_samples(_piece_samples(trajectory), vehicle or default_vehicle(), limits, scale)


def global_time_scale(trajectory: PiecewisePolynomial, vehicle: Vehicle | None = None,
                      limits: FeasibilityLimits = DEFAULT_LIMITS, tolerance: float = 1e-3,
                      lowest: float = 1.0) -> float:
    """`time_scale_and_feasibility`'s factor alone."""
    return time_scale_and_feasibility(trajectory, vehicle, limits, tolerance, lowest)[0]


def time_scale_and_feasibility(trajectory: PiecewisePolynomial, vehicle: Vehicle | None = None,
                               limits: FeasibilityLimits = DEFAULT_LIMITS, tolerance: float = 1e-3,
                               lowest: float = 1.0) -> tuple[float, Feasibility]:
    """(k, the Feasibility of the trajectory retimed by k): the smallest factor k >= `lowest` (to about `tolerance`, relative) such that the trajectory
    with every duration times k is feasible: with lowest = 1 the least slow-down, below 1 also how
    much faster a feasible trajectory could fly. Raises ValueError when no k up to 1e6 is feasible
    (limits that even hovering breaks).

    Utilisation falls as a power of k (k^-2 where acceleration binds, up to k^-4 where snap
    does), so a secant step on log u against log k converges in a few evaluations; a final bump
    by `tolerance` at a time makes sure the result is feasible."""
    vehicle = vehicle or default_vehicle()
    samples = _piece_samples(trajectory)

    def at(k: float) -> tuple[float, Feasibility]:
        return k, _assess_samples(samples, vehicle, limits, k)

    target = 1 - tolerance / 4  # aim just inside, so the bump rarely runs
    k, f = at(1.0)
    power = 2.0  # -d log u / d log k, re-estimated after each step
    for _ in range(_SCALE_STEPS):
        u = f.utilisation
        if u <= 0 or (k <= lowest and u <= 1):
            return (k, f) if k == lowest else at(lowest)
        if target - tolerance / 2 <= u <= 1:
            break
        k_new, f_new = at(min(max(k * (u / target) ** (1 / power), lowest), _MAX_SCALE))
        if f_new.utilisation > 0 and u > 0 and k_new != k:
            power = float(np.clip(-math.log(f_new.utilisation / u) / math.log(k_new / k), 0.5, 8.0))
        k, f = k_new, f_new
    while not f.feasible:
        if k >= _MAX_SCALE:
            raise ValueError("no slow-down makes the trajectory feasible: the limits exclude hover")
        k, f = at(k * (1 + tolerance))
    return k, f


def _piece_samples(trajectory) -> _Samples:
    """SAMPLES_PER_PIECE a piece; any other Trajectory, one piece sampled at _OTHER_RATE."""
    if not isinstance(trajectory, PiecewisePolynomial):
        t = np.linspace(0.0, trajectory.duration, max(int(trajectory.duration * _OTHER_RATE), 2) + 1)
        return _Samples(trajectory.sample(t), np.zeros(len(t), dtype=np.int64), 1)
    u = np.linspace(0.0, 1.0, SAMPLES_PER_PIECE)
    t = (trajectory.breaks[:-1, None] + trajectory.durations[:, None] * u).ravel()
    return _Samples(trajectory.sample(t), np.repeat(np.arange(trajectory.pieces), SAMPLES_PER_PIECE),
                    trajectory.pieces)


def _assess_samples(samples: _Samples, vehicle: Vehicle, limits: FeasibilityLimits, scale: float) -> Feasibility:
    f = samples.flat
    if scale != 1.0:
        f = FlatOutputs(f.position, f.velocity / scale, f.acceleration / scale ** 2, f.jerk / scale ** 3,
                        f.snap / scale ** 4, f.yaw, f.yaw_rate / scale)
    state = flat_state(f, vehicle)
    hover = vehicle.hover_thrust
    ceiling = limits.rotor_max_fraction * vehicle.thrust_max
    floor = limits.rotor_min_fraction * vehicle.thrust_max
    thrusts = state.rotor_thrusts
    speed = np.linalg.norm(f.velocity, axis=1)
    util = np.stack([np.max((thrusts - hover) / (ceiling - hover), axis=1),
                     np.max((hover - thrusts) / (hover - floor), axis=1),
                     state.tilt / limits.max_tilt,
                     np.linalg.norm(state.body_rates, axis=1) / limits.max_body_rate,
                     speed / limits.max_speed], axis=1)
    util = np.where(np.isfinite(util), util, np.inf)  # (N, constraints)
    return Feasibility(float(util.max()), samples, util, state, speed, vehicle.thrust_max)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of (N, 3) arrays (np.cross costs ~10x more at these sizes)."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


@functools.lru_cache(maxsize=8)
def _thrusts_from_wrench(vehicle: Vehicle) -> np.ndarray:
    """(4, r): rotor thrusts = wrench @ this, the allocation matrix's (pseudo-)inverse, transposed."""
    return np.linalg.pinv(vehicle.allocation_matrix()).T


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, 1) row-wise dot products of (N, 3) arrays."""
    return np.einsum("ij,ij->i", a, b)[:, None]
