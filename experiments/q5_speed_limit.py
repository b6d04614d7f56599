"""Task 5: the largest constant head speed for which no handle moves faster than the limit.

The script only orchestrates: ``solvers.tasks.speed_limit`` finds the largest
speed ratio over the turnaround's supported window (scans, joint-crossing NLPs and
maximisation NLPs), checks it with the independent numpy solver and computes
the further evidence (where the peak is, the bench factors, a direct check at
the answer's head speed, what sampling every 1 s or 0.1 s would have given,
the peak's curvature, the bracket check, the contest's -100..100 s window);
this script assembles ``q5.json`` and draws ``q5_speeds.png``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from experiments.atomic import atomic_write_json
from experiments.preload import preload
from experiments.progress import Progress
from experiments.tables import handle_label
from experiments.tasks import BY_NAME
from formulation.dragon import Dragon
from solvers.scenario import SpeedLimitSettings, TurnaroundScenario
from solvers.tasks.speed_limit import (
    CONTEST_WINDOW,
    FINE_STEP,
    MIDDLE_STEP,
    SCAN_STEP,
    SpeedLimit,
    bench_factors,
    bracket_check,
    direct_check,
    next_hill,
    peak_location,
    peak_shape,
    ratios_near_peak,
    sampled_answers,
    speed_limit,
    speed_limit_within,
)

if TYPE_CHECKING:  # imported in a thread while the NLPs are solved (experiments.preload)
    import matplotlib.pyplot as plt

ZOOM_HALF_WIDTH = 0.6
"""Half width (s) of the figure's zoom on the peak."""
ZOOM_HANDLES = 9
"""Handles 0 .. ZOOM_HANDLES - 1 are drawn one by one in the zoom."""
MARGINS = {"left": 0.05, "right": 0.945, "bottom": 0.115, "top": 0.875, "wspace": 0.09}
"""The figure's margins (fractions of its 14 x 5.2 in): ``tight_layout``'s on the contest,
with room for wider tick labels (a limit of 100 m/s). It took 0.2 s of q5's 5 s to find them."""


def run(
    scenario: TurnaroundScenario,
    settings: SpeedLimitSettings,
    out: Path,
    progress: Progress | None = None,
) -> dict:
    """Compute Task 5 and write ``q5.json`` and ``q5_speeds.png`` into ``out``.

    The scenario's path and dragon count; its head speed does not (the answer
    is a head speed).
    """
    progress = progress or Progress("q5", stream=None)
    out = Path(out)
    figures = preload()
    with progress.step("scanning, bracketing and maximising the speed ratio, checked"):
        result = speed_limit(
            settings.limit,
            scenario.pitch,
            scenario.radius,
            scenario.ratio,
            dragon=scenario.dragon,
            parallel=True,
        )
    with progress.step("the contest's window, sampling, peak shape, a direct check"):
        summary = {
            "task": "q5",
            "scenario": BY_NAME["q5"].section(scenario, settings),
            "max_head_speed": result.max_head_speed,
            "answer": answer_section(result),
            "where": peak_location(result),
            "benches": bench_factors(result),
            "scaling": scaling_section(),
            "independent": independent_section(result),
            "direct_check": direct_check(result),
            "sampling": sampled_answers(result),
            "peak_shape": peak_shape(result),
            "bracket_check": bracket_check(result),
            "contest_window": contest_window_section(result),
            "search": search_section(result),
        }
    with progress.step("drawing q5_speeds.png"):
        figures.ready()
        from experiments.figures import save_figure

        save_figure(speeds_figure(result), out / "q5_speeds.png")
    summary["seconds"] = {"solver": result.seconds, "steps": dict(progress.seconds)}
    atomic_write_json(out / "q5.json", summary)
    return summary


def _handle(k: int, dragon: Dragon) -> dict:
    return {"index": k, "name": handle_label(k, dragon.n_handles)}


def answer_section(result: SpeedLimit) -> dict:
    """The max head speed, the handle that reaches the limit, when, and what kind of peak."""
    peak = result.peak
    before, after = peak.between
    return {
        "max_head_speed_m_per_s": result.max_head_speed,
        "limit_m_per_s": result.limit,
        "peak_speed_ratio": peak.ratio,
        "handle": _handle(peak.handle, result.dragon),
        "handles_at_the_limit": [_handle(k, result.dragon) for k in peak.tied_handles],
        "kind": peak.kind,
        "kink_crossing": None if peak.crossing is None else peak.crossing.as_dict(),
        "last_kink_before": None if before is None else before.as_dict(),
        "first_kink_after": None if after is None else after.as_dict(),
        "fine_scan_s": [float(peak.fine.times[0]), float(peak.fine.times[-1])],
        "window_s_at_1_m_per_s": list(result.window),
        "time_at_1_m_per_s_s": peak.time,
        "head_distance_past_entry_m": peak.time,
        "time_at_max_head_speed_s": result.peak_time_at_max_speed(),
    }


