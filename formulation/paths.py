"""Paths the handles move along, as CasADi expressions of a path parameter.

A path is a plane curve p(u) with a parameter u that **increases from the head
towards the tail**: the handles behind the head sit at larger u. Its shape
constants (a pitch, arc radii, ...) are not baked into the expressions but come
in as a parameter vector ``q``, so one symbolic model serves every pitch, and a
pitch can even become a decision variable (Task 3).

Every path provides

* ``point(u, q)`` - the position (x, y),
* ``arc_length(u, q)`` - the arc length, increasing with u, up to a constant,

and its numeric shape constants in ``params``. The tangent is derived by CasADi
(``ca.jacobian``), never written by hand, so it cannot disagree with the point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import casadi as ca
import numpy as np

Expr = ca.SX | ca.MX | ca.DM


@runtime_checkable
class Path(Protocol):
    """What the chain model needs of a curve (see the module docstring)."""

    @property
    def params(self) -> np.ndarray:
        """Numeric shape constants, the default value of ``q``."""
        ...

    def point(self, u: Expr, q: Expr) -> tuple[Expr, Expr]:
        """Position (x, y) in metres at parameter u."""
        ...

    def arc_length(self, u: Expr, q: Expr) -> Expr:
        """Arc length in metres, increasing with u (up to a constant)."""
        ...

    @property
    def min_parameter(self) -> float:
        """Smallest parameter on the path (-inf if it has no start)."""
        ...


@dataclass(frozen=True)
class ArchimedeanSpiral:
    """The equidistant spiral r = b u centred at the origin, u the polar angle.

    Parameters
    ----------
    pitch
        Distance between two successive turns, in metres; b = pitch / (2 pi).

    Notes
    -----
    With u the polar angle, p(u) = b u (cos u, sin u). A handle that moves
    towards smaller u turns clockwise and coils in; the handles behind it have
    larger polar angles. The arc length from the centre is

    .. math:: s(u) = \\frac{b}{2}\\left(u\\sqrt{1+u^2} + \\operatorname{arsinh} u\\right),

    derived in ``docs/01-coiling-in.md``.
    """

    pitch: float

    def __post_init__(self) -> None:
        if not (isinstance(self.pitch, (int, float)) and math.isfinite(self.pitch)):
            raise ValueError(f"pitch must be a finite number > 0 (m), got {self.pitch!r}")
        if self.pitch <= 0:
            raise ValueError(f"pitch must be a finite number > 0 (m), got {self.pitch!r}")

    @property
    def params(self) -> np.ndarray:
        return np.array([float(self.pitch)])

    @property
    def min_parameter(self) -> float:
        return 0.0

    @property
    def b(self) -> float:
        """Radial growth per radian, pitch / (2 pi), in metres."""
        return self.pitch / (2 * math.pi)

    @staticmethod
    def _b(q: Expr) -> Expr:
        return q[0] / (2 * math.pi)

    def point(self, u: Expr, q: Expr) -> tuple[Expr, Expr]:
        radius = self._b(q) * u
        return radius * ca.cos(u), radius * ca.sin(u)

    def arc_length(self, u: Expr, q: Expr) -> Expr:
        return self._b(q) / 2 * (u * ca.sqrt(1 + u**2) + ca.asinh(u))

    def polar_angle_of_turn(self, turn: float) -> float:
        """Polar angle (rad) of the point on the x axis of the given turn."""
        return 2 * math.pi * turn

    def half_turn_radius(self, link: float) -> float:
        """Smallest radius from which a link of this length spans <= half a turn.

        A handle at radius r and the point half a turn behind it, at radius
        r + pitch / 2, are r + (r + pitch / 2) apart. If that is at least the
        link length, the next handle lies within half a turn, where the
        distance grows strictly with the angle, so the nearest root is the only
        one there (``docs/01-coiling-in.md``).
        """
        return max(0.0, (link - self.pitch / 2) / 2)


def path_function(path: Path) -> ca.Function:
    """``path(u, q) -> (x, y, dx_du, dy_du, s, ds_du)`` for a scalar parameter u.

    Called with a row of parameters (1 x N) it is evaluated column by column,
    so one call gives the points, tangents and arc lengths of many handles.
    The derivatives come from CasADi, not from hand-written formulas.
    """
    u = ca.SX.sym("u")
    q = ca.SX.sym("q", len(path.params))
    x, y = path.point(u, q)
    s = path.arc_length(u, q)
    return ca.Function(
        "path",
        [u, q],
        [x, y, ca.jacobian(x, u), ca.jacobian(y, u), s, ca.jacobian(s, u)],
        ["u", "q"],
        ["x", "y", "dx_du", "dy_du", "s", "ds_du"],
    )


def point_function(path: Path) -> ca.Function:
    """``point(u, q) -> (x, y)`` for a scalar parameter u (see :func:`path_function`)."""
    u = ca.SX.sym("u")
    q = ca.SX.sym("q", len(path.params))
    x, y = path.point(u, q)
    return ca.Function("point", [u, q], [x, y], ["u", "q"], ["x", "y"])
