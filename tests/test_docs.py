"""The documentation cannot rot: its code runs, its outputs hold, its figures exist, it builds.

* Every ```python block of ``docs/*.md`` (and of the README) runs, also one indented
  inside an admonition such as an exercise's ``??? success "Answer"`` box. The blocks of
  one page run in order in one fresh namespace (so a page may build on its earlier blocks), in
  a temporary working directory, with matplotlib's non-interactive backend. The slow
  chapters' blocks run in their notebooks instead (``tests/test_notebooks.py``, which
  compares their output in the same way); every block of every page is compiled here.
* A ```text block titled "Output" right after a python block
  (```` ```text title="Output" ````) is what that block prints. The test
  compares it with the real output: the words exactly, the numbers to a
  relative 1e-6 (absolute 1e-6), so residuals of 1e-13 may differ from machine
  to machine but an answer may not.
* A python block preceded by the line ``<!-- docs-test: skip -->`` is only
  compiled, not run (for fragments that show a piece of the code base).
  :data:`FRAGMENTS` lists fragments in pages whose source cannot carry the
  marker; they are compiled too.
* Every image a page references exists.
* ``mkdocs build --strict`` succeeds (skipped if mkdocs is not installed:
  ``pip install -e '.[docs]'``).
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import math
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = [*sorted(DOCS.glob("*.md")), ROOT / "README.md"]

SKIP_MARKER = "<!-- docs-test: skip -->"
FRAGMENTS: set[tuple[str, str]] = set()
"""(page, start of the block's first line) of fragments that are compiled but not run."""

FENCE = re.compile(r"^(?P<indent> *)(?P<fence>`{3,}|~{3,})(?P<info>[^`\n]*)$")
NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")
REL_TOL = ABS_TOL = 1e-6


def fenced_blocks(text: str) -> list[dict]:
    """Every fenced block of a Markdown text: its info string, code and the line before it."""
    lines = text.splitlines()
    blocks, k = [], 0
    while k < len(lines):
        opening = FENCE.match(lines[k])
        if not opening:
            k += 1
            continue
        fence, info = opening["fence"], opening["info"].strip()
        indent = len(opening["indent"])  # inside an admonition (``??? success``): indented
        closing = re.compile(rf"^ {{0,{indent + 3}}}{fence[0]}{{{len(fence)},}}\s*$")
        before = next((line.strip() for line in reversed(lines[:k]) if line.strip()), "")
        body, k = [], k + 1
        while k < len(lines) and not closing.match(lines[k]):
            body.append(lines[k][indent:] if not lines[k][:indent].strip() else lines[k].lstrip())
            k += 1
        blocks.append(
            {"info": info, "code": "\n".join(body) + "\n", "before": before, "line": k + 1}
        )
        k += 1
    return blocks


def is_python(block: dict) -> bool:
    return block["info"].split(" ")[0] == "python"


def is_output(block: dict) -> bool:
    words = block["info"].split(" ", 1)
    return words[0] == "text" and re.search(r'title="Output"', block["info"]) is not None


def page_cases(page: Path) -> list[tuple[dict, dict | None, bool]]:
    """(python block, its expected output block or None, run it?) in page order."""
    blocks = fenced_blocks(page.read_text(encoding="utf-8"))
    cases = []
    for k, block in enumerate(blocks):
        if not is_python(block):
            continue
        following = blocks[k + 1] if k + 1 < len(blocks) and is_output(blocks[k + 1]) else None
        first = block["code"].lstrip().splitlines()[0] if block["code"].strip() else ""
        fragment = block["before"] == SKIP_MARKER or any(
            name == page.name and first.startswith(start) for name, start in FRAGMENTS
        )
        cases.append((block, following, not fragment))
    return cases


def same_output(actual: str, expected: str) -> bool:
    """Equal words, numbers equal to REL_TOL / ABS_TOL."""
    a, e = actual.split(), expected.split()
    if len(a) != len(e):
        return False
    for word_a, word_e in zip(a, e, strict=True):
        if NUMBER.sub("#", word_a) != NUMBER.sub("#", word_e):
            return False
        for x, y in zip(NUMBER.findall(word_a), NUMBER.findall(word_e), strict=True):
            if not math.isclose(float(x), float(y), rel_tol=REL_TOL, abs_tol=ABS_TOL):
                return False
    return True


SLOW_PAGES = {"your-own-variant.md", "05-speed-limit.md", "03-min-pitch.md"}
"""Pages whose blocks take more than a few seconds (whole tasks): the slow tier runs them."""


NOTEBOOK_RUNNER = all(
    importlib.util.find_spec(name) is not None for name in ("nbformat", "nbclient", "ipykernel")
)
"""Whether ``tests/test_notebooks.py`` can run a chapter's notebook here (the ``test`` extra)."""


def in_notebook_only(page: Path) -> bool:
    """A slow chapter whose notebook can run here: its run checks the page's blocks
    (``test_notebooks.py``: the same comparison, in a real kernel), so running them here as
    well would double the slow tier's work. A fast chapter's blocks run here too, so that the
    fast tier checks them; without the notebook runner, every chapter's run here."""
    if page.name not in SLOW_PAGES or not NOTEBOOK_RUNNER:
        return False
    from experiments.notebooks import chapters  # imports nbformat, which is there

    return page in chapters(DOCS)


PAGES_WITH_CODE = [page for page in PAGES if page_cases(page) and not in_notebook_only(page)]


@pytest.mark.parametrize(
    "page",
    [
        pytest.param(page, marks=pytest.mark.slow) if page.name in SLOW_PAGES else page
        for page in PAGES_WITH_CODE
    ],
    ids=[p.name for p in PAGES_WITH_CODE],
)
def test_code_blocks_run_and_print_what_the_page_shows(page, tmp_path, monkeypatch):
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(ROOT))
    namespace = {"__name__": "__main__"}
    for block, expected, run in page_cases(page):
        where = f"{page.name}, block ending at line {block['line']}"
        code = compile(block["code"], where, "exec")
        if not run:
            continue
        printed = io.StringIO()
        with contextlib.redirect_stdout(printed):
            exec(code, namespace)  # the documentation's own examples
        plt.close("all")
        if expected is not None:
            assert same_output(printed.getvalue(), expected["code"]), (
                f"{where} printed\n{printed.getvalue()}\nbut the page shows\n{expected['code']}"
            )


