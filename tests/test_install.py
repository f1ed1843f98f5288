"""A plain (non-editable) install carries the vehicle, the shipped maps (the arch's convex pieces too) and
profiles: it flies without a checkout."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_installed_wheel_flies_a_shipped_map_by_name(tmp_path):
    wheels, site, elsewhere = tmp_path / "wheels", tmp_path / "site", tmp_path / "elsewhere"
    elsewhere.mkdir()
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                    "-w", str(wheels), str(ROOT)], check=True, capture_output=True)
    wheel = next(wheels.glob("quadsim-*.whl"))
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site),
                    str(wheel)], check=True, capture_output=True)
    env = dict(os.environ, PYTHONPATH=str(site), XDG_CACHE_HOME=str(tmp_path / "cache"))
    # The arch's convex pieces travel too: it flies with coacd hidden and nothing cached.
    hidden = ("import sys; sys.modules['coacd'] = None; from quadsim.cli import main; "
              "sys.exit(main(['fly', 'arch', '--json']))")
    out = subprocess.run([sys.executable, "-c", hidden], cwd=elsewhere, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["status"] == "reached_goal"
    out = subprocess.run([sys.executable, "-m", "quadsim", "fly", "map1", "--profile", "lab", "--json"],
                         cwd=elsewhere, env=env, capture_output=True, text=True)  # the profiles travel too
    assert out.returncode == 0, out.stderr
    where = subprocess.run([sys.executable, "-c", "import quadsim; print(quadsim.__file__)"],
                           cwd=elsewhere, env=env, capture_output=True, text=True).stdout
    assert where.startswith(str(site))
