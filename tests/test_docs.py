"""The reference never lies: each docs/ page's code blocks run, in order, in a fresh folder
(as the README's do: tests/markdown_blocks.py); every page is in the site's navigation; no
commit hashes or machine-load notes in the docs' prose; the benchmarks' results table is what
benchmarks/table.py makes from the committed results files; docs/figures.py makes pictures."""

from __future__ import annotations

import importlib.util
import re
import shutil
import subprocess

import numpy as np
import pytest
from markdown_blocks import ROOT, clone_folder, read_blocks, run_blocks

DOCS = ROOT / "docs"
# The pages written here; docs/benchmarks.md and docs/changelog.md are links to
# benchmarks/README.md (benchmark commands, run by hand) and CHANGELOG.md (no code).
PAGES = sorted(p for p in DOCS.glob("*.md") if not p.is_symlink())
PROSE = [ROOT / "README.md", ROOT / "benchmarks" / "README.md", ROOT / "CHANGELOG.md", *PAGES]
HEX_WORD = re.compile(r"(?<![\w/.#-])[0-9a-f]{7,40}(?![\w-])")
LOAD_NOTE = re.compile(r"\bload(?: average)?s?\s*(?:of\s*)?[~≈]?\s*\d|\bat load\b|\bshared (?:2-core )?(?:Xeon|machine at)",
                       re.IGNORECASE)


def module(path):
    spec = importlib.util.spec_from_file_location(path.stem, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("page", PAGES, ids=[p.stem for p in PAGES])
def test_every_block_of_the_page_runs_in_order(page, tmp_path):
    run_blocks(read_blocks(page.read_text(), f"docs/{page.name}"), clone_folder(tmp_path))


def test_every_page_is_in_the_site_and_every_picture_is_shown():
    config = (ROOT / "mkdocs.yml").read_text()
    for page in DOCS.glob("*.md"):
        assert f": {page.name}" in config, f"mkdocs.yml's nav does not list docs/{page.name}"
    text = "".join(p.read_text() for p in PAGES) + (ROOT / "README.md").read_text()
    for picture in DOCS.glob("*.png"):
        assert f"{picture.name})" in text, f"no page shows docs/{picture.name}"
    assert {p.stem for p in DOCS.glob("*.png")} == set(module(DOCS / "figures.py").FIGURES)


def commit_hashes(words: set[str]) -> set[str]:
    """The words that name a commit of this repository."""
    words = sorted(words)
    out = subprocess.run(["git", "cat-file", "--batch-check"], cwd=ROOT, input="".join(f"{w}\n" for w in words),
                         capture_output=True, text=True, check=True).stdout.splitlines()
    return {w for w, line in zip(words, out) if line.split()[1:2] == ["commit"]}


def test_no_commit_hashes_or_machine_load_notes_in_the_prose():
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    for path in PROSE:
        text = path.read_text()
        found = commit_hashes(set(HEX_WORD.findall(text)))
        assert not found, f"{path.relative_to(ROOT)} names commits {sorted(found)}: histories go in CHANGELOG.md"
        notes = [m.group(0) for m in LOAD_NOTE.finditer(text)]
        assert not notes, f"{path.relative_to(ROOT)} has machine-load notes {notes}: figures go in a results file"


def test_the_checks_find_a_hash_and_a_load_note():
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                          check=True).stdout.strip()
    assert commit_hashes(set(HEX_WORD.findall(f"measured at {head}, see deadbeef0"))) == {head}
    assert LOAD_NOTE.search("the shared 2-core Xeon at load ~3.9") and LOAD_NOTE.search("(load 1.1)")
    assert not LOAD_NOTE.search("the load average before and after its run")


def test_the_benchmarks_table_is_made_from_the_committed_results():
    table = module(ROOT / "benchmarks" / "table.py")
    results = table.load()
    assert results, "no results files in benchmarks/results/"
    for r in results:
        assert r["figures"] and r["machine"]["cpu"] and r["machine"]["libraries"]["numpy"], r["benchmark"]
        for f in r["figures"]:
            assert isinstance(f["value"], float) and f["what"] and f["unit"], (r["benchmark"], f)
    text = table.README.read_text()
    assert table.replace_table(text, table.render(results)) == text, \
        "benchmarks/README.md's results table is stale: run python benchmarks/table.py"


def test_a_changed_result_makes_the_table_stale():
    table = module(ROOT / "benchmarks" / "table.py")
    results = table.load()
    results[0]["figures"][0]["value"] += 1.0
    text = table.README.read_text()
    assert table.replace_table(text, table.render(results)) != text


def test_figures_makes_a_plot_and_crops_the_viewers_blank_strip(tmp_path):
    pytest.importorskip("matplotlib")
    import matplotlib.image

    figures = module(DOCS / "figures.py")
    png = figures.make("step", tmp_path)
    assert png == tmp_path / "step.png" and matplotlib.image.imread(png).shape[0] > 100
    picture = np.zeros((60, 80, 3))
    picture[:12] = 0.25  # the blank strip, one colour with a stray corner pixel
    picture[0, -1] = 1.0
    picture[12:, ::2] = 1.0  # the panels: stripes
    matplotlib.image.imsave(tmp_path / "viewer.png", picture)
    figures.crop_blank_top(tmp_path / "viewer.png")
    assert matplotlib.image.imread(tmp_path / "viewer.png").shape[:2] == (48, 80)