def scaling_section() -> dict:
    """Why one speed ratio decides the answer (derived in ``solvers.tasks.speed_limit``)."""
    return {
        "statement": "On a fixed path every handle's speed is the head speed times its speed "
        "ratio at the same head position: the chain equations depend on time only through "
        "the head's distance v t, so u(t) = U(v t) and du/dt = v U'(v t). Hence "
        "max head speed = limit / (largest speed ratio over the passage).",
        "window_unit": "times at 1 m/s, i.e. the head's distance past the entry in m",
    }


def independent_section(result: SpeedLimit) -> dict:
    """The numpy solver's own result and every disagreement with the NLP route."""
    independent = result.independent
    return {
        "method": "handle-by-handle numpy solver, rigid-bench speeds, own scan every "
        f"{independent.grid_step:g} s over the window, zoom refinement "
        f"({independent.zoom_levels} levels), central finite differences",
        "max_head_speed_m_per_s": result.independent_max_head_speed,
        "peak_speed_ratio": independent.ratio,
        "time_at_1_m_per_s_s": independent.time,
        "handle": independent.handle,
        "handles_at_the_limit": list(independent.tied_handles),
        "max_head_speed_disagreement_m_per_s": result.disagreement,
        "peak_time_disagreement_s": abs(independent.time - result.peak.time),
        "position_disagreement_at_peak_m": result.position_disagreement,
        "speed_ratio_disagreement_at_peak": result.ratio_disagreement,
        "finite_difference_speed_ratio": result.finite_difference_ratio,
        "finite_difference_disagreement": result.finite_difference_disagreement,
    }


def contest_window_section(result: SpeedLimit) -> dict:
    """The answer when only the contest's -100..100 s count (at 1 m/s)."""
    own, same = speed_limit_within(result, CONTEST_WINDOW, parallel=True)
    return {
        "window_s_at_1_m_per_s": list(CONTEST_WINDOW),
        "same_as_whole_passage": same,
        "max_head_speed_m_per_s": own.max_head_speed,
        "peak_speed_ratio": own.peak.ratio,
        "time_at_1_m_per_s_s": own.peak.time,
        "handle": own.peak.handle,
    }


def search_section(result: SpeedLimit) -> dict:
    """How the NLP route found the peak: grids, brackets, crossings, candidates."""
    peak = result.peak
    scan, fine = peak.scan.times, peak.fine.times
    middle = peak.middle
    return {
        "scan": {"from_s": float(scan[0]), "to_s": float(scan[-1]), "samples": int(scan.size)},
        "scan_step_s": SCAN_STEP,
        "bracket_s": [list(b) for b in peak.bracket],
        "middle_step_s": None if middle is None else MIDDLE_STEP,
        "middle_samples": 0 if middle is None else int(middle.times.size),
        "middle_bracket_s": [list(b) for b in peak.middle_bracket],
        "fine_step_s": FINE_STEP,
        "fine_samples": int(fine.size),
        "candidate_spans_s": [list(b) for b in peak.fine_bracket],
        "nlp_handles": int(peak.state.u.size),
        "joint_crossings": [c.as_dict() for c in peak.crossings],
        "candidates": [c.as_dict() for c in peak.candidates],
        "elsewhere": next_hill(result.independent),
        "largest_scan_ratio": float(peak.scan.speed.max()),
        "largest_fine_ratio": float(peak.fine.speed.max()),
    }


# --- the figure ---------------------------------------------------------------------------


