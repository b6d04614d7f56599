"""The signed distance of two rectangles from the formulation's separating-line constraint.

Maximising the demanded margin delta subject to ``formulation.benches.separation``
gives the signed distance of the two rectangles (the support-function form,
see that module). This is how the termination NLP sees a pair, so solving it
for many random pairs and comparing with the exact polygon test
(:mod:`solvers.independent.rectangles`) checks the constraint itself.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from formulation.benches import separation
from solvers.numerics.ipopt import IpoptProblem, IpoptSettings, SolveError

ANGLES = np.linspace(0.0, 2 * np.pi, 360, endpoint=False)
"""Directions tried for the start; Ipopt refines the best one."""

STARTS = 8
"""Best directions of the grid refined by Ipopt; the best result is kept."""

SEPARATION_SETTINGS = IpoptSettings(tol=1e-12, constr_viol_tol=1e-12, residual_tol=1e-10)


@functools.lru_cache(maxsize=1)
def _problem() -> IpoptProblem:
    corners = ca.SX.sym("corners", 16)
    angle, offset, margin = ca.SX.sym("angle"), ca.SX.sym("offset"), ca.SX.sym("margin")
    a = [(corners[2 * k], corners[2 * k + 1]) for k in range(4)]
    b = [(corners[8 + 2 * k], corners[9 + 2 * k]) for k in range(4)]
    nlp = {
        "x": ca.vertcat(angle, offset, margin),
        "p": corners,
        "f": -margin,
        "g": separation(a, b, angle, offset, margin),
    }
    return IpoptProblem(nlp, SEPARATION_SETTINGS, "separation")


def separating_line(corners_a: np.ndarray, corners_b: np.ndarray) -> tuple[float, float, float]:
    """(signed distance, angle, offset) of two rectangles by the separating-line NLP.

    Parameters
    ----------
    corners_a, corners_b
        The corners, shape (4, 2) each, in order around the rectangle.

    Returns
    -------
    tuple
        The largest margin delta (m), and the line: its normal's angle (rad,
        pointing from A to B) and offset (m).
    """
    a, b = np.asarray(corners_a, float), np.asarray(corners_b, float)
    normals = np.stack([np.cos(ANGLES), np.sin(ANGLES)])
    ahead, behind = (b @ normals).min(axis=0), (a @ normals).max(axis=0)
    margin = ahead - behind
    # The margin is not concave in the angle: overlapping rectangles have a local
    # maximum at each edge normal, and two nearly parallel edges put two of them
    # closer than the grid spacing. Refine the best few grid directions.
    # A start can stall where the maximum is a kink, e.g. a corner exactly on a corner
    # (hypothesis found one: Ipopt stops at "Solved_To_Acceptable_Level", 4e-9 m off). Such
    # a start is dropped and the best of the others kept; if every start fails, the error
    # is raised. The others need not reach the same maximum: the tests compare the result
    # with the exact signed distance, which is what this function is for.
    best, failures = [], []
    p = np.concatenate([a.ravel(), b.ravel()])
    for k in np.argsort(margin)[::-1][:STARTS]:
        x0 = np.array([ANGLES[k], (ahead[k] + behind[k]) / 2, margin[k]])
        try:
            angle, offset, delta = _problem().solve(x0, p, lbg=-np.inf, ubg=0.0).x
        except SolveError as error:
            failures.append(error)
            continue
        best.append((float(delta), float(angle), float(offset)))
    if not best:
        raise failures[0]
    return max(best)
