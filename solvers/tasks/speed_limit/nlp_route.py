"""rho*, the largest speed ratio over a window, by scans and NLPs (the NLP route of Task 5).

1. **Scan.** One :func:`solvers.tasks.turnaround.turnaround_trajectory` call on a
   grid over the window (:data:`SCAN_STEP`) gives every handle's rho. A local
   Lipschitz bound (``solvers.numerics.speed_window.possible_intervals``) keeps
   the grid intervals that could hold a value above the best sample; they form
   the bracket. A second call on a finer grid (:data:`MIDDLE_STEP`) inside the
   bracket narrows it by the same bound, and a third on the fine grid
   (:data:`FINE_STEP`) inside what is left narrows it for each handle and names
   the candidate handles. (Every call costs in proportion to its samples: the
   middle scan spares the fine scan most of the scan's bracket.)
2. **Kinks.** The path's curvature jumps at its joints (entry, tangent point,
   exit), so rho_k has a kink whenever one of the handles 0..k (rho_k depends on
   these only: the rates follow by forward substitution) crosses a joint. Each
   crossing in the bracket is solved exactly by the square crossing NLP.
3. **Smooth pieces.** Between crossings rho_k is smooth; on each piece the
   maximisation NLP maximises it over the head's position, t bounded to the
   piece. Both NLPs are built in ``formulation.speed_peak``; here they get
   their Ipopt set-up (:class:`PeakProblems`). They hold the **front of the
   chain** only: rho_k and its kinks depend on handles 0..k alone (the chain
   and its rates are solved from the head backwards), so the NLPs are built
   for the handles from the head to one behind the last handle that the fine
   scan leaves in the race (:func:`front_handles`). On the contest that is 9
   handles instead of 224, and building them takes about a tenth of the time.
4. The best piece maximum or kink value is rho*: a **smooth maximum** if it is
   inside a piece, a **kink** if it is at a crossing, or a **window end**.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from formulation.dragon import CONTEST_DRAGON, Dragon, prefix_dragon
from formulation.speed_peak import SpeedPeakNLPs, speed_peak_nlps
from formulation.turnaround import TurnaroundGeometry, TurnaroundPath, s_curve
from solvers.numerics.ipopt import IpoptProblem, IpoptSettings, SolveError
from solvers.numerics.speed_window import (
    TIE_TOL,
    check_handles,
    check_step,
    check_window,
    possible_intervals,
    sample_grid,
)
from solvers.numerics.trajectory import Trajectory
from solvers.tasks.turnaround import geometry_trajectory, supported_times

SCAN_STEP = 1.0
"""Grid step (s) of the scan over the whole window. On the contest's path grids of 0.1 to
2 s bracket the peak at every phase (``q5.json``, ``bracket_check``; docs/05-speed-limit.md).
The scan is the costliest step and its cost is proportional to its samples; a coarser grid
widens the bracket, which the fine scan pays for. Measured on the contest (one run each,
fresh processes): the whole of ``speed_limit(parallel=True)`` took 8.6, 7.2, 6.8 and 7.4 s
at 0.5, 1, 1.5 and 2 s. 1 s is nearly the best and among the grids the run re-checks."""
MIDDLE_STEP = 0.1
"""Grid step (s) of the middle scan, inside the scan's bracket. Its own bracket is what the
fine scan samples: on the contest [14.3, 14.7] s of the scan's [12, 16] s, 41 + 21 samples
instead of the fine scan's 201 over the whole of [12, 16]. Grids of 0.1 s bracket the peak at
both phases (``q5.json``, ``bracket_check``)."""
FINE_STEP = 0.02
"""Grid step (s) of the fine scan, inside the middle scan's bracket."""
END_GAP = 1e-7
"""A maximiser closer than this (s) to an end of its piece lies on that end."""
JOINTS = ("entry", "tangent point", "exit")
"""Names of the joints at u = 0, -L1, -L (``TurnaroundGeometry.joints``)."""

MAXIMISE_SETTINGS = IpoptSettings(extra={"honor_original_bounds": "yes"})
"""Exact Hessian (a real optimisation); the final t is kept inside its piece."""
CROSSING_SETTINGS = IpoptSettings(quasi_newton=True)
"""A square system: Newton's step needs no Hessian (docs/01-coiling-in.md, 4.2)."""


