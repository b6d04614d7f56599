r"""The speed limit (Task 5): the largest constant head speed that keeps every handle <= a limit.

Why one number decides it: speeds scale with the head's speed
---------------------------------------------------------------
On a fixed path with the arc length u as parameter (``TurnaroundPath``), the
chain equations of one instant are

    g_0 = u_0 + v t = 0            (the head has come v t past the entry),
    g_{k+1} = (|p(u_k) - p(u_{k+1})|^2 - d_k^2) / (2 d_k) = 0.

Time enters only through sigma = v t, the distance the head has travelled:
g(u, t; v) = G(u, v t). So if U(sigma) is the dragon when the head is sigma
past the entry, G(U(sigma), sigma) = 0, then u(t) = U(v t) at every head speed
v: the dragon passes through the same configurations, only the clock differs.
Differentiating, du/dt = v U'(sigma), and since |p'(u)| = 1 (u is arc length)
handle k moves with speed

    |v_k(t)| = v |U_k'(v t)| = v rho_k(v t),

where rho_k(sigma) is its speed at head speed 1 m/s with the head at sigma:
the **speed ratio**. (The same from the implicit-function theorem: J_u du/dt =
-J_t = -(v, 0, ..., 0) and J_u depends on the configuration only, so du/dt is
linear in v.) Over the whole passage the fastest handle moves at v rho*,
rho* = max over k and sigma of rho_k(sigma), and

    max head speed = limit / rho*.

rho_0 = 1 (the head), so rho* >= 1. A window of the passage is given as
times at 1 m/s, which are the head's distances past the entry in metres; at
head speed v the same passage takes the times divided by v.

How rho* is found
-----------------
1. **Scan.** One :func:`solvers.tasks.turnaround.turnaround_trajectory` call on a
   grid over the window (:data:`SCAN_STEP`) gives every handle's rho. A
   local Lipschitz bound (:func:`possible_intervals`) keeps the grid
   intervals that could hold a value above the best sample; they form the
   bracket. A second call on a fine grid (:data:`FINE_STEP`) inside the
   bracket narrows it and names the candidate handles.
2. **Kinks.** The path's curvature jumps at its joints (entry, tangent
   point, exit), so rho_k has a kink whenever one of the handles 0..k
   (rho_k depends on these only: the rates follow by forward substitution)
   crosses a joint. Each crossing in the bracket is solved exactly by a
   square NLP (chain, rates, u_i = joint) and rho_k is evaluated there.
3. **Smooth pieces.** Between crossings rho_k is smooth. On each piece an NLP
   maximises it over the head's position:

       variables u (n), w = du/dt (n), t;
       minimise w_k  subject to  chain(u, t, q) = 0,  J_u w + J_t = 0,  t in piece.

   u is arc length, so |w_k| is the speed ratio, and w_k < 0 (every handle
   moves towards smaller u): minimising w_k maximises it. (Linear in w, unlike
   -w_k^2, so the objective adds nothing to the Hessian.)
4. The best piece maximum or kink value is rho*: a **smooth maximum** if it is
   inside a piece, a **kink** if it is at a crossing, or a **window end**.

Independent check (no CasADi)
-----------------------------
:func:`independent_peak` repeats the search with the handle-by-handle numpy
solver of ``solvers.independent.turnaround_reference``: its own dense scan of the whole
window (:data:`REFERENCE_STEP`), rigid-bench speeds, and a zoom refinement
(each level samples the neighbours of the best sample ten times more
densely) down to :data:`ZOOM_RESOLUTION`; central finite differences of the
positions check the peak speed once more. :func:`speed_limit` raises
:class:`solvers.numerics.verification.VerificationError` if the two max head speeds
differ by more than :data:`AGREEMENT_TOL`.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from formulation.chain import SliceLayout, chain_function, chain_jacobian_function
from formulation.dragon import CONTEST_DRAGON, Dragon
from formulation.turnaround import TurnaroundGeometry, TurnaroundPath, require_positive, s_curve
from solvers.independent import turnaround_reference as reference
from solvers.numerics.ipopt import IpoptProblem, IpoptSettings, SolveError
from solvers.numerics.trajectory import Trajectory
from solvers.numerics.verification import POSITION_TOL, SPEED_TOL, VerificationError
from solvers.tasks.turnaround import reference_curve, supported_times, turnaround_trajectory

WINDOW_START = -100.0
"""Default start of the window (s at 1 m/s): the head 100 m out on the in-spiral. Before
the entry every handle is on the in-spiral and, as on the Task 1 spiral
(docs/01-coiling-in.md), each is slower than the one in front: the largest ratio there is
the head's 1 (the scan confirms it to rounding)."""
CONTEST_WINDOW = (-100.0, 100.0)
"""The contest's Task 4 window (s at 1 m/s)."""
SCAN_STEP = 0.5
"""Grid step (s) of the scan over the whole window. On the contest's path grids of 0.1 to
2 s bracket the peak at every phase (``q5.json``, ``bracket_check``; docs/05-speed-limit.md);
0.5 s costs about 6 s of the run and brackets it within 2 s."""
FINE_STEP = 0.02
"""Grid step (s) of the second scan, inside the bracket."""
REFERENCE_STEP = 0.05
"""Grid step (s) of the independent solver's own scan of the whole window."""
ZOOM_RESOLUTION = 1e-10
"""The independent zoom stops when its sample spacing (s) is below this."""
ZOOM_POINTS = 41
"""Samples per zoom level across +-2 spacings around the best sample (spacing / 10)."""
BOUND_SAFETY = 2.0
"""Factor on the local slope in the bound of :func:`possible_intervals`."""
TIE_TOL = 1e-9
"""Handles whose speed ratios differ by less (relative) share the peak."""
AGREEMENT_TOL = 1e-6
"""Largest accepted difference (m/s) of the NLP's and the independent max head speed."""
FD_STEP = 1e-4
"""Time step (s) of the central finite differences."""
FD_TOL = 1e-6
"""Largest accepted difference of the finite-difference and the NLP speed ratio. At a kink
the central difference errs by about FD_STEP times the jump of the acceleration / 4, so
there the accepted difference is :data:`FD_KINK_TOL`."""
FD_KINK_TOL = 1e-3
"""Accepted finite-difference difference when the peak is a kink."""
WINDOW_ROUNDING = 1e-12
"""Relative amount by which a window may end past the supported passage (then clipped)."""
END_GAP = 1e-7
"""A maximiser closer than this (s) to an end of its piece lies on that end."""

