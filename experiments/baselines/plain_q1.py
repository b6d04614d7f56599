"""A careful plain-numpy Task 1 script: the yardstick of the benchmark.

What a competent contestant would write without a modelling layer: the
handle-by-handle numpy solver, the rigid-bench speeds, and the template filled
with openpyxl. ``python -m experiments.benchmark`` times ``bench-dragon q1``
against it. Usage: ``python -m experiments.baselines.plain_q1 OUT_DIR``.
"""

from __future__ import annotations

import math
import sys
from importlib.resources import files
from pathlib import Path

import numpy as np
import openpyxl

from formulation.dragon import Dragon
from solvers.independent import reference


def main(out: Path, seconds: int = 301, template: Path | None = None) -> None:
    """Solve Task 1 with numpy and write ``out/result1.xlsx`` with openpyxl.

    ``seconds``: the first columns of the template filled (all 301 for the
    benchmark; a test checks a few). ``template``: the workbook filled, with the
    sheets ``位置`` and ``速度`` (default the contest's ``result1.xlsx``, which
    openpyxl takes seconds to load and save; the fast tests pass a small one).
    """
    times = np.arange(float(seconds))
    links = np.asarray(Dragon().link_lengths)
    theta = reference.spiral_chain(0.55, links, times, 1.0, 32 * math.pi)
    x, y = reference.spiral_points(0.55, theta)
    speed = reference.rigid_bench_speeds(0.55, theta, 1.0)
    book = openpyxl.load_workbook(template or files("experiments") / "templates" / "result1.xlsx")
    position, velocity = book["位置"], book["速度"]
    for k in range(links.size + 1):
        for j in range(times.size):
            position.cell(2 + 2 * k, 2 + j, round(float(x[k, j]), 6))
            position.cell(3 + 2 * k, 2 + j, round(float(y[k, j]), 6))
            velocity.cell(2 + k, 2 + j, round(float(speed[k, j]), 6))
    book.save(out / "result1.xlsx")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
