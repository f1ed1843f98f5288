"""What the map and profile declarations share: field types that carry their unit and bounds
into the JSON Schema, and pydantic's validation errors turned into quadsim's one line.

A declaration (quadsim.world.schema, quadsim.profiles.schema) is a set of pydantic models. Its
JSON Schema is what `quadsim schema` prints, and `validated` checks decoded JSON against the
models: the first error becomes one line naming the source, the field and the fix, phrased
from that same JSON Schema (types, lengths, bounds, units, keys, examples), so that no field
needs a message of its own. A validator that checks what a JSON Schema cannot (xmin < xmax)
raises ValueError with a predicate ("must be ...") or a clause ("xmin 1 must be ...").
"""

import difflib
import functools
import json
from typing import Annotated, Any, Optional

import numpy as np
from annotated_types import Len
from pydantic import AfterValidator, AllowInfNan, Field, Strict, TypeAdapter, ValidationError
from pydantic.json_schema import GenerateJsonSchema

# A finite JSON number: an integer is taken as a float, a boolean or a string is not.
Number = Annotated[float, Strict(), AllowInfNan(False)]
Text = Annotated[str, Strict()]
Flag = Annotated[bool, Strict()]


def num(unit: str, doc: str, *, optional: bool = False, **bounds) -> Any:
    """A number field in `unit` (SI; "1" for none) with pydantic bounds (gt, ge, lt, le);
    `optional` also takes null."""
    value = Annotated[Number, Field(**bounds)]
    return Annotated[Optional[value] if optional else value, described(unit, doc)]


def vec(n: int, unit: str, doc: str, **bounds) -> Any:
    """A list of `n` numbers in `unit`, each within `bounds` (gt, ge, lt, le); a tuple in Python."""
    return Annotated[tuple[Annotated[Number, Field(**bounds)], ...], Len(n, n), described(unit, doc)]


def described(unit: str, doc: str, **extra) -> Any:
    """A field's description with its unit, and the unit (and `extra`, e.g. a "noun" for the
    values of a list) as keywords of its JSON Schema, where error messages read them."""
    return Field(description=f"{doc} [{unit}]" if unit != "1" else doc, json_schema_extra={"unit": unit, **extra})


def first_disordered(extents: np.ndarray) -> tuple[int, str] | None:
    """(row, why) of the first of (N, 6) [xmin, xmax, ymin, ymax, zmin, zmax] rows that is not a
    box (a min not below its max, a span too large for a float); None if every row is a box.
    Vectorised: one call checks every block of a map."""
    e = np.asarray(extents, dtype=float).reshape(-1, 3, 2)
    with np.errstate(over="ignore"):
        bad = (e[:, :, 0] >= e[:, :, 1]) | ~np.isfinite(e[:, :, 1] - e[:, :, 0])
    if not bad.any():
        return None
    i, axis = (int(k) for k in np.argwhere(bad)[0])
    (lo, hi), name = e[i, axis], "xyz"[axis]
    if lo >= hi:
        return i, f"{name}min {lo:g} must be less than {name}max {hi:g}"
    return i, f"the {name} extent {lo:g} .. {hi:g} is too large to measure"


def _box(extents: tuple) -> tuple:
    problem = first_disordered(np.array(extents))
    if problem:
        raise ValueError(problem[1])
    return extents


# Six numbers; `Extents` also checks each min is below its max (the many blocks of a map are
# checked at once, with first_disordered, instead).
Box = Annotated[tuple[Number, ...], Len(6, 6),
                described("m", "an axis-aligned box [xmin, xmax, ymin, ymax, zmin, zmax], each min below its max")]
Extents = Annotated[Box, AfterValidator(_box)]


def closest(key: str, options) -> str | None:
    """The option closest to a misspelt key, if any is close."""
    close = difflib.get_close_matches(str(key), sorted(options), n=1)
    return close[0] if close else None


def did_you_mean(key: str, options) -> str:
    """' (did you mean 'X'?)' for the option closest to a misspelt key, else ''."""
    close = closest(key, options)
    return f" (did you mean '{close}'?)" if close else ""


def _in_words(value) -> str:
    """A JSON value in words, for 'got ...'."""
    if isinstance(value, bool):
        return f"boolean {json.dumps(value)}"
    if value is None:
        return "null"
    if isinstance(value, (int, float)):
        return f"number {value}"
    if isinstance(value, str):
        return f"string {json.dumps(value)}"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)}"
    return "an object"


def validated(adapter: TypeAdapter, data, source: str, error: type[Exception], noun: str):
    """`data` validated by `adapter`; else `error` with one line: `source`, then the first
    problem (an unknown key first: a typo explains the rest) in the words of the adapter's
    JSON Schema. `noun` is what a location is called ("field" in maps, "key" in profiles)."""
    try:
        return adapter.validate_python(data)
    except ValidationError as e:
        errors = e.errors(include_url=False)
        first = next((x for x in errors if x["type"] in _UNKNOWN), errors[0])
        raise error(f"{source}: {_message(first, _schema(adapter), data, noun)}") from None


