"""Is a turnaround design admissible, and which grid design is best? Plain numpy.

The independent side of the turnaround's design (issue #13). A design is the
entry angle theta_E on the in-spiral, the exit angle theta_X on the out-spiral
and the ratio k = r1 / r2 of the two arcs; the S-curve is the one
:func:`solvers.independent.turnaround_reference.construct_s_curve` builds. Only
that solver, the rectangle tests of :mod:`solvers.independent.rectangles`, the
peak search of :mod:`solvers.independent.speed_peak` and the certificate of
:mod:`solvers.independent.certificate` are used: nothing of ``formulation`` but
its input checks, so a mistake of the CasADi model is not repeated here.

Admissible
----------
The passage is the head's run from the entry (t = 0) until the tail's rear
handle has left the S-curve, at 1 m/s (:func:`passage_window`). Over it a design
is admissible when

1. the S-curve stays in the disc (:func:`disc_excursion`, exact);
2. no two non-adjacent benches overlap (exact signed distances at the samples;
   optionally the exact certificate over the whole passage);
3. the chain stays regular: the chain solver finds every handle's nearest root,
   and no handle's path parameter jumps between samples (a jump is where the
   tracked root folds away: the speed ratio is unbounded there);
4. the peak speed ratio rho* (handle speed / head speed, rigid-bench rule) is at
   most the limit (2 m/s at 1 m/s: 2).

:func:`check_design` evaluates all of it over the whole passage and all handles.

Lower bounds that reject
------------------------
A brute-force grid (:func:`brute_force_grid`) must not accept a design on less
than the full evaluation, but it may reject one on any proven violation. The
screen (:func:`_screen`) runs the chain of the first few handles only, from the
entry on, in growing chunks of time, and stops at the first proof:

* the chain solver fails (irregular);
* two of the screened benches overlap at a sample (a contact of the full chain:
  its first handles move exactly as the screened ones);
* the largest sampled speed, or secant speed |u(t_2) - u(t_1)| / (t_2 - t_1), of
  a screened handle exceeds the threshold. Both are lower bounds of rho*: the
  secant speed by the mean value theorem as long as u is continuous, and a
  discontinuous u is an irregular chain (rho* unbounded).

For the shortest design the threshold is the limit; for the fastest one it is
the best rho* found so far (a design that cannot beat it is left). Each
rejection keeps its evidence (which handle, pair and time), so that it can be
re-checked on its own.

What is sampled
---------------
Acceptance rests on samples every ``step`` s of the whole passage: rho* is
refined from them by the zoom of the peak search (a narrow peak between samples
is found, a spike narrower than the sampling could hide), and the smallest gap
is the smallest exact signed distance at the samples. ``certify_contacts`` adds
the exact certificate (:func:`solvers.independent.certificate.certify`), which
proves the absence of contact between the samples too. The chain is solved once
at the samples, for the jumps, the gaps and the scan of the peak search (which
solves it again in its own process with ``workers=2``); the zoom solves it at
its own times.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from formulation.validation import require_integer, require_number, require_positive
from solvers.independent import turnaround_reference as reference
from solvers.independent.certificate import BenchGeometry, CertificateSettings, certify
from solvers.independent.rectangles import (
    RectangleFrames,
    bench_corners,
    bench_frames,
    separating_axis_gap,
    signed_distance,
)
from solvers.independent.speed_peak import peak_search
from solvers.numerics.speed_window import check_step, sample_grid

__all__ = [
    "MIN_ANGLE",
    "Design",
    "DesignCheck",
    "GridPoint",
    "GridResult",
    "Neighbour",
    "PerturbationResult",
    "brute_force_grid",
    "check_design",
    "default_bounds",
    "disc_excursion",
    "no_better_than",
    "passage_window",
    "perturbation_check",
]

MIN_ANGLE = 2.0
"""Smallest entry and exit angle (rad) of a design."""
NEAR_GAP = 0.5
"""Gaps (m) up to this are measured exactly; the pitch-1.7 spirals keep ~0.45 m anyway."""
RATE_MARGIN = 1.0
"""The certificate's rate inflation on the turnaround (as in ``solvers.tasks.clearance``)."""
SCREEN_HANDLES = 30
"""Handles the screen of the grid runs (the head and the 29 behind it)."""
SCREEN_STEP = 0.1
"""Sample step (s) of the screen: a coarser grid gives a smaller, still valid, lower bound."""
JUMP_SPEED = 1e3
"""A handle whose secant speed (m/s at 1 m/s) stays above this at a 1e-9 s spacing jumps."""
_DISC_TOL = 1e-12
"""Relative rounding allowed when the S-curve touches the disc's boundary (entry or exit on it)."""
_FARTHEST = 1e4
"""Gaps (m) beyond which the gap scan stops widening its reach (none at all for <= 2 benches)."""
_GAP_BLOCK = 20
"""Samples per block of the candidate-pair search of the gap scan."""
_FIRST_STAGE = 6
"""Handles of the screen's first stage."""
_FIRST_CHUNK = 40
"""Samples of the screen's first chunk; each further chunk is twice as long."""
_JUMP_FACTOR = 2.0
_JUMP_SLACK = 1.0
"""An interval is a suspected jump when its secant speed exceeds _JUMP_FACTOR times the
larger sampled speed at its ends plus _JUMP_SLACK (m/s): smooth peaks do not do that at
the sampling the scan uses; the bisection then decides."""
_JUMP_RESOLUTION = 1e-9
_MAX_SUSPECTS = 8
_EXACT_CHUNK = 20_000
"""Entries per call of the exact polygon distance in :func:`near_pairs` (bounds the memory)."""
_JUMP_TRACE = 1000
"""Sphere-tracing steps per handle inside a suspected jump: a chain that needs more is
at a fold (measured when every step was the gap's: regular chains at ratios up to 60 needed
under 2,000 steps in all, Newton's included, over a whole passage; those the design admits,
under 25. The curvature bound's steps after the first 20 only lower these counts)."""
_WINDOW_STEPS = 1000
_PROBLEMS = ("shortest", "fastest")


# --------------------------------------------------------------------------- #
# the passage and the disc
# --------------------------------------------------------------------------- #
def passage_window(
    curve: reference.SCurve, link_lengths: np.ndarray, margin: float = 1.0
) -> tuple[float, float]:
    """The whole passage at 1 m/s: from the entry (t = 0) until the tail has left the S-curve.

    The chord of a link is at most the path between its handles, so the tail's
    rear handle trails the head by at least sum(link_lengths) along the path: it
    is still on (or before) the S-curve until t = L + sum(link_lengths). The
    window ends ``margin`` s later, and further ``margin`` s steps later until the
    chain solver puts the rear handle past the exit (u <= -L).

    Raises
    ------
    RuntimeError
        If the chain solver fails at a window end it tries (an irregular chain).
    """
    links = _links(link_lengths)
    margin = require_positive("margin", margin, "s")
    end = curve.length + float(links.sum()) + margin
    for _ in range(_WINDOW_STEPS):
        tail = reference.chain(curve, links, np.array([end]), 1.0)[-1, 0]
        if tail <= -curve.length:
            return 0.0, end
        end += margin
    raise RuntimeError("the tail does not leave the S-curve")  # pragma: no cover


