"""Independent reference solver for the turnaround (Task 4), in plain numpy.

A second implementation of the whole Task 4 model, used to check the CasADi
one. It shares no code with ``formulation``: its own construction of the
S-curve (by bisection, :mod:`solvers.independent.bisection`), its own point and tangent functions,
its own handle-by-handle chain solver and its own speeds. From the Task 1
reference solver (``solvers.independent.reference``, plain numpy as well) it takes the
spiral's arc length, and its chain step for the handles behind a handle on the
in-spiral, where the path is that spiral.

The path
--------
In-spiral p(theta) = b theta (cos theta, sin theta), b = pitch / (2 pi), left
along decreasing theta; out-spiral -p(theta), left along increasing theta. The
path parameter u is the arc length behind the entry point P = p(theta_E):
u >= 0 on the in-spiral, -L <= u <= 0 on the arcs (arc 1 first), u <= -L on the
out-spiral. The spiral arc length from the centre is
s(theta) = (b/2)(theta sqrt(1 + theta^2) + asinh theta), inverted here by
Newton's method run to convergence: a handle at u >= 0 is at s = s(theta_E) + u on
the in-spiral, one at u <= -L at s = s(theta_X) - u - L on the out-spiral.

The S-curve, by a different route
---------------------------------
Unlike ``formulation.turnaround`` (closed form), the radii come from the
tangency equation solved numerically. The entry is P = p(theta_E) on the
in-spiral, the exit X = -p(theta_X) on the out-spiral (theta_X = theta_E, so
X = -P, unless another exit angle is given). Write p'(theta) =
b sqrt(1 + theta^2) e(psi), psi = theta + atan(theta), e(a) = (cos a, sin a). The
direction of motion at P is T_in = -p'(theta_E) / |p'|; on the out-spiral the
point is -p(theta) with theta growing, so at X it is T_out = -p'(theta_X) / |p'|
(= T_in in the symmetric case). Arc 1 turns clockwise, so its centre is
C1 = P + r1 n1 with n1 = e(psi_E + pi/2) the normal to the right of T_in; arc 2
turns counter-clockwise, C2 = X + r2 n2 with n2 = -e(psi_X + pi/2) the normal to
the left of T_out. With r1 = k r2 and m = k n1 - n2 the arcs touch externally when

    F(r2) = |C1 - C2| - (1 + k) r2 = |P - X + r2 m| - (1 + k) r2 = 0.

F(0) = |P - X| > 0 (P = X would need equal radii b theta_E = b theta_X at
opposite polar angles). F is convex, and non-increasing: the slope of
|P - X + r2 m| is at most |m| <= 1 + k. If the directions differ
(psi_X != psi_E mod 2 pi), |m| < 1 + k and F -> -inf. If they agree (as in
the symmetric case), m = (1 + k) n1 and F -> (P - X).n1 = p(theta_E).n1 +
p(theta_X).n1 = -b theta_E sin(atan theta_E) - b theta_X sin(atan theta_X) < 0,
since p(theta).e(psi + pi/2) = -b theta sin(psi - theta) and psi - theta =
atan theta (mod 2 pi). Either way F < 0 for large r2, and a convex, non-increasing
F that is positive at 0 has exactly one root (it can only be constant at its
negative limit): bisection finds it to the last bit, after the upper end is doubled until
F < 0. The tangent point is J = C1 + r1 (C2 - C1) / |C2 - C1|; the turning angles
are read off P, J and X with ``atan2``, in the arcs' senses, in (0, 2 pi): an arc
may turn by more than pi (asymmetric curves with one end far out do).

Nearest root behind a handle
----------------------------
u is an arc length, so f(w) = |p(w) - p(u)| is 1-Lipschitz in w, and f(w) <= w - u
(chord <= arc). Hence no root lies in (u, u + d), and if f(lo) < d none lies in
[lo, lo + d - f(lo)): stepping lo forward by the gap d - f(lo) (sphere tracing)
never passes the first root. The tracing stops once Newton's method is safe:
with c = f'(lo) > 0 and |f''| <= K = 2/d + kappa_max (kappa_max the largest
curvature of the path where handles go: the arcs and the spirals beyond the
entry and the exit), f' >= c/2 on [lo, lo + c/(2K)], and if
the gap is <= c^2 / (4K) the first root lies there, is the only one, and Newton's
method from lo converges to it. This holds across the joints as well: the
tangent is continuous there, only the curvature jumps.

Near a fold of the chain f grazes d: the gap becomes tiny where no root is near
(f has a maximum just below d), or shrinks as the square of the distance to a
double root, and the tracing creeps (hundreds of steps, or thousands before it
gives up). So a step also uses the curvature bound (:data:`_PLAIN_TRACE`):
while f >= d/2 (for at most d/2 - gap, since f is 1-Lipschitz),
f(lo + h) <= f(lo) + c h + K h^2 / 2, which stays below d for h below the
positive root h_K of K h^2 / 2 + c h = gap. The step is the larger of the gap
and min(h_K, d/2 - gap): about sqrt(2 gap / K) where c is small, so a graze is
crossed in a few steps, and near a double root a step covers a fraction of
about sqrt(|f''| / K) of the distance left, so the approach is geometric.

Behind a handle on an arc the path is the arc's circle up to the arc's end, where
the chord is 2 r sin((w - u) / (2 r)): if it reaches d there, at
w = u + 2 r asin(d / (2 r)), that is the nearest root, and nothing is traced.

Behind a handle on the in-spiral (u >= 0) the path is the in-spiral further
out, so the rest of that time's chain is the spiral's: it is solved in polar
angles by the Task 1 reference solver's step (``reference.step_behind``, whose
nearest root is proven there), without inverting the arc length at every step,
and u = s(theta) - s(theta_E) follows. A time leaves the tracing at its first
handle on the in-spiral once enough times do so to share the steps' calls
(:data:`_JOIN_COLUMNS`), and at the latest when every time's handle is there.

Speeds
------
Every handle moves along the unit tangent towards smaller u; a bench is rigid,
so the components of its two handles' velocities along it are equal:
speed_{k+1} = speed_k (t_k . e_k) / (t_{k+1} . e_k), e_k = p_k - p_{k+1}.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from formulation.validation import require_positive
from solvers.independent import reference as spiral
from solvers.independent.bisection import bisect_root

__all__ = [
    "SCurve",
    "TurnaroundMotion",
    "chain",
    "chain_with_rates",
    "construct_s_curve",
    "finite_difference_speeds",
    "motion",
    "points",
    "rigid_bench_speeds",
    "spiral_angle",
    "tangents",
]

_MAX_NEWTON = 100
_MAX_TRACE = 10_000
_PLAIN_TRACE = 0
"""Sphere-tracing steps by the gap alone before the steps also use the curvature bound
(module docstring): none, since the bound holds from the first step. Taken from the first
step, it saved 16 % of the path evaluations of the chains of a 12-bench design run (11 %
of their CPU time) against taking it after 20 steps. A test sets it high, for the gap alone."""
_JOIN_COLUMNS = 512
"""Columns (times) with a handle on the in-spiral that leave the tracing together
(:class:`_InSpiralTail`); later ones join them one link at a time."""
_STALLED_TRACE = 1e-13
"""m: when every unsafe entry's gap is this small, the tracing has stalled at a double root
(f within this of d: a graze to rounding, and 10,000 more steps by the gap would move it by
less than 1e-9 m): the chain fails there. Such an entry only ever steps by its gap: the
curvature bound's step from a gap this small is rounding's, and could cross the graze."""
_ROOT_TOL = 1e-12  # m, accepted |f - d| at a handle
_NEWTON_STEP_TOL = 1e-12  # m: a Newton step this small ends the iteration (quadratic rate)
_PREDICTED_RESIDUAL = 1e-13
"""m: Newton's method also ends when the residual after its step is bounded by this."""


