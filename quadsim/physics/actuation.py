"""What stands between a rotor command and the thrust it gives: payload, motors and battery.

The static parts change the physics after the controller read its Vehicle, so the controller
never knows: the payload is a point mass welded to the body, the motor time constant goes into
the actuators' filter. The per-step part (`Motors`) maps each control step's rotor
commands (N) to what the actuators are asked for: dead time, a noisy rotor speed, a weak rotor,
and the battery's sag. The actuators then lag behind it, so `data.act` stays the thrust the
rotors deliver.

Battery: a brushed DC motor at a fixed duty cycle turns at a speed proportional to its voltage,
and thrust goes with speed squared, so the thrust a command gives scales by (V / V_full)^2
(the Crazyflie firmware's motors.c compensates exactly this when ENABLE_THRUST_BAT_COMPENSATED
is set, by raising the duty cycle to V_full / V until it saturates). The voltage falls linearly
over the flight, V(t) = V_start - sag_rate t: the plateau of a 1S LiPo's discharge curve.
"""

from __future__ import annotations

import math
from collections import deque

import mujoco
import numpy as np

from quadsim.profiles.schema import Battery
from quadsim.profiles.schema import Motors as MotorsProfile
from quadsim.profiles.schema import Payload
from quadsim.world.scene import VEHICLE_BODY
from quadsim.world.vehicle import Vehicle

PAYLOAD_BODY = "payload"
POINT_INERTIA = 1e-12  # kg m^2: a point mass (MuJoCo needs a positive inertia)


def add_payload(spec: mujoco.MjSpec, payload: Payload, body: str = VEHICLE_BODY) -> None:
    """Weld a point mass `payload.mass` (kg) at `payload.offset` (m, body frame) to `body` in
    `spec`, as a child body without joints: MuJoCo then carries it exactly (mass, centre of mass,
    inertia). The controller must read its Vehicle from a model compiled without it."""
    if not payload.active:
        return
    child = spec.body(body).add_body(name=PAYLOAD_BODY, pos=list(payload.offset))
    child.explicitinertial = True
    child.ipos, child.iquat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
    child.mass = payload.mass
    child.inertia = [POINT_INERTIA] * 3
    # Referenced, a static body stays a body of its own when the scene's compiler fuses static
    # bodies (quadsim.world.scene): envs set its mass by name. Parent and child never collide anyway.
    spec.add_exclude(bodyname1=body, bodyname2=PAYLOAD_BODY)


def set_motor_lag(model: mujoco.MjModel, motors: MotorsProfile, default=None) -> None:
    """Every actuator's first-order lag (s): the profile's, else `default` ((nu,) s; None keeps
    the model's own). The vehicle's rotors are the model's only actuators."""
    lag = motors.time_constant if motors.time_constant is not None else default
    if lag is not None:
        model.actuator_dynprm[:, 0] = lag


def battery_factor(battery: Battery, t: float) -> float:
    """Thrust a command gives at time t (s), as a fraction of what it gives at full voltage."""
    v = battery.voltage_start - battery.sag_rate * t
    return (v / battery.voltage_full) ** 2 if v > 0 else 0.0


def battery_voltage(battery: Battery, time: np.ndarray) -> np.ndarray:
    """(N,) the battery's voltage (V) at the (N,) times `time` (s): the line battery_factor
    follows, never below 0."""
    return np.maximum(battery.voltage_start - battery.sag_rate * np.asarray(time, dtype=float), 0.0)


class Motors:
    """command(k, cmd) -> the four actuator commands (N) for control step k, given the four rotor
    commands `cmd` (N), written out rotor by rotor (it runs every step). `n_steps` bounds k; the rotor-speed noise is drawn up front from `rng`."""

    def __init__(self, motors: MotorsProfile, battery: Battery, vehicle: Vehicle, control_dt: float,
                 n_steps: int, rng: np.random.Generator):
        self.scale = tuple(map(float, motors.thrust_scale))
        self.k_f, self.dt = float(vehicle.k_thrust), control_dt
        self.f_max = tuple(map(float, vehicle.thrust_max))
        self.battery = battery if battery.active else None
        # A dead time past the flight's last step holds the hover command throughout: the queue
        # never needs more than n_steps entries, whatever the profile says.
        self.delay = min(int(round(motors.delay / control_dt)), n_steps)
        self.queue = deque([(vehicle.hover_thrust,) * 4] * self.delay)  # the command flying before the start
        self.noise = (motors.noise_std * rng.standard_normal((n_steps, 4))).tolist() if motors.noise_std > 0 else None

    @property
    def passthrough(self) -> bool:
        """True when command() gives back its input (no dead time, noise, weak rotor or battery)."""
        return not self.delay and self.noise is None and self.battery is None and all(s == 1.0 for s in self.scale)

    def command(self, k: int, cmd) -> tuple[float, float, float, float]:
        if self.delay:
            self.queue.append(tuple(cmd))
            cmd = self.queue.popleft()
        f1, f2, f3, f4 = cmd
        if self.noise is not None:
            (e1, e2, e3, e4), kf = self.noise[k], self.k_f
            f1 = kf * max(math.sqrt(max(f1, 0.0) / kf) + e1, 0.0) ** 2
            f2 = kf * max(math.sqrt(max(f2, 0.0) / kf) + e2, 0.0) ** 2
            f3 = kf * max(math.sqrt(max(f3, 0.0) / kf) + e3, 0.0) ** 2
            f4 = kf * max(math.sqrt(max(f4, 0.0) / kf) + e4, 0.0) ** 2
        s1, s2, s3, s4 = self.scale
        f1, f2, f3, f4 = f1 * s1, f2 * s2, f3 * s3, f4 * s4
        if self.battery is not None:
            b = battery_factor(self.battery, k * self.dt)
            if self.battery.compensated:  # the command is delivered until the duty cycle saturates
                m1, m2, m3, m4 = self.f_max
                return min(f1, m1 * s1 * b), min(f2, m2 * s2 * b), min(f3, m3 * s3 * b), min(f4, m4 * s4 * b)
            return f1 * b, f2 * b, f3 * b, f4 * b
        return f1, f2, f3, f4
