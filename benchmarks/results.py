"""The results file a benchmark writes: benchmarks/results/NAME.json.

Each script ends with `save(NAME, figures)`, where a figure is one measured number against its
target: `figure("one map flight, python engine", 339.0, "x real time", target=">= 100", met=True)`.
The file also holds the command line, when it ran, the machine (CPU, cores, load average before
and after) and the versions of the libraries the numbers depend on. `python benchmarks/table.py`
makes the results table of benchmarks/README.md from these files.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from importlib import metadata
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
LIBRARIES = ("numpy", "scipy", "mujoco", "numba", "rerun-sdk", "gymnasium", "rotorpy")
_LOAD_AT_START = os.getloadavg()[0] if hasattr(os, "getloadavg") else None


def figure(what: str, value: float, unit: str, *, target: str | None = None, met: bool | None = None) -> dict:
    """One measured number: `value` in `unit`, against `target` (text such as ">= 100"), `met` or not."""
    return {"what": what, "value": float(value), "unit": unit, "target": target, "met": None if met is None else bool(met)}


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            return next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        return platform.processor() or platform.machine()


def machine() -> dict:
    """The machine and library versions the numbers depend on."""
    versions = {}
    for name in LIBRARIES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    return {"cpu": cpu_model(), "cores": os.cpu_count(), "os": platform.system(),
            "python": platform.python_version(), "load_average_start": _LOAD_AT_START,
            "load_average_end": load, "libraries": versions}


def save(name: str, figures: list[dict], folder: Path = RESULTS) -> Path:
    """Write benchmarks/results/NAME.json: the figures, the command line, the date and the machine."""
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.json"
    data = {"benchmark": name, "command": " ".join(["python", f"benchmarks/{Path(sys.argv[0]).name}", *sys.argv[1:]]),
            "date": time.strftime("%Y-%m-%d"), "machine": machine(), "figures": figures}
    tmp = path.with_suffix(".json.part")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    tmp.replace(path)
    print(f"results: {path}")
    return path
