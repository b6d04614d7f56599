"""The S-curve's shape constants as CasADi expressions of the entry angle: a shape NLP.

:func:`formulation.turnaround.s_curve` builds the S-curve numerically; here the
same closed form is written on CasADi symbols, so the entry polar angle theta_E
(and the arc ratio) can be decision variables of an NLP: the path parameters
``q(theta_E)`` of :class:`formulation.turnaround.TurnaroundPath`, the length

    L(theta_E) = 2 b sqrt(1 + theta_E^2) arctan(theta_E),

and the two arc radii r1 = k S / (1 + k), r2 = S / (1 + k) with
S = b sqrt(1 + theta_E^2) (the entry radius b theta_E times sqrt(1+theta^2)/theta).

The shortest-turnaround NLP is then

    minimise    L(theta_E)
    subject to  chain(u, t, q(theta_E)) = 0          the dragon at a moment t,
                separation(...) <= 0                  no overlap of candidate pairs then,
                min(r1, r2) >= d_max / 2 + margin     the head's bench fits every arc,
                theta_E <= R / b                      the entry inside the disc.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from formulation.benches import pair_separations
from formulation.chain import SliceLayout, chain_residual
from formulation.dragon import Dragon
from formulation.termination import SEPARATION_ROWS
from formulation.turnaround import TurnaroundPath


def shape_parameters(pitch: float, theta: ca.SX, ratio: float) -> ca.SX:
    """``q(theta_E)``: the TurnaroundPath constants, in the layout of its ``params``."""
    b = pitch / (2 * math.pi)
    w = ca.sqrt(1 + theta**2)
    cos_t, sin_t = ca.cos(theta), ca.sin(theta)
    ex, ey = b * theta * cos_t, b * theta * sin_t
    nx, ny = (-sin_t - theta * cos_t) / w, (cos_t - theta * sin_t) / w
    total = b * w
    r2 = total / (1 + ratio)
    r1 = ratio * r2
    c1x, c1y = ex + r1 * nx, ey + r1 * ny
    c2x, c2y = -ex - r2 * nx, -ey - r2 * ny
    jx, jy = ex * (1 - ratio) / (1 + ratio), ey * (1 - ratio) / (1 + ratio)
    turn = 2 * ca.atan(theta)
    start1 = ca.atan2(-ny, -nx)
    start2 = ca.atan2(jy - c2y, jx - c2x)
    return ca.vertcat(pitch, theta, c1x, c1y, r1, start1, -turn, c2x, c2y, r2, start2, turn, theta)


def s_curve_length(pitch: float, theta: ca.SX) -> ca.SX:
    """L(theta_E) = 2 b sqrt(1 + theta^2) arctan(theta) (m)."""
    return 2 * pitch / (2 * math.pi) * ca.sqrt(1 + theta**2) * ca.atan(theta)


@dataclass(frozen=True)
class ShortestTurnaroundNLP:
    """``x = [theta_E; u; angles; offsets]``, ``p = [t, v]``; rows as in the module docstring."""

    nlp: dict
    pairs: tuple[tuple[int, int], ...]
    n_handles: int

    def pack(self, theta, u, angles, offsets) -> np.ndarray:
        return np.concatenate([[theta], np.ravel(u), np.ravel(angles), np.ravel(offsets)])

    def unpack(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """(theta_E, u) from the decision vector."""
        x = np.asarray(x, float).ravel()
        return float(x[0]), x[1 : 1 + self.n_handles]

    def bounds(self, theta_max: float) -> tuple[np.ndarray, ...]:
        """(lbx, ubx, lbg, ubg)."""
        n_x = 1 + self.n_handles + 2 * len(self.pairs)
        lbx, ubx = np.full(n_x, -np.inf), np.full(n_x, np.inf)
        lbx[0], ubx[0] = 2.0, theta_max
        rows = SEPARATION_ROWS * len(self.pairs) + 2
        lbg = np.concatenate([np.zeros(self.n_handles), np.full(rows, -np.inf)])
        ubg = np.zeros(self.n_handles + rows)
        return lbx, ubx, lbg, ubg


def shortest_turnaround_nlp(
    pitch: float,
    ratio: float,
    dragon: Dragon,
    pairs: tuple[tuple[int, int], ...],
    template: TurnaroundPath,
    margin: float,
) -> ShortestTurnaroundNLP:
    """Build the NLP; ``template`` supplies the path's expressions (its numbers are unused)."""
    n = dragon.n_handles
    theta = ca.SX.sym("theta_E")
    u = ca.SX.sym("u", n)
    angles, offsets = ca.SX.sym("angle", len(pairs)), ca.SX.sym("offset", len(pairs))
    t, speed = ca.SX.sym("t"), ca.SX.sym("v")
    shape = shape_parameters(pitch, theta, ratio)
    x, y = template.point(u, shape)
    layout = SliceLayout(n_path_params=len(template.params))
    q = ca.vertcat(shape, speed, 0.0)
    rows = [chain_residual(template, dragon, u, t, q, layout, points=(x, y))]
    rows += pair_separations(x, y, pairs, angles, offsets, dragon)
    half_link = float(dragon.link_lengths.max()) / 2 + margin
    rows += [half_link - shape[4], half_link - shape[9]]
    nlp = {
        "x": ca.vertcat(theta, u, angles, offsets),
        "p": ca.vertcat(t, speed),
        "f": s_curve_length(pitch, theta),
        "g": ca.vertcat(*rows),
    }
    return ShortestTurnaroundNLP(nlp=nlp, pairs=tuple(pairs), n_handles=n)
