"""The two NLPs of Task 5's peak search: a handle's largest speed ratio, and a joint crossing.

On a path whose parameter u is the arc length (``TurnaroundPath``), handle k
moves at speed |du_k/dt|; at head speed 1 m/s that is its speed ratio
(docs/05-speed-limit.md, section 1). Both NLPs carry the handles' rates
w = du/dt as unknowns next to the handles' parameters u and the time t, tied
to u by the implicit-function theorem on the chain (as in the grazing NLP,
``formulation.grazing``):

    chain(u, t, q) = 0,        J_u(u) w + J_t = 0.

These are 2 n equations in the 2 n + 1 unknowns x = [u; w; t]: one degree of
freedom, the head's position.

* **Maximise** handle k's ratio: minimise w_k. Every handle moves towards
  smaller u (w_k < 0), so the smallest w_k is the largest speed |w_k|; the
  objective is linear and adds nothing to the Hessian of the Lagrangian (unlike
  -w_k^2). Which handle counts is the parameter ``pick`` = e_k, so one NLP
  serves every handle; t is bounded to a smooth piece by the solver.
* **Crossing**: the same rows and one more, u_i = u_J (``pick`` = e_i, ``joint``
  = u_J): the moment handle i is on a joint of the path, where the ratios of
  handles i, i + 1, ... have a kink. Objective 0: the system is square.

Both are built once per dragon on the path kind's symbolic constants q; another
pitch, disc or ratio is a parameter value. This module builds expressions only;
the Ipopt set-up is ``solvers.tasks.speed_limit.nlp_route``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from formulation.chain import SliceLayout, chain_function, chain_jacobian_function
from formulation.dragon import Dragon
from formulation.paths import Path


@dataclass(frozen=True)
class SpeedPeakNLPs:
    """The maximisation and the crossing NLP, and how to feed and read them.

    Attributes
    ----------
    maximise
        CasADi NLP dictionary: ``x = [u; w; t]``, ``p = [q; pick]``,
        ``f = pick . w``, ``g = [chain; J_u w + J_t]`` (all equalities).
    crossing
        ``x`` as above, ``p = [q; pick; joint]``, ``f = 0``,
        ``g = [chain; J_u w + J_t; pick . u - joint]``: square.
    layout
        Layout of the slice parameters ``q`` (path constants, head speed, start).
    n_handles
        Number of handles n.
    """

    maximise: dict
    crossing: dict
    layout: SliceLayout
    n_handles: int

    def pack(self, u: np.ndarray, w: np.ndarray, t: float) -> np.ndarray:
        """The decision vector ``[u; w; t]``."""
        return np.concatenate([np.asarray(u, float), np.asarray(w, float), [float(t)]])

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """``(u, w, t)`` from a decision vector (copies)."""
        n = self.n_handles
        x = np.asarray(x, float)
        return x[:n].copy(), x[n : 2 * n].copy(), float(x[2 * n])

    def pick(self, k: int) -> np.ndarray:
        """The selector e_k of handle ``k``."""
        pick = np.zeros(self.n_handles)
        pick[k] = 1.0
        return pick

    def maximise_parameters(self, q: np.ndarray, k: int) -> np.ndarray:
        """``p`` of the maximisation NLP for handle ``k``."""
        return np.concatenate([q, self.pick(k)])

    def crossing_parameters(self, q: np.ndarray, k: int, joint: float) -> np.ndarray:
        """``p`` of the crossing NLP: handle ``k`` at path parameter ``joint``."""
        return np.concatenate([q, self.pick(k), [joint]])

    def time_bounds(self, piece: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
        """``(lbx, ubx)``: u and w free, t in ``piece``."""
        lbx = np.full(2 * self.n_handles + 1, -np.inf)
        ubx = np.full(2 * self.n_handles + 1, np.inf)
        lbx[-1], ubx[-1] = piece
        return lbx, ubx


def speed_peak_nlps(path: Path, dragon: Dragon) -> SpeedPeakNLPs:
    """Build both NLPs for ``dragon`` on ``path`` (its shape constants are parameters).

    ``path`` must be parametrised by arc length, so that |w_k| is a speed ratio.
    """
    chain, layout = chain_function(path, dragon)
    jacobian = chain_jacobian_function(chain)
    n = dragon.n_handles
    u, w, t = ca.SX.sym("u", n), ca.SX.sym("w", n), ca.SX.sym("t")
    q, pick, joint = ca.SX.sym("q", layout.size), ca.SX.sym("pick", n), ca.SX.sym("joint")
    j_u, j_t = jacobian(u, t, q)
    rows = ca.vertcat(chain(u, t, q), ca.mtimes(j_u, w) + j_t)
    x = ca.vertcat(u, w, t)
    maximise = {"x": x, "p": ca.vertcat(q, pick), "f": ca.dot(pick, w), "g": rows}
    crossing = {
        "x": x,
        "p": ca.vertcat(q, pick, joint),
        "f": ca.SX(0),
        "g": ca.vertcat(rows, ca.dot(pick, u) - joint),
    }
    return SpeedPeakNLPs(maximise=maximise, crossing=crossing, layout=layout, n_handles=n)
