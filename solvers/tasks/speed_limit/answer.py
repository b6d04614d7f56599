"""The answer of Task 5, its verification, and the evidence the run reports with it.

:class:`SpeedLimit` holds the largest head speed, limit / rho*, with both
routes' results (``nlp_route`` and ``solvers.independent.speed_peak``) and their
disagreements; :func:`verify` refuses it unless they agree. The functions after
it compute the further evidence of docs/05-speed-limit.md from a verified
result and return plain data: where the peak is on the path
(:func:`peak_location`), each bench's speed factor (:func:`bench_factors`),
the Task 4 model solved at the answer's head speed (:func:`direct_check`),
what grids of fixed step would have found (:func:`sampled_answers`,
:func:`bracket_check`) and how narrow the peak is (:func:`peak_shape`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from formulation.dragon import Dragon, prefix_dragon
from formulation.turnaround import TurnaroundGeometry, TurnaroundPath
from formulation.validation import require_positive
from solvers.independent.speed_peak import (
    REFERENCE_STEP,
    IndependentPeak,
    bracket_phases,
    reference_ratios,
    sampled_peak,
    state_disagreement,
)
from solvers.numerics.path_eval import PathEvaluator
from solvers.numerics.speed_window import sample_grid
from solvers.numerics.verification import POSITION_TOL, SPEED_TOL, VerificationError
from solvers.tasks.speed_limit.nlp_route import FINE_STEP, JOINTS, SpeedPeak
from solvers.tasks.turnaround import geometry_trajectory, reference_curve, supported_times

AGREEMENT_TOL = 1e-6
"""Largest accepted difference (m/s) of the NLP's and the independent max head speed."""
FD_TOL = 1e-6
"""Largest accepted difference of the finite-difference and the NLP speed ratio. At a kink
the central difference errs by about its step (``FD_STEP``) times the jump of the
acceleration / 4, so there the accepted difference is :data:`FD_KINK_TOL`."""
FD_KINK_TOL = 1e-3
"""Accepted finite-difference difference when the peak is a kink."""
DIRECT_TOL = 1e-9
"""Largest accepted |fastest handle's speed - limit| (m/s) in :func:`direct_check`."""
CURVATURE_STEP = 1e-3
"""Time step (s) of the central second difference of the peak handle's ratio."""
SAMPLING_STEPS = (1.0, 0.1, REFERENCE_STEP)
"""Sampling steps (s at 1 m/s) whose results :func:`sampled_answers` reports."""
BRACKET_STEPS = (0.1, 0.2, 0.5, 1.0, 2.0)
"""Scan steps (s) whose brackets :func:`bracket_check` checks at every grid phase."""
PIECES = ("in-spiral", "first arc", "second arc", "out-spiral")
"""Names of the path's pieces in the order the dragon travels them (u from +inf to -inf)."""


@dataclass(frozen=True)
class SpeedLimit:
    """The largest head speed and its evidence (docs/05-speed-limit.md).

    Attributes
    ----------
    limit
        The speed no handle may exceed (m/s).
    max_head_speed
        limit / rho* by the NLP route (m/s).
    geometry, window, dragon
        The path, the window (s at 1 m/s) and the dragon.
    peak
        The NLP route's result.
    independent, independent_max_head_speed
        The numpy route's result and its limit / rho* (m/s).
    disagreement
        |max_head_speed - independent_max_head_speed| (m/s).
    position_disagreement, ratio_disagreement
        Largest differences of the NLP's handle positions (m) and speed ratios
        at the peak from the numpy solver's at the same moment.
    finite_difference_ratio, finite_difference_disagreement
        The peak handle's central-difference speed ratio at the NLP's peak
        moment (numpy solver, h = ``FD_STEP``) and its difference from rho*.
    seconds
        Wall time of each stage.
    """

    limit: float
    max_head_speed: float
    geometry: TurnaroundGeometry
    window: tuple[float, float]
    dragon: Dragon
    peak: SpeedPeak
    independent: IndependentPeak
    independent_max_head_speed: float
    disagreement: float
    position_disagreement: float
    ratio_disagreement: float
    finite_difference_ratio: float
    finite_difference_disagreement: float
    seconds: dict = field(default_factory=dict)

    def peak_time_at_max_speed(self) -> float:
        """When the peak happens at the max head speed (s; t = 0: head at the entry)."""
        return self.peak.time / self.max_head_speed


