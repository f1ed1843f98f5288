"""A profile's disturbances in the environments, and their per-episode randomisation.

    profile=    what the CLI's --profile takes (quadsim.profiles.as_profile): a shipped name,
                a path, a dict, a Profile, or a list of those merged in order
    randomize=  {"payload.mass": (0.0, 0.005), "wind.steady.0": (-2.0, 2.0), ...}: each key a
                numeric profile key (an index for a vector element, as `sweep --vary` takes),
                drawn uniformly in [lo, hi] from the episode's generator at every reset, in
                the order given, after the task's start

Supported, each acting on the physics inside the compiled step:
    payload.mass, payload.offset     a point mass welded to the body (the model's; the
                                     controller's Vehicle, the hover action, never see it)
    aero.rotor_drag, aero.k_d, aero.k_z, aero.body_drag, wind.steady, wind.gusts, wind.dryden
                                     rotor and body drag in the wind (quadsim.physics.aero),
                                     applied every physics step; gusts and turbulence drawn at
                                     reset for the whole episode (quadsim.physics.wind)
    motors.thrust_scale              each rotor's thrust factor
    motors.time_constant             the rotors' first-order lag
    mocap.position_noise, mocap.attitude_noise
                                     observation noise: white, drawn at reset for the episode
Everything else (wind zones, ground effect, motor delay and noise, battery, mocap rate,
latency and dropout, IMU, estimator, architecture, radio, goal tolerance) is a ProfileError
naming the keys. The profile's `seed` is not used: episodes are seeded through reset(seed=).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import replace

import numpy as np

from quadsim.errors import ProfileError
from quadsim.profiles import as_profile, with_value
from quadsim.profiles.schema import Profile, parameter_keys

SUPPORTED = ("payload.mass", "payload.offset", "aero.rotor_drag", "aero.k_d", "aero.k_z", "aero.body_drag",
             "wind.steady", "wind.gusts.", "wind.dryden.", "motors.thrust_scale", "motors.time_constant",
             "mocap.position_noise", "mocap.attitude_noise")
IDEAL = Profile()


def _value(profile: Profile, key: str):
    node = profile
    for part in key.split("."):
        node = getattr(node, part)
    return node


def _supported(key: str) -> bool:
    return any(key == s or (s.endswith(".") and key.startswith(s)) for s in SUPPORTED)


class Disturbances:
    """The checked profile and randomisation of an environment; episode(rng) -> the Profile
    of one episode (the profile itself when nothing is randomised)."""

    def __init__(self, profile=None, randomize: dict | None = None):
        with warnings.catch_warnings():  # here the mocap noise is the observation's, estimator or not
            warnings.filterwarnings("ignore", message=".*the mocap settings reach the controller only")
            self.profile = as_profile(profile) or IDEAL
        self.ranges = {}
        for key, bounds in (randomize or {}).items():
            try:
                lo, hi = (float(b) for b in bounds)
            except (TypeError, ValueError):
                raise ProfileError(f"randomize[{key!r}]: pass a (low, high) pair of numbers, got {bounds!r}") from None
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ProfileError(f"randomize[{key!r}]: pass finite low <= high, got ({lo:g}, {hi:g})")
            base = key.rsplit(".", 1)[0] if key.rsplit(".", 1)[-1].isdigit() else key
            if not _supported(base):
                raise ProfileError(f"randomize[{key!r}]: the environments randomise only "
                                   f"{', '.join(s.rstrip('.') + ('.*' if s.endswith('.') else '') for s in SUPPORTED)}")
            for v in (lo, hi):  # a key or value the profile schema rejects fails here, once
                try:
                    with_value(self.profile, key, v)
                except ProfileError as e:
                    raise ProfileError(f"randomize[{key!r}]: {str(e).split(': ', 1)[-1]}") from None
            self.ranges[key] = (lo, hi)
        unsupported = [k for k in parameter_keys() if not _supported(k) and _value(self.profile, k) != _value(IDEAL, k)]
        if unsupported:
            raise ProfileError(f"profile {self.profile.name}: the environments do not model {', '.join(unsupported)}; "
                               f"they support {', '.join(s.rstrip('.') for s in SUPPORTED)} (quadsim.envs.disturbances)")
        self.widest = self._widest()

    def _widest(self) -> Profile:
        """The profile with every randomised key at its high end: which effects are ever on."""
        p = self.profile
        for key, (lo, hi) in self.ranges.items():
            p = with_value(p, key, hi if abs(hi) >= abs(lo) else lo)
        return p

    @property
    def payload(self) -> bool:
        return self.widest.payload.active or any(k.startswith("payload.") for k in self.ranges)

    @property
    def drag(self) -> bool:
        a = self.widest.aero
        return a.rotor_drag or any(a.body_drag)

    @property
    def per_copy_model(self) -> bool:
        """Whether a copy's model changes between episodes (payload, motor lag)."""
        return any(k.startswith(("payload.", "motors.time_constant")) for k in self.ranges)

    @property
    def noise(self) -> bool:
        m = self.widest.mocap
        return m.position_noise > 0 or m.attitude_noise > 0 or any(k.startswith("mocap.") for k in self.ranges)

    @property
    def gusty(self) -> bool:
        """Whether the wind changes within an episode (gusts, turbulence)."""
        return self.widest.wind.gusts.active or self.widest.wind.dryden.active

    def model_profile(self) -> Profile:
        """The profile the model is compiled with: a payload body whenever one may be drawn."""
        p = self.profile
        if self.payload and not p.payload.active:
            p = replace(p, payload=replace(p.payload, mass=max(self.widest.payload.mass, 1e-6)))
        return p

    def episode(self, rng: np.random.Generator) -> tuple[Profile, dict]:
        """(the episode's profile, {key: the value drawn})."""
        p, drawn = self.profile, {}
        for key, (lo, hi) in self.ranges.items():
            drawn[key] = float(rng.uniform(lo, hi))
            p = with_value(p, key, drawn[key])
        return p, drawn


def drag_row(profile: Profile) -> tuple[float, float, float, float, float]:
    """[k_d, k_z, c_x, c_y, c_z] of quadsim.envs.kernel.aero_force (rotor drag off: k's 0)."""
    a = profile.aero
    k_d, k_z = (a.k_d, a.k_z) if a.rotor_drag else (0.0, 0.0)
    return (k_d, k_z, *a.body_drag)
