"""The profile, declared once: a frozen pydantic dataclass a section, each field with its unit,
its default and a range that a real Crazyflie's world stays within.

The defaults are today's perfect world (the `ideal` profile): every effect is off. The same
classes validate a profile file (quadsim.profiles), give the JSON Schema that `quadsim schema
profile` prints, and are the objects physics and sim read; a key exists once, here, with its
meaning. The ranges refuse what no flight can mean (a 1e9 m goal tolerance, a gust a nanosecond),
not what is merely unusual: a payload three times the vehicle's mass is accepted and fails to fly.
"""

import dataclasses
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BeforeValidator, ConfigDict, Field, TypeAdapter
from pydantic.dataclasses import dataclass
from pydantic.json_schema import SkipJsonSchema

from quadsim.world.fields import Extents, Flag, Text, did_you_mean, num, vec

ARCHITECTURES = ("onboard", "offboard")
ESTIMATORS = ("truth", "kalman", "kalman_imu")
# Keys of a profile that are not parameters of the world it describes.
META_KEYS = ("description", "comment", "seed", "sources")

_SECTION = dict(frozen=True, config=ConfigDict(extra="forbid"))


def flag(doc: str) -> Any:
    return Annotated[Flag, Field(description=doc)]


@dataclass(**_SECTION)
class Payload:
    """Weight the controller does not know about."""

    mass: num("kg", "mass the controller does not know about (the vehicle is 0.030 kg)", ge=0, le=0.1) = 0.0
    offset: vec(3, "m", "where it sits, body frame (FLU)", ge=-0.5, le=0.5) = (0.0, 0.0, 0.0)

    @property
    def active(self) -> bool:
        return self.mass > 0


@dataclass(**_SECTION)
class Aero:
    """Aerodynamics beyond the rigid body: what makes the wind act."""

    rotor_drag: flag("rotor drag and induced inflow, F_i = -omega_i diag(k_d, k_d, k_z) v_i") = False
    k_d: num("kg/rad", "rotor drag coefficient (RotorPy's Crazyflie)", ge=0, le=1e-4) = 1.0251e-6
    k_z: num("kg/rad", "induced inflow coefficient (RotorPy's Crazyflie)", ge=0, le=1e-4) = 7.553e-7
    body_drag: vec(3, "N/(m/s)^2", "parasitic drag [c_x, c_y, c_z], body frame", ge=0, le=1) = (0.0, 0.0, 0.0)
    ground_effect: flag("Cheeseman-Bennett thrust gain near the floor") = False
    ground_effect_coeff: num("1", "gym-pybullet-drones' GND_EFF_COEFF", ge=0, le=100) = 11.36859
    prop_radius: num("m", "rotor radius in the ground-effect factor", gt=0, le=0.5) = 0.0231348

    @property
    def active(self) -> bool:
        return self.rotor_drag or self.ground_effect or any(self.body_drag)


@dataclass(**_SECTION)
class Gusts:
    """1-cosine gusts in random horizontal directions."""

    speed: num("m/s", "peak speed of a gust", ge=0, le=30) = 0.0
    duration: num("s", "how long a gust lasts", gt=0.01, le=60) = 1.0
    rate: num("1/s", "mean gusts a second (Poisson arrivals)", ge=0, le=10) = 0.0

    @property
    def active(self) -> bool:
        return self.speed > 0 and self.rate > 0


@dataclass(**_SECTION)
class Dryden:
    """Dryden turbulence, a frozen field the vehicle flies through."""

    intensity: vec(3, "m/s", "RMS turbulence [sigma_u, sigma_v, sigma_w]", ge=0, le=10) = (0.0, 0.0, 0.0)
    length_scale: vec(3, "m", "[L_u, L_v, L_w]", ge=0.01, le=1000) = (7.9, 7.9, 1.0)
    airspeed: num("m/s", "speed the frozen field passes at (null: the steady wind's, at least 1 m/s)",
                  optional=True, gt=0, le=50) = None

    @property
    def active(self) -> bool:
        return any(self.intensity)


@dataclass(**_SECTION)
class Zone:
    """A box where the wind blows."""

    extents: Extents


def _boxed(zone):
    """A zone as its object: from a file, {"extents": [...]}; from a built profile, the box itself."""
    return {"extents": zone} if isinstance(zone, (list, tuple)) else zone