class _Untitled(GenerateJsonSchema):
    """Fields without the titles pydantic makes of their names ("K D"): the key says it."""

    def field_title_should_be_set(self, schema) -> bool:
        return False


def json_schema(adapter: TypeAdapter) -> dict:
    """The JSON Schema (draft 2020-12) of a declaration, as `quadsim schema` prints it."""
    return {"$schema": GenerateJsonSchema.schema_dialect, **_schema(adapter)}


@functools.cache
def _schema(adapter: TypeAdapter) -> dict:
    return adapter.json_schema(schema_generator=_Untitled)


_UNKNOWN = ("extra_forbidden", "unexpected_keyword_argument")
_BOUNDS = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<", "less_than_equal": "<="}
_PREDICATES = ("must ", "is ", "names ")


def _message(err: dict, schema: dict, data, noun: str) -> str:
    """One pydantic error as quadsim's line (without the source)."""
    steps = _steps(schema, err["loc"])
    where, node = _where(steps), steps[-1]["node"]
    kind_, ctx, raw = err["type"], err.get("ctx") or {}, err["input"]
    if not where:
        return f"the top level must be a JSON object, got {_in_words(raw)}"
    field = f"{noun} '{where}'"
    parent = steps[-2]
    key = steps[-1]["key"]
    if kind_ in _UNKNOWN:
        known = list(parent["node"].get("properties", {}))
        if parent["variant"]:
            v = parent["variant"]
            return f"{field} is not a key of a {v}{did_you_mean(key, known)}; a {v} takes {', '.join(known)}"
        prefix = f"{_where(steps[:-1])}." if len(steps) > 2 else ""
        return (f"unknown {noun} '{where}'{did_you_mean(where, [prefix + k for k in known])}; "
                f"known {noun}s here: {', '.join(sorted(known))}")
    if kind_ == "missing":
        if len(steps) == 2:
            example = json.dumps(node.get("examples", ["..."])[0])
            return f"missing {noun} '{key}'; add \"{key}\": {example}"
        required = [k for k in parent["node"].get("required", []) if k != "type"]
        if parent["variant"]:
            v = parent["variant"]
            return f"{noun} '{_where(steps[:-1])}' ({v}) is missing '{key}'; a {v} needs {', '.join(required)}"
        got = f"an object without '{key}'" if isinstance(raw, dict) else _in_words(raw)
        return f"{noun} '{_where(steps[:-1])}' must be {_describe(parent['node'], schema)}, got {got}"
    if kind_ == "union_tag_invalid":
        disc, tags = node["discriminator"]["propertyName"], list(node["discriminator"]["mapping"])
        tag, what = raw.get(disc, ctx["tag"]), _singular(steps[-2]["key"])
        return (f"{noun} '{where}.{disc}' {_in_words(tag)} is not a {what} type{did_you_mean(tag, tags)}; "
                f"use one of {', '.join(tags)}")
    if kind_ in ("value_error", "assertion_error"):
        text = str(ctx.get("error", err["msg"]))
        return f"{field} {text}" if text.startswith(_PREDICATES) else f"{field}: {text}"
    if kind_ == "finite_number":
        return f"{field} must be finite, got {raw}"
    if kind_ in _BOUNDS and node.get("type") != "integer":
        if isinstance(key, int):  # an element: the whole list must be within the bounds
            holder = steps[-2]["node"]
            return (f"{noun} '{_where(steps[:-1])}' must be {_range(node, holder.get('unit'), holder.get('noun'))}, "
                    f"got {json.dumps(_raw(data, steps[:-1]))}")
        limit = next(iter(ctx.values()))
        return f"{field} must be {_bound(_BOUNDS[kind_], limit, node.get('unit'))}, got {raw:g}"
    options = node.get("enum", [])
    hint = did_you_mean(raw, options) if options and isinstance(raw, str) else ""
    return f"{field} must be {_describe(node, schema)}, got {_in_words(raw)}{hint}"


def _steps(schema: dict, loc: tuple) -> list[dict]:
    """The path of pydantic's error location through the JSON Schema: the root, then a step a
    key or index, each {"key", "node" (the sub-schema, references resolved), "variant" (the
    type tag of a tagged union member, which pydantic's location names and ours leaves out)}."""
    steps = [{"key": None, "node": _resolve(schema, schema), "variant": None}]
    for part in loc:
        node = _resolve(steps[-1]["node"], schema)
        mapping = node.get("discriminator", {}).get("mapping", {})
        if part in mapping:
            steps[-1]["node"] = _resolve({"$ref": mapping[part]}, schema)
            steps[-1]["variant"] = part
            continue
        node = _member(node, part, schema)
        if part == "[key]":
            child = node.get("propertyNames", {"type": "string"})
        elif isinstance(part, int):
            child = node.get("items", {})
        else:
            child = node.get("properties", {}).get(part) or node.get("additionalProperties") or {}
            child = child if isinstance(child, dict) else {}
        steps.append({"key": part, "node": _resolve(child, schema), "variant": None})
    return steps


