"""The README never lies: every code block in it runs, in order, in a fresh folder.

A block runs by its language: bash (or sh) through bash with this venv's `quadsim` first on
PATH, python as a script file (so `if __name__ == "__main__":` and spawned workers work),
json is parsed (a map, one with "bounds", must load), text is output shown, not run. The
folder holds copies of `maps/` and `examples/`, as a clone's root does. A block that cannot run here (it
installs this package, runs this suite, or opens a window) carries, on the line before it,

    <!-- readme-test: skip (why) -->

and runs nowhere else; keep those few.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from quadsim.world import world_from_dict

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
FENCE = re.compile(r"^(`{3,})(\S*)\s*$")
SKIP = re.compile(r"^<!--\s*readme-test:\s*skip\s*\((?P<why>[^)]+)\)\s*-->\s*$")
BLOCK_TIMEOUT = 600  # s; the README's sweeps are its longest blocks
MAX_SKIPPED = 3


@dataclass(frozen=True)
class Block:
    line: int  # of the opening fence, 1-based
    language: str
    code: str
    skip: str | None  # why it does not run, from the mark before it

    def where(self) -> str:
        return f"README.md line {self.line} ({self.language or 'no language'})"


def readme_blocks(text: str) -> list[Block]:
    """The fenced code blocks of `text` in order, each with the skip mark just before it."""
    lines, blocks, skip, i = text.splitlines(), [], None, 0
    while i < len(lines):
        mark, fence = SKIP.match(lines[i].strip()), FENCE.match(lines[i])
        if mark:
            skip = (i + 1, mark["why"])
        elif fence:
            ticks, start, body = fence[1], i, []
            i += 1
            while i < len(lines) and lines[i].rstrip() != ticks:
                body.append(lines[i])
                i += 1
            if i == len(lines):
                raise AssertionError(f"README.md line {start + 1}: the code block is never closed")
            blocks.append(Block(start + 1, fence[2], "\n".join(body) + "\n", skip and skip[1]))
            skip = None
        elif lines[i].strip() and skip:
            raise AssertionError(f"README.md line {skip[0]}: a skip mark must come right before a code block")
        elif "readme-test" in lines[i]:
            raise AssertionError(f"README.md line {i + 1}: write the mark as <!-- readme-test: skip (why) -->")
        i += 1
    return blocks


def _run(block: Block, argv: list[str], cwd: Path, env: dict) -> None:
    out = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=BLOCK_TIMEOUT)
    assert out.returncode == 0, (f"{block.where()} exited with {out.returncode}:\n{block.code}\n"
                                 f"--- stdout\n{out.stdout[-3000:]}\n--- stderr\n{out.stderr[-3000:]}")


def run_bash(block: Block, cwd: Path, env: dict) -> None:
    _run(block, ["bash", "-euo", "pipefail", "-c", block.code], cwd, env)


def run_python(block: Block, cwd: Path, env: dict) -> None:
    script = cwd / f"readme_line_{block.line}.py"
    script.write_text(block.code)
    _run(block, [sys.executable, script.name], cwd, env)


def check_json(block: Block, cwd: Path, env: dict) -> None:
    data = json.loads(block.code)
    if isinstance(data, dict) and "bounds" in data:
        world_from_dict(data, name=f"README.md line {block.line}")


RUNNERS = {"bash": run_bash, "sh": run_bash, "python": run_python, "json": check_json, "text": None}


def test_every_readme_block_runs_in_order(tmp_path):
    blocks = readme_blocks(README.read_text())
    for folder in ("maps", "examples"):  # what a clone's root holds beside the README
        shutil.copytree(ROOT / folder, tmp_path / folder)
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    for block in blocks:
        assert block.language in RUNNERS, (f"{block.where()}: label the block with one of "
                                           f"{', '.join(RUNNERS)}, or mark it <!-- readme-test: skip (why) -->")
        run = RUNNERS[block.language]
        if block.skip is None and run is not None:
            run(block, tmp_path, env)


def test_few_blocks_are_skipped_and_each_says_why():
    blocks = readme_blocks(README.read_text())
    skipped = [b for b in blocks if b.skip]
    assert len(skipped) <= MAX_SKIPPED, [b.where() for b in skipped]
    assert sum(b.skip is None and RUNNERS.get(b.language) is not None for b in blocks) >= 5


def test_the_block_reader_finds_marks_and_refuses_stray_ones():
    text = ("intro\n```bash\necho one\n```\n\n<!-- readme-test: skip (opens a window) -->\n"
            "```bash\nquadsim replay x.rrd\n```\n````text\n```nested```\n````\n")
    one, two, three = readme_blocks(text)
    assert (one.line, one.code, one.skip) == (2, "echo one\n", None)
    assert (two.line, two.skip) == (7, "opens a window")
    assert three.language == "text" and three.code == "```nested```\n"
    with pytest.raises(AssertionError, match="right before a code block"):
        readme_blocks("<!-- readme-test: skip (why) -->\nprose\n```bash\necho\n```\n")
    with pytest.raises(AssertionError, match="never closed"):
        readme_blocks("```bash\necho\n")
    with pytest.raises(AssertionError, match="write the mark as"):
        readme_blocks("<!-- readme-test skip -->\n```bash\necho\n```\n")


def test_ci_runs_the_readme_test_command():
    setup = readme_blocks(README.read_text())[0]
    main_job, tests = [line for line in setup.code.splitlines() if line.strip()][:2]
    assert "pytest" in tests and "quadsim" in main_job
    assert tests in (ROOT / ".ci" / "run").read_text().splitlines()
