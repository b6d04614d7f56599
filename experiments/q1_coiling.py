"""Task 1: the dragon coiling in, every handle every second, result1.xlsx.

The script only orchestrates: it asks ``solvers.tasks.coiling`` for the motion (one
Ipopt solve), checks it against the independent solver, and writes the xlsx,
the 7-handle table, a JSON summary and a figure.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from experiments.atomic import atomic_write_json
from experiments.figures import dragon_snapshots, save_figure
from experiments.progress import Progress
from experiments.tables import table_handles, write_table
from experiments.tasks import BY_NAME
from experiments.xlsx import template_path, write_motion_workbook
from formulation.dragon import CONTEST_DRAGON
from formulation.paths import ArchimedeanSpiral
from solvers.numerics.path_eval import PathEvaluator
from solvers.scenario import CoilingScenario, TimeGrid

TABLE_EVERY = 60.0
"""The contest's table shows every 60th second."""
CONTEST_TIMES = np.arange(301.0)
"""The time grid of the contest's template result1.xlsx: 0, 1, ..., 300 s."""


def table_columns(times: np.ndarray, every: float = TABLE_EVERY) -> np.ndarray:
    """Indices of the times that are whole multiples of ``every`` seconds."""
    ratio = times / every
    return np.flatnonzero(np.abs(ratio - np.round(ratio)) < 1e-9)


def run(
    scenario: CoilingScenario, grid: TimeGrid, out: Path, progress: Progress | None = None
) -> dict:
    """Compute Task 1 and write its files into ``out``; return the summary.

    ``result1.xlsx`` fills the contest's template, so it is written only for
    the contest's time grid (0, 1, ..., 300 s); the tables, the JSON summary
    and the figure are written for any grid.
    """
    progress = progress or Progress("q1", stream=None)
    out = Path(out)
    times = grid.times()
    with progress.step("solving the motion as one NLP and checking it against the numpy solver"):
        checked = scenario.motion(times)
    motion = checked.answer
    columns = table_columns(times)
    contest_grid = times.size == CONTEST_TIMES.size and np.array_equal(times, CONTEST_TIMES)
    contest_grid = contest_grid and scenario.dragon == CONTEST_DRAGON
    if contest_grid:
        with progress.step("writing result1.xlsx"):
            write_motion_workbook(
                template_path("result1.xlsx"),
                out / "result1.xlsx",
                motion.x,
                motion.y,
                motion.speed,
            )
    with progress.step("writing the 7-handle table"):
        for suffix in (".md", ".csv"):
            write_table(
                out / f"q1_table{suffix}",
                times[columns],
                motion.x[:, columns],
                motion.y[:, columns],
                motion.speed[:, columns],
            )
    with progress.step("drawing q1_dragon.png"):
        spiral = ArchimedeanSpiral(scenario.pitch)
        angle = np.linspace(0, float(motion.u.max()) + 2 * math.pi, 4000)
        path_xy = PathEvaluator(spiral, spiral.params).points(angle)
        shown = columns if columns.size else np.array([0, times.size - 1])
        fig = dragon_snapshots(
            motion.x[:, shown],
            motion.y[:, shown],
            times[shown],
            path_xy,
            f"Coiling in: pitch {scenario.pitch} m, head {scenario.head_speed} m/s",
        )
        save_figure(fig, out / "q1_dragon.png")
    summary = {
        "task": "q1",
        "scenario": BY_NAME["q1"].section(scenario, grid),
        "verified": checked.verified,
        "n_handles": scenario.dragon.n_handles,
        "n_times": int(times.size),
        "solver": {
            "status": motion.status,
            "iterations": motion.iterations,
            "max_link_residual_m": motion.link_residual,
            "max_head_residual_m": motion.head_residual,
            "max_rigid_bench_residual_m_per_s": motion.rigid_bench_residual,
        },
        "independent_solver_disagreement": dict(checked.checks),
        "table_handles": list(table_handles(scenario.dragon.n_handles)),
        "result1_xlsx": "result1.xlsx"
        if contest_grid
        else "not written: the template holds the contest's dragon and grid 0, 1, ..., 300 s only",
        "seconds": {"solver": motion.seconds, "steps": dict(progress.seconds)},
    }
    atomic_write_json(out / "q1.json", summary)
    return summary


if __name__ == "__main__":
    sys.exit(run(CoilingScenario(), TimeGrid(), Path("results"), Progress("q1")) and 0)
