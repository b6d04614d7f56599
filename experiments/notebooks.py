"""One Jupyter notebook per chapter, generated from the chapter's own Markdown.

``python -m experiments.notebooks`` writes ``docs/notebooks/NN-name.ipynb`` for every
chapter ``docs/NN-name.md``. The chapter is the text source: its prose becomes
Markdown cells, its ```python blocks (the exercises' answers included) become code
cells in the same order, and the ```text title="Output"``` listings are left out
(running the notebook prints them). So a notebook never drifts from its chapter,
and nobody edits notebook JSON by hand; ``tests/test_notebooks.py`` checks that the
committed notebooks are what this script writes, and executes them.

Admonitions (``!!! note "..."``, ``??? success "Answer"``) become a bold title
line and their text, since Jupyter does not render them; figure paths are made
relative to ``docs/notebooks/``.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import nbformat

from experiments.atomic import atomic_write_text

DOCS = Path(__file__).resolve().parent.parent / "docs"
NOTEBOOKS = DOCS / "notebooks"
CHAPTER = re.compile(r"^\d\d-[a-z0-9-]+\.md$")
FENCE = re.compile(r"^(?P<indent> *)(?P<fence>`{3,})(?P<info>[^`]*)$")
ADMONITION = re.compile(
    r'^(?P<indent> *)(?:!!!|\?\?\?\+?) *(?P<kind>\w+)(?: +"(?P<title>[^"]*)")?\s*$'
)
SKIP_MARKER = "<!-- docs-test: skip -->"
KERNEL = {"display_name": "Python 3", "language": "python", "name": "python3"}


def chapters(docs: Path = DOCS) -> list[Path]:
    """The chapter pages, ``NN-name.md``, in order."""
    return sorted(p for p in docs.glob("*.md") if CHAPTER.match(p.name))


def notebook_path(chapter: Path) -> Path:
    """Where a chapter's notebook lives: ``docs/notebooks/NN-name.ipynb``."""
    return chapter.parent / "notebooks" / chapter.with_suffix(".ipynb").name


def _prose(line: str) -> str:
    """A Markdown line as a notebook shows it: admonition titles bold, figure paths rebased."""
    opening = ADMONITION.match(line)
    if opening:
        title = opening["title"] or opening["kind"].capitalize()
        return f"{opening['indent']}**{title}**"
    return re.sub(r"\]\(figures/", "](../figures/", line)


def cells(text: str) -> list:
    """The notebook cells of a chapter's Markdown text, in order."""
    found: list = []
    prose: list[str] = []
    lines = text.splitlines()

    def flush() -> None:
        body = "\n".join(_dedent_prose(prose)).strip("\n")
        if body.strip():
            found.append(nbformat.v4.new_markdown_cell(body))
        prose.clear()

    k = 0
    while k < len(lines):
        opening = FENCE.match(lines[k])
        if not opening:
            prose.append(_prose(lines[k]))
            k += 1
            continue
        indent, fence, info = len(opening["indent"]), opening["fence"], opening["info"].strip()
        body, k = [], k + 1
        while k < len(lines) and not re.match(rf"^ *{fence}\s*$", lines[k]):
            body.append(lines[k][indent:] if not lines[k][:indent].strip() else lines[k].lstrip())
            k += 1
        k += 1
        kind = info.split(" ")[0]
        skipped = bool(prose) and prose[-1].strip() == SKIP_MARKER
        if kind == "python" and not skipped:
            flush()
            found.append(nbformat.v4.new_code_cell("\n".join(body).rstrip("\n")))
        elif kind == "text" and 'title="Output"' in info:
            continue  # the notebook prints it when run
        else:
            prose.extend([f"```{info}", *body, "```"])
    flush()
    return found


def _dedent_prose(lines: list[str]) -> list[str]:
    """Admonition bodies are indented by four spaces, which Markdown would show as code."""
    return [
        line[4:] if line.startswith("    ") and not line.startswith("     ") else line
        for line in lines
    ]


def notebook(chapter: Path) -> nbformat.NotebookNode:
    """The notebook of one chapter, with a first cell saying where it comes from."""
    head = nbformat.v4.new_markdown_cell(
        f"*Generated from `docs/{chapter.name}` by `python -m experiments.notebooks`; edit the "
        "chapter, not this file. Run the cells in order: later cells use the names earlier "
        "ones define.*"
    )
    book = nbformat.v4.new_notebook(cells=[head, *cells(chapter.read_text(encoding="utf-8"))])
    book.metadata["kernelspec"] = KERNEL
    book.metadata["language_info"] = {"name": "python"}
    for k, cell in enumerate(book.cells):
        cell["id"] = f"{chapter.stem}-{k}"  # stable ids: the same chapter gives the same file
    return book


def notebook_text(chapter: Path) -> str:
    """The notebook as the text this script writes (nbformat's JSON, newline-terminated)."""
    return nbformat.writes(notebook(chapter)) + "\n"


def write_all(docs: Path = DOCS) -> list[Path]:
    """Write every chapter's notebook atomically; return the paths."""
    written = []
    for chapter in chapters(docs):
        path = notebook_path(chapter)
        path.parent.mkdir(exist_ok=True)
        atomic_write_text(path, notebook_text(chapter))
        written.append(path)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m experiments.notebooks", description=__doc__)
    parser.parse_args(argv)
    for path in write_all():
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
