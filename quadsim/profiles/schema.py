"""The profile schema: one frozen dataclass a section, each field with its unit, default and limits.

The defaults are today's perfect world (the `ideal` profile): every effect is off. The loader
(quadsim.profiles) checks a JSON file against these fields and nothing else, so a key exists
once, here, with its meaning.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

Vec3 = tuple[float, float, float]

ARCHITECTURES = ("onboard", "offboard")
ESTIMATORS = ("truth", "kalman", "kalman_imu")


def num(default, unit: str, lo: float | None = None, hi: float | None = None, *, open_lo: bool = False,
        optional: bool = False, doc: str = ""):
    """A number field: `lo` <= value (< when open_lo) <= `hi`; `optional` allows null."""
    return field(default=default, metadata=dict(kind="number", unit=unit, lo=lo, hi=hi, open_lo=open_lo,
                                                optional=optional, doc=doc))


def vec(default: tuple, unit: str, lo: float | None = None, doc: str = ""):
    """A fixed-length list of numbers (the default's length), each >= `lo`."""
    return field(default=default, metadata=dict(kind="vector", unit=unit, n=len(default), lo=lo, doc=doc))


def flag(default: bool, doc: str = ""):
    return field(default=default, metadata=dict(kind="bool", doc=doc))


def choice(default: str, options: tuple[str, ...], doc: str = ""):
    return field(default=default, metadata=dict(kind="choice", options=options, doc=doc))


def section(cls):
    return field(default_factory=cls, metadata=dict(kind="section", cls=cls))


@dataclass(frozen=True)
class Payload:
    mass: float = num(0.0, "kg", 0.0, doc="mass the controller does not know about")
    offset: Vec3 = vec((0.0, 0.0, 0.0), "m", doc="where it sits, body frame (FLU)")

    @property
    def active(self) -> bool:
        return self.mass > 0


@dataclass(frozen=True)
class Aero:
    rotor_drag: bool = flag(False, "rotor drag and induced inflow, F_i = -omega_i diag(k_d, k_d, k_z) v_i")
    k_d: float = num(1.0251e-6, "kg/rad", 0.0, doc="rotor drag coefficient (RotorPy's Crazyflie)")
    k_z: float = num(7.553e-7, "kg/rad", 0.0, doc="induced inflow coefficient (RotorPy's Crazyflie)")
    body_drag: Vec3 = vec((0.0, 0.0, 0.0), "N/(m/s)^2", 0.0, doc="parasitic drag [c_x, c_y, c_z], body frame")
    ground_effect: bool = flag(False, "Cheeseman-Bennett thrust gain near the floor")
    ground_effect_coeff: float = num(11.36859, "1", 0.0, doc="gym-pybullet-drones' GND_EFF_COEFF")
    prop_radius: float = num(0.0231348, "m", 0.0, open_lo=True, doc="rotor radius in the ground-effect factor")

    @property
    def active(self) -> bool:
        return self.rotor_drag or self.ground_effect or any(self.body_drag)


@dataclass(frozen=True)
class Gusts:
    speed: float = num(0.0, "m/s", 0.0, doc="peak speed of a gust (1-cosine shape, random horizontal direction)")
    duration: float = num(1.0, "s", 0.0, open_lo=True, doc="how long a gust lasts")
    rate: float = num(0.0, "1/s", 0.0, doc="mean gusts a second (Poisson arrivals)")

    @property
    def active(self) -> bool:
        return self.speed > 0 and self.rate > 0


@dataclass(frozen=True)
class Dryden:
    intensity: Vec3 = vec((0.0, 0.0, 0.0), "m/s", 0.0, doc="RMS turbulence [sigma_u, sigma_v, sigma_w]")
    length_scale: Vec3 = vec((7.9, 7.9, 1.0), "m", 1e-6, doc="[L_u, L_v, L_w]")
    airspeed: float | None = num(None, "m/s", 0.0, open_lo=True, optional=True,
                                 doc="speed the frozen field passes at (null: the steady wind's, at least 1 m/s)")

    @property
    def active(self) -> bool:
        return any(self.intensity)


@dataclass(frozen=True)
class Wind:
    steady: Vec3 = vec((0.0, 0.0, 0.0), "m/s", doc="mean wind, world frame")
    gusts: Gusts = section(Gusts)
    dryden: Dryden = section(Dryden)
    zones: tuple = field(default=(), metadata=dict(kind="zones", doc="boxes [xmin, xmax, ymin, ymax, zmin, zmax] "
                                                                    "where the wind blows (none: everywhere)"))

    @property
    def active(self) -> bool:
        return any(self.steady) or self.gusts.active or self.dryden.active


@dataclass(frozen=True)
class Motors:
    time_constant: float | None = num(None, "s", 0.0, open_lo=True, optional=True,
                                      doc="first-order lag (null: the model's)")
    delay: float = num(0.0, "s", 0.0, doc="dead time between command and motor")
    thrust_scale: tuple[float, float, float, float] = vec((1.0, 1.0, 1.0, 1.0), "1", 0.0,
                                                          doc="per-rotor thrust factor (a weak motor < 1)")
    noise_std: float = num(0.0, "rad/s", 0.0, doc="white noise on each commanded rotor speed")

    @property
    def active(self) -> bool:
        return (self.time_constant is not None or self.delay > 0 or self.noise_std > 0
                or any(s != 1.0 for s in self.thrust_scale))


@dataclass(frozen=True)
class Battery:
    voltage_full: float = num(4.2, "V", 0.0, open_lo=True, doc="voltage at which the model's thrust holds")
    voltage_start: float = num(4.2, "V", 0.0, doc="battery voltage at take-off")
    sag_rate: float = num(0.0, "V/s", 0.0, doc="voltage lost a second of flight")
    compensated: bool = flag(False, "firmware scales the duty cycle to the voltage (delivers the command until "
                                    "the duty cycle saturates)")

    @property
    def active(self) -> bool:
        return self.voltage_start != self.voltage_full or self.sag_rate > 0


@dataclass(frozen=True)
class Mocap:
    rate: float | None = num(None, "Hz", 0.0, open_lo=True, optional=True, doc="frames a second (null: every control step)")
    latency: float = num(0.0, "s", 0.0, doc="age of a frame when it reaches the controller")
    position_noise: float = num(0.0, "m", 0.0, doc="standard deviation, each axis")
    attitude_noise: float = num(0.0, "rad", 0.0, doc="standard deviation of a small rotation, each axis")
    dropout: float = num(0.0, "1", 0.0, 0.99, doc="probability that a frame is lost (the last one is held)")

    @property
    def active(self) -> bool:
        return (self.rate is not None or self.latency > 0 or self.position_noise > 0
                or self.attitude_noise > 0 or self.dropout > 0)


@dataclass(frozen=True)
class Imu:
    gyro_noise: float = num(0.0, "rad/s", 0.0, doc="standard deviation a sample")
    gyro_bias: Vec3 = vec((0.0, 0.0, 0.0), "rad/s")
    accel_noise: float = num(0.0, "m/s^2", 0.0, doc="standard deviation a sample")
    accel_bias: Vec3 = vec((0.0, 0.0, 0.0), "m/s^2")
    latency: float = num(0.0, "s", 0.0, doc="age of a gyro and accelerometer sample when the loop reads it")

    @property
    def active(self) -> bool:
        return (self.gyro_noise > 0 or self.accel_noise > 0 or any(self.gyro_bias) or any(self.accel_bias)
                or self.latency > 0)


@dataclass(frozen=True)
class Estimator:
    type: str = choice("truth", ESTIMATORS, "what the controller sees: the true state, a Kalman filter on "
                                            "mocap position, or one that also integrates the accelerometer")
    acceleration_std: float = num(5.0, "m/s^2", 0.0, open_lo=True, doc="process noise of the Kalman filters")

    @property
    def active(self) -> bool:
        return self.type != "truth"


@dataclass(frozen=True)
class Radio:
    latency: float = num(0.0, "s", 0.0, doc="offboard command link: lab computer to vehicle")


@dataclass(frozen=True)
class Profile:
    """A world the vehicle flies in: every effect, off by default (today's physics). `names`
    lists the profiles merged into it; `sources` maps dotted keys to where their values come from."""

    names: tuple[str, ...] = ("ideal",)
    description: str = field(default="", compare=False, metadata=dict(kind="text", doc="what the profile is for"))
    seed: int = field(default=0, metadata=dict(kind="seed", doc="seeds the flight's one random generator"))
    payload: Payload = section(Payload)
    aero: Aero = section(Aero)
    wind: Wind = section(Wind)
    motors: Motors = section(Motors)
    battery: Battery = section(Battery)
    mocap: Mocap = section(Mocap)
    imu: Imu = section(Imu)
    estimator: Estimator = section(Estimator)
    architecture: str = choice("onboard", ARCHITECTURES, "onboard: the whole controller at the control rate, on the "
                                                         "estimate's position and velocity and the vehicle's own "
                                                         "attitude; offboard: position loop at the mocap rate over a "
                                                         "radio")
    plugin: str = choice("onboard", ARCHITECTURES, "where a plug-in controller runs under architecture offboard: "
                                                   "onboard, every control step on the lab's position and velocity "
                                                   "and the vehicle's own attitude and gyro, as the firmware's "
                                                   "controllers do; offboard, on the lab computer at the mocap rate "
                                                   "on the estimate and the last mocap attitude, its CTBR or "
                                                   "ThrustAttitude command over the radio to the onboard rate or "
                                                   "attitude loop")
    radio: Radio = section(Radio)
    goal_tolerance: float | None = num(None, "m", 0.0, open_lo=True, optional=True,
                                       doc="how near the goal a flight must settle to reach it (null: SimConfig's)")
    sources: dict = field(default_factory=dict, compare=False)

    @property
    def name(self) -> str:
        return "+".join(self.names)

    @property
    def is_ideal(self) -> bool:
        """True when nothing differs from today's physics and sensing: the loop's fast path."""
        return (not (self.payload.active or self.aero.active or self.wind.active or self.motors.active
                     or self.battery.active or self.mocap.active or self.imu.active or self.estimator.active)
                and self.architecture == "onboard")


def sections(cls=Profile):
    """(name, field) of the sub-sections of `cls`."""
    return [(f.name, f) for f in fields(cls) if f.metadata.get("kind") == "section"]


def parameter_keys(cls=Profile, prefix: str = "") -> list[str]:
    """Every dotted parameter key under `cls` (`payload.mass`, `wind.gusts.speed`, ...): the keys a
    source is given for (not `description` or `seed`)."""
    keys = []
    for f in fields(cls):
        kind = f.metadata.get("kind")
        if kind == "section":
            keys += parameter_keys(f.metadata["cls"], f"{prefix}{f.name}.")
        elif kind not in (None, "text", "seed"):
            keys.append(prefix + f.name)
    return keys
