"""A fit as a profile file: the base profile's keys, the identified ones replaced, and for every
parameter the fit tried a source that says what it found (value, uncertainty, how, the fit's
residuals) or why the base's value stands.

The file is built from the base profiles' JSON (the format quadsim.profiles reads), checked by
loading it before it is written, and written atomically.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

from quadsim.atomic import FileKind, write_atomically
from quadsim.fit.estimates import FitResult
from quadsim.profiles import _merge as merge_layers  # the one deep merge of profile layers
from quadsim.profiles import load_profile, resolve_profile_path
from quadsim.profiles.schema import Profile


def _is_profile(head: bytes) -> bool:
    """Whether a file's bytes are a profile's JSON: an object of profile keys only."""
    try:
        data = json.loads(head)
    except ValueError:  # not JSON, not UTF-8, or longer than a profile is
        return False
    return isinstance(data, dict) and set(data) <= {f.name for f in dataclasses.fields(Profile)}


PROFILE = FileKind("a profile (a JSON object of profile keys)", owns=_is_profile, probe=1 << 20)  # what -o replaces

UNITS = {"payload.mass": "kg", "payload.offset": "m", "motors.time_constant": "s", "motors.thrust_scale": "",
         "aero.k_d": "kg/rad", "aero.k_z": "kg/rad", "aero.body_drag": "N/(m/s)^2", "battery.voltage_start": "V",
         "battery.sag_rate": "V/s", "battery.compensated": "", "mocap.latency": "s", "mocap.position_noise": "m",
         "mocap.rate": "Hz", "mocap.dropout": ""}
LIMITS = {"mocap.dropout": (0.0, 0.99)}  # the schema's bounds a fitted value is kept inside


def fitted_layer(result: FitResult, base_specs=()) -> dict:
    """The profile (a JSON object) of `result` over the base profiles `base_specs` (names or
    files, merged in order, as --profile merges them)."""
    layer, sources = {}, {}
    for spec in base_specs:
        data = json.loads(Path(resolve_profile_path(spec)).read_text())
        sources.update(data.pop("sources", {}))
        data.pop("comment", None)
        layer = merge_layers(layer, data)
    base_name = " + ".join(str(s) for s in base_specs) or "the schema's defaults (ideal)"
    logs = ", ".join(result.logs)
    residuals = "; ".join(f"{name} {value:.3g}" for name, value in result.residuals.items())
    for key, estimate in result.estimates.items():
        if estimate.identified:
            value = _clipped(key, estimate.value)
            _set(layer, key, value)
            sources[key] = (f"quadsim fit of {logs}: {_shown(value, estimate.sigma, UNITS.get(key, ''))}; "
                            f"{estimate.how}" + (f"; residuals: {residuals}" if residuals and "equation" in
                                                 estimate.how else ""))
        else:
            kept = sources.get(key)
            why = estimate.how.split("not identified: ")[-1]
            sources[key] = (f"not identified by quadsim fit of {logs}: {why}; the value of {base_name}"
                            + (f" ({kept})" if kept else ""))
    if result.estimates["aero.k_d"].identified:
        _set(layer, "aero.rotor_drag", True)
        sources["aero.rotor_drag"] = "quadsim fit: the logs show rotor drag (aero.k_d)"
    identified = ", ".join(result.identified) or "nothing"
    layer["description"] = (f"Fitted by quadsim fit from {logs} over {base_name}: identified {identified}; "
                            f"{result.seconds:.1f} s of flight" + (f"; residuals: {residuals}" if residuals else ""))
    layer["sources"] = dict(sorted(sources.items()))
    return {"description": layer.pop("description"), **layer}


def write_fitted_profile(result: FitResult, path: str | Path, base_specs=(), force: bool = False) -> Path:
    """Write `result` as a profile file at `path` (checked by loading it first) and return it;
    an existing file that is not a profile is refused unless `force`."""
    layer = fitted_layer(result, base_specs)
    load_profile(layer)  # a ProfileError here is a bug of the fit, not the user's
    path = Path(path)
    write_atomically(path, (json.dumps(layer, indent=2) + "\n").encode(), kind=PROFILE, force=force)
    return path


def _set(layer: dict, key: str, value) -> None:
    *sections, leaf = key.split(".")
    node = layer
    for s in sections:
        node = node.setdefault(s, {})
    node[leaf] = list(value) if isinstance(value, tuple) else value


def _clipped(key: str, value):
    if isinstance(value, tuple):
        return tuple(_round(max(v, 0.0)) if key == "motors.thrust_scale" else _round(v) for v in value)
    if isinstance(value, bool) or value is None:
        return value
    lo, hi = LIMITS.get(key, (0.0, math.inf))
    return _round(min(max(value, lo), hi))


def _round(x: float) -> float:
    return float(f"{x:.6g}")


def _shown(value, sigma, unit: str) -> str:
    """'0.0065 +- 2e-06 kg', '[0.004, -0.006, 0] +- [...] m', 'true'."""
    if isinstance(value, bool):
        return json.dumps(value)
    if value is None:
        return "null (every control step)"
    if isinstance(value, (list, tuple)):
        v = "[" + ", ".join(f"{x:.4g}" for x in value) + "]"
        s = "[" + ", ".join(f"{x:.2g}" for x in sigma) + "]" if isinstance(sigma, (list, tuple)) else ""
        return f"{v} +- {s} {unit}".strip() if s else f"{v} {unit}".strip()
    return f"{value:.4g} +- {sigma:.2g} {unit}".strip() if sigma is not None else f"{value:.4g} {unit}".strip()