@dataclass(frozen=True)
class Crossing:
    """Handle ``handle`` on joint ``joint`` (u = ``joint_u``) at ``time`` (s at 1 m/s).

    There every rho_k with k >= handle may have a kink. Before the crossing NLP
    ``time`` is the scan's linear estimate; after it, exact.
    """

    handle: int
    joint: str
    joint_u: float
    time: float

    def as_dict(self) -> dict:
        return {
            "handle": self.handle,
            "joint": self.joint,
            "joint_u_m": self.joint_u,
            "time_s": self.time,
        }


@dataclass(frozen=True)
class PeakState:
    """One moment of the passage: handles' parameters u and rates w (at 1 m/s)."""

    time: float
    u: np.ndarray
    w: np.ndarray
    iterations: int = 0

    def ratio(self, k: int) -> float:
        """Speed ratio of handle k: |w_k| (u is arc length)."""
        return float(abs(self.w[k]))


@dataclass(frozen=True)
class PeakProblems:
    """The NLPs of ``formulation.speed_peak`` with their Ipopt solvers, built once per dragon."""

    maximise: IpoptProblem
    crossing: IpoptProblem
    nlps: SpeedPeakNLPs

    def _state(self, x: np.ndarray, iterations: int) -> PeakState:
        u, w, t = self.nlps.unpack(x)
        return PeakState(t, u, w, iterations)

    def _pack(self, seed: PeakState, t: float) -> np.ndarray:
        """x0 from a seed of the whole chain (a scan's column) or of the NLPs' own front."""
        n = self.nlps.n_handles
        return self.nlps.pack(seed.u[:n], seed.w[:n], t)

    def maximise_ratio(
        self, k: int, seed: PeakState, piece: tuple[float, float], q: np.ndarray
    ) -> PeakState:
        """The largest rho_k with t in ``piece`` (s), from ``seed``."""
        lbx, ubx = self.nlps.time_bounds(piece)
        x0 = self._pack(seed, min(max(seed.time, piece[0]), piece[1]))
        solution = self.maximise.solve(x0, self.nlps.maximise_parameters(q, k), lbx=lbx, ubx=ubx)
        state = self._state(solution.x, solution.iterations)
        if not state.w[k] < 0:
            raise SolveError(
                f"speed_peak: handle {k} moves backwards (du/dt = {state.w[k]:.3e}) at "
                f"{state.time:.6f} s, so minimising du/dt no longer maximises its speed",
                status=solution.status,
                residual=solution.residual,
            )
        return state

    def solve_crossing(self, crossing: Crossing, seed: PeakState, q: np.ndarray) -> PeakState:
        """The moment handle ``crossing.handle`` is on its joint, from ``seed``."""
        p = self.nlps.crossing_parameters(q, crossing.handle, crossing.joint_u)
        solution = self.crossing.solve(self._pack(seed, seed.time), p)
        return self._state(solution.x, solution.iterations)


@functools.lru_cache(maxsize=8)
def peak_problems(dragon: Dragon = CONTEST_DRAGON) -> PeakProblems:
    """Set up Ipopt for both NLPs of ``dragon`` (the geometry comes with each solve).

    :func:`speed_peak` passes the front of its dragon (:func:`front_handles`).
    """
    nlps = speed_peak_nlps(TurnaroundPath(s_curve(1.7, 4.5, 2.0)), dragon)  # constants: params
    return PeakProblems(
        maximise=IpoptProblem(nlps.maximise, MAXIMISE_SETTINGS, "speed_peak"),
        crossing=IpoptProblem(nlps.crossing, CROSSING_SETTINGS, "joint_crossing"),
        nlps=nlps,
    )


@dataclass(frozen=True)
class Candidate:
    """A local maximum of one handle's speed ratio: on a piece, at a kink or a window end."""

    handle: int
    kind: str
    state: PeakState
    piece: tuple[float, float]
    crossing: Crossing | None = None

    @property
    def ratio(self) -> float:
        return self.state.ratio(self.handle)

    def as_dict(self) -> dict:
        return {
            "handle": self.handle,
            "kind": self.kind,
            "time_s": self.state.time,
            "speed_ratio": self.ratio,
            "piece_s": list(self.piece),
            "crossing": None if self.crossing is None else self.crossing.as_dict(),
            "ipopt_iterations": self.state.iterations,
        }