PIECES = ("in-spiral", "first arc", "second arc", "out-spiral")
"""Names of the path's pieces in the order the dragon travels them (u from +inf to -inf)."""
JOINTS = ("entry", "tangent point", "exit")
"""Names of the joints at u = 0, -L1, -L (``TurnaroundGeometry.joints``)."""

MAXIMISE_SETTINGS = IpoptSettings(extra={"honor_original_bounds": "yes"})
"""Exact Hessian (a real optimisation); the final t is kept inside its piece."""
CROSSING_SETTINGS = IpoptSettings(quasi_newton=True)
"""A square system: Newton's step needs no Hessian (docs/01-coiling-in.md, 4.2)."""


# --- input --------------------------------------------------------------------------------


def supported_window(
    dragon: Dragon = CONTEST_DRAGON, start: float = WINDOW_START
) -> tuple[float, float]:
    """The default window (s at 1 m/s): from ``start`` to the last supported moment.

    The end is ``supported_times(1.0)[1]``, when the tail's rear handle would
    leave the in-spiral (369.16 s for the contest's dragon).
    """
    return float(start), float(supported_times(1.0, dragon)[1])


def check_limit(limit: float) -> float:
    """``limit`` (m/s) as a float, or a ``ValueError`` unless it is finite, > 0 and <= 100.

    (Beyond 100 m/s the answer's absolute tolerance of 1e-6 m/s is below the
    rounding of the speeds.)
    """
    return require_positive("limit", limit, "m/s", 100.0)