def disc_excursion(curve: reference.SCurve) -> float:
    """The largest distance (m) of the S-curve (both arcs) from the disc's centre, exactly.

    On an arc with centre C and radius r, |C + r e(phi)|^2 = |C|^2 + r^2 +
    2 r |C| cos(phi - angle(C)): largest at phi = angle(C), |C| + r, if the arc
    sweeps that angle; otherwise phi - angle(C) stays inside (0, 2 pi), where the
    cosine has no interior maximum, and the largest distance is at an end point.
    """
    arcs = (
        (curve.centre1, curve.r1, curve.start1, curve.turn1, curve.entry, curve.tangent_point),
        (curve.centre2, curve.r2, curve.start2, curve.turn2, curve.tangent_point, curve.exit),
    )
    return max(_arc_excursion(*arc) for arc in arcs)


def _arc_excursion(centre, r: float, start: float, turn: float, first, last) -> float:
    """Largest |point| on the arc from ``first`` to ``last`` (see :func:`disc_excursion`)."""
    cx, cy = centre
    farthest = math.atan2(cy, cx)
    offset = (farthest - start) % (2 * math.pi) if turn > 0 else (start - farthest) % (2 * math.pi)
    if offset <= abs(turn):
        return math.hypot(cx, cy) + r
    return max(math.hypot(*first), math.hypot(*last))


# --------------------------------------------------------------------------- #
# the design's check
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class Design:
    """Entry angle (rad), exit angle (rad) and arc ratio r1 / r2 of a turnaround."""

    entry_theta: float
    exit_theta: float
    ratio: float

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.entry_theta, self.exit_theta, self.ratio)


@dataclass(frozen=True)
class _Gaps:
    """The sampled gap scan: smallest exact gap, its pair and sample, the first overlap."""

    min_gap: float | None
    pair: tuple[int, int] | None
    index: int | None
    first_contact: int | None


@dataclass(frozen=True)
class Jump:
    """A handle's path parameter jumping by ``size`` (m) near ``time`` (s): a fold of the chain."""

    handle: int
    time: float
    size: float


@dataclass(frozen=True)
class DesignCheck:
    """Everything :func:`check_design` found about one design over the whole passage.

    Attributes
    ----------
    pitch, radius, entry_theta, exit_theta, ratio, limit_ratio, step
        The input (m, m, rad, rad, -, -, s).
    length, r1, r2, turn1, turn2
        The S-curve: its length L (m), radii (m) and signed turning angles (rad).
    max_radius, inside_disc
        :func:`disc_excursion` and whether it is at most the disc's radius.
    window
        :func:`passage_window` (s at 1 m/s); None if the chain failed there.
    regular, irregular_reason
        Whether the chain stayed regular, and why not.
    sampled_ratio
        The largest speed ratio at the samples, all handles (None if the chain
        solver failed there); for an irregular chain the only speed reported.
    peak_ratio, peak_time, peak_handle, tied_handles, finite_difference_ratio
        rho* by :func:`solvers.independent.speed_peak.peak_search` over the window
        and all handles, its moment, handle(s) and the central-difference check
        (None for an irregular chain).
    min_gap, min_gap_pair, min_gap_time
        The smallest exact signed distance (m) of non-adjacent benches at the
        samples, its benches and time (None without non-adjacent benches).
    sampled_contact, first_contact_time
        Whether a sample shows an overlap, and the first such sample (s).
    certificate
        With ``certify_contacts``: the exact certificate's ``contact``,
        ``min_gap_bound`` (m), ``t_lo``/``t_hi``, ``pair`` and ``seconds``.
    seconds
        Wall time of the parts.
    """

    pitch: float
    radius: float
    entry_theta: float
    exit_theta: float
    ratio: float
    limit_ratio: float
    step: float
    length: float
    r1: float
    r2: float
    turn1: float
    turn2: float
    max_radius: float
    inside_disc: bool
    window: tuple[float, float] | None
    regular: bool
    irregular_reason: str | None
    sampled_ratio: float | None
    peak_ratio: float | None
    peak_time: float | None
    peak_handle: int | None
    tied_handles: tuple[int, ...]
    finite_difference_ratio: float | None
    min_gap: float | None
    min_gap_pair: tuple[int, int] | None
    min_gap_time: float | None
    sampled_contact: bool
    first_contact_time: float | None
    certificate: dict | None
    seconds: dict = field(default_factory=dict)

    @property
    def design(self) -> Design:
        return Design(self.entry_theta, self.exit_theta, self.ratio)

    @property
    def contact(self) -> bool:
        """An overlap at a sample, or one proven by the certificate."""
        certified = self.certificate is not None and self.certificate["contact"]
        return self.sampled_contact or certified

    @property
    def feasible(self) -> bool:
        """Admissible except for the speed limit: inside the disc, regular, no contact."""
        return self.inside_disc and self.regular and not self.contact

    @property
    def admissible(self) -> bool:
        """Feasible and rho* <= ``limit_ratio``."""
        return self.feasible and self.peak_ratio is not None and self.peak_ratio <= self.limit_ratio

    @property
    def status(self) -> str:
        """``admissible`` or the first failed condition (outside_disc, irregular, contact, ...)."""
        if not self.inside_disc:
            return "outside_disc"
        if not self.regular:
            return "irregular"
        if self.contact:
            return "contact"
        return "admissible" if self.admissible else "too_fast"

    def as_dict(self) -> dict:
        """Plain JSON values (numbers, strings, booleans, lists, None); derived flags included."""
        found = _plain(dataclasses.asdict(self))
        found.update(
            admissible=self.admissible,
            feasible=self.feasible,
            contact=self.contact,
            status=self.status,
        )
        return found


def check_design(
    pitch: float,
    radius: float,
    entry_theta: float,
    exit_theta: float,
    ratio: float,
    dragon: BenchGeometry,
    limit_ratio: float = 2.0,
    step: float = 0.05,
    certify_contacts: bool = False,
    workers: int = 1,
) -> DesignCheck:
    """Check one design over the whole passage and all handles (module docstring).

    Parameters
    ----------
    pitch, radius, ratio
        Spiral pitch (m), disc radius (m), r1 / r2, each > 0.
    entry_theta, exit_theta
        Polar angles (rad) of the entry p(theta_E) and the exit -p(theta_X), in
        (0, radius / b].
    dragon
        Any value with the fields of ``formulation.dragon.Dragon`` (``n_benches``,
        ``link_lengths``, ``width``, ``hole_offset``).
    limit_ratio
        The largest allowed speed ratio (> 0).
    step
        Sample step (s) of the scans (peak and gaps), > 0.
    certify_contacts
        Also run the exact certificate over the passage (seconds to minutes).
    workers
        1, or 2: the peak search runs in a second process meanwhile the chain,
        the jumps and the gaps are computed (the same result, in about half the
        time on two cores).

    Raises
    ------
    ValueError
        For bad input; the message names the parameter and its range.
    """
    limit_ratio = require_positive("limit_ratio", limit_ratio)
    step = require_positive("step", step, "s")
    ratio = require_positive("ratio", ratio)
    if not isinstance(certify_contacts, bool):
        raise ValueError(f"certify_contacts must be true or false, got {certify_contacts!r}")
    design = (pitch, radius, entry_theta, exit_theta, ratio, dragon, limit_ratio, step)
    if require_integer("workers", workers, 1, 2) == 1:
        return _check(*design, certify_contacts, None)
    with ProcessPoolExecutor(1) as pool:
        return _check(*design, certify_contacts, pool)


