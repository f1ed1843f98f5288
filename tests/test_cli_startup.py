"""First run: the CLI parses before it imports, `import quadsim` is light, `auto` picks the engine
that finishes sooner, and a script beside a clone imports the package, not the clone's folder."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import quadsim
from quadsim.cli import COMMANDS, build_parser
from quadsim.sim import jit

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("numpy", "scipy", "mujoco", "rerun", "numba", "matplotlib")


def _imported_after(code: str) -> set[str]:
    """The heavy top-level modules a fresh interpreter holds after running `code`."""
    probe = f"{code}\nimport sys, json\nprint(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}})))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True,
                         cwd=ROOT / "tests").stdout
    return set(json.loads(out.splitlines()[-1])) & set(HEAVY)


def test_import_quadsim_and_the_cli_pull_in_no_heavy_module():
    assert _imported_after("import quadsim, quadsim.cli, quadsim.errors") == set()


def test_help_and_check_import_only_what_they_need():
    help_ = "from quadsim.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass"
    assert _imported_after(help_) == set()
    assert _imported_after("from quadsim.cli import main\nmain(['check', 'map1'])") == {"numpy"}


def test_public_names_load_on_first_use():
    for name in quadsim.__all__:
        assert getattr(quadsim, name) is not None
        assert name in dir(quadsim)
    assert quadsim.sweep.__name__ == "quadsim.sweep"
    assert quadsim.load_world.__module__ == "quadsim.world.files"
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        quadsim.no_such_name  # noqa: B018


def test_top_level_help_lists_each_commands_own_summary(run_cli):
    full = build_parser()
    sub = next(a for a in full._actions if a.dest == "command")
    assert {c.dest: c.help for c in sub._choices_actions} == COMMANDS
    code, out, _ = run_cli("--help")
    assert code == 0
    for name, summary in COMMANDS.items():
        assert name in out and summary.split()[0] in out


@pytest.mark.parametrize("command", [None, *COMMANDS])
def test_help_has_no_doubled_percent(run_cli, command):
    code, out, _ = run_cli(*([command] if command else []), "--help")
    assert code == 0
    assert "%%" not in out and out.strip()


def test_auto_engine_flies_short_flights_in_cpython_and_long_ones_compiled(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(jit, "_kernels", [])
    monkeypatch.setattr(jit, "numba_available", lambda: True)
    pays_cached = int(jit.NUMBA_LOAD_CACHED / jit.NUMBA_STEP_SAVING) + 1
    pays_compiling = int(jit.NUMBA_LOAD_COMPILE / jit.NUMBA_STEP_SAVING) + 1
    assert jit.resolve_engine("auto") == "python"  # length unknown
    assert jit.resolve_engine("auto", steps=3253) == "python"  # a CLI flight of map1
    assert jit.resolve_engine("auto", steps=pays_cached) == "python"  # nothing cached: compiles
    assert jit.resolve_engine("auto", steps=pays_compiling) == "numba"
    index = tmp_path / "quadsim" / "numba" / "0123456789abcdef" / "quadsim_x" / "sim.control_step-1.py311.nbi"
    index.parent.mkdir(parents=True)
    index.touch()
    assert jit.resolve_engine("auto", steps=pays_cached) == "numba"
    assert jit.resolve_engine("auto", steps=pays_cached - 2) == "python"

    class Loaded:  # a kernel this process compiled already costs nothing more
        signatures = ["(float64[:], ...)"]

    monkeypatch.setattr(jit, "_kernels", [Loaded()])
    assert jit.resolve_engine("auto") == "numba"
    assert jit.resolve_engine("python", steps=10**9) == "python"
    monkeypatch.setattr(jit, "numba_available", lambda: False)
    assert jit.resolve_engine("auto", steps=10**9) == "python"


def test_script_beside_a_clone_named_quadsim_imports_the_package(tmp_path):
    """`git clone .../quadsim` makes a folder quadsim; a script saved beside it must not import
    that folder as an empty namespace package (regression: "no attribute 'load_world'")."""
    (tmp_path / "quadsim").symlink_to(ROOT, target_is_directory=True)
    script = tmp_path / "script.py"
    script.write_text("import quadsim\nprint(quadsim.__file__)\nprint(quadsim.load_world('map1').name)\n")
    out = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    where, name = out.stdout.split()
    assert name == "map1" and where.endswith("__init__.py")
