"""Which root did the solver find? The check that each handle is the nearest behind.

The circle of one link length around a handle meets the path in several points.
The physical next handle is the first of them behind: walking back along the
path from handle k, the distance to handle k grows from 0 and must reach the
link length for the first time exactly at handle k + 1. The check samples the
distance at interior points of every link's parameter interval (a sampled
check, ``SAMPLES_PER_LINK`` points) and demands that it grows strictly and
stays below the link length there. A far root (one turn
further out) fails it: on the way there the distance rises above the link
length and falls again.
"""

from __future__ import annotations

import numpy as np

from formulation.dragon import Dragon
from solvers.numerics.path_eval import PathEvaluator

SAMPLES_PER_LINK = 4


class WrongRootError(RuntimeError):
    """A handle sits on a root of its link equation that is not the nearest one."""


def check_nearest_roots(
    evaluator: PathEvaluator, dragon: Dragon, u: np.ndarray, times: np.ndarray
) -> None:
    """Raise :class:`WrongRootError` unless every handle is the nearest root behind.

    Parameters
    ----------
    evaluator
        The path, evaluated numerically.
    dragon
        Supplies the link lengths.
    u
        Handle parameters, shape (n_handles, n_times).
    times
        The times of the columns of ``u``, for the error message.
    """
    step = np.diff(u, axis=0)
    if np.any(step <= 0):
        k, j = np.argwhere(step <= 0)[0]
        raise WrongRootError(
            f"handle {k + 1} is not behind handle {k} at t = {times[j]} s "
            f"(parameter step {step[k, j]:.3e})"
        )
    fractions = np.arange(1, SAMPLES_PER_LINK + 1) / SAMPLES_PER_LINK
    inner = u[:-1, None, :] + fractions[None, :, None] * step[:, None, :]
    front_x, front_y = evaluator.points(u[:-1])
    ahead_x, ahead_y = evaluator.points(inner)
    distance = np.hypot(ahead_x - front_x[:, None, :], ahead_y - front_y[:, None, :])
    links = dragon.link_lengths[:, None, None]
    shrinking = (np.diff(distance, axis=1) <= 0).any(axis=1)
    too_far = (distance[:, :-1, :] >= links).any(axis=1)
    bad = shrinking | too_far
    if np.any(bad):
        k, j = np.argwhere(bad)[0]
        raise WrongRootError(
            f"handle {k + 1} at t = {times[j]} s is not the nearest root behind "
            f"handle {k}: the distance along the way is not below {dragon.link_lengths[k]} m"
        )