@pytest.mark.parametrize("page", PAGES, ids=[p.name for p in PAGES])
def test_every_python_block_compiles(page):
    """Fragments and the blocks of the pages whose code runs elsewhere (a slow chapter's, in its
    notebook) included: a block that is never run is still valid Python."""
    for block, _, _ in page_cases(page):
        compile(block["code"], f"{page.name}, block ending at line {block['line']}", "exec")


IMAGE = re.compile(r"!\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
HTML_IMAGE = re.compile(r"<img\s[^>]*src=[\"']([^\"']+)[\"']")


def test_every_referenced_image_exists():
    missing = []
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        for target in IMAGE.findall(text) + HTML_IMAGE.findall(text):
            if re.match(r"^[a-z]+://", target):
                continue
            if not (page.parent / target.split("#")[0]).is_file():
                missing.append(f"{page.name}: {target}")
    assert not missing, "images not found: " + ", ".join(missing)


def test_fragments_still_exist():
    """Every entry of FRAGMENTS names a block that is there (else remove the entry)."""
    for name, start in FRAGMENTS:
        page = DOCS / name
        if not page.exists():
            continue
        firsts = [
            b["code"].lstrip().splitlines()[0]
            for b in fenced_blocks(page.read_text(encoding="utf-8"))
            if is_python(b) and b["code"].strip()
        ]
        assert any(f.startswith(start) for f in firsts), f"{name} has no block starting {start!r}"


def test_output_comparison_is_strict_about_words_and_tolerant_about_rounding():
    assert same_output("gap 1.2e-13 m, t = 262.844161 s", "gap 3.4e-13 m, t = 262.844161 s")
    assert not same_output("t = 262.844161 s", "t = 262.845161 s")
    assert not same_output("bench 5 touches", "bench 6 touches")
    assert not same_output("front-left corner", "rear-left corner")
    assert not same_output("a b", "a b c")


def test_mkdocs_build_strict(docs_site):
    """The site builds with ``--strict`` (the fixture fails otherwise), a page per chapter."""
    assert (docs_site / "index.html").is_file()
    for page in sorted((ROOT / "docs").glob("*.md")):
        assert (docs_site / f"{page.stem}.html").is_file(), page.name  # use_directory_urls: false
