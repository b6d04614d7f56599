"""Task 5: the largest constant head speed for which no handle moves faster than the limit.

The script only orchestrates: ``solvers.tasks.speed_limit`` finds the largest speed
ratio over the turnaround's whole passage (scans, joint-crossing NLPs and
maximisation NLPs) and checks it with the independent numpy solver; this
script adds the contest's -100..100 s window, what sampling every 1 s or
0.1 s would have given, a direct check at the answer's head speed, and writes
``q5.json`` and ``q5_speeds.png``.
"""

from __future__ import annotations

import sys
from dataclasses import asdict, dataclass
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from experiments.atomic import atomic_write_json
from experiments.figures import save_figure
from experiments.progress import Progress
from experiments.tables import handle_label
from formulation.dragon import Dragon
from formulation.turnaround import TurnaroundPath
from solvers.numerics.path_eval import PathEvaluator
from solvers.numerics.verification import VerificationError
from solvers.tasks.speed_limit import (
    CONTEST_WINDOW,
    FINE_STEP,
    JOINTS,
    PIECES,
    REFERENCE_STEP,
    SCAN_STEP,
    SpeedLimit,
    locate,
    piece_of,
    possible_intervals,
    reference_ratios,
    sampled_peak,
    speed_limit,
)
from solvers.tasks.turnaround import reference_curve, supported_times, turnaround_trajectory

SAMPLING_STEPS = (1.0, 0.1, REFERENCE_STEP)
"""Sampling steps (s at 1 m/s) whose result is reported next to the exact peak."""
BRACKET_STEPS = (0.1, 0.2, 0.5, 1.0, 2.0)
"""Scan steps (s) whose brackets are checked at every grid phase."""
DIRECT_TOL = 1e-9
"""Largest accepted |fastest handle's speed - limit| (m/s) in the direct check."""
CURVATURE_STEP = 1e-3
"""Time step (s) of the central second difference of the peak handle's ratio."""
ZOOM_HALF_WIDTH = 0.6
"""Half width (s) of the figure's zoom on the peak."""
ZOOM_HANDLES = 9
"""Handles 0 .. ZOOM_HANDLES - 1 are drawn one by one in the zoom."""


@dataclass(frozen=True)
class SpeedLimitSettings:
    """Parameters of Task 5.

    Attributes
    ----------
    limit
        Largest allowed speed of any handle (m/s).
    pitch
        Pitch of the in-spiral (m).
    radius
        Radius of the turnaround disc (m).
    ratio
        Radius of the first arc over that of the second.
    """

    limit: float = 2.0
    pitch: float = 1.7
    radius: float = 4.5
    ratio: float = 2.0


def run(settings: SpeedLimitSettings, out: Path, progress: Progress | None = None) -> dict:
    """Compute Task 5 and write ``q5.json`` and ``q5_speeds.png`` into ``out``."""
    progress = progress or Progress("q5", stream=None)
    out = Path(out)
    dragon = Dragon()
    with progress.step("scanning, bracketing and maximising the speed ratio, checked"):
        result = speed_limit(
            settings.limit, settings.pitch, settings.radius, settings.ratio, dragon=dragon
        )
    with progress.step("the contest's window, sampling, peak shape, a direct check"):
        summary = {
            "task": "q5",
            "parameters": asdict(settings),
            "max_head_speed": result.max_head_speed,
            "answer": answer_section(result),
            "where": where_section(result),
            "benches": benches_section(result),
            "scaling": scaling_section(),
            "independent": independent_section(result),
            "direct_check": direct_check_section(result),
            "sampling": sampling_section(result),
            "peak_shape": peak_shape_section(result),
            "bracket_check": bracket_check_section(result),
            "contest_window": contest_window_section(result, settings, dragon),
            "search": search_section(result),
        }
    with progress.step("drawing q5_speeds.png"):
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


def where_section(result: SpeedLimit) -> dict:
    """Where the head and the peak handle are on the path at the peak moment."""
    geometry = result.geometry
    path = TurnaroundPath(geometry)
    u = result.peak.state.u
    x, y = PathEvaluator(path, path.params).points(u)
    k = result.peak.handle
    return {
        "head": locate(geometry, float(u[0]), float(x[0]), float(y[0])),
        "peak_handle": locate(geometry, float(u[k]), float(x[k]), float(y[k])),
        "s_curve_joints_u_m": dict(zip(JOINTS, geometry.joints, strict=True)),
    }