@dataclass(frozen=True)
class SpeedPeak:
    """The largest speed ratio over a window, found by the scans and the NLPs.

    Attributes
    ----------
    ratio, time, handle
        rho*, the moment (s at 1 m/s, = the head's distance past the entry in
        m) and the leading handle that reaches it.
    tied_handles
        Every handle whose ratio at that moment equals rho* to
        ``solvers.numerics.speed_window.TIE_TOL`` (handles on one circular arc
        move equally fast).
    kind
        "smooth maximum", "kink" or "window end".
    crossing
        For a kink, the handle on a joint then.
    piece
        The piece (s) the winning candidate was maximised on: between two
        crossings or ends of the fine bracket.
    between
        The nearest kinks of the leading handle's ratio before and after the
        peak in the window (None: none): the smooth stretch the peak lies on.
    state
        u and w at the peak of the handles the NLPs hold (the front of the chain,
        :func:`front_handles`); so are the candidates' states.
    candidates
        Every evaluated candidate, for the record.
    scan, middle, fine
        The three scans (all handles' ratios on the grids); ``middle`` is None
        when its step is not between the other two (a short window).
    handles
        The handles that count.
    bracket, middle_bracket, fine_bracket
        The runs (s) that may hold the maximum, from each scan
        (``middle_bracket`` is ``bracket`` when there is no middle scan).
    crossings
        Every joint crossing solved exactly (in the candidate spans, and the
        nearest ones around the peak).
    seconds
        Wall time of each stage.
    """

    ratio: float
    time: float
    handle: int
    tied_handles: tuple[int, ...]
    kind: str
    crossing: Crossing | None
    piece: tuple[float, float]
    between: tuple[Crossing | None, Crossing | None]
    state: PeakState
    candidates: tuple[Candidate, ...]
    scan: Trajectory
    middle: Trajectory | None
    fine: Trajectory
    handles: tuple[int, ...]
    bracket: tuple[tuple[float, float], ...]
    middle_bracket: tuple[tuple[float, float], ...]
    fine_bracket: tuple[tuple[float, float], ...]
    crossings: tuple[Crossing, ...]
    seconds: dict = field(default_factory=dict)


def _column(motion: Trajectory, j: int) -> PeakState:
    return PeakState(float(motion.times[j]), motion.u[:, j].copy(), motion.du_dt[:, j].copy())


def _fine_times(
    scan: Trajectory,
    runs: list[tuple[int, int]],
    step: float,
    within: list[tuple[float, float]] | None = None,
) -> np.ndarray:
    """A grid of ``step`` over each run (i, j) of the scan's samples, from the run's start.

    With ``within`` (spans in s), only the moments that cover a span are kept:
    those inside it and, where an end of the span is not a moment of this grid
    (a middle step that is not a multiple of ``step``), the nearest moment
    beyond that end. They are the whole run's moments there, bit for bit,
    whichever scan narrowed the run to the spans.
    """
    times = np.unique(
        np.concatenate([sample_grid(scan.times[i], scan.times[j], step) for i, j in runs])
    )
    if within is None:
        return times
    slack = 1e-9 * step  # a span's ends are moments of another grid, equal up to rounding
    inside = np.zeros(times.size, bool)
    last = times.size - 1
    for lo, hi in within:
        first = max(int(np.searchsorted(times, lo + slack, side="right")) - 1, 0)
        end = min(int(np.searchsorted(times, hi - slack, side="left")), last)
        inside[first : end + 1] = True
    return times[inside]


def _narrowed_runs(motion: Trajectory, step: float, handles: np.ndarray) -> list[tuple[int, int]]:
    """Runs (i, j) of the samples of ``motion`` (a grid of step ``step`` over one or more
    bracket runs) whose intervals may reach its best sample of ``handles``.

    The bound is :func:`possible_intervals`' on the largest ratio of ``handles``
    at each sample, applied within each contiguous run of the grid (the gaps
    between bracket runs are not intervals of it), with the best sample of all
    runs as the level.
    """
    envelope = motion.speed[handles].max(axis=0)
    return [
        span
        for _, span in _possible_spans(motion.times, step, envelope[None], float(envelope.max()))
    ]


def _fine_runs(times: np.ndarray, step: float) -> list[tuple[int, int]]:
    """Sample spans (i, j) of the fine grid (step ``step``) without gaps: one per bracket run."""
    gaps = np.flatnonzero(np.diff(times) > 1.5 * step)
    starts = [0, *(gaps + 1)]
    ends = [*gaps, times.size - 1]
    return list(zip(starts, ends, strict=True))


