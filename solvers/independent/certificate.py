"""Certified first contact, or certified minimum gap, of the benches over a time interval.

This is the project's independent check of the termination moment: plain numpy,
no CasADi, and nothing from ``formulation/`` but the :class:`Dragon` value. It
is generic over the motion: a callable ``motion(times) -> (x, y, vx, vy)`` gives
the positions (m) and velocities (m/s) of all handles, each of shape
``(n_handles, len(times))``; :func:`spiral_motion` builds one for coiling in
along an Archimedean spiral from :mod:`solvers.independent.reference`.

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
speed at the ends (a floor for rates near zero). Conditions, all checked:

* the ends agree: |R_0 - R_1| <= 0.5 max(R_0, R_1) + eta. If R changes on a time
  scale tau (|R'| <= R / tau, |R''| <= R / tau^2), its excess over the larger end
  value inside the interval is at most h^2 |R''| / 8 = R (h / tau)^2 / 8, while
  the ends differ by about R h / tau: with the ends within half of each other,
  the excess is about 3 % of R, far below the margin;
* the rates built from velocity *differences* (all but |v_A| + |v_B|) can change
  quickly when the velocities turn, even while their ends agree: the excess
  grows like the square of the turn. They are used only on intervals over which
  no bench turns by more than ``max_turn`` (1.2 rad, the largest angular
  velocity of all benches taken as the larger end value inflated by the margin,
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
refined in rounds. A round computes the motion, in ONE ``motion`` call, at the
equally spaced interior points of every open interval (as many as its open
pairs are predicted to need, at most 2**levels_per_round - 1), then bisects
each open (pair, interval) level by level with those positions: only the pairs
that still fail are evaluated at the next midpoint, and a pair certified on an
interval is never evaluated inside it again. The earliest evaluated time with
l <= 0 (a proven contact) is kept and everything after it is dropped.
Intervals that are proven free but not yet within ``gap_tol`` of the target
wait until the end of the round: if a contact has been found by then they need
no refinement. The rounds stop when the earliest open interval starts within
``time_tol`` of the contact, or when nothing is open (no contact).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields

import numpy as np

from formulation.dragon import Dragon
from solvers.independent import reference
from solvers.independent.rectangles import (
    RectangleFrames,
    bench_corners,
    separating_axis_gap,
    signed_distance,
)

__all__ = ["Certificate", "Motion", "certify", "spiral_motion"]

Motion = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]
"""``motion(times) -> (x, y, vx, vy)``, each (n_handles, len(times)), in m and m/s."""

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


# --------------------------------------------------------------------------- #
# motion
# --------------------------------------------------------------------------- #
def spiral_motion(pitch: float, head_speed: float, theta_start: float, dragon: Dragon) -> Motion:
    """Coiling in along the spiral r = b theta (b = pitch / 2 pi), by the reference solver.

    Parameters
    ----------
    pitch : float
        Spiral pitch (m), > 0.
    head_speed : float
        Speed of the head's front handle along the spiral (m/s), > 0.
    theta_start : float
        Polar angle of the head's front handle at t = 0 (rad), > 0.
    dragon : Dragon
        Supplies the link lengths.

    Returns
    -------
    Motion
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

    def motion(times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        theta = reference.spiral_chain(pitch, links, times, head_speed, theta_start)
        x, y = reference.spiral_points(pitch, theta)
        speed = reference.rigid_bench_speeds(pitch, theta, head_speed)
        c, s = np.cos(theta), np.sin(theta)
        tx, ty = c - theta * s, s + theta * c  # dp/dtheta divided by b
        ux, uy = x[:-1] - x[1:], y[:-1] - y[1:]
        flip = np.sign((tx[:-1] * ux + ty[:-1] * uy) * (tx[1:] * ux + ty[1:] * uy))
        sign = np.concatenate([np.ones_like(theta[:1]), np.cumprod(flip, axis=0)])
        scale = -sign * speed / np.hypot(tx, ty)  # the head moves towards smaller theta
        return x, y, scale * tx, scale * ty

    return motion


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
        The values the certificate was obtained with (the arguments, or
        smaller after a rate alarm).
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
    """Bench data at a batch of times, flattened time-major (index time * n_benches + bench)."""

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
    hx: np.ndarray  # handle positions, (n_times, n_handles)
    hy: np.ndarray
    floor: np.ndarray  # eta, per time
    turn: np.ndarray  # largest |omega| over the benches, per time


def _bench_data(times: np.ndarray, state, dragon: Dragon) -> _Benches:
    """Check the motion's output; derive centres, axes, radii and velocities of every bench."""
    shape = (dragon.n_handles, times.size)
    arrays = []
    for name, a in zip(("x", "y", "vx", "vy"), state, strict=True):
        a = np.asarray(a, dtype=float)
        if a.shape != shape:
            raise ValueError(f"motion must return {name} of shape {shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"motion returned non-finite values in {name}")
        arrays.append(np.ascontiguousarray(a.T))  # (n_times, n_handles)
    x, y, vx, vy = arrays
    dx, dy = x[:, :-1] - x[:, 1:], y[:, :-1] - y[:, 1:]
    d = np.hypot(dx, dy)
    if not np.all(d > 0):
        raise ValueError("motion returned a bench whose two handles coincide")
    ux, uy = dx / d, dy / d
    half_u = 0.5 * d + dragon.hole_offset
    omega = (ux * (vy[:, :-1] - vy[:, 1:]) - uy * (vx[:, :-1] - vx[:, 1:])) / d
    vcx, vcy = 0.5 * (vx[:, :-1] + vx[:, 1:]), 0.5 * (vy[:, :-1] + vy[:, 1:])
    return _Benches(
        times=times,
        cx=(0.5 * (x[:, :-1] + x[:, 1:])).ravel(),
        cy=(0.5 * (y[:, :-1] + y[:, 1:])).ravel(),
        ux=ux.ravel(),
        uy=uy.ravel(),
        half_u=half_u.ravel(),
        rho=np.hypot(half_u, 0.5 * dragon.width).ravel(),
        vcx=vcx.ravel(),
        vcy=vcy.ravel(),
        speed=np.hypot(vcx, vcy).ravel(),
        omega=omega.ravel(),
        hx=x,
        hy=y,
        floor=_RATE_FLOOR * np.max(np.hypot(vx, vy), axis=1),
        turn=np.max(np.abs(omega), axis=1),
    )


@dataclass(frozen=True)
class _Ends:
    """Per (pair, time): bounds l and circle, the three rates, and per-time scales."""

    low: np.ndarray
    circle: np.ndarray
    speed: np.ndarray  # |v_A| + |v_B|
    relative: np.ndarray  # relative speed of the centres
    rigid: np.ndarray  # rate of the gap
    floor: np.ndarray
    turn: np.ndarray  # largest |omega| over all benches

    def take(self, index) -> _Ends:
        return _Ends(*(getattr(self, f.name)[index] for f in fields(self)))

    @staticmethod
    def concat(parts: list[_Ends]) -> _Ends:
        return _Ends(*(np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(_Ends)))


def _pair_rates(benches: _Benches, ia, ib, dx, dy, rho_a, rho_b) -> tuple[np.ndarray, ...]:
    """Relative-speed and rigid rates of the pairs (ia, ib) at one time; (dx, dy) = c_B - c_A."""
    wx = benches.vcx[ib] - benches.vcx[ia]
    wy = benches.vcy[ib] - benches.vcy[ia]
    om_a, om_b = benches.omega[ia], benches.omega[ib]
    world = np.hypot(wx, wy)
    in_a = np.hypot(wx + om_a * dy, wy - om_a * dx)  # |dv - omega_A J dc|
    in_b = np.hypot(wx + om_b * dy, wy - om_b * dx)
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
# the search: bounds, certification and the running record
# --------------------------------------------------------------------------- #
@dataclass
class _Search:
    """Settings and running record of one :func:`certify` run."""

    dragon: Dragon
    near_gap: float
    exact_below: float
    gap_tol: float
    rate_margin: float
    max_turn: float
    first: np.ndarray = field(init=False)
    second: np.ndarray = field(init=False)
    contact_time: float = math.inf
    contact_pair: int = -1
    best_exact: float = math.inf
    n_evaluations: int = 0
    n_calls: int = 0
    max_rate_ratio: float = 0.0
    certified: list = field(default_factory=list)  # (t_a, bound) arrays
    waiting: list = field(default_factory=list)  # (_Open, bound): apart, not yet tight
    exact: list = field(default_factory=list)  # (t, pair, gap) arrays
    history: list = field(default_factory=list)  # (t, min l) arrays

    def __post_init__(self) -> None:
        self.first, self.second = np.triu_indices(self.dragon.n_benches, k=2)

    def motion_at(self, motion: Motion, times: np.ndarray) -> _Benches:
        self.n_calls += 1
        return _bench_data(times, motion(times), self.dragon)

    # ----- lower bounds at one time ------------------------------------------
    def evaluate(
        self, benches: _Benches, pair: np.ndarray, slot: np.ndarray, ia, ib, far=None
    ) -> _Ends:
        """Bounds and rates of ``pair`` at ``benches.times[slot]``; ia, ib index the benches.

        Pairs whose circle bound exceeds ``far`` (per time, optional) get the
        direction-based rates inf (valid, useless): the speed rate suffices for them.
        """
        dx = benches.cx[ib] - benches.cx[ia]
        dy = benches.cy[ib] - benches.cy[ia]
        rho_a, rho_b = benches.rho[ia], benches.rho[ib]
        circle = np.hypot(dx, dy) - rho_a - rho_b
        low = self._lower_bounds(benches, pair, slot, ia, ib, dx, dy, circle)
        self.n_evaluations += pair.size
        self._record(benches, pair, slot, low)
        speed = benches.speed[ia] + benches.speed[ib]
        relative, rigid = np.full(pair.size, np.inf), np.full(pair.size, np.inf)
        k = slice(None) if far is None else np.flatnonzero(circle <= far[slot])
        relative[k], rigid[k] = _pair_rates(benches, ia[k], ib[k], dx[k], dy[k], rho_a[k], rho_b[k])
        return _Ends(low, circle, speed, relative, rigid, benches.floor[slot], benches.turn[slot])

    def _lower_bounds(self, benches, pair, slot, ia, ib, dx, dy, circle) -> np.ndarray:
        """l: the circle bound, by separating axes where near, exact where small.

        A bound below the best exact gap so far is made exact, so that bounds
        over intervals can reach best_exact - gap_tol (the target without
        contact); the smallest bound of every call is made exact, which keeps
        best_exact an upper bound of the smallest gap.
        """
        low = circle.copy()
        finite = self.best_exact < math.inf
        limit = max(self.near_gap, self.best_exact) if finite else self.near_gap
        near = np.flatnonzero(circle <= limit)
        axis = self._axis_gap(benches, ia[near], ib[near], dx[near], dy[near])
        low[near] = np.maximum(circle[near], axis)
        if pair.size:
            k = int(np.argmin(low))
            self._exact(benches, pair[k : k + 1], slot[k : k + 1])
        more = np.flatnonzero((circle > limit) & (circle <= self.best_exact))
        if more.size:  # first call, every pair farther apart than near_gap
            extra = self._axis_gap(benches, ia[more], ib[more], dx[more], dy[more])
            low[more] = np.maximum(circle[more], extra)
            near, axis = np.concatenate([near, more]), np.concatenate([axis, extra])
        exact = near[axis <= max(self.exact_below, self.best_exact)]
        if exact.size:
            low[exact] = self._exact(benches, pair[exact], slot[exact])
        return low

    def _axis_gap(self, benches: _Benches, ia, ib, dx, dy) -> np.ndarray:
        """Separating-axis value, with A's centre as the origin (better rounding)."""
        half_v = 0.5 * self.dragon.width

        def frame(i, cx, cy) -> RectangleFrames:
            ux, uy = benches.ux[i], benches.uy[i]
            return RectangleFrames(cx, cy, ux, uy, -uy, ux, benches.half_u[i], half_v)

        zero = np.zeros_like(dx)
        return separating_axis_gap(frame(ia, zero, zero), frame(ib, dx, dy))

    def _exact(self, benches: _Benches, pair: np.ndarray, slot: np.ndarray) -> np.ndarray:
        corners = []
        for bench in (self.first[pair], self.second[pair]):
            x = np.stack([benches.hx[slot, bench], benches.hx[slot, bench + 1]])
            y = np.stack([benches.hy[slot, bench], benches.hy[slot, bench + 1]])
            corners.append(bench_corners(x, y, self.dragon)[0])
        gap = signed_distance(corners[0], corners[1]).distance
        self.exact.append((benches.times[slot], pair, gap))
        self.best_exact = min(self.best_exact, float(gap.min()))
        return gap

    def _record(self, benches: _Benches, pair, slot, low) -> None:
        """History (smallest l per evaluated time) and the earliest proven contact."""
        mins = np.full(benches.times.size, np.inf)
        np.minimum.at(mins, slot, low)
        used = np.isfinite(mins)
        self.history.append((benches.times[used], mins[used]))
        hit = np.flatnonzero(low <= 0.0)
        if hit.size:
            t = benches.times[slot[hit]]
            k = int(np.argmin(t))
            if t[k] < self.contact_time:
                self.contact_time = float(t[k])
                self.contact_pair = int(pair[hit[k]])

    # ----- rates and bounds over intervals -----------------------------------
    def _rate(self, tier: str, a: _Ends, b: _Ends, h: np.ndarray, k=slice(None)) -> np.ndarray:
        """R_h of one tier over intervals of length h (items k); nan where it may not be used."""
        mu = self.rate_margin
        ra, rb = getattr(a, tier)[k], getattr(b, tier)[k]
        floor = np.maximum(a.floor[k], b.floor[k])
        top = np.maximum(ra, rb)
        with np.errstate(invalid="ignore"):  # inf - inf: not usable
            usable = np.abs(ra - rb) <= _VARIATION * top + floor
        if tier != "speed":  # built from velocity differences: only while benches turn little
            usable &= (1.0 + mu) * np.maximum(a.turn[k], b.turn[k]) * h <= self.max_turn
        return np.where(usable, (1.0 + mu) * top + mu * floor, np.nan)

    def target(self) -> float:
        """Smallest bound accepted: 0 after a contact, else the best exact gap - gap_tol."""
        if self.contact_time < math.inf:
            return 0.0
        return max(0.0, self.best_exact - self.gap_tol)

    def settle(self, items: _Open) -> np.ndarray:
        """Certify what can be; record it; return the indices of the items left open.

        The tiers are tried in turn, each only where the previous ones failed.
        Items proven apart but not yet within ``gap_tol`` of the target wait
        (see :meth:`release`).
        """
        a, b = items.a, items.b
        h = items.t_b - items.t_a
        target = self.target()
        apart = (a.low > 0.0) & (b.low > 0.0)
        bound = np.full(h.size, -np.inf)
        todo = slice(None)  # all items for the first tier, then those still failing
        for tier in _TIERS:
            ends = (a.low, b.low) if tier == "rigid" else (a.circle, b.circle)
            rate = self._rate(tier, a, b, h[todo], todo)
            here = 0.5 * (ends[0][todo] + ends[1][todo] - rate * h[todo])
            bound[todo] = np.fmax(bound[todo], here)
            todo = np.flatnonzero(apart & ~(bound >= target))
            if todo.size == 0:
                break
        positive = apart & (bound > 0.0)
        done = positive & (bound >= target)
        self.certified.append((items.t_a[done], bound[done]))
        wait = np.flatnonzero(positive & ~done)
        if wait.size:
            self.waiting.append((items.take(wait), bound[wait]))
        return np.flatnonzero(~positive & (items.t_a < self.contact_time))

    def release(self, items: _Open) -> _Open:
        """Settle the waiting items after a stage; return ``items`` with those to refine.

        A waiting item is certified if a contact has been found meanwhile (then
        only a positive bound is needed before it) or if its bound now reaches
        the target; otherwise it is refined like any open item.
        """
        if not self.waiting:
            return items
        waiting = _Open.concat([w[0] for w in self.waiting])
        bound = np.concatenate([w[1] for w in self.waiting])
        self.waiting = []
        early = waiting.t_a < self.contact_time
        ok = early & (bound >= self.target())
        self.certified.append((waiting.t_a[ok], bound[ok]))
        return _Open.concat([items, waiting.take(np.flatnonzero(early & ~ok))])

    def depth(self, items: _Open, levels: int) -> np.ndarray:
        """Predicted bisections (1..levels) each open item needs to be certified.

        A piece of width w next to the lower end passes a tier if
        2 (l_min - target) > R_h w; the direction-based tiers also need
        (1 + mu) turn w <= max_turn.
        """
        a, b = items.a, items.b
        h = items.t_b - items.t_a
        target = self.target()
        grow = 1.0 + self.rate_margin
        with np.errstate(divide="ignore", invalid="ignore"):
            w_turn = self.max_turn / (grow * np.maximum(a.turn, b.turn))
            width = np.full(h.size, np.nan)
            for tier in _TIERS:
                ends = (a.low, b.low) if tier == "rigid" else (a.circle, b.circle)
                rate = self._rate(tier, a, b, np.zeros_like(h))  # as if short enough
                need = 2.0 * (np.minimum(*ends) - target) / rate
                width = np.fmax(width, need if tier == "speed" else np.minimum(need, w_turn))
            width = np.where(np.isnan(width), 0.5 * h, np.maximum(width, 0.0))
            d = np.ceil(np.log2(h / width))
        return np.clip(np.nan_to_num(d, nan=levels, posinf=levels), 1, levels).astype(np.int64)

    def check_midpoint(self, a: _Ends, b: _Ends, h: np.ndarray, mid: _Ends) -> None:
        """Rates at midpoints must stay well below the inflated rates usable for h.

        Raises ``_RateAlarmError`` if a midpoint rate exceeds the larger end value
        by more than half the margin (see the module docstring).
        """
        for tier in _TIERS:
            assumed = self._rate(tier, a, b, h)
            ok = np.isfinite(assumed) & (assumed > 0)
            if np.any(ok):
                ratio = float(np.max(getattr(mid, tier)[ok] / assumed[ok]))
                self.max_rate_ratio = max(self.max_rate_ratio, ratio)
        alarm = (1.0 + 0.5 * self.rate_margin) / (1.0 + self.rate_margin)
        if self.max_rate_ratio > alarm:
            raise _RateAlarmError(self.max_rate_ratio, alarm)


class _RateAlarmError(RuntimeError):
    """A midpoint rate came too close to the inflated rate assumed for its interval."""

    def __init__(self, ratio: float, alarm: float) -> None:
        super().__init__(ratio, alarm)
        self.ratio, self.alarm = ratio, alarm


# --------------------------------------------------------------------------- #
# the initial grid and the refinement rounds
# --------------------------------------------------------------------------- #
def _initial(search: _Search, motion: Motion, t_start: float, t_end: float, step: float) -> _Open:
    """Evaluate all pairs on the initial grid; return the open (pair, interval) items.

    The grid is processed ``_CHUNK`` times at a time, to keep the arrays over
    all pairs small.
    """
    n = max(1, math.ceil((t_end - t_start) / step))
    times = t_start + (t_end - t_start) * (np.arange(n + 1) / n)
    times[-1] = t_end
    benches = search.motion_at(motion, times)
    # a pair with a circle bound above ``far`` at both ends of a grid interval is certified
    # by the speed rate, R_h <= (1 + mu) 2 v_max + mu eta, if far > R_h h / 2 (plus a
    # 20 % allowance): it does not need the direction-based rates
    mu, top_speed = search.rate_margin, benches.floor / _RATE_FLOOR
    far = 1.2 * ((1.0 + mu) * 2.0 * top_speed + mu * benches.floor) * (t_end - t_start) / n / 2
    n_pairs = search.first.size
    nb = search.dragon.n_benches
    opened, previous = [], None
    for s0 in range(0, n + 1, _CHUNK):
        slots = np.arange(s0, min(s0 + _CHUNK, n + 1))
        ia = (slots[:, None] * nb + search.first).ravel()  # slot-major: slot, then pair
        ib = (slots[:, None] * nb + search.second).ravel()
        pair = np.tile(np.arange(n_pairs), slots.size)
        ends = search.evaluate(benches, pair, np.repeat(slots, n_pairs), ia, ib, far)
        if previous is not None:  # the last time of the previous chunk starts this one
            ends = _Ends.concat([previous, ends])
            slots = np.concatenate([[s0 - 1], slots])
        cut = (slots.size - 1) * n_pairs
        items = _Open(
            pair=np.tile(np.arange(n_pairs), slots.size - 1),
            t_a=np.repeat(times[slots[:-1]], n_pairs),
            t_b=np.repeat(times[slots[1:]], n_pairs),
            a=ends.take(slice(0, cut)),
            b=ends.take(slice(n_pairs, None)),
        )
        opened.append(items.take(search.settle(items)))
        previous = ends.take(slice(cut, None))
    return search.release(_Open.concat(opened))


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


def _round(search: _Search, motion: Motion, items: _Open, levels: int) -> _Open:
    """Bisect the open items up to ``levels`` times with one motion call; return those left.

    An item is a (pair, interval); within the round its interval is given by
    round-local indices (parent interval, lo, hi) into the time table.
    """
    starts, ends, parent = _intervals(items.t_a, items.t_b)
    depth = np.zeros(starts.size, dtype=np.int64)
    np.maximum.at(depth, parent, search.depth(items, levels))
    table, slots, interior = _round_times(starts, ends, depth, levels)
    benches = search.motion_at(motion, interior)
    lo = np.zeros(items.pair.size, dtype=np.int64)
    state = (items.pair, parent, lo, lo + (1 << levels), items.a, items.b)
    parked = []
    for level in range(1, levels + 1):
        go = depth[state[1]] >= level  # the others have all the points they were given
        parked.append(_select(state, ~go))
        state = _select(state, go)
        if state[0].size == 0:
            break
        state = _bisect(search, benches, table, slots, state)
    parked.append(state)
    pair, parent, lo, hi = (np.concatenate([p[k] for p in parked]) for k in range(4))
    a, b = (_Ends.concat([p[k] for p in parked]) for k in (4, 5))
    return search.release(_Open(pair, table[parent, lo], table[parent, hi], a, b))


def _select(state: tuple, mask: np.ndarray) -> tuple:
    pair, parent, lo, hi, a, b = state
    return pair[mask], parent[mask], lo[mask], hi[mask], a.take(mask), b.take(mask)


def _bisect(search: _Search, benches: _Benches, table, slots, state: tuple) -> tuple:
    """Evaluate the items at their midpoints, certify the halves, return the open halves."""
    pair, parent, lo, hi, a, b = state
    mid = (lo + hi) // 2
    slot = slots[parent, mid]
    nb = search.dragon.n_benches
    at = search.evaluate(
        benches, pair, slot, slot * nb + search.first[pair], slot * nb + search.second[pair]
    )
    search.check_midpoint(a, b, table[parent, hi] - table[parent, lo], at)
    children = _Open(
        pair=np.concatenate([pair, pair]),
        t_a=np.concatenate([table[parent, lo], table[parent, mid]]),
        t_b=np.concatenate([table[parent, mid], table[parent, hi]]),
        a=_Ends.concat([a, at]),
        b=_Ends.concat([at, b]),
    )
    keep = search.settle(children)
    return (
        children.pair[keep],
        np.concatenate([parent, parent])[keep],
        np.concatenate([lo, mid])[keep],
        np.concatenate([mid, hi])[keep],
        children.a.take(keep),
        children.b.take(keep),
    )


# --------------------------------------------------------------------------- #
# public API
# --------------------------------------------------------------------------- #
def _check_inputs(t_start, t_end, positive: dict[str, float], levels_per_round) -> None:
    for name, value in (("t_start", t_start), ("t_end", t_end)):
        if not isinstance(value, (int, float, np.number)) or not math.isfinite(value):
            raise ValueError(f"{name} must be a finite number of seconds, got {value!r}")
    if not t_end > t_start:
        raise ValueError(
            f"t_end must be > t_start, i.e. in (t_start, inf); got t_start = {t_start!r}, "
            f"t_end = {t_end!r}"
        )
    for name, value in positive.items():
        if not (isinstance(value, (int, float, np.number)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a finite number > 0, i.e. in (0, inf); got {value!r}")
    whole = isinstance(levels_per_round, int) and not isinstance(levels_per_round, bool)
    if not (whole and 1 <= levels_per_round <= 12):
        raise ValueError(
            f"levels_per_round must be an integer in [1, 12], got {levels_per_round!r}"
        )


def certify(
    motion: Motion,
    dragon: Dragon,
    t_start: float,
    t_end: float,
    *,
    grid_step: float = 4.0,
    time_tol: float = 1e-7,
    gap_tol: float = 1e-4,
    rate_margin: float = 0.5,
    max_turn: float = 1.2,
    near_gap: float = 0.5,
    exact_below: float = 0.05,
    levels_per_round: int = 6,
    locate: bool = True,
) -> Certificate:
    """Certify the first contact of non-adjacent benches in [t_start, t_end], or its absence.

    Parameters
    ----------
    motion : Motion
        ``motion(times) -> (x, y, vx, vy)``, each (n_handles, len(times)).
    dragon : Dragon
        The benches (lengths, width, hole offset).
    t_start, t_end : float
        The time interval (s), finite, t_end > t_start.
    grid_step : float, optional
        Length (s) of the initial intervals, > 0.
    time_tol : float, optional
        Largest width (s) of the first-contact bracket, > 0.
    gap_tol : float, optional
        Without contact, ``min_gap_bound`` is within this (m, > 0) of the
        smallest evaluated exact gap.
    rate_margin : float, optional
        Relative inflation of the rates, > 0 (see the module docstring).
    max_turn : float, optional
        Largest turn (rad, > 0) of any bench over an interval on which the
        rates built from velocity differences are used.
    near_gap : float, optional
        Pairs whose circle bound is below this (m, > 0) get the
        separating-axis bound.
    exact_below : float, optional
        Pairs whose separating-axis bound is below this (m, > 0) also get the
        exact signed distance (near misses and the history come from these).
    levels_per_round : int, optional
        Largest number of bisections per motion call, in [1, 12].
    locate : bool, optional
        True: bracket the first contact to ``time_tol``. False: a yes/no answer
        (e.g. for a search over the pitch): stop at the first proven contact
        found, with a valid but possibly wide bracket (t_lo may be t_start, and
        ``min_gap_bound`` then the smallest gap at t_start); without contact
        the result is the same.

    Returns
    -------
    Certificate

    Raises
    ------
    ValueError
        For a bad parameter (the message names it and its allowed range), or a
        motion that returns arrays of the wrong shape or non-finite values.
    RuntimeError
        If the data contradict the rate assumption (see the module docstring).
    """
    _check_inputs(
        t_start,
        t_end,
        {
            "grid_step": grid_step,
            "time_tol": time_tol,
            "gap_tol": gap_tol,
            "rate_margin": rate_margin,
            "max_turn": max_turn,
            "near_gap": near_gap,
            "exact_below": exact_below,
        },
        levels_per_round,
    )
    clock = time.perf_counter()
    t_start, t_end = float(t_start), float(t_end)
    work = [0, 0]  # motion calls and pair evaluations of abandoned attempts
    for attempt in range(_RETRIES + 1):
        search = _Search(dragon, near_gap, exact_below, gap_tol, rate_margin, max_turn)
        try:
            items = _search(
                search, motion, t_start, t_end, grid_step, time_tol, levels_per_round, locate
            )
        except _RateAlarmError as alarm:
            work[0] += search.n_calls
            work[1] += search.n_evaluations
            if attempt == _RETRIES:
                raise RuntimeError(
                    f"certify: a rate at an interval's midpoint reached {alarm.ratio:.3f} of the "
                    f"inflated rate assumed from its ends (allowed {alarm.alarm:.3f}) even with "
                    f"grid_step = {grid_step} s and max_turn = {max_turn} rad: the motion varies "
                    "faster than the grid resolves; use a smaller grid_step or max_turn, or a "
                    "larger rate_margin"
                ) from None
            grid_step, max_turn = 0.5 * grid_step, 0.5 * max_turn
            continue
        search.n_calls += work[0]
        search.n_evaluations += work[1]
        tol = time_tol if locate else math.inf
        result = _result(search, motion, items, t_start, t_end, tol, clock)
        return dataclasses.replace(result, grid_step=grid_step, max_turn=max_turn)
    raise AssertionError("unreachable")


def _search(search, motion, t_start, t_end, grid_step, time_tol, levels, locate) -> _Open:
    """The initial grid, then rounds until the first contact is bracketed or nothing is open."""
    items = _initial(search, motion, t_start, t_end, grid_step)
    while True:
        items = items.take(np.flatnonzero(items.t_a < search.contact_time))
        if items.pair.size == 0:
            return items
        t_lo = float(items.t_a.min())
        found = search.contact_time < math.inf
        if search.contact_time - t_lo <= time_tol or (found and not locate):
            return items
        earliest = float(np.min((items.t_b - items.t_a)[items.t_a == t_lo]))
        if earliest <= max(1e-3 * time_tol, 8 * np.spacing(max(abs(t_lo), 1.0))):
            return items  # touching within the tolerance, no overlap proven: a contact
        items = _round(search, motion, items, levels)


def _result(search, motion, items: _Open, t_start, t_end, tol, clock) -> Certificate:
    contact = items.pair.size > 0 or search.contact_time <= t_start
    t_lo = t_hi = pair = corner = edge = gap_lo = gap_hi = None
    if contact:
        t_lo = float(items.t_a.min()) if items.pair.size else t_start
        t_hi, p = search.contact_time, search.contact_pair
        if t_hi - t_lo > tol:  # touching within the tolerance without a proven overlap
            k = int(np.argmin(items.t_a))
            t_hi, p = float(items.t_b[k]), int(items.pair[k])
        pair = (int(search.first[p]), int(search.second[p]))
        corner, edge, gap_lo, gap_hi = _witness(search, motion, pair, t_lo, t_hi)
    limit = t_lo if contact else t_end
    starts, bounds = (np.concatenate(v) for v in zip(*search.certified, strict=True))
    inside = bounds[starts < limit]
    history_t, history_gap = _history(search, t_hi if contact else t_end)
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
        closest=_closest(search, limit, search.contact_pair if contact else -1),
        history_times=history_t,
        history_min_gap=history_gap,
        n_motion_calls=search.n_calls,
        n_pair_evaluations=search.n_evaluations,
        seconds=time.perf_counter() - clock,
        max_rate_ratio=search.max_rate_ratio,
    )


def _witness(search: _Search, motion: Motion, pair, t_lo: float, t_hi: float):
    """Corner and edge features, and exact gaps, of ``pair`` at t_lo and t_hi."""
    search.n_calls += 1
    x, y, _, _ = motion(np.array([t_lo, t_hi]))
    corners = bench_corners(np.asarray(x), np.asarray(y), search.dragon)
    sd = signed_distance(corners[pair[0]], corners[pair[1]])
    k = 0 if sd.distance[0] >= 0 else 1
    corner_bench, edge_bench = pair if sd.corner_of[k] == 0 else pair[::-1]
    return (
        (corner_bench, int(sd.corner[k])),
        (edge_bench, int(sd.edge[k])),
        float(sd.distance[0]),
        float(sd.distance[1]),
    )


def _closest(search: _Search, limit: float, exclude: int) -> dict:
    """Smallest exact gap evaluated at or before ``limit`` among pairs other than ``exclude``."""
    if not search.exact:
        return {}
    t, pair, gap = (np.concatenate(v) for v in zip(*search.exact, strict=True))
    ok = np.flatnonzero((t <= limit) & (pair != exclude))
    if ok.size == 0:
        return {}
    k = ok[int(np.argmin(gap[ok]))]
    p = int(pair[k])
    return {
        "gap": float(gap[k]),
        "time": float(t[k]),
        "pair": [int(search.first[p]), int(search.second[p])],
    }


def _history(search: _Search, limit: float) -> tuple[np.ndarray, np.ndarray]:
    """Evaluated times up to ``limit``, sorted and unique, with the smallest l at each."""
    t, g = (np.concatenate(v) for v in zip(*search.history, strict=True))
    keep = t <= limit
    t, g = t[keep], g[keep]
    order = np.lexsort((g, t))
    t, g = t[order], g[order]
    first = np.ones(t.size, dtype=bool)
    first[1:] = t[1:] != t[:-1]
    return t[first], g[first]
