"""Task 4: turning around on the S-curve, every handle every second, result4.xlsx.

The script only orchestrates: it builds the S-curve (``formulation.turnaround``),
asks ``solvers.tasks.turnaround`` for the motion from -100 s to 100 s (one Ipopt
solve), checks it against the independent numpy solver, and writes the xlsx,
the 7-handle table, a JSON summary and two figures. It also answers the
contest's question whether another ratio of the arcs gives a shorter curve.

The summary is a dict of sections (``s_curve``, ``shortening``, ``motion``,
...), each made by one function, so that later studies (the smallest gap
between benches over the motion, the shortest S-curve under the arc-fit assumption) are
further sections with no change to the existing ones.
"""

from __future__ import annotations

import sys
from concurrent.futures import Future
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from experiments.atomic import atomic_write_json
from experiments.pools import SIDE_BY_SIDE, InProcess, abandon, finish, local_pool, timed
from experiments.preload import preload
from experiments.progress import Progress
from experiments.tables import table_handles, write_table
from experiments.tasks import BY_NAME
from experiments.xlsx import template_path, write_motion_workbook
from formulation.dragon import CONTEST_DRAGON, Dragon
from formulation.turnaround import TurnaroundGeometry, TurnaroundPath
from solvers.independent.certificate import Certificate
from solvers.numerics.path_eval import PathEvaluator
from solvers.numerics.trajectory import Trajectory
from solvers.scenario import Result, TurnaroundScenario
from solvers.tasks.turnaround import (
    lengths_by_ratio,
)

if TYPE_CHECKING:  # matplotlib is imported after the second process has started, in a
    # thread while the motion is solved (experiments.preload)
    import matplotlib.pyplot as plt

CONTEST_TIMES = np.arange(-100.0, 101.0)
"""The time grid of the contest's template result4.xlsx: -100, -99, ..., 100 s."""
TABLE_TIMES = np.array([-100.0, -50.0, 0.0, 50.0, 100.0])
"""The moments of the contest's table."""
LENGTH_RATIOS = (0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 5.0, 10.0)
"""Ratios r1 / r2 at which the S-curve's length is tabulated."""
LENGTH_TOL = 1e-9
"""Lengths (m) closer than this count as equal in the shortening verdict."""
PATH_MARGINS = {
    "left": 0.04,
    "right": 0.985,
    "bottom": 0.035,
    "top": 0.925,
    "wspace": 0.12,
    "hspace": 0.115,
}
"""``q4_path.png``'s margins (fractions of its 13 x 8.8 in): ``tight_layout``'s on the contest,
with room for wider tick labels. Finding them took 0.35 s of a 0.9 s drawing."""
SPEEDS_MARGINS = {"left": 0.066, "right": 0.985, "bottom": 0.122, "top": 0.92, "wspace": 0.13}
"""``q4_speeds.png``'s margins (fractions of its 13 x 4.8 in): ``tight_layout``'s on the contest,
with room for the speed labels of a 100 m/s head. Finding them took 0.14 s of 0.47 s."""


def run(
    scenario: TurnaroundScenario, settings: None, out: Path, progress: Progress | None = None
) -> dict:
    """Compute Task 4 and write its files into ``out``; return the summary.

    ``settings`` is None: Task 4 has no settings beyond its scenario. With two
    cores the shortest S-curve (its shape NLP, motion and certificate, which
    need nothing of the rest) is found in a second process meanwhile; it is the
    same in either process.
    """
    progress = progress or Progress("q4", stream=None)
    times = task_times(scenario)
    pool = local_pool(SIDE_BY_SIDE)
    if isinstance(pool, InProcess):  # one core, or this is already a pool's worker
        return _run(scenario, settings, Path(out), progress, times, None)
    with pool:  # one job: one process is started
        # the bound method: the other process imports the solvers only, not this script
        shorter = pool.submit(timed, scenario.shortest, times=times)
        try:
            summary = _run(scenario, settings, Path(out), progress, times, shorter)
        except BaseException:  # a failure here or Ctrl-C: the other process stops too
            abandon(pool)
            raise
        finish(pool, [shorter])
        return summary


