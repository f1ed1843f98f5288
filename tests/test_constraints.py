"""constraints.txt, the known-good set the benchmarks run with, agrees with pyproject.toml: it pins
every package quadsim and the compiled extras name, each inside pyproject's bounds, and every
package whose internals quadsim reads carries an upper bound."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
# Internals read: mujoco (_address, ncon's offset, mjcb_time), numba and llvmlite (native_jit's
# intrinsics), rerun-sdk (its viewer's file versions, the experimental ViewerClient).
INTERNALS = ("mujoco", "numba", "llvmlite", "rerun-sdk")


def _pins() -> dict[str, Version]:
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, version = re.fullmatch(r"([A-Za-z0-9._-]+)==(\S+)", line).groups()
            pins[canonicalize_name(name)] = Version(version)
    return pins


def _compiled_extras() -> list[str]:
    """The extras named in the command that compiled constraints.txt (its header)."""
    command = next(line for line in (ROOT / "constraints.txt").read_text().splitlines() if "uv pip compile" in line)
    return re.findall(r"--extra (\S+)", command)


def _requirements(extras) -> list[Requirement]:
    out = [Requirement(r) for r in PROJECT["dependencies"]]
    for extra in extras:
        out += [Requirement(r) for r in PROJECT["optional-dependencies"][extra]]
    return [r for r in out if canonicalize_name(r.name) != "quadsim"]


def test_every_requirement_is_pinned_inside_its_bounds():
    pins, extras = _pins(), _compiled_extras()
    assert {"bench", "test"} <= set(extras)
    for requirement in _requirements(extras):
        name = canonicalize_name(requirement.name)
        assert name in pins, f"constraints.txt pins no {name}: compile it again (its first lines say how)"
        assert requirement.specifier.contains(pins[name], prereleases=True), \
            f"constraints.txt pins {name}=={pins[name]}, outside pyproject's {requirement}"


@pytest.mark.parametrize("name", INTERNALS)
def test_the_packages_whose_internals_quadsim_reads_have_an_upper_bound(name):
    [requirement] = [r for r in _requirements(PROJECT["optional-dependencies"]) if canonicalize_name(r.name) == name]
    assert any(spec.operator in ("<", "<=", "==", "~=") for spec in requirement.specifier), requirement
