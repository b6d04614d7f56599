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
    evaluator: PathEvaluator,
    dragon: Dragon,
    u: np.ndarray,
    times: np.ndarray,
    points: tuple[np.ndarray, np.ndarray] | None = None,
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
    points
        Optionally the points (x, y) of the path at ``u``, as ``evaluator``
        gives them (a caller that has them anyway saves most of the work).
        They stand in for the link's front point and, wherever
        ``u_k + (u_{k+1} - u_k)`` rounds to ``u_{k+1}`` exactly, for its last
        sample; everything else is evaluated, so the check decides exactly as
        without them.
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
    if points is None:
        front_x, front_y = evaluator.points(u[:-1])
        ahead_x, ahead_y = evaluator.points(inner)
    else:
        front_x, front_y = (np.asarray(p, float)[:-1] for p in points)
        ahead_x, ahead_y = _samples_with_known_end(evaluator, inner, u, points)
    ex, ey = ahead_x - front_x[:, None, :], ahead_y - front_y[:, None, :]
    distance = np.sqrt(ex * ex + ey * ey)  # not np.hypot: 7 times slower, no overflow to guard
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


def _samples_with_known_end(
    evaluator: PathEvaluator,
    inner: np.ndarray,
    u: np.ndarray,
    points: tuple[np.ndarray, np.ndarray],
) -> tuple[np.ndarray, np.ndarray]:
    """Points at ``inner`` (links x samples x times), the last sample taken from ``points``.

    The last sample of link k is at u_k + 1 x (u_{k+1} - u_k), which is u_{k+1}
    up to rounding; where it is u_{k+1} bit for bit its point is the known
    point of handle k + 1, elsewhere it is evaluated like every interior sample.
    """
    ahead_x, ahead_y = np.empty(inner.shape), np.empty(inner.shape)
    ahead_x[:, :-1], ahead_y[:, :-1] = evaluator.points(inner[:, :-1])
    end = inner[:, -1]
    ahead_x[:, -1] = np.asarray(points[0], float)[1:]
    ahead_y[:, -1] = np.asarray(points[1], float)[1:]
    moved = end != u[1:]
    if np.any(moved):
        ahead_x[:, -1][moved], ahead_y[:, -1][moved] = evaluator.points(end[moved])
    return ahead_x, ahead_y