# Validated as {"extents": [...]}, held as the box (xmin, xmax, ymin, ymax, zmin, zmax) the wind
# model reads every step.
ZoneBox = Annotated[Zone, BeforeValidator(_boxed, json_schema_input_type=Zone), AfterValidator(lambda z: z.extents)]


@dataclass(**_SECTION)
class Wind:
    """The air the vehicle flies in. It acts through drag: a profile that sets any wind key gets
    rotor drag unless it sets aero.rotor_drag or aero.body_drag (quadsim.profiles)."""

    steady: vec(3, "m/s", "mean wind, world frame", ge=-30, le=30) = (0.0, 0.0, 0.0)
    gusts: Gusts = dataclasses.field(default_factory=Gusts)
    dryden: Dryden = dataclasses.field(default_factory=Dryden)
    zones: Annotated[tuple[ZoneBox, ...], Field(description="boxes where the wind blows (none: everywhere)")] = ()

    @property
    def active(self) -> bool:
        return any(self.steady) or self.gusts.active or self.dryden.active


@dataclass(**_SECTION)
class Motors:
    """What lies between a thrust command and the rotor."""

    time_constant: num("s", "first-order lag (null: the model's)", optional=True, gt=0, le=1) = None
    delay: num("s", "dead time between command and motor", ge=0, le=1) = 0.0
    thrust_scale: vec(4, "1", "per-rotor thrust factor (a weak motor < 1)", ge=0, le=2) = (1.0, 1.0, 1.0, 1.0)
    noise_std: num("rad/s", "white noise on each commanded rotor speed", ge=0, le=2500) = 0.0

    @property
    def active(self) -> bool:
        return (self.time_constant is not None or self.delay > 0 or self.noise_std > 0
                or any(s != 1.0 for s in self.thrust_scale))


@dataclass(**_SECTION)
class Battery:
    """A 1S LiPo that sags through the flight."""

    voltage_full: num("V", "voltage at which the model's thrust holds", gt=0, le=5) = 4.2
    voltage_start: num("V", "battery voltage at take-off", ge=0, le=5) = 4.2
    sag_rate: num("V/s", "voltage lost a second of flight", ge=0, le=1) = 0.0
    compensated: flag("firmware scales the duty cycle to the voltage (delivers the command until the duty "
                      "cycle saturates)") = False

    @property
    def active(self) -> bool:
        return self.voltage_start != self.voltage_full or self.sag_rate > 0


@dataclass(**_SECTION)
class Mocap:
    """The motion-capture system the lab computer reads."""

    rate: num("Hz", "frames a second (null: every control step)", optional=True, gt=0, le=10_000) = None
    latency: num("s", "age of a frame when it reaches the controller", ge=0, le=1) = 0.0
    position_noise: num("m", "standard deviation, each axis", ge=0, le=1) = 0.0
    attitude_noise: num("rad", "standard deviation of a small rotation, each axis", ge=0, le=1) = 0.0
    dropout: num("1", "probability that a frame is lost (the last one is held)", ge=0, le=0.99) = 0.0

    @property
    def active(self) -> bool:
        return (self.rate is not None or self.latency > 0 or self.position_noise > 0
                or self.attitude_noise > 0 or self.dropout > 0)


@dataclass(**_SECTION)
class Imu:
    """The gyroscope and accelerometer the onboard loop reads."""

    gyro_noise: num("rad/s", "standard deviation a sample", ge=0, le=10) = 0.0
    gyro_bias: vec(3, "rad/s", "constant offset, body frame", ge=-10, le=10) = (0.0, 0.0, 0.0)
    accel_noise: num("m/s^2", "standard deviation a sample", ge=0, le=100) = 0.0
    accel_bias: vec(3, "m/s^2", "constant offset, body frame", ge=-100, le=100) = (0.0, 0.0, 0.0)
    latency: num("s", "age of a gyro and accelerometer sample when the loop reads it", ge=0, le=1) = 0.0

    @property
    def active(self) -> bool:
        return (self.gyro_noise > 0 or self.accel_noise > 0 or any(self.gyro_bias) or any(self.accel_bias)
                or self.latency > 0)


