"""The window of a speed-peak search: input checks, sample grids and brackets.

Both routes of Task 5 scan a window of the passage on a grid and keep the grid
intervals that may hold the maximum: the NLP route
(``solvers.tasks.speed_limit.nlp_route``) and the independent numpy route
(``solvers.independent.speed_peak``). This is their shared bookkeeping. It
imports no CasADi and nothing of ``formulation`` but ``formulation.validation``,
so that the independent route can use it and stay independent of the model.

Times are in s at a head speed of 1 m/s, i.e. the head's distance past the
entry in metres (docs/05-speed-limit.md, section 1.3).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from formulation.validation import require_integer, require_number, require_positive

BOUND_SAFETY = 2.0
"""Factor on the local slope in the bound of :func:`upper_bounds`."""
TIE_TOL = 1e-9
"""Handles whose speed ratios differ by less (relative) share the peak."""
WINDOW_ROUNDING = 1e-12
"""Relative amount by which a window may end past the supported passage (then clipped)."""


def check_window(
    window: Sequence[float], supported: tuple[float, float] = (-math.inf, math.inf)
) -> tuple[float, float]:
    """``window`` as ``(start, end)`` in s at 1 m/s, or a ``ValueError`` naming the range.

    Both ends must be finite numbers, start < end, and both inside
    ``supported`` (``(earliest, latest)``, the passage the caller's model
    holds on). An end past ``latest`` by rounding only (369.16 for
    369.15999999999997) is moved onto it.
    """
    try:
        start, end = window
    except (TypeError, ValueError):
        raise ValueError(
            f"window must be two numbers (start, end) in s at 1 m/s, got {window!r}"
        ) from None
    start = require_number("window start", start, unit="s")
    end = require_number("window end", end, unit="s")
    if not start < end:
        raise ValueError(f"window must have start < end (s), got {window!r}")
    earliest, latest = supported
    if start < earliest or end > latest + WINDOW_ROUNDING * max(1.0, abs(latest)):
        raise ValueError(
            f"window must lie in the supported passage [{earliest:.10g}, {latest:.10g}] s "
            f"(at 1 m/s; later the tail's rear handle leaves the in-spiral), got {window!r}"
        )
    return start, min(end, latest)


def check_step(name: str, step: float, window: tuple[float, float]) -> float:
    """A positive grid step (s), shrunk to an eighth of the window for a short window."""
    step = require_positive(name, step, "s")
    return min(step, (window[1] - window[0]) / 8)


def check_handles(handles: Sequence[int] | None, n_handles: int) -> np.ndarray:
    """Handle indices as a sorted array without repeats (default: all), or a ``ValueError``.

    Handle 0 is the head's front handle, ``n_handles - 1`` the tail's rear handle.
    """
    if handles is None:
        return np.arange(n_handles)
    listed = np.asarray(handles).ravel()
    if listed.size == 0:
        raise ValueError(f"handles must be a non-empty list of integers, got {handles!r}")
    for k in listed:
        require_integer("handles", k.item(), 0, n_handles - 1)
    return np.unique(listed.astype(int))


def sample_grid(start: float, end: float, step: float) -> np.ndarray:
    """``start + step * j`` up to ``end``, and ``end`` itself if it is not on the grid.

    Integer multiples, not accumulated sums, so a grid of 0.1 s from -100 s
    holds 14.5 s to rounding and contains the grid of 1 s.
    """
    count = int(math.floor((end - start) / step * (1 + 1e-12))) + 1
    times = start + step * np.arange(count)
    if end - times[-1] > 1e-9 * step:
        times = np.append(times, end)
    return np.minimum(times, end)


def upper_bounds(times: np.ndarray, values: np.ndarray, safety: float = BOUND_SAFETY) -> np.ndarray:
    """An estimated upper bound of ``values`` on every grid interval (last axis: time).

    Between two samples a function with slope at most L exceeds the larger
    sample by at most L h / 2. L is estimated by the largest sampled slope of
    the interval and its two neighbours, times ``safety``. An estimate, not a
    proof: a spike narrower than the grid can hide from it. What makes it
    trustworthy here is the independent scan on a ten times finer grid.
    """
    values = np.asarray(values, float)
    h = np.diff(times)
    slope = np.abs(np.diff(values, axis=-1)) / h
    padded = np.concatenate([slope[..., :1], slope, slope[..., -1:]], axis=-1)
    local = np.maximum(np.maximum(padded[..., :-2], padded[..., 1:-1]), padded[..., 2:])
    return np.maximum(values[..., :-1], values[..., 1:]) + safety * local * h / 2


def possible_intervals(
    times: np.ndarray, values: np.ndarray, level: float | None = None
) -> list[tuple[int, int]]:
    """Runs ``(i, j)`` of sample indices whose intervals may reach ``level``.

    ``level`` defaults to the best sample: the runs then bracket the maximum
    (under the bound of :func:`upper_bounds`). Each run covers the samples
    ``i..j``; adjacent possible intervals are merged.
    """
    level = float(np.max(values)) if level is None else level
    possible = np.flatnonzero(upper_bounds(times, values) >= level)
    if possible.size == 0:
        return []
    runs = np.split(possible, np.flatnonzero(np.diff(possible) > 1) + 1)
    return [(int(run[0]), int(run[-1]) + 1) for run in runs]
