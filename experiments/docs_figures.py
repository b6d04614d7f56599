"""Refresh the figures of the docs from the experiment scripts' outputs.

``python -m experiments.docs_figures [--results DIR]`` copies every figure that
``docs/`` shows from a results directory written by ``bench-dragon all`` (run
it first), its ``design`` subdirectory written by ``bench-dragon design --out
DIR/design`` (chapter 6's figures), and the concept diagrams it draws itself
(``experiments.concept_diagrams``),
so no figure in the docs is drawn by hand. A figure the docs show that no script
wrote is an error. It also writes the interactive viewers the docs embed.
"""

from __future__ import annotations

import argparse
import re
import shutil
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent.parent / "docs"
IMAGE = re.compile(r"!\[[^\]]*\]\(figures/([^)]+)\)")


def figures_shown(docs: Path = DOCS) -> set[str]:
    """File names of the figures the Markdown pages of ``docs`` show."""
    return {m for page in docs.glob("*.md") for m in IMAGE.findall(page.read_text("utf-8"))}


def refresh(results: Path, docs: Path = DOCS) -> list[str]:
    """Copy the shown figures from ``results`` into ``docs/figures``; return their names.

    Raises
    ------
    FileNotFoundError
        If a figure the docs show is not in ``results``.
    """
    from experiments.concept_diagrams import draw_all

    draw_all(results)  # the concept diagrams need no run: drawn fresh into the results
    found = {}
    for folder in (results, results / "design"):
        found.update(
            {name: folder / name for name in figures_shown(docs) if (folder / name).is_file()}
        )
    missing = sorted(set(figures_shown(docs)) - set(found))
    if missing:
        raise FileNotFoundError(
            f"results must hold every figure the docs show; {results} lacks {', '.join(missing)} "
            "(run `bench-dragon all --out` into it first, and `bench-dragon design --out` into "
            "its design subdirectory)"
        )
    names = sorted(found)
    for name in names:
        shutil.copyfile(found[name], docs / "figures" / name)
    return names


DOCS_VIEWERS = ("q1", "q4")
"""The interactive viewers the docs embed (``docs/viewers/q1_viewer.html``, ...)."""


def refresh_viewers(docs: Path = DOCS) -> list[str]:
    """Write the embedded viewers into ``docs/viewers`` with ``bench-dragon view``'s code."""
    from experiments import viewer

    target = docs / "viewers"
    target.mkdir(exist_ok=True)
    names = []
    for which in DOCS_VIEWERS:
        names += viewer.run(viewer.ViewerSettings(which), target)["files"]
    return names


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m experiments.docs_figures", description=__doc__)
    parser.add_argument("--results", type=Path, default=Path("results"), help="default: results")
    args = parser.parse_args(argv)
    try:
        names = refresh(args.results)
    except FileNotFoundError as error:
        print(f"docs_figures: error: {error}", file=sys.stderr)
        return 2
    print(f"copied {len(names)} figures into {DOCS / 'figures'}")
    print(f"wrote {', '.join(refresh_viewers())} into {DOCS / 'viewers'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