@dataclass(**_SECTION)
class Estimator:
    """What the controller sees of the vehicle's state."""

    type: Annotated[Literal[ESTIMATORS], Field(
        description="the true state, a Kalman filter on mocap position, or one that also integrates the "
                    "accelerometer")] = "truth"
    acceleration_std: num("m/s^2", "process noise of the Kalman filters", gt=0, le=1000) = 5.0

    @property
    def active(self) -> bool:
        return self.type != "truth"


def _estimator_shorthand(value):
    """`"estimator": "kalman"` is `{"type": "kalman"}`."""
    return {"type": value} if isinstance(value, str) else value


@dataclass(**_SECTION)
class Radio:
    """The offboard command link."""

    latency: num("s", "lab computer to vehicle", ge=0, le=1) = 0.0


def _is_parameter(key: str) -> str:
    if key not in parameter_keys():
        raise ValueError(f"names no parameter{did_you_mean(key, parameter_keys())}")
    return key


@dataclass(frozen=True, config=ConfigDict(extra="forbid", title="quadsim profile"))
class Profile:
    """A world the vehicle flies in: every effect, off by default (today's physics). `names`
    lists the profiles merged into it; `sources` maps dotted keys to where their values come from."""

    names: SkipJsonSchema[tuple[str, ...]] = ("ideal",)
    description: Annotated[Text, Field(description="what the profile is for")] = dataclasses.field(
        default="", compare=False)
    comment: Annotated[Text, Field(description="a note, not used")] = dataclasses.field(
        default="", compare=False, repr=False)
    seed: Annotated[int, Field(strict=True, ge=0, description="seeds the flight's one random generator")] = 0
    payload: Payload = dataclasses.field(default_factory=Payload)
    aero: Aero = dataclasses.field(default_factory=Aero)
    wind: Wind = dataclasses.field(default_factory=Wind)
    motors: Motors = dataclasses.field(default_factory=Motors)
    battery: Battery = dataclasses.field(default_factory=Battery)
    mocap: Mocap = dataclasses.field(default_factory=Mocap)
    imu: Imu = dataclasses.field(default_factory=Imu)
    estimator: Annotated[Estimator, BeforeValidator(_estimator_shorthand,
                                                    json_schema_input_type=Estimator | Literal[ESTIMATORS]),
                         Field(description="an estimator object, or its type alone")] = dataclasses.field(
        default_factory=Estimator)
    architecture: Annotated[Literal[ARCHITECTURES], Field(
        description="onboard: the whole controller at the control rate, on the estimate's position and velocity "
                    "and the vehicle's own attitude; offboard: position loop at the mocap rate over a radio")] = \
        "onboard"
    radio: Radio = dataclasses.field(default_factory=Radio)
    goal_tolerance: num("m", "how near the goal a flight must settle to reach it (null: SimConfig's)",
                        optional=True, gt=0, le=5) = None
    sources: Annotated[dict[Annotated[Text, AfterValidator(_is_parameter)], Annotated[Text, Field(min_length=1)]],
                       Field(description="where each parameter's value comes from, by dotted key (aero.k_d)",
                             json_schema_extra=lambda s: s.update(propertyNames={"enum": parameter_keys()}))] = \
        dataclasses.field(default_factory=dict, compare=False)

    @property
    def name(self) -> str:
        return "+".join(self.names)

    @property
    def is_ideal(self) -> bool:
        """True when nothing differs from today's physics and sensing: the loop's fast path."""
        return (not (self.payload.active or self.aero.active or self.wind.active or self.motors.active
                     or self.battery.active or self.mocap.active or self.imu.active or self.estimator.active)
                and self.architecture == "onboard")


PROFILE = TypeAdapter(Profile)


def _section_fields(cls) -> dict:
    """{name: the section class or None} of a profile dataclass's fields, in order."""
    return {name: f.annotation if dataclasses.is_dataclass(f.annotation) else None
            for name, f in cls.__pydantic_fields__.items()}


def parameter_keys(cls=Profile, prefix: str = "") -> list[str]:
    """Every dotted parameter key under `cls` (`payload.mass`, `wind.gusts.speed`, ...): the keys a
    source is given for (not `description`, `seed`, `sources` or `names`)."""
    keys = []
    for name, section in _section_fields(cls).items():
        if section is not None:
            keys += parameter_keys(section, f"{prefix}{name}.")
        elif cls is not Profile or name not in (*META_KEYS, "names"):
            keys.append(prefix + name)
    return keys
