"""The two studies of the docs' "Studies" page, run into a results directory.

``python -m experiments.docs_studies [--results DIR] [--workers N]`` runs them
with :func:`experiments.study.study` into ``DIR/studies/NAME`` and copies each
study's figure to ``DIR/NAME.png``, where ``python -m experiments.docs_figures``
finds it like every other figure. Re-running resumes: finished rows are kept.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import numpy as np

from experiments.study import study

DOCS_STUDIES: dict[str, tuple[str, dict, dict]] = {
    "study_termination_pitch_speed": (
        "q2",
        {},
        {
            "pitch": [round(p, 2) for p in np.arange(0.45, 0.7001, 0.01)],
            "head_speed": [0.8, 1.0, 1.2, 1.5],
        },
    ),
    "study_min_pitch_radius": (
        "q3",
        {},
        {"radius": [3.0, 3.25, 3.5, 3.75, 4.0, 4.25, 4.5, 4.75]},
    ),
}
"""name -> (task, base fields, grid): the termination time over pitch x head speed, and
the smallest pitch over the disc radius (up to 4.75 m: the sweep's smallest pitch, 0.30 m,
puts the head's start 4.8 m out); every row is checked as in a single run."""


def run(results: Path, workers: int = 2) -> list[Path]:
    """Run every docs study into ``results/studies``; return the copied figures."""
    copied = []
    for name, (task, base, grid) in DOCS_STUDIES.items():
        out = results / "studies" / name
        out.parent.mkdir(parents=True, exist_ok=True)
        study(task, base, grid, workers=workers, out=out, progress=sys.stderr)
        target = results / f"{name}.png"
        shutil.copyfile(out / "study.png", target)
        copied.append(target)
    return copied


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m experiments.docs_studies", description=__doc__)
    parser.add_argument("--results", type=Path, default=Path("results"), help="default: results")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    args = parser.parse_args(argv)
    args.results.mkdir(exist_ok=True)
    for path in run(args.results, args.workers):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
