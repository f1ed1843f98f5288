"""SimConfig: the loop's settings, checked when built, and the bound on what one flight may cost."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

from quadsim.control.se3 import Gains
from quadsim.errors import SimConfigError
from quadsim.limits import MAX_PHYSICS_STEPS, MAX_STEPS, check_count, check_flight_time
from quadsim.sim.jit import ENGINES


@dataclass(frozen=True)
class SimConfig:
    """control_rate: Hz. physics_timestep: s (None: the model's, 0.002); must divide the
    control period. The flight ends at the goal once the reference is over and the vehicle is
    within goal_tolerance (m) of its final point at under goal_speed (m/s); it times out
    settle_time (s) after the reference ends. Faster than max_speed (m/s) or max_body_rate
    (rad/s), or any non-finite state, is a divergence. engine: "python" runs the built-in
    controller in CPython; "numba" compiles it (the `fast` extra; seconds to compile the
    first time, cached on disk after that); "auto" picks (quadsim.sim.jit.resolve_engine). A plug-in
    controller always runs in CPython. Every field is checked here (SimConfigError)."""

    control_rate: float = 500.0
    physics_timestep: float | None = None
    goal_tolerance: float = 0.05
    goal_speed: float = 0.1
    settle_time: float = 5.0
    max_speed: float = 50.0
    max_body_rate: float = 100.0
    gains: Gains = field(default_factory=Gains)
    engine: str = "auto"

    def __post_init__(self):
        for name in ("control_rate", "goal_tolerance", "goal_speed", "max_speed", "max_body_rate"):
            _positive(name, getattr(self, name))
        if self.physics_timestep is not None:
            _positive("physics_timestep", self.physics_timestep)
        if not (_is_number(self.settle_time) and math.isfinite(self.settle_time) and self.settle_time >= 0):
            raise SimConfigError(f"SimConfig.settle_time {self.settle_time!r}: pass the seconds to wait at the "
                                 "goal after the reference ends, a finite number >= 0 (default 5)")
        if self.settle_time * self.control_rate > MAX_STEPS:
            raise SimConfigError(f"SimConfig.settle_time {self.settle_time:g} s: at {self.control_rate:g} Hz "
                                 f"that is more than the {MAX_STEPS} control steps a flight may take; pass at "
                                 f"most {MAX_STEPS / self.control_rate:g} s")
        check_flight_time(self.control_dt, f"SimConfig.control_rate {self.control_rate:g} Hz (--control-rate): one "
                                           "control period")
        if self.physics_timestep is not None:
            check_count(self.settle_time / self.physics_timestep, MAX_PHYSICS_STEPS,
                        f"SimConfig.physics_timestep {self.physics_timestep:g} s (--physics-timestep): the settle time "
                        f"of {self.settle_time:g} s alone", "physics steps", "MAX_PHYSICS_STEPS")
        if not isinstance(self.gains, Gains):
            raise SimConfigError(f"SimConfig.gains: pass a quadsim.Gains, got {type(self.gains).__name__}")
        if self.engine not in ENGINES:
            raise SimConfigError(f"SimConfig.engine {self.engine!r}: pass one of {', '.join(ENGINES)}")

    @property
    def control_dt(self) -> float:
        return 1.0 / self.control_rate

    def flight_steps(self, duration: float) -> int:
        """Control steps of a flight of a `duration` s reference, settle time included, checked
        before anything is allocated: SimConfigError when that is more than MAX_STEPS, LimitError
        when they would take more than MAX_PHYSICS_STEPS physics steps."""
        n = int(math.ceil((duration + self.settle_time) / self.control_dt)) + 1 \
            if math.isfinite(duration) else MAX_STEPS + 1
        if n > MAX_STEPS:
            raise SimConfigError(f"a reference of {duration:g} s at {self.control_rate:g} Hz is more than the "
                                 f"{MAX_STEPS} control steps a flight may take; fly a shorter trajectory "
                                 "or a lower control_rate")
        if self.physics_timestep is not None:
            check_count(n * round(self.control_dt / self.physics_timestep), MAX_PHYSICS_STEPS,
                        f"a reference of {duration:g} s at --physics-timestep {self.physics_timestep:g}",
                        "physics steps", "MAX_PHYSICS_STEPS")
        return n


def _is_number(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _positive(name: str, value) -> None:
    if not (_is_number(value) and math.isfinite(value) and value > 0):
        raise SimConfigError(f"SimConfig.{name} {value!r}: pass a finite number > 0 "
                             f"(default {SimConfig.__dataclass_fields__[name].default})")
