"""The chapter notebooks: generated from the chapters, committed up to date, and they run."""

from __future__ import annotations

import pytest

from experiments.notebooks import chapters, notebook, notebook_path, notebook_text

nbformat = pytest.importorskip("nbformat")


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
    from test_docs import page_cases

    expected = [block["code"].rstrip("\n") for block, _, run in page_cases(chapter) if run]
    code = [cell.source for cell in notebook(chapter).cells if cell.cell_type == "code"]
    assert code == expected


@pytest.mark.slow
@pytest.mark.parametrize("chapter", chapters(), ids=lambda p: p.name)
def test_the_notebook_runs(chapter, tmp_path):
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    book = notebook(chapter)
    client = nbclient.NotebookClient(
        book, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute()
    errors = [
        o
        for c in book.cells
        if c.cell_type == "code"
        for o in c.outputs
        if o.output_type == "error"
    ]
    assert not errors, errors