def _resolve(node: dict, schema: dict) -> dict:
    """`node` with its $ref replaced by the definition (the node's own keys, its description, win)."""
    while "$ref" in node:
        name = node["$ref"].rsplit("/", 1)[-1]
        node = {**schema["$defs"][name], **{k: v for k, v in node.items() if k != "$ref"}}
    return node


def _member(node: dict, part, schema: dict) -> dict:
    """Of a node that is one of several schemas (a number or a list, an object or a
    shorthand), the one that has `part`: the list for an index, the object for a key."""
    for m in (_resolve(m, schema) for m in node.get("anyOf", [])):
        if (m.get("type") == "array") if isinstance(part, int) else (m.get("type") == "object" or "properties" in m):
            return m
    return node


def _where(steps: list[dict]) -> str:
    """The dotted name of a location: `blocks[3].extents`, `sources.aero.k_d`."""
    out = ""
    for s in steps[1:]:
        k = s["key"]
        out += f"[{k}]" if isinstance(k, int) else "" if k == "[key]" else f".{k}" if out else k
    return out


def _raw(data, steps: list[dict]):
    """The input value at a location that holds the error's (a list, an object)."""
    for s in steps[1:]:
        k = s["key"]
        try:
            data = data[k]
        except (KeyError, IndexError, TypeError):
            return None
    return data


def _singular(key) -> str:
    return key[:-1] if isinstance(key, str) and key.endswith("s") else str(key)


def _unit(unit: str | None) -> str:
    return f" {unit}" if unit and unit != "1" else ""


def _bound(op: str, limit: float, unit: str | None) -> str:
    """'>= 0 kg', '<= 0.99'; a length above 0 is 'positive metres'."""
    if op == ">" and limit == 0 and unit == "m":
        return "positive metres"
    return f"{op} {limit:g}{_unit(unit)}"


def _range(node: dict, unit: str | None, noun: str | None) -> str:
    """What every number of a list must be: 'in [0, 1]', '>= 0 m/s', 'positive metres',
    after the list's noun if it has one ('RGB values in [0, 1]')."""
    lo = ((">=", node["minimum"]) if "minimum" in node else (">", node["exclusiveMinimum"])
          if "exclusiveMinimum" in node else None)
    hi = (("<=", node["maximum"]) if "maximum" in node else ("<", node["exclusiveMaximum"])
          if "exclusiveMaximum" in node else None)
    if lo and hi:
        text = f"in [{lo[1]:g}, {hi[1]:g}]{_unit(unit)}"
    else:
        text = _bound(*(lo or hi), unit)
    return f"{noun} {text}" if noun else text


def _describe(node: dict, schema: dict) -> str:
    """What a schema node takes, in words: 'a list of 3 numbers (m/s)', 'true or false'."""
    node = _resolve(node, schema)
    unit = f" ({node['unit']})" if node.get("unit") not in (None, "1") else ""
    if "anyOf" in node:
        members = [_resolve(m, schema) for m in node["anyOf"]]
        words = " or ".join(_describe(m, schema) for m in members if m.get("type") != "null")
        return words + unit + (" or null" if any(m.get("type") == "null" for m in members) else "")
    if "enum" in node:
        return "one of " + ", ".join(map(str, node["enum"]))
    if "oneOf" in node and "discriminator" in node:
        return (f"an object with a '{node['discriminator']['propertyName']}' "
                f"({', '.join(node['discriminator']['mapping'])})")
    t = node.get("type")
    if t == "number":
        return "a number" + unit
    if t == "integer":
        low = node.get("minimum")
        return "a non-negative whole number" if low == 0 else f"a whole number >= {low}" if low is not None \
            else "a whole number"
    if t == "boolean":
        return "true or false"
    if t == "string":  # a pattern is told in its own description
        return node["description"] if "pattern" in node else "a non-empty string" if node.get("minLength") \
            else "a string"
    if t == "array":
        lo, hi = node.get("minItems"), node.get("maxItems")
        n = f"{lo} " if lo == hi and lo is not None else f"{lo} or {hi} " if lo is not None and hi == lo + 1 else ""
        item = _resolve(node.get("items", {}), schema)
        what = "numbers" if item.get("type") == "number" else "objects" if item.get("type") == "object" else "values"
        return f"a list of {n}{what}{unit}"
    required, known = node.get("required", []), node.get("properties", {})
    if required:
        return "an object with " + ", ".join(f"'{k}'" for k in required)
    return "an object of " + ", ".join(known) if known else "an object"
