"""Profiles: the world a flight meets (payload, aerodynamics, wind, motors, battery, sensors,
estimator, architecture), as named, composable, seeded JSON files.

    load_profile("lab")                      a shipped profile (quadsim/profiles/*.json)
    load_profile("lab", "my_wind.json")      later ones override earlier ones, key by key
    load_profile({"wind": {"steady": [2, 0, 0]}})   a dict works like a file
    load_profile('{"wind": {"steady": [2, 0, 0]}}')  and so does inline JSON

A file holds any subset of the keys declared in quadsim.profiles.schema (`quadsim schema
profile` prints them as a JSON Schema), plus `description`, `comment`, `seed` and `sources` (an
object mapping dotted keys, `"aero.k_d"`, to where the value comes from; every parameter a
shipped profile sets has one). Files are checked one by one at the boundary: any problem is a
ProfileError naming the file, the key and the fix; an unknown key is an error (a misspelt effect
would otherwise fly silently without it) that suggests the closest known key.

Wind acts on a Crazyflie through rotor drag, so a profile whose files set any wind key gets
rotor drag (RotorPy's coefficients, the schema's defaults) unless one of them sets
aero.rotor_drag or aero.body_drag.

It imports quadsim.world (reading JSON files, the shared field types) and the bottom modules
only; quadsim.physics and quadsim.sim read its schema.
"""

import dataclasses
import json
import warnings
from pathlib import Path

from pydantic import BeforeValidator

from quadsim.errors import ProfileError
from quadsim.profiles.schema import PROFILE, Profile, parameter_keys
from quadsim.world.fields import did_you_mean, validated
from quadsim.world.files import parse_json, read_json_file, resolve_shipped

PROFILES_DIR = Path(__file__).parent
WIND_DRAG_SOURCE = ("quadsim: a profile that sets wind gets rotor drag, through which wind acts on a real "
                    "Crazyflie (RotorPy's Multirotor and Crazyflie coefficients), unless it sets aero.rotor_drag "
                    "or aero.body_drag")

__all__ = ["Profile", "as_profile", "load_profile", "shipped_profiles", "profile_layer", "with_value", "PROFILES_DIR"]


def shipped_profiles() -> list[Path]:
    return sorted(PROFILES_DIR.glob("*.json"))


def resolve_profile_path(name: str | Path) -> Path:
    """A path as given, or the name of a shipped profile (`lab`, `lab.json`)."""
    return resolve_shipped(name, PROFILES_DIR, "profile", ProfileError)


def read_profile_file(name: str | Path) -> tuple[str, dict]:
    """(name, checked layer) of a profile file, a shipped profile or inline JSON (a string that
    starts with '{' and names no file): the keys it sets, validated, nothing filled in."""
    if isinstance(name, str) and name.lstrip().startswith("{") and not Path(name).exists():
        data = parse_json(name, "inline profile", ProfileError, "profiles")
        compact = json.dumps(data, separators=(",", ":"))
        return compact, profile_layer(data, f"inline profile {compact}")
    path = resolve_profile_path(name)
    data = read_json_file(path, ProfileError, "profiles", "a profile needs at least {}")
    return path.stem, profile_layer(data, str(path))


def profile_layer(data, source: str = "<profile>") -> dict:
    """Check a decoded profile (any subset of the schema's keys) and return the keys it sets with
    their validated values: vectors as tuples, the estimator shorthand `"kalman"` as {"type":
    "kalman"}. Raises ProfileError."""
    if isinstance(data, dict) and "names" in data:  # the files' names: set by load_profile alone
        raise ProfileError(f"{source}: unknown key 'names'; a profile's names are those of its files")
    return _set_keys(validated(PROFILE, data, source, ProfileError, "key"), data)


def _set_keys(obj, raw: dict) -> dict:
    """The keys `raw` sets, with their values as `obj` (raw, validated) holds them."""
    out = {}
    for key, value in raw.items():
        got = getattr(obj, key)
        if dataclasses.is_dataclass(got):
            for rule in obj.__pydantic_fields__[key].metadata:  # a shorthand, as the keys it sets
                if isinstance(rule, BeforeValidator):
                    value = rule.func(value)
            out[key] = _set_keys(got, value)
        else:
            out[key] = got
    return out