def benches_section(result: SpeedLimit) -> list[dict]:
    """Where the speed ratio comes from: each front bench's factor at the peak moment.

    A bench is rigid, so its handles' velocity components along it agree:
    rho_{j+1} = rho_j cos(a_j) / cos(b_j), with a_j and b_j the angles between
    the bench (rear to front) and the directions of motion of its front and
    rear handle. On one circle a_j = b_j (the chord makes equal angles with the
    circle at both ends) and the factor is 1.
    """
    geometry, peak = result.geometry, result.peak
    path = TurnaroundPath(geometry)
    sample = PathEvaluator(path, path.params)(peak.state.u)
    tx, ty = sample.dx_du, sample.dy_du  # unit tangents towards the tail: motion is -t
    ex, ey = -np.diff(sample.x), -np.diff(sample.y)  # bench j, from handle j + 1 to handle j
    norm = np.hypot(ex, ey)
    front = -(tx[:-1] * ex + ty[:-1] * ey) / norm  # cos a_j
    rear = -(tx[1:] * ex + ty[1:] * ey) / norm  # cos b_j
    return [
        {
            "bench": j,
            "front_handle_piece": PIECES[piece_of(geometry, float(peak.state.u[j]))],
            "rear_handle_piece": PIECES[piece_of(geometry, float(peak.state.u[j + 1]))],
            "front_angle_deg": float(np.degrees(np.arccos(front[j]))),
            "rear_angle_deg": float(np.degrees(np.arccos(rear[j]))),
            "factor": float(front[j] / rear[j]),
            "rear_handle_ratio": float(abs(peak.state.w[j + 1])),
        }
        for j in range(peak.tied_handles[-1] + 1)
    ]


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


def direct_check_section(result: SpeedLimit) -> dict:
    """The fastest handle's speed when the head moves at the answer's speed, at the peak.

    One more solve of the Task 4 model at head speed v* and time t* / v*: it
    tests the scaling end to end. The fastest handle must move at the limit
    (to ``DIRECT_TOL``), else :class:`VerificationError`.
    """
    speed = result.max_head_speed
    earliest, latest = supported_times(speed, result.dragon)
    moment = min(max(result.peak_time_at_max_speed(), earliest), latest)  # rounding at the ends
    geometry = result.geometry
    motion = turnaround_trajectory(
        np.array([moment]), geometry.pitch, geometry.radius, geometry.ratio, speed, result.dragon
    )
    fastest = float(motion.speed[:, 0].max())
    if not abs(fastest - result.limit) <= DIRECT_TOL:
        raise VerificationError(
            f"q5: at head speed {speed:.12f} m/s the fastest handle moves at {fastest:.12f} "
            f"m/s at {moment:.6f} s, not at the limit {result.limit} m/s"
        )
    return {
        "head_speed_m_per_s": speed,
        "time_s": moment,
        "fastest_handle": int(np.argmax(motion.speed[:, 0])),
        "fastest_handle_speed_m_per_s": fastest,
        "difference_from_limit_m_per_s": fastest - result.limit,
    }


def sampling_section(result: SpeedLimit, steps=SAMPLING_STEPS) -> list[dict]:
    """What the largest sampled ratio would give for samples every 1 s, 0.1 s, ... from -100 s.

    The samples are read off the independent scan (its grid contains these
    grids); the last row is the NLP route's fine scan of the bracket (every
    ``FINE_STEP`` s, on the same grid from -100 s): outside the bracket no
    sample can beat the bracket's best, so it is the whole grid's answer.
    """
    rows = [
        _sampling_row(result, step, *sampled_peak(result.independent, step), "independent scan")
        for step in steps
    ]
    fine = result.peak.fine
    j = np.unravel_index(np.argmax(fine.speed), fine.speed.shape)
    ratio, moment = float(fine.speed[j]), float(fine.times[j[1]])
    rows.append(_sampling_row(result, FINE_STEP, ratio, moment, int(j[0]), "fine scan (NLP route)"))
    return rows