@dataclass(frozen=True)
class SCurve:
    """The in-spiral, the two arcs and the out-spiral, as numbers.

    Angles of an arc are polar angles seen from its centre; ``turn1 < 0``
    (clockwise) and ``turn2 > 0``. ``theta_entry``, ``theta_exit`` are the polar
    angles of the entry p(theta_entry) and of the exit -p(theta_exit), ``s_entry``,
    ``s_exit`` the spiral arc lengths from the centre there. The derived lengths
    are cached: the chain reads them at every step.
    """

    pitch: float
    theta_entry: float
    s_entry: float
    theta_exit: float
    s_exit: float
    entry: tuple[float, float]
    exit: tuple[float, float]
    tangent_point: tuple[float, float]
    centre1: tuple[float, float]
    centre2: tuple[float, float]
    r1: float
    r2: float
    start1: float
    start2: float
    turn1: float
    turn2: float

    @cached_property
    def b(self) -> float:
        """Radial growth of the spirals per radian (m)."""
        return self.pitch / (2 * math.pi)

    @cached_property
    def length1(self) -> float:
        return self.r1 * abs(self.turn1)

    @cached_property
    def length(self) -> float:
        return self.length1 + self.r2 * abs(self.turn2)

    @cached_property
    def max_curvature(self) -> float:
        """Largest curvature of the path where handles go (theta >= theta_entry, theta_exit)."""
        t = min(self.theta_entry, self.theta_exit)
        spiral = (2 + t * t) / (self.b * (1 + t * t) ** 1.5)  # decreasing in theta
        return max(1 / self.r1, 1 / self.r2, spiral)


def _spiral_tangent(b: float, theta):
    c, s = np.cos(theta), np.sin(theta)
    return b * (c - theta * s), b * (s + theta * c)


def spiral_angle(pitch: float, s: np.ndarray) -> np.ndarray:
    """Polar angle with spiral arc length ``s`` (> 0) from the centre, to rounding.

    Newton's method on s(theta) = s, run to convergence; see :func:`_spiral_angle`.
    """
    return _spiral_angle(require_positive("pitch", pitch) / (2 * math.pi), np.asarray(s, float))


