"""The shortest S-curve inside the disc under the arc-fit assumption, by the shape NLP.

The NLP (:mod:`formulation.turnaround_shape`) makes the entry angle a decision
variable: minimise the S-curve's length subject to the dragon's chain at the
moment of the contest curve's nearest miss, a separating line for every pair
of benches within ``NEAR_GAP`` then, and the head's bench fitting both arcs.
Its answer is checked against :func:`solvers.tasks.turnaround.shortest_entry` (the
same optimum from the closed form by bisection on the arc-fit
constraint), and the whole motion along it by the exact certificate (the
non-overlap condition at every moment, not only the one in the NLP).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from formulation.dragon import CONTEST_DRAGON, Dragon
from formulation.turnaround import TurnaroundPath, s_curve
from formulation.turnaround_shape import shortest_turnaround_nlp
from formulation.validation import require_number
from solvers.numerics.ipopt import IpoptProblem, IpoptSettings
from solvers.tasks.termination import separating_margins
from solvers.tasks.turnaround import FIT_MARGIN, converged_chain, shortest_entry, supported_times

NEAR_GAP = 0.5
"""Pairs closer than this (m) at the chosen moment get a separating line in the NLP."""
AGREEMENT_TOL = 1e-9
"""Largest accepted difference (rad) of the NLP's entry angle from the closed form's."""

SHAPE_SETTINGS = IpoptSettings(tol=1e-12, constr_viol_tol=1e-11, residual_tol=1e-10)


class ShortestTurnaroundError(RuntimeError):
    """The shape NLP and the closed form disagree."""


@dataclass(frozen=True)
class ShortestTurnaround:
    """The NLP's entry angle and length, with the check against the closed form."""

    entry_theta: float
    length: float
    closed_form_entry_theta: float
    separation_multipliers_max: float
    n_pairs: int
    status: str
    iterations: int

    @property
    def disagreement(self) -> float:
        return abs(self.entry_theta - self.closed_form_entry_theta)


def shortest_turnaround(
    pitch: float = 1.7,
    radius: float = 4.5,
    ratio: float = 2.0,
    moment: float = 30.16,
    dragon: Dragon = CONTEST_DRAGON,
) -> ShortestTurnaround:
    """Minimise the S-curve's length over the entry angle with the non-overlap NLP.

    Parameters
    ----------
    pitch, radius, ratio
        The turnaround (m, m, r1 / r2).
    moment
        Time (s at 1 m/s) of the dragon configuration kept non-overlapping in
        the NLP; the default is the contest curve's nearest miss. It must be
        one the model covers (:func:`solvers.tasks.turnaround.supported_times`
        at 1 m/s: -1630.84 to 369.16 s for the contest's dragon).
    dragon
        The dragon.

    Raises
    ------
    ValueError
        For a ``moment`` outside the supported times, or a bad turnaround or dragon.
    ShortestTurnaroundError
        If the NLP's entry angle differs from the closed form's.
    """
    contest = s_curve(pitch, radius, ratio)
    earliest, latest = supported_times(1.0, dragon)
    moment = require_number("moment", moment, earliest, latest, "s", low_open=False)
    start_u, start_x, start_y = converged_chain(contest, moment, dragon)
    i, j = np.triu_indices(dragon.n_benches, k=2)
    margin, (angles, offsets) = separating_margins(start_x, start_y, dragon, i, j)
    near = np.flatnonzero(margin < NEAR_GAP)
    pairs = tuple(zip(i[near].tolist(), j[near].tolist(), strict=True))
    model = shortest_turnaround_nlp(
        pitch, ratio, dragon, pairs, TurnaroundPath(contest), FIT_MARGIN
    )
    problem = IpoptProblem(model.nlp, SHAPE_SETTINGS, "shortest_turnaround")
    lbx, ubx, lbg, ubg = model.bounds(contest.entry_theta)
    x0 = model.pack(contest.entry_theta, start_u, angles[near], offsets[near])
    solution = problem.solve(x0, np.array([moment, 1.0]), lbg, ubg, lbx, ubx)
    theta, _ = model.unpack(solution.x)
    closed = shortest_entry(pitch, radius, ratio, dragon)
    separation = solution.lam_g[dragon.n_handles : dragon.n_handles + 8 * len(pairs)]
    result = ShortestTurnaround(
        entry_theta=theta,
        length=solution.objective,
        closed_form_entry_theta=closed.entry_theta,
        separation_multipliers_max=float(np.max(np.abs(separation), initial=0.0)),
        n_pairs=len(pairs),
        status=solution.status,
        iterations=solution.iterations,
    )
    if not result.disagreement <= AGREEMENT_TOL * max(1.0, math.fabs(theta)):
        raise ShortestTurnaroundError(
            f"shortest turnaround: the NLP's entry angle {theta:.12f} rad differs from the "
            f"closed form's {closed.entry_theta:.12f} rad by {result.disagreement:.3e}"
        )
    return result