def check_window(window: Sequence[float], dragon: Dragon = CONTEST_DRAGON) -> tuple[float, float]:
    """``window`` as ``(start, end)`` in s at 1 m/s, or a ``ValueError`` naming the range.

    Both ends must be finite, start < end, and both inside
    :func:`solvers.tasks.turnaround.supported_times` at 1 m/s. An end past the last
    supported moment by rounding only (369.16 for 369.15999999999997) is
    moved onto it.
    """
    try:
        start, end = (float(v) for v in window)
    except (TypeError, ValueError):
        raise ValueError(
            f"window must be two numbers (start, end) in s at 1 m/s, got {window!r}"
        ) from None
    earliest, latest = supported_times(1.0, dragon)
    if not (math.isfinite(start) and math.isfinite(end) and start < end):
        raise ValueError(f"window must be finite with start < end (s), got {window!r}")
    if start < earliest or end > latest + WINDOW_ROUNDING * max(1.0, abs(latest)):
        raise ValueError(
            f"window must lie in the supported passage [{earliest:.10g}, {latest:.10g}] s "
            f"(at 1 m/s; later the tail's rear handle leaves the in-spiral), got {window!r}"
        )
    return start, min(end, latest)


def _check_step(name: str, step: float, window: tuple[float, float]) -> float:
    """A positive grid step, shrunk to an eighth of the window for a short window."""
    step = require_positive(name, step, "s")
    return min(step, (window[1] - window[0]) / 8)


def sample_grid(start: float, end: float, step: float) -> np.ndarray:
    """``start + step * j`` up to ``end``, and ``end`` itself if it is not on the grid.

    Integer multiples, not accumulated sums, so a grid of 0.1 s from -100 s
    holds 14.5 s to rounding and contains the grid of 1 s.
    """
    count = int(math.floor((end - start) / step * (1 + 1e-12))) + 1
    times = start + step * np.arange(count)
    if end - times[-1] > 1e-9 * step:
        times = np.append(times, end)
    return np.minimum(times, end)


# --- brackets -----------------------------------------------------------------------------


def upper_bounds(times: np.ndarray, values: np.ndarray, safety: float = BOUND_SAFETY) -> np.ndarray:
    """An estimated upper bound of ``values`` on every grid interval (last axis: time).

    Between two samples a function with slope at most L exceeds the larger
    sample by at most L h / 2. L is estimated by the largest sampled slope of
    the interval and its two neighbours, times ``safety``. An estimate, not a
    proof: a spike narrower than the grid can hide from it. What makes it
    trustworthy here is the independent scan on a ten times finer grid.
    """
    values = np.asarray(values, float)
    h = np.diff(times)
    slope = np.abs(np.diff(values, axis=-1)) / h
    padded = np.concatenate([slope[..., :1], slope, slope[..., -1:]], axis=-1)
    local = np.maximum(np.maximum(padded[..., :-2], padded[..., 1:-1]), padded[..., 2:])
    return np.maximum(values[..., :-1], values[..., 1:]) + safety * local * h / 2


def possible_intervals(
    times: np.ndarray, values: np.ndarray, level: float | None = None
) -> list[tuple[int, int]]:
    """Runs ``(i, j)`` of sample indices whose intervals may reach ``level``.

    ``level`` defaults to the best sample: the runs then bracket the maximum
    (under the bound of :func:`upper_bounds`). Each run covers the samples
    ``i..j``; adjacent possible intervals are merged.
    """
    level = float(np.max(values)) if level is None else level
    possible = np.flatnonzero(upper_bounds(times, values) >= level)
    if possible.size == 0:
        return []
    runs = np.split(possible, np.flatnonzero(np.diff(possible) > 1) + 1)
    return [(int(run[0]), int(run[-1]) + 1) for run in runs]