def _check(
    pitch, radius, entry_theta, exit_theta, ratio, dragon, limit_ratio, step, certify_contacts, pool
) -> DesignCheck:
    """:func:`check_design` on checked input; the peak search in ``pool`` if one is given."""
    links = _links(dragon.link_lengths)
    seconds: dict = {}
    clock = time.perf_counter()
    curve = reference.construct_s_curve(pitch, radius, ratio, entry_theta, exit_theta)
    excursion = disc_excursion(curve)
    found = dict(_NOT_FOUND)
    peak = None
    try:
        window = passage_window(curve, links)
        found["window"] = window
        if pool is not None:
            peak = pool.submit(_peak, curve, links, window, step)
        times = sample_grid(*window, check_step("step", step, window))
        u, x, y, rate = reference.chain_with_rates(curve, links, times, 1.0)
        speeds = np.abs(rate)  # the scans', the jumps' and the peak search's, taken once
    except RuntimeError as error:
        found["irregular_reason"] = f"the chain solver failed: {error}"
        u = None
    seconds["chain"] = _lap(clock)
    if u is not None:
        found.update(_scan(curve, links, dragon, times, u, x, y, speeds, seconds))
    if found["regular"]:
        clock = time.perf_counter()
        result, seconds["peak"] = (
            _peak(curve, links, window, step, speeds) if peak is None else peak.result()
        )
        seconds["peak_wait"] = _lap(clock)
        found.update(result)
    if certify_contacts and found["regular"]:
        clock = time.perf_counter()
        found["certificate"] = _certificate(curve, links, dragon, found["window"])
        seconds["certificate"] = _lap(clock)
    return DesignCheck(
        pitch=curve.pitch,
        radius=float(radius),
        entry_theta=curve.theta_entry,
        exit_theta=curve.theta_exit,
        ratio=ratio,
        limit_ratio=limit_ratio,
        step=step,
        length=curve.length,
        r1=curve.r1,
        r2=curve.r2,
        turn1=curve.turn1,
        turn2=curve.turn2,
        max_radius=excursion,
        inside_disc=excursion <= radius * (1 + _DISC_TOL),
        seconds=seconds,
        **found,
    )


_NOT_FOUND = {
    "window": None,
    "regular": False,
    "irregular_reason": None,
    "sampled_ratio": None,
    "peak_ratio": None,
    "peak_time": None,
    "peak_handle": None,
    "tied_handles": (),
    "finite_difference_ratio": None,
    "min_gap": None,
    "min_gap_pair": None,
    "min_gap_time": None,
    "sampled_contact": False,
    "first_contact_time": None,
    "certificate": None,
}
"""The fields of :class:`DesignCheck` that the passage's scans fill, before they do."""


def _scan(curve, links, dragon, times, u, x, y, speeds, seconds) -> dict:
    """The sampled gaps and speeds, and regularity (jumps), from one chain solve at the samples."""
    clock = time.perf_counter()
    gaps = _smallest_gap(x, y, dragon)
    seconds["gaps"] = _lap(clock)
    found = {
        "sampled_ratio": float(speeds.max()),
        "min_gap": gaps.min_gap,
        "min_gap_pair": gaps.pair,
        "min_gap_time": None if gaps.index is None else float(times[gaps.index]),
        "sampled_contact": gaps.first_contact is not None,
        "first_contact_time": (
            None if gaps.first_contact is None else float(times[gaps.first_contact])
        ),
    }
    clock = time.perf_counter()
    try:
        jump = find_jump(curve, links, times, u, speeds)
    except RuntimeError as error:
        found["irregular_reason"] = f"the chain solver failed: {error}"
        return found
    finally:
        seconds["jumps"] = _lap(clock)
    found["regular"] = jump is None
    if jump is not None:
        found["irregular_reason"] = (
            f"handle {jump.handle} jumps by {jump.size:.3g} m along the path near "
            f"t = {jump.time:.9g} s: its nearest root folds away, the speed ratio is unbounded"
        )
    return found


def _peak(curve, links, window, step, scanned=None) -> tuple[dict, float]:
    """rho* over the passage and all handles by the independent peak search; its wall time.

    A module-level function of picklable arguments: it may run in a worker process.
    ``scanned``: the |rates| of :func:`_check`'s chain solve at the same samples, when
    the search runs after it in this process (``peak_search``).
    """
    clock = time.perf_counter()
    try:
        peak = peak_search(curve, links, window, step, scanned=scanned)
    except RuntimeError as error:
        failed = {"regular": False, "irregular_reason": f"the peak search failed: {error}"}
        return failed, _lap(clock)
    if not math.isfinite(peak.ratio):
        return {"regular": False, "irregular_reason": "the speed ratio is not finite"}, _lap(clock)
    found = {
        "peak_ratio": peak.ratio,
        "peak_time": peak.time,
        "peak_handle": peak.handle,
        "tied_handles": peak.tied_handles,
        "finite_difference_ratio": peak.finite_difference_ratio,
    }
    return found, _lap(clock)


def _certificate(curve, links, dragon, window) -> dict:
    motion = reference.motion(curve, links, 1.0)
    found = certify(motion, dragon, *window, CertificateSettings(rate_margin=RATE_MARGIN))
    return {
        "contact": found.contact,
        "min_gap_bound": found.min_gap_bound,
        "t_lo": found.t_lo,
        "t_hi": found.t_hi,
        "pair": found.pair,
        "closest": found.closest,
        "seconds": found.seconds,
    }


# --------------------------------------------------------------------------- #
# regularity: jumps of the nearest root
# --------------------------------------------------------------------------- #
def find_jump(curve, links, times, u, rate) -> Jump | None:
    """The first confirmed jump of a handle's path parameter between samples, if any.

    A suspect is an interval whose secant speed is far above the sampled speeds
    at its ends (see ``_JUMP_FACTOR``); it is bisected, keeping the half with the
    larger change of u, down to ``_JUMP_RESOLUTION``. A continuous u (speed at
    most some finite v) changes by at most v * 1e-9 m there; a change above
    :data:`JUMP_SPEED` * 1e-9 m is a jump. The earliest suspects are tried first.
    """
    secant = np.abs(np.diff(u, axis=1)) / np.diff(times)
    ends = np.maximum(np.abs(rate[:, 1:]), np.abs(rate[:, :-1]))
    handle, interval = np.nonzero(secant > _JUMP_FACTOR * ends + _JUMP_SLACK)
    order = np.lexsort((handle, interval))[:_MAX_SUSPECTS]
    for k, j in zip(handle[order], interval[order], strict=True):
        if k == 0:  # the head moves at 1 m/s by definition
            continue
        jump = _bisect_jump(curve, links[:k], int(k), float(times[j]), float(times[j + 1]))
        if jump is not None:
            return jump
    return None


def _bisect_jump(curve, links, handle: int, lo: float, hi: float) -> Jump | None:
    """Bisect a suspected jump of ``handle`` on [lo, hi] (see :func:`find_jump`).

    Keeps the half with the larger change of u; gives up (no jump) as soon as the
    kept half is no longer suspect, i.e. u is seen to vary smoothly there.

    Raises
    ------
    RuntimeError
        If the chain solver fails inside: near a fold the nearest root becomes a
        double root, at which the tracing stalls (the message says where).
    """

    def state(t: float) -> tuple[float, float]:
        try:
            u, _, _, rate = reference.chain_with_rates(
                curve, links, np.array([t]), 1.0, max_trace=_JUMP_TRACE
            )
        except RuntimeError as error:
            raise RuntimeError(
                f"{error}, for handle {handle} at t = {t:.9g} s inside a suspected jump"
            ) from error
        return float(u[handle, 0]), abs(float(rate[handle, 0]))

    (u_lo, v_lo), (u_hi, v_hi) = state(lo), state(hi)
    while hi - lo > _JUMP_RESOLUTION:
        if abs(u_hi - u_lo) <= (_JUMP_FACTOR * max(v_lo, v_hi) + _JUMP_SLACK) * (hi - lo):
            return None
        mid = 0.5 * (lo + hi)
        u_mid, v_mid = state(mid)
        if abs(u_mid - u_lo) >= abs(u_hi - u_mid):
            hi, u_hi, v_hi = mid, u_mid, v_mid
        else:
            lo, u_lo, v_lo = mid, u_mid, v_mid
    size = abs(u_hi - u_lo)
    return Jump(handle, 0.5 * (lo + hi), size) if size > JUMP_SPEED * (hi - lo) else None