def _candidate_spans(
    fine: Trajectory, step: float, handles: np.ndarray, best: float
) -> list[tuple[int, tuple[int, int]]]:
    """(handle, sample span (i, j)) of the fine grid where that handle may reach ``best``.

    A handle's possible intervals are merged into spans within each contiguous
    run of the fine grid; runs of different brackets are never joined.
    """
    spans = _possible_spans(fine.times, step, fine.speed[handles], best)
    return [(int(handles[row]), span) for row, span in spans]


def _possible_spans(
    times: np.ndarray, step: float, series: np.ndarray, level: float
) -> list[tuple[int, tuple[int, int]]]:
    """(row, sample span (i, j)) where row ``row`` of ``series`` may reach ``level``, by
    :func:`possible_intervals` within each contiguous run of ``times`` (a grid of step
    ``step`` over one or more bracket runs: the gaps between them are not its intervals).
    Spans come run by run, and within a run row by row."""
    spans = []
    for i, j in _fine_runs(times, step):
        if j > i:
            for row, values in enumerate(series):
                for a, b in possible_intervals(times[i : j + 1], values[i : j + 1], level):
                    spans.append((row, (i + a, i + b)))
    return spans


def front_handles(
    fine: Trajectory, step: float, handles: np.ndarray, best: float, dragon: Dragon
) -> Dragon:
    """The front of ``dragon`` that the peak NLPs need: up to one handle behind the last
    handle of ``handles`` that may reach ``best`` (less the tie tolerance) on the fine grid.

    By the Lipschitz bound of :func:`_candidate_spans` (an estimate, as for the
    bracket), every handle behind it stays below ``best`` (1 - ``TIE_TOL``) over
    the fine bracket, so it can neither be the peak nor share it (:func:`speed_peak`
    stops if the last handle held shares it); the extra handle is the rear handle of
    the last bench whose factor :func:`~solvers.tasks.speed_limit.answer.bench_factors`
    reports.
    """
    spans = _candidate_spans(fine, step, handles, best * (1 - TIE_TOL))
    last = max((k for k, _ in spans), default=int(handles.max()))
    return prefix_dragon(dragon, max(last + 1, 2))  # a dragon has two benches at least


def _crossings(
    motion: Trajectory, geometry: TurnaroundGeometry, handles: int, span: tuple[int, int]
) -> list[Crossing]:
    """Joint crossings of handles 0..handles-1 within the samples ``span`` of ``motion``.

    Every handle moves towards smaller u (w < 0), so it crosses a joint at most
    once, between the two samples that straddle it; the time is interpolated.
    """
    i, j = span
    found = []
    for k in range(handles):
        u = motion.u[k, i : j + 1]
        for name, joint in zip(JOINTS, geometry.joints, strict=True):
            for m in np.flatnonzero((u[:-1] > joint) & (u[1:] <= joint)):
                t0, t1 = motion.times[i + m], motion.times[i + m + 1]
                time_ = t0 + (u[m] - joint) / (u[m] - u[m + 1]) * (t1 - t0)
                found.append(Crossing(k, name, joint, float(time_)))
    return found


def _nearest_column(motion: Trajectory, t: float) -> PeakState:
    return _column(motion, int(np.argmin(np.abs(motion.times - t))))


def _piece_seed(fine: Trajectory, k: int, piece: tuple[float, float]) -> PeakState:
    """The fine sample in ``piece`` where handle k is fastest, else the one nearest it."""
    inside = np.flatnonzero((fine.times >= piece[0]) & (fine.times <= piece[1]))
    if inside.size == 0:
        return _nearest_column(fine, 0.5 * (piece[0] + piece[1]))
    return _column(fine, int(inside[np.argmax(fine.speed[k, inside])]))


def _classify(
    state: PeakState,
    piece: tuple[float, float],
    crossings: dict[float, Crossing],
    window: tuple[float, float],
) -> tuple[str, Crossing | None]:
    """What a piece maximiser is: inside the piece, or at a crossing, window or bracket end.

    "bracket end" means the maximiser ran into the end of the fine bracket; if
    such a candidate wins, the bracket has missed the maximum.
    """
    for end in piece:
        if abs(state.time - end) <= END_GAP:
            if end in crossings:
                return "kink", crossings[end]
            if min(abs(end - window[0]), abs(end - window[1])) <= END_GAP:
                return "window end", None
            return "bracket end", None
    return "smooth maximum", None


