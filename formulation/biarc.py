r"""The general S-curve: entry and exit chosen freely on the two spirals, any arc ratio.

Task 4's S-curve (:mod:`formulation.turnaround`) leaves the in-spiral at
P = p(theta_E) and joins the out-spiral at X = -P. Designing the turnaround
(docs chapter 6) frees the exit: X = -p(theta_X) with its own polar angle
theta_X. The two arcs are still tangent to the spirals and to each other, and
the ratio k = r1 / r2 is still the one free shape parameter once P and X are
fixed (a biarc).

Closed form
-----------
With w = sqrt(1 + theta^2), the direction of motion at a spiral point of polar
angle theta is T(theta) = -(e_r + theta e_t) / w on both spirals (the in-spiral
is left along decreasing theta, the out-spiral -p along increasing theta), and
n(theta) = (-sin theta - theta cos theta, cos theta - theta sin theta) / w is T
turned clockwise. Arc 1 turns clockwise around C1 = P + r1 n_P; arc 2 turns
counter-clockwise around C2 = X - r2 n_X. With D = X - P, external tangency
|C2 - C1| = r1 + r2 and r1 = k r2 square to

    gamma r2^2 + 2 beta r2 - |D|^2 = 0,
    beta = k D.n_P + D.n_X,     gamma = 2 k (1 - n_P.n_X) >= 0.

Its roots have the product -|D|^2 / gamma < 0: exactly one is positive,

    r2 = |D|^2 / (beta + sqrt(beta^2 + gamma |D|^2)),

written so that it stays exact as gamma -> 0. In the symmetric case
(theta_X = theta_E) n_X = n_P, gamma = 0 and r2 = |D|^2 / (2 (1 + k) D.n), the
closed form of :mod:`formulation.turnaround`. The arcs touch at
J = C1 + r1 (C2 - C1) / (r1 + r2). Each arc's turning angle is the angle
swept from its start radius to its end radius in its own sense, taken in
(0, 2 pi) as pi + atan2(-cross, -dot): the branch cut sits at a turn of 0 (a
degenerate arc), far from the turns near pi that S-curves have.

Every quantity is written once, on CasADi symbols, by :func:`biarc_constants`;
:func:`biarc_constants_function` wraps it for numbers, so the design NLP and
the numeric geometry cannot disagree.
"""

from __future__ import annotations

import math
from functools import cache

import casadi as ca

from formulation.paths import Expr

BIARC_FIELDS = (
    "c1x", "c1y", "r1", "start1", "turn1", "c2x", "c2y", "r2", "start2", "turn2", "jx", "jy",
)  # fmt: skip
"""Names of the rows of :func:`biarc_constants`, in order."""


def _spiral_frame(b: Expr, theta: Expr) -> tuple[Expr, Expr, Expr, Expr]:
    """The in-spiral point p(theta) and the clockwise normal n(theta) of the motion."""
    w = ca.sqrt(1 + theta**2)
    cos_t, sin_t = ca.cos(theta), ca.sin(theta)
    return (
        b * theta * cos_t,
        b * theta * sin_t,
        (-sin_t - theta * cos_t) / w,
        (cos_t - theta * sin_t) / w,
    )


def sweep(ax: Expr, ay: Expr, cx: Expr, cy: Expr, clockwise: bool) -> Expr:
    """Angle in (0, 2 pi] swept from direction a to direction c in the given sense."""
    cross = ax * cy - ay * cx
    if clockwise:
        cross = -cross
    return math.pi + ca.atan2(-cross, -(ax * cx + ay * cy))


def biarc_constants(pitch: Expr, theta_e: Expr, theta_x: Expr, ratio: Expr) -> Expr:
    """The two arcs between P = p(theta_e) and X = -p(theta_x) (module docstring).

    Returns
    -------
    casadi expression, 12 x 1
        Rows :data:`BIARC_FIELDS`: each arc's centre, radius, start angle (polar
        angle of its start point seen from its centre) and signed turn (arc 1
        negative, clockwise), then the tangent point J.
    """
    b = pitch / (2 * math.pi)
    px, py, npx, npy = _spiral_frame(b, theta_e)
    qx, qy, nqx, nqy = _spiral_frame(b, theta_x)
    xx, xy = -qx, -qy  # X = -p(theta_x); the out-spiral's normal at X is n(theta_x)
    dx, dy = xx - px, xy - py
    chord2 = dx**2 + dy**2
    beta = ratio * (dx * npx + dy * npy) + (dx * nqx + dy * nqy)
    gamma = 2 * ratio * (1 - (npx * nqx + npy * nqy))
    r2 = chord2 / (beta + ca.sqrt(beta**2 + gamma * chord2))
    r1 = ratio * r2
    c1x, c1y = px + r1 * npx, py + r1 * npy
    c2x, c2y = xx - r2 * nqx, xy - r2 * nqy
    jx = c1x + r1 * (c2x - c1x) / (r1 + r2)
    jy = c1y + r1 * (c2y - c1y) / (r1 + r2)
    turn1 = sweep(px - c1x, py - c1y, jx - c1x, jy - c1y, clockwise=True)
    turn2 = sweep(jx - c2x, jy - c2y, xx - c2x, xy - c2y, clockwise=False)
    return ca.vertcat(
        c1x,
        c1y,
        r1,
        ca.atan2(py - c1y, px - c1x),
        -turn1,
        c2x,
        c2y,
        r2,
        ca.atan2(jy - c2y, jx - c2x),
        turn2,
        jx,
        jy,
    )


@cache
def biarc_constants_function() -> ca.Function:
    """``f(pitch, theta_e, theta_x, ratio) -> constants`` for numbers (built once)."""
    pitch, theta_e, theta_x, ratio = (ca.SX.sym(n) for n in ("pitch", "theta_e", "theta_x", "k"))
    return ca.Function(
        "biarc",
        [pitch, theta_e, theta_x, ratio],
        [biarc_constants(pitch, theta_e, theta_x, ratio)],
        ["pitch", "theta_e", "theta_x", "ratio"],
        ["constants"],
    )
