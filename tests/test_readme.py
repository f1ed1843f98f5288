"""The README never lies: every code block in it runs, in order, in a fresh folder
(tests/markdown_blocks.py says how each language runs and how a block is marked)."""

from __future__ import annotations

import re

import pytest
from markdown_blocks import ROOT, clone_folder, read_blocks, run_blocks

README = ROOT / "README.md"
MAX_SKIPPED = 3
MAX_LINES = 250


def test_every_readme_block_runs_in_order(tmp_path):
    run_blocks(read_blocks(README.read_text()), clone_folder(tmp_path))


def test_few_blocks_are_skipped_and_each_says_why():
    blocks = read_blocks(README.read_text())
    skipped = [b for b in blocks if b.skip]
    assert len(skipped) <= MAX_SKIPPED, [b.where() for b in skipped]
    assert sum(b.skip is None and b.save is None and b.language in ("bash", "python") for b in blocks) >= 5


def test_the_readme_is_short_and_links_every_reference_page():
    text = README.read_text()
    assert len(text.splitlines()) <= MAX_LINES
    linked = set(re.findall(r"\(docs/([\w-]+\.md)", text))
    pages = {p.name for p in (ROOT / "docs").glob("*.md") if not p.is_symlink()}
    assert pages - linked <= {"index.md"}, f"the README's tour links no page for {sorted(pages - linked - {'index.md'})}"
    assert not linked - pages - {"index.md"}, f"the README links pages that do not exist: {sorted(linked - pages)}"


def test_the_block_reader_finds_marks_and_refuses_stray_ones():
    text = ("intro\n```bash\necho one\n```\n\n<!-- readme-test: skip (opens a window) -->\n"
            "```bash\nquadsim replay x.rrd\n```\n````text\n```nested```\n````\n"
            "<!-- readme-test: save lab.py -->\n```python\ndef main(cf): pass\n```\n"
            "prose that mentions `<!-- readme-test: skip (why) -->` is prose\n")
    one, two, three, four = read_blocks(text)
    assert (one.line, one.code, one.skip, one.save) == (2, "echo one\n", None, None)
    assert (two.line, two.skip) == (7, "opens a window")
    assert three.language == "text" and three.code == "```nested```\n"
    assert (four.save, four.skip) == ("lab.py", None)
    with pytest.raises(AssertionError, match="right before a code block"):
        read_blocks("<!-- readme-test: skip (why) -->\nprose\n```bash\necho\n```\n")
    with pytest.raises(AssertionError, match="never closed"):
        read_blocks("```bash\necho\n")
    with pytest.raises(AssertionError, match="write the mark as"):
        read_blocks("<!-- readme-test skip -->\n```bash\necho\n```\n")


def test_a_saved_block_is_a_file_for_the_blocks_after_it(tmp_path):
    text = ("<!-- readme-test: save greet.py -->\n```python\nprint('hello from a saved file')\n```\n"
            "```bash\npython greet.py | grep -q 'hello from a saved file'\n```\n")
    run_blocks(read_blocks(text), tmp_path)
    assert (tmp_path / "greet.py").read_text() == "print('hello from a saved file')\n"
    with pytest.raises(AssertionError, match="exited with 1"):
        run_blocks(read_blocks("```bash\ntest -e nothing_saved_here.py\n```\n"), tmp_path)


def test_ci_runs_the_readme_test_command():
    setup = read_blocks(README.read_text())[0]
    main_job, tests = [line for line in setup.code.splitlines() if line.strip()][:2]
    assert "pytest" in tests and "quadsim" in main_job
    assert tests in (ROOT / ".ci" / "run").read_text().splitlines()
