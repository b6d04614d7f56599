"""The termination NLP: the latest moment at which the coiling dragon is still free.

Decision variables: the handle parameters u (n_handles) at one unknown time t,
the time t itself, and for every candidate pair of benches a separating
line (angle phi_p, offset c_p). The problem is

    maximise t
    subject to  chain(u, t, q) = 0                      (n_handles equations)
                separation(A_p(u), B_p(u), phi_p, c_p) <= 0   (8 per pair)
                t_lo <= t <= t_hi

Before the first contact every pair has a separating line, so every t in the
bracket up to the contact is feasible; just after it the touching pair has
none. The largest feasible t is therefore the contact time, provided the
bracket holds no later feasible island (gaps are not monotone in time: benches
that touch can come apart again). That is why the bracket comes from a scan
and the answer is checked against an independent certificate.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from formulation.benches import pair_separations
from formulation.chain import SliceLayout, chain_function
from formulation.dragon import Dragon
from formulation.paths import Path

SEPARATION_ROWS = 8
"""Inequalities per pair: 4 corners of each bench on their side of the line."""


@dataclass(frozen=True)
class TerminationNLP:
    """The NLP dictionary and how to read and feed it.

    ``x = [u (n_handles); t; angles (n_pairs); offsets (n_pairs)]``, ``p = q``
    (the slice parameters of :class:`formulation.chain.SliceLayout`).
    """

    nlp: dict
    layout: SliceLayout
    pairs: tuple[tuple[int, int], ...]
    n_handles: int

    @property
    def n_pairs(self) -> int:
        return len(self.pairs)

    def pack(self, u: np.ndarray, t: float, angles: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        """Decision vector from its parts."""
        return np.concatenate([np.ravel(u), [t], np.ravel(angles), np.ravel(offsets)])

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
        """(u, t, angles, offsets) from the decision vector."""
        n, m = self.n_handles, self.n_pairs
        x = np.asarray(x, float).ravel()
        return x[:n], float(x[n]), x[n + 1 : n + 1 + m], x[n + 1 + m :]

    def constraint_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lbg, ubg): chain equations = 0, separation rows <= 0."""
        rows = SEPARATION_ROWS * self.n_pairs
        lbg = np.concatenate([np.zeros(self.n_handles), np.full(rows, -np.inf)])
        ubg = np.zeros(self.n_handles + rows)
        return lbg, ubg

    def variable_bounds(self, t_lo: float, t_hi: float) -> tuple[np.ndarray, np.ndarray]:
        """(lbx, ubx): only t is bounded, to the bracket."""
        lbx = np.full(self.n_handles + 1 + 2 * self.n_pairs, -np.inf)
        ubx = np.full_like(lbx, np.inf)
        lbx[self.n_handles], ubx[self.n_handles] = t_lo, t_hi
        return lbx, ubx


def termination_nlp(
    path: Path, dragon: Dragon, pairs: list[tuple[int, int]] | tuple[tuple[int, int], ...]
) -> TerminationNLP:
    """Build the termination NLP for the candidate bench ``pairs`` (i, j), i < j - 1.

    Raises
    ------
    ValueError
        If a pair is not two distinct non-adjacent benches of the dragon, or
        there are no pairs.
    """
    pairs = tuple((int(i), int(j)) for i, j in pairs)
    if not pairs:
        raise ValueError("pairs must hold at least one pair of benches")
    for i, j in pairs:
        if not (i >= 0 and i + 2 <= j < dragon.n_benches):
            raise ValueError(
                f"pairs must be benches (i, j) with 0 <= i, i + 2 <= j <= {dragon.n_benches - 1} "
                f"(adjacent benches share a handle), got {(i, j)}"
            )
    chain, layout = chain_function(path, dragon)
    n = dragon.n_handles
    u = ca.SX.sym("u", n)
    t = ca.SX.sym("t")
    angles = ca.SX.sym("angle", len(pairs))
    offsets = ca.SX.sym("offset", len(pairs))
    q = ca.SX.sym("q", layout.size)
    shape, _, _ = layout.split(q)
    x, y = path.point(u, shape)
    rows = [chain(u, t, q)]
    rows += pair_separations(x, y, pairs, angles, offsets, dragon)
    nlp = {"x": ca.vertcat(u, t, angles, offsets), "p": q, "f": -t, "g": ca.vertcat(*rows)}
    return TerminationNLP(nlp=nlp, layout=layout, pairs=pairs, n_handles=n)
