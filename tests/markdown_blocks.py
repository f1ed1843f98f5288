"""The code blocks of a Markdown file (the README, a docs/ page), read and run in order.

A block runs by its language: bash (or sh) through bash with this venv's `quadsim` first on
PATH, python as a script file (so `if __name__ == "__main__":` and spawned workers work),
json is parsed (a map, one with "bounds", must load), text is output shown, not run. The
folder holds copies of `maps/` and `examples/`, as a clone's root does. On the line before a
block, a mark may say

    <!-- readme-test: skip (why) -->     the block cannot run here (it installs this package,
                                         runs this suite, or opens a window): it runs nowhere else
    <!-- readme-test: save NAME -->      the block is a file the blocks after it use: it is saved
                                         as NAME in the folder, not run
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

from quadsim.world import world_from_dict

ROOT = Path(__file__).resolve().parents[1]
FENCE = re.compile(r"^(`{3,})(\S*)\s*$")
MARK = re.compile(r"^<!--\s*readme-test:\s*(?:skip\s*\((?P<why>[^)]+)\)|save\s+(?P<save>[\w.-]+))\s*-->\s*$")
BLOCK_TIMEOUT = 600  # s; a sweep is the longest block


@dataclass(frozen=True)
class Block:
    source: str  # the file's name, for messages
    line: int  # of the opening fence, 1-based
    language: str
    code: str
    skip: str | None  # why it does not run, from the mark before it
    save: str | None  # the file name it is saved as, from the mark before it

    def where(self) -> str:
        return f"{self.source} line {self.line} ({self.language or 'no language'})"


def read_blocks(text: str, source: str = "README.md") -> list[Block]:
    """The fenced code blocks of `text` in order, each with the mark just before it."""
    lines, blocks, mark, i = text.splitlines(), [], None, 0
    while i < len(lines):
        found, fence = MARK.match(lines[i].strip()), FENCE.match(lines[i])
        if found:
            mark = (i + 1, found["why"], found["save"])
        elif fence:
            ticks, start, body = fence[1], i, []
            i += 1
            while i < len(lines) and lines[i].rstrip() != ticks:
                body.append(lines[i])
                i += 1
            if i == len(lines):
                raise AssertionError(f"{source} line {start + 1}: the code block is never closed")
            blocks.append(Block(source, start + 1, fence[2], "\n".join(body) + "\n",
                                mark and mark[1], mark and mark[2]))
            mark = None
        elif lines[i].strip() and mark:
            raise AssertionError(f"{source} line {mark[0]}: a readme-test mark must come right before a code block")
        elif lines[i].lstrip().startswith("<!--") and "readme-test" in lines[i]:
            raise AssertionError(f"{source} line {i + 1}: write the mark as <!-- readme-test: skip (why) --> "
                                 "or <!-- readme-test: save NAME -->")
        i += 1
    return blocks


def _run(block: Block, argv: list[str], cwd: Path, env: dict) -> None:
    out = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=BLOCK_TIMEOUT)
    assert out.returncode == 0, (f"{block.where()} exited with {out.returncode}:\n{block.code}\n"
                                 f"--- stdout\n{out.stdout[-3000:]}\n--- stderr\n{out.stderr[-3000:]}")


def run_bash(block: Block, cwd: Path, env: dict) -> None:
    _run(block, ["bash", "-euo", "pipefail", "-c", block.code], cwd, env)


def run_python(block: Block, cwd: Path, env: dict) -> None:
    script = cwd / f"block_line_{block.line}.py"
    script.write_text(block.code)
    _run(block, [sys.executable, script.name], cwd, env)


def check_json(block: Block, cwd: Path, env: dict) -> None:
    data = json.loads(block.code)
    if isinstance(data, dict) and "bounds" in data:
        world_from_dict(data, name=block.where())


RUNNERS = {"bash": run_bash, "sh": run_bash, "python": run_python, "json": check_json, "text": None}


def clone_folder(folder: Path) -> Path:
    """`folder` as a clone's root looks beside its Markdown: copies of maps/ and examples/."""
    for name in ("maps", "examples"):
        shutil.copytree(ROOT / name, folder / name)
    return folder


def run_blocks(blocks: list[Block], folder: Path) -> None:
    """Run (or save) every block in order in `folder`, stopping at the first that fails."""
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    for block in blocks:
        assert block.language in RUNNERS, (f"{block.where()}: label the block with one of "
                                           f"{', '.join(RUNNERS)}, or mark it <!-- readme-test: skip (why) -->")
        if block.save:
            (folder / block.save).write_text(block.code)
        elif block.skip is None and RUNNERS[block.language] is not None:
            RUNNERS[block.language](block, folder, env)