# --- where a handle is --------------------------------------------------------------------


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
    where = {
        "piece": PIECES[piece],
        "path_parameter_u_m": u,
        "arc_length_into_piece_m": along,
        "x_m": x,
        "y_m": y,
        "distance_from_centre_m": math.hypot(x, y),
        "polar_angle_of_point_rad": math.atan2(y, x),
    }
    if piece in (0, 3):
        where["spiral_polar_angle_theta_rad"] = math.hypot(x, y) / geometry.b
    else:
        arc = geometry.arc1 if piece == 1 else geometry.arc2
        where["angle_at_arc_centre_rad"] = math.atan2(y - arc.centre[1], x - arc.centre[0])
    return where


# --- the NLPs -----------------------------------------------------------------------------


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
    """The two NLPs of the peak search, built once per dragon.

    ``maximise``: x = [u; w; t], p = [q; e], minimise e . w subject to the chain
    and the rates (e selects handle k). ``crossing``: the same rows plus
    e . u = joint (p = [q; e; joint]), objective 0: square.
    """

    maximise: IpoptProblem
    crossing: IpoptProblem
    layout: SliceLayout
    n_handles: int

    def _x0(self, seed: PeakState) -> np.ndarray:
        return np.concatenate([seed.u, seed.w, [seed.time]])

    def _state(self, x: np.ndarray, iterations: int) -> PeakState:
        n = self.n_handles
        return PeakState(float(x[2 * n]), x[:n].copy(), x[n : 2 * n].copy(), iterations)

    def _pick(self, k: int) -> np.ndarray:
        pick = np.zeros(self.n_handles)
        pick[k] = 1.0
        return pick

    def maximise_ratio(
        self, k: int, seed: PeakState, piece: tuple[float, float], q: np.ndarray
    ) -> PeakState:
        """The largest rho_k with t in ``piece`` (s), from ``seed``."""
        lbx = np.full(2 * self.n_handles + 1, -np.inf)
        ubx = np.full(2 * self.n_handles + 1, np.inf)
        lbx[-1], ubx[-1] = piece
        x0 = self._x0(seed)
        x0[-1] = min(max(x0[-1], piece[0]), piece[1])
        p = np.concatenate([q, self._pick(k)])
        solution = self.maximise.solve(x0, p, lbx=lbx, ubx=ubx)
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
        p = np.concatenate([q, self._pick(crossing.handle), [crossing.joint_u]])
        solution = self.crossing.solve(self._x0(seed), p)
        return self._state(solution.x, solution.iterations)


@functools.lru_cache(maxsize=4)
def peak_problems(dragon: Dragon = CONTEST_DRAGON) -> PeakProblems:
    """Build the maximisation and crossing NLPs (the geometry comes with each solve)."""
    path = TurnaroundPath(s_curve(1.7, 4.5, 2.0))  # shape constants are parameters
    chain, layout = chain_function(path, dragon)
    jacobian = chain_jacobian_function(chain)
    n = dragon.n_handles
    u, w, t = ca.SX.sym("u", n), ca.SX.sym("w", n), ca.SX.sym("t")
    q, pick, joint = ca.SX.sym("q", layout.size), ca.SX.sym("pick", n), ca.SX.sym("joint")
    j_u, j_t = jacobian(u, t, q)
    rows = ca.vertcat(chain(u, t, q), ca.mtimes(j_u, w) + j_t)
    x = ca.vertcat(u, w, t)
    maximise = {"x": x, "p": ca.vertcat(q, pick), "f": ca.dot(pick, w), "g": rows}
    crossing = {
        "x": x,
        "p": ca.vertcat(q, pick, joint),
        "f": ca.SX(0),
        "g": ca.vertcat(rows, ca.dot(pick, u) - joint),
    }
    return PeakProblems(
        maximise=IpoptProblem(maximise, MAXIMISE_SETTINGS, "speed_peak"),
        crossing=IpoptProblem(crossing, CROSSING_SETTINGS, "joint_crossing"),
        layout=layout,
        n_handles=n,
    )