def _run(
    scenario: TurnaroundScenario,
    settings: None,
    out: Path,
    progress: Progress,
    times: np.ndarray,
    shorter: Future | None,
) -> dict:
    """:func:`run`, with the shortest S-curve from ``shorter`` (None: found here, last)."""
    figures = preload()
    dragon = scenario.dragon
    geometry = scenario.geometry
    with progress.step("solving the motion as one NLP and checking it against the numpy solver"):
        checked = scenario.motion(times)
    motion = checked.answer
    contest_dragon = dragon == CONTEST_DRAGON and times.size == CONTEST_TIMES.size
    if contest_dragon:
        with progress.step("writing result4.xlsx"):
            write_motion_workbook(
                template_path("result4.xlsx"),
                out / "result4.xlsx",
                motion.x,
                motion.y,
                motion.speed,
            )
    columns = np.searchsorted(times, TABLE_TIMES[np.isin(TABLE_TIMES, times)])
    with progress.step("writing the 7-handle table"):
        for suffix in (".md", ".csv"):
            write_table(
                out / f"q4_table{suffix}",
                times[columns],
                motion.x[:, columns],
                motion.y[:, columns],
                motion.speed[:, columns],
            )
    with progress.step("drawing q4_path.png and q4_speeds.png"):
        figures.ready()
        from experiments.figures import save_figure

        save_figure(path_figure(geometry, motion, columns), out / "q4_path.png")
        save_figure(speeds_figure(motion), out / "q4_speeds.png")
    with progress.step("tabulating the S-curve's length against the ratio"):
        shortening = shortening_section(scenario)
    with progress.step("certifying that no benches touch from -100 s to 100 s"):
        window = (float(times[0]), float(times[-1]))
        clearance = min_gap_section(scenario.clearance(window).answer, window)
    title = "finding and certifying the shortest S-curve inside the disc"
    if shorter is not None:
        title = "waiting for the shortest S-curve inside the disc (found in a second process)"
    with progress.step(title):
        found, seconds = (
            timed(scenario.shortest, times=times) if shorter is None else shorter.result()
        )
        shortest = shortest_section(found)
    summary = {
        "task": "q4",
        "scenario": BY_NAME["q4"].section(scenario, settings),
        "verified": checked.verified,
        "s_curve": geometry.as_dict(),
        "shortening": shortening,
        "motion": motion_section(motion, geometry, dragon),
        "solver": solver_section(motion),
        "independent_solver_disagreement": dict(checked.checks),
        "min_gap": clearance,
        "shortest_collision_free": {
            **shortest,
            "contest_max_handle_speed_m_per_s": float(motion.speed.max()),
        },
        "table_handles": list(table_handles(dragon.n_handles)),
        "result4_xlsx": "result4.xlsx"
        if contest_dragon
        else "not written: the template holds the contest's dragon and -100 .. 100 s only",
        "seconds": {
            "solver": motion.seconds,
            "steps": dict(progress.seconds),
            "shortest_s_curve": seconds,
        },
    }
    atomic_write_json(out / "q4.json", summary)
    return summary


def task_times(scenario: TurnaroundScenario) -> np.ndarray:
    """The contest's whole seconds -100 .. 100 that the model supports for this scenario.

    All of them for the contest's dragon at 1 m/s; a shorter dragon (or a faster
    head) leaves the in-spiral's supported passage earlier
    (:meth:`solvers.scenario.TurnaroundScenario.supported_times`), and the
    grid ends there.
    """
    earliest, latest = scenario.supported_times()
    grid = CONTEST_TIMES
    times = grid[(grid >= earliest) & (grid <= latest)]
    if times.size < 2 or times[0] > 0:
        raise ValueError(
            f"head_speed must leave the dragon on the path for part of -100 .. 100 s; "
            f"this scenario supports only [{earliest:.6g}, {latest:.6g}] s"
        )
    return times