def load_profile(*specs) -> Profile:
    """The Profile of `specs` (names of shipped profiles, paths, inline JSON or dicts) merged in
    order over the ideal defaults; no specs gives `ideal`."""
    names, layers = [], []
    for i, spec in enumerate(specs):
        if isinstance(spec, dict):
            name, layer = f"<dict {i}>", profile_layer(spec, f"profile dict {i}")
        else:
            name, layer = read_profile_file(spec)
        names.append(name)
        layers.append(layer)
    merged = {}
    for layer in layers:
        merged = _merge(merged, layer)
    if any(layer.get("wind") for layer in layers) and not any(
            k in layer.get("aero", {}) for layer in layers for k in ("rotor_drag", "body_drag")):
        merged = _with_wind_drag(merged)
    profile = dataclasses.replace(_build(merged, names), names=tuple(names) or ("ideal",))
    _warn_inert(profile)
    return profile


def _with_wind_drag(layer: dict) -> dict:
    return _merge(layer, {"aero": {"rotor_drag": True}, "sources": {"aero.rotor_drag": WIND_DRAG_SOURCE}})


def _build(layer: dict, names) -> Profile:
    return validated(PROFILE, layer, f"profile {' + '.join(map(str, names)) or 'ideal'}", ProfileError, "key")


def _warn_inert(profile: Profile) -> None:
    """Warn about settings that this profile's other settings leave without effect, so that a
    sweep over them does not fly the same flight twice in silence."""
    where = " + ".join(profile.names)
    if profile.wind.active and not (profile.aero.rotor_drag or any(profile.aero.body_drag)):
        warnings.warn(f"profile {where}: the wind reaches the vehicle only through drag, which aero.rotor_drag "
                      "false turns off; set aero.rotor_drag or aero.body_drag, or it changes nothing", stacklevel=3)
    if profile.mocap.active and not profile.estimator.active and profile.architecture == "onboard":
        warnings.warn(f"profile {where}: the mocap settings reach the controller only through an estimator "
                      "or the offboard architecture; set estimator.type or architecture, or they change nothing",
                      stacklevel=3)


def as_profile(spec) -> Profile | None:
    """What `profile=` accepts in Python: None (ideal), a Profile, a shipped name, a path, inline
    JSON, a dict, or a list of those (merged in order)."""
    if spec is None or isinstance(spec, Profile):
        return spec
    if isinstance(spec, (list, tuple)):
        return load_profile(*spec)
    return load_profile(spec)


def with_value(profile: Profile, key: str, value: float) -> Profile:
    """`profile` with one numeric parameter replaced: `key` is dotted, with an index for a vector
    element (`wind.steady.0`, `motors.thrust_scale.2`); what `sweep --vary` sets. Checked as a file
    is. Wind set on a profile with still air and no drag brings rotor drag, as in a file."""
    parts = key.split(".")
    index = int(parts[-1]) if parts[-1].isdigit() else None
    path = parts[:-1] if index is not None else parts
    node = profile
    for p in path:
        if not hasattr(node, p) or p in ("names", "sources"):
            raise ProfileError(f"--vary {key}: no such key{did_you_mean('.'.join(path), parameter_keys())}")
        node = getattr(node, p)
    if index is not None:
        if not isinstance(node, tuple) or index >= len(node):
            raise ProfileError(f"--vary {key}: '{'.'.join(path)}' has no element {index}")
        leaf = [*node[:index], value, *node[index + 1:]]
    else:
        leaf = value
    layer: dict = {path[-1]: leaf}
    for p in reversed(path[:-1]):
        layer = {p: layer}
    merged = _merge(_as_layer(profile), profile_layer(layer, f"--vary {key}"))
    still = not (profile.wind.active or profile.aero.rotor_drag or any(profile.aero.body_drag))
    if path[0] == "wind" and still:
        merged = _with_wind_drag(merged)
    return dataclasses.replace(_build(merged, profile.names), names=profile.names)


def _as_layer(profile: Profile) -> dict:
    """A built profile back as a layer that sets every key."""
    return {k: v for k, v in dataclasses.asdict(profile).items() if k != "names"}


def _merge(base: dict, layer: dict) -> dict:
    """Deep merge: sections merge key by key, everything else (numbers, vectors, zones) is replaced."""
    out = dict(base)
    for k, v in layer.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out