def _spiral_angle(b: float, s: np.ndarray, near: np.ndarray | None = None) -> np.ndarray:
    """:func:`spiral_angle` for ``b = pitch / (2 pi)``, unchecked (the hot path of the chain).

    Newton's method on s(theta) = s, with 2 s / b = theta q + asinh(theta) and
    q = sqrt(1 + theta^2); each step evaluates q once, for s(theta) and for
    s'(theta) = b q. s is increasing and convex, so from any start > 0 the
    first step lands at or above the root and the iterates then fall
    monotonically to it.

    The start: where sqrt(2 s / b) >= 2, the expansion for large theta,
    theta^2 = 2 s / b - 1/2 - ln(2 theta) - 1 / (8 theta^2) + ..., with the
    logarithm taken at sqrt(2 s / b) and corrected to first order (the last
    term taken at theta^2 = 2 s / b); below the root by at most 3.5e-3 of it,
    and 3e-5 from theta = 5 on, so two steps reach rounding. There ``near`` is
    not used.

    Nearer the centre the start is sqrt(2 s / b), which over-estimates the root
    (s(theta) >= b theta^2 / 2), or ``near`` where that is smaller: ``near``
    (NaN where unknown) is a polar angle close to the root, e.g. the root at a
    nearby arc length.

    The stop: once every step is at most 1e-8 theta, the iterate it gave is
    converged to rounding. Newton's error after a step from an error e is
    e^2 s''/(2 s'), with s''/s' = theta / (1 + theta^2) <= min(theta, 1 / theta),
    and e is |step| up to that error itself, so the error left is at most
    5e-17 theta.
    """
    u = 2 * s / b
    theta = np.sqrt(u)
    if theta.size and theta.min() >= 2.0:  # the chain's usual call: no masks
        # the start is below the root (>= 1.53 here) by at most 3.5e-3 of it, so the
        # first step overshoots and the iterates fall to the root: all stay >= 1, where
        # ln(theta + q) is asinh(theta) to rounding, at half its cost
        start = _expansion_start(u, theta)
        return _newton_spiral_angle(b, s, start, lambda theta, q: np.log(theta + q))
    large = theta >= 2.0
    # clipped: the values where theta >= 2, and finite, unused starts elsewhere
    expansion = _expansion_start(np.maximum(u, 4.0), np.maximum(theta, 2.0))
    start = np.where(large, expansion, theta if near is None else np.fmin(theta, near))
    return _newton_spiral_angle(b, s, start, lambda theta, q: np.arcsinh(theta))


def _expansion_start(u: np.ndarray, root_u: np.ndarray) -> np.ndarray:
    """The large-angle start of :func:`_spiral_angle` at u = 2 s / b >= 4 (root_u = sqrt(u))."""
    log = np.log(2 * root_u)
    return np.sqrt(u - 0.5 - log + (0.25 + log) / (2 * u))


def _newton_spiral_angle(b: float, s: np.ndarray, theta: np.ndarray, asinh) -> np.ndarray:
    """Newton's method of :func:`_spiral_angle` from ``theta``; ``asinh(theta, q)``."""
    for _ in range(_MAX_NEWTON):
        q = np.sqrt(1.0 + theta * theta)
        step = (0.5 * b * (theta * q + asinh(theta, q)) - s) / (b * q)
        theta = theta - step
        if (np.abs(step) <= 1e-8 * theta).all():
            return theta
    raise RuntimeError("spiral arc length inversion did not converge")


def _polar_angle(name: str, value: object, b: float, radius: float) -> float:
    """An entry or exit angle checked: finite, in (0, radius / b] (on or inside the disc)."""
    allowed = f"{name} must be in (0, {radius / b}] rad (radius / b: inside the disc)"
    theta = require_positive(name, value, "rad")
    if b * theta > radius * (1 + 1e-12):
        raise ValueError(f"{allowed}, got {value!r}")
    return theta


def _spiral_point(b: float, theta: float) -> np.ndarray:
    return np.array([b * theta * math.cos(theta), b * theta * math.sin(theta)])


def _motion_direction(b: float, theta: float) -> np.ndarray:
    """-p'(theta) / |p'|: the motion at p(theta) on the in-spiral and at -p(theta) on the out."""
    tx, ty = _spiral_tangent(b, theta)
    return -np.array([tx, ty]) / math.hypot(tx, ty)


