"""Task 2: the termination moment, result2.xlsx, the contact and the gap history.

``solvers.tasks.termination`` finds the moment (certificate + termination NLP, each
checking the other); this script checks the dragon at that moment against the
independent solver and writes the xlsx, the 7-handle table, a JSON summary and
three figures: the contact with a zoomed inset, the smallest gap over time, and
the contacting bench's gaps to its neighbours on the next turn. With two cores
the figures are drawn in a second process (:mod:`experiments.drawing`), which
imports matplotlib while the moment is computed.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

from experiments.atomic import atomic_write_json
from experiments.drawing import SideDrawing
from experiments.progress import Progress
from experiments.smallest_gaps import smallest_gaps
from experiments.tables import table_handles, write_table
from experiments.tasks import BY_NAME
from experiments.xlsx import template_path, write_snapshot_workbook
from formulation.dragon import CONTEST_DRAGON, Dragon
from formulation.paths import ArchimedeanSpiral
from solvers.independent import rectangles
from solvers.independent.certificate import spiral_motion
from solvers.numerics.path_eval import PathEvaluator
from solvers.scenario import CoilingScenario, Result
from solvers.tasks.termination import Termination


def run(
    scenario: CoilingScenario, settings: None, out: Path, progress: Progress | None = None
) -> dict:
    """Compute Task 2 and write its files into ``out``; return the summary.

    ``settings`` is None: Task 2 has no settings beyond its scenario.
    """
    progress = progress or Progress("q2", stream=None)
    out = Path(out)
    contest_dragon = scenario.dragon == CONTEST_DRAGON
    with SideDrawing() as drawing:
        checked = _compute_and_write(scenario, out, progress, drawing, contest_dragon)
        with progress.step("saving q2_contact.png, q2_gap.png and q2_pairs.png once drawn"):
            drawing.wait()
    dragon = scenario.dragon
    found = checked.answer
    at = found.trajectory
    summary = {
        "task": "q2",
        "scenario": BY_NAME["q2"].section(scenario, settings),
        "verified": checked.verified,
        "termination_time": found.time,
        "contact": {
            "benches": list(found.pair),
            "corner": {"bench": found.corner[0], "corner": found.corner[1]},
            "edge": {"bench": found.edge[0], "edge": found.edge[1]},
            "exact_signed_distance_m": found.contact_gap,
            "bench_numbering": f"0 = the head bench, 1.. = body benches, "
            f"{dragon.n_benches - 1} = the tail",
        },
        "certificate": {
            "no_contact_before_s": found.certificate.t_lo,
            "overlap_at_s": found.certificate.t_hi,
            "certified_gap_lower_bound_up_to_contact_m": found.certificate.min_gap_bound,
            "nearest_miss": found.certificate.closest,
            "motion_evaluations": found.certificate.n_motion_calls,
            "pair_evaluations": found.certificate.n_pair_evaluations,
        },
        "nlp": {**found.nlp, "bracket_s": list(found.bracket)},
        "nlp_minus_certificate_s": found.time - found.certificate.t_hi,
        "independent_solver_disagreement": {
            k: v for k, v in checked.checks.items() if k in ("position_m", "speed_m_per_s")
        },
        "solver": {
            "status": at.status,
            "max_link_residual_m": at.link_residual,
            "max_head_residual_m": at.head_residual,
        },
        "table_handles": list(table_handles(scenario.dragon.n_handles)),
        "result2_xlsx": "result2.xlsx"
        if contest_dragon
        else "not written: the template holds the contest's dragon only",
        "seconds": {"termination": found.seconds, "steps": dict(progress.seconds)},
    }
    atomic_write_json(out / "q2.json", summary)
    return summary


def _compute_and_write(
    scenario: CoilingScenario,
    out: Path,
    progress: Progress,
    drawing: SideDrawing,
    contest_dragon: bool,
) -> Result:
    """The checked moment; its figures handed to ``drawing``, then its xlsx and table written."""
    with progress.step("certifying the motion, solving the termination NLP, checking the dragon"):
        checked = scenario.termination()
    found = checked.answer
    at = found.trajectory
    with progress.step("computing the figures' data and handing it to be drawn"):
        _figures(found, scenario, out, drawing)
    with progress.step("writing result2.xlsx and the 7-handle table"):
        if contest_dragon:
            write_snapshot_workbook(
                template_path("result2.xlsx"),
                out / "result2.xlsx",
                at.x[:, 0],
                at.y[:, 0],
                at.speed[:, 0],
            )
        for suffix in (".md", ".csv"):
            write_table(out / f"q2_table{suffix}", at.times, at.x, at.y, at.speed)
    return checked


def _figures(
    found: Termination, scenario: CoilingScenario, out: Path, drawing: SideDrawing
) -> None:
    """The three figures' data, computed here, each handed to ``drawing`` once it is ready."""
    at = found.trajectory
    dragon = scenario.dragon
    spiral = ArchimedeanSpiral(scenario.pitch)
    angle = np.linspace(0, float(at.u.max()) + 2 * math.pi, 6000)
    path_xy = PathEvaluator(spiral, spiral.params).points(angle)
    corners = rectangles.bench_corners(at.x[:, 0], at.y[:, 0], dragon)
    bench, corner = found.corner
    point = tuple(corners[bench, rectangles.CORNER_NAMES.index(corner)])
    i, j = found.pair
    drawing.draw(
        "contact_figure",
        out / "q2_contact.png",
        at.x[:, 0],
        at.y[:, 0],
        corners,
        found.pair,
        point,
        path_xy,
        f"t = {found.time:.6f} s: the {corner} corner of bench {bench} touches "
        f"the {found.edge[1]} of bench {found.edge[0]}",
    )
    history = found.certificate
    motion = spiral_motion(
        scenario.pitch, scenario.head_speed, 2 * math.pi * scenario.start_turn, dragon
    )
    latest = scenario.reachable_time()
    window = (max(0.0, found.time - 15.0 / scenario.head_speed), latest)
    after = np.linspace(found.time, latest, 300)
    drawing.draw(
        "gap_history_figure",
        out / "q2_gap.png",
        np.asarray(history.history_times),
        np.asarray(history.history_min_gap),
        [(found.time, f"first contact {found.time:.4f} s, benches {i} & {j}")],
        "Smallest gap between non-adjacent benches (certified part)",
        window=window,
        after=(after, smallest_gaps(motion, dragon, after)),
    )
    times, gaps = _pair_gaps(found, motion, dragon, latest)
    drawing.draw(
        "pair_gaps_figure",
        out / "q2_pairs.png",
        times,
        gaps,
        found.time,
        f"Bench {i} against the benches of the next turn; first contact {found.time:.4f} s",
    )


def _pair_gaps(
    found: Termination, motion, dragon: Dragon, latest: float
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Exact gaps of the contacting bench to its neighbours on the next turn, around the contact."""
    first, partner = found.pair
    times = np.arange(max(0.0, found.time - 16.0), min(latest, found.time + 8.0), 0.01)
    drawn = range(max(first + 2, partner - 2), min(dragon.n_benches, partner + 5))
    x, y, _, _ = motion.front(times, drawn[-1] + 2)  # the chain up to the last bench drawn
    corners = rectangles.bench_corners(x, y, dragon)
    gaps = {
        f"benches {first} and {j}": rectangles.signed_distance(corners[first], corners[j]).distance
        for j in drawn
    }
    return times, gaps


if __name__ == "__main__":
    sys.exit(run(CoilingScenario(), None, Path("results"), Progress("q2")) and 0)