@dataclass
class _Crossings:
    """The exact joint crossings solved so far, keyed by (handle, joint): each happens once.

    Seeds come from the nearest sample of any scan (the fine, the middle or the scan).
    """

    problems: PeakProblems
    fine: Trajectory
    scan: Trajectory
    q: np.ndarray
    middle: Trajectory | None = None
    solved: dict[tuple[int, str], tuple[Crossing, PeakState]] = field(default_factory=dict)

    def seed(self, t: float) -> PeakState:
        """The sample nearest ``t`` in any scan."""
        scans = [m for m in (self.fine, self.middle, self.scan) if m is not None]
        near = [_nearest_column(motion, t) for motion in scans]
        return min(near, key=lambda state: abs(state.time - t))

    def exact(self, estimate: Crossing) -> tuple[Crossing, PeakState]:
        """The crossing at its exact moment, solved once."""
        key = (estimate.handle, estimate.joint)
        if key not in self.solved:
            state = self.problems.solve_crossing(estimate, self.seed(estimate.time), self.q)
            exact = Crossing(estimate.handle, estimate.joint, estimate.joint_u, state.time)
            self.solved[key] = (exact, state)
        return self.solved[key]


def _handle_candidates(
    crossings: _Crossings,
    geometry: TurnaroundGeometry,
    k: int,
    span: tuple[int, int],
    window: tuple[float, float],
) -> list[Candidate]:
    """Handle k's maxima on the smooth pieces of a span, and its values at the kinks.

    The kinks of rho_k are the crossings of handles 0..k: cut there, the span
    falls into smooth pieces, each maximised by the NLP with t bounded to it.
    """
    fine, problems, q = crossings.fine, crossings.problems, crossings.q
    kinks = sorted(
        (crossings.exact(c) for c in _crossings(fine, geometry, k + 1, span)),
        key=lambda item: item[0].time,
    )
    lo, hi = float(fine.times[span[0]]), float(fine.times[span[1]])
    kinks = [(c, s) for c, s in kinks if lo < c.time < hi]
    cuts = [lo, *(c.time for c, _ in kinks), hi]
    at_cut = {c.time: c for c, _ in kinks}
    found = []
    for piece in zip(cuts[:-1], cuts[1:], strict=True):
        state = problems.maximise_ratio(k, _piece_seed(fine, k, piece), piece, q)
        kind, crossing = _classify(state, piece, at_cut, window)
        found.append(Candidate(k, kind, state, piece, crossing))
    for crossing, state in kinks:
        found.append(Candidate(k, "kink", state, (crossing.time, crossing.time), crossing))
    return found


def _smooth_between(
    crossings: _Crossings, geometry: TurnaroundGeometry, handle: int, moment: float
) -> tuple[Crossing | None, Crossing | None]:
    """The nearest kinks of rho_handle before and after ``moment`` in the window (None: none).

    The crossings of handles 0..handle are estimated from the scan; the few
    nearest on either side (estimates may be out of order by a scan step) are
    solved exactly and the nearest exact ones kept.
    """
    scan = crossings.scan
    step = float(np.max(np.diff(scan.times)))
    estimates = sorted(
        _crossings(scan, geometry, handle + 1, (0, scan.times.size - 1)), key=lambda c: c.time
    )
    near = [c for c in estimates if c.time <= moment + step][-3:]
    near += [c for c in estimates if c.time >= moment - step][:3]
    exact = [crossings.exact(c)[0] for c in near]
    before = [c for c in exact if c.time <= moment]
    after = [c for c in exact if c.time > moment]
    return (
        max(before, key=lambda c: c.time) if before else None,
        min(after, key=lambda c: c.time) if after else None,
    )


def _winner(candidates: list[Candidate], scan_step: float) -> Candidate:
    """The candidate with the largest ratio; an error if it lies on an end of the bracket."""
    winner = max(candidates, key=lambda c: c.ratio)
    if winner.kind == "bracket end":
        raise RuntimeError(
            f"speed peak: handle {winner.handle}'s largest ratio {winner.ratio:.9f} lies at the "
            f"end of the bracket ({winner.state.time:.6f} s): the scans' bracket missed the "
            f"maximum; try a smaller scan_step than {scan_step} s (or middle_step)"
        )
    return winner


