r"""Task 4's path: in-spiral, S-curve of two tangent circular arcs, out-spiral.

The in-spiral is r = b theta (b = pitch / (2 pi)), travelled clockwise along
decreasing theta; the out-spiral is its point reflection q(theta) = -p(theta),
travelled counter-clockwise along increasing theta. Inside the disc of radius
R the head leaves the in-spiral at the entry point P = p(theta_E) (default:
b theta_E = R) and joins the out-spiral at the exit point X = -P, along two
arcs of radii r1 = k r2 and r2 (k: the ratio), tangent to each other, the
first tangent to the in-spiral at P, the second to the out-spiral at X.

Construction (closed form)
--------------------------
With e_r = (cos theta_E, sin theta_E), e_t = (-sin theta_E, cos theta_E) and
w = sqrt(1 + theta_E^2), the in-spiral's tangent is p' = b (e_r + theta_E e_t),
so the direction of motion at P is T = -(e_r + theta_E e_t) / w. On the
out-spiral q' = -p', so at X the direction of motion is T again: entry and exit
have parallel, equal tangents. Let n = (e_t - theta_E e_r) / w (T turned
clockwise by 90 degrees) and D = X - P = -2P (the chord, |D| = 2 r_E with
r_E = b theta_E). Then

    D . T = 2 r_E / w > 0,    D . n = 2 r_E theta_E / w > 0.

Arc 1 turns clockwise (towards n) around C1 = P + r1 n; arc 2 turns
counter-clockwise around C2 = X - r2 n, which makes it tangent to T at X.
External tangency, |C2 - C1| = r1 + r2 =: S, with C2 - C1 = D - S n, squares to
|D|^2 - 2 S D.n + S^2 = S^2: the quadratic terms cancel and

    S = |D|^2 / (2 D . n) = r_E w / theta_E,   r2 = S / (1 + k),   r1 = k S / (1 + k),

a linear equation with one positive root for every theta_E > 0: the
construction never fails. The arcs touch at J = C1 + r1 (C2 - C1) / S =
P + r1 (n + (D - S n) / S) = P + k/(1 + k) D, i.e. J = P (1 - k) / (1 + k), on the
chord, dividing it k : 1.

Turning angles. Let alpha be the angle between T and D: cos alpha = 1 / w,
sin alpha = theta_E / w, so alpha = arctan theta_E in (0, pi/2). Seen from C1
the arc runs from the radius -n to the radius (C2 - C1) / S; their angle phi
has cos phi = 1 - D.n / S = 1 - 2 sin^2 alpha = cos 2 alpha and
sin phi = D.T / S = sin 2 alpha, so arc 1 turns by -2 alpha (clockwise). The
exit tangent equals the entry tangent, so arc 2 turns back by +2 alpha.

Length, and why the ratio does not matter
-----------------------------------------
    L = 2 alpha r1 + 2 alpha r2 = 2 alpha S = |D| alpha / sin alpha
      = 2 b sqrt(1 + theta_E^2) arctan(theta_E).

Neither S nor alpha involves k: with entry and exit fixed, **every ratio gives
the same length** (only the split r1 : r2 and the tangent point move). For the
default entry (r_E = R, theta_E = 2 pi R / pitch) this is
L = 2 R sqrt(1 + theta_E^2) arctan(theta_E) / theta_E; the contest's pitch
1.7 m and R = 4.5 m give L = 13.621 m for k = 2, and the same to rounding for
k = 0.5, 1, 3 or 10 (``tests/test_turnaround.py``). The S-curve gets shorter
only by moving the entry inwards: L grows strictly with theta_E.

The curve stays in the disc. Along circle 1 the distance to the centre O has
one maximum (at the point F farthest from O) and one minimum. At P it falls
under the clockwise motion (T . e_r = -1 / w < 0), so F lies less than half a
turn counter-clockwise of P, and the clockwise arc 1, turning 2 alpha < pi,
never reaches it: its largest distance is at an end, r_E at P or
|J| = r_E |1 - k| / (1 + k) < r_E. Arc 2 is the same seen backwards from X.

The path parameter
------------------
:class:`TurnaroundPath` uses the arc length u measured backwards from P, so u
grows from the head towards the tail: u >= 0 on the in-spiral, -L <= u <= 0 on
the arcs (arc 1 first), u <= -L on the out-spiral. On a spiral arc length to
polar angle has no closed form; :func:`spiral_polar_angle` inverts
s(theta) = (b / 2)(theta sqrt(1 + theta^2) + asinh theta) by Newton's method.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from formulation.paths import ArchimedeanSpiral, Expr
from formulation.validation import require_positive

SPIRAL_NEWTON_STEPS = 3
"""Unrolled Newton steps of :func:`spiral_polar_angle` (machine precision, see there)."""
SPIRAL_SERIES_ORDER = 4
"""Derivatives of :func:`spiral_polar_angle` that its series about a given root keeps exact:
the design's Hessian of a peak's acceleration rows differentiates the path point four
times (``formulation.turnaround_design``)."""
MIN_ENTRY_THETA = 2.0
"""Smallest entry polar angle (rad) for :class:`TurnaroundPath`: every spiral point of
the path has theta >= the entry's, and from 2 rad on :func:`spiral_polar_angle` is
exact to rounding."""

MAX_RADIUS = 1000.0
"""Largest disc radius (m) accepted: far beyond any dragon, and far below overflow."""

_SPIRAL = ArchimedeanSpiral(1.0)  # its expressions read the pitch from q, not from itself
_ARC_FIELDS = 5  # centre x, centre y, radius, start angle, signed turn


@dataclass(frozen=True)
class Arc:
    """A circular arc, traversed from ``start_angle`` through ``turn`` radians.

    Attributes
    ----------
    centre
        Centre (x, y) in metres.
    radius
        Radius in metres.
    start_angle
        Polar angle of the start point seen from the centre (rad).
    turn
        Signed turning angle (rad): negative clockwise, positive
        counter-clockwise; it is also the change of the tangent's direction.
    """

    centre: tuple[float, float]
    radius: float
    start_angle: float
    turn: float

    @property
    def length(self) -> float:
        """Arc length (m)."""
        return self.radius * abs(self.turn)

    def point(self, fraction: float) -> tuple[float, float]:
        """Point after ``fraction`` (0..1) of the arc."""
        angle = self.start_angle + fraction * self.turn
        return (
            self.centre[0] + self.radius * math.cos(angle),
            self.centre[1] + self.radius * math.sin(angle),
        )

    def as_dict(self) -> dict:
        """Plain numbers for a JSON summary."""
        return {
            "centre_m": list(self.centre),
            "radius_m": self.radius,
            "start_angle_rad": self.start_angle,
            "turning_angle_rad": self.turn,
            "turning_angle_deg": math.degrees(self.turn),
            "direction": "clockwise" if self.turn < 0 else "counter-clockwise",
            "length_m": self.length,
        }


@dataclass(frozen=True)
class TurnaroundGeometry:
    """The S-curve between the in-spiral and the out-spiral (module docstring).

    Attributes
    ----------
    pitch, radius, ratio
        Spiral pitch (m), disc radius R (m), r1 / r2.
    entry_theta, exit_theta
        Polar angles (rad) of the entry point P = p(theta_E) on the in-spiral
        and of the exit point X = -p(theta_X) on the out-spiral; the contest's
        S-curve has theta_X = theta_E, i.e. X = -P.
    entry, exit, tangent_point
        P, X and the point J where the arcs touch (m).
    arc1, arc2
        The first arc (radius ratio * r2, clockwise) and the second.
    """

    pitch: float
    radius: float
    ratio: float
    entry_theta: float
    entry: tuple[float, float]
    exit: tuple[float, float]
    tangent_point: tuple[float, float]
    arc1: Arc
    arc2: Arc
    exit_theta: float | None = None

    def __post_init__(self) -> None:
        if self.exit_theta is None:
            object.__setattr__(self, "exit_theta", self.entry_theta)

    @property
    def symmetric(self) -> bool:
        """Whether the exit mirrors the entry (X = -P), as in the contest."""
        return self.exit_theta == self.entry_theta

    @property
    def length(self) -> float:
        """Total length of the S-curve (m)."""
        return self.arc1.length + self.arc2.length

    @property
    def b(self) -> float:
        """Radial growth of the spirals per radian, pitch / (2 pi) (m)."""
        return self.pitch / (2 * math.pi)

    @property
    def joints(self) -> tuple[float, float, float]:
        """Path parameters of entry, tangent point and exit: 0, -L1, -L."""
        return 0.0, -self.arc1.length, -self.length

    def path_params(self) -> np.ndarray:
        """The shape constants ``q`` of :class:`TurnaroundPath` (layout: its ``params``)."""
        arcs = [(*a.centre, a.radius, a.start_angle, a.turn) for a in (self.arc1, self.arc2)]
        return np.array([self.pitch, self.entry_theta, *arcs[0], *arcs[1], self.exit_theta], float)

    def as_dict(self) -> dict:
        """Plain numbers for a JSON summary."""
        return {
            "pitch_m": self.pitch,
            "disc_radius_m": self.radius,
            "ratio": self.ratio,
            "entry_polar_angle_rad": self.entry_theta,
            "exit_polar_angle_rad": self.exit_theta,
            "length_m": self.length,
            "length_formula_m": (
                s_curve_length(self.pitch, self.radius, self.entry_theta)
                if self.symmetric
                else None
            ),
            "entry_m": list(self.entry),
            "tangent_point_m": list(self.tangent_point),
            "exit_m": list(self.exit),
            "arc1": self.arc1.as_dict(),
            "arc2": self.arc2.as_dict(),
        }


def _entry_theta(
    b: float, radius: float, entry_theta: float | None, name: str = "entry_theta"
) -> float:
    limit = radius / b
    if entry_theta is None:
        return limit
    theta = require_positive(name, entry_theta, "rad")
    point = "entry" if name == "entry_theta" else "exit"
    if theta > limit * (1 + 1e-12):
        raise ValueError(
            f"{name} must be in (0, radius / b] = (0, {limit:.12g}] rad: the {point} point "
            f"must lie inside the disc of radius {radius} m, got {entry_theta!r} "
            f"(radius {b * theta:.6g} m)"
        )
    return min(theta, limit)


def s_curve(
    pitch: float,
    radius: float,
    ratio: float,
    entry_theta: float | None = None,
    exit_theta: float | None = None,
) -> TurnaroundGeometry:
    """Construct the S-curve in closed form (derivation in the module docstring).

    Parameters
    ----------
    pitch
        Pitch of the in-spiral (m), finite and > 0.
    radius
        Radius R of the turnaround disc (m), finite and > 0.
    ratio
        r1 / r2, finite and > 0 (the contest: 2).
    entry_theta
        Polar angle (rad) of the entry point on the in-spiral, in
        (0, R / b]; default R / b, where the in-spiral meets the disc boundary.
    exit_theta
        Polar angle (rad) of the exit point -p(theta_X) on the out-spiral, in
        (0, R / b]; default: the entry's, the contest's X = -P. Another exit
        gives the general biarc of :mod:`formulation.biarc`.

    Raises
    ------
    ValueError
        For a parameter outside its range; the message names it and the range.
        For any valid input the construction exists (S > 0 for every
        theta_E > 0), so there is no further failure mode.
    """
    pitch = require_positive("pitch", pitch, "m")
    radius = require_positive("radius", radius, "m", MAX_RADIUS)
    ratio = require_positive("ratio", ratio)
    b = pitch / (2 * math.pi)
    theta = _entry_theta(b, radius, entry_theta)
    if exit_theta is not None:
        exit_theta = _entry_theta(b, radius, exit_theta, "exit_theta")
        if exit_theta != theta:
            return _general_s_curve(pitch, radius, ratio, theta, exit_theta)
    r_entry = b * theta
    w = math.hypot(1.0, theta)
    cos_t, sin_t = math.cos(theta), math.sin(theta)
    entry = np.array([r_entry * cos_t, r_entry * sin_t])
    normal = np.array([-sin_t - theta * cos_t, cos_t - theta * sin_t]) / w
    total = r_entry * w / theta  # S = r1 + r2 = |D|^2 / (2 D.n)
    r2 = total / (1 + ratio)
    r1 = ratio * r2
    c1 = entry + r1 * normal
    c2 = -entry - r2 * normal
    tangent_point = entry * (1 - ratio) / (1 + ratio)
    turn = 2 * math.atan(theta)
    arc1 = Arc(_pair(c1), r1, math.atan2(-normal[1], -normal[0]), -turn)
    start2 = tangent_point - c2
    arc2 = Arc(_pair(c2), r2, math.atan2(start2[1], start2[0]), turn)
    return TurnaroundGeometry(
        pitch=pitch,
        radius=radius,
        ratio=ratio,
        entry_theta=theta,
        entry=_pair(entry),
        exit=_pair(-entry),
        tangent_point=_pair(tangent_point),
        arc1=arc1,
        arc2=arc2,
    )


def _general_s_curve(
    pitch: float, radius: float, ratio: float, entry_theta: float, exit_theta: float
) -> TurnaroundGeometry:
    """The biarc of :mod:`formulation.biarc` between p(entry_theta) and -p(exit_theta)."""
    from formulation.biarc import biarc_constants_function

    c = np.asarray(biarc_constants_function()(pitch, entry_theta, exit_theta, ratio)).ravel()
    b = pitch / (2 * math.pi)
    entry = b * entry_theta * np.array([math.cos(entry_theta), math.sin(entry_theta)])
    exit_ = -b * exit_theta * np.array([math.cos(exit_theta), math.sin(exit_theta)])
    return TurnaroundGeometry(
        pitch=pitch,
        radius=radius,
        ratio=ratio,
        entry_theta=entry_theta,
        entry=_pair(entry),
        exit=_pair(exit_),
        tangent_point=(float(c[10]), float(c[11])),
        arc1=Arc((float(c[0]), float(c[1])), float(c[2]), float(c[3]), float(c[4])),
        arc2=Arc((float(c[5]), float(c[6])), float(c[7]), float(c[8]), float(c[9])),
        exit_theta=exit_theta,
    )


def _pair(v: np.ndarray) -> tuple[float, float]:
    return float(v[0]), float(v[1])


def s_curve_length(pitch: float, radius: float, entry_theta: float | None = None) -> float:
    """Length of the S-curve, L = 2 b sqrt(1 + theta_E^2) arctan(theta_E) (m).

    It has no ratio argument because it does not depend on the ratio (module
    docstring); parameters as for :func:`s_curve`.
    """
    pitch = require_positive("pitch", pitch, "m")
    radius = require_positive("radius", radius, "m", MAX_RADIUS)
    b = pitch / (2 * math.pi)
    theta = _entry_theta(b, radius, entry_theta)
    return 2 * b * math.hypot(1.0, theta) * math.atan(theta)


def spiral_polar_angle(s: Expr, b: Expr, root: Expr | None = None) -> Expr:
    """Polar angle theta with s(theta) = s on the spiral r = b theta, as an expression.

    With g = 2 s / b the equation reads G(theta) = theta sqrt(1 + theta^2) + asinh theta
    = g, and G(theta) = theta^2 + 1/2 + ln(2 theta) + O(theta^-2). So
    theta_0 = sqrt(g - 1/2 - ln(2 sqrt g)), with ln(2 theta) taken at the
    over-estimate sqrt g >= theta, is within about ln(2 theta) / (4 theta^3) of the
    root; G(theta) >= 2 theta caps it by g / 2 near the centre. G is increasing and
    convex and Newton's error contracts as e -> e^2 theta / (2 (1 + theta^2)), so
    :data:`SPIRAL_NEWTON_STEPS` = 3 steps reach the rounding level (relative error
    <= 2.3e-16) for every theta in [:data:`MIN_ENTRY_THETA`, 2e4] rad; at theta = 1
    it would be 5e-11. (A plain theta_0 = min(sqrt g, g / 2) needs four steps; the
    inversion runs for every handle in every function and Jacobian evaluation of
    the NLP, and ten times per handle in the initial guess.) The tests check the
    round trip theta -> s -> theta.

    ``root``, if given, is theta's value at the point of evaluation, computed
    apart from the expression that is differentiated: a symbol of its own, which
    the caller fills with the value of this function without ``root``
    (``formulation.turnaround_design`` does so for the design's derivatives).
    The angle is then the inverse's Taylor polynomial about it
    (:func:`_inverse_series`): the same value to rounding, and the same
    derivatives up to order :data:`SPIRAL_SERIES_ORDER`, which CasADi derives
    from a few products instead of through the Newton steps.
    """
    g = 2 * s / b
    if root is not None:
        return _inverse_series(g, root)
    theta = ca.fmin(g / 2, ca.sqrt(ca.fmax(g - 0.5 - ca.log(2 * ca.sqrt(g)), 0)))
    for _ in range(SPIRAL_NEWTON_STEPS):
        q = ca.sqrt(1 + theta**2)
        theta = theta - (theta * q + ca.asinh(theta) - g) / (2 * q)
    return theta


def _inverse_series(g: Expr, root: Expr) -> Expr:
    """theta(g) as the Taylor polynomial of G's inverse about ``root``, to the fourth power.

    Write H = G / 2 (H' = Q = sqrt(1 + theta^2)) and h = g / 2. About ``root``, H has
    the Taylor coefficients A1 = Q, A2 = theta / (2 Q), A3 = 1 / (6 Q^3) and
    A4 = -theta / (8 Q^5), so with y = h - H(root) the reverted series is
    x = c - (A2 / A1) c^2 + (2 A2^2 - A1 A3) c^3 / A1^2
    + (5 A1 A2 A3 - A1^2 A4 - 5 A2^3) c^4 / A1^3 + O(c^5), c = y / A1, and
    theta = root + x. Where ``root`` is the root, y is zero to rounding, and the
    derivatives of theta with respect to g up to the fourth are the inverse
    function's. The tests compare them with the closed forms of the implicit
    function theorem and with the derivatives through the Newton steps.
    """
    q = ca.sqrt(1 + root**2)
    a1, a2, a3, a4 = q, root / (2 * q), 1 / (6 * q**3), -root / (8 * q**5)
    y = (g - root * q - ca.asinh(root)) / 2
    c = y / a1
    terms = (
        -a2 / a1,
        (2 * a2**2 - a1 * a3) / a1**2,
        (5 * a1 * a2 * a3 - a1**2 * a4 - 5 * a2**3) / a1**3,
    )
    return root + c * (1 + c * (terms[0] + c * (terms[1] + c * terms[2])))


def _arc_point(arc: Expr, fraction: Expr) -> tuple[Expr, Expr]:
    """Point of an arc ``q`` slice (centre x, y, radius, start angle, turn) at a fraction."""
    angle = arc[3] + fraction * arc[4]
    return arc[0] + arc[2] * ca.cos(angle), arc[1] + arc[2] * ca.sin(angle)


@dataclass(frozen=True)
class TurnaroundPath:
    """In-spiral, S-curve and out-spiral as one :class:`formulation.paths.Path`.

    The parameter u is the arc length measured backwards from the entry point
    (module docstring). ``point`` evaluates one spiral point (in or out) and
    one arc point (first or second) and picks one with ``if_else``. Both are
    finite and smooth for every u (an arc is a whole circle; the spiral's arc
    length is floored at half the joint's, the entry's or the exit's, keeping its polar
    angle positive),
    so neither the point nor its CasADi derivatives can pick up a NaN from the
    unused one. Position and tangent are continuous at the joints; the
    curvature jumps there. The spiral inversion is exact to rounding for entry
    angles >= :data:`MIN_ENTRY_THETA`.

    Parameters
    ----------
    geometry
        Supplies the default shape constants ``params``; the expressions read
        every constant from ``q``, so one built model serves any geometry.
    """

    geometry: TurnaroundGeometry

    @property
    def params(self) -> np.ndarray:
        """``[pitch, entry_theta, arc 1 (cx, cy, r, start, turn), arc 2 (same), exit_theta]``."""
        return self.geometry.path_params()

    @property
    def min_parameter(self) -> float:
        return -math.inf

    def point(self, u: Expr, q: Expr, roots: Expr | None = None) -> tuple[Expr, Expr]:
        """The path's point at ``u``; ``roots``: the spiral angles' values there, for
        derivatives (:meth:`spiral_angles`, :func:`spiral_polar_angle`)."""
        arc1, arc2 = q[2 : 2 + _ARC_FIELDS], q[2 + _ARC_FIELDS : 2 + 2 * _ARC_FIELDS]
        length1, length = _arc_lengths(q)
        inward, first = u >= 0, u >= -length1
        on_spiral = ca.logic_or(inward, u < -length)
        # One spiral and one arc per handle: the pieces are chosen before the work is done.
        theta = _spiral_theta(u, q, inward, length, roots)
        x_spiral, y_spiral = _SPIRAL.point(theta, q[0])
        side = ca.if_else(inward, 1, -1)  # the out-spiral is the in-spiral reflected
        arc = [ca.if_else(first, arc1[i], arc2[i]) for i in range(_ARC_FIELDS)]
        along = ca.if_else(first, -u, -u - length1) / (arc[2] * ca.fabs(arc[4]))
        x_arc, y_arc = _arc_point(arc, along)
        return (
            ca.if_else(on_spiral, side * x_spiral, x_arc),
            ca.if_else(on_spiral, side * y_spiral, y_arc),
        )

    def arc_length(self, u: Expr, q: Expr) -> Expr:
        return u

    def spiral_angles(self, u: Expr, q: Expr) -> Expr:
        """Polar angle of the spiral point (in or out) that :meth:`point` evaluates at ``u``.

        On the arcs too: :meth:`point` evaluates a spiral point for every ``u`` and
        picks one.
        """
        return _spiral_theta(u, q, u >= 0, _arc_lengths(q)[1], None)


def _arc_lengths(q: Expr) -> tuple[Expr, Expr]:
    """Lengths of arc 1 and of the whole S-curve, from the path constants ``q``."""
    arc1, arc2 = q[2 : 2 + _ARC_FIELDS], q[2 + _ARC_FIELDS : 2 + 2 * _ARC_FIELDS]
    length1 = arc1[2] * ca.fabs(arc1[4])
    return length1, length1 + arc2[2] * ca.fabs(arc2[4])


def _spiral_theta(u: Expr, q: Expr, inward: Expr, length: Expr, roots: Expr | None) -> Expr:
    """:meth:`TurnaroundPath.spiral_angles`, given ``inward`` (u >= 0) and the S-curve's length.

    The spirals' arc length is floored half way to the centre, not at the joint: a
    floor active at the joint would halve the derivative there.
    """
    pitch, theta_entry, theta_exit = q[0], q[1], q[2 + 2 * _ARC_FIELDS]
    s_joint = ca.if_else(
        inward, _SPIRAL.arc_length(theta_entry, pitch), _SPIRAL.arc_length(theta_exit, pitch)
    )
    beyond = ca.fmax(ca.if_else(inward, u, -u - length), -s_joint / 2)
    return spiral_polar_angle(s_joint + beyond, pitch / (2 * math.pi), roots)