def _overview(ax: plt.Axes, result: SpeedLimit) -> None:
    scan, independent = result.peak.scan, result.independent
    ax.plot(scan.times, scan.speed.T, color="0.8", lw=0.3)
    ax.plot([], [], color="0.8", lw=0.6, label=f"each handle (every {SCAN_STEP:g} s)")
    ax.plot(
        independent.grid_times,
        independent.grid_envelope,
        color="tab:blue",
        lw=0.6,
        label=f"largest over the handles (every {independent.grid_step:g} s)",
    )
    ax.axvspan(0.0, -result.geometry.joints[-1], color="tab:orange", alpha=0.2, lw=0)
    ax.plot([], [], color="tab:orange", alpha=0.4, lw=6, label="head on the S-curve")
    ax.plot(result.peak.time, result.peak.ratio, "*", color="tab:red", ms=10, label="peak (NLP)")
    ax.set_xlim(*result.window)
    ax.set_xlabel("head's distance past the entry (m) = t at 1 m/s (s)")
    ax.set_ylabel("speed ratio (handle speed / head speed)")
    ax.set_title(f"The supported window: peak {result.peak.ratio:.6f}", fontsize=9)
    ax.legend(loc="upper right", fontsize=7)


def _zoom_curves(ax: plt.Axes, result: SpeedLimit) -> None:
    """One line per handle 1 .. ZOOM_HANDLES - 1; the handles that share the peak as one."""
    tied = result.peak.tied_handles
    times, ratios = ratios_near_peak(result, ZOOM_HALF_WIDTH, ZOOM_HANDLES)
    for k in range(1, ratios.shape[0]):
        if k in tied[1:]:
            continue
        label = f"handles {tied[0]}-{tied[-1]}" if k == tied[0] and len(tied) > 1 else None
        ax.plot(times, ratios[k], lw=2.0 if k == tied[0] else 1.0, label=label or f"handle {k}")


def _zoom_samples(ax: plt.Axes, result: SpeedLimit) -> None:
    """The largest ratio at the samples of a 0.1 s and a 1 s grid from the window start."""
    grid, envelope = result.independent.grid_times, result.independent.grid_envelope
    near = np.flatnonzero(np.abs(grid - result.peak.time) <= ZOOM_HALF_WIDTH)
    for step, marker, size in ((0.1, "o", 5), (1.0, "s", 9)):
        on = near[near % result.independent.stride(step) == 0]
        label = f"largest ratio sampled every {step:g} s"
        ax.plot(grid[on], envelope[on], marker, mfc="none", color="black", ms=size, label=label)


def _zoom(ax: plt.Axes, result: SpeedLimit) -> None:
    peak = result.peak
    _zoom_curves(ax, result)
    _zoom_samples(ax, result)
    for crossing in peak.crossings:
        if abs(crossing.time - peak.time) <= ZOOM_HALF_WIDTH:
            ax.axvline(crossing.time, color="0.5", lw=0.7, ls="--")
            ax.annotate(
                f"handle {crossing.handle} at the {crossing.joint}",
                (crossing.time, 0.62),
                xycoords=("data", "axes fraction"),
                rotation=90,
                fontsize=7,
                ha="right",
                va="top",
            )
    ax.plot(peak.time, peak.ratio, "*", color="tab:red", ms=12, label=f"peak {peak.ratio:.6f}")
    ax.axhline(peak.ratio, color="tab:red", lw=0.5, ls=":")
    ax.set_xlim(peak.time - ZOOM_HALF_WIDTH, peak.time + ZOOM_HALF_WIDTH)
    bottom, top = ax.get_ylim()
    ax.set_ylim(bottom - 0.3 * (top - bottom), top)  # room for the legend
    ax.set_xlabel("head's distance past the entry (m) = t at 1 m/s (s)")
    speed = result.max_head_speed
    right = ax.secondary_yaxis("right", functions=(lambda r: r * speed, lambda v: v / speed))
    right.set_ylabel(f"speed (m/s) at head speed {speed:.6f} m/s")
    ax.set_title(f"Zoom on the peak at {peak.time:.6f} s ({peak.kind})", fontsize=9)
    ax.legend(loc="lower center", fontsize=7, ncol=2)


def speeds_figure(result: SpeedLimit) -> plt.Figure:
    """Every handle's speed ratio over the head's position, and a zoom on the peak."""
    from experiments.figures import plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(14, 5.2), width_ratios=(1.4, 1))
    _overview(left, result)
    _zoom(right, result)
    fig.suptitle(
        f"Speed ratios along the turnaround: max head speed = {result.limit:g} / "
        f"{result.peak.ratio:.6f} = {result.max_head_speed:.6f} m/s",
        fontsize=11,
    )
    fig.subplots_adjust(**MARGINS)
    return fig


if __name__ == "__main__":
    sys.exit(run(TurnaroundScenario(), SpeedLimitSettings(), Path("results"), Progress("q5")) and 0)