def construct_s_curve(
    pitch: float,
    radius: float,
    ratio: float,
    entry_theta: float | None = None,
    exit_theta: float | None = None,
) -> SCurve:
    """Solve the tangency conditions of the S-curve numerically (module docstring).

    Parameters
    ----------
    pitch, radius, ratio
        Spiral pitch (m), disc radius (m), r1 / r2; each finite and > 0.
    entry_theta
        Polar angle of the entry p(entry_theta) on the in-spiral, in
        (0, radius / b]; default radius / b (the entry on the disc boundary).
    exit_theta
        Polar angle of the exit -p(exit_theta) on the out-spiral, in
        (0, radius / b]; default ``entry_theta`` (the exit X = -P, the symmetric
        curve of the contest).
    """
    pitch = require_positive("pitch", pitch)
    b = pitch / (2 * math.pi)
    radius = require_positive("radius", radius)
    k = require_positive("ratio", ratio)
    theta = (
        radius / b if entry_theta is None else _polar_angle("entry_theta", entry_theta, b, radius)
    )
    theta_x = theta if exit_theta is None else _polar_angle("exit_theta", exit_theta, b, radius)
    entry = _spiral_point(b, theta)
    exit_ = -_spiral_point(b, theta_x)
    move_in = _motion_direction(b, theta)
    move_out = _motion_direction(b, theta_x)  # d(-p)/dtheta at the exit
    n1 = np.array([move_in[1], -move_in[0]])  # right of the motion: clockwise arc
    n2 = np.array([-move_out[1], move_out[0]])  # left of the motion: counter-clockwise arc

    def mismatch(r2: float) -> float:
        return float(np.linalg.norm(entry + k * r2 * n1 - exit_ - r2 * n2) - (1 + k) * r2)

    hi = radius
    while mismatch(hi) >= 0:
        hi *= 2
        if hi > 1e12 * radius:
            raise ValueError("no S-curve: the tangency equation has no root")
    r2 = bisect_root(mismatch, 0.0, hi)
    c1, c2 = entry + k * r2 * n1, exit_ + r2 * n2
    joint = c1 + k * r2 * (c2 - c1) / np.linalg.norm(c2 - c1)

    def angle(v: np.ndarray) -> float:
        return math.atan2(v[1], v[0])

    start1, end1 = angle(entry - c1), angle(joint - c1)
    start2, end2 = angle(joint - c2), angle(exit_ - c2)
    return SCurve(
        pitch=pitch,
        theta_entry=theta,
        s_entry=float(spiral.arc_length(pitch, theta)),
        theta_exit=theta_x,
        s_exit=float(spiral.arc_length(pitch, theta_x)),
        entry=(float(entry[0]), float(entry[1])),
        exit=(float(exit_[0]), float(exit_[1])),
        tangent_point=(float(joint[0]), float(joint[1])),
        centre1=(float(c1[0]), float(c1[1])),
        centre2=(float(c2[0]), float(c2[1])),
        r1=k * r2,
        r2=r2,
        start1=start1,
        start2=start2,
        turn1=-((start1 - end1) % (2 * math.pi)),
        turn2=(end2 - start2) % (2 * math.pi),
    )


def _pieces(curve: SCurve, u: np.ndarray):
    """Masks of the four pieces: in-spiral, arc 1, arc 2, out-spiral."""
    inward = u >= 0
    outward = u < -curve.length
    first = ~inward & (u >= -curve.length1)
    second = ~inward & ~outward & ~first
    return inward, first, second, outward


def _spiral_sample(
    curve: SCurve, s: np.ndarray, sign: float, near: np.ndarray | None = None
) -> tuple[np.ndarray, ...]:
    """Points ``sign * p(theta)``, unit tangents ``p'(theta) / |p'|`` and theta at spiral
    arc length s (``near``: as for :func:`_spiral_angle`)."""
    theta = _spiral_angle(curve.b, s, near)
    return (*_spiral_sample_at(curve.b, theta, sign), theta)


def _spiral_sample_at(b: float, theta: np.ndarray, sign: float) -> tuple[np.ndarray, ...]:
    """Points ``sign * p(theta)`` and unit tangents ``p'(theta) / |p'|`` at polar angle theta."""
    c, sn = np.cos(theta), np.sin(theta)
    r = b * theta
    ax, ay = b * (c - theta * sn), b * (sn + theta * c)
    norm = np.sqrt(ax * ax + ay * ay)
    if sign > 0:  # the in-spiral: 1 * x is x
        return r * c, r * sn, ax / norm, ay / norm
    return -(r * c), -(r * sn), ax / norm, ay / norm


def _sample(curve: SCurve, u: np.ndarray) -> tuple[np.ndarray, ...]:
    """Points (x, y) and unit tangents dp/du (tx, ty) at ``u`` (any shape).

    The tangent points towards the tail, against the motion. On both spirals
    theta grows with the distance from the S-curve; on the out-spiral the point
    is -p(theta) and theta falls as u grows, so there too dp/du = p' / |p'|.
    """
    return _sample_near(curve, u)[:4]


def _sample_near(
    curve: SCurve, u: np.ndarray, near: np.ndarray | None = None
) -> tuple[np.ndarray, ...]:
    """:func:`_sample`, and the spirals' polar angle theta at ``u`` (NaN on the arcs).

    ``near`` (the shape of ``u``) holds polar angles close to the spiral's at each
    ``u`` where known, NaN elsewhere: the angles of a nearby sample, which may start
    the inversion near the centre (:func:`_spiral_angle`). When every ``u`` is on one piece (most
    calls of the chain: a spiral, or one arc near the S-curve) the pieces are not
    masked; empty pieces are skipped.
    """
    u = np.asarray(u, float)
    if u.size:
        lo, hi = u.min(), u.max()
        if lo >= 0:
            return _spiral_sample(curve, curve.s_entry + u, 1.0, near)
        if hi < -curve.length:
            return _spiral_sample(curve, curve.s_exit - u - curve.length, -1.0, near)
        # One arc only (as _pieces would split it): most calls near the S-curve
        if lo >= -curve.length1 and hi < 0:
            return (*_arc_sample(curve, u, 1), np.full(u.shape, np.nan))
        if lo >= -curve.length and hi < -curve.length1:
            return (*_arc_sample(curve, u, 2), np.full(u.shape, np.nan))
    x, y, tx, ty = (np.empty(u.shape) for _ in range(4))
    theta = np.full(u.shape, np.nan)
    inward, first, second, outward = _pieces(curve, u)
    for mask, sign, shift in ((inward, 1.0, False), (outward, -1.0, True)):
        if not mask.any():
            continue
        s = curve.s_exit - u[mask] - curve.length if shift else curve.s_entry + u[mask]
        start = None if near is None else near[mask]
        x[mask], y[mask], tx[mask], ty[mask], theta[mask] = _spiral_sample(curve, s, sign, start)
    for mask, which in ((first, 1), (second, 2)):
        if mask.any():
            x[mask], y[mask], tx[mask], ty[mask] = _arc_sample(curve, u[mask], which)
    return x, y, tx, ty, theta


