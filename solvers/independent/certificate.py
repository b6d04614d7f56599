"""Certified first contact, or certified minimum gap, of the benches over a time interval.

This is the project's independent check of the termination moment: plain numpy,
no CasADi, and nothing from ``formulation/`` but its input checks
(``formulation.validation``). The dragon is any value with the few attributes
of :class:`BenchGeometry` (``formulation.dragon.Dragon`` is one). It is generic
over the motion: a callable ``motion(times) -> (x, y, vx, vy)`` gives
the positions (m) and velocities (m/s) of all handles, each of shape
``(n_handles, len(times))``; :func:`spiral_motion` builds one for coiling in
along an Archimedean spiral from :mod:`solvers.independent.reference`. The
tuning values named below in double back-quotes (``near_gap``, ``rate_margin``,
...) are the fields of :class:`CertificateSettings`.

What is certified
-----------------
Every pair of non-adjacent benches (i, j), j >= i + 2, is considered (adjacent
benches share a handle and overlap at the pin by design). Let g(t) be the
signed distance of a pair (:func:`solvers.independent.rectangles.signed_distance`). The
result is either

* no contact: g(t) > 0 for every pair and every t in [t_start, t_end], with a
  certified lower bound ``min_gap_bound`` of all gaps; or
* a first-contact bracket [t_lo, t_hi], t_hi - t_lo <= time_tol: g > 0 for every
  pair on [t_start, t_lo], and g(t_hi) <= 0 for the contacting pair. (Should a
  gap only graze zero, an interval 1000 times shorter than time_tol that can be
  neither certified nor shown to overlap is reported as the contact; then
  g(t_hi) may be a rounding-sized positive number.)

Lower bounds at one time
------------------------
At an evaluated time each pair gets a lower bound l <= g, the cheapest that is
good enough:

* circles: |c_A - c_B| - rho_A - rho_B, with c the bench centre (the mean of its
  two handles; the holes sit symmetrically) and rho its half diagonal, the
  radius of the circumscribed circle. Every bench point lies within rho of c.
* separating axes, for pairs whose circle bound is below ``near_gap``: the value
  s of :func:`solvers.independent.rectangles.separating_axis_gap`, the best margin over the
  eight edge normals. It is <= g always and equal to g whenever s <= 0, so a
  contact (g <= 0) is never missed and is measured exactly.
* the exact signed distance, for pairs with s below ``exact_below`` or below the
  smallest exact gap found so far (near misses, the gap history, and the
  tightness of ``min_gap_bound``).

Rates
-----
A bench is rigid: a point z of bench X moves with v_X(z) = v_X + omega_X J (z - c_X),
where v_X is the velocity of its centre (the mean of its handles' velocities),
J the rotation by +90 degrees and omega_X = cross(e, v_front - v_rear) / d its
angular velocity (e the unit vector rear to front, d the handle distance).

*World frame.* For a unit direction n the
support margin f(n) = min_{q in B} n.q - max_{p in A} n.p changes at most as fast
as n.v_X(z) over the points, so with dv = v_B - v_A

    |df/dt| <= |dv| + |omega_A| rho_A + |omega_B| rho_B.

*Frame moving with A.* The signed distance does not depend on the frame. In
the frame that moves rigidly with A, A stands still and B moves rigidly with
the relative velocity field u(z) = v_B(z) - v_A(z) = (dv - omega_A J dc) +
(omega_B - omega_A) J (z - c_B), dc = c_B - c_A, so every point of B moves at
most at

    |dv - omega_A J dc| + |omega_B - omega_A| rho_B,

and so does f(n) for every n fixed in that frame (only its min over B moves).
The same holds with A and B exchanged. For neighbours on adjacent turns, which
turn together about the centre, this is much smaller than the world bound.

g = max_n f(n) is a maximum of functions whose slopes are bounded by any of
these, so g is Lipschitz with their minimum R, also while the benches overlap.
For the circle bound (the distance of the centres) the rate is the centres'
relative speed: the smallest of |dv|, |dv - omega_A J dc|, |dv - omega_B J dc|
(J dc is perpendicular to dc and does not change |dc|), or, more robustly (see
below), |v_A| + |v_B| >= |dv|.

A lower bound over an interval
------------------------------
If R bounds |dg/dt| on [t_0, t_1] (h = t_1 - t_0), then
g(t) >= max(g_0 - R (t - t_0), g_1 - R (t_1 - t)), whose minimum over the
interval is where the two lines cross:

    min over [t_0, t_1] of g >= (g_0 + g_1 - R h) / 2,

and lower bounds l_0 <= g_0, l_1 <= g_1 may replace the values. The interval is
certified for the pair when this is > 0 (and, as long as no contact has been
found, >= the smallest exact gap evaluated so far minus ``gap_tol``, so that
``min_gap_bound`` is tight and not merely positive).

The rate over the whole interval
--------------------------------
R is known at the two ends only. The bound uses

    R_h = (1 + rate_margin) max(R_0, R_1) + rate_margin eta,

with ``rate_margin`` = 0.5 by default and eta = 1e-3 times the largest handle
speed at the ends (a floor for rates near zero). "Largest" here and below is over
the handles and benches the motion was computed for at that time: all of them on
the initial grid, and in a refinement round the chain from the head to the
farthest bench of the round's open pairs (see "Search"), which always holds
both benches of every pair the round evaluates. Conditions, all checked:

* the ends agree: |R_0 - R_1| <= 0.5 max(R_0, R_1) + eta. If R changes on a time
  scale tau (|R'| <= R / tau, |R''| <= R / tau^2), its excess over the larger end
  value inside the interval is at most h^2 |R''| / 8 = R (h / tau)^2 / 8, while
  the ends differ by about R h / tau: with the ends within half of each other,
  the excess is about 3 % of R, far below the margin;
* the rates built from velocity *differences* (all but |v_A| + |v_B|) can change
  quickly when the velocities turn, even while their ends agree: the excess
  grows like the square of the turn. They are used only on intervals over which
  no bench turns by more than ``max_turn`` (1.2 rad, the largest angular
  velocity of the benches taken as the larger end value inflated by the margin,
  so at most 0.8 rad of actual turn). The sum of the two speeds does not depend
  on directions and is used on any interval;
* every time an interval is split, the rates at its midpoint are compared with
  the R_h that was derived from its ends (where it could have been used). The
  margin is meant to be far from used up: if a midpoint rate exceeds the larger
  end value by more than half the margin (ratio to R_h above
  (1 + rate_margin / 2) / (1 + rate_margin) = 0.83), the grid is too coarse for
  this motion, and the whole search is repeated with ``grid_step`` and
  ``max_turn`` halved (up to three times, then ``RuntimeError``).
  ``Certificate.max_rate_ratio`` reports the largest ratio seen. On the contest
  spiral it is 0.67: the midpoint rates exceed the larger end value by at most
  about 1 %. The worst seen, 0.76 (14 % excess, about a quarter of the margin),
  is for pitch 0.8 m with the head near the half-turn radius, where the
  benches turn fastest.

An interval where no rate may be used is split, not certified.

Search
------
[t_start, t_end] is cut into intervals of about ``grid_step``; all pairs are
evaluated at their ends, and every (pair, interval) that is not certified is
refined in rounds. A round lays out equally spaced interior points in every
open interval (as many as its open pairs are predicted to need, at most
2**levels_per_round - 1), then bisects each open (pair, interval) level by
level at those points: only the pairs that still fail are evaluated at the
next midpoint, and a pair certified on an interval is never evaluated inside
it again. The earliest evaluated time with l <= 0 (a proven contact) is kept
and everything after it is dropped. Intervals that are proven free but not yet
within ``gap_tol`` of the target wait until the end of the round: if a contact
has been found by then they need no refinement. The rounds stop when the
earliest open interval starts within ``time_tol`` of the contact, or when
nothing is open (no contact).

A round needs the motion only from the head to the farthest bench of its open
pairs: a motion solved handle by handle from the head (:class:`SpiralMotion`,
or one with a ``front`` method, see :data:`Motion`) is asked for those handles
only, which they are bit for bit in the whole chain too. Near a graze the
last rounds hold a few pairs of the front benches (the contest's are benches
0 and 8, and 0 and 19 for Task 3), so their many points cost a tenth of the
whole chain each; any other motion gives every handle, as it is called as
``motion(times)``. The per-time scales of "Rates" (eta, the largest turn) are
then over the benches computed, which hold both benches of every pair the
round evaluates, so every bound stays valid; a search with the whole chain may
certify some intervals at another level of the bisection. On the contest's
spiral the largest turn and speed are the head's at every time, and the
certificate is the same either way.

The motion at a point is computed when a level first needs it, one ``motion``
call per level, except that once at most ``motion_batch`` of the round's
points can still be needed, one call computes them all (a call costs about as
much as that many extra points; the initial grid is one call). This decides
the work only, not what is evaluated: for a motion whose value at a time does
not depend on the other times of the call, the certificate is the same for
every ``motion_batch``. (A motion solved by iteration until every time of the
call has converged may differ in the last digits with the batch.)

Several certificates at once
----------------------------
The search is a generator (``_Steps``) that asks for the motion at the times
it needs and is sent the result; :func:`certify` answers each request with a
call of its motion. :func:`certify_many` runs many searches side by side and
answers the requests of one step together: the requests of
:class:`SpiralMotion` (the motion of :func:`spiral_motion`) in one pass of the
reference solver (:func:`solvers.independent.reference.spiral_states`), whose
values are those of the separate calls bit for bit. A call of the reference
solver costs far more per call than per time (a Newton iteration for each of
the 200+ links, each on all the call's times), so sharing the calls of
independent searches (a sweep over the pitch) saves most of that cost; every
certificate is the same as from :func:`certify`.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass, field
from typing import Protocol, TypeVar

import numpy as np

from formulation.validation import (
    check_fields,
    require_number,
    spec,
)
from solvers.independent import reference
from solvers.independent.rectangles import (
    BenchShape,
    RectangleFrames,
    bench_corners,
    separating_axis_gap,
    signed_distance,
)

__all__ = [
    "BenchGeometry",
    "Certificate",
    "CertificateSettings",
    "Motion",
    "SpiralMotion",
    "certify",
    "certify_many",
    "spiral_motion",
]

Motion = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]
"""``motion(times) -> (x, y, vx, vy)``, each (n_handles, len(times)), in m and m/s.

