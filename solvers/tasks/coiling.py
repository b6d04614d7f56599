"""Coiling in along an Archimedean spiral: Task 1's motion with its input checks.

This is the spiral front-end of :class:`solvers.numerics.trajectory.TrajectorySolver`:
it turns contest-style inputs (pitch, start turn, head speed, times) into the
solver's, refuses inputs the model cannot honour, and keeps one built solver
per (dragon, number of times), since the pitch is a parameter of the NLP.
"""

from __future__ import annotations

import functools

import numpy as np

from formulation.dragon import CONTEST_DRAGON, Dragon
from formulation.paths import ArchimedeanSpiral
from formulation.validation import require_positive
from solvers.numerics.path_eval import PathEvaluator
from solvers.numerics.trajectory import Trajectory, TrajectorySolver

MAX_PITCH = 100.0
"""Largest pitch (m) accepted: beyond it the dragon is a few turns of a huge spiral and
arc lengths lose the precision the 1e-9 m checks need (and 1e300 overflows)."""
MAX_HEAD_SPEED = 100.0
"""Largest head speed (m/s) accepted: the speed checks' absolute tolerances assume speeds of
order 1 m/s."""
MAX_START_TURN = 10_000.0
"""Largest start turn accepted, for the same reason."""


def check_start(pitch: float, start_turn: float, dragon: Dragon) -> None:
    """Raise ``ValueError`` unless the head starts outside the half-turn radius.

    Inside it a link can span more than half a turn, and the nearest root behind a
    handle is no longer the only one within reach (:meth:`ArchimedeanSpiral.half_turn_radius`).
    """
    floor = ArchimedeanSpiral(pitch).half_turn_radius(float(dragon.link_lengths.max()))
    if pitch * start_turn < floor:
        raise ValueError(
            f"start_turn must be >= {floor / pitch:.6f} for pitch {pitch} m: the head must "
            f"start at least {floor:.6f} m from the centre for the dragon to fit behind it, "
            f"got {start_turn!r}"
        )


def reachable_time(dragon: Dragon, pitch: float, start_turn: float, head_speed: float) -> float:
    """Latest time (s) at which the model holds: every link within half a turn.

    The head's front handle moves inwards; once its radius falls below
    :meth:`ArchimedeanSpiral.half_turn_radius` of the longest link, a link can
    span more than half a turn and the nearest-root certificate no longer
    applies (and soon after the head reaches the centre).
    """
    spiral = ArchimedeanSpiral(pitch)
    evaluator = PathEvaluator(spiral, spiral.params)
    floor = spiral.half_turn_radius(float(dragon.link_lengths.max())) / spiral.b
    start = spiral.polar_angle_of_turn(start_turn)
    s = evaluator.arc_length(np.array([start, floor]))
    return float((s[0] - s[1]) / head_speed)


def coiling_trajectory(
    times: np.ndarray,
    pitch: float = 0.55,
    start_turn: float = 16.0,
    head_speed: float = 1.0,
    dragon: Dragon = CONTEST_DRAGON,
) -> Trajectory:
    """Every handle at every requested time while the head coils in.

    Parameters
    ----------
    times
        Times in seconds (t = 0: the head's front handle at polar angle
        2 pi start_turn, on the positive x axis).
    pitch
        Spiral pitch in metres, > 0.
    start_turn
        Turn of the spiral the head starts on, > 0; the head must start at
        least :meth:`ArchimedeanSpiral.half_turn_radius` from the centre.
    head_speed
        Speed of the head's front handle along the spiral (m/s), > 0.
    dragon
        The dragon (default: the contest's).

    Raises
    ------
    ValueError
        For a bad parameter; the message names it and its allowed range.
    """
    pitch = require_positive("pitch", pitch, "m", MAX_PITCH)
    start_turn = require_positive("start_turn", start_turn, "turns", MAX_START_TURN)
    head_speed = require_positive("head_speed", head_speed, "m/s", MAX_HEAD_SPEED)
    times = np.asarray(times, float).ravel()
    if times.size == 0 or not np.all(np.isfinite(times)):
        raise ValueError("times must be a non-empty array of finite numbers (s)")
    check_start(pitch, start_turn, dragon)
    spiral = ArchimedeanSpiral(pitch)
    floor = spiral.half_turn_radius(float(dragon.link_lengths.max()))
    latest = reachable_time(dragon, pitch, start_turn, head_speed)
    if times.max() > latest:
        raise ValueError(
            f"times must be <= {latest:.6f} s for pitch {pitch} m, start_turn {start_turn} "
            f"and head_speed {head_speed} m/s: later the head is within {floor:.6f} m of "
            f"the spiral's centre; got {times.max()} s"
        )
    solver = _solver(dragon, times.size)
    return solver.solve(times, head_speed, spiral.polar_angle_of_turn(start_turn), spiral.params)


@functools.lru_cache(maxsize=8)
def _solver(dragon: Dragon, n_times: int) -> TrajectorySolver:
    return TrajectorySolver(ArchimedeanSpiral(1.0), dragon, n_times)