def _sampling_row(
    result: SpeedLimit, step: float, ratio: float, moment: float, handle: int, source: str
) -> dict:
    speed = result.limit / ratio
    return {
        "step_s": step,
        "source": source,
        "largest_sampled_ratio": ratio,
        "at_time_s": moment,
        "handle": handle,
        "max_head_speed_it_gives_m_per_s": speed,
        "error_m_per_s": speed - result.max_head_speed,
        "relative_error": (speed - result.max_head_speed) / result.max_head_speed,
    }


def peak_shape_section(result: SpeedLimit, steps=(0.1,)) -> dict:
    """How narrow the peak is: its curvature, and a grid whose samples straddle it.

    A grid of step h has a sample within h / 2 of the peak; at the worst phase
    of a symmetric peak the two nearest samples are h / 2 either side. Near a
    smooth maximum rho(t* + d) = rho* + rho'' d^2 / 2 + ..., so the best sample
    then falls short by about |rho''| h^2 / 8. Both are evaluated with the
    independent solver. (For h = 1 s the peak is far from quadratic over
    +-h / 2: only the short step is reported.)
    """
    curve, peak = reference_curve(result.geometry), result.peak
    h = CURVATURE_STEP
    offsets = np.array([-h, 0.0, h, *(d for step in steps for d in (-step / 2, step / 2))])
    ratios = reference_ratios(curve, result.dragon, peak.time + offsets)[1]
    handle = ratios[peak.handle]
    second = (handle[0] - 2 * handle[1] + handle[2]) / h**2
    rows = []
    for i, step in enumerate(steps):
        worst = float(ratios[:, 3 + 2 * i : 5 + 2 * i].max())
        speed = result.limit / worst
        rows.append(
            {
                "step_s": step,
                "largest_ratio": worst,
                "max_head_speed_it_gives_m_per_s": speed,
                "relative_error": (speed - result.max_head_speed) / result.max_head_speed,
                "quadratic_estimate_of_the_shortfall": abs(second) * step**2 / 8,
            }
        )
    smooth = peak.kind == "smooth maximum"
    return {
        "second_derivative_per_s2": float(second) if smooth else None,
        "half_width_of_a_0.1_percent_drop_s": float(np.sqrt(2e-3 * peak.ratio / abs(second)))
        if smooth
        else None,
        "samples_half_a_step_either_side": rows,
    }


def bracket_check_section(result: SpeedLimit, steps=BRACKET_STEPS) -> list[dict]:
    """Would a scan of step h have bracketed the peak, at every phase of its grid?

    Each grid (step h, starting k x the independent step after the window's
    start) is read off the independent scan and bracketed as the NLP route
    brackets its own scan (:func:`solvers.tasks.speed_limit.possible_intervals`).
    """
    independent, peak_time = result.independent, result.peak.time
    rows = []
    for step in steps:
        every = round(step / independent.grid_step)
        found = []
        for phase in range(every):
            index = np.arange(phase, independent.regular_samples, every)
            times, values = independent.grid_times[index], independent.grid_envelope[index]
            runs = possible_intervals(times, values)
            inside = any(times[i] <= peak_time <= times[j] for i, j in runs)
            found.append((inside, len(runs), sum(times[j] - times[i] for i, j in runs)))
        rows.append(
            {
                "step_s": step,
                "phases": every,
                "phases_bracketing_the_peak": sum(inside for inside, _, _ in found),
                "phases_with_one_bracket": sum(count == 1 for _, count, _ in found),
                "widest_bracket_s": max(width for _, _, width in found),
            }
        )
    return rows


def contest_window_section(
    result: SpeedLimit, settings: SpeedLimitSettings, dragon: Dragon
) -> dict:
    """The answer when only the contest's -100..100 s count (at 1 m/s).

    If the whole passage's peak lies in that window it is the window's peak as
    well; otherwise the window is searched on its own.
    """
    inside = CONTEST_WINDOW[0] <= result.peak.time <= CONTEST_WINDOW[1]
    own = result
    if not inside:
        own = speed_limit(
            settings.limit,
            settings.pitch,
            settings.radius,
            settings.ratio,
            window=CONTEST_WINDOW,
            dragon=dragon,
        )
    return {
        "window_s_at_1_m_per_s": list(CONTEST_WINDOW),
        "same_as_whole_passage": inside,
        "max_head_speed_m_per_s": own.max_head_speed,
        "peak_speed_ratio": own.peak.ratio,
        "time_at_1_m_per_s_s": own.peak.time,
        "handle": own.peak.handle,
    }