# --------------------------------------------------------------------------- #
# gaps between benches at the samples
# --------------------------------------------------------------------------- #
def _smallest_gap(x: np.ndarray, y: np.ndarray, dragon: BenchGeometry) -> _Gaps:
    """:func:`_sampled_gaps` within :data:`NEAR_GAP`, widened 4 times over until a pair shows."""
    near = NEAR_GAP
    gaps = _sampled_gaps(x, y, dragon, near)
    while gaps.min_gap is None and x.shape[0] > 3 and near < _FARTHEST:
        near *= 4
        gaps = _sampled_gaps(x, y, dragon, near)
    return gaps


def nearest_pair(
    x: np.ndarray, y: np.ndarray, dragon: BenchGeometry, near: float = NEAR_GAP
) -> tuple[tuple[int, int], int, float] | None:
    """((i, j), sample, gap): the non-adjacent pair with the smallest exact gap over the samples.

    Handle positions ``x``, ``y`` of shape (handles, samples); None if no pair
    comes within ``near`` (m). Overlapping pairs have negative gaps.
    """
    gaps = _sampled_gaps(np.asarray(x, float), np.asarray(y, float), dragon, near)
    if gaps.min_gap is None:
        return None
    return gaps.pair, gaps.index, gaps.min_gap


def near_pairs(
    x: np.ndarray, y: np.ndarray, dragon: BenchGeometry, near: float = NEAR_GAP, most: int = 8
) -> list[tuple[tuple[int, int], int, float]]:
    """Every non-adjacent pair within ``near`` (m) at some sample: ((i, j), sample, gap).

    Each pair at its sample of smallest exact gap, nearest first, at most
    ``most``. Exact: a sample where a pair is within ``near`` has a
    separating-axis value s (a lower bound of the gap) within ``near`` too, so it
    is among the entries; each pair's exact gap at its entry of smallest s bounds
    its minimum from above, and only the entries whose s is below that bound can
    hold a smaller gap, so only they are computed exactly.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    entries = _entries(x, y, dragon, near, exact=True)
    if entries is None:
        return []
    s, a, b, t = entries
    order = np.lexsort((s, b, a))  # by pair, then by s
    s, a, b, t = s[order], a[order], b[order], t[order]
    first = np.ones(a.size, dtype=bool)
    first[1:] = (a[1:] != a[:-1]) | (b[1:] != b[:-1])
    pair_of = np.cumsum(first) - 1  # each entry's pair, numbered in order
    bound = _exact_gaps(x, y, dragon, a[first], b[first], t[first])
    gap, sample = bound.copy(), t[first].copy()
    rest = np.flatnonzero(~first & (s < bound[pair_of]))
    for k in range(0, rest.size, _EXACT_CHUNK):
        chunk = rest[k : k + _EXACT_CHUNK]
        exact = _exact_gaps(x, y, dragon, a[chunk], b[chunk], t[chunk])
        for entry, value in zip(chunk.tolist(), exact.tolist(), strict=True):
            if value < gap[pair_of[entry]]:
                gap[pair_of[entry]], sample[pair_of[entry]] = value, t[entry]
    found = sorted(
        (float(g), (int(i), int(j)), int(k))
        for g, i, j, k in zip(gap, a[first], b[first], sample, strict=True)
    )
    return [(pair, k, g) for g, pair, k in found if g <= near][:most]


def _entries(x, y, dragon, near: float, exact: bool) -> tuple[np.ndarray, ...] | None:
    """(s, bench a, bench b, sample) of every entry whose separating-axis value is <= ``near``.

    None if there is none. With ``exact`` False the scan stops at the first
    block of samples that has an overlap (s <= 0).
    """
    frames = bench_frames(x, y, dragon)
    half_u = frames.half_u.max(axis=1)
    half_diagonal = np.hypot(half_u, 0.5 * dragon.width)
    kept: list[tuple[np.ndarray, ...]] = []
    for lo in range(0, x.shape[1], _GAP_BLOCK):
        columns = slice(lo, min(lo + _GAP_BLOCK, x.shape[1]))
        cx, cy, ux, uy = (part[:, columns] for part in (frames.cx, frames.cy, frames.ux, frames.uy))
        i, j, t = _block_candidates(cx, cy, half_diagonal, near)
        if i.size == 0:
            continue
        s = separating_axis_gap(
            _frames(cx, cy, ux, uy, half_u, dragon.width, i, t),
            _frames(cx, cy, ux, uy, half_u, dragon.width, j, t),
        )
        keep = s <= near
        kept.append((s[keep], i[keep], j[keep], t[keep] + lo))
        if not exact and np.any(s <= 0):
            break
    if not kept:
        return None
    entries = tuple(np.concatenate(part) for part in zip(*kept, strict=True))
    return entries if entries[0].size else None


def _sampled_gaps(
    x: np.ndarray, y: np.ndarray, dragon: BenchGeometry, near: float, exact: bool = True
) -> _Gaps:
    """Smallest exact gap of non-adjacent benches over the samples (columns of x, y).

    Only (pair, sample) entries whose circle bound is at most ``near`` are
    examined (:func:`_block_candidates`), so the result is exact if it is at most
    ``near``, and None if no pair comes that close. On them the separating-axis
    value s decides overlap (s <= 0, then the signed distance is s), and bounds
    the signed distance from below otherwise: the exact signed distance is
    computed in increasing order of s until s exceeds the smallest one found.
    With ``exact`` False only the first overlap is looked for (and the scan stops
    at the first block of samples that has one).
    """
    entries = _entries(x, y, dragon, near, exact)
    if entries is None:
        return _Gaps(None, None, None, None)
    s, a, b, t = entries
    if np.any(s <= 0):  # overlaps: the deepest is the smallest signed distance, exactly
        j = int(np.argmin(s))
        return _Gaps(float(s[j]), (int(a[j]), int(b[j])), int(t[j]), int(t[s <= 0].min()))
    if not exact:
        return _Gaps(None, None, None, None)
    best, where = _smallest_exact(x, y, dragon, s, a, b, t)
    if best > near:
        return _Gaps(None, None, None, None)
    return _Gaps(best, (int(a[where]), int(b[where])), int(t[where]), None)


def _smallest_exact(x, y, dragon, s, a, b, t) -> tuple[float, int]:
    """The smallest exact gap of the entries, each with a lower bound ``s`` > 0, and its index.

    The 64 smallest bounds first; then every entry whose bound is below the
    smallest exact gap so far, until none is left: the others cannot be smaller.
    """
    done = np.zeros(s.size, dtype=bool)
    chosen = np.argpartition(s, min(63, s.size - 1))[:64]
    best, where = math.inf, -1
    while chosen.size:
        done[chosen] = True
        exact = _exact_gaps(x, y, dragon, a[chosen], b[chosen], t[chosen])
        j = int(np.argmin(exact))
        if exact[j] < best:
            best, where = float(exact[j]), int(chosen[j])
        chosen = np.flatnonzero((s < best) & ~done)
    return best, where


def _block_candidates(cx, cy, half_diagonal, near: float) -> tuple[np.ndarray, ...]:
    """Every (bench i, bench j >= i + 2, sample) of a block whose circle bound is <= ``near``.

    ``cx``, ``cy``: bench centres, (n_benches, samples of the block). Why nothing
    is missed: every point of bench i lies within its half diagonal rho_i of its
    centre c_i (the holes sit symmetrically, so c_i is the midpoint of its
    handles), hence their signed distance is at least |c_i - c_j| - rho_i - rho_j
    (the circle bound), and a pair within ``near`` at a sample t has
    |c_i(t) - c_j(t)| <= rho_i + rho_j + near. With D_i the largest distance of c_i
    at the block's samples from c_i at its middle sample m, the triangle
    inequality gives |c_i(m) - c_j(m)| <= |c_i(t) - c_j(t)| + D_i + D_j <=
    rho_i + rho_j + near + D_i + D_j. The k-d tree returns every pair of centres
    at m within the largest of these bounds, the per-pair bound at m selects the
    block's pairs, and the circle bound at each sample the entries. (The first
    two tests are widened by a relative 1e-9 against rounding; the last decides.)
    """
    mid = cx.shape[1] // 2
    # distances as sqrt(dx^2 + dy^2), compared squared where a bound is widened anyway:
    # np.hypot is several times slower and guards an overflow that metres cannot reach
    dx, dy = cx - cx[:, mid : mid + 1], cy - cy[:, mid : mid + 1]
    reach = half_diagonal + np.sqrt((dx * dx + dy * dy).max(axis=1))
    centres = np.column_stack([cx[:, mid], cy[:, mid]])
    widen = 1 + 1e-9
    pairs = cKDTree(centres).query_pairs((2 * reach.max() + near) * widen, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]  # i < j
    dx, dy = cx[i, mid] - cx[j, mid], cy[i, mid] - cy[j, mid]
    bound = (reach[i] + reach[j] + near) * widen
    keep = (j >= i + 2) & (dx * dx + dy * dy <= bound * bound)
    i, j = i[keep], j[keep]
    dx, dy = cx[i] - cx[j], cy[i] - cy[j]
    circle = np.sqrt(dx * dx + dy * dy) - (half_diagonal[i] + half_diagonal[j])[:, None]
    pair, t = np.nonzero(circle <= near)
    return i[pair], j[pair], t


def _frames(cx, cy, ux, uy, half_u, width, bench, t) -> RectangleFrames:
    """The rectangles of benches ``bench`` at block samples ``t`` (axes e and n = J e)."""
    ex, ey = ux[bench, t], uy[bench, t]
    return RectangleFrames(
        cx=cx[bench, t], cy=cy[bench, t], ux=ex, uy=ey, vx=-ey, vy=ex,
        half_u=half_u[bench], half_v=np.full(bench.shape, 0.5 * width),
    )  # fmt: skip


def _exact_gaps(x, y, dragon, a, b, t) -> np.ndarray:
    """Exact signed distances of benches a and b at samples t (1-D index arrays)."""

    def corners(bench: np.ndarray) -> np.ndarray:
        hx = np.stack([x[bench, t], x[bench + 1, t]])
        hy = np.stack([y[bench, t], y[bench + 1, t]])
        return bench_corners(hx, hy, dragon)[0]

    return signed_distance(corners(a), corners(b)).distance


# --------------------------------------------------------------------------- #
# the screen: lower bounds from the first handles
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class _Screen:
    """What the screen proved: ``passed`` (bound complete) or the violation it found.

    ``evidence`` says where, so that a rejection can be re-checked on its own:
    ``{"kind": "speed", "handle": k, "times": [t]}`` (the rigid-bench speed of
    handle k at t), ``{"kind": "secant", "handle": k, "times": [t1, t2]}``
    (|u_k(t2) - u_k(t1)| / (t2 - t1)), ``{"kind": "contact", "pair": [i, j],
    "time": t}`` (the separating-axis value, = signed distance, <= 0 at t) or
    ``{"kind": "chain_failure", "times": [first, last]}`` (the chain solver failed
    on the samples of that chunk).
    """

    status: str
    bound: float
    evidence: dict | None = None


def _screen(
    curve: reference.SCurve,
    dragon: BenchGeometry,
    threshold: float,
    strict: bool,
    step: float,
    n_handles: int,
) -> _Screen:
    """Scan the first ``n_handles`` handles from the entry until they have left the S-curve.

    Stops at the first violation (module docstring): ``irregular`` (the chain
    solver failed), ``contact`` (an overlap of screened benches), or ``above``
    (a speed lower bound above ``threshold``, or at it unless ``strict``).
    ``bound`` is the largest lower bound of rho* seen, ``evidence`` where. The
    first :data:`_FIRST_STAGE` handles are scanned first: most violations are
    theirs (the head's bench on the arcs), and they cost a fraction of the rest.
    """
    found = _Screen("passed", 0.0)
    for count in sorted({min(_FIRST_STAGE, n_handles), n_handles}):
        stage = _screen_handles(curve, dragon, threshold, strict, step, count)
        if stage.status != "passed":
            return stage
        found = max(found, stage, key=lambda item: item.bound)
    return found


def _screen_handles(curve, dragon, threshold, strict, step, n_handles) -> _Screen:
    """One stage of :func:`_screen`: the first ``n_handles`` handles, in growing chunks of time."""
    links = _links(dragon.link_lengths)[: n_handles - 1]
    times = sample_grid(0.0, curve.length + float(links.sum()) + 1.0, step)
    best = _Screen("passed", 0.0)
    previous, lo, size = None, 0, _FIRST_CHUNK
    while lo < times.size:
        chunk = times[lo : lo + size]
        try:
            u, x, y, rate = reference.chain_with_rates(curve, links, chunk, 1.0)
        except RuntimeError:
            failure = {"kind": "chain_failure", "times": [float(chunk[0]), float(chunk[-1])]}
            return _Screen("irregular", best.bound, failure)
        found = _speed_bound(chunk, u, rate, previous)
        if found.bound > best.bound:
            best = found
        gaps = _sampled_gaps(x, y, dragon, 0.0, exact=False) if x.shape[0] > 3 else None
        if gaps is not None and gaps.first_contact is not None:
            contact = {"kind": "contact", "pair": list(gaps.pair), "time": float(chunk[gaps.index])}
            return _Screen("contact", best.bound, contact)
        if best.bound > threshold or (not strict and best.bound >= threshold):
            return _Screen("above", best.bound, best.evidence)
        previous = (chunk[-1], u[:, -1])
        lo, size = lo + size, 2 * size
    return _Screen("passed", best.bound, best.evidence)


def _speed_bound(times, u, rate, previous) -> _Screen:
    """Largest sampled speed and secant speed (both lower bounds of rho*, module docstring).

    ``previous`` is the last sample (time, u) of the chunk before, for the secant
    across the chunks' boundary.
    """
    speeds = np.abs(rate)
    k, j = np.unravel_index(np.argmax(speeds), speeds.shape)
    best = _Screen("passed", float(speeds[k, j]), _speed_evidence("speed", k, times[j]))
    if previous is not None:
        times = np.concatenate([[previous[0]], times])
        u = np.column_stack([previous[1], u])
    if times.size > 1:
        secant = np.abs(np.diff(u, axis=1)) / np.diff(times)
        k, j = np.unravel_index(np.argmax(secant), secant.shape)
        if secant[k, j] > best.bound:
            evidence = _speed_evidence("secant", k, times[j], times[j + 1])
            best = _Screen("passed", float(secant[k, j]), evidence)
    return best


def _speed_evidence(kind: str, handle, *times) -> dict:
    return {"kind": kind, "handle": int(handle), "times": [float(t) for t in times]}


# --------------------------------------------------------------------------- #
# the brute-force grid
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class GridPoint:
    """One design of the grid and what was found about it.

    ``rho`` is rho* (``rho_kind == "value"``, from a full check), a lower bound of
    it (``"lower_bound"``, from the screen) or None (not needed). ``status`` is
    ``admissible``; a failed full check (``outside_disc``, ``irregular``,
    ``contact``, ``too_fast``); a rejection by the screen (``screen_irregular``,
    ``screen_contact``, ``screen_too_fast`` for "shortest": a speed lower bound
    above the limit; ``not_better`` for "fastest": a lower bound at or above the
    best rho* then known); or ``not_evaluated`` ("shortest": not shorter than the
    best admissible design). ``evidence`` tells where the screen found its
    violation (see :class:`_Screen`), for a re-check of the rejection alone.
    """

    entry_theta: float
    exit_theta: float
    ratio: float
    length: float
    rho: float | None
    rho_kind: str | None
    status: str
    level: int
    evidence: dict | None = None

    @property
    def design(self) -> Design:
        return Design(self.entry_theta, self.exit_theta, self.ratio)


@dataclass(frozen=True)
class GridResult:
    """The brute-force grid's points, its best design and the full check of that design.

    ``best`` is the best admissible point ("fastest": feasible) of all levels:
    every point that could have beaten it was rejected by a proven violation or
    a full check (the pruning of :func:`brute_force_grid`). ``seconds`` is the
    wall time; ``n_full_checks`` and ``n_screens`` count the evaluations.
    """

    problem: str
    limit_ratio: float
    bounds: tuple[tuple[float, float], ...]
    points: tuple[GridPoint, ...]
    best: GridPoint | None
    best_check: DesignCheck | None
    n_full_checks: int
    n_screens: int
    seconds: float

    def objective(self, point: GridPoint) -> float | None:
        """L for "shortest", rho* for "fastest" (None if unknown)."""
        return point.length if self.problem == "shortest" else point.rho

    def as_dict(self) -> dict:
        found = _plain(dataclasses.asdict(self))
        found["best_check"] = None if self.best_check is None else self.best_check.as_dict()
        return found


def default_bounds(
    pitch: float, radius: float, ratio: tuple[float, float] = (0.25, 4.0)
) -> tuple[tuple[float, float], ...]:
    """theta_E and theta_X in [MIN_ANGLE, radius / b], the ratio in ``ratio`` (lo, hi)."""
    b = require_positive("pitch", pitch, "m") / (2 * math.pi)
    top = require_positive("radius", radius, "m") / b
    if top < MIN_ANGLE:
        raise ValueError(
            f"radius must be >= {MIN_ANGLE} * pitch / (2 pi) = {MIN_ANGLE * b} m, got {radius!r}"
        )
    lo, hi = _pair("ratio", ratio)
    lo = require_number("ratio lower bound", lo, 0.0)
    return ((MIN_ANGLE, top), (MIN_ANGLE, top), (lo, require_number("ratio upper bound", hi, lo)))


def _pair(name: str, value) -> tuple:
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (lo, hi), got {value!r}") from None
    return lo, hi


def brute_force_grid(
    pitch: float,
    radius: float,
    dragon: BenchGeometry,
    limit_ratio: float = 2.0,
    problem: str = "shortest",
    bounds: Sequence[Sequence[float]] | None = None,
    coarse: Sequence[int] = (7, 7, 5),
    refine: int = 5,
    levels: int = 5,
    step: float = 0.05,
    screen_step: float = SCREEN_STEP,
    screen_handles: int = SCREEN_HANDLES,
    workers: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> GridResult:
    """The best admissible design on a coarse grid refined around its best cell.

    Parameters
    ----------
    pitch, radius, dragon, limit_ratio
        As for :func:`check_design`.
    problem
        ``"shortest"``: minimise L subject to admissible. ``"fastest"``: minimise
        rho* subject to feasible (admissible but for the limit).
    bounds
        ((theta_E lo, hi), (theta_X lo, hi), (ratio lo, hi)); default
        :func:`default_bounds`. Angles within [MIN_ANGLE, radius / b], ratios > 0.
    coarse
        Points per variable of the coarse grid (angles evenly, the ratio evenly in
        its logarithm), each >= 2.
    refine, levels
        Each of ``levels`` refinements lays ``refine`` points per variable over
        +-1 spacing of the previous level around the best point (spacing
        2 / (refine - 1) of the previous one). The admissible set's edge (rho* =
        the limit) is a thin oblique valley in the three variables: on the
        contest's dragon two levels leave L 2.5 % above what five find.
    step, screen_step, screen_handles
        Sample step (s) of the full checks, and step and handle count of the screen.
    workers
        Processes that run the screens (default: 2, or 1 on a single core); the
        result does not depend on it. With more than one, ``dragon`` must pickle.
    progress
        Called as ``progress(done, total)`` after every point (total: the most
        points the grid can have).

    Notes
    -----
    "shortest" takes the points in increasing L: each is screened against the
    limit and, if it passes, checked in full; the first admissible one is the
    best, and no longer point is evaluated. "fastest" checks in full the point
    with the largest smaller radius first, screens every other point against the
    best rho* known (a point that cannot beat it is left), and checks in full
    the survivors in increasing order of their screened bound while that bound
    is below the best rho*.
    """
    clock = time.perf_counter()
    if problem not in _PROBLEMS:
        raise ValueError(f"problem must be one of {_PROBLEMS}, got {problem!r}")
    limit_ratio = require_positive("limit_ratio", limit_ratio)
    bounds = _check_bounds(pitch, radius, bounds)
    coarse = _check_counts(coarse)
    refine = require_integer("refine", refine, 2)
    levels = require_integer("levels", levels, 0)
    screen_handles = min(require_integer("screen_handles", screen_handles, 2), _n_handles(dragon))
    step = require_positive("step", step, "s")
    screen_step = require_positive("screen_step", screen_step, "s")
    workers = min(2, os.cpu_count() or 1) if workers is None else workers
    workers = require_integer("workers", workers, 1)
    settings = _GridSettings(
        pitch, radius, dragon, limit_ratio, problem, step, screen_step, screen_handles
    )
    with ProcessPoolExecutor(workers) if workers > 1 else contextlib.nullcontext() as pool:
        search = _Search(settings, pool, workers, progress)
        _levels(search, bounds, coarse, refine, levels)
    if progress is not None:
        progress(search.total, search.total)
    return GridResult(
        problem=problem,
        limit_ratio=limit_ratio,
        bounds=bounds,
        points=tuple(search.points.values()),
        best=search.best,
        best_check=search.best_check,
        n_full_checks=search.n_full,
        n_screens=search.n_screens,
        seconds=time.perf_counter() - clock,
    )


def _levels(search: _Search, bounds, coarse, refine: int, levels: int) -> None:
    """The coarse grid, then ``levels`` refinements around the best point so far."""
    search.total = math.prod(coarse) + levels * refine**3
    axes = [
        _axis(lo, hi, n, log=(i == 2))
        for i, ((lo, hi), n) in enumerate(zip(bounds, coarse, strict=True))
    ]
    spacing = [_spacing(axis, log=(i == 2)) for i, axis in enumerate(axes)]
    search.run(axes, level=0)
    for level in range(1, levels + 1):
        if search.best is None:
            break
        centre = search.best.design.as_tuple()
        axes = [
            _local_axis(centre[i], spacing[i], bounds[i], refine, log=(i == 2)) for i in range(3)
        ]
        spacing = [h * 2 / (refine - 1) for h in spacing]
        search.run(axes, level=level)


def no_better_than(grid: GridResult, value: float, tolerance: float = 1e-6) -> bool:
    """True if no admissible grid point beats ``value`` (an optimum found elsewhere) by > tolerance.

    The objective is L (m) for "shortest" and rho* for "fastest". Since
    ``grid.best`` is the best admissible point of the grid (see
    :class:`GridResult`), this is ``best >= value - tolerance``.
    """
    value = require_number("value", value)
    tolerance = require_number("tolerance", tolerance, 0.0, low_open=False)
    if grid.best is None:
        return True
    return grid.objective(grid.best) >= value - tolerance


@dataclass(frozen=True)
class _GridSettings:
    """What every evaluation of a grid needs (picklable, for the worker processes)."""

    pitch: float
    radius: float
    dragon: BenchGeometry
    limit_ratio: float
    problem: str
    step: float
    screen_step: float
    screen_handles: int


def _screen_task(task: tuple) -> _Screen:
    """:func:`_screen` of ``(settings, curve, threshold, strict)``, for a worker process."""
    settings, curve, threshold, strict = task
    return _screen(
        curve,
        settings.dragon,
        threshold,
        strict,
        settings.screen_step,
        settings.screen_handles,
    )


class _Search:
    """The state of :func:`brute_force_grid`: points so far, the incumbent, the counters.

    With a process ``pool`` the screens of a batch of points run in parallel;
    their results are used in the same order as without one, so the points,
    their statuses and the best design are the same (only some screens of
    points that then need none are spent).
    """

    def __init__(self, settings: _GridSettings, pool, workers: int, progress) -> None:
        self.settings, self.pool, self.progress = settings, pool, progress
        self.batch = 1 if pool is None else 4 * workers
        self.points: dict[tuple[float, float, float], GridPoint] = {}
        self.best: GridPoint | None = None
        self.best_check: DesignCheck | None = None
        self.n_full = self.n_screens = self.done = self.total = 0

    def run(self, axes, level: int) -> None:
        designs = [
            (float(e), float(x), float(k)) for e in axes[0] for x in axes[1] for k in axes[2]
        ]
        fresh = [d for d in dict.fromkeys(designs) if d not in self.points]
        pitch, radius = self.settings.pitch, self.settings.radius
        curves = {d: reference.construct_s_curve(pitch, radius, d[2], *d[:2]) for d in fresh}
        if self.settings.problem == "shortest":
            self._shortest(curves, level)
        else:
            self._fastest(curves, level)

    # the two problems ------------------------------------------------------
    def _shortest(self, curves: dict, level: int) -> None:
        order = sorted(curves, key=lambda d: curves[d].length)
        while order:
            batch = []
            while order and len(batch) < self.batch:
                design = order.pop(0)
                if self._longer(curves[design]):
                    self._record(design, curves[design], "not_evaluated", level)
                elif not self._inside(curves[design]):
                    self._record(design, curves[design], "outside_disc", level)
                else:
                    batch.append(design)
            limit = self.settings.limit_ratio
            screens = self._screens([curves[d] for d in batch], limit, strict=True)
            for design, screen in zip(batch, screens, strict=True):
                if self._longer(curves[design]):  # the best was found earlier in the batch
                    self._record(design, curves[design], "not_evaluated", level)
                elif screen.status == "passed":
                    self._full(design, curves[design], level)
                else:
                    self._rejected(design, curves[design], screen, _SCREEN[screen.status], level)

    def _fastest(self, curves: dict, level: int) -> None:
        inside = []
        for design, curve in curves.items():
            if self._inside(curve):
                inside.append(design)
            else:
                self._record(design, curve, "outside_disc", level)
        if self.best is None:  # a first incumbent: the widest arcs are the likeliest slow ones
            for design in sorted(inside, key=lambda d: -min(curves[d].r1, curves[d].r2)):
                inside.remove(design)
                if self._full(design, curves[design], level).feasible:
                    break
        screens = self._screens([curves[d] for d in inside], self._incumbent(), strict=False)
        survivors = []
        for design, screen in zip(inside, screens, strict=True):
            if screen.status == "passed":
                survivors.append((screen.bound, design, screen))
            else:
                status = "not_better" if screen.status == "above" else _SCREEN[screen.status]
                self._rejected(design, curves[design], screen, status, level)
        for bound, design, screen in sorted(survivors, key=lambda item: item[:2]):
            if bound >= self._incumbent():
                self._rejected(design, curves[design], screen, "not_better", level)
            else:
                self._full(design, curves[design], level)

    # pieces -------------------------------------------------------------------
    def _incumbent(self) -> float:
        return math.inf if self.best is None else self.best.rho

    def _inside(self, curve) -> bool:
        return disc_excursion(curve) <= self.settings.radius * (1 + _DISC_TOL)

    def _longer(self, curve) -> bool:
        return self.best is not None and curve.length >= self.best.length

    def _screens(self, curves: list, threshold: float, strict: bool) -> list[_Screen]:
        self.n_screens += len(curves)
        tasks = [(self.settings, curve, threshold, strict) for curve in curves]
        if self.pool is None or len(tasks) < 2:
            return [_screen_task(task) for task in tasks]
        return list(self.pool.map(_screen_task, tasks))

    def _full(self, design, curve, level: int) -> DesignCheck:
        self.n_full += 1
        entry, exit_, ratio = design
        settings = self.settings
        found = _check(
            settings.pitch,
            settings.radius,
            entry,
            exit_,
            ratio,
            settings.dragon,
            settings.limit_ratio,
            settings.step,
            False,
            self.pool,
        )
        problem = settings.problem
        good = _good(problem, found)
        status = found.status if problem == "shortest" or not good else "admissible"
        rho = found.peak_ratio
        point = self._record(design, curve, status, level, rho, None if rho is None else "value")
        if good and (self.best is None or self._better(point, self.best)):
            self.best, self.best_check = point, found
        return found

    def _better(self, point: GridPoint, than: GridPoint) -> bool:
        if self.settings.problem == "shortest":
            return point.length < than.length
        return point.rho < than.rho

    def _rejected(self, design, curve, screen: _Screen, status: str, level: int) -> None:
        self._record(design, curve, status, level, screen.bound, "lower_bound", screen.evidence)

    def _record(
        self, design, curve, status, level, rho=None, kind=None, evidence=None
    ) -> GridPoint:
        point = GridPoint(*design, curve.length, rho, kind, status, level, evidence)
        self.points[design] = point
        self.done += 1
        if self.progress is not None:
            self.progress(self.done, self.total)
        return point


_SCREEN = {"irregular": "screen_irregular", "contact": "screen_contact", "above": "screen_too_fast"}


def _check_bounds(pitch, radius, bounds) -> tuple[tuple[float, float], ...]:
    """Bounds as three (lo, hi) pairs inside the allowed ranges, or a ValueError naming them."""
    default = default_bounds(pitch, radius)
    if bounds is None:
        return default
    try:
        pairs = list(bounds)
    except TypeError:
        pairs = []
    if len(pairs) != 3:
        raise ValueError(
            f"bounds must be three (lo, hi) pairs (entry_theta, exit_theta, ratio), got {bounds!r}"
        )
    top = default[0][1]
    checked = []
    for name, value in zip(("entry_theta", "exit_theta", "ratio"), pairs, strict=True):
        lo, hi = _pair(f"{name} bounds", value)
        low, high = (0.0, math.inf) if name == "ratio" else (MIN_ANGLE, top)
        lo = require_number(f"{name} lower bound", lo, low, high, low_open=name == "ratio")
        hi = require_number(f"{name} upper bound", hi, lo, high, low_open=False)
        checked.append((lo, hi))
    return tuple(checked)


def _check_counts(coarse) -> tuple[int, int, int]:
    try:
        counts = tuple(coarse)
    except TypeError:
        counts = (coarse,) * 3
    if len(counts) != 3:
        raise ValueError(f"coarse must be three integers >= 2, got {coarse!r}")
    return tuple(require_integer("coarse", n, 2) for n in counts)


def _axis(lo: float, hi: float, n: int, log: bool) -> np.ndarray:
    if log:
        return np.exp(np.linspace(math.log(lo), math.log(hi), n))
    return np.linspace(lo, hi, n)


def _spacing(axis: np.ndarray, log: bool) -> float:
    values = np.log(axis) if log else axis
    return float(values[1] - values[0]) if values.size > 1 else 0.0


def _local_axis(centre: float, spacing: float, bound, n: int, log: bool) -> np.ndarray:
    """``n`` points over +-``spacing`` around ``centre`` (the ratio: in log), within ``bound``."""
    lo, hi = bound
    if log:
        values = np.exp(math.log(centre) + spacing * np.linspace(-1, 1, n))
    else:
        values = centre + spacing * np.linspace(-1, 1, n)
    return np.unique(np.append(np.clip(values, lo, hi), centre))  # the best point exactly


# --------------------------------------------------------------------------- #
# perturbations
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class Neighbour:
    """One perturbed design: which variable, by how much, and how it compares.

    ``status``: ``worse`` (admissible or not, not better), ``inadmissible``
    (not admissible, and not shown worse first; ``reason`` says why), ``better``
    (admissible and better: the design is not locally optimal) or
    ``out_of_bounds``. ``objective`` is L or rho* (a lower bound of rho* if only
    screened), None if unknown.
    """

    variable: str
    delta: float
    design: Design
    status: str
    objective: float | None
    reason: str | None


@dataclass(frozen=True)
class PerturbationResult:
    """:func:`perturbation_check`: the design's own check and its neighbours."""

    problem: str
    base: DesignCheck
    neighbours: tuple[Neighbour, ...]

    @property
    def locally_optimal(self) -> bool:
        """No neighbour is admissible and better."""
        return all(n.status != "better" for n in self.neighbours)

    def as_dict(self) -> dict:
        return {
            "problem": self.problem,
            "base": self.base.as_dict(),
            "neighbours": [_plain(dataclasses.asdict(n)) for n in self.neighbours],
            "locally_optimal": self.locally_optimal,
        }


