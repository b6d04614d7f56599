"""Designing the turnaround: the exchange loop around the design NLP (problems A, B and C).

The design NLP (:mod:`formulation.turnaround_design`) carries one copy of the
chain per active peak of the speed ratio and per near pair of benches. Which
peaks are active is not known in advance, and it changes as the design moves:
another handle or another moment can take over. The loop

1. scans the passage of the current design with the handle-by-handle numpy
   solver (``solvers.independent.turnaround_reference``): every handle's
   speed ratio on a grid of moments;
2. takes the handles whose largest ratio is within a band of the largest, and
   zooms each one's peak; a peak where a handle sits on a joint of the path is
   a kink (:class:`PeakMoment` with a crossing), any other a smooth maximum;
3. solves the design NLP with every peak seen so far, inside a trust region
   (a peak beside a joint changes kind when the NLP fails with it);
4. once the scan of the new design finds no peak above the NLP's bound z (to
   :data:`EXCHANGE_TOL`), solves once more with a separating line for every
   pair of benches within :data:`NEAR_PAIR`, and stops when that scan agrees
   too; otherwise adds the new peaks and repeats.

:func:`best_of` keeps the best of several starts (the problems are not
convex), and :func:`pareto_front` solves problem C by continuation from B.

The scan only proposes moments; the NLP's answer is its own chain model's. The
answer is then checked at the optimum by ``solvers.independent.design_check``
(the certificate and the independent peak search), which shares no code with
either.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from formulation.dragon import CONTEST_DRAGON, Dragon
from formulation.turnaround import TurnaroundGeometry, s_curve
from formulation.turnaround_design import (
    DESIGN_NAMES,
    JOINTS,
    DesignNLP,
    NearMoment,
    PeakMoment,
    prefix_dragon,
    turnaround_design_nlp,
)
from solvers.independent import turnaround_reference as reference
from solvers.independent.design_check import find_jump, near_pairs
from solvers.independent.rectangles import bench_corners
from solvers.independent.speed_peak import peak_search
from solvers.numerics.ipopt import IpoptProblem, IpoptSettings, SolveError
from solvers.tasks.turnaround import reference_curve

EXCHANGE_TOL = 1e-9
"""Relative amount by which the scan's peak may exceed the NLP's bound at convergence."""
BOUND_MARGIN = 1e-9
"""The NLP meets rho* <= rho_bar (1 - BOUND_MARGIN): Ipopt's constraint tolerance cannot
then carry the answer over the limit itself."""
CANDIDATE_BAND = 0.02
"""Handles whose largest sampled ratio is within this fraction of the largest are candidates."""
MAX_CANDIDATES = 6
"""At most this many new peaks enter per exchange."""
MAX_EXCHANGES = 60
"""Exchange rounds before the loop gives up (raises)."""
SCOUT_BENCHES = 30
"""The exchange rounds scan the first this many benches (and every tracked handle); the
whole dragon is scanned before the loop may stop, and adds what the scout missed."""
NEAR_PAIR = 0.5
"""Every non-adjacent pair whose sampled gap is below this (m) enters the NLP, with a
separating line at the moment of its closest sample (at most 8, the nearest)."""
SCAN_STEP = 0.05
"""Grid step (s at 1 m/s) of the scan of the passage."""
TIE_MOMENT = 1e-6
"""Peaks of two handles within this (s) and :data:`TIE_RATIO` (relative) are one peak."""
TIE_RATIO = 1e-9
SPIKE_FACTOR, SPIKE_SLACK = 2.0, 1.0
"""A scan interval whose secant speed exceeds SPIKE_FACTOR times the larger end speed plus
SPIKE_SLACK (m/s) is a suspected spike of the ratio (or a jump of the chain): zoomed."""
KINK_TOL = 1e-7
"""A handle this close (m) to a joint at a zoomed peak makes it a kink."""
NEAR_KINK = 1e-3
"""A smooth peak with a handle this close (m) to a joint may be about to become a kink as
the design moves; when the NLP fails with it, the loop tracks it as the kink instead."""
STALL_NEAR_KINK = 0.05
"""Before the loop gives up (the trust region would shrink below MIN_SCALE), the tracked
peaks with a handle this close (m) to a joint become kinks instead, once, and this distance
replaces NEAR_KINK for the rest of the loop: a smooth maximum beside a joint can vanish into
the kink while still a centimetre from it (it merges with the minimum between them), so
NEAR_KINK does not see it, and every step across that point fails."""
DESIGN_STEP = np.array([1.0, 1.0, 0.5])
"""Largest change of (theta_E, theta_X, k) in one exchange round (a trust region)."""
ACCEPT_SLACK = 1e-3
"""A step is accepted while the scanned rho* exceeds the bound (A) or the base's (B) by less
than this fraction; beyond, the loop returns to the base with the new peaks tracked."""
NO_BOUND_RELAXATION = {"bound_relax_factor": 0.0}
"""Ipopt relaxes bounds by 1e-8 (relative) by default, which let an exit on the disc's
boundary end 2e-12 m outside it: the design keeps its bounds exactly."""
MIN_SCALE = 1e-3
"""The loop gives up when the trust region has shrunk below this fraction of DESIGN_STEP."""
MOMENT_WINDOW = 0.5
"""A peak's moment stays within this (s) of where the scan found it: on its own hill of
the ratio, not at a stationary minimum elsewhere."""
MULTIPLIER_TOL = 1e-8
"""A constraint with a multiplier above this is reported as active."""


class DesignError(RuntimeError):
    """The design problem has no admissible point, or its loop did not converge."""


@dataclass(frozen=True)
class DesignOptimum:
    """An optimal design and how it was found.

    Attributes
    ----------
    problem
        ``"shortest"`` or ``"fastest"``.
    design
        theta_E, theta_X (rad) and k, by name.
    geometry
        The S-curve of the design.
    length
        L (m).
    peak_ratio
        rho*: the NLP's bound z (the largest ratio over its active peaks).
    peaks
        Every active peak: handle, moment (s at 1 m/s), kind, ratio, multiplier.
    active
        Active constraints other than the peaks (name, multiplier).
    exchanges
        Rounds of the exchange loop, with the scan's peak at each design.
    seconds
        Wall time.
    near_pairs
        The near pairs whose separating lines the NLP held: pair, moment (s),
        the line (angle, offset) and the largest multiplier of its rows.
    """

    problem: str
    design: dict
    geometry: TurnaroundGeometry
    length: float
    peak_ratio: float
    peaks: list[dict]
    active: list[dict]
    exchanges: list[dict]
    seconds: float = 0.0
    extra: dict = field(default_factory=dict)
    near_pairs: list[dict] = field(default_factory=list)

    def max_head_speed(self, limit: float) -> float:
        """v* = limit / rho* (m/s)."""
        return limit / self.peak_ratio


def design_curve(pitch: float, radius: float, design: np.ndarray) -> TurnaroundGeometry:
    """The S-curve of d = (theta_E, theta_X, k)."""
    theta_e, theta_x, ratio = (float(v) for v in design)
    return s_curve(pitch, radius, ratio, theta_e, theta_x)


def _passage(geometry: TurnaroundGeometry, dragon: Dragon) -> tuple[float, float]:
    return 0.0, geometry.length + dragon.total_link_length + 1.0


@dataclass(frozen=True)
class _Scan:
    curve: reference.SCurve
    times: np.ndarray
    ratios: np.ndarray  # handles x times
    spikes: tuple[tuple[int, float], ...]  # (handle, moment) where u moves too fast between samples
    nears: tuple[NearMoment, ...]  # the non-adjacent pairs within NEAR_PAIR at the samples


def _scan(geometry: TurnaroundGeometry, dragon: Dragon, step: float, pairs: bool) -> _Scan:
    """The ratios on the grid; :class:`_IrregularError` if the chain jumps between samples.

    A jump of a handle's nearest root between two samples (found by bisection
    in ``solvers.independent.design_check``) is a fold of the chain: the design
    is irregular even though every sample looks finite.
    """
    curve = reference_curve(geometry)
    times = np.arange(*_passage(geometry, dragon), step)
    try:
        u, x, y, rates = reference.chain_with_rates(curve, dragon.link_lengths, times, 1.0)
    except RuntimeError as error:
        raise _IrregularError(str(error)) from error
    ratios = np.abs(rates)
    spikes = _spikes(times, u, ratios)
    try:
        jump = find_jump(curve, dragon.link_lengths, times, u, ratios)
    except RuntimeError as error:
        raise _IrregularError(str(error)) from error
    if jump is not None:
        raise _IrregularError(
            f"handle {jump.handle} jumps by {jump.size:.3g} m near t = {jump.time:.9g} s"
        )
    nears = ()
    if pairs:  # only the loop's last solves hold them (see optimise_design)
        nears = tuple(
            NearMoment(pair, float(times[k])) for pair, k, _ in near_pairs(x, y, dragon, NEAR_PAIR)
        )
    return _Scan(curve, times, ratios, spikes, nears)


def _spikes(times: np.ndarray, u: np.ndarray, ratios: np.ndarray) -> tuple:
    """Sample intervals where a handle's secant speed far exceeds its speeds at both ends.

    Near a configuration where a bench is perpendicular to its rear handle's
    path the ratio has a spike narrower than the scan's step; the secant of u
    still sees it. Each handle's earliest such interval is returned.
    """
    secant = np.abs(np.diff(u, axis=1)) / np.diff(times)
    ends = np.maximum(ratios[:, 1:], ratios[:, :-1])
    handle, interval = np.nonzero(secant > SPIKE_FACTOR * ends + SPIKE_SLACK)
    first: dict[int, float] = {}
    for k, j in zip(handle.tolist(), interval.tolist(), strict=True):
        if k and k not in first:
            first[k] = 0.5 * float(times[j] + times[j + 1])
    return tuple(sorted(first.items()))[:MAX_CANDIDATES]


def _zoom(
    scan: _Scan, dragon: Dragon, handle: int, step: float, near: float | None = None
) -> tuple[float, float, np.ndarray]:
    """(moment, ratio, u) of handle ``handle``'s largest ratio, zoomed by the numpy solver.

    Around its largest sample, or (``near``) around a given moment, with a finer
    first grid there (a spike is narrower than the scan's step). u holds the path
    parameters of the handle and those ahead at the moment. The moment and ratio
    seed the NLP, which solves the peak itself: they need no finite differences.
    """
    links = dragon.link_lengths[: max(handle, 1)]
    if near is None:
        t0, fine = float(scan.times[int(np.argmax(scan.ratios[handle]))]), step / 10
    else:
        t0, fine = near, step / 1000
    window = (max(t0 - 2 * step, 0.0), t0 + 2 * step)
    found = peak_search(scan.curve, links, window, fine, [handle], finite_differences=False)
    return found.time, found.ratio, found.peak_parameters[: handle + 1]


def _crossing(
    curve: reference.SCurve,
    dragon: Dragon,
    handle: int,
    moment: float,
    tols: tuple[float, ...],
    u: np.ndarray | None = None,
) -> tuple[int, str] | None:
    """(i, joint) if handle i (of ``handle`` and those ahead) is on a joint at ``moment``.

    Within the first of ``tols`` (m) that any handle meets; the chain is solved once,
    unless its path parameters ``u`` at ``moment`` (``handle + 1`` of them) are given.
    """
    if u is None:
        links = dragon.link_lengths[: max(handle, 1)]
        u = reference.chain(curve, links, np.array([moment]), 1.0)[: handle + 1, 0]
    joints = (0.0, -curve.length1, -curve.length)
    for tol in tols:
        for i, value in enumerate(u):
            for name, joint in zip(JOINTS, joints, strict=True):
                if abs(value - joint) <= tol:
                    return i, name
    return None


def _kind(
    curve: reference.SCurve,
    dragon: Dragon,
    handle: int,
    moment: float,
    kinks: frozenset[int],
    near_kink: float = NEAR_KINK,
    u: np.ndarray | None = None,
) -> PeakMoment:
    """A kink if a handle is on a joint at the peak (or within ``near_kink`` of one, for a
    handle in ``kinks``); ``u`` as for :func:`_crossing`."""
    tols = (KINK_TOL, near_kink) if handle in kinks else (KINK_TOL,)
    return PeakMoment(handle, _crossing(curve, dragon, handle, moment, tols, u))


def _candidates(
    scan: _Scan,
    dragon: Dragon,
    step: float,
    keep: frozenset[int] = frozenset(),
    kinks: frozenset[int] = frozenset(),
    near_kink: float = NEAR_KINK,
) -> list[tuple[PeakMoment, float, float]]:
    """The peaks to track: the handles near the top of the scan, those in ``keep``, and
    the scan's suspected spikes (``kinks``: see :func:`_kind`)."""
    best = scan.ratios.max(axis=1)
    order = np.argsort(best)[::-1]
    chosen = [int(k) for k in order if best[k] >= best[order[0]] * (1 - CANDIDATE_BAND)]
    chosen = list(dict.fromkeys(chosen[:MAX_CANDIDATES] + sorted(keep)))
    wanted = [(k, None) for k in sorted(chosen) if k] + [
        (k, t) for k, t in scan.spikes if k < dragon.n_handles
    ]
    found = []
    for k, near in wanted:
        moment, ratio, u = _zoom(scan, dragon, k, step, near)
        if near is not None and abs(moment - near) > 1.9 * step:
            continue  # the suspect was a steep flank, not a hill of its own
        if any(_tied(moment, ratio, other, value) for _, other, value in found):
            continue  # the same peak as a handle ahead's: a bench with both ends on one arc
        kind = _kind(scan.curve, dragon, k, moment, kinks, near_kink, u)
        found.append((kind, moment, ratio))
    return found


class _IrregularError(RuntimeError):
    """A design's chain has no transversal root somewhere (the message says where)."""


def _look(
    geometry, dragon, step, keep, kinks, pairs, near_kink=NEAR_KINK
) -> tuple[list, tuple[NearMoment, ...]]:
    """The peaks to track and the near pairs of a design (:func:`_candidates`, :func:`_scan`).

    Raises :class:`_IrregularError` if the numpy chain fails anywhere.
    """
    scan = _scan(geometry, dragon, step, pairs)
    try:
        return _candidates(scan, dragon, step, keep, kinks, near_kink), scan.nears
    except RuntimeError as error:
        raise _IrregularError(str(error)) from error


def _scout(dragon: Dragon, active: frozenset[int]) -> Dragon:
    """The dragon the exchange rounds scan: the first benches and every tracked handle."""
    return prefix_dragon(dragon, max((SCOUT_BENCHES, *active)) + 1)


def _near_kinks(
    geometry: TurnaroundGeometry, dragon: Dragon, peaks: dict, tol: float = NEAR_KINK
) -> frozenset[int]:
    """Handles of the tracked peaks at which some handle is within ``tol`` (m) of a joint."""
    curve = reference_curve(geometry)
    return frozenset(
        peak.handle
        for peak, moment in peaks.items()
        if _crossing(curve, dragon, peak.handle, moment, (tol,)) is not None
    )


def _tied(moment: float, ratio: float, other: float, value: float) -> bool:
    """Whether two handles' peaks are one: the same moment and ratio.

    A bench whose two handles are on one circular arc moves them at equal
    speeds (its chord makes equal angles with both tangents), so the handle
    behind repeats the peak of the one ahead exactly; as a second constraint it
    would only duplicate the first (and break the NLP's constraint
    qualification). If the two separate when the design moves, the scan finds
    the one behind again.
    """
    return abs(moment - other) <= TIE_MOMENT and abs(ratio - value) <= TIE_RATIO * value


def _guess(model: DesignNLP, geometry: TurnaroundGeometry, design, z, moments, dragon):
    """x0 from the numpy solver's chain at each block's moment.

    A peak's rates come from the rigid-bench rule; a near pair's line is the
    best of a grid of directions (:func:`_line_guess`).
    """
    curve = reference_curve(geometry)
    x0 = np.zeros(model.n_x)
    x0[:3], x0[3] = design, z
    h = 1e-5
    nears = iter(model.nears)
    for block, moment in zip(model.blocks, moments, strict=True):
        links = dragon.link_lengths[: block.n_handles - 1]
        if block.kind == "near":
            u, x, y, _ = reference.chain_with_rates(curve, links, np.array([moment]), 1.0)
            s, n = block.start, block.n_handles
            x0[s : s + n] = u[:, 0]
            corners = bench_corners(x[:, 0], y[:, 0], dragon)
            i, k = next(nears).pair
            x0[s + n], x0[s + n + 1] = _line_guess(corners[i], corners[k])
            continue
        times = np.array([moment, moment - h, moment + h])
        u = reference.chain(curve, links, times, 1.0)
        s, n = block.start, block.n_handles
        x0[s : s + n] = u[:, 0]
        rates = -reference.rigid_bench_speeds(curve, u, 1.0)
        x0[s + n : s + 2 * n] = rates[:, 0]
        if block.smooth:
            x0[s + 2 * n : s + 3 * n] = (rates[:, 2] - rates[:, 1]) / (2 * h)
        x0[s + block.size() - 1] = moment
    return x0


LINE_DIRECTIONS = np.linspace(0.0, 2 * np.pi, 720, endpoint=False)


def _line_guess(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(angle, offset) of the line of :data:`LINE_DIRECTIONS` that best separates corners a, b.

    The normal points from A to B, as in ``formulation.benches.separation``; the
    offset lies halfway between the two rectangles' supports.
    """
    normals = np.stack([np.cos(LINE_DIRECTIONS), np.sin(LINE_DIRECTIONS)])
    ahead, behind = (b @ normals).min(axis=0), (a @ normals).max(axis=0)
    k = int(np.argmax(ahead - behind))
    return float(LINE_DIRECTIONS[k]), float(0.5 * (ahead[k] + behind[k]))


def optimise_design(
    problem: str,
    pitch: float = 1.7,
    radius: float = 4.5,
    dragon: Dragon = CONTEST_DRAGON,
    limit_ratio: float = 2.0,
    start: tuple[float, float, float] | None = None,
    ratio_bounds: tuple[float, float] = (0.1, 10.0),
    step: float = SCAN_STEP,
    progress: Callable[[str], None] | None = None,
) -> DesignOptimum:
    """Solve problem A (``"shortest"``) or B (``"fastest"``) by the exchange loop.

    Parameters
    ----------
    limit_ratio
        rho_bar = limit / head speed: the largest speed ratio allowed (A only).
    start
        Initial design (theta_E, theta_X, k); default the symmetric curve on
        the disc's boundary with k = 1 (or the end of ``ratio_bounds`` nearest 1).
    ratio_bounds
        The bracket (lo, hi) of the ratio k.
    """
    if problem not in ("shortest", "fastest"):
        raise ValueError(f"problem must be 'shortest' or 'fastest', got {problem!r}")
    started = time.perf_counter()
    theta_max = radius / (pitch / (2 * math.pi))
    lo, hi = ratio_bounds
    if not 0 < lo < hi:
        raise ValueError(f"ratio_bounds must be (lo, hi) with 0 < lo < hi, got {ratio_bounds!r}")
    default = (theta_max, theta_max, min(max(1.0, lo), hi))
    design = np.array(start if start is not None else default, float)
    objective = "length" if problem == "shortest" else "peak"
    peaks: dict[PeakMoment, float] = {}
    exchanges: list[dict] = []
    base, scale = None, 1.0  # the last design whose scan succeeded, and the trust region's size
    z, pinned = None, True
    active: frozenset[int] = frozenset()
    kinks: frozenset[int] = frozenset()  # handles whose near-joint peaks are kinks
    near_kink = NEAR_KINK  # how near; STALL_NEAR_KINK once the loop has stalled
    toggled: set[tuple] = set()  # the bases at which a failure has changed their kind
    base_top = math.inf
    solved = (None, None, ())  # the last successful solve: its model, solution and near pairs
    base_nears: tuple[NearMoment, ...] = ()
    use_nears = False  # the near pairs join once the peaks agree (they do not steer the path)
    for _ in range(MAX_EXCHANGES):
        geometry = design_curve(pitch, radius, design)
        try:
            scout = _scout(dragon, active)
            found, nears = _look(geometry, scout, step, active, kinks, use_nears, near_kink)
            if (
                z is not None
                and not pinned
                and max(r for _, _, r in found) <= z * (1 + EXCHANGE_TOL) + 1e-12
            ):
                # The scout saw nothing new and the step was free: the loop may stop, once
                # the whole dragon agrees.
                found, nears = _look(geometry, dragon, step, active, kinks, True, near_kink)
        except _IrregularError as error:  # the chain has no transversal root somewhere
            exchanges.append({"design": _named(design), "irregular": str(error)})
            if base is None:
                raise DesignError(
                    f"the {problem} design's start {_named(design)} is irregular: {error}"
                ) from error
            design, scale, pinned = base, scale / 4, True
            if progress:
                progress(f"{problem}: irregular design ({error}); trust region {scale:g}")
        else:
            top = max(ratio for _, _, ratio in found)
            exchanges.append(
                {"design": _named(design), "scan_peak_ratio": top, "nlp_peak_ratio": z}
            )
            if progress:
                progress(f"{problem}: design {np.round(design, 6).tolist()}, rho* {top:.9f}")
            if z is not None and top <= z * (1 + EXCHANGE_TOL) + 1e-12 and not pinned:
                held_pairs = {near.pair for near in solved[2]}
                if all(near.pair in held_pairs for near in nears):
                    return _optimum(problem, *solved, geometry, exchanges, started)
                # The peaks agree: one more solve, with the near pairs' separating lines.
                use_nears = True
            learned = frozenset(peak.handle for peak, _, _ in found)
            if base is not None and _worse(problem, top, base_top, limit_ratio):
                # New peaks rose above what the NLP saw: back to the base, with them tracked.
                active, design, scale, pinned = active | learned, base, scale / 4, True
                geometry = design_curve(pitch, radius, base)
                scout = _scout(dragon, active)
                try:
                    found, nears = _look(geometry, scout, step, active, kinks, use_nears, near_kink)
                except _IrregularError as error:  # the base, scanned on more handles now
                    raise DesignError(
                        f"the {problem} design's base {_named(base)}, scanned again with the "
                        f"handles {sorted(active)} tracked, is irregular: {error}"
                    ) from error
                if progress:
                    progress(f"{problem}: rejected (new peaks); trust region {scale:g}")
            else:
                if base is not None and pinned:
                    scale = min(1.0, 2 * scale)  # accepted: let the region grow again
            peaks = {peak: moment for peak, moment, _ in found}
            base, base_top, base_nears = design, max(ratio for _, _, ratio in found), nears
        held = base_nears if use_nears else ()
        pairs = tuple(NearMoment(near.pair) for near in held)
        model, solver = _design_solver(
            pitch, radius, dragon, tuple(peaks), pairs, objective, tuple(ratio_bounds)
        )
        model = replace(model, passage=_passage(geometry, dragon))
        base_geometry = design_curve(pitch, radius, base)
        moments = [*peaks.values(), *(near.time for near in held)]
        x0 = _guess(model, base_geometry, base, base_top, moments, dragon)
        lbx, ubx, lbg, ubg = model.bounds()
        _trust_region(model, lbx, ubx, base, list(peaks.values()), scale)
        try:
            p = model.parameters(limit_ratio * (1 - BOUND_MARGIN), held)
            solution = solver.solve(x0, p, lbg, ubg, lbx, ubx)
        except SolveError as error:
            exchanges.append({"design": _named(base), "nlp_failed": str(error), "scale": scale})
            near = _near_kinks(base_geometry, dragon, peaks, near_kink)
            if near and tuple(base) not in toggled:
                # A peak beside a joint: a smooth maximum the step would carry onto the
                # joint, or a kink whose maximum leaves it. Tracked as the other kind, from
                # the same base and trust region.
                kinks = kinks ^ near
                toggled.add(tuple(base))
                design, pinned = base, True
                if progress:
                    progress(f"{problem}: NLP failed ({error.status}); the peaks of handles "
                             f"{sorted(near)} change kind")  # fmt: skip
                continue
            if scale / 4 < MIN_SCALE and near_kink < STALL_NEAR_KINK:
                folded = _near_kinks(base_geometry, dragon, peaks, STALL_NEAR_KINK)
                if folded:
                    # About to stall beside a joint: those peaks become kinks, once, from the
                    # same base and trust region.
                    near_kink, kinks = STALL_NEAR_KINK, kinks | folded
                    toggled.add(tuple(base))  # a failure here must not turn them back
                    design, pinned = base, True
                    if progress:
                        progress(f"{problem}: NLP failed ({error.status}) again; the peaks of "
                                 f"handles {sorted(folded)} become kinks")  # fmt: skip
                    continue
            # A tracked moment near a singular chain: try a smaller step from the base.
            if progress:
                progress(f"{problem}: NLP failed ({error.status}); trust region {scale / 4:g}")
            scale /= 4
            if scale < MIN_SCALE:
                raise DesignError(
                    f"the {problem} exchange loop stalled at {_named(base)}: the trust region "
                    f"shrank below {MIN_SCALE:g} of its size; last NLP failure: {error}"
                ) from error
            design, pinned = base, True
            continue
        solved = (model, solution, held)
        design = model.design(solution.x)
        z = max(_tracked_ratios(model, solution.x))
        pinned = _pinned(solution.x, lbx, ubx, model)
        rows = np.array(model.row_names)
        active = frozenset(
            peak.handle
            for j, peak in enumerate(model.peaks)
            if abs(solution.lam_g[rows == f"peak {j} ratio of handle {peak.handle}"][0])
            > MULTIPLIER_TOL
        )
    raise DesignError(f"the {problem} exchange loop did not converge in {MAX_EXCHANGES} rounds")


@functools.lru_cache(maxsize=64)
def _design_solver(pitch, radius, dragon, peaks, pairs, objective, ratio_bounds):
    """The design NLP for a set of tracked peaks, and its Ipopt solver, built once.

    The exchange loop returns to a set of peaks it has solved before (after a
    rejected step, and from one bound of the front to the next); building the
    NLP's derivatives takes longer than most of its solves.
    """
    model = turnaround_design_nlp(pitch, radius, dragon, peaks, pairs, objective, ratio_bounds)
    settings = IpoptSettings(max_iter=150, tol=1e-12, extra=NO_BOUND_RELAXATION)
    return model, IpoptProblem(model.nlp, settings, "design", model.derivatives())


def _worse(problem: str, top: float, base_top: float, limit_ratio: float) -> bool:
    """Whether a scanned design is to be rejected in favour of the base."""
    if problem == "shortest":
        return top > limit_ratio * (1 + ACCEPT_SLACK)
    return top > base_top * (1 + ACCEPT_SLACK)


def _named(design: np.ndarray) -> dict:
    return dict(zip(DESIGN_NAMES, np.asarray(design, float).tolist(), strict=True))


def _tracked_ratios(model: DesignNLP, x: np.ndarray) -> list[float]:
    """The NLP's ratio -w_k at every tracked peak."""
    return [
        float(-model.block_values(x, j)["w"][peak.handle]) for j, peak in enumerate(model.peaks)
    ]


def _pinned(x: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, model: DesignNLP) -> bool:
    """Whether a trust-region bound (not a bound of the problem) holds the solution."""
    full_lbx, full_ubx = model.bounds()[:2]
    tight = 1e-9 * (1 + np.abs(x))
    on_lower = (x - lbx <= tight) & (lbx > full_lbx)
    on_upper = (ubx - x <= tight) & (ubx < full_ubx)
    return bool(np.any(on_lower | on_upper))


def _trust_region(model: DesignNLP, lbx, ubx, design, moments, scale: float) -> None:
    """Keep the design near the scanned one and each peak's moment on its own hill."""
    lbx[:3] = np.maximum(lbx[:3], design - scale * DESIGN_STEP)
    ubx[:3] = np.minimum(ubx[:3], design + scale * DESIGN_STEP)
    for block, moment in zip(model.blocks, moments, strict=False):
        if block.kind == "peak":
            end = block.start + block.size() - 1
            lbx[end], ubx[end] = moment - MOMENT_WINDOW, moment + MOMENT_WINDOW


def _optimum(problem, model, solution, nears, geometry, exchanges, started):
    lam = solution.lam_g
    names = np.array(model.row_names)
    near_rows = []
    for j, near in enumerate(nears):
        i, k = near.pair
        rows = names == f"near {j} benches {i}-{k}"
        near_rows.append(
            {
                "pair": [i, k],
                "moment_s": near.time,
                "separating_line": {
                    key: float(v)
                    for key, v in model.block_values(solution.x, len(model.peaks) + j).items()
                    if key in ("angle", "offset")
                },
                "multiplier": float(np.max(np.abs(lam[rows]))),
            }
        )
    peak_rows = []
    for j, peak in enumerate(model.peaks):
        values = model.block_values(solution.x, j)
        row = names == f"peak {j} ratio of handle {peak.handle}"
        peak_rows.append(
            {
                "handle": peak.handle,
                "moment_s": float(values["t"]),
                "kind": "smooth" if peak.crossing is None else "kink",
                "crossing": None if peak.crossing is None else list(peak.crossing),
                "ratio": float(-values["w"][peak.handle]),
                "multiplier": float(lam[row][0]),
            }
        )
    active = []
    for name in dict.fromkeys(model.row_names):
        if name.startswith(("peak ", "near ")) and (
            "chain" in name or "rates" in name or "accel" in name
        ):
            continue
        mult = float(np.max(np.abs(lam[names == name])))
        if mult > MULTIPLIER_TOL and not name.startswith("peak "):
            active.append({"constraint": name, "multiplier": mult})
    lbx, ubx = model.bounds()[:2]
    for i, name in enumerate(DESIGN_NAMES):
        side = "upper" if solution.lam_x[i] > 0 else "lower"
        value = solution.x[i]
        if abs(solution.lam_x[i]) > MULTIPLIER_TOL and min(value - lbx[i], ubx[i] - value) <= 1e-9:
            bound = ubx[i] if side == "upper" else lbx[i]
            active.append(
                {
                    "constraint": f"{name} at its {side} bound {bound:.12g}",
                    "multiplier": float(abs(solution.lam_x[i])),
                }
            )
    design = model.design(solution.x)
    return DesignOptimum(
        problem=problem,
        design=_named(design),
        geometry=geometry,
        length=geometry.length,
        peak_ratio=max(_tracked_ratios(model, solution.x)),
        peaks=peak_rows,
        active=active,
        exchanges=exchanges,
        seconds=time.perf_counter() - started,
        extra={"objective": solution.objective},
        near_pairs=near_rows,
    )


def start_designs(pitch: float, radius: float) -> tuple[tuple[float, float, float] | None, ...]:
    """The starts of the multi-start: the default, entering 1 rad deeper, exiting 1 rad deeper.

    The design problems are not convex: from the symmetric start the loop's
    first step decides whether the entry or the exit moves in, and the two lead
    to different local optima.
    """
    top = radius / (pitch / (2 * math.pi))
    return (None, (top - 1.0, top, 1.0), (top, top - 1.0, 1.0))


def objective(problem: str, found: DesignOptimum) -> float:
    """What ``problem`` minimises: L (m) for ``"shortest"``, rho* for ``"fastest"``."""
    return found.length if problem == "shortest" else found.peak_ratio


def best_of(problem: str, found: list[DesignOptimum | DesignError]) -> DesignOptimum:
    """The best of the multi-start's local optima (shortest L for A, smallest rho* for B).

    The others are recorded in the winner's ``extra["starts"]``.

    Raises
    ------
    DesignError
        If no start converged (with every start's failure).
    """
    solved = [f for f in found if isinstance(f, DesignOptimum)]
    if not solved:
        raise DesignError(f"the {problem} design failed from every start: " + "; ".join(
            str(f) for f in found))  # fmt: skip
    best = min(solved, key=lambda f: objective(problem, f))
    starts = [
        {"failed": str(f)} if isinstance(f, DesignError) else
        {"design": f.design, "length_m": f.length, "peak_speed_ratio": f.peak_ratio}
        for f in found
    ]  # fmt: skip
    return replace(best, extra={**best.extra, "starts": starts})


def optimise_or_error(*args, **kwargs) -> DesignOptimum | DesignError:
    """:func:`optimise_design`, its :class:`DesignError` returned rather than raised."""
    try:
        return optimise_design(*args, **kwargs)
    except DesignError as error:
        return error


def pareto_front(
    pitch: float,
    radius: float,
    dragon: Dragon,
    shortest: DesignOptimum,
    fastest: DesignOptimum,
    points: int,
    progress: Callable[[str], None] | None = None,
    ratio_bounds: tuple[float, float] = (0.1, 10.0),
) -> list[DesignOptimum | DesignError]:
    """Problem C: the shortest design for ``points`` bounds rho_bar strictly between B and A.

    The epsilon-constraint method, by continuation from B: the bounds rise from
    B's rho* towards A's, and each is solved by the exchange loop from the optimum
    of the bound before (B's design for the first), which is admissible for it. If
    that loop fails, the bound is tried from the default start, then from B's
    design; if all fail, the last :class:`DesignError` takes the bound's place in
    the list. The front is one of local optima: two starts can end at different
    ones, and the first that converges is kept. Returned in the order of rising
    rho_bar.
    """
    top, bottom = shortest.peak_ratio, fastest.peak_ratio
    levels = bottom + (top - bottom) * np.linspace(0.0, 1.0, points + 2)[1:-1]
    front: list[DesignOptimum | DesignError] = []
    b_design = tuple(fastest.design.values())
    previous = b_design
    for level in levels:
        starts = list(dict.fromkeys([previous, None, b_design]))
        found = _first_success(starts, pitch, radius, dragon, float(level), progress, ratio_bounds)
        front.append(found)
        if isinstance(found, DesignOptimum):
            previous = tuple(found.design.values())
    return front


def _first_success(
    starts, pitch, radius, dragon, level, progress, ratio_bounds
) -> DesignOptimum | DesignError:
    """The shortest design at bound ``level`` from the first of ``starts`` that converges
    (else the last start's :class:`DesignError`)."""
    found: DesignOptimum | DesignError = DesignError("no start given")
    for start in starts:
        found = optimise_or_error(
            "shortest", pitch, radius, dragon, level, start, ratio_bounds, progress=progress
        )
        if isinstance(found, DesignOptimum):
            break
    return found
