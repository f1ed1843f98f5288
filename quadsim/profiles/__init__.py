"""Profiles: the world a flight meets (payload, aerodynamics, wind, motors, battery, sensors,
estimator, architecture), as named, composable, seeded JSON files.

    load_profile("lab")                      a shipped profile (quadsim/profiles/*.json)
    load_profile("lab", "my_wind.json")      later ones override earlier ones, key by key
    load_profile({"wind": {"steady": [2, 0, 0]}})   a dict works like a file

A file holds any subset of the keys in quadsim.profiles.schema, plus `description`, `seed` and
`sources` (an object mapping dotted keys, `"aero.k_d"`, to where the value comes from; every
parameter a shipped profile sets has one). Files are checked one by one at the boundary: any
problem is a ProfileError naming the file, the key and the fix; an unknown key is an error (a
misspelt effect would otherwise fly silently without it) that suggests the closest known key.

It imports quadsim.world (reading JSON files) and the bottom modules only; quadsim.physics and
quadsim.sim read its schema.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import fields, replace
from pathlib import Path

from quadsim.errors import ProfileError
from quadsim.profiles.schema import Profile, parameter_keys
from quadsim.world.files import read_json_file, resolve_shipped
from quadsim.world.validate import _kind, did_you_mean

PROFILES_DIR = Path(__file__).parent
SPECIAL_KEYS = ("description", "seed", "sources", "comment")

__all__ = ["Profile", "as_profile", "load_profile", "shipped_profiles", "profile_layer", "with_value", "PROFILES_DIR"]


def shipped_profiles() -> list[Path]:
    return sorted(PROFILES_DIR.glob("*.json"))


def resolve_profile_path(name: str | Path) -> Path:
    """A path as given, or the name of a shipped profile (`lab`, `lab.json`)."""
    return resolve_shipped(name, PROFILES_DIR, "profile", ProfileError)


def read_profile_file(name: str | Path) -> tuple[str, dict]:
    """(name, checked layer) of a profile file: the keys it sets, validated, nothing filled in."""
    path = resolve_profile_path(name)
    data = read_json_file(path, ProfileError, "profiles", "a profile needs at least {}")
    return path.stem, profile_layer(data, str(path))


def profile_layer(data, source: str = "<profile>") -> dict:
    """Check a decoded profile (any subset of the schema's keys) and return it normalised: vectors
    as tuples, the estimator shorthand `"kalman"` as {"type": "kalman"}. Raises ProfileError."""
    if not isinstance(data, dict):
        raise ProfileError(f"{source}: the top level must be a JSON object, got {_kind(data)}")
    return _check_section(data, Profile, "", source)


def load_profile(*specs) -> Profile:
    """The Profile of `specs` (names of shipped profiles, paths, or dicts) merged in order over the
    ideal defaults; no specs gives `ideal`."""
    names, merged = [], {}
    for i, spec in enumerate(specs):
        if isinstance(spec, dict):
            name, layer = f"<dict {i}>", profile_layer(spec, f"profile dict {i}")
        else:
            name, layer = read_profile_file(spec)
        names.append(name)
        merged = _merge(merged, layer)
    profile = replace(_build(Profile, merged), names=tuple(names) or ("ideal",))
    _warn_inert(profile)
    return profile


def _warn_inert(profile: Profile) -> None:
    """Warn about settings that this profile's other settings leave without effect, so that a
    sweep over them does not fly the same flight twice in silence."""
    where = " + ".join(profile.names)
    if profile.wind.active and not (profile.aero.rotor_drag or any(profile.aero.body_drag)):
        warnings.warn(f"profile {where}: the wind reaches the vehicle only through drag; set aero.rotor_drag "
                      "or aero.body_drag, or it changes nothing", stacklevel=3)
    if profile.mocap.active and not profile.estimator.active and profile.architecture == "onboard":
        warnings.warn(f"profile {where}: the mocap settings reach the controller only through an estimator "
                      "or the offboard architecture; set estimator.type or architecture, or they change nothing",
                      stacklevel=3)
    if profile.plugin == "offboard" and profile.architecture != "offboard":
        warnings.warn(f"profile {where}: plugin 'offboard' places a plug-in controller on the lab computer of the "
                      "offboard architecture; set architecture 'offboard', or it changes nothing", stacklevel=3)


def as_profile(spec) -> Profile | None:
    """What `profile=` accepts in Python: None (ideal), a Profile, a shipped name, a path, a
    dict, or a list of those (merged in order)."""
    if spec is None or isinstance(spec, Profile):
        return spec
    if isinstance(spec, (list, tuple)):
        return load_profile(*spec)
    return load_profile(spec)


def with_value(profile: Profile, key: str, value: float) -> Profile:
    """`profile` with one numeric parameter replaced: `key` is dotted, with an index for a vector
    element (`wind.steady.0`, `motors.thrust_scale.2`); what `sweep --vary` sets. Checked as a file is."""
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
        node = node[:index] + (value,) + node[index + 1:]
        leaf = list(node)
    else:
        leaf = value
    layer: dict = {path[-1]: leaf}
    for p in reversed(path[:-1]):
        layer = {p: layer}
    checked = profile_layer(layer, f"--vary {key}")
    return replace(_build(Profile, _merge(_as_layer(profile), checked)), names=profile.names,
                   sources=profile.sources)


def _as_layer(obj) -> dict:
    """A built dataclass back as a nested layer (the inverse of _build)."""
    out = {}
    for f in fields(obj):
        kind = f.metadata.get("kind")
        v = getattr(obj, f.name)
        if kind == "section":
            out[f.name] = _as_layer(v)
        elif kind is not None:
            out[f.name] = v
    out.pop("names", None)
    return out


def _merge(base: dict, layer: dict) -> dict:
    """Deep merge: sections merge key by key, everything else (numbers, vectors, zones) is replaced."""
    out = dict(base)
    for k, v in layer.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _build(cls, layer: dict):
    kwargs = {}
    for f in fields(cls):
        if f.name not in layer:
            continue
        v = layer[f.name]
        kwargs[f.name] = _build(f.metadata["cls"], v) if f.metadata.get("kind") == "section" else v
    return cls(**kwargs)


def _check_section(data: dict, cls, prefix: str, source: str) -> dict:
    known = {f.name: f for f in fields(cls) if f.metadata.get("kind") is not None}
    top = cls is Profile
    out = {}
    for key, value in data.items():
        where = prefix + key
        if top and key == "comment":
            continue
        if top and key == "sources":
            out["sources"] = _check_sources(value, source)
            continue
        if key not in known:
            options = [prefix + k for k in known] + ([*SPECIAL_KEYS] if top else [])
            raise ProfileError(f"{source}: unknown key '{where}'{did_you_mean(where, options)}; "
                               f"known keys here: {', '.join(sorted(known))}")
        out[key] = _check_value(value, known[key], where, source)
    return out


def _check_value(value, f, where: str, source: str):
    meta = f.metadata
    kind = meta["kind"]
    if kind == "section":
        cls = meta["cls"]
        if isinstance(value, str) and any(g.name == "type" for g in fields(cls)):
            value = {"type": value}  # "estimator": "kalman"
        if not isinstance(value, dict):
            raise ProfileError(f"{source}: key '{where}' must be an object of {', '.join(g.name for g in fields(cls))}, "
                               f"got {_kind(value)}")
        return _check_section(value, cls, where + ".", source)
    if kind == "number":
        if value is None and meta["optional"]:
            return None
        return _number(value, meta, where, source)
    if kind == "vector":
        n = meta["n"]
        if not isinstance(value, list) or len(value) != n:
            raise ProfileError(f"{source}: key '{where}' must be a list of {n} numbers ({meta['unit']}), got {_kind(value)}")
        return tuple(_number(v, meta, f"{where}[{i}]", source) for i, v in enumerate(value))
    if kind == "bool":
        if not isinstance(value, bool):
            raise ProfileError(f"{source}: key '{where}' must be true or false, got {_kind(value)}")
        return value
    if kind == "choice":
        if value not in meta["options"]:
            raise ProfileError(f"{source}: key '{where}' must be one of {', '.join(meta['options'])}, "
                               f"got {_kind(value)}{did_you_mean(str(value), meta['options'])}")
        return value
    if kind == "seed":
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ProfileError(f"{source}: key '{where}' must be a non-negative whole number, got {_kind(value)}")
        return value
    if kind == "text":
        if not isinstance(value, str):
            raise ProfileError(f"{source}: key '{where}' must be a string, got {_kind(value)}")
        return value
    if kind == "zones":
        return _check_zones(value, where, source)
    raise AssertionError(kind)


def _number(value, meta: dict, where: str, source: str) -> float:
    unit = f" {meta['unit']}" if meta["unit"] != "1" else ""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProfileError(f"{source}: key '{where}' must be a number{unit and ' (' + unit.strip() + ')'}, got {_kind(value)}")
    if not math.isfinite(value):
        raise ProfileError(f"{source}: key '{where}' must be finite, got {value}")
    lo, hi = meta.get("lo"), meta.get("hi")
    if lo is not None and (value < lo or (meta.get("open_lo") and value == lo)):
        bound = f"> {lo:g}" if meta.get("open_lo") else f">= {lo:g}"
        raise ProfileError(f"{source}: key '{where}' must be {bound}{unit}, got {value:g}")
    if hi is not None and value > hi:
        raise ProfileError(f"{source}: key '{where}' must be <= {hi:g}{unit}, got {value:g}")
    return float(value)


def _check_zones(value, where: str, source: str) -> tuple:
    if not isinstance(value, list):
        raise ProfileError(f"{source}: key '{where}' must be a list of {{\"extents\": [xmin, xmax, ymin, ymax, zmin, zmax]}}, "
                           f"got {_kind(value)}")
    zones = []
    meta = dict(unit="m", lo=None, hi=None)
    for i, z in enumerate(value):
        w = f"{where}[{i}]"
        if not isinstance(z, dict) or set(z) != {"extents"}:
            raise ProfileError(f"{source}: key '{w}' must be an object with only 'extents', got {_kind(z)}")
        e = z["extents"]
        if not isinstance(e, list) or len(e) != 6:
            raise ProfileError(f"{source}: key '{w}.extents' must be a list of 6 numbers, got {_kind(e)}")
        e = tuple(_number(v, meta, f"{w}.extents[{j}]", source) for j, v in enumerate(e))
        for axis, lo, hi in zip("xyz", e[0::2], e[1::2]):
            if lo >= hi:
                raise ProfileError(f"{source}: key '{w}.extents': {axis}min {lo:g} must be less than {axis}max {hi:g}")
        zones.append(e)
    return tuple(zones)


def _check_sources(value, source: str) -> dict:
    if not isinstance(value, dict):
        raise ProfileError(f"{source}: key 'sources' must be an object mapping dotted keys to where their values "
                           f"come from, got {_kind(value)}")
    known = parameter_keys()
    for key, text in value.items():
        if key not in known:
            raise ProfileError(f"{source}: key 'sources.{key}' names no parameter{did_you_mean(key, known)}")
        if not isinstance(text, str) or not text.strip():
            raise ProfileError(f"{source}: key 'sources.{key}' must be a non-empty string (where the value comes from)")
    return dict(value)