def perturbation_check(
    pitch: float,
    radius: float,
    dragon: BenchGeometry,
    design: Design | Sequence[float],
    problem: str = "shortest",
    limit_ratio: float = 2.0,
    steps: Sequence[float] = (1e-3, 1e-2),
    bounds: Sequence[Sequence[float]] | None = None,
    step: float = 0.05,
) -> PerturbationResult:
    """Move each design variable by +-each of ``steps``: is every neighbour worse or inadmissible?

    The objective is L for "shortest" and rho* for "fastest" (admissible then
    means feasible, as in :func:`brute_force_grid`). A neighbour that is not
    better is ``worse`` without a full check when that is clear cheaply (a longer
    curve; a screened speed bound at or above rho*).
    """
    if problem not in _PROBLEMS:
        raise ValueError(f"problem must be one of {_PROBLEMS}, got {problem!r}")
    centre = Design(*(design.as_tuple() if isinstance(design, Design) else tuple(design)))
    bounds = _check_bounds(pitch, radius, bounds)
    steps = [require_positive("steps", s) for s in steps]
    if not steps:
        raise ValueError("steps must be a non-empty list of numbers > 0, got []")
    base = check_design(pitch, radius, *centre.as_tuple(), dragon, limit_ratio, step)
    if not _good(problem, base):
        raise ValueError(f"design must be admissible, got status {base.status!r} for {centre}")
    neighbours = []
    for index, name in enumerate(("entry_theta", "exit_theta", "ratio")):
        for delta in (s * sign for s in steps for sign in (1.0, -1.0)):
            values = list(centre.as_tuple())
            values[index] += delta
            neighbours.append(
                _neighbour(pitch, radius, dragon, problem, base, name, delta, values, bounds, step)
            )
    return PerturbationResult(problem, base, tuple(neighbours))


