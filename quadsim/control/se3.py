"""Geometric SE(3) tracking controller (Lee et al.), as the report's section II flies it.

    F_des = m (a_T - K_d e_v - K_p e_p - K_i integral(e_p) + g e3),  u1 = F_des . R e3
    b3_d = F_des / |F_des|,  b2_d = b3_d x [cos psi, sin psi, 0] (normalised),  b1_d = b2_d x b3_d
    e_R = 1/2 vee(R_d^T R - R^T R_d),  e_w = w - w_d
    u2 = J (-K_R e_R - K_w e_w) + w x J w

w_d is the body rate that the reference's jerk and yaw rate call for (zero for setpoints);
it removes the phase lag the report saw at speed. Beyond the report: when |F_des| asks for
more than THRUST_HEADROOM of what the rotors give, its horizontal part is cut first, so a
large setpoint jump tilts as far as the thrust allows while holding altitude instead of
trading altitude for tilt (which flies a big step into the floor); with unsaturated demand
the controller is exactly the report's. All arithmetic is on plain floats: this
runs every control step, and numpy costs more per 3-vector than it saves.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from math import cos, sin, sqrt

from quadsim.control.layout import SE3_CONSTANTS, pack
from quadsim.control.protocol import ThrustMoments
from quadsim.control.rotation import matrix_from_quaternion
from quadsim.world.vehicle import Vehicle

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Gains:
    """Per-axis gains [x, y, z]; the report's values by default. kp: 1/s^2, kd: 1/s,
    k_rot: 1/s^2 and k_rate: 1/s (multiplied by the inertia), ki: 1/s^3 (off by default)."""

    kp: Vec3 = (13.0, 13.0, 13.0)
    kd: Vec3 = (7.75, 7.75, 7.0)
    k_rot: Vec3 = (4000.0, 4000.0, 3000.0)
    k_rate: Vec3 = (170.0, 170.0, 325.0)
    ki: Vec3 = (0.0, 0.0, 0.0)

    def scaled(self, factor: float) -> "Gains":
        """Every gain times `factor` (the report flew its first lab at 0.7)."""
        def mul(v: Vec3) -> Vec3:
            return tuple(factor * x for x in v)
        return replace(self, kp=mul(self.kp), kd=mul(self.kd), k_rot=mul(self.k_rot),
                       k_rate=mul(self.k_rate), ki=mul(self.ki))


INTEGRAL_LIMIT = 0.5  # m s, anti-windup bound on each axis of the position-error integral
THRUST_HEADROOM = 0.9  # fraction of the rotors' total thrust F_des may ask for; the rest keeps attitude authority


def controller_constants(vehicle: Vehicle, gains: Gains, dt: float) -> tuple[float, ...]:
    """The flat tuple `se3_wrench` reads (quadsim.control.layout.SE3_CONSTANTS): mass, gravity,
    inertia, gains, thrust cap, dt, and whether the integral is on (1.0/0.0)."""
    g = gains
    axes = "xyz"
    return pack(SE3_CONSTANTS, m=vehicle.mass, grav=vehicle.gravity,
                **{f"j{a}": v for a, v in zip(axes, vehicle.inertia)},
                **{f"{name}{a}": v for name, k in (("kp", g.kp), ("kd", g.kd), ("ki", g.ki), ("kr", g.k_rot),
                                                  ("kw", g.k_rate)) for a, v in zip(axes, k)},
                f_max=THRUST_HEADROOM * float(vehicle.thrust_max.sum()), dt=dt,
                integral_on=1.0 if any(g.ki) else 0.0)


def se3_wrench(c, integral, qpos, qvel, ref):
    """The control law on plain floats (CPython and numba both run it; see quadsim.sim.jit).

    c: controller_constants(...). integral: [ix, iy, iz] m s, updated in place when the
    integral is on. qpos: [x, y, z, qw, qx, qy, qz] (MuJoCo's free joint); qvel: [vx, vy, vz
    (world), wx, wy, wz (body)]; ref: a reference row (quadsim.control.layout). Returns (u1, Mx, My, Mz)."""
    (m, grav, jx, jy, jz, kpx, kpy, kpz, kdx, kdy, kdz, kix, kiy, kiz,
     krx, kry, krz, kwx, kwy, kwz, f_max, dt, integral_on) = c
    x, y, z, qw, qx, qy, qz = qpos
    vx, vy, vz, wx, wy, wz = qvel
    (px, py, pz, rvx, rvy, rvz, ax, ay, az, jkx, jky, jkz, _, _, _, psi, psi_rate) = ref  # snap unused

    epx, epy, epz = x - px, y - py, z - pz
    evx, evy, evz = vx - rvx, vy - rvy, vz - rvz
    fx = ax - kdx * evx - kpx * epx
    fy = ay - kdy * evy - kpy * epy
    fz = az - kdz * evz - kpz * epz + grav
    if integral_on:
        ix = min(max(integral[0] + epx * dt, -INTEGRAL_LIMIT), INTEGRAL_LIMIT)
        iy = min(max(integral[1] + epy * dt, -INTEGRAL_LIMIT), INTEGRAL_LIMIT)
        iz = min(max(integral[2] + epz * dt, -INTEGRAL_LIMIT), INTEGRAL_LIMIT)
        integral[0], integral[1], integral[2] = ix, iy, iz
        fx, fy, fz = fx - kix * ix, fy - kiy * iy, fz - kiz * iz
    fx, fy, fz = m * fx, m * fy, m * fz

    # Body axes in the world frame: the columns of R.
    r11, r12, r13, r21, r22, r23, r31, r32, r33 = matrix_from_quaternion(qw, qx, qy, qz)

    norm = sqrt(fx * fx + fy * fy + fz * fz)
    if norm > f_max:  # saturated: keep the vertical demand (within the cap), cut the horizontal
        if fz >= f_max or fz <= -f_max:
            fx, fy, fz = 0.0, 0.0, min(max(fz, -f_max), f_max)
        else:  # |fz| < f_max < norm, so the horizontal part is not zero
            h = sqrt((f_max * f_max - fz * fz) / (fx * fx + fy * fy))
            fx, fy = fx * h, fy * h
        norm = f_max
    u1 = fx * r13 + fy * r23 + fz * r33
    if norm > 1e-9:
        b3x, b3y, b3z = fx / norm, fy / norm, fz / norm
    else:
        b3x, b3y, b3z, norm = 0.0, 0.0, 1.0, 1e-9
    c, s = cos(psi), sin(psi)
    b2x, b2y, b2z = -b3z * s, b3z * c, b3x * s - b3y * c
    n2 = sqrt(b2x * b2x + b2y * b2y + b2z * b2z)
    if n2 > 1e-9:
        b2x, b2y, b2z = b2x / n2, b2y / n2, b2z / n2
    else:  # thrust horizontal along the heading: any b2 across it will do
        b2x, b2y, b2z = -s, c, 0.0
    b1x, b1y, b1z = b2y * b3z - b2z * b3y, b2z * b3x - b2x * b3z, b2x * b3y - b2y * b3x

    # e_R = 1/2 vee(R_d^T R - R^T R_d), from the six entries of M = R_d^T R it needs.
    m21 = b3x * r12 + b3y * r22 + b3z * r32
    m12 = b2x * r13 + b2y * r23 + b2z * r33
    m02 = b1x * r13 + b1y * r23 + b1z * r33
    m20 = b3x * r11 + b3y * r21 + b3z * r31
    m10 = b2x * r11 + b2y * r21 + b2z * r31
    m01 = b1x * r12 + b1y * r22 + b1z * r32
    erx, ery, erz = 0.5 * (m21 - m12), 0.5 * (m02 - m20), 0.5 * (m10 - m01)

    # Desired body rates from the reference jerk: h = m/|F| (j - (b3_d . j) b3_d).
    hs = m / norm
    bj = b3x * jkx + b3y * jky + b3z * jkz
    hx, hy, hz = hs * (jkx - bj * b3x), hs * (jky - bj * b3y), hs * (jkz - bj * b3z)
    wdx = -(hx * b2x + hy * b2y + hz * b2z)
    wdy = hx * b1x + hy * b1y + hz * b1z
    wdz = psi_rate * b3z

    hwx, hwy, hwz = jx * wx, jy * wy, jz * wz
    mx = jx * (-krx * erx - kwx * (wx - wdx)) + (wy * hwz - wz * hwy)
    my = jy * (-kry * ery - kwy * (wy - wdy)) + (wz * hwx - wx * hwz)
    mz = jz * (-krz * erz - kwz * (wz - wdz)) + (wx * hwy - wy * hwx)
    return u1, mx, my, mz


class SE3:
    """The same law as a plug-in controller (quadsim.control.protocol): built as SE3(vehicle),
    it flies the simulator's general path. The simulator's built-in `se3` runs se3_wrench on
    its fast paths instead; the two give the same flight (tests/test_controllers.py).
    compute(qpos, qvel, ref) is the law on MuJoCo's layout, for tests."""

    def __init__(self, vehicle: Vehicle, gains: Gains = Gains(), dt: float = 0.002):
        self.constants = controller_constants(vehicle, gains, dt)
        self.reset()

    def reset(self) -> None:
        """Forget the integral of the position error."""
        self.integral = [0.0, 0.0, 0.0]

    def compute(self, qpos, qvel, ref) -> tuple[float, float, float, float]:
        return se3_wrench(self.constants, self.integral, qpos, qvel, ref)

    def update(self, t, state, reference) -> ThrustMoments:
        r = reference
        row = (*r.position.tolist(), *r.velocity.tolist(), *r.acceleration.tolist(), *r.jerk.tolist(),
               0.0, 0.0, 0.0, r.yaw, r.yaw_rate)
        u1, mx, my, mz = se3_wrench(self.constants, self.integral,
                                    state.position.tolist() + state.quaternion.tolist(),
                                    state.velocity.tolist() + state.angular_velocity.tolist(), row)
        return ThrustMoments(u1, (mx, my, mz))
