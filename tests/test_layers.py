"""The package is its pipeline: each layer imports only the layers before it, and no module
imports another that imports it back. Read from the source (every import, at module level or
inside a function), so a lazy import cannot hide a cycle."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "quadsim"

# Bottom to top. A module of a layer may import its own layer and the layers before it.
LAYERS = (
    ("errors", "limits", "atomic"),
    ("world",),
    ("planning",),
    ("control",),
    ("profiles",),
    ("physics",),
    ("sim",),
    ("record",),
    ("mission",),
    ("sweep", "envs", "commander", "fit"),
    ("cli", "__main__", "__init__"),
)
# The one reach upward, documented in quadsim/world/__init__.py: a generated map is kept only
# when A* finds a path through it.
ALLOWED = {("world.generate", "planning")}
MAX_FLAT_MODULES = 6


def _modules() -> dict[str, Path]:
    out = {}
    for path in ROOT.rglob("*.py"):
        parts = path.relative_to(ROOT).with_suffix("").parts
        if parts[-1] == "__init__" and len(parts) > 1:
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _imports(path: Path, name: str, modules) -> set[str]:
    """The quadsim modules `path` imports, as names relative to quadsim ('world.files')."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level:
            raise AssertionError(f"{name}: relative import; quadsim imports absolutely")
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "quadsim":
            base = node.module.removeprefix("quadsim").lstrip(".")
            for alias in node.names:
                sub = f"{base}.{alias.name}" if base else alias.name
                found.add(sub if sub in modules else base)
        elif isinstance(node, ast.Import):
            found |= {a.name.removeprefix("quadsim.") for a in node.names if a.name.startswith("quadsim.")}
    return {m for m in found if m and m != name}


def _layer(module: str) -> int:
    top = module.split(".")[0]
    return next(i for i, layer in enumerate(LAYERS) if top in layer)


MODULES = _modules()
GRAPH = {name: _imports(path, name, MODULES) for name, path in MODULES.items()}


def test_every_module_has_a_layer():
    for name in MODULES:
        _layer(name)  # StopIteration names a module no layer holds


@pytest.mark.parametrize("name", sorted(n for n in MODULES if n.split(".")[0] not in LAYERS[-1]))
def test_a_module_imports_only_its_layer_and_those_before(name):
    for target in GRAPH[name]:
        allowed = any(name.startswith(a) and target.split(".")[0] == b for a, b in ALLOWED)
        assert allowed or _layer(target) <= _layer(name), f"quadsim.{name} imports quadsim.{target}, a later layer"


def test_no_import_cycles():
    state = {}  # module -> "open" while on the search path, "done" after

    def visit(name, path):
        state[name] = "open"
        for target in sorted(GRAPH.get(name, ())):
            if state.get(target) == "open":
                cycle = path[path.index(target):] + [target]
                raise AssertionError("import cycle: " + " -> ".join(f"quadsim.{m}" for m in cycle))
            if target not in state:
                visit(target, path + [target])
        state[name] = "done"

    for name in sorted(MODULES):
        if name not in state:
            visit(name, [name])


def test_few_modules_stay_flat():
    flat = sorted(p.stem for p in ROOT.glob("*.py"))
    assert len(flat) <= MAX_FLAT_MODULES, flat