def _neighbour(
    pitch, radius, dragon, problem, base, name, delta, values, bounds, step
) -> Neighbour:
    moved = Design(*values)
    if any(not lo <= v <= hi for v, (lo, hi) in zip(values, bounds, strict=True)):
        return Neighbour(name, delta, moved, "out_of_bounds", None, None)
    curve = reference.construct_s_curve(pitch, radius, values[2], values[0], values[1])
    if problem == "shortest" and curve.length >= base.length:
        return Neighbour(name, delta, moved, "worse", curve.length, None)
    if problem == "fastest":
        screen = _screen(curve, dragon, base.peak_ratio, False, SCREEN_STEP, SCREEN_HANDLES)
        if screen.status == "above":
            return Neighbour(name, delta, moved, "worse", screen.bound, "screened speed bound")
        if screen.status != "passed":
            return Neighbour(name, delta, moved, "inadmissible", None, _SCREEN[screen.status])
    found = check_design(pitch, radius, *values[:2], values[2], dragon, base.limit_ratio, step)
    objective = _objective(problem, found)
    if not _good(problem, found):
        return Neighbour(name, delta, moved, "inadmissible", objective, found.status)
    better = objective < _objective(problem, base)
    return Neighbour(name, delta, moved, "better" if better else "worse", objective, None)


def _good(problem: str, check: DesignCheck) -> bool:
    """Admissible ("shortest") or feasible ("fastest", where the limit is the objective)."""
    return check.admissible if problem == "shortest" else check.feasible


def _objective(problem: str, check: DesignCheck) -> float | None:
    return check.length if problem == "shortest" else check.peak_ratio


# --------------------------------------------------------------------------- #
# helpers
# --------------------------------------------------------------------------- #
def _n_handles(dragon: BenchGeometry) -> int:
    """Number of handles of the dragon (one more than its links)."""
    return int(np.asarray(dragon.link_lengths).size) + 1


def _links(link_lengths) -> np.ndarray:
    links = np.asarray(link_lengths, dtype=float)
    if links.ndim != 1 or links.size == 0 or not np.all(np.isfinite(links) & (links > 0)):
        raise ValueError("link_lengths must be a non-empty 1-D array of finite values > 0 (m)")
    return links


def _lap(clock: float) -> float:
    return time.perf_counter() - clock


def _plain(value):
    """``value`` with numpy scalars and tuples made plain, non-finite floats None (JSON)."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value
