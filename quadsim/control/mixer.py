"""Wrench -> rotor thrusts through the inverse allocation matrix, with prioritised saturation.

When the rotors cannot deliver the whole wrench, collective thrust comes first (clamped to
what four rotors give), then the roll/pitch moment (scaled down along its own direction),
then yaw (scaled down with what is left): losing yaw authority is harmless, losing
attitude is a crash. Plain floats: this runs every control step.
"""

from __future__ import annotations

import numpy as np

from quadsim.vehicle import Vehicle


def _headroom(base, delta, lo, hi) -> float:
    """Largest s in [0, 1] with lo <= base_i + s * delta_i <= hi for every rotor i."""
    s = 1.0
    for b, d in zip(base, delta):
        if d > 0.0:
            room = (hi - b) / d
        elif d < 0.0:
            room = (lo - b) / d
        else:
            continue
        if room < s:
            s = room
    return s if s > 0.0 else 0.0


class Mixer:
    """thrusts(u1, mx, my, mz) -> four rotor thrusts (N) within [thrust_min, thrust_max]."""

    def __init__(self, vehicle: Vehicle):
        inv = np.linalg.inv(vehicle.allocation_matrix())  # rotor thrusts = inv @ [u1, Mx, My, Mz]
        self.allocation_inverse = inv
        self._rows = tuple(tuple(float(c) for c in row) for row in inv)
        self.lo = float(vehicle.thrust_min.max())
        self.hi = float(vehicle.thrust_max.min())
        per_newton = inv[:, 0]
        self.u1_min = float(np.max(self.lo / per_newton))
        self.u1_max = float(np.min(self.hi / per_newton))

    def thrusts(self, u1: float, mx: float, my: float, mz: float) -> tuple[float, float, float, float]:
        (a0, a1, a2, a3), (b0, b1, b2, b3), (c0, c1, c2, c3), (d0, d1, d2, d3) = self._rows
        f1 = a0 * u1 + a1 * mx + a2 * my + a3 * mz
        f2 = b0 * u1 + b1 * mx + b2 * my + b3 * mz
        f3 = c0 * u1 + c1 * mx + c2 * my + c3 * mz
        f4 = d0 * u1 + d1 * mx + d2 * my + d3 * mz
        lo, hi = self.lo, self.hi
        if (lo <= f1 <= hi) and (lo <= f2 <= hi) and (lo <= f3 <= hi) and (lo <= f4 <= hi):
            return f1, f2, f3, f4
        return self._saturated(u1, mx, my, mz)

    def _saturated(self, u1, mx, my, mz):
        u1 = min(max(u1, self.u1_min), self.u1_max)
        rows = self._rows
        base = [r[0] * u1 for r in rows]
        roll_pitch = [r[1] * mx + r[2] * my for r in rows]
        s = _headroom(base, roll_pitch, self.lo, self.hi)
        base = [b + s * d for b, d in zip(base, roll_pitch)]
        yaw = [r[3] * mz for r in rows]
        s = _headroom(base, yaw, self.lo, self.hi)
        lo, hi = self.lo, self.hi
        f = [min(max(b + s * d, lo), hi) for b, d in zip(base, yaw)]
        return f[0], f[1], f[2], f[3]
