"""Built-in inner loops: the CTBR and thrust + attitude command levels turned into body moments.

Both are the attitude half of the report's geometric controller (Lee et al.), with its gains:

    attitude:  M = J (-K_R e_R - K_w w) + w x J w,   e_R = 1/2 vee(R_d^T R - R^T R_d)
    body rate: M = J (-K_w (w - w_cmd)) + w x J w

K_R = diag(4000, 4000, 3000) 1/s^2 and K_w = diag(170, 170, 325) 1/s (the report's section II),
multiplied by the inertia J. The collective thrust passes through unchanged; the mixer then
applies the rotors' limits as for every other level. Plain floats: these run every step.
"""

from __future__ import annotations

from quadsim.control.protocol import CTBR, ThrustAttitude
from quadsim.control.se3 import Gains
from quadsim.vehicle import Vehicle


class InnerLoops:
    """moments(command, state) -> (Mx, My, Mz) N m, body frame, for a CTBR or ThrustAttitude
    command; stateless, so reset() has nothing to forget."""

    def __init__(self, vehicle: Vehicle, gains: Gains = Gains()):
        self.inertia = tuple(map(float, vehicle.inertia))
        self.k_rot = tuple(map(float, gains.k_rot))
        self.k_rate = tuple(map(float, gains.k_rate))

    def reset(self) -> None:
        pass

    def moments(self, command, state) -> tuple[float, float, float]:
        wx, wy, wz = state.angular_velocity.tolist()
        if isinstance(command, CTBR):
            px, py, pz = command.body_rates
            return self._rate_moments(wx, wy, wz, wx - px, wy - py, wz - pz, 0.0, 0.0, 0.0)
        if isinstance(command, ThrustAttitude):
            ex, ey, ez = attitude_error(tuple(command.quaternion), tuple(state.quaternion.tolist()))
            return self._rate_moments(wx, wy, wz, wx, wy, wz, ex, ey, ez)
        raise TypeError(f"InnerLoops takes CTBR or ThrustAttitude, got {type(command).__name__}")

    def _rate_moments(self, wx, wy, wz, ewx, ewy, ewz, erx, ery, erz):
        """J (-K_R e_R - K_w e_w) + w x J w."""
        jx, jy, jz = self.inertia
        krx, kry, krz = self.k_rot
        kwx, kwy, kwz = self.k_rate
        hx, hy, hz = jx * wx, jy * wy, jz * wz
        return (jx * (-krx * erx - kwx * ewx) + (wy * hz - wz * hy),
                jy * (-kry * ery - kwy * ewy) + (wz * hx - wx * hz),
                jz * (-krz * erz - kwz * ewz) + (wx * hy - wy * hx))


def attitude_error(desired, actual) -> tuple[float, float, float]:
    """e_R = 1/2 vee(R_d^T R - R^T R_d) for quaternions [w, x, y, z] (body to world); rad-like,
    body frame, zero when they agree (q and -q are the same attitude)."""
    rd = _matrix(*desired)
    r = _matrix(*actual)
    # M = R_d^T R: M[i][j] = column i of R_d . column j of R
    def m(i, j):
        return rd[0][i] * r[0][j] + rd[1][i] * r[1][j] + rd[2][i] * r[2][j]
    return 0.5 * (m(2, 1) - m(1, 2)), 0.5 * (m(0, 2) - m(2, 0)), 0.5 * (m(1, 0) - m(0, 1))


def _matrix(w, x, y, z):
    """Rotation matrix (rows) of the quaternion [w, x, y, z], normalised first."""
    n = (w * w + x * x + y * y + z * z) ** 0.5
    w, x, y, z = w / n, x / n, y / n, z / n
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))