def answer(
    limit: float,
    geometry: TurnaroundGeometry,
    window: tuple[float, float],
    dragon: Dragon,
    peak: SpeedPeak,
    independent: IndependentPeak,
    seconds: dict,
) -> SpeedLimit:
    """Both routes' peaks as a :class:`SpeedLimit`, the NLP's peak state checked, verified.

    The NLP's dragon at its peak moment is compared with the numpy solver's
    there (positions, rigid-bench ratios, finite differences); ``seconds``
    (the routes' wall times) gains the time of that "state check".

    Raises
    ------
    VerificationError
        As :func:`verify`.
    """
    started = time.perf_counter()
    position, ratio_gap, difference = state_disagreement(
        reference_curve(geometry),
        dragon.link_lengths[: peak.state.u.size - 1],  # the NLPs' front of the chain
        peak.time,
        peak.state.u,
        peak.state.w,
        peak.handle,
    )
    result = SpeedLimit(
        limit=limit,
        max_head_speed=limit / peak.ratio,
        geometry=geometry,
        window=window,
        dragon=dragon,
        peak=peak,
        independent=independent,
        independent_max_head_speed=limit / independent.ratio,
        disagreement=abs(limit / peak.ratio - limit / independent.ratio),
        position_disagreement=position,
        ratio_disagreement=ratio_gap,
        finite_difference_ratio=difference,
        finite_difference_disagreement=abs(difference - peak.ratio),
        seconds={**seconds, "state check": time.perf_counter() - started},
    )
    verify(result)
    return result


def verify(result: SpeedLimit) -> None:
    """Raise :class:`VerificationError` unless the two routes and the checks agree."""
    if not result.disagreement <= AGREEMENT_TOL:
        raise VerificationError(
            f"speed limit: the NLP's max head speed {result.max_head_speed:.12f} m/s and the "
            f"independent {result.independent_max_head_speed:.12f} m/s differ by "
            f"{result.disagreement:.3e} m/s (allowed {AGREEMENT_TOL:.0e})"
        )
    if not (
        result.position_disagreement <= POSITION_TOL and result.ratio_disagreement <= SPEED_TOL
    ):
        raise VerificationError(
            f"speed limit: at the peak the NLP's dragon differs from the numpy solver's by "
            f"{result.position_disagreement:.3e} m and {result.ratio_disagreement:.3e} in speed "
            f"ratio (allowed {POSITION_TOL:.0e}, {SPEED_TOL:.0e})"
        )
    allowed = FD_KINK_TOL if result.peak.kind == "kink" else FD_TOL
    if not result.finite_difference_disagreement <= allowed:
        raise VerificationError(
            f"speed limit: the finite-difference speed ratio at the peak differs from "
            f"rho* = {result.peak.ratio:.12f} by {result.finite_difference_disagreement:.3e} "
            f"(allowed {allowed:.0e})"
        )


# --- where the peak is --------------------------------------------------------------------


def piece_of(geometry: TurnaroundGeometry, u: float) -> int:
    """Index into :data:`PIECES` of the piece that holds parameter ``u``."""
    _, tangent, end = geometry.joints
    if u >= 0:
        return 0
    return 1 if u >= tangent else 2 if u >= end else 3


def locate(geometry: TurnaroundGeometry, u: float, x: float, y: float) -> dict:
    """Where a handle at parameter ``u`` and point (x, y) is, in words and numbers.

    On a spiral: the arc length from its joint (entry or exit) and the spiral's
    polar angle theta (r = b theta; the out-spiral is the in-spiral's point
    reflection, so there the point itself lies at polar angle theta + pi). On
    an arc: the arc length from its start and the angle seen from its centre.
    """
    piece = piece_of(geometry, u)
    _, tangent, end = geometry.joints
    along = (u, -u, tangent - u, end - u)[piece]
    found = {
        "piece": PIECES[piece],
        "path_parameter_u_m": u,
        "arc_length_into_piece_m": along,
        "x_m": x,
        "y_m": y,
        "distance_from_centre_m": math.hypot(x, y),
        "polar_angle_of_point_rad": math.atan2(y, x),
    }
    if piece in (0, 3):
        found["spiral_polar_angle_theta_rad"] = math.hypot(x, y) / geometry.b
    else:
        arc = geometry.arc1 if piece == 1 else geometry.arc2
        found["angle_at_arc_centre_rad"] = math.atan2(y - arc.centre[1], x - arc.centre[0])
    return found


def _evaluator(geometry: TurnaroundGeometry) -> PathEvaluator:
    path = TurnaroundPath(geometry)
    return PathEvaluator(path, path.params)


def peak_location(result: SpeedLimit) -> dict:
    """Where the head and the peak handle are on the path at the peak moment."""
    geometry, u, k = result.geometry, result.peak.state.u, result.peak.handle
    x, y = _evaluator(geometry).points(u)
    return {
        "head": locate(geometry, float(u[0]), float(x[0]), float(y[0])),
        "peak_handle": locate(geometry, float(u[k]), float(x[k]), float(y[k])),
        "s_curve_joints_u_m": dict(zip(JOINTS, geometry.joints, strict=True)),
    }


def bench_factors(result: SpeedLimit) -> list[dict]:
    """Where the speed ratio comes from: each front bench's factor at the peak moment.

    A bench is rigid, so its handles' velocity components along it agree:
    rho_{j+1} = rho_j cos(a_j) / cos(b_j), with a_j and b_j the angles between
    the bench (rear to front) and the directions of motion of its front and
    rear handle. On one circle a_j = b_j (the chord makes equal angles with the
    circle at both ends) and the factor is 1. One row per bench up to the last
    handle at the peak.
    """
    geometry, peak = result.geometry, result.peak
    sample = _evaluator(geometry)(peak.state.u)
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


