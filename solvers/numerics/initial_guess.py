"""A starting point for the chain NLP, for any path.

The head is placed by Newton's method on its arc-length equation. Each handle
behind it is first placed one link length further along the path (arc equal
to chord, true for a straight path) and then pushed back by the ratio
link / chord, twice: on a curve the chord is shorter than the arc, and scaling
the parameter step by that ratio removes the leading error. The guess lands
well inside the basin of the nearest root behind, so Ipopt needs one or two
Newton steps and cannot drift to a far root.

The chord recursion is written once as a CasADi expression for one time slice
and mapped over the times, so the whole guess is a single compiled call.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from formulation.dragon import Dragon
from formulation.paths import Path, path_function
from solvers.numerics.path_eval import PathEvaluator

CHORD_CORRECTIONS = 3
HEAD_NEWTON_STEPS = 60


class HeadScheduleError(ValueError):
    """The head cannot be where the schedule says (Newton's method failed)."""


def head_parameters(
    evaluator: PathEvaluator, target_arc_length: np.ndarray, start: float
) -> np.ndarray:
    """Parameters u with s(u) = target, by Newton's method from ``start``.

    Raises
    ------
    HeadScheduleError
        If Newton's method does not reach 1e-13 (relative) in 60 steps.
    """
    target = np.asarray(target_arc_length, float)
    u = np.full(target.shape, float(start))
    for _ in range(HEAD_NEWTON_STEPS):
        sample = evaluator(u)
        error = sample.s - target
        if np.all(np.abs(error) <= 1e-13 * np.maximum(1.0, np.abs(target))):
            return u
        u = u - error / sample.ds_du
    raise HeadScheduleError("the head's arc-length equation did not converge")


def chain_guess_function(path: Path, dragon: Dragon) -> ca.Function:
    """``guess(u_head, q) -> u``: the chord-corrected chain behind a head parameter.

    One link's step is an SX function; ``mapaccum`` chains it over the links.
    """
    along = path_function(path)
    here = ca.SX.sym("u")
    link = ca.SX.sym("link")
    q = ca.SX.sym("q", len(path.params))
    x0, y0, dx, dy, _, _ = along(here, q)
    step = link / ca.sqrt(dx**2 + dy**2)
    for _ in range(CHORD_CORRECTIONS):
        x1, y1 = path.point(here + step, q)
        step = step * link / ca.sqrt((x1 - x0) ** 2 + (y1 - y0) ** 2)
    next_handle = ca.Function("next_handle", [here, link, q], [here + step])
    behind = next_handle.mapaccum(dragon.n_benches)
    head = ca.SX.sym("u_head")
    links = ca.DM(dragon.link_lengths).T
    chain = ca.vertcat(head, behind(head, links, q).T)
    return ca.Function("chain_guess", [head, q], [chain], ["u_head", "q"], ["u"])


def chain_guess(guess: ca.Function, head: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Evaluate ``guess`` for every head parameter: shape (n_handles, len(head))."""
    head = np.asarray(head, float).ravel()
    return np.asarray(guess.map(head.size, "serial")(head.reshape(1, -1), q), float)