def speed_peak(
    geometry: TurnaroundGeometry,
    window: tuple[float, float],
    dragon: Dragon = CONTEST_DRAGON,
    scan_step: float = SCAN_STEP,
    fine_step: float = FINE_STEP,
    handles: Sequence[int] | None = None,
    middle_step: float = MIDDLE_STEP,
) -> SpeedPeak:
    """rho*, the largest speed ratio of any handle over ``window``, by scans and NLPs.

    Parameters
    ----------
    geometry
        The turnaround path.
    window
        ``(start, end)`` in s at 1 m/s, inside ``supported_times(1.0, dragon)``
        (``solvers.numerics.speed_window.check_window``).
    dragon
        The dragon.
    scan_step, fine_step
        Grid steps (s) of the scan of the window and of the bracket; for a
        window shorter than eight steps, an eighth of the window.
    handles
        Only these handles count (default: all).
    middle_step
        Grid step (s) of the middle scan between the two (shrunk likewise); the
        middle scan is left out unless its step lies strictly between theirs.

    Raises
    ------
    ValueError
        For a bad window, step or handle.
    solvers.numerics.ipopt.SolveError
        If an NLP fails.
    RuntimeError
        If the best candidate lies at the end of the bracket (the scan missed
        the maximum).
    """
    window = check_window(window, supported_times(1.0, dragon))
    chosen = check_handles(handles, dragon.n_handles)
    scan_step = check_step("scan_step", scan_step, window)
    fine_step = check_step("fine_step", fine_step, window)
    middle_step = check_step("middle_step", middle_step, window)
    clock: dict[str, float] = {}
    started = time.perf_counter()
    scan = geometry_trajectory(sample_grid(*window, scan_step), geometry, 1.0, dragon)
    runs = possible_intervals(scan.times, scan.speed[chosen].max(axis=0))
    bracket = tuple((float(scan.times[i]), float(scan.times[j])) for i, j in runs)
    clock["scan"] = time.perf_counter() - started

    started = time.perf_counter()
    middle, narrowed = None, None
    if fine_step < middle_step < scan_step:
        middle = geometry_trajectory(_fine_times(scan, runs, middle_step), geometry, 1.0, dragon)
        narrowed = [
            (float(middle.times[i]), float(middle.times[j]))
            for i, j in _narrowed_runs(middle, middle_step, chosen)
        ]
    clock["middle scan"] = time.perf_counter() - started

    started = time.perf_counter()
    fine = geometry_trajectory(_fine_times(scan, runs, fine_step, narrowed), geometry, 1.0, dragon)
    best = float(fine.speed[chosen].max())
    spans = _candidate_spans(fine, fine_step, chosen, best)
    clock["fine scan"] = time.perf_counter() - started

    started = time.perf_counter()
    front = front_handles(fine, fine_step, chosen, best, dragon)
    problems = peak_problems(front)
    clock["build NLPs"] = time.perf_counter() - started

    started = time.perf_counter()
    q = problems.nlps.layout.pack(geometry.path_params(), 1.0, 0.0)
    crossings = _Crossings(problems, fine, scan, q, middle)
    candidates = [
        candidate
        for k, span in spans
        for candidate in _handle_candidates(crossings, geometry, k, span, window)
    ]
    winner = _winner(candidates, scan_step)
    held = chosen[chosen < front.n_handles]  # the others stay below the tie (front_handles)
    ratios = np.abs(winner.state.w[held])
    tied = tuple(int(k) for k in held[ratios >= winner.ratio * (1 - TIE_TOL)])
    if front.n_handles < dragon.n_handles and tied[-1] >= front.n_handles - 1:
        raise RuntimeError(
            f"speed peak: handle {tied[-1]}, the last the NLPs hold, shares the peak, so the "
            f"fine scan's bound left out a handle that may share it too; try a smaller "
            f"fine_step than {fine_step} s"
        )
    between = _smooth_between(crossings, geometry, tied[0], winner.state.time)
    clock["NLPs"] = time.perf_counter() - started
    return SpeedPeak(
        ratio=winner.ratio,
        time=winner.state.time,
        handle=tied[0],
        tied_handles=tied,
        kind=winner.kind,
        crossing=winner.crossing,
        piece=winner.piece,
        between=between,
        state=winner.state,
        candidates=tuple(candidates),
        scan=scan,
        middle=middle,
        fine=fine,
        handles=tuple(int(k) for k in chosen),
        bracket=bracket,
        middle_bracket=tuple(narrowed) if middle is not None else bracket,
        fine_bracket=tuple(
            sorted({(float(fine.times[i]), float(fine.times[j])) for _, (i, j) in spans})
        ),
        crossings=tuple(sorted((c for c, _ in crossings.solved.values()), key=lambda c: c.time)),
        seconds=clock,
    )