def min_gap_section(found: Certificate, window: tuple[float, float]) -> dict:
    """The certified smallest gap between non-adjacent benches over ``window``, for ``q4.json``."""
    return {
        "window_s": [float(window[0]), float(window[1])],
        "certified_min_gap_m": found.min_gap_bound,
        "nearest_miss": found.closest,
        "motion_evaluations": found.n_motion_calls,
        "pair_evaluations": found.n_pair_evaluations,
    }


def shortest_section(shortest: Result) -> dict:
    """The shortest S-curve under the arc-fit assumption, entered further in, certified free.

    Entering the S-curve at a point of the in-spiral inside the disc shortens
    it; the smaller arc shrinks too, until the head's bench no longer fits as
    its chord: that is the binding constraint
    (:func:`solvers.tasks.turnaround.shortest_entry`, and the
    shape NLP of :mod:`solvers.tasks.shortest_turnaround` with the non-overlap
    constraints, which must agree with it). The motion along it is solved by
    the same NLP, checked by the independent solver, and certified free of
    contacts by the exact test (:meth:`solvers.scenario.TurnaroundScenario.shortest`).
    """
    scenario, curve = shortest.scenario, shortest.answer
    geometry, by_nlp, motion = curve.geometry, curve.shape_nlp, curve.motion
    dragon = scenario.dragon
    contest = scenario.geometry
    return {
        "s_curve": geometry.as_dict(),
        "entry_radius_m": geometry.b * geometry.entry_theta,
        "length_m": geometry.length,
        "shorter_than_contest_by_m": contest.length - geometry.length,
        "binding_constraint": (
            f"the head's {float(dragon.link_lengths.max())} m link just fits as a chord of "
            f"the second arc (radius {geometry.arc2.radius:.6f} m); no benches touch"
        ),
        "min_gap": min_gap_section(
            curve.clearance, (float(motion.times[0]), float(motion.times[-1]))
        ),
        "shape_nlp": {
            "entry_polar_angle_rad": by_nlp.entry_theta,
            "length_m": by_nlp.length,
            "closed_form_entry_polar_angle_rad": by_nlp.closed_form_entry_theta,
            "disagreement_rad": by_nlp.disagreement,
            "pairs_kept_apart": by_nlp.n_pairs,
            "largest_separation_multiplier": by_nlp.separation_multipliers_max,
            "status": by_nlp.status,
            "iterations": by_nlp.iterations,
            "what": "minimise L(theta_E) s.t. chain at the nearest-miss moment, a separating "
            "line for every pair within 0.5 m then, and both arcs >= half the head link; "
            "the separation multipliers ~0 show non-overlap is not the binding constraint",
        },
        "max_handle_speed_m_per_s": float(motion.speed.max()),
        "independent_solver_disagreement": {
            k: shortest.checks[k] for k in ("position_m", "speed_m_per_s")
        },
    }