# --- the NLP route ------------------------------------------------------------------------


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
        Every handle whose ratio at that moment equals rho* to :data:`TIE_TOL`
        (handles on one circular arc move equally fast).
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
        u and w of all handles at the peak.
    candidates
        Every evaluated candidate, for the record.
    scan, fine
        The two scans (all handles' ratios on the grids).
    handles
        The handles that count.
    bracket, fine_bracket
        The runs (s) that may hold the maximum, from each scan.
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
    fine: Trajectory
    handles: tuple[int, ...]
    bracket: tuple[tuple[float, float], ...]
    fine_bracket: tuple[tuple[float, float], ...]
    crossings: tuple[Crossing, ...]
    seconds: dict = field(default_factory=dict)


def _motion(times: np.ndarray, geometry: TurnaroundGeometry, dragon: Dragon) -> Trajectory:
    return turnaround_trajectory(
        times, geometry.pitch, geometry.radius, geometry.ratio, 1.0, dragon, geometry.entry_theta
    )


def _column(motion: Trajectory, j: int) -> PeakState:
    return PeakState(float(motion.times[j]), motion.u[:, j].copy(), motion.du_dt[:, j].copy())


def _fine_times(scan: Trajectory, runs: list[tuple[int, int]], step: float) -> np.ndarray:
    grids = [sample_grid(scan.times[i], scan.times[j], step) for i, j in runs]
    return np.unique(np.concatenate(grids))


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
    spans = []
    for i, j in _fine_runs(fine.times, step):
        if j == i:
            continue
        times = fine.times[i : j + 1]
        for k in handles:
            for a, b in possible_intervals(times, fine.speed[k, i : j + 1], best):
                spans.append((int(k), (i + a, i + b)))
    return spans


def _crossings(
    fine: Trajectory, geometry: TurnaroundGeometry, handles: int, span: tuple[int, int]
) -> list[Crossing]:
    """Joint crossings of handles 0..handles-1 within the fine samples ``span``.

    Every handle moves towards smaller u (w < 0), so it crosses a joint at most
    once, between the two samples that straddle it; the time is interpolated.
    """
    i, j = span
    found = []
    for k in range(handles):
        u = fine.u[k, i : j + 1]
        for name, joint in zip(JOINTS, geometry.joints, strict=True):
            for m in np.flatnonzero((u[:-1] > joint) & (u[1:] <= joint)):
                t0, t1 = fine.times[i + m], fine.times[i + m + 1]
                time_ = t0 + (u[m] - joint) / (u[m] - u[m + 1]) * (t1 - t0)
                found.append(Crossing(k, name, joint, float(time_)))
    return found


def _nearest_column(fine: Trajectory, t: float) -> PeakState:
    return _column(fine, int(np.argmin(np.abs(fine.times - t))))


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

    Seeds come from the nearest sample of the fine scan or, outside it, of the scan.
    """

    problems: PeakProblems
    fine: Trajectory
    scan: Trajectory
    fine_step: float
    q: np.ndarray
    solved: dict[tuple[int, str], tuple[Crossing, PeakState]] = field(default_factory=dict)

    def seed(self, t: float) -> PeakState:
        """The sample nearest ``t`` in either scan."""
        near = [_nearest_column(motion, t) for motion in (self.fine, self.scan)]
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


def _check_handles(handles: Sequence[int] | None, dragon: Dragon) -> np.ndarray:
    """Handle indices as a sorted array (default: all), or a ``ValueError``."""
    if handles is None:
        return np.arange(dragon.n_handles)
    chosen = np.unique(np.asarray(handles).ravel())
    if chosen.size == 0 or not np.issubdtype(chosen.dtype, np.integer):
        raise ValueError(f"handles must be a non-empty list of integers, got {handles!r}")
    if chosen[0] < 0 or chosen[-1] >= dragon.n_handles:
        raise ValueError(
            f"handles must lie in 0..{dragon.n_handles - 1} (handle 0: the head's front "
            f"handle), got {handles!r}"
        )
    return chosen


def _winner(candidates: list[Candidate], scan_step: float) -> Candidate:
    """The candidate with the largest ratio; an error if it lies on an end of the bracket."""
    winner = max(candidates, key=lambda c: c.ratio)
    if winner.kind == "bracket end":
        raise RuntimeError(
            f"speed peak: handle {winner.handle}'s largest ratio {winner.ratio:.9f} lies at the "
            f"end of the bracket ({winner.state.time:.6f} s): the scan's bracket missed the "
            f"maximum; try a smaller scan_step than {scan_step} s"
        )
    return winner


def speed_peak(
    geometry: TurnaroundGeometry,
    window: tuple[float, float],
    dragon: Dragon = CONTEST_DRAGON,
    scan_step: float = SCAN_STEP,
    fine_step: float = FINE_STEP,
    handles: Sequence[int] | None = None,
) -> SpeedPeak:
    """rho*, the largest speed ratio of any handle over ``window``, by scans and NLPs.

    Parameters
    ----------
    geometry
        The turnaround path.
    window
        ``(start, end)`` in s at 1 m/s, checked by :func:`check_window`.
    dragon
        The dragon.
    scan_step, fine_step
        Grid steps (s) of the scan of the window and of the bracket; for a
        window shorter than eight steps, an eighth of the window.
    handles
        Only these handles count (default: all).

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
    window = check_window(window, dragon)
    chosen = _check_handles(handles, dragon)
    scan_step = _check_step("scan_step", scan_step, window)
    fine_step = _check_step("fine_step", fine_step, window)
    clock: dict[str, float] = {}
    started = time.perf_counter()
    scan = _motion(sample_grid(*window, scan_step), geometry, dragon)
    runs = possible_intervals(scan.times, scan.speed[chosen].max(axis=0))
    clock["scan"] = time.perf_counter() - started

    started = time.perf_counter()
    fine = _motion(_fine_times(scan, runs, fine_step), geometry, dragon)
    spans = _candidate_spans(fine, fine_step, chosen, float(fine.speed[chosen].max()))
    clock["fine scan"] = time.perf_counter() - started

    started = time.perf_counter()
    problems = peak_problems(dragon)
    clock["build NLPs"] = time.perf_counter() - started

    started = time.perf_counter()
    q = problems.layout.pack(geometry.path_params(), 1.0, 0.0)
    crossings = _Crossings(problems, fine, scan, fine_step, q)
    candidates = [
        candidate
        for k, span in spans
        for candidate in _handle_candidates(crossings, geometry, k, span, window)
    ]
    winner = _winner(candidates, scan_step)
    ratios = np.abs(winner.state.w[chosen])
    tied = tuple(int(k) for k in chosen[ratios >= winner.ratio * (1 - TIE_TOL)])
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
        fine=fine,
        handles=tuple(int(k) for k in chosen),
        bracket=tuple((float(scan.times[i]), float(scan.times[j])) for i, j in runs),
        fine_bracket=tuple(
            sorted({(float(fine.times[i]), float(fine.times[j])) for _, (i, j) in spans})
        ),
        crossings=tuple(sorted((c for c, _ in crossings.solved.values()), key=lambda c: c.time)),
        seconds=clock,
    )