# --- further evidence ---------------------------------------------------------------------


def direct_check(result: SpeedLimit) -> dict:
    """The fastest handle's speed when the head moves at the answer's speed, at the peak.

    One more solve of the Task 4 model at head speed v* and time t* / v*: it
    tests the scaling law end to end.

    Raises
    ------
    VerificationError
        Unless the fastest handle moves at the limit (to :data:`DIRECT_TOL`).
    """
    speed, geometry = result.max_head_speed, result.geometry
    earliest, latest = supported_times(speed, result.dragon)
    moment = min(max(result.peak_time_at_max_speed(), earliest), latest)  # rounding at the ends
    motion = geometry_trajectory(np.array([moment]), geometry, speed, result.dragon)
    fastest = float(motion.speed[:, 0].max())
    if not abs(fastest - result.limit) <= DIRECT_TOL:
        raise VerificationError(
            f"speed limit: at head speed {speed:.12f} m/s the fastest handle moves at "
            f"{fastest:.12f} m/s at {moment:.6f} s, not at the limit {result.limit} m/s"
        )
    return {
        "head_speed_m_per_s": speed,
        "time_s": moment,
        "fastest_handle": int(np.argmax(motion.speed[:, 0])),
        "fastest_handle_speed_m_per_s": fastest,
        "difference_from_limit_m_per_s": fastest - result.limit,
    }


def ratios_near_peak(
    result: SpeedLimit, half_width: float, n_handles: int
) -> tuple[np.ndarray, np.ndarray]:
    """(moments, ratios of handles 0 .. n_handles - 1) on the fine grid within
    ``half_width`` (s) of the peak, for a closer look (the figure's zoom).

    The fine scan covers only the middle scan's bracket, so these come from one
    more solve of the Task 4 model, for the front of the chain only (rho_k depends
    on handles 0..k), on the :data:`FINE_STEP` grid of the scan's bracket that
    holds the peak: the moments the fine scan has wherever the two overlap. The
    front is long enough for the model to hold then (its tail still on the
    in-spiral, ``supported_times``).
    """
    half_width = require_positive("half_width", half_width, "s")
    peak = result.peak
    holding = [(a, b) for a, b in peak.bracket if a <= peak.time <= b]
    if not holding:
        raise RuntimeError(f"speed limit: no bracket of the scan holds the peak at {peak.time} s")
    grid = sample_grid(*holding[0], FINE_STEP)
    near = np.abs(grid - peak.time)
    times = grid[near <= max(half_width, near.min())]  # the nearest moment at least
    benches = max(n_handles - 1, 2)  # two benches at least
    front = prefix_dragon(result.dragon, benches)
    while front != result.dragon and supported_times(1.0, front)[1] < times.max():
        benches += 1
        front = prefix_dragon(result.dragon, benches)
    return times, geometry_trajectory(times, result.geometry, 1.0, front).speed[:n_handles]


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


def sampled_answers(result: SpeedLimit, steps: tuple[float, ...] = SAMPLING_STEPS) -> list[dict]:
    """What the largest sampled ratio would give for samples every ``steps`` s from the start.

    The samples are read off the independent scan (its grid contains these
    grids); the last row is the NLP route's fine scan of the bracket (every
    ``FINE_STEP`` s, on the same grid from the window's start): outside the
    bracket no sample can beat the bracket's best, so it is the whole grid's
    answer.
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


def bracket_check(result: SpeedLimit, steps: tuple[float, ...] = BRACKET_STEPS) -> list[dict]:
    """Would a scan of each step have bracketed the peak, at every phase of its grid?

    See :func:`solvers.independent.speed_peak.bracket_phases`.
    """
    return [bracket_phases(result.independent, step, result.peak.time) for step in steps]


def peak_shape(result: SpeedLimit, steps: tuple[float, ...] = (0.1,)) -> dict:
    """How narrow the peak is: its curvature, and grids whose samples straddle it.

    A grid of step h has a sample within h / 2 of the peak; at the worst phase
    of a symmetric peak the two nearest samples are h / 2 either side. Near a
    smooth maximum rho(t* + d) = rho* + rho'' d^2 / 2 + ..., so the best sample
    then falls short by about |rho''| h^2 / 8. Both are evaluated with the
    independent solver, in one call. (For h = 1 s the peak is far from
    quadratic over +-h / 2: only short steps are worth reporting.) The
    curvature is reported for a smooth maximum only.
    """
    peak, h = result.peak, CURVATURE_STEP
    offsets = np.array([-h, 0.0, h, *(d for step in steps for d in (-step / 2, step / 2))])
    curve = reference_curve(result.geometry)
    ratios = reference_ratios(curve, result.dragon.link_lengths, peak.time + offsets)[1]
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
