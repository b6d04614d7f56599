"""Task 1: the dragon coiling in, every handle every second, result1.xlsx.

The script only orchestrates: it asks ``solvers.tasks.coiling`` for the motion (one
Ipopt solve), checks it against the independent solver, and writes the xlsx,
the 7-handle table, a JSON summary and a figure.
"""

from __future__ import annotations

import math
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from experiments.atomic import atomic_write_json
from experiments.figures import dragon_snapshots, save_figure
from experiments.progress import Progress
from experiments.tables import CONTEST_TABLE_HANDLES, write_table
from experiments.xlsx import template_path, write_motion_workbook
from formulation.dragon import Dragon
from formulation.paths import ArchimedeanSpiral
from solvers.numerics.path_eval import PathEvaluator
from solvers.numerics.verification import verify_coiling
from solvers.tasks.coiling import coiling_trajectory

TABLE_EVERY = 60.0
"""The contest's table shows every 60th second."""
CONTEST_TIMES = np.arange(301.0)
"""The time grid of the contest's template result1.xlsx: 0, 1, ..., 300 s."""


@dataclass(frozen=True)
class CoilingSettings:
    """Parameters of Task 1.

    Attributes
    ----------
    pitch
        Spiral pitch (m).
    head_speed
        Speed of the head's front handle along the spiral (m/s).
    start_turn
        Turn on which the head starts, on the positive x axis (polar angle
        2 pi start_turn).
    t_end
        Last time (s).
    step
        Time step (s); the times are 0, step, 2 step, ... up to t_end.
    """

    pitch: float = 0.55
    head_speed: float = 1.0
    start_turn: float = 16.0
    t_end: float = 300.0
    step: float = 1.0

    def times(self) -> np.ndarray:
        """The time grid, 0 .. t_end."""
        for name in ("t_end", "step"):
            value = getattr(self, name)
            if not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number of seconds, got {value!r}")
        if self.t_end < 0:
            raise ValueError(f"t_end must be >= 0 s, got {self.t_end!r}")
        if not self.step > 0:
            raise ValueError(f"step must be > 0 s, got {self.step!r}")
        count = math.floor(self.t_end / self.step + 1e-9) + 1
        if count > 100_000:
            raise ValueError(
                f"step must be >= t_end / 99999 = {self.t_end / 99_999:g} s "
                f"(at most 100000 times), got {self.step!r}"
            )
        return self.step * np.arange(count)


def table_columns(times: np.ndarray, every: float = TABLE_EVERY) -> np.ndarray:
    """Indices of the times that are whole multiples of ``every`` seconds."""
    ratio = times / every
    return np.flatnonzero(np.abs(ratio - np.round(ratio)) < 1e-9)


def run(settings: CoilingSettings, out: Path, progress: Progress | None = None) -> dict:
    """Compute Task 1 and write its files into ``out``; return the summary.

    ``result1.xlsx`` fills the contest's template, so it is written only for
    the contest's time grid (0, 1, ..., 300 s); the tables, the JSON summary
    and the figure are written for any grid.
    """
    progress = progress or Progress("q1", stream=None)
    out = Path(out)
    dragon = Dragon()
    times = settings.times()
    with progress.step("solving the motion as one NLP"):
        motion = coiling_trajectory(
            times, settings.pitch, settings.start_turn, settings.head_speed, dragon
        )
    with progress.step("checking against the independent solver"):
        agreement = verify_coiling(
            motion, settings.pitch, settings.start_turn, settings.head_speed, dragon
        )
    columns = table_columns(times)
    contest_grid = times.size == CONTEST_TIMES.size and np.array_equal(times, CONTEST_TIMES)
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
        spiral = ArchimedeanSpiral(settings.pitch)
        angle = np.linspace(0, float(motion.u.max()) + 2 * math.pi, 4000)
        path_xy = PathEvaluator(spiral, spiral.params).points(angle)
        shown = columns if columns.size else np.array([0, times.size - 1])
        fig = dragon_snapshots(
            motion.x[:, shown],
            motion.y[:, shown],
            times[shown],
            path_xy,
            f"Coiling in: pitch {settings.pitch} m, head {settings.head_speed} m/s",
        )
        save_figure(fig, out / "q1_dragon.png")
    summary = {
        "task": "q1",
        "parameters": asdict(settings),
        "n_handles": dragon.n_handles,
        "n_times": int(times.size),
        "solver": {
            "status": motion.status,
            "iterations": motion.iterations,
            "max_link_residual_m": motion.link_residual,
            "max_head_residual_m": motion.head_residual,
            "max_rigid_bench_residual_m_per_s": motion.rigid_bench_residual,
        },
        "independent_solver_disagreement": agreement.as_dict(),
        "table_handles": list(CONTEST_TABLE_HANDLES),
        "result1_xlsx": "result1.xlsx"
        if contest_grid
        else "not written: the template holds the contest grid 0, 1, ..., 300 s only",
        "seconds": {"solver": motion.seconds, "steps": dict(progress.seconds)},
    }
    atomic_write_json(out / "q1.json", summary)
    return summary


if __name__ == "__main__":
    sys.exit(run(CoilingSettings(), Path("results"), Progress("q1")) and 0)