# --- the independent route ----------------------------------------------------------------


@dataclass(frozen=True)
class IndependentPeak:
    """rho* by the handle-by-handle numpy solver alone (no CasADi).

    Attributes
    ----------
    ratio, time, handle, tied_handles
        The largest rigid-bench speed ratio, its moment (s at 1 m/s) and the
        handles that reach it.
    finite_difference_ratio
        |p(t + h) - p(t - h)| / (2 h) of ``handle`` at ``time`` (h = :data:`FD_STEP`).
    grid_step, grid_times, grid_envelope, grid_handle
        The dense scan of the whole window: its step (s), times, every
        sample's largest ratio and the handle that has it.
    zoom_levels
        Levels of the zoom refinement.
    seconds
        Wall time of the scan and of the zoom.
    """

    ratio: float
    time: float
    handle: int
    tied_handles: tuple[int, ...]
    finite_difference_ratio: float
    grid_step: float
    grid_times: np.ndarray
    grid_envelope: np.ndarray
    grid_handle: np.ndarray
    zoom_levels: int
    seconds: dict = field(default_factory=dict)

    @property
    def regular_samples(self) -> int:
        """Samples on the regular grid (the window's end is appended when off it)."""
        times, n = self.grid_times, self.grid_times.size
        on_grid = abs(times[-1] - (times[0] + self.grid_step * (n - 1))) <= 1e-9 * self.grid_step
        return n if on_grid else n - 1


