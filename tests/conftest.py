"""Shared fixtures: tiny inline worlds and a helper that runs the CLI in-process; the longest
tests first, so that the workers of pytest-xdist (pyproject's addopts) end together."""

from __future__ import annotations

import json

import pytest

from quadsim.cli import main
from quadsim.world import decompose

# The files whose tests take far longer than any other's (the docs' and the README's blocks, a
# wheel built and installed), collected first: each goes to a worker first (pyproject's addopts
# keep a file on one worker), and a worker that takes one while the others share the rest ends
# about when they do.
LONGEST_FIRST = ("test_docs.py", "test_readme.py", "test_install.py")

TINY_MAP = {
    "bounds": {"extents": [0, 4, 0, 3, 0, 2]},
    "blocks": [
        {"extents": [1.5, 1.7, 0, 2, 0, 2], "color": [0.8, 0.2, 0.2]},
        {"extents": [2.6, 2.8, 1, 3, 0, 2]},
        {"extents": [3.3, 3.5, 0, 0.5, 0, 0.6]},
    ],
    "start": [0.5, 0.5, 1.0],
    "goal": [3.5, 2.5, 1.0],
    "resolution": 0.2,
    "margin": 0.2,
}


@pytest.fixture(autouse=True)
def _decompositions_kept_in_the_session(tmp_path_factory, monkeypatch):
    """Mesh decompositions the tests make go to a folder of this session, not the user's cache."""
    folder = tmp_path_factory.getbasetemp() / "pieces"
    monkeypatch.setattr(decompose, "user_folder", lambda: folder)


@pytest.fixture
def tiny_map(tmp_path):
    path = tmp_path / "tiny.json"
    path.write_text(json.dumps(TINY_MAP))
    return path


@pytest.fixture
def run_cli(capsys):
    """Run `quadsim ARGS...` in-process: returns (exit code, stdout, stderr)."""

    def run(*args):
        try:
            code = main([str(a) for a in args])
        except SystemExit as e:  # argparse usage errors and --help
            code = e.code
        out = capsys.readouterr()
        return code, out.out, out.err

    return run


def pytest_collection_modifyitems(items):
    """The files of LONGEST_FIRST ahead of the others, in that order; the rest keep theirs."""
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))
