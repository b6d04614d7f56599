"""Task 3: the smallest pitch that reaches the turnaround disc, with its evidence.

``solvers.tasks.min_pitch`` sweeps the pitch (each pitch certified exactly), polishes
the answer with the grazing NLP and confirms it by certificates just above
and below (and, on request, by an independent search on the certificate alone).
This script writes q3.json and three figures: the sweep (smallest gap over the
approach against the pitch), the dragon at the binding moment, and the smallest
gap over the approach's last 20 s at the answer.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from experiments.atomic import atomic_write_json
from experiments.pools import InProcess, finish
from experiments.preload import preload
from experiments.progress import Progress
from experiments.smallest_gaps import approach_gaps
from experiments.tasks import BY_NAME
from formulation.paths import ArchimedeanSpiral
from solvers.independent import rectangles
from solvers.numerics.path_eval import PathEvaluator
from solvers.scenario import CoilingScenario, PitchSearch
from solvers.tasks.min_pitch import WORKERS, Approach, MinPitch, approach_end, certifying_pool

if TYPE_CHECKING:  # imported in a thread while the sweep runs (see run)
    import matplotlib.pyplot as plt


def run(
    scenario: CoilingScenario, search: PitchSearch, out: Path, progress: Progress | None = None
) -> dict:
    """Compute Task 3 and write its files into ``out``; return the summary.

    The scenario's pitch is the unknown; its dragon, start turn and head
    speed are used, and ``search`` gives the disc and the swept pitches.
    """
    progress = progress or Progress("q3", stream=None)
    out = Path(out)
    dragon = scenario.dragon
    with certifying_pool(WORKERS) as pool:
        # The figure modules are imported now, once the worker is started, in a thread: the
        # worker starts on the other core meanwhile (imported before it, it waited 0.65 s).
        figures = preload()
        with progress.step(
            f"sweeping {search.pitches().size} pitches, solving the grazing NLP, certifying"
        ):
            checked = scenario.min_pitch(
                search,
                report=lambda approach: progress.tick("." if approach.feasible else "x"),
                pool=pool,
            )
        found = checked.answer
        with progress.step("drawing q3_pitch_sweep.png, q3_contact.png and q3_approach.png"):
            # the approach's gaps (numpy, no matplotlib) in the worker while the others are drawn
            end = approach_end(found.pitch, search.radius, scenario.start_turn, scenario.head_speed)
            approach = (InProcess() if pool is None else pool.executor).submit(
                approach_gaps, found.pitch, scenario.start_turn, scenario.head_speed, dragon, end
            )
            figures.ready()
            from experiments.figures import save_figure

            save_figure(_sweep_figure(found), out / "q3_pitch_sweep.png")
            save_figure(_contact_figure(found, scenario, search), out / "q3_contact.png")
            figure = _approach_figure(found, search, *approach.result())
            if pool is not None:
                finish(pool.executor, [approach])
            save_figure(figure, out / "q3_approach.png")
    contact = found.contact
    summary = {
        "task": "q3",
        "scenario": BY_NAME["q3"].section(scenario, search),
        "verified": checked.verified,
        "min_pitch": found.pitch,
        "binding_contact": {
            "benches": sorted([contact.corner_bench, contact.edge_bench]),
            "corner": {
                "bench": contact.corner_bench,
                "corner": rectangles.CORNER_NAMES[contact.corner],
            },
            "edge": {"bench": contact.edge_bench, "edge": rectangles.EDGE_NAMES[contact.edge]},
            "time_s": found.t,
            "head_radius_m": found.head_radius,
            "head_polar_angle_rad": found.head_polar_angle,
            "at_the_disc_boundary": found.at_end,
            "bench_numbering": f"0 = the head bench, 1.. = body benches, "
            f"{dragon.n_benches - 1} = the tail",
        },
        "evidence": {
            "bisection_bracket_m": list(found.bisection)
            if found.bisection
            else "skipped (--no-bisect); tests/test_min_pitch.py always runs it",
            "independent_search": [_evidence(a) for a in found.search],
            "certificate_above": _evidence(found.above),
            "certificate_below": _evidence(found.below),
            "grazing_nlp": found.nlp,
        },
        "monotone_in_pitch": not found.islands,
        "feasible_islands_below_m": [list(island) for island in found.islands],
        "sweep": [_evidence(a) for a in found.sweep],
        "seconds": {"min_pitch": found.seconds, "steps": dict(progress.seconds)},
    }
    atomic_write_json(out / "q3.json", summary)
    return summary


def _evidence(approach: Approach) -> dict:
    c = approach.certificate
    entry = {"pitch_m": approach.pitch, "collision_free": approach.feasible}
    if approach.feasible:
        entry["certified_min_gap_m"] = c.min_gap_bound
        entry["nearest_miss"] = c.closest
    else:
        # the sweep stops at the first proven overlap, without locating the first contact
        entry["overlap_proven_at_s"] = c.t_hi
        entry["overlapping_benches"] = list(c.pair)
        entry["no_contact_before_s"] = c.t_lo
    return entry


def _sweep_figure(found: MinPitch) -> plt.Figure:
    from experiments.figures import plt

    pitches = np.array([a.pitch for a in found.sweep])
    gaps = np.array([a.smallest_gap for a in found.sweep])
    ok = np.array([a.feasible for a in found.sweep])
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    ax.plot(pitches[ok], 1000 * gaps[ok], "o-", color="tab:blue", ms=4, label="collision-free")
    ax.plot(pitches[~ok], 0 * pitches[~ok], "x", color="tab:red", ms=6, label="benches touch")
    for a in found.sweep:
        if a.feasible:
            i, j = a.certificate.closest["pair"]
            ax.annotate(
                f"{i}-{j}",
                (a.pitch, 1000 * a.smallest_gap),
                fontsize=6,
                textcoords="offset points",
                xytext=(0, 5),
                ha="center",
            )
    ax.axvline(found.pitch, color="black", ls="--", lw=0.8)
    ax.annotate(
        f"min pitch {found.pitch:.6f} m",
        (found.pitch, 0),
        textcoords="offset points",
        xytext=(6, 30),
        fontsize=9,
    )
    ax.set_xlabel("pitch (m)")
    ax.set_ylabel("smallest gap during the approach (mm)")
    ax.set_title("Nearest miss on the way to the turnaround disc (pair of benches marked)")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    return fig


def _contact_figure(found: MinPitch, scenario: CoilingScenario, search: PitchSearch) -> plt.Figure:
    from experiments.figures import contact_figure

    dragon = scenario.dragon
    at = scenario.at_pitch(found.pitch).motion(np.array([found.t]), verify=False).answer
    spiral = ArchimedeanSpiral(found.pitch)
    angle = np.linspace(0, float(at.u.max()) + 2 * math.pi, 6000)
    path_xy = PathEvaluator(spiral, spiral.params).points(angle)
    corners = rectangles.bench_corners(at.x[:, 0], at.y[:, 0], dragon)
    c = found.contact
    fig = contact_figure(
        at.x[:, 0],
        at.y[:, 0],
        corners,
        (c.corner_bench, c.edge_bench),
        tuple(corners[c.corner_bench, c.corner]),
        path_xy,
        f"pitch {found.pitch:.6f} m: bench {c.corner_bench}'s "
        f"{rectangles.CORNER_NAMES[c.corner]} corner grazes bench {c.edge_bench}",
    )
    disc = np.linspace(0, 2 * np.pi, 400)
    fig.axes[0].plot(search.radius * np.cos(disc), search.radius * np.sin(disc), "k:", lw=1)
    return fig


def _approach_figure(
    found: MinPitch, search: PitchSearch, head_radius: np.ndarray, gaps: np.ndarray
) -> plt.Figure:
    """Smallest gap over all pairs against the head's radius, the last 20 s of the approach
    (:func:`experiments.smallest_gaps.approach_gaps`)."""
    from experiments.figures import plt

    fig, ax = plt.subplots(figsize=(8, 4.2))
    ax.plot(head_radius, 1000 * gaps, color="tab:blue", lw=1.0)
    ax.axhline(0.0, color="black", lw=0.6)
    ax.axvline(search.radius, color="black", ls=":", lw=0.8)
    ax.axvline(found.head_radius, color="tab:red", ls="--", lw=0.8)
    ax.annotate(
        "grazing contact",
        (found.head_radius, 0),
        textcoords="offset points",
        xytext=(5, 40),
        fontsize=8,
    )
    ax.invert_xaxis()
    ax.set_xlabel("head's distance from the centre (m); the head moves to the right")
    ax.set_ylabel("smallest gap (mm)")
    ax.set_title(f"The approach at the smallest pitch {found.pitch:.6f} m")
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    sys.exit(run(CoilingScenario(), PitchSearch(), Path("results"), Progress("q3")) and 0)