def reference_ratios(
    curve: reference.SCurve, dragon: Dragon, times: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Handles' parameters and rigid-bench speed ratios at ``times``, by the numpy solver."""
    u = reference.chain(curve, np.asarray(dragon.link_lengths), np.asarray(times, float), 1.0)
    return u, reference.rigid_bench_speeds(curve, u, 1.0)


def _zoom(
    curve: reference.SCurve,
    dragon: Dragon,
    handles: np.ndarray,
    centre: float,
    spacing: float,
    window: tuple[float, float],
) -> tuple[float, float, int]:
    """Refine a best sample: resample +-2 spacings around it ten times denser, repeatedly.

    Near the top the envelope (the largest ratio over the handles) is
    unimodal, smooth or with a kink, so its maximum stays within one spacing
    of the best sample and each level keeps it. Returns (time, ratio, levels).
    """
    levels = 0
    ratio = -math.inf
    while spacing > ZOOM_RESOLUTION:
        offsets = np.linspace(-2, 2, ZOOM_POINTS)
        times = np.unique(np.clip(centre + spacing * offsets, *window))
        envelope = reference_ratios(curve, dragon, times)[1][handles].max(axis=0)
        best = int(np.argmax(envelope))
        centre, ratio = float(times[best]), float(envelope[best])
        spacing *= 4 / (ZOOM_POINTS - 1)
        levels += 1
    return centre, ratio, levels


def independent_peak(
    geometry: TurnaroundGeometry,
    window: tuple[float, float],
    dragon: Dragon = CONTEST_DRAGON,
    step: float = REFERENCE_STEP,
    handles: Sequence[int] | None = None,
) -> IndependentPeak:
    """rho* over ``window`` by the numpy solver: dense scan, bracket, zoom, finite differences.

    The scan and its bracket (:func:`possible_intervals`) are its own, on a
    grid ten times finer than the NLP route's scan; every run of the bracket
    is zoomed from its best sample and the best result is kept. ``handles``:
    only these count (default: all).
    """
    window = check_window(window, dragon)
    chosen = _check_handles(handles, dragon)
    step = _check_step("step", step, window)
    curve = reference_curve(geometry)
    started = time.perf_counter()
    times = sample_grid(*window, step)
    ratios = reference_ratios(curve, dragon, times)[1][chosen]
    envelope, handle = ratios.max(axis=0), chosen[ratios.argmax(axis=0)]
    seconds = {"scan": time.perf_counter() - started}
    started = time.perf_counter()
    found = []
    for i, j in possible_intervals(times, envelope):
        best = i + int(np.argmax(envelope[i : j + 1]))
        found.append(_zoom(curve, dragon, chosen, float(times[best]), step, window))
    peak_time, ratio, levels = max(found, key=lambda item: item[1])
    at = reference_ratios(curve, dragon, np.array([peak_time]))[1][chosen, 0]
    tied = tuple(int(k) for k in chosen[at >= ratio * (1 - TIE_TOL)])
    difference = reference.finite_difference_speeds(
        curve, np.asarray(dragon.link_lengths), np.array([peak_time]), 1.0, FD_STEP
    )
    seconds["zoom"] = time.perf_counter() - started
    return IndependentPeak(
        ratio=ratio,
        time=peak_time,
        handle=tied[0],
        tied_handles=tied,
        finite_difference_ratio=float(difference[tied[0], 0]),
        grid_step=step,
        grid_times=times,
        grid_envelope=envelope,
        grid_handle=handle,
        zoom_levels=levels,
        seconds=seconds,
    )


def sampled_peak(independent: IndependentPeak, step: float) -> tuple[float, float, int]:
    """What sampling the window every ``step`` s from its start finds: (ratio, time, handle).

    Read off the independent scan, whose grid contains the grid of every
    multiple of its step (``step`` must be one).
    """
    grid = independent.grid_step
    every = round(step / grid)
    if every < 1 or abs(every * grid - step) > 1e-9 * step:
        raise ValueError(f"step must be a multiple of the scan's {grid:g} s, got {step!r}")
    index = np.arange(0, independent.regular_samples, every)
    j = int(index[np.argmax(independent.grid_envelope[index])])
    times = independent.grid_times
    return (
        float(independent.grid_envelope[j]),
        float(times[j]),
        int(independent.grid_handle[j]),
    )


# --- the answer ---------------------------------------------------------------------------


@dataclass(frozen=True)
class SpeedLimit:
    """The largest head speed and its evidence (see the module docstring).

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
        moment (numpy solver, h = :data:`FD_STEP`) and its difference from rho*.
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


def _check_state(
    geometry: TurnaroundGeometry, dragon: Dragon, peak: SpeedPeak
) -> tuple[float, float, float]:
    """The NLP's peak state against the numpy solver at the same moment.

    Returns the largest position difference (m), the largest speed-ratio
    difference (rigid-bench rule) and the finite-difference ratio of the peak
    handle.
    """
    curve = reference_curve(geometry)
    moment = np.array([peak.time])
    u, ratios = reference_ratios(curve, dragon, moment)
    x, y = reference.points(curve, u[:, 0])
    nlp_x, nlp_y = reference.points(curve, peak.state.u)
    position = float(np.max(np.hypot(x - nlp_x, y - nlp_y)))
    ratio = float(np.max(np.abs(ratios[:, 0] - np.abs(peak.state.w))))
    difference = reference.finite_difference_speeds(
        curve, np.asarray(dragon.link_lengths), moment, 1.0, FD_STEP
    )
    return position, ratio, float(difference[peak.handle, 0])


def speed_limit(
    limit: float = 2.0,
    pitch: float = 1.7,
    radius: float = 4.5,
    ratio: float = 2.0,
    window: tuple[float, float] | None = None,
    dragon: Dragon = CONTEST_DRAGON,
    scan_step: float = SCAN_STEP,
) -> SpeedLimit:
    """The largest constant head speed for which no handle ever exceeds ``limit``.

    Parameters
    ----------
    limit
        Largest allowed handle speed (m/s), finite and > 0.
    pitch, radius, ratio
        The Task 4 path: in-spiral pitch (m), disc radius (m), r1 / r2.
    window
        The part of the passage that counts, ``(start, end)`` in s at 1 m/s
        (the head's distance past the entry, m); default
        :func:`supported_window`, the whole passage the model supports.
    dragon
        The dragon.
    scan_step
        Grid step (s) of the NLP route's scan.

    Raises
    ------
    ValueError
        For a bad input; the message names it and its range.
    solvers.numerics.ipopt.SolveError
        If an NLP fails.
    VerificationError
        If the independent max head speed differs by more than
        :data:`AGREEMENT_TOL`, the peak state disagrees with the numpy solver,
        or the finite differences disagree with rho*.
    """
    limit = check_limit(limit)
    geometry = s_curve(pitch, radius, ratio)
    window = check_window(supported_window(dragon) if window is None else window, dragon)
    peak = speed_peak(geometry, window, dragon, scan_step)
    independent = independent_peak(geometry, window, dragon)
    started = time.perf_counter()
    position, ratio_gap, difference = _check_state(geometry, dragon, peak)
    seconds = {**peak.seconds, **{f"independent {k}": v for k, v in independent.seconds.items()}}
    seconds["state check"] = time.perf_counter() - started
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
        seconds=seconds,
    )
    _verify(result)
    return result


def _verify(result: SpeedLimit) -> None:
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
