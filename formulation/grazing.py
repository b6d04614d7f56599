"""The grazing contact: the smallest path constant (pitch) at which two benches just touch.

For a pitch p the gap between two benches is a function of time along the
approach; the pitch is feasible when that function stays >= 0. At the smallest
feasible pitch p* the binding pair *grazes*: its gap has a minimum of exactly
zero at some moment t* (or it reaches zero at the end of the approach, which
is handled by the end constraint below). Near the contact, with a corner C of
one bench closest to an edge E of the other, the gap is

    gap(u, p) = n_E . (C - E_0),

n_E the edge's outward unit normal and E_0 its start. The inner problem
"min over t of gap" has the first-order condition d gap / dt = 0, and
d gap / dt = grad_u gap . du/dt, with du/dt from the implicit-function theorem
on the chain: J_u w + J_t = 0. Replacing the inner problem by this condition
gives one NLP (a bilevel problem reduced by the inner KKT condition):

    minimise p
    subject to  chain(u, t, p) = 0,       J_u w + J_t = 0,
                gap(u, p) = 0,            grad_u gap . w = 0,
                separation(...) <= 0      for the other candidate pairs,
                head not yet inside the disc:  R - r_head(u_0, p) <= 0.

If the gap is smallest at the very end of the approach (the head on the
disc's boundary), the stationarity row is replaced by R - r_head = 0.

Unknowns u, w (n_handles each), t and p: 2 n_handles + 2 equalities in as many
unknowns, so the grazing point is locally unique; the inequalities only check
that nothing else overlaps there. Whether the corner-edge pair is the true
closest feature, and whether any other moment of the approach is worse, is
decided afterwards by the independent exact certificate.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from formulation.benches import bench_corners, separation
from formulation.chain import SliceLayout, chain_function, chain_jacobian_function
from formulation.dragon import Dragon
from formulation.paths import Path
from formulation.termination import SEPARATION_ROWS


@dataclass(frozen=True)
class Contact:
    """A corner of one bench against an edge of another (bench and feature indices)."""

    corner_bench: int
    corner: int
    edge_bench: int
    edge: int


def corner_edge_gap(
    corners_c: list[tuple[ca.SX, ca.SX]], corners_e: list[tuple[ca.SX, ca.SX]], contact: Contact
) -> ca.SX:
    """Distance of the contact corner beyond the contact edge's line (m, signed).

    Corners run clockwise (``formulation.benches``), so the outward normal of
    edge i is its direction turned by +90 degrees.
    """
    cx, cy = corners_c[contact.corner]
    (ax, ay), (bx, by) = corners_e[contact.edge], corners_e[(contact.edge + 1) % 4]
    dx, dy = bx - ax, by - ay
    return (-dy * (cx - ax) + dx * (cy - ay)) / ca.sqrt(dx**2 + dy**2)


@dataclass(frozen=True)
class GrazingNLP:
    """The grazing NLP and how to read it.

    ``x = [u; w; t; shape; angles; offsets]`` (``w = du/dt``), ``p = [v, u_start, R]``.
    """

    nlp: dict
    layout: SliceLayout
    pairs: tuple[tuple[int, int], ...]
    n_handles: int
    n_shape: int

    def pack(self, u, w, t, shape, angles, offsets) -> np.ndarray:
        """Decision vector from its parts."""
        parts = [u, w, [t], shape, angles, offsets]
        return np.concatenate([np.ravel(np.asarray(v, float)) for v in parts])

    def unpack(self, x: np.ndarray) -> dict:
        """The parts of the decision vector, by name."""
        x = np.asarray(x, float).ravel()
        n, k, m = self.n_handles, self.n_shape, len(self.pairs)
        return {
            "u": x[:n],
            "w": x[n : 2 * n],
            "t": float(x[2 * n]),
            "shape": x[2 * n + 1 : 2 * n + 1 + k],
            "angles": x[2 * n + 1 + k : 2 * n + 1 + k + m],
            "offsets": x[2 * n + 1 + k + m :],
        }

    def constraint_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lbg, ubg): 2 n_handles + 2 equalities, then <= 0 rows."""
        equalities = 2 * self.n_handles + 2
        rows = SEPARATION_ROWS * len(self.pairs) + 1
        return (
            np.concatenate([np.zeros(equalities), np.full(rows, -np.inf)]),
            np.zeros(equalities + rows),
        )


def grazing_nlp(
    path: Path,
    dragon: Dragon,
    contact: Contact,
    pairs: tuple[tuple[int, int], ...] = (),
    radius=None,
    at_end: bool = False,
) -> GrazingNLP:
    """Build the grazing NLP for ``contact``; ``pairs`` are further pairs kept apart.

    Parameters
    ----------
    path
        The path; its shape constants become decision variables and the
        objective is the first of them (the pitch for the spiral).
    dragon
        The dragon.
    contact
        The grazing corner and edge.
    pairs
        Other candidate pairs (i, j) that must not overlap at the grazing moment.
    radius
        ``radius(u_head, shape) -> r`` as a CasADi expression: the head's
        distance from the centre, which must be >= the parameter R (the
        approach ends when the head reaches the disc).
    at_end
        The binding moment is the end of the approach: demand r = R there
        instead of a minimum of the gap in time.
    """
    chain, layout = chain_function(path, dragon)
    jacobian = chain_jacobian_function(chain)
    n, k = dragon.n_handles, layout.n_path_params
    u, w = ca.SX.sym("u", n), ca.SX.sym("w", n)
    t, shape = ca.SX.sym("t"), ca.SX.sym("shape", k)
    angles, offsets = ca.SX.sym("angle", len(pairs)), ca.SX.sym("offset", len(pairs))
    speed, start, disc = ca.SX.sym("v"), ca.SX.sym("u_start"), ca.SX.sym("R")
    q = ca.vertcat(shape, speed, start)
    x, y = path.point(u, shape)

    def corners(j: int) -> list[tuple[ca.SX, ca.SX]]:
        return bench_corners((x[j], y[j]), (x[j + 1], y[j + 1]), dragon)

    gap = corner_edge_gap(corners(contact.corner_bench), corners(contact.edge_bench), contact)
    j_u, j_t = jacobian(u, t, q)
    outside = disc - radius(u[0], shape)
    moment = outside if at_end else ca.dot(ca.gradient(gap, u), w)
    rows = [chain(u, t, q), ca.mtimes(j_u, w) + j_t, gap, moment]
    for p, (i, j) in enumerate(pairs):
        rows.append(separation(corners(i), corners(j), angles[p], offsets[p]))
    rows.append(ca.SX(0.0) if at_end else outside)  # at_end: already an equality above
    nlp = {
        "x": ca.vertcat(u, w, t, shape, angles, offsets),
        "p": ca.vertcat(speed, start, disc),
        "f": shape[0],
        "g": ca.vertcat(*rows),
    }
    return GrazingNLP(nlp=nlp, layout=layout, pairs=tuple(pairs), n_handles=n, n_shape=k)
