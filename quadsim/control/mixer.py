"""Wrench -> rotor thrusts through the inverse allocation matrix, with prioritised saturation.

When the rotors cannot deliver the whole wrench, collective thrust comes first (clamped to
what four rotors give), then the roll/pitch moment (scaled down along its own direction),
then yaw (scaled down with what is left): losing yaw authority is harmless, losing
attitude is a crash. Plain floats that CPython and numba both run: this is per step.
"""

from __future__ import annotations

import numpy as np

from quadsim.control.layout import MIXER_CONSTANTS, pack
from quadsim.world.vehicle import Vehicle


def _room(s, base, delta, lo, hi):
    """min(s, largest t with lo <= base + t * delta <= hi)."""
    if delta > 0.0:
        return min(s, (hi - base) / delta)
    if delta < 0.0:
        return min(s, (lo - base) / delta)
    return s


def _headroom(b1, b2, b3, b4, d1, d2, d3, d4, lo, hi):
    """Largest s in [0, 1] with lo <= b_i + s * d_i <= hi for every rotor i."""
    s = _room(_room(_room(_room(1.0, b1, d1, lo, hi), b2, d2, lo, hi), b3, d3, lo, hi), b4, d4, lo, hi)
    return max(s, 0.0)


def mix(mc, u1, mx, my, mz):
    """Rotor thrusts (N) for the wrench (u1 N; Mx, My, Mz N m). mc: mixer_constants(...)."""
    (a0, a1, a2, a3, b0, b1, b2, b3, c0, c1, c2, c3, d0, d1, d2, d3, lo, hi, u1_min, u1_max) = mc
    f1 = a0 * u1 + a1 * mx + a2 * my + a3 * mz
    f2 = b0 * u1 + b1 * mx + b2 * my + b3 * mz
    f3 = c0 * u1 + c1 * mx + c2 * my + c3 * mz
    f4 = d0 * u1 + d1 * mx + d2 * my + d3 * mz
    if (lo <= f1 <= hi) and (lo <= f2 <= hi) and (lo <= f3 <= hi) and (lo <= f4 <= hi):
        return f1, f2, f3, f4
    # Saturated: thrust, then roll/pitch, then yaw.
    u1 = min(max(u1, u1_min), u1_max)
    t1, t2, t3, t4 = a0 * u1, b0 * u1, c0 * u1, d0 * u1
    r1, r2, r3, r4 = a1 * mx + a2 * my, b1 * mx + b2 * my, c1 * mx + c2 * my, d1 * mx + d2 * my
    s = _headroom(t1, t2, t3, t4, r1, r2, r3, r4, lo, hi)
    t1, t2, t3, t4 = t1 + s * r1, t2 + s * r2, t3 + s * r3, t4 + s * r4
    y1, y2, y3, y4 = a3 * mz, b3 * mz, c3 * mz, d3 * mz
    s = _headroom(t1, t2, t3, t4, y1, y2, y3, y4, lo, hi)
    return (min(max(t1 + s * y1, lo), hi), min(max(t2 + s * y2, lo), hi),
            min(max(t3 + s * y3, lo), hi), min(max(t4 + s * y4, lo), hi))


def mixer_constants(vehicle: Vehicle) -> tuple[float, ...]:
    """The flat tuple `mix` reads (quadsim.control.layout.MIXER_CONSTANTS): the inverse allocation matrix row by row, the per-rotor
    thrust range, and the collective thrust range it allows."""
    inv = np.linalg.inv(vehicle.allocation_matrix())  # rotor thrusts = inv @ [u1, Mx, My, Mz]
    lo, hi = float(vehicle.thrust_min.max()), float(vehicle.thrust_max.min())
    per_newton = inv[:, 0]
    rows = {f"{r}{c}": v for r, row in zip("abcd", inv) for c, v in enumerate(row)}
    return pack(MIXER_CONSTANTS, **rows, lo=lo, hi=hi, u1_min=np.max(lo / per_newton), u1_max=np.min(hi / per_newton))


class Mixer:
    """thrusts(u1, mx, my, mz) -> four rotor thrusts (N) within [thrust_min, thrust_max]."""

    def __init__(self, vehicle: Vehicle):
        self.constants = mixer_constants(vehicle)

    def thrusts(self, u1: float, mx: float, my: float, mz: float) -> tuple[float, float, float, float]:
        return mix(self.constants, u1, mx, my, mz)