def shortening_section(scenario: TurnaroundScenario) -> dict:
    """The S-curve's length for several ratios, by both constructions, and the verdict.

    The table is :func:`solvers.tasks.turnaround.lengths_by_ratio`: each ratio
    constructed in closed form and by the independent solver's tangency
    equation, so it checks the claim that the length does not depend on the ratio.
    """
    table = lengths_by_ratio(scenario.pitch, scenario.radius, scenario.dragon, LENGTH_RATIOS)
    return {
        "question": "Can the arcs be adjusted, keeping every tangency, so that the S-curve "
        "is shorter?",
        "answer": "No. With the entry and exit fixed, both arcs turn by 2 arctan(theta_E) and "
        "r1 + r2 = R sqrt(1 + theta_E^2) / theta_E for every ratio, so the length "
        "L = 2 b sqrt(1 + theta_E^2) arctan(theta_E) does not depend on the ratio; only the "
        "split of the turn between the arcs and the tangent point (on the chord, dividing it "
        "ratio : 1) move. A shorter S-curve needs an entry point further in.",
        "what_each_length_rests_on": {
            "length_formula_m": "entry and exit fixed on the disc's boundary (X = -P), the "
            "contest's S-curve; every ratio gives it",
            "shortest_collision_free": "the entry moved inwards with the ratio fixed, under the "
            "arc-fit condition min(r1, r2) >= half the head's link, which is an assumption of the "
            "model, not physics (docs chapter 6)",
            "bench-dragon design": "design.json's 'shortest' (problem A): entry, exit and ratio "
            "free, and only what physics demands: inside the disc, no two benches touching, the "
            "chain regular with no handle above the limit over the whole passage. It is the "
            "answer to 'can it be shortened?' once the arc-fit assumption is dropped.",
        },
        "shorter_by_another_ratio": table.largest_deviation > LENGTH_TOL,
        "length_formula_m": table.formula,
        "length_by_ratio": table.rows,
        "largest_deviation_from_formula_m": table.largest_deviation,
    }


def motion_section(motion: Trajectory, geometry: TurnaroundGeometry, dragon: Dragon) -> dict:
    """Where the dragon is at the ends of the time grid, and its speed range."""
    first, last = 0, motion.times.size - 1
    return {
        "n_handles": dragon.n_handles,
        "n_times": int(motion.times.size),
        "times_s": [float(motion.times[first]), float(motion.times[last])],
        "tail_behind_entry_at_start_m": float(motion.u[-1, first]),
        "tail_behind_entry_at_end_m": float(motion.u[-1, last]),
        "head_out_along_out_spiral_at_end_m": float(-motion.u[0, last] - geometry.length),
        "speed_range_m_per_s": [float(motion.speed.min()), float(motion.speed.max())],
    }


def solver_section(motion: Trajectory) -> dict:
    """Ipopt's status and the residuals checked after the solve."""
    return {
        "status": motion.status,
        "iterations": motion.iterations,
        "max_link_residual_m": motion.link_residual,
        "max_head_residual_m": motion.head_residual,
        "max_rigid_bench_residual_m_per_s": motion.rigid_bench_residual,
    }


def _path_pieces(geometry: TurnaroundGeometry, u_max: float, u_min: float) -> list:
    """(label, colour, points) of the four pieces, for the figure."""
    path = TurnaroundPath(geometry)
    evaluator = PathEvaluator(path, path.params)
    _, joint, end = geometry.joints
    pieces = [
        ("in-spiral", "0.6", np.linspace(0.0, u_max, 6000)),
        ("arc 1", "tab:red", np.linspace(joint, 0.0, 200)),
        ("arc 2", "tab:orange", np.linspace(end, joint, 200)),
        ("out-spiral", "tab:cyan", np.linspace(min(u_min, end), end, 2000)),
    ]
    return [(label, colour, evaluator.points(u)) for label, colour, u in pieces]


def _draw_path(ax: plt.Axes, geometry: TurnaroundGeometry, pieces: list, legend: bool) -> None:
    from experiments.figures import plt

    disc = plt.Circle((0, 0), geometry.radius, fill=False, ls="--", color="0.3", lw=0.8)
    ax.add_patch(disc)
    for label, colour, (x, y) in pieces:
        wide = label.startswith("arc")
        ax.plot(x, y, color=colour, lw=2.0 if wide else 0.8, label=label if legend else None)
    ax.set_aspect("equal")
    ax.tick_params(labelsize=7)