def search_section(result: SpeedLimit) -> dict:
    """How the NLP route found the peak: grids, brackets, crossings, candidates."""
    peak = result.peak
    scan, fine = peak.scan.times, peak.fine.times
    return {
        "scan": {"from_s": float(scan[0]), "to_s": float(scan[-1]), "samples": int(scan.size)},
        "scan_step_s": SCAN_STEP,
        "bracket_s": [list(b) for b in peak.bracket],
        "fine_step_s": FINE_STEP,
        "fine_samples": int(fine.size),
        "candidate_spans_s": [list(b) for b in peak.fine_bracket],
        "joint_crossings": [c.as_dict() for c in peak.crossings],
        "candidates": [c.as_dict() for c in peak.candidates],
        "elsewhere": elsewhere(result),
        "largest_scan_ratio": float(peak.scan.speed.max()),
        "largest_fine_ratio": float(peak.fine.speed.max()),
    }


def elsewhere(result: SpeedLimit) -> dict:
    """The second-highest hill of the sampled envelope, and the largest ratio before the entry.

    The peak's hill is the stretch of the independent scan around the best
    sample on which the largest ratio falls monotonically to either side; the
    highest sample outside it is the next local peak.
    """
    independent = result.independent
    times, envelope = independent.grid_times, independent.grid_envelope
    lo = hi = int(np.argmax(envelope))
    while lo > 0 and envelope[lo - 1] <= envelope[lo]:
        lo -= 1
    while hi < envelope.size - 1 and envelope[hi + 1] <= envelope[hi]:
        hi += 1
    outside = np.r_[0:lo, hi + 1 : envelope.size]
    j = int(outside[np.argmax(envelope[outside])])
    before = times < 0
    return {
        "peak_hill_s": [float(times[lo]), float(times[hi])],
        "next_highest_sampled_ratio": float(envelope[j]),
        "at_time_s": float(times[j]),
        "handle": int(independent.grid_handle[j]),
        "largest_ratio_before_the_entry": float(envelope[before].max()) if before.any() else None,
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
    ax.set_title(f"The whole passage: peak {result.peak.ratio:.6f}", fontsize=9)
    ax.legend(loc="upper right", fontsize=7)


def _zoom_curves(ax: plt.Axes, result: SpeedLimit, inside: np.ndarray) -> None:
    """One line per handle 1 .. ZOOM_HANDLES - 1; the handles that share the peak as one."""
    fine, tied = result.peak.fine, result.peak.tied_handles
    for k in range(1, ZOOM_HANDLES):
        if k in tied[1:]:
            continue
        label = f"handles {tied[0]}-{tied[-1]}" if k == tied[0] and len(tied) > 1 else None
        ax.plot(
            fine.times[inside],
            fine.speed[k, inside],
            lw=2.0 if k == tied[0] else 1.0,
            label=label or f"handle {k}",
        )


def _zoom_samples(ax: plt.Axes, result: SpeedLimit) -> None:
    """The largest ratio at the samples of a 0.1 s and a 1 s grid from the window start."""
    grid, envelope = result.independent.grid_times, result.independent.grid_envelope
    near = np.flatnonzero(np.abs(grid - result.peak.time) <= ZOOM_HALF_WIDTH)
    for step, marker, size in ((0.1, "o", 5), (1.0, "s", 9)):
        every = round(step / result.independent.grid_step)
        on = near[near % every == 0]
        label = f"largest ratio sampled every {step:g} s"
        ax.plot(grid[on], envelope[on], marker, mfc="none", color="black", ms=size, label=label)


def _zoom(ax: plt.Axes, result: SpeedLimit) -> None:
    peak = result.peak
    inside = np.abs(peak.fine.times - peak.time) <= ZOOM_HALF_WIDTH
    _zoom_curves(ax, result, inside)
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
    fig, (left, right) = plt.subplots(1, 2, figsize=(14, 5.2), width_ratios=(1.4, 1))
    _overview(left, result)
    _zoom(right, result)
    fig.suptitle(
        f"Speed ratios along the turnaround: max head speed = {result.limit:g} / "
        f"{result.peak.ratio:.6f} = {result.max_head_speed:.6f} m/s",
        fontsize=11,
    )
    fig.tight_layout()
    return fig


if __name__ == "__main__":
    sys.exit(run(SpeedLimitSettings(), Path("results"), Progress("q5")) and 0)
