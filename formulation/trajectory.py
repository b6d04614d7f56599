"""One NLP for the whole motion: every handle at every requested time.

The decision variables are the handle parameters U (n_handles x n_times); the
constraints are the chain equations of every time slice. The slice function is
built once on SX and ``map``-ped over the time grid, so building the NLP costs
the same for 3 times as for 300, and CasADi differentiates the map slice by
slice. There is nothing to optimise: the objective is zero and the system is
square (as many equations as unknowns), so Ipopt acts as a globalised Newton
method on the chain equations.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from formulation.chain import SliceLayout, chain_function, chain_jacobian_function
from formulation.dragon import Dragon
from formulation.paths import Path


@dataclass(frozen=True)
class TrajectoryNLP:
    """The mapped chain NLP and what is needed to feed and read it.

    Attributes
    ----------
    nlp
        CasADi NLP dictionary ``{x, p, f, g}``. ``x`` is U stacked column by
        column (time slice after time slice); ``p`` is ``[times; q]``.
    chain
        The slice function ``chain(u, t, q) -> g``.
    layout
        Layout of the slice parameters ``q``.
    sensitivity
        ``sensitivity(U, T, q) -> (dg_du, dg_dt)``: each slice's Jacobians of
        its chain residual with respect to its handle parameters (the blocks
        side by side, n_handles x n_handles * n_times) and to its time
        (n_handles x n_times), for the implicit-function theorem (speeds).
    n_handles, n_times
        Shape of U.
    """

    nlp: dict
    sensitivity: ca.Function
    chain: ca.Function
    layout: SliceLayout
    n_handles: int
    n_times: int

    def derivatives(self) -> dict[str, ca.Function]:
        """Ipopt's ``jac_g``: ``(x, p) -> (g, dg/dx)``, with the slices' Jacobians on its diagonal.

        Slice j's equations involve slice j's handles only, so dg/dx is block
        diagonal, and its blocks are :attr:`sensitivity`'s first output, side by
        side: every block has the sparsity of the slice's Jacobian. Stored column by
        column, column c of block j holds the same nonzeros, in the same order, as
        column j n + c of the block-diagonal matrix, whose rows are shifted by j n.
        So dg/dx is the same nonzeros with the block-diagonal sparsity, and no
        derivative is taken here. CasADi's own derivation of the mapped NLP's
        Jacobian took 0.1-0.5 s per solver (224 handles, 201-471 slices); this
        takes 0.01 s, and Ipopt evaluates it on the map's threads.
        """
        x, p, n = self.nlp["x"], self.nlp["p"], self.n_handles
        U, T, Q = ca.reshape(x, n, self.n_times), p[: self.n_times].T, p[self.n_times :]
        blocks, _ = self.sensitivity(U, T, Q)
        block = chain_jacobian_function(self.chain).sparsity_out(0)
        jacobian = ca.MX(ca.diagcat(*[block] * self.n_times), blocks.nz[:])
        return {"jac_g": ca.Function("trajectory_jac_g", [x, p], [self.nlp["g"], jacobian])}

    def parameters(
        self, times: np.ndarray, path_params: np.ndarray, head_speed: float, head_start: float
    ) -> np.ndarray:
        """The numeric NLP parameter vector ``p``."""
        q = self.layout.pack(path_params, head_speed, head_start)
        return np.concatenate([np.asarray(times, float), q])

    def unpack(self, x: np.ndarray) -> np.ndarray:
        """U (n_handles x n_times) from the stacked decision vector."""
        return np.asarray(x, float).reshape(self.n_times, self.n_handles).T


def trajectory_nlp(path: Path, dragon: Dragon, n_times: int, threads: int = 1) -> TrajectoryNLP:
    """Build the chain NLP for ``n_times`` time slices (times are parameters).

    ``threads`` > 1 evaluates the slices (and their Jacobians) on that many
    threads: the slices are independent, so the values are the same bit for bit.
    """
    if n_times < 1:
        raise ValueError(f"n_times must be >= 1, got {n_times}")
    chain, layout = chain_function(path, dragon)
    n = dragon.n_handles
    U = ca.MX.sym("U", n, n_times)
    T = ca.MX.sym("T", 1, n_times)
    Q = ca.MX.sym("Q", layout.size)
    G = slice_map(chain, n_times, threads)(U, T, Q)
    sensitivity = slice_map(chain_jacobian_function(chain), n_times, threads)
    return TrajectoryNLP(
        nlp={"x": ca.vec(U), "p": ca.vertcat(T.T, Q), "f": ca.MX(0), "g": ca.vec(G)},
        sensitivity=sensitivity,
        chain=chain,
        layout=layout,
        n_handles=n,
        n_times=n_times,
    )


def slice_map(function: ca.Function, n_times: int, threads: int = 1) -> ca.Function:
    """``function`` mapped over ``n_times`` slices, on ``threads`` threads if more than 1."""
    if threads > 1:
        return function.map(n_times, "thread", threads)
    return function.map(n_times, "serial")