A motion solved from the head backwards may also have a method ``front(times,
handles)`` giving the first ``handles`` rows of the same arrays, bit for bit; the
refinement rounds then ask for those only (:class:`SpiralMotion`, the
turnaround's reference motion)."""


@dataclass(frozen=True)
class _Request:
    """What a search asks of the motion: the state at ``times`` of the first ``handles``.

    A motion that can compute a prefix of the chain (:class:`SpiralMotion`)
    gives exactly ``handles`` rows; any other motion gives all of them.
    """

    times: np.ndarray
    handles: int


_T = TypeVar("_T")
_Steps = Generator[_Request, tuple, _T]
"""A search, step by step: it yields what it needs of the motion (:class:`_Request`), is
sent the motion's output there, and returns its result. Whoever runs it calls the motion,
so that several searches can share one call (:func:`certify_many`)."""

_VARIATION = 0.5
"""Largest relative change of a rate between the ends of an interval where it is used."""
_RATE_FLOOR = 1e-3
"""eta divided by the largest handle speed (see the module docstring)."""
_CHUNK = 8
"""Initial-grid times evaluated together (all pairs at each)."""
_RETRIES = 3
"""Times the search is repeated with grid_step and max_turn halved after a rate alarm."""
_TIERS = ("speed", "relative", "rigid")
"""The rates, cheapest to use first: |v_A| + |v_B| and the relative speed bound the
circle bound's rate, the rigid rate bounds the rate of l (see the module docstring)."""


class BenchGeometry(BenchShape, Protocol):
    """The dragon as the certificate sees it: a chain of rectangular benches.

    ``formulation.dragon.Dragon`` has these attributes; so may any other value
    (the certificate does not import the formulation). Bench j spans handles j
    and j + 1, so there are ``n_benches + 1`` handles.
    """

    @property
    def n_benches(self) -> int:
        """Number of benches, head and tail included."""
        ...

    @property
    def link_lengths(self) -> np.ndarray:
        """Distance (m) of the two handles of each bench, shape ``(n_benches,)``."""
        ...


# --------------------------------------------------------------------------- #
# settings
# --------------------------------------------------------------------------- #
def _positive(default: float, unit: str, meaning: str) -> dataclasses.Field:
    return field(default=default, metadata=spec(meaning, unit, 0.0))


@dataclass(frozen=True)
class CertificateSettings:
    """Tuning of :func:`certify`: resolution, tolerances and safety margins.

    Every field is checked when the settings are made (``ValueError`` naming
    the field and its allowed range); the defaults are the ones the contest
    tasks use. Each field's unit, range and meaning is its
    :func:`formulation.validation.spec`, as for the scenarios. None of them weakens the
    proof: they decide how much work it takes and how tight the reported
    bounds are (``rate_margin`` and ``max_turn`` are the rate assumption's
    safety factors; a too small value is caught by the midpoint checks).
    """

    grid_step: float = _positive(4.0, "s", "length of the initial intervals")
    """Length (s) of the initial intervals, > 0. Halved after a rate alarm."""
    time_tol: float = _positive(1e-7, "s", "largest width of the first-contact bracket")
    """Largest width (s) of the first-contact bracket, > 0."""
    gap_tol: float = _positive(
        1e-4, "m", "without contact, min_gap_bound is within this of the smallest exact gap"
    )
    """Without contact, ``min_gap_bound`` is within this (m, > 0) of the smallest
    evaluated exact gap."""
    rate_margin: float = _positive(0.5, "", "relative inflation of the rates")
    """Relative inflation of the rates over an interval, > 0 (see the module docstring)."""
    max_turn: float = _positive(
        1.2, "rad", "largest turn of a bench over an interval where direction-based rates are used"
    )
    """Largest turn (rad, > 0) of any bench over an interval on which the rates built
    from velocity differences are used. Halved after a rate alarm."""
    near_gap: float = _positive(0.5, "m", "circle bound below which separating axes are used")
    """Pairs whose circle bound is below this (m, > 0) get the separating-axis bound."""
    exact_below: float = _positive(
        0.05, "m", "separating-axis bound below which the exact signed distance is computed"
    )
    """Pairs whose separating-axis bound is below this (m, > 0) also get the exact
    signed distance (near misses and the history come from these)."""
    levels_per_round: int = field(
        default=6,
        metadata=spec("largest number of bisections per round", low=1, high=12, kind=int),
    )
    """Largest number of bisections per round, an integer in [1, 12]."""
    motion_batch: int = field(
        default=256,
        metadata=spec(
            "how many extra times one motion call is worth: a round computes the points it may "
            "still need in one call once at most this many, else each level's midpoints",
            low=0,
            kind=int,
        ),
    )
    """How many extra times one ``motion`` call is worth, an integer >= 0. A
    round evaluates the motion only at the midpoints each bisection level
    needs, except that once at most this many of its points can still be
    needed, they are all computed in one call. A value at least the largest
    round computes every round in one call. Only the work changes with it,
    not what is evaluated where (see the module docstring)."""
    locate: bool = field(
        default=True,
        metadata=spec(
            "bracket the first contact to time_tol (True) or stop at the first proven contact",
            kind=bool,
        ),
    )
    """True: bracket the first contact to ``time_tol``. False: a yes/no answer (e.g.
    for a search over the pitch): stop at the first proven contact found, with a
    valid but possibly wide bracket (t_lo may be t_start, and ``min_gap_bound``
    then the smallest gap at t_start); without contact the result is the same."""

    def __post_init__(self) -> None:
        check_fields(self)


# --------------------------------------------------------------------------- #
# motion
# --------------------------------------------------------------------------- #
def spiral_motion(
    pitch: float, head_speed: float, theta_start: float, dragon: BenchGeometry
) -> SpiralMotion:
    """Coiling in along the spiral r = b theta (b = pitch / 2 pi), by the reference solver.

    Parameters
    ----------
    pitch : float
        Spiral pitch (m), > 0.
    head_speed : float
        Speed of the head's front handle along the spiral (m/s), > 0.
    theta_start : float
        Polar angle of the head's front handle at t = 0 (rad), > 0.
    dragon : BenchGeometry
        Supplies the link lengths.

    Returns
    -------
    SpiralMotion
        ``motion(times) -> (x, y, vx, vy)``. Every handle moves along the
        spiral: its velocity is its speed (the rigid-bench rule of
        :func:`solvers.independent.reference.rigid_bench_speeds`) times the unit tangent
        dp/dtheta / |dp/dtheta|, dp/dtheta = b (cos t - t sin t, sin t + t cos t),
        in the direction of decreasing theta, except behind a link whose rigidity
        condition thetadot_k (T_k . u) = thetadot_{k+1} (T_{k+1} . u) has factors
        T_k . u and T_{k+1} . u of opposite signs: there thetadot changes sign.
        That happens only in the last ~0.15 s before the head reaches the
        half-turn radius of its link, when the handle behind it briefly moves
        outwards (its polar angle grows).
    """
    links = np.asarray(dragon.link_lengths, dtype=float)
    return SpiralMotion(pitch, head_speed, theta_start, links)


@dataclass(frozen=True, eq=False)
class SpiralMotion:
    """The motion of :func:`spiral_motion`: a picklable callable value.

    Attributes
    ----------
    pitch, head_speed, theta_start : float
        As in :func:`spiral_motion` (m, m/s, rad).
    link_lengths : numpy.ndarray
        Distance (m) of the two handles of each bench.
    """

    pitch: float
    head_speed: float
    theta_start: float
    link_lengths: np.ndarray

    def __call__(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return SpiralMotion.many([self], [times])[0]

    def front(
        self, times: np.ndarray, handles: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The first ``handles`` handles only: bit for bit the first rows of ``self(times)``."""
        return SpiralMotion.many([self], [times], [handles])[0]

    @staticmethod
    def many(
        motions: Sequence[SpiralMotion],
        times: Sequence[np.ndarray],
        handles: Sequence[int | None] | None = None,
    ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """``motions[k](times[k])`` for every k, in one pass per set of link lengths.

        With ``handles``, call k gives its first ``handles[k]`` handles only (None:
        all). The values are those of the calls one by one, bit for bit
        (:func:`solvers.independent.reference.spiral_states`): a group is solved
        up to the most handles any of its calls asks for, and each call gets its
        own first rows of that.
        """
        wanted = [None] * len(motions) if handles is None else list(handles)
        groups: dict[bytes, list[int]] = {}
        for k, motion in enumerate(motions):
            groups.setdefault(motion.link_lengths.tobytes(), []).append(k)
        states: list = [None] * len(motions)
        for ks in groups.values():
            links = motions[ks[0]].link_lengths
            rows = [links.size + 1 if wanted[k] is None else int(wanted[k]) for k in ks]
            solved = reference.spiral_states(
                [motions[k].pitch for k in ks],
                links,
                [times[k] for k in ks],
                [motions[k].head_speed for k in ks],
                [motions[k].theta_start for k in ks],
                handles=max(rows),
            )
            for k, state, m in zip(ks, solved, rows, strict=True):
                states[k] = tuple(a[:m] for a in state)
        return states


# --------------------------------------------------------------------------- #
# result
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class Certificate:
    """Outcome of :func:`certify`.

    Attributes
    ----------
    contact : bool
        True if two non-adjacent benches touch in [t_start, t_end].
    t_lo, t_hi : float or None
        First-contact bracket: no contact on [t_start, t_lo] (certified), signed
        distance <= 0 at t_hi for ``pair``; t_hi - t_lo <= time_tol when located;
        both t_start if benches overlap already then. None without contact.
    pair : tuple of int or None
        The contacting benches (i, j), i < j (0 = the head bench).
    corner, edge : tuple of int or None
        Witness (bench, corner index) and (bench, edge index) of the contact,
        from the exact signed distance at t_lo (at t_hi if the pair already
        overlaps at t_lo); names in ``solvers.independent.rectangles.CORNER_NAMES`` and
        ``EDGE_NAMES``.
    gap_lo, gap_hi : float or None
        Exact signed distance of ``pair`` at t_lo and at t_hi (m).
    min_gap_bound : float
        Certified lower bound of the gap of all pairs over [t_start, t_lo]
        (contact) or [t_start, t_end] (no contact), in m. Without contact it is
        within ``gap_tol`` of ``closest["gap"]``; with an overlap at t_start it
        is the (negative) smallest gap there.
    closest : dict
        The near miss: the smallest exact gap evaluated at or before t_lo
        (``gap`` m, ``time`` s, ``pair`` [i, j]) among the pairs other than the
        contacting one; among all pairs without contact. An evaluated value,
        hence an upper bound of that pair's closest approach. Empty if no exact
        gap was evaluated.
    history_times, history_min_gap : numpy.ndarray
        Every evaluated time up to t_hi (or t_end), sorted, and the smallest
        lower bound l over the pairs evaluated then (m; exact below
        ``exact_below``). On the initial grid all pairs are evaluated; at a
        refinement time only the pairs that needed refinement, so a time at
        which only a pair far apart needed it shows that pair's gap, far above
        the smallest gap of all pairs: plot the lower envelope. Near the
        contact and the near misses every close pair is refined, and the
        values trace the smallest gap.
    n_motion_calls, n_pair_evaluations : int
        Work done: calls of ``motion`` and (pair, time) bounds computed.
    seconds : float
        Wall time of :func:`certify`.
    max_rate_ratio : float
        Largest observed ratio of a midpoint rate to the inflated rate assumed
        for its interval (see the module docstring).
    grid_step, max_turn : float
        The settings' values the certificate was obtained with (smaller than
        given after a rate alarm).
    """

    contact: bool
    t_lo: float | None
    t_hi: float | None
    pair: tuple[int, int] | None
    corner: tuple[int, int] | None
    edge: tuple[int, int] | None
    gap_lo: float | None
    gap_hi: float | None
    min_gap_bound: float
    closest: dict = field(default_factory=dict)
    history_times: np.ndarray = field(default_factory=lambda: np.empty(0))
    history_min_gap: np.ndarray = field(default_factory=lambda: np.empty(0))
    n_motion_calls: int = 0
    n_pair_evaluations: int = 0
    seconds: float = 0.0
    max_rate_ratio: float = 0.0
    grid_step: float = math.nan
    max_turn: float = math.nan


# --------------------------------------------------------------------------- #
# bench data at a batch of times
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class _Benches:
    """Bench data at a batch of times, flattened bench-major (:meth:`index`)."""

    times: np.ndarray
    cx: np.ndarray
    cy: np.ndarray
    ux: np.ndarray
    uy: np.ndarray
    half_u: np.ndarray
    rho: np.ndarray
    vcx: np.ndarray
    vcy: np.ndarray
    speed: np.ndarray  # |v_c|
    omega: np.ndarray  # angular velocity (rad/s, counter-clockwise > 0)
    hx: np.ndarray  # handle positions, (n_handles, n_times)
    hy: np.ndarray
    floor: np.ndarray  # eta, per time
    turn: np.ndarray  # largest |omega| over the benches, per time

    def index(self, bench: np.ndarray, slot: np.ndarray) -> np.ndarray:
        """Where bench ``bench`` at ``times[slot]`` is in the flattened arrays."""
        return _flat(bench, slot, self.times.size)


def _flat(bench: np.ndarray, slot: np.ndarray, n_times: int) -> np.ndarray:
    """Index of bench ``bench`` at slot ``slot`` in bench-major arrays of ``n_times`` slots."""
    return bench * n_times + slot


@dataclass(frozen=True)
class _MotionBatch:
    """The checked output of one ``motion`` call: (n_handles, n_times) each."""

    times: np.ndarray
    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray

    def benches(self, geometry: BenchGeometry) -> _Benches:
        """Bench data at all the times."""
        return _bench_data(self.times, self.x, self.y, self.vx, self.vy, geometry)


class _RoundMotion:
    """The motion over a round's time table, computed where the bisection needs it.

    ``times`` are the round's computed points (slots 0..n-1). The motion of a
    slot is computed once; :meth:`prepare` decides, before each level, which
    slots one ``motion`` call covers.
    """

    def __init__(self, problem: _Problem, record: _Record, times: np.ndarray, handles: int) -> None:
        self.problem, self.record, self.times, self.handles = problem, record, times, handles
        self.x = self.y = self.vx = self.vy = np.empty((0, times.size))
        self.have = np.zeros(times.size, dtype=bool)

    def prepare(self, state: _Bisection, slots: np.ndarray, limit: int) -> _Steps[None]:
        """Compute the slots of the coming level's midpoints, or all it may still need.

        All computed points inside the open items' intervals may still be
        evaluated in this round; if at most ``limit`` of them are missing, one
        call computes them all, else one call computes this level's midpoints.
        """
        _, parent, lo, hi = state.index
        mid = slots[parent, (lo + hi) // 2]
        if self.have[mid].all():
            return
        cover = np.zeros((slots.shape[0], slots.shape[1] + 1), dtype=np.int64)
        np.add.at(cover, (parent, lo + 1), 1)  # the open intervals (lo, hi) of the items
        np.add.at(cover, (parent, hi), -1)
        inside = np.cumsum(cover, axis=1)[:, :-1] > 0
        missing = self._missing(slots[inside & (slots >= 0)])
        if missing.size > limit:
            missing = self._missing(mid)
        batch = yield from _motion_at(self.problem, self.record, self.times[missing], self.handles)
        if not self.have.any():  # the first call: as many rows as it gave
            shape = (batch.x.shape[0], self.times.size)
            self.x, self.y, self.vx, self.vy = (np.empty(shape) for _ in range(4))
        elif batch.x.shape[0] != self.x.shape[0]:
            raise ValueError(
                f"motion returned {batch.x.shape[0]} handles where it gave {self.x.shape[0]} "
                "before in the same round"
            )
        for name in ("x", "y", "vx", "vy"):
            getattr(self, name)[:, missing] = getattr(batch, name)
        self.have[missing] = True

    def _missing(self, wanted: np.ndarray) -> np.ndarray:
        """The slots among ``wanted`` not computed yet, sorted and distinct."""
        mask = np.zeros(self.times.size, dtype=bool)
        mask[wanted] = True
        return np.flatnonzero(mask & ~self.have)

    def benches(self, geometry: BenchGeometry, rows: np.ndarray, needed: np.ndarray) -> _Benches:
        """Bench data at the (computed) slots ``rows``, of the benches ``needed`` there.

        ``needed`` are flat indices (:meth:`_Benches.index`, slot = position in
        ``rows``); the other benches get only what the per-time scales need.
        """
        x, y, vx, vy = self.x[:, rows], self.y[:, rows], self.vx[:, rows], self.vy[:, rows]
        return _bench_data(self.times[rows], x, y, vx, vy, geometry, needed)


def _checked_motion(request: _Request, state, geometry: BenchGeometry) -> _MotionBatch:
    """Check the motion's output (shapes, finite values, benches of positive length).

    The rows are every handle, or the first ``request.handles`` of them.
    """
    times = request.times
    shapes = {(geometry.n_benches + 1, times.size), (request.handles, times.size)}
    arrays = [np.asarray(a, dtype=float) for a in state]
    if len(arrays) != 4:
        raise ValueError(f"motion must return (x, y, vx, vy), got {len(arrays)} arrays")
    for name, a in zip(("x", "y", "vx", "vy"), arrays, strict=True):
        if a.shape not in shapes or a.shape != arrays[0].shape:
            raise ValueError(
                f"motion must return x, y, vx, vy of one shape, one of {sorted(shapes)}; "
                f"got {name} of shape {a.shape} (x: {arrays[0].shape})"
            )
        if not np.all(np.isfinite(a)):
            raise ValueError(f"motion returned non-finite values in {name}")
    x, y = arrays[:2]
    if not np.all((x[:-1] != x[1:]) | (y[:-1] != y[1:])):  # the bench length > 0
        raise ValueError("motion returned a bench whose two handles coincide")
    return _MotionBatch(times, *arrays)


def _length(x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
    """sqrt(x^2 + y^2), elementwise.

    Not ``np.hypot``, which guards against overflow that lengths in metres and
    speeds in m/s never come near, and took seven times as long (24 ms against
    3.3 ms for a million values): the certificate takes millions of lengths.
    Both are within about an ulp of the exact value.
    """
    return np.sqrt(x * x + y * y)


def _bench_data(times, x, y, vx, vy, geometry: BenchGeometry, needed=None) -> _Benches:
    """Centres, axes, radii and velocities of the benches from the handles' (n_handles, n_times).

    With ``needed`` (flat indices, see :meth:`_Benches.index`) the centres,
    radii and centre velocities are computed only there (elsewhere the arrays
    hold no values); the axes and angular velocities of all benches given are
    always computed, as the largest angular velocity and handle speed of each
    time are. The handles may be the first few of the chain only (a round's).
    """
    dx, dy = x[:-1] - x[1:], y[:-1] - y[1:]
    d = _length(dx, dy)
    ux, uy = dx / d, dy / d
    omega = (ux * (vy[:-1] - vy[1:]) - uy * (vx[:-1] - vx[1:])) / d
    scales = {
        "times": times,
        "ux": ux.ravel(),
        "uy": uy.ravel(),
        "omega": omega.ravel(),
        "hx": x,
        "hy": y,
        "floor": _RATE_FLOOR * np.max(_length(vx, vy), axis=0),
        "turn": np.max(np.abs(omega), axis=0),
    }
    if needed is None:
        vcx, vcy = 0.5 * (vx[:-1] + vx[1:]), 0.5 * (vy[:-1] + vy[1:])
        half_u = 0.5 * d + geometry.hole_offset
        return _Benches(
            cx=(0.5 * (x[:-1] + x[1:])).ravel(),
            cy=(0.5 * (y[:-1] + y[1:])).ravel(),
            half_u=half_u.ravel(),
            rho=_length(half_u, 0.5 * geometry.width).ravel(),
            vcx=vcx.ravel(),
            vcy=vcy.ravel(),
            speed=_length(vcx, vcy).ravel(),
            **scales,
        )
    # the same arithmetic, at the needed benches only
    bench, slot = np.divmod(needed, times.size)
    fields = {name: np.empty(d.size) for name in ("cx", "cy", "half_u", "rho", "vcx", "vcy")}
    fields["speed"] = np.empty(d.size)
    for name, a in (("cx", x), ("cy", y), ("vcx", vx), ("vcy", vy)):
        fields[name][needed] = 0.5 * (a[bench, slot] + a[bench + 1, slot])
    half_u = 0.5 * d[bench, slot] + geometry.hole_offset
    fields["half_u"][needed] = half_u
    fields["rho"][needed] = _length(half_u, 0.5 * geometry.width)
    fields["speed"][needed] = _length(fields["vcx"][needed], fields["vcy"][needed])
    return _Benches(**fields, **scales)


_ENDS = ("low", "circle", "speed", "relative", "rigid", "floor", "turn")
"""The rows of :class:`_Ends`."""


@dataclass(frozen=True)
class _Ends:
    """Per (pair, time): bounds l and circle, the three rates, and per-time scales.

    One (7, n) array, so that selecting items is one indexing operation.
    """

    data: np.ndarray

    low = property(lambda self: self.data[0])
    circle = property(lambda self: self.data[1])
    speed = property(lambda self: self.data[2], doc="|v_A| + |v_B|")
    relative = property(lambda self: self.data[3], doc="relative speed of the centres")
    rigid = property(lambda self: self.data[4], doc="rate of the gap")
    floor = property(lambda self: self.data[5], doc="eta")
    turn = property(lambda self: self.data[6], doc="largest |omega| over the benches computed")

    def take(self, index) -> _Ends:
        return _Ends(self.data[:, index])

    @staticmethod
    def concat(parts: list[_Ends]) -> _Ends:
        return _Ends(np.concatenate([p.data for p in parts], axis=1))


def _pair_rates(benches: _Benches, ia, ib, dx, dy, rho_a, rho_b) -> tuple[np.ndarray, ...]:
    """Relative-speed and rigid rates of the pairs (ia, ib) at one time; (dx, dy) = c_B - c_A."""
    wx = benches.vcx[ib] - benches.vcx[ia]
    wy = benches.vcy[ib] - benches.vcy[ia]
    om_a, om_b = benches.omega[ia], benches.omega[ib]
    world = _length(wx, wy)
    in_a = _length(wx + om_a * dy, wy - om_a * dx)  # |dv - omega_A J dc|
    in_b = _length(wx + om_b * dy, wy - om_b * dx)
    turn = np.abs(om_b - om_a)
    relative = np.minimum(world, np.minimum(in_a, in_b))
    rigid = np.minimum(
        world + np.abs(om_a) * rho_a + np.abs(om_b) * rho_b,
        np.minimum(in_a + turn * rho_b, in_b + turn * rho_a),
    )
    return relative, rigid


@dataclass(frozen=True)
class _Open:
    """Open (pair, interval) items, not certified yet, with their end data."""

    pair: np.ndarray
    t_a: np.ndarray
    t_b: np.ndarray
    a: _Ends
    b: _Ends

    def take(self, index) -> _Open:
        return _Open(
            self.pair[index],
            self.t_a[index],
            self.t_b[index],
            self.a.take(index),
            self.b.take(index),
        )

    @staticmethod
    def concat(parts: list[_Open]) -> _Open:
        return _Open(
            pair=np.concatenate([p.pair for p in parts]),
            t_a=np.concatenate([p.t_a for p in parts]),
            t_b=np.concatenate([p.t_b for p in parts]),
            a=_Ends.concat([p.a for p in parts]),
            b=_Ends.concat([p.b for p in parts]),
        )


# --------------------------------------------------------------------------- #
# the search: what is fixed, and the running record
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class _Problem:
    """What one search attempt works with and never changes."""

    geometry: BenchGeometry
    settings: CertificateSettings
    first: np.ndarray  # bench i of every non-adjacent pair (i, j), j >= i + 2
    second: np.ndarray  # bench j

    @staticmethod
    def make(geometry: BenchGeometry, settings: CertificateSettings) -> _Problem:
        first, second = np.triu_indices(geometry.n_benches, k=2)
        return _Problem(geometry, settings, first, second)


@dataclass
class _Record:
    """Running record of one search attempt: what is proven and what was evaluated."""

    contact_time: float = math.inf  # earliest evaluated time with l <= 0
    contact_pair: int = -1
    best_exact: float = math.inf  # smallest exact gap evaluated
    n_evaluations: int = 0
    n_calls: int = 0
    max_rate_ratio: float = 0.0
    certified: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)  # (t_a, bound)
    waiting: list[tuple[_Open, np.ndarray]] = field(default_factory=list)  # apart, not yet tight
    exact: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=list)
    history: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)  # (t, min l)

    @property
    def found_contact(self) -> bool:
        return self.contact_time < math.inf

    def target(self, gap_tol: float) -> float:
        """Smallest bound accepted: 0 after a contact, else the best exact gap - gap_tol."""
        if self.found_contact:
            return 0.0
        return max(0.0, self.best_exact - gap_tol)


@dataclass(frozen=True)
class _Bisection:
    """Open (pair, interval) items inside one round, intervals as indices into its time table.

    ``index`` is (4, n): pair, parent, lo, hi; the interval of item k is
    ``table[parent[k], lo[k]] .. table[parent[k], hi[k]]``; ``a`` and ``b``
    are the end data at lo and at hi.
    """

    index: np.ndarray
    a: _Ends
    b: _Ends

    pair = property(lambda self: self.index[0])
    parent = property(lambda self: self.index[1])

    def take(self, index) -> _Bisection:
        return _Bisection(self.index[:, index], self.a.take(index), self.b.take(index))

    @staticmethod
    def concat(parts: list[_Bisection]) -> _Bisection:
        return _Bisection(
            np.concatenate([p.index for p in parts], axis=1),
            _Ends.concat([p.a for p in parts]),
            _Ends.concat([p.b for p in parts]),
        )


class _RateAlarmError(RuntimeError):
    """A midpoint rate came too close to the inflated rate assumed for its interval."""

    def __init__(self, ratio: float, alarm: float) -> None:
        super().__init__(ratio, alarm)
        self.ratio, self.alarm = ratio, alarm


# --------------------------------------------------------------------------- #
# lower bounds at one time
# --------------------------------------------------------------------------- #
def _motion_at(
    problem: _Problem, record: _Record, times: np.ndarray, handles: int | None = None
) -> _Steps[_MotionBatch]:
    """The motion at ``times``: asked of whoever runs the search (see :data:`_Steps`).

    ``handles`` (default: all) is how many handles, head first, the caller needs.
    """
    record.n_calls += 1
    request = _Request(times, problem.geometry.n_benches + 1 if handles is None else handles)
    state = yield request
    return _checked_motion(request, state, problem.geometry)


def _evaluate(
    problem: _Problem,
    record: _Record,
    benches: _Benches,
    pair: np.ndarray,
    slot: np.ndarray,
    ia: np.ndarray,
    ib: np.ndarray,
    far: np.ndarray | None = None,
    out: np.ndarray | None = None,
) -> _Ends:
    """Bounds and rates of ``pair`` at ``benches.times[slot]``; ia, ib index the benches.

    Pairs whose circle bound exceeds ``far`` (per time, optional) get the
    direction-based rates inf (valid, useless): the speed rate suffices for them.
    The result is written into ``out`` (7, n) if given.
    """
    dx = benches.cx[ib] - benches.cx[ia]
    dy = benches.cy[ib] - benches.cy[ia]
    rho_a, rho_b = benches.rho[ia], benches.rho[ib]
    circle = _length(dx, dy) - rho_a - rho_b
    low = _lower_bounds(problem, record, benches, pair, slot, ia, ib, dx, dy, circle)
    record.n_evaluations += pair.size
    _record_bounds(record, benches, pair, slot, low)
    data = np.empty((len(_ENDS), pair.size)) if out is None else out
    data[0], data[1] = low, circle
    np.add(benches.speed[ia], benches.speed[ib], out=data[2])
    data[5], data[6] = benches.floor[slot], benches.turn[slot]
    if far is None:
        data[3], data[4] = _pair_rates(benches, ia, ib, dx, dy, rho_a, rho_b)
    else:
        data[3:5] = np.inf
        k = np.flatnonzero(circle <= far[slot])
        data[3, k], data[4, k] = _pair_rates(
            benches, ia[k], ib[k], dx[k], dy[k], rho_a[k], rho_b[k]
        )
    return _Ends(data)


def _lower_bounds(problem, record, benches, pair, slot, ia, ib, dx, dy, circle) -> np.ndarray:
    """l: the circle bound, by separating axes where near, exact where small.

    A bound below the best exact gap so far is made exact, so that bounds
    over intervals can reach best_exact - gap_tol (the target without
    contact); the smallest bound of every call is made exact first, which
    keeps best_exact an upper bound of the smallest gap.
    """
    settings = problem.settings
    width = problem.geometry.width
    low = circle.copy()
    finite = record.best_exact < math.inf
    limit = max(settings.near_gap, record.best_exact) if finite else settings.near_gap
    near = np.flatnonzero(circle <= limit)
    axis = _axis_gap(benches, width, ia[near], ib[near], dx[near], dy[near])
    low[near] = np.maximum(circle[near], axis)
    if pair.size == 0:
        return low
    k = int(np.argmin(low))
    if finite:
        # Recording the smallest bound's exact gap can only lower best_exact, so the pairs
        # to make exact after it are among ``candidate`` (chosen with the current value):
        # one signed-distance call serves both. Pairs beyond limit >= best_exact never are.
        candidate = axis <= max(settings.exact_below, record.best_exact)
        both = np.concatenate([[k], near[candidate]])
        gaps = _exact_gaps(problem, benches, pair[both], slot[both])
        _note_exact(record, benches.times[slot[k : k + 1]], pair[k : k + 1], gaps[:1])
        pick = axis[candidate] <= max(settings.exact_below, record.best_exact)
        exact = near[candidate][pick]
        if exact.size:
            low[exact] = gaps[1:][pick]
            _note_exact(record, benches.times[slot[exact]], pair[exact], low[exact])
        return low
    # the first evaluation: no exact gap known yet
    _exact(problem, record, benches, pair[k : k + 1], slot[k : k + 1])
    more = np.flatnonzero((circle > limit) & (circle <= record.best_exact))
    if more.size:  # every pair farther apart than near_gap
        extra = _axis_gap(benches, width, ia[more], ib[more], dx[more], dy[more])
        low[more] = np.maximum(circle[more], extra)
        near, axis = np.concatenate([near, more]), np.concatenate([axis, extra])
    exact = near[axis <= max(settings.exact_below, record.best_exact)]
    if exact.size:
        low[exact] = _exact(problem, record, benches, pair[exact], slot[exact])
    return low


def _axis_gap(benches: _Benches, width: float, ia, ib, dx, dy) -> np.ndarray:
    """Separating-axis value, with A's centre as the origin (better rounding)."""
    half_v = 0.5 * width

    def frame(i, cx, cy) -> RectangleFrames:
        ux, uy = benches.ux[i], benches.uy[i]
        return RectangleFrames(cx, cy, ux, uy, -uy, ux, benches.half_u[i], half_v)

    zero = np.zeros_like(dx)
    return separating_axis_gap(frame(ia, zero, zero), frame(ib, dx, dy))


def _exact_gaps(
    problem: _Problem, benches: _Benches, pair: np.ndarray, slot: np.ndarray
) -> np.ndarray:
    """Exact signed distance of ``pair`` at ``benches.times[slot]`` (each pair on its own)."""
    corners = []
    for bench in (problem.first[pair], problem.second[pair]):
        x = np.stack([benches.hx[bench, slot], benches.hx[bench + 1, slot]])
        y = np.stack([benches.hy[bench, slot], benches.hy[bench + 1, slot]])
        corners.append(bench_corners(x, y, problem.geometry)[0])
    return signed_distance(corners[0], corners[1]).distance


def _note_exact(record: _Record, times: np.ndarray, pair: np.ndarray, gap: np.ndarray) -> None:
    record.exact.append((times, pair, gap))
    record.best_exact = min(record.best_exact, float(gap.min()))


def _exact(
    problem: _Problem, record: _Record, benches: _Benches, pair: np.ndarray, slot: np.ndarray
) -> np.ndarray:
    """Exact signed distance of ``pair`` at ``benches.times[slot]``, recorded."""
    gap = _exact_gaps(problem, benches, pair, slot)
    _note_exact(record, benches.times[slot], pair, gap)
    return gap


def _record_bounds(record: _Record, benches: _Benches, pair, slot, low) -> None:
    """History (smallest l per evaluated time) and the earliest proven contact."""
    mins = np.full(benches.times.size, np.inf)
    np.minimum.at(mins, slot, low)
    used = np.isfinite(mins)
    record.history.append((benches.times[used], mins[used]))
    hit = np.flatnonzero(low <= 0.0)
    if hit.size:
        t = benches.times[slot[hit]]
        k = int(np.argmin(t))
        if t[k] < record.contact_time:
            record.contact_time = float(t[k])
            record.contact_pair = int(pair[hit[k]])


# --------------------------------------------------------------------------- #
# rates and bounds over intervals
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class _Scales:
    """What every rate tier of a set of intervals needs besides the rates at the ends.

    Attributes
    ----------
    floor : numpy.ndarray
        eta of each interval: the larger of its ends' floors.
    slow : numpy.ndarray of bool
        Whether no bench turns by more than ``max_turn`` over the interval,
        (1 + mu) max(turn_0, turn_1) h <= max_turn: the condition for the
        direction-based tiers.
    """

    floor: np.ndarray
    slow: np.ndarray | None  # None: not needed (the speed tier only)

    @staticmethod
    def of(settings: CertificateSettings, a: _Ends, b: _Ends, h: np.ndarray) -> _Scales:
        turn = (1.0 + settings.rate_margin) * np.maximum(a.turn, b.turn) * h
        return _Scales(np.maximum(a.floor, b.floor), turn <= settings.max_turn)

    def take(self, index) -> _Scales:
        return _Scales(self.floor[index], None if self.slow is None else self.slow[index])


def _interval_rate(
    settings: CertificateSettings, tier: str, a: _Ends, b: _Ends, scales: _Scales, k=slice(None)
) -> np.ndarray:
    """R_h of one tier over the intervals of items k; nan where it may not be used.

    ``scales`` are those of the items k already (``slow`` may be None for the
    speed tier, which does not depend on directions).
    """
    mu = settings.rate_margin
    ra, rb = getattr(a, tier)[k], getattr(b, tier)[k]
    top = np.maximum(ra, rb)
    with np.errstate(invalid="ignore"):  # inf - inf: not usable
        usable = np.abs(ra - rb) <= _VARIATION * top + scales.floor
    if tier != "speed":  # built from velocity differences: only while benches turn little
        usable &= scales.slow
    rate = (1.0 + mu) * top
    rate += mu * scales.floor
    rate[~usable] = np.nan
    return rate


def _interval_bounds(
    settings: CertificateSettings, items: _Open, target: float
) -> tuple[np.ndarray, np.ndarray]:
    """Lower bound of the gap over each item's interval, and whether both ends are apart.

    The tiers are tried in turn, each only where the previous ones did not
    reach ``target``; -inf where none may be used.
    """
    a, b = items.a, items.b
    h = items.t_b - items.t_a
    apart = (a.low > 0.0) & (b.low > 0.0)
    floor = np.maximum(a.floor, b.floor)
    bound = a.circle + b.circle  # the speed tier, for all items
    bound -= _interval_rate(settings, "speed", a, b, _Scales(floor, None)) * h
    bound *= 0.5
    np.fmax(bound, -np.inf, out=bound)  # nan (tier not usable) becomes -inf
    todo = np.flatnonzero(apart & ~(bound >= target))
    if todo.size:
        # the direction-based tiers, for the items still failing
        ht = h[todo]
        turn = (1.0 + settings.rate_margin) * np.maximum(a.turn[todo], b.turn[todo]) * ht
        scales = _Scales(floor[todo], turn <= settings.max_turn)
        for tier in _TIERS[1:]:
            ends = (a.low, b.low) if tier == "rigid" else (a.circle, b.circle)
            rate = _interval_rate(settings, tier, a, b, scales, todo)
            here = 0.5 * (ends[0][todo] + ends[1][todo] - rate * ht)
            bound[todo] = np.fmax(bound[todo], here)
            failing = apart[todo] & ~(bound[todo] >= target)
            todo = todo[failing]
            if todo.size == 0:
                break
            ht, scales = ht[failing], scales.take(failing)
    return bound, apart


def _settle(settings: CertificateSettings, record: _Record, items: _Open) -> np.ndarray:
    """Certify what can be; record it; return the indices of the items left open.

    Items proven apart but not yet within ``gap_tol`` of the target wait
    (see :func:`_release`).
    """
    target = record.target(settings.gap_tol)
    bound, apart = _interval_bounds(settings, items, target)
    positive = apart & (bound > 0.0)
    done = positive & (bound >= target)
    record.certified.append((items.t_a[done], bound[done]))
    wait = np.flatnonzero(positive & ~done)
    if wait.size:
        record.waiting.append((items.take(wait), bound[wait]))
    return np.flatnonzero(~positive & (items.t_a < record.contact_time))


def _release(settings: CertificateSettings, record: _Record, items: _Open) -> _Open:
    """Settle the waiting items after a stage; return ``items`` with those to refine.

    A waiting item is certified if a contact has been found meanwhile (then
    only a positive bound is needed before it) or if its bound now reaches
    the target; otherwise it is refined like any open item.
    """
    if not record.waiting:
        return items
    waiting = _Open.concat([w[0] for w in record.waiting])
    bound = np.concatenate([w[1] for w in record.waiting])
    record.waiting = []
    early = waiting.t_a < record.contact_time
    ok = early & (bound >= record.target(settings.gap_tol))
    record.certified.append((waiting.t_a[ok], bound[ok]))
    return _Open.concat([items, waiting.take(np.flatnonzero(early & ~ok))])


def _depth(settings: CertificateSettings, items: _Open, target: float) -> np.ndarray:
    """Predicted bisections (1..levels_per_round) each open item needs to be certified.

    A piece of width w next to the lower end passes a tier if
    2 (l_min - target) > R_h w; the direction-based tiers also need
    (1 + mu) turn w <= max_turn.
    """
    levels = settings.levels_per_round
    a, b = items.a, items.b
    h = items.t_b - items.t_a
    grow = 1.0 + settings.rate_margin
    scales = _Scales.of(settings, a, b, np.zeros_like(h))  # rates as if h were short enough
    with np.errstate(divide="ignore", invalid="ignore"):
        w_turn = settings.max_turn / (grow * np.maximum(a.turn, b.turn))
        width = np.full(h.size, np.nan)
        for tier in _TIERS:
            ends = (a.low, b.low) if tier == "rigid" else (a.circle, b.circle)
            rate = _interval_rate(settings, tier, a, b, scales)
            need = 2.0 * (np.minimum(*ends) - target) / rate
            width = np.fmax(width, need if tier == "speed" else np.minimum(need, w_turn))
        width = np.where(np.isnan(width), 0.5 * h, np.maximum(width, 0.0))
        d = np.ceil(np.log2(h / width))
    return np.clip(np.nan_to_num(d, nan=levels, posinf=levels), 1, levels).astype(np.int64)


def _midpoint_ratio(
    settings: CertificateSettings, a: _Ends, b: _Ends, h: np.ndarray, mid: _Ends
) -> float:
    """Largest ratio of a rate at the midpoints to the inflated rate usable for h (or 0)."""
    ratio = 0.0
    scales = _Scales.of(settings, a, b, h)
    for tier in _TIERS:
        assumed = _interval_rate(settings, tier, a, b, scales)
        ok = np.isfinite(assumed) & (assumed > 0)
        if np.any(ok):
            ratio = max(ratio, float(np.max(getattr(mid, tier)[ok] / assumed[ok])))
    return ratio


def _check_midpoint(
    settings: CertificateSettings, record: _Record, a: _Ends, b: _Ends, h: np.ndarray, mid: _Ends
) -> None:
    """Rates at midpoints must stay well below the inflated rates usable for h.

    Raises ``_RateAlarmError`` if a midpoint rate exceeds the larger end value
    by more than half the margin (see the module docstring).
    """
    record.max_rate_ratio = max(record.max_rate_ratio, _midpoint_ratio(settings, a, b, h, mid))
    alarm = (1.0 + 0.5 * settings.rate_margin) / (1.0 + settings.rate_margin)
    if record.max_rate_ratio > alarm:
        raise _RateAlarmError(record.max_rate_ratio, alarm)


# --------------------------------------------------------------------------- #
# the initial grid and the refinement rounds
# --------------------------------------------------------------------------- #
def _initial(problem: _Problem, record: _Record, t_start: float, t_end: float) -> _Steps[_Open]:
    """Evaluate all pairs on the initial grid; return the open (pair, interval) items.

    The grid is processed ``_CHUNK`` times at a time, to keep the arrays over
    all pairs small, up to the chunk in which a first contact is proven.
    """
    settings = problem.settings
    n = max(1, math.ceil((t_end - t_start) / settings.grid_step))
    times = t_start + (t_end - t_start) * (np.arange(n + 1) / n)
    times[-1] = t_end
    benches = (yield from _motion_at(problem, record, times)).benches(problem.geometry)
    # a pair with a circle bound above ``far`` at both ends of a grid interval is certified
    # by the speed rate, R_h <= (1 + mu) 2 v_max + mu eta, if far > R_h h / 2 (plus a
    # 20 % allowance): it does not need the direction-based rates
    mu, top_speed = settings.rate_margin, benches.floor / _RATE_FLOOR
    far = 1.2 * ((1.0 + mu) * 2.0 * top_speed + mu * benches.floor) * (t_end - t_start) / n / 2
    n_pairs = problem.first.size
    opened, previous = [], None
    for s0 in range(0, n + 1, _CHUNK):
        slots = np.arange(s0, min(s0 + _CHUNK, n + 1))
        ia = benches.index(problem.first, slots[:, None]).ravel()  # slot-major: slot, then pair
        ib = benches.index(problem.second, slots[:, None]).ravel()
        pair = np.tile(np.arange(n_pairs), slots.size)
        # the last time of the previous chunk starts this one
        start = 0 if previous is None else n_pairs
        buffer = np.empty((len(_ENDS), start + pair.size))
        at = np.repeat(slots, n_pairs)
        _evaluate(problem, record, benches, pair, at, ia, ib, far, out=buffer[:, start:])
        ends = _Ends(buffer)
        if previous is not None:
            buffer[:, :start] = previous.data
            slots = np.concatenate([[s0 - 1], slots])
        cut = (slots.size - 1) * n_pairs
        items = _Open(
            pair=np.tile(np.arange(n_pairs), slots.size - 1),
            t_a=np.repeat(times[slots[:-1]], n_pairs),
            t_b=np.repeat(times[slots[1:]], n_pairs),
            a=ends.take(slice(0, cut)),
            b=ends.take(slice(n_pairs, None)),
        )
        opened.append(items.take(_settle(settings, record, items)))
        previous = ends.take(slice(cut, None))
        if record.found_contact:
            # all that is left starts after the contact: what it would find and record is
            # dropped by the search and the result (its evaluations are counted, as done)
            record.n_evaluations += n_pairs * (n - int(slots[-1]))
            break
    return _release(settings, record, _Open.concat(opened))


def _intervals(t_a: np.ndarray, t_b: np.ndarray) -> tuple[np.ndarray, ...]:
    """Distinct intervals (start, end) of the items and the interval of each item.

    Open items of different pairs may start at the same time with different
    widths, so an interval is identified by both of its ends.
    """
    order = np.lexsort((t_b, t_a))
    sa, sb = t_a[order], t_b[order]
    new = np.ones(order.size, dtype=bool)
    new[1:] = (sa[1:] != sa[:-1]) | (sb[1:] != sb[:-1])
    parent = np.empty(order.size, dtype=np.int64)
    parent[order] = np.cumsum(new) - 1
    return sa[new], sb[new], parent


def _round_times(starts, ends, depth, levels):
    """Time table (n_intervals, 2**levels + 1), slot of each computed point (-1: none), times."""
    m = 1 << levels
    table = starts[:, None] + (ends - starts)[:, None] * (np.arange(m + 1) / m)
    table[:, 0], table[:, m] = starts, ends
    slots = np.full(table.shape, -1, dtype=np.int64)
    j = np.arange(m + 1)
    computed = (j % (m >> depth)[:, None] == 0) & (j > 0) & (j < m)
    slots[computed] = np.arange(np.count_nonzero(computed))
    return table, slots, table[computed]


def _round(problem: _Problem, record: _Record, items: _Open) -> _Steps[_Open]:
    """Bisect the open items up to ``levels_per_round`` times; return those left open.

    Within the round an item's interval is given by round-local indices into
    the time table (:class:`_Bisection`); the motion is computed as the levels
    need it (:class:`_RoundMotion`).
    """
    settings = problem.settings
    levels = settings.levels_per_round
    starts, ends, parent = _intervals(items.t_a, items.t_b)
    depth = np.zeros(starts.size, dtype=np.int64)
    np.maximum.at(depth, parent, _depth(settings, items, record.target(settings.gap_tol)))
    table, slots, interior = _round_times(starts, ends, depth, levels)
    # handles 0 .. j + 1, j the farthest bench of the round's pairs (bench j is pinned at j, j + 1)
    handles = int(problem.second[items.pair].max()) + 2
    motion = _RoundMotion(problem, record, interior, handles)
    lo = np.zeros(items.pair.size, dtype=np.int64)
    index = np.stack([items.pair, parent, lo, lo + (1 << levels)])
    state = _Bisection(index, items.a, items.b)
    parked = []
    for level in range(1, levels + 1):
        go = depth[state.parent] >= level  # the others have all the points they were given
        if not go.all():
            parked.append(state.take(~go))
            state = state.take(go)
        if state.pair.size == 0:
            break
        yield from motion.prepare(state, slots, settings.motion_batch)
        state = _bisect(problem, record, motion, table, slots, state)
    parked.append(state)
    done = _Bisection.concat(parked)
    pair, parent, lo, hi = done.index
    left = _Open(pair, table[parent, lo], table[parent, hi], done.a, done.b)
    return _release(settings, record, left)


def _bisect(
    problem: _Problem,
    record: _Record,
    motion: _RoundMotion,
    table: np.ndarray,
    slots: np.ndarray,
    state: _Bisection,
) -> _Bisection:
    """Evaluate the items at their midpoints, certify the halves, return the open halves.

    The bench data are derived only at the midpoints evaluated here (round-local
    slots ``used``, renumbered 0.. in the order of the time table). The open
    halves come in the order [lo, mid] of all items, then [mid, hi].
    """
    pair, parent, lo, hi = state.index
    mid = (lo + hi) // 2
    wanted = slots[parent, mid]
    used = np.zeros(motion.times.size, dtype=bool)
    used[wanted] = True
    slot = (np.cumsum(used) - 1)[wanted]
    rows = np.flatnonzero(used)
    ia, ib = (
        _flat(problem.first[pair], slot, rows.size),
        _flat(problem.second[pair], slot, rows.size),
    )
    needed = np.zeros(problem.geometry.n_benches * rows.size, dtype=bool)
    needed[ia] = needed[ib] = True
    benches = motion.benches(problem.geometry, rows, np.flatnonzero(needed))
    at = _evaluate(problem, record, benches, pair, slot, ia, ib)
    t_lo, t_mid, t_hi = table[parent, lo], table[parent, mid], table[parent, hi]
    _check_midpoint(problem.settings, record, state.a, state.b, t_hi - t_lo, at)
    halves = []
    for t_a, t_b, a, b, start, end in (
        (t_lo, t_mid, state.a, at, lo, mid),
        (t_mid, t_hi, at, state.b, mid, hi),
    ):
        keep = _settle(problem.settings, record, _Open(pair, t_a, t_b, a, b))
        index = np.stack([pair[keep], parent[keep], start[keep], end[keep]])
        halves.append(_Bisection(index, a.take(keep), b.take(keep)))
    return _Bisection.concat(halves)


# --------------------------------------------------------------------------- #
# public API
# --------------------------------------------------------------------------- #
def certify(
    motion: Motion,
    dragon: BenchGeometry,
    t_start: float,
    t_end: float,
    settings: CertificateSettings = CertificateSettings(),  # noqa: B008 (frozen, immutable)
) -> Certificate:
    """Certify the first contact of non-adjacent benches in [t_start, t_end], or its absence.

    Parameters
    ----------
    motion : Motion
        ``motion(times) -> (x, y, vx, vy)``, each (n_handles, len(times)).
    dragon : BenchGeometry
        The benches (count, link lengths, width, hole offset), e.g. a
        ``formulation.dragon.Dragon``.
    t_start, t_end : float
        The time interval (s), finite, t_end > t_start.
    settings : CertificateSettings, optional
        Resolution, tolerances and margins (see :class:`CertificateSettings`).

    Returns
    -------
    Certificate

    Raises
    ------
    ValueError
        For a bad time interval (the message names it and its allowed range),
        or a motion that returns arrays of the wrong shape or non-finite values.
    RuntimeError
        If the data contradict the rate assumption (see the module docstring).
    """
    steps = _certify_steps(dragon, t_start, t_end, settings)
    state = None
    while True:
        try:
            request = steps.send(state)
        except StopIteration as finished:
            return finished.value
        state = _motions_at({0: (motion, request)})[0]


def certify_many(
    motions: Sequence[Motion],
    dragon: BenchGeometry,
    intervals: Sequence[tuple[float, float]],
    settings: CertificateSettings = CertificateSettings(),  # noqa: B008 (frozen, immutable)
    report: Callable[[int, Certificate], None] | None = None,
) -> list[Certificate]:
    """:func:`certify` of several motions side by side, sharing the motion calls.

    Certificate ``k`` is ``certify(motions[k], dragon, *intervals[k], settings)``,
    the same in every field but ``seconds`` (the time from the start of this
    call to the end of that search). The searches advance together: at every
    step the motions all of them need are computed at once, those of several
    :class:`SpiralMotion` in one pass (:meth:`SpiralMotion.many`, bit for bit
    the values of separate calls), any other motion by its own call. A motion
    call costs much more per call than per time, so this is several times
    faster than the searches one by one.

    Parameters
    ----------
    motions : sequence of Motion
        One motion per search.
    dragon : BenchGeometry
        The benches, shared by all the searches.
    intervals : sequence of (float, float)
        ``(t_start, t_end)`` of each search (s).
    settings : CertificateSettings, optional
        Shared by all the searches.
    report : callable, optional
        Called as ``report(k, certificate)`` when search ``k`` ends (for progress).

    Returns
    -------
    list of Certificate
        In the order of ``motions``.

    Raises
    ------
    ValueError, RuntimeError
        As :func:`certify`, for the first search that raises; also if
        ``motions`` and ``intervals`` differ in length.
    """
    if len(motions) != len(intervals):
        raise ValueError(
            f"intervals must have one (t_start, t_end) per motion: got {len(intervals)} "
            f"for {len(motions)} motions"
        )
    searches = {
        k: _certify_steps(dragon, t_start, t_end, settings)
        for k, (t_start, t_end) in enumerate(intervals)
    }
    results: list[Certificate | None] = [None] * len(searches)
    states: dict[int, tuple | None] = dict.fromkeys(searches)
    while searches:
        wanted = {}
        for k, steps in list(searches.items()):
            try:
                wanted[k] = steps.send(states[k])
            except StopIteration as finished:
                results[k] = finished.value
                del searches[k]
                if report is not None:
                    report(k, finished.value)
        if wanted:
            states = _motions_at({k: (motions[k], request) for k, request in wanted.items()})
    return results


def _motions_at(requests: dict[int, tuple[Motion, _Request]]) -> dict[int, tuple]:
    """Each request's motion, the spiral motions together (:meth:`SpiralMotion.many`).

    A spiral motion, or any with a ``front`` method (see :data:`Motion`), gives
    the handles asked for; any other motion, called as ``motion(times)``, gives
    all of them.
    """
    spirals = [k for k, (motion, _) in requests.items() if isinstance(motion, SpiralMotion)]
    solved = SpiralMotion.many(
        [requests[k][0] for k in spirals],
        [requests[k][1].times for k in spirals],
        [requests[k][1].handles for k in spirals],
    )
    states = dict(zip(spirals, solved, strict=True))
    for k, (motion, request) in requests.items():
        if k not in states:
            front = getattr(motion, "front", None)
            if callable(front):
                states[k] = front(request.times, request.handles)
            else:
                states[k] = motion(request.times)
    return states


def _certify_steps(
    dragon: BenchGeometry, t_start: float, t_end: float, settings: CertificateSettings
) -> _Steps[Certificate]:
    """The search of :func:`certify`, with its retries after a rate alarm, step by step.

    The arguments are checked when the first step is asked for.
    """
    t_start = require_number("t_start", t_start, unit="s")
    t_end = require_number("t_end", t_end, low=t_start, unit="s")
    if not isinstance(settings, CertificateSettings):
        raise ValueError(f"settings must be a CertificateSettings, got {settings!r}")
    clock = time.perf_counter()
    spent_calls = spent_evaluations = 0  # the work of abandoned attempts
    for attempt in range(_RETRIES + 1):
        problem = _Problem.make(dragon, settings)
        record = _Record()
        try:
            items = yield from _search(problem, record, t_start, t_end)
        except _RateAlarmError as alarm:
            spent_calls += record.n_calls
            spent_evaluations += record.n_evaluations
            if attempt == _RETRIES:
                raise RuntimeError(
                    f"certify: a rate at an interval's midpoint reached {alarm.ratio:.3f} of the "
                    f"inflated rate assumed from its ends (allowed {alarm.alarm:.3f}) even with "
                    f"grid_step = {settings.grid_step} s and max_turn = {settings.max_turn} rad: "
                    "the motion varies faster than the grid resolves; use a smaller grid_step "
                    "or max_turn, or a larger rate_margin"
                ) from None
            settings = dataclasses.replace(
                settings, grid_step=0.5 * settings.grid_step, max_turn=0.5 * settings.max_turn
            )
            continue
        record.n_calls += spent_calls
        record.n_evaluations += spent_evaluations
        result = yield from _result(problem, record, items, t_start, t_end, clock)
        return dataclasses.replace(result, grid_step=settings.grid_step, max_turn=settings.max_turn)
    raise AssertionError("unreachable")


def _search(problem: _Problem, record: _Record, t_start: float, t_end: float) -> _Steps[_Open]:
    """The initial grid, then rounds until the first contact is bracketed or nothing is open."""
    time_tol, locate = problem.settings.time_tol, problem.settings.locate
    items = yield from _initial(problem, record, t_start, t_end)
    while True:
        items = items.take(np.flatnonzero(items.t_a < record.contact_time))
        if items.pair.size == 0:
            return items
        t_lo = float(items.t_a.min())
        if record.contact_time - t_lo <= time_tol or (record.found_contact and not locate):
            return items
        earliest = float(np.min((items.t_b - items.t_a)[items.t_a == t_lo]))
        if earliest <= max(1e-3 * time_tol, 8 * np.spacing(max(abs(t_lo), 1.0))):
            return items  # touching within the tolerance, no overlap proven: a contact
        items = yield from _round(problem, record, items)


def _result(
    problem: _Problem, record: _Record, items: _Open, t_start: float, t_end: float, clock: float
) -> _Steps[Certificate]:
    tol = problem.settings.time_tol if problem.settings.locate else math.inf
    contact = items.pair.size > 0 or record.contact_time <= t_start
    t_lo = t_hi = pair = corner = edge = gap_lo = gap_hi = None
    if contact:
        t_lo = float(items.t_a.min()) if items.pair.size else t_start
        t_hi, p = record.contact_time, record.contact_pair
        if t_hi - t_lo > tol:  # touching within the tolerance without a proven overlap
            k = int(np.argmin(items.t_a))
            t_hi, p = float(items.t_b[k]), int(items.pair[k])
        pair = (int(problem.first[p]), int(problem.second[p]))
        corner, edge, gap_lo, gap_hi = yield from _witness(problem, record, pair, t_lo, t_hi)
    limit = t_lo if contact else t_end
    starts, bounds = (np.concatenate(v) for v in zip(*record.certified, strict=True))
    inside = bounds[starts < limit]
    history_t, history_gap = _history(record, t_hi if contact else t_end)
    # overlap at t_start already: the smallest gap there (all pairs are evaluated at t_start)
    min_gap = float(inside.min()) if inside.size else float(history_gap[0])
    return Certificate(
        contact=contact,
        t_lo=t_lo,
        t_hi=t_hi,
        pair=pair,
        corner=corner,
        edge=edge,
        gap_lo=gap_lo,
        gap_hi=gap_hi,
        min_gap_bound=min_gap,
        closest=_closest(problem, record, limit, record.contact_pair if contact else -1),
        history_times=history_t,
        history_min_gap=history_gap,
        n_motion_calls=record.n_calls,
        n_pair_evaluations=record.n_evaluations,
        seconds=time.perf_counter() - clock,
        max_rate_ratio=record.max_rate_ratio,
    )


def _witness(problem: _Problem, record: _Record, pair, t_lo: float, t_hi: float) -> _Steps[tuple]:
    """Corner and edge features, and exact gaps, of ``pair`` at t_lo and t_hi."""
    record.n_calls += 1
    x, y, _, _ = yield _Request(np.array([t_lo, t_hi]), problem.geometry.n_benches + 1)
    corners = bench_corners(np.asarray(x), np.asarray(y), problem.geometry)
    sd = signed_distance(corners[pair[0]], corners[pair[1]])
    k = 0 if sd.distance[0] >= 0 else 1
    corner_bench, edge_bench = pair if sd.corner_of[k] == 0 else pair[::-1]
    return (
        (corner_bench, int(sd.corner[k])),
        (edge_bench, int(sd.edge[k])),
        float(sd.distance[0]),
        float(sd.distance[1]),
    )


def _closest(problem: _Problem, record: _Record, limit: float, exclude: int) -> dict:
    """Smallest exact gap evaluated at or before ``limit`` among pairs other than ``exclude``."""
    if not record.exact:
        return {}
    t, pair, gap = (np.concatenate(v) for v in zip(*record.exact, strict=True))
    ok = np.flatnonzero((t <= limit) & (pair != exclude))
    if ok.size == 0:
        return {}
    k = ok[int(np.argmin(gap[ok]))]
    p = int(pair[k])
    return {
        "gap": float(gap[k]),
        "time": float(t[k]),
        "pair": [int(problem.first[p]), int(problem.second[p])],
    }


def _history(record: _Record, limit: float) -> tuple[np.ndarray, np.ndarray]:
    """Evaluated times up to ``limit``, sorted and unique, with the smallest l at each."""
    t, g = (np.concatenate(v) for v in zip(*record.history, strict=True))
    keep = t <= limit
    t, g = t[keep], g[keep]
    order = np.lexsort((g, t))
    t, g = t[order], g[order]
    first = np.ones(t.size, dtype=bool)
    first[1:] = t[1:] != t[:-1]
    return t[first], g[first]
