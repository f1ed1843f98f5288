"""The Crazyflie firmware's units, turned into SI for this vehicle (shared by `mellinger` and `pid`).

The firmware's controllers (github:bitcraze/crazyflie-firmware) do not output newtons: they
hand the power distribution a collective thrust on the 16-bit PWM scale (0..65535) and roll,
pitch and yaw commands as int16, which `powerDistributionLegacy`
(src/modules/src/power_distribution_quadrotor.c) mixes per motor as

    m1 = T - r/2 + p/2 + y     (M1 front right, CCW)      m3 = T + r/2 - p/2 + y   (M3 back left, CCW)
    m2 = T - r/2 - p/2 - y     (M2 back right, CW)        m4 = T + r/2 + p/2 - y   (M4 front left, CW)

Their gains are tuned for a 27 g Crazyflie 2.x whose PWM-to-force map the firmware states as
a linear factor, `massThrust` = 132000 PWM per newton of collective thrust
(controller_mellinger.c: control->thrust = massThrust * F). The PID controller's hover
feed-forward agrees with it: `thrustBase` = 36000 PWM (platform_defaults_cf2.h) is 0.273 N,
1.03 times the 27 g weight. The conversion here reads the firmware's numbers as forces on
that Crazyflie through this one factor (a motor at PWM m gives m / (4 * 132000) N, linear:
the firmware's assumption, not the real motors' curve), and then scales them to this vehicle
so that every gain gives the same acceleration it gives the Crazyflie it was tuned on:

    thrust  F  = (m / CF_MASS) * T / 132000                       N
    roll    Mx = (Jx / CF_Jx) * 2 d r / 528000                    N m, d = ARM_LENGTH / sqrt 2
    pitch   My = -(Jy / CF_Jy) * 2 d p / 528000                   (the firmware's pitch is nose up: -y)
    yaw     Mz = -(Jz / CF_Jz) * 4 THRUST2TORQUE y / 528000       (y raises the CCW rotors: -z torque)

with m, J this vehicle's mass and inertia, and CF_MASS, CF_J, ARM_LENGTH, THRUST2TORQUE the
firmware's. Before the conversion, `command` applies the firmware's upper cap
(powerDistributionCap): when a motor would exceed 65535, every motor is lowered by the excess,
i.e. the collective thrust gives way and the moments are kept. quadsim's mixer, which keeps
thrust before moments, then only clips what the cap leaves (the lower bound: a motor below
zero), so a saturated climb keeps its attitude authority as on the Crazyflie.

The other SI map in the firmware, THRUST_MAX = 0.1125 N a motor at 65535 PWM
(platform_defaults.h, used only by the force/torque power distribution), is 10% stiffer
(145600 PWM per newton); massThrust is the factor the Mellinger itself uses, and the PID's
thrustBase agrees with it (36000 PWM = 0.273 N against a 0.265 N weight).
"""

from __future__ import annotations

from math import degrees, sqrt

from quadsim.control.protocol import ThrustMoments
from quadsim.control.rotation import euler_from_quaternion
from quadsim.world.vehicle import Vehicle

# src/platform/interface/platform_defaults_cf2.h
CF_MASS = 0.027  # kg
ARM_LENGTH = 0.046  # m, centre to motor
# src/platform/interface/platform_defaults.h
THRUST2TORQUE = 0.005964552  # m, yaw torque per newton of motor thrust
# src/modules/src/controller/controller_lee.c (Foerster's system identification of the CF 2.0)
CF_INERTIA = (16.571710e-6, 16.655602e-6, 29.261652e-6)  # kg m^2
# src/modules/src/controller/controller_mellinger.c: massThrust, "Force to PWM stretch factor"
PWM_PER_NEWTON = 132000.0
# src/modules/interface/stabilizer_types.h
MAIN_LOOP_RATE = 1000.0  # Hz, RATE_MAIN_LOOP
ATTITUDE_RATE = 500.0  # Hz, RATE_500_HZ
POSITION_RATE = 100.0  # Hz, RATE_100_HZ
UINT16_MAX = 65535.0
INT16_MAX = 32767.0


class FirmwareUnits:
    """The maps above for one vehicle: thrust(T) -> N, moments(r, p, y) -> (Mx, My, Mz) N m."""

    def __init__(self, vehicle: Vehicle):
        per_motor = 1.0 / (4.0 * PWM_PER_NEWTON)  # N per PWM count on one motor
        d = ARM_LENGTH / sqrt(2.0)
        jx, jy, jz = map(float, vehicle.inertia)
        self.newtons_per_pwm = float(vehicle.mass) / CF_MASS / PWM_PER_NEWTON
        self.roll_gain = jx / CF_INERTIA[0] * 2.0 * d * per_motor
        self.pitch_gain = -jy / CF_INERTIA[1] * 2.0 * d * per_motor
        self.yaw_gain = -jz / CF_INERTIA[2] * 4.0 * THRUST2TORQUE * per_motor
        self.mass_ratio = float(vehicle.mass) / CF_MASS

    def thrust(self, pwm: float) -> float:
        return pwm * self.newtons_per_pwm

    def pwm(self, thrust: float) -> float:
        """The firmware's collective thrust command for `thrust` N on this vehicle."""
        return thrust / self.newtons_per_pwm

    def command(self, thrust: float, roll: float, pitch: float, yaw: float) -> ThrustMoments:
        """The power distribution's inputs (PWM scale) as SI thrust and moments, after the
        legacy mixing's upper cap lowers the thrust so that no motor exceeds UINT16_MAX."""
        r, p = roll / 2.0, pitch / 2.0
        highest = thrust + max(-r + p + yaw, -r - p - yaw, r - p + yaw, r + p - yaw)
        if highest > UINT16_MAX:
            thrust -= highest - UINT16_MAX
        return ThrustMoments(self.thrust(thrust), self.moments(roll, pitch, yaw))

    def moments(self, roll: float, pitch: float, yaw: float) -> tuple[float, float, float]:
        """Body moments (FLU) of the power distribution's roll, pitch and yaw inputs."""
        return self.roll_gain * roll, self.pitch_gain * pitch, self.yaw_gain * yaw


class RateGate:
    """Runs a loop at `rate` Hz inside a controller called at any higher rate: due(t) is true at
    the first call at or after each multiple of 1/rate s, as the firmware's RATE_DO_EXECUTE is
    on its 1 kHz tick. A call that skips a whole period raises ValueError: the loop's fixed dt
    (the firmware's) would then integrate and differentiate wrongly."""

    def __init__(self, rate: float):
        self.rate, self.period = rate, 1.0 / rate
        self.reset()

    def reset(self) -> None:
        self.next = 0.0

    def due(self, t: float) -> bool:
        if t + 1e-9 < self.next:
            return False
        if t + 1e-9 >= self.next + self.period and self.next > 0.0:
            raise ValueError(f"a {self.rate:g} Hz firmware loop was not called between t={self.next - self.period:.4f} "
                             f"and t={t:.4f} s: fly it at a control rate of {self.rate:g} Hz or more")
        self.next = (int((t + 1e-9) / self.period) + 1) * self.period
        return True


def clamp(x: float, limit: float) -> float:
    return -limit if x < -limit else limit if x > limit else x


def legacy_euler_degrees(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in degrees as the firmware's state->attitude holds them: Z-Y-X
    Euler angles of the quaternion [w, x, y, z], with pitch negated ("legacy CF2 body
    coordinate system, where pitch is inverted", stabilizer_types.h)."""
    roll, pitch, yaw = euler_from_quaternion(w, x, y, z)
    return degrees(roll), -degrees(pitch), degrees(yaw)