def path_figure(
    geometry: TurnaroundGeometry, motion: Trajectory, columns: np.ndarray
) -> plt.Figure:
    """The S-curve up close, then the dragon on the whole path at the table's moments."""
    from experiments.figures import plt

    pieces = _path_pieces(geometry, float(motion.u.max()) + 5.0, float(motion.u.min()))
    fig, axes = plt.subplots(2, 3, figsize=(13, 8.8))
    ax = axes.flat[0]
    _draw_path(ax, geometry, pieces, legend=True)
    for arc, colour in ((geometry.arc1, "tab:red"), (geometry.arc2, "tab:orange")):
        ax.plot(*arc.centre, "+", color=colour, ms=9)
    named = (("entry", geometry.entry), ("tangent point", geometry.tangent_point))
    for name, point in (*named, ("exit", geometry.exit)):
        ax.plot(*point, "o", color="black", ms=4)
        ax.annotate(name, point, textcoords="offset points", xytext=(4, 4), fontsize=7)
    reach = 1.15 * geometry.radius
    ax.set_xlim(-reach, reach)
    ax.set_ylim(-reach, reach)
    ax.legend(loc="lower left", fontsize=7)
    ax.set_title(
        f"S-curve: L = {geometry.length:.6f} m, r1 = {geometry.arc1.radius:.4f} m, "
        f"r2 = {geometry.arc2.radius:.4f} m",
        fontsize=9,
    )
    reach = 1.05 * float(np.max(np.hypot(motion.x[:, columns], motion.y[:, columns])))
    for ax in axes.flat[1 + len(columns) :]:
        ax.set_axis_off()  # a shorter dragon's grid ends before 100 s
    for ax, j in zip(axes.flat[1:], columns, strict=False):
        _draw_path(ax, geometry, pieces, legend=False)
        ax.plot(motion.x[:, j], motion.y[:, j], "-", color="tab:blue", lw=1.0)
        ax.plot(motion.x[0, j], motion.y[0, j], "o", color="tab:red", ms=5)
        ax.plot(motion.x[-1, j], motion.y[-1, j], "s", color="tab:green", ms=4)
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, reach)
        ax.set_title(f"t = {motion.times[j]:g} s", fontsize=9)
    fig.suptitle(
        f"Turning around: pitch {geometry.pitch} m, disc radius {geometry.radius} m, "
        f"ratio {geometry.ratio:g} (red dot: head's front handle, green: tail's rear handle)"
    )
    fig.subplots_adjust(**PATH_MARGINS)
    return fig


def _plain_label(k: int, n_handles: int) -> str:
    """A handle's name in plain ASCII (matplotlib's default font has no CJK glyphs)."""
    if k == 0:
        return "head"
    if k >= n_handles - 2:
        return "tail front" if k == n_handles - 2 else "tail rear"
    return f"body {k}"


def speeds_figure(motion: Trajectory, handles: tuple[int, ...] | None = None) -> plt.Figure:
    """Speeds over time: the table's handles as curves, every handle as an image.

    The samples are the trajectory's times (every second). Once the head is
    past the S-curve a handle's speed oscillates with the passage of the
    benches over the joints, about 1.65 s per bench, faster than one sample
    per second resolves: the lines between the dots are not the motion.
    """
    from experiments.figures import plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(13, 4.8))
    n_handles = motion.speed.shape[0]
    for k in table_handles(n_handles) if handles is None else handles:
        left.plot(
            motion.times, motion.speed[k], ".-", lw=0.5, ms=3, label=_plain_label(k, n_handles)
        )
    left.set_xlabel("t (s)")
    left.set_ylabel("speed (m/s)")
    left.set_title("Handles of the contest's table (samples every second)")
    left.legend(fontsize=7)
    image = right.imshow(
        motion.speed,
        aspect="auto",
        origin="lower",
        extent=(motion.times[0], motion.times[-1], -0.5, motion.speed.shape[0] - 0.5),
        cmap="viridis",
    )
    right.set_xlabel("t (s)")
    right.set_ylabel("handle (0 = head's front handle)")
    right.set_title("Every handle")
    fig.colorbar(image, ax=right, label="speed (m/s)")
    fig.subplots_adjust(**SPEEDS_MARGINS)
    return fig


if __name__ == "__main__":
    sys.exit(run(TurnaroundScenario(), None, Path("results"), Progress("q4")) and 0)