def _arc_sample(curve: SCurve, u: np.ndarray, which: int) -> tuple[np.ndarray, ...]:
    """Points and unit tangents dp/du at ``u``, all on arc ``which`` (1 or 2).

    u runs against the travel (u = 0 at the entry, u = -length1 at the joint): arc 1
    (clockwise, ``turn1 < 0``) is at polar angle phi = start1 + u / r1 about its centre,
    so dp/du = (-sin, cos)(phi); arc 2 (counter-clockwise) at
    phi = start2 - (u + length1) / r2, so dp/du = (sin, -cos)(phi).
    """
    if which == 1:
        phi = curve.start1 + u / curve.r1
        c, s = np.cos(phi), np.sin(phi)
        return curve.centre1[0] + curve.r1 * c, curve.centre1[1] + curve.r1 * s, -s, c
    phi = curve.start2 + (-u - curve.length1) / curve.r2
    c, s = np.cos(phi), np.sin(phi)
    return curve.centre2[0] + curve.r2 * c, curve.centre2[1] + curve.r2 * s, s, -c


def points(curve: SCurve, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points (x, y) of the path at parameters ``u`` (any shape)."""
    x, y, _, _ = _sample(curve, u)
    return x, y


def tangents(curve: SCurve, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit tangents dp/du at ``u`` (pointing towards the tail, away from the motion)."""
    _, _, tx, ty = _sample(curve, u)
    return tx, ty


def _distance_and_slope(
    curve: SCurve, w: np.ndarray, px: np.ndarray, py: np.ndarray, near: np.ndarray | None = None
):
    """f(w) = |p(w) - p_front|, df/dw, the sample (x, y, tx, ty) of the path at w and the
    spirals' polar angles there (``near``: as for :func:`_sample_near`)."""
    qx, qy, tx, ty, theta = _sample_near(curve, w, near)
    dx, dy = qx - px, qy - py
    f = np.sqrt(dx * dx + dy * dy)  # not np.hypot: 7 times slower, no overflow to guard
    return f, (dx * tx + dy * ty) / f, (qx, qy, tx, ty), theta


def _bounded_step(gap: np.ndarray, slope: np.ndarray, d: float, bound: float) -> np.ndarray:
    """The larger safe tracing step: the gap, or the curvature bound's (module docstring).

    h_K = 2 gap / (c + sqrt(c^2 + 2 K gap)) is the positive root of K h^2 / 2 + c h = gap,
    written without cancellation for c >= 0 (for c < 0 the denominator is still no smaller
    than about 0.4 |c|: f <= d behind lo and f'' >= -kappa make gap >= c^2 / (2 kappa)); it
    is used only as far as f stays >= d/2. The gaps are those of entries not stalled
    (> :data:`_STALLED_TRACE`), so the denominator is positive.
    """
    h = 2 * gap / (slope + np.sqrt(slope * slope + 2 * bound * gap))
    return np.maximum(gap, np.minimum(h, 0.5 * d - gap))


def _next_handle(
    curve: SCurve,
    u: np.ndarray,
    d: float,
    px: np.ndarray,
    py: np.ndarray,
    max_trace: int = _MAX_TRACE,
) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    """Smallest w > u with |p(w) - p(u)| = d, for every entry of ``u``.

    ``(px, py)`` is p(u). Returns w and the sample (x, y, tx, ty) of the path at w,
    which the chain reuses as the next handle's front point. Where the root is on
    the handle's own arc it is the circle's (:func:`_same_arc_root`); the others are
    traced (:func:`_traced_root`). Every root is accepted on the residual at it.
    """
    w = _same_arc_root(curve, u, d)
    traced = np.isnan(w)
    theta = None
    if traced.all():
        w, theta = _traced_root(curve, u, d, px, py, max_trace)
    elif traced.any():
        theta = np.full(u.shape, np.nan)
        rows = np.flatnonzero(traced)
        w[rows], theta[rows] = _traced_root(curve, u[rows], d, px[rows], py[rows], max_trace)
    f, _, sample, _ = _distance_and_slope(curve, w, px, py, theta)
    if not (np.abs(f - d) <= _ROOT_TOL).all():
        raise RuntimeError("Newton's method did not converge to the nearest root")
    return w, sample


def _same_arc_root(curve: SCurve, u: np.ndarray, d: float) -> np.ndarray:
    """The nearest root behind each handle where it is on the handle's own arc; NaN elsewhere.

    Behind a handle at u on an arc of radius r the path is the arc's circle up to
    the arc's end, and there the chord to the handle is 2 r sin((w - u) / (2 r)),
    increasing in w up to w - u = pi r. If d < 2 r it reaches d first at
    w = u + 2 r asin(d / (2 r)), and if that is still on the arc it is the nearest
    root: the chord is below d on (u, w).
    """
    w = np.full(u.shape, np.nan)
    for r, start, end in (
        (curve.r1, -curve.length1, 0.0),
        (curve.r2, -curve.length, -curve.length1),
    ):
        if d >= 2 * r:
            continue
        offset = 2 * r * math.asin(d / (2 * r))
        on = (u >= start) & (u <= end - offset)
        if on.any():
            w[on] = u[on] + offset
    return w


def _traced_root(
    curve: SCurve, u: np.ndarray, d: float, px: np.ndarray, py: np.ndarray, max_trace: int
) -> tuple[np.ndarray, np.ndarray]:
    """The nearest root w behind each handle by sphere tracing and Newton's method, and the
    spirals' polar angles at the last point evaluated before w (NaN on the arcs): a start
    for the inversion at w (:func:`_spiral_angle`'s ``near``).

    Newton's method starts at the point where the tracing stopped, from the residual
    already evaluated there. Each evaluation hands the spirals' inversion the polar
    angles of the one before at the same entries (``theta``): they move by a tracing or
    Newton step. (They start it only near the centre, where sqrt(2 s / b) < 2; elsewhere
    it ignores them and starts from its expansion, two steps from the root.)
    """
    if not u.size:  # no entry: nothing to trace (and nothing stalls)
        return u + d, np.full(u.shape, np.nan)
    bound = 2 / d + curve.max_curvature
    lo = u + d
    f, slope, _, theta = _distance_and_slope(curve, lo, px, py)
    # Only the entries not yet safe move, so only they are traced on (a safe entry's
    # residual would come out the same at every step), in arrays of their own: an
    # entry's values go back to the whole arrays when it becomes safe.
    moving = None  # the moving entries' indices; None while that is every entry
    lo_m, px_m, py_m, theta_m, f_m, slope_m = lo, px, py, theta, f, slope
    for steps in range(max_trace):
        gap = np.maximum(d - f_m, 0.0)
        safe = (slope_m > 0) & (gap <= 0.5 * d) & (gap <= slope_m * slope_m / (4 * bound))
        if safe.any():
            if moving is None:
                lo, f, slope, theta = lo_m, f_m, slope_m, theta_m
            else:
                done = moving[safe]
                lo[done], f[done], slope[done], theta[done] = (
                    lo_m[safe],
                    f_m[safe],
                    slope_m[safe],
                    theta_m[safe],
                )
            if safe.all():
                break
            keep = ~safe
            moving = np.flatnonzero(keep) if moving is None else moving[keep]
            gap, slope_m, lo_m = gap[keep], slope_m[keep], lo_m[keep]
            px_m, py_m, theta_m = px_m[keep], py_m[keep], theta_m[keep]
        stalled = gap <= _STALLED_TRACE
        if stalled.all():
            raise RuntimeError(
                f"sphere tracing stalled at a double root (|f - d| <= {_STALLED_TRACE:g} m) "
                f"after {steps} steps"
            )
        if steps >= _PLAIN_TRACE:  # a stalled entry keeps the gap: rounding would carry it past
            free = ~stalled
            gap[free] = _bounded_step(gap[free], slope_m[free], d, bound)
        lo_m = lo_m + gap
        f_m, slope_m, _, theta_m = _distance_and_slope(curve, lo_m, px_m, py_m, theta_m)
    else:
        raise RuntimeError(f"sphere tracing did not reach the nearest root in {max_trace} steps")
    w = lo
    for i in range(_MAX_NEWTON):
        if i:
            f, slope, _, theta = _distance_and_slope(curve, w, px, py, theta)
        step = (d - f) / slope
        w = w + step
        # Taylor with |f''| <= bound: |f(w) - d| <= bound step^2 / 2 after this step, so
        # once that is far below _ROOT_TOL another step would only confirm it (the
        # evaluation below checks the residual either way)
        if (np.abs(step) <= _NEWTON_STEP_TOL).all() or (
            bound * step * step <= 2 * _PREDICTED_RESIDUAL
        ).all():
            break
    if not (w >= lo).all():
        raise RuntimeError("Newton's method did not converge to the nearest root")
    return w, theta


def _chain_sampled(
    curve: SCurve,
    link_lengths: np.ndarray,
    times: np.ndarray,
    head_speed: float,
    max_trace: int = _MAX_TRACE,
) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    """:func:`chain`, and the sample (x, y, tx, ty) of the path at every handle.

    The chain is solved link by link, vectorised over time. A time (a column)
    whose handle is on the in-spiral may leave the sphere tracing for good
    (:meth:`_InSpiralTail.worth_joining`): the handles behind it are then stepped
    in polar angles (module docstring), and their u and samples are read off those
    angles once, at the end.
    """
    d = np.asarray(link_lengths, float)
    if d.ndim != 1 or d.size == 0 or not np.all(np.isfinite(d) & (d > 0)):
        raise ValueError("link_lengths must be a non-empty 1-D array of finite values > 0")
    t = np.asarray(times, float)
    if t.ndim != 1 or not np.all(np.isfinite(t)):
        raise ValueError("times must be a 1-D array of finite values")
    u = np.empty((d.size + 1, t.size))
    sample = tuple(np.empty((d.size + 1, t.size)) for _ in range(4))
    u[0] = -require_positive("head_speed", head_speed) * t
    front = _sample(curve, u[0])
    for part, values in zip(sample, front, strict=True):
        part[0] = values
    traced = np.arange(t.size)  # the columns whose handle k is not on the in-spiral
    spiral_tail = _InSpiralTail(curve, d, t.size)
    for k in range(d.size):
        columns = slice(None) if traced.size == t.size else traced  # whole rows: not gathered
        row = u[k, columns]
        joined = row >= 0
        if spiral_tail.worth_joining(joined):
            spiral_tail.join(k, traced[joined], row[joined])
            traced, columns, row = traced[~joined], traced[~joined], row[~joined]
            front = tuple(values[~joined] for values in front)
        spiral_tail.step(k)
        if not traced.size:
            continue
        u[k + 1, columns], front = _next_handle(
            curve, row, float(d[k]), front[0], front[1], max_trace
        )
        for part, values in zip(sample, front, strict=True):
            part[k + 1, columns] = values
    spiral_tail.fill(u, sample)
    return u, sample


class _InSpiralTail:
    """The handles of a chain behind a handle on the in-spiral, in polar angles.

    Behind a handle on the in-spiral (u >= 0) the path is the in-spiral further
    out, so the rest of the chain is the spiral's: each link is Task 1's step in
    polar angle (``reference.step_behind``, whose nearest root is proven there),
    without inverting the arc length at every step. A column joins at a handle k
    it has on the in-spiral (the first one, once :data:`_JOIN_COLUMNS` columns or
    every column still traced are there) and is stepped over every later link.
    """

    def __init__(self, curve: SCurve, links: np.ndarray, columns: int) -> None:
        self.curve, self.links = curve, links
        self.theta = np.full((links.size + 1, columns), np.nan)
        self.first = np.full(columns, links.size + 1)  # the handle each column joined at
        self.columns = np.empty(0, dtype=np.intp)
        self.hi = self.lo = np.empty(0)

    def worth_joining(self, on_spiral: np.ndarray) -> bool:
        """Whether the columns traced so far with ``on_spiral`` handles should join now.

        A step costs about 0.1 ms per call and 0.06 us per column, a traced one
        0.23 ms and 0.24 us: stepping pays once some :data:`_JOIN_COLUMNS` columns
        share the calls, or when no column is left to trace.
        """
        if self.columns.size or on_spiral.all():
            return bool(on_spiral.any())
        return int(np.count_nonzero(on_spiral)) >= _JOIN_COLUMNS

    def join(self, k: int, columns: np.ndarray, u: np.ndarray) -> None:
        """Columns whose handle ``k`` is on the in-spiral at ``u`` (>= 0) from now on."""
        theta = _spiral_angle(self.curve.b, self.curve.s_entry + u)
        self.columns = np.concatenate([self.columns, columns])
        self.hi = np.concatenate([self.hi, theta])
        self.lo = np.concatenate([self.lo, np.zeros(theta.size)])
        self.first[columns] = k

    def step(self, k: int) -> None:
        """Handle k + 1 of every joined column, from handle k over link k."""
        if self.columns.size:
            self.hi, self.lo = spiral.step_behind(
                self.curve.b, self.hi, self.lo, float(self.links[k])
            )
            self.theta[k + 1, self.columns] = self.hi

    def fill(self, u: np.ndarray, sample: tuple[np.ndarray, ...]) -> None:
        """u and the samples (x, y, tx, ty) of the stepped handles, in place.

        Each stepped link is accepted as a traced one is: its two handles ``d``
        apart to :data:`_ROOT_TOL` (the first from its join, traced or stepped).
        """
        if not self.columns.size:
            return
        rows = np.arange(self.theta.shape[0])[:, None]
        stepped = rows > self.first
        theta = self.theta[stepped]
        u[stepped] = spiral.arc_length_b(self.curve.b, theta) - self.curve.s_entry
        for part, values in zip(sample, _spiral_sample_at(self.curve.b, theta, 1.0), strict=True):
            part[stepped] = values
        x, y = sample[0], sample[1]
        dx, dy = np.diff(x, axis=0), np.diff(y, axis=0)
        missed = np.abs(np.sqrt(dx * dx + dy * dy) - self.links[:, None])[stepped[1:]]
        if not (missed <= _ROOT_TOL).all():  # the same acceptance as a traced handle's
            raise RuntimeError(f"the in-spiral chain misses a link by {missed.max():.3e} m")


def chain_with_rates(
    curve: SCurve,
    link_lengths: np.ndarray,
    times: np.ndarray,
    head_speed: float,
    max_trace: int = _MAX_TRACE,
) -> tuple[np.ndarray, ...]:
    """Path parameters u, points (x, y) and rates -du/dt of all handles, from one chain solve.

    Each of shape (n_links + 1, n_times); a rate is > 0 while its handle moves the
    head's way, and its absolute value is the handle's speed (rigid-bench rule).
    The same numbers as :func:`chain`, :func:`points` and :func:`rigid_bench_speeds`
    (with signs), without evaluating the path at the handles twice. ``max_trace``
    caps the sphere-tracing steps per traced handle (RuntimeError beyond; the
    handles behind one on the in-spiral are not traced): a caller that only asks
    whether the chain folds near a moment can give up sooner.
    """
    u, sample = _chain_sampled(curve, link_lengths, times, head_speed, max_trace)
    return u, sample[0], sample[1], _rigid_bench_rates(curve, u, head_speed, sample)


def chain(
    curve: SCurve, link_lengths: np.ndarray, times: np.ndarray, head_speed: float
) -> np.ndarray:
    """Path parameters of all handles, handle by handle, vectorised over time.

    Parameters
    ----------
    curve
        The path.
    link_lengths
        Distance between handles k and k + 1 (m), each > 0.
    times
        Times (s); the head is at u = -head_speed * t (at the entry at t = 0).
    head_speed
        Speed of the head along the path (m/s), > 0.

    Returns
    -------
    numpy.ndarray, shape (n_links + 1, n_times)
    """
    return _chain_sampled(curve, link_lengths, times, head_speed)[0]


def rigid_bench_speeds(curve: SCurve, u: np.ndarray, head_speed: float) -> np.ndarray:
    """Handle speeds from the rigid-bench rule, shape of ``u`` (handles first)."""
    return np.abs(_rigid_bench_rates(curve, u, head_speed))


def _rigid_bench_rates(
    curve: SCurve, u: np.ndarray, head_speed: float, sample: tuple | None = None
) -> np.ndarray:
    """-du/dt of every handle (> 0: moving the head's way) by the rigid-bench rule.

    ``sample`` is the path's (x, y, tx, ty) at ``u`` if the caller has it already.
    """
    u = np.asarray(u, float)
    x, y, tx, ty = _sample(curve, u) if sample is None else sample
    ex, ey = x[:-1] - x[1:], y[:-1] - y[1:]
    ratio = (tx[:-1] * ex + ty[:-1] * ey) / (tx[1:] * ex + ty[1:] * ey)
    rate = np.empty(u.shape)
    rate[0] = require_positive("head_speed", head_speed)
    rate[1:] = rate[0] * np.cumprod(ratio, axis=0)
    return rate


def motion(curve: SCurve, link_lengths: np.ndarray, head_speed: float) -> TurnaroundMotion:
    """``motion(times) -> (x, y, vx, vy)`` of all handles, for the exact certificate.

    The velocity of a handle is its rate times the unit tangent, against the
    tangent's direction (the tangent points towards the tail). The points and
    tangents are those the chain solver evaluated at the handles.
    """
    return TurnaroundMotion(curve, np.asarray(link_lengths, float), float(head_speed))


@dataclass(frozen=True, eq=False)
class TurnaroundMotion:
    """The motion of :func:`motion`, a picklable callable value.

    :meth:`front` gives the first handles only: the chain is solved from the
    head backwards, so they are the first rows of the whole chain's arrays, bit
    for bit, for a fraction of the work (the certificate's refinement rounds
    need the benches up to the farthest one of their open pairs only).
    """

    curve: SCurve
    link_lengths: np.ndarray
    head_speed: float

    def __call__(self, times: np.ndarray):
        return self.front(times, self.link_lengths.size + 1)

    def front(self, times: np.ndarray, handles: int):
        """``(x, y, vx, vy)`` of the first ``handles`` handles, head first.

        Raises
        ------
        ValueError
            If ``handles`` is not an integer in [2, n_handles].
        """
        links = spiral.front_links(self.link_lengths, handles)
        t = np.asarray(times, float)
        u, sample = _chain_sampled(self.curve, links, t, self.head_speed)
        x, y, tx, ty = sample
        rate = _rigid_bench_rates(self.curve, u, self.head_speed, sample)
        return x, y, -rate * tx, -rate * ty


def finite_difference_speeds(
    curve: SCurve,
    link_lengths: np.ndarray,
    times: np.ndarray,
    head_speed: float,
    h: float = 1e-4,
) -> np.ndarray:
    """Speeds |p(t + h) - p(t - h)| / (2 h) of every handle (central differences)."""
    h = require_positive("h", h)
    t = np.asarray(times, float)
    u = chain(curve, link_lengths, np.concatenate([t - h, t + h]), head_speed)
    x, y = points(curve, u)
    m = t.size
    return np.hypot(x[:, m:] - x[:, :m], y[:, m:] - y[:, :m]) / (2 * h)
