"""The chapter notebooks: generated from the chapters, committed up to date, and they run."""

from __future__ import annotations

import os

import pytest

from experiments.notebooks import chapters, notebook, notebook_path, notebook_text

nbformat = pytest.importorskip("nbformat")

from test_docs import ROOT, page_cases, same_output  # noqa: E402


@pytest.mark.parametrize("chapter", chapters(), ids=lambda p: p.name)
def test_the_committed_notebook_is_what_the_chapter_generates(chapter):
    path = notebook_path(chapter)
    assert path.is_file(), f"{path} is missing: run `python -m experiments.notebooks`"
    assert path.read_text(encoding="utf-8") == notebook_text(chapter), (
        f"{path} is stale: run `python -m experiments.notebooks`"
    )


@pytest.mark.parametrize("chapter", chapters(), ids=lambda p: p.name)
def test_a_notebook_holds_every_runnable_block_of_its_chapter_in_order(chapter):
    """Against the docs test's own parser of the page (``tests/test_docs.py``)."""
    assert _code(notebook(chapter)) == _runnable_code(chapter)


def _code(book) -> list[str]:
    """The sources of a notebook's code cells, in order."""
    return [cell.source for cell in book.cells if cell.cell_type == "code"]


def _runnable_code(chapter) -> list[str]:
    """The code of the chapter's runnable blocks, in page order, as its cells hold it."""
    return [block["code"].rstrip("\n") for block, _, run in page_cases(chapter) if run]


@pytest.mark.slow
@pytest.mark.parametrize("chapter", chapters(), ids=lambda p: p.name)
def test_the_notebook_runs_and_prints_what_the_page_shows(chapter, tmp_path):
    """Run in a real kernel, as a reader runs it; every cell with a titled "Output" block after
    it on the page prints that (``tests/test_docs.py``'s comparison: the words exactly, the
    numbers to 1e-6). The slow chapters' blocks are checked here only, the fast ones' in the
    fast tier's ``test_docs.py`` as well."""
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    book = notebook(chapter)
    client = nbclient.NotebookClient(
        book, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute(env={**os.environ, "PYTHONPATH": str(ROOT)})  # this checkout, as test_docs
    cells = [cell for cell in book.cells if cell.cell_type == "code"]
    errors = [o for cell in cells for o in cell.outputs if o.output_type == "error"]
    assert not errors, errors
    # each cell is its block, so each page's Output block is compared with its own cell
    assert _code(book) == _runnable_code(chapter)
    outputs = [output for _, output, run in page_cases(chapter) if run]
    compared = 0
    for k, (cell, output) in enumerate(zip(cells, outputs, strict=True)):
        printed = "".join(
            o.text for o in cell.outputs if o.output_type == "stream" and o.name == "stdout"
        )
        if output is not None:
            compared += 1
            assert same_output(printed, output["code"]), (
                f"{chapter.name}, cell {k} printed\n{printed}\nbut the page shows\n{output['code']}"
            )
    shown = chapter.read_text(encoding="utf-8").count('title="Output"')
    assert compared == shown, f"{chapter.name}: {shown - compared} Output blocks follow no cell"
