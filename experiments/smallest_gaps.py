"""The smallest gap over all pairs of benches at many times, for the gap figures.

Numpy and the independent solver's motion alone (no matplotlib, no CasADi), so
that it can run in a worker process while the figures are drawn (Task 3).
"""

from __future__ import annotations

import math

import numpy as np

from formulation.dragon import Dragon
from solvers.independent import rectangles
from solvers.independent.certificate import Motion, spiral_motion

_BLOCK = 1 << 16
"""(pair, time) values :func:`smallest_gaps` computes at a time."""


def smallest_gaps(
    motion: Motion, dragon: Dragon, times: np.ndarray, exact_below: float = 0.01
) -> np.ndarray:
    """Smallest signed distance over all non-adjacent pairs at each time (m).

    The separating-axis value (exact when benches overlap or touch, a lower
    bound when apart) screens the pairs; where it is below ``exact_below`` the
    exact signed distance replaces it. So the curve is exact wherever it is
    below ``exact_below``, which is all the figure is about. Pairs more than
    0.5 m apart by their circumscribed circles at all of 20 sample times are
    left out: no pair closes 0.5 m between two samples.
    """
    x, y, _, _ = motion(times)
    frames = rectangles.bench_frames(x, y, dragon)
    centre = np.stack([frames.cx, frames.cy], axis=-1)
    reach = np.hypot(frames.half_u, frames.half_v)
    i, j = np.triu_indices(dragon.n_benches, k=2)
    sampled = slice(None, None, max(1, times.size // 20))
    apart = np.linalg.norm(centre[i, sampled] - centre[j, sampled], axis=2)
    near = np.flatnonzero((apart - reach[i, sampled] - reach[j, sampled]).min(axis=1) < 0.5)
    i, j = i[near], j[near]
    corners = rectangles.bench_corners(x, y, dragon)
    smallest = np.full(times.size, np.inf)
    step = max(1, _BLOCK // times.size)  # pairs at a time: their frames stay in cache
    for lo in range(0, i.size, step):
        a, b = i[lo : lo + step], j[lo : lo + step]
        gap = rectangles.separating_axis_gap(_frames(frames, a), _frames(frames, b))
        close = gap < exact_below
        pair, moment = np.nonzero(close)
        exact = rectangles.signed_distance(corners[a[pair], moment], corners[b[pair], moment])
        gap[close] = exact.distance
        np.minimum(smallest, gap.min(axis=0), out=smallest)
    return smallest


def _frames(frames: rectangles.RectangleFrames, benches: np.ndarray) -> rectangles.RectangleFrames:
    return rectangles.RectangleFrames(**{k: v[benches] for k, v in vars(frames).items()})


def approach_gaps(
    pitch: float, start_turn: float, head_speed: float, dragon: Dragon, end: float
) -> tuple[np.ndarray, np.ndarray]:
    """The head's distance from the centre and the smallest gap (m) over the last 20 s of
    the approach that ends at ``end`` (s; :func:`solvers.tasks.min_pitch.approach_end`),
    every 0.01 s of head travel."""
    times = np.arange(max(0.0, end - 20.0 / head_speed), end, 0.01 / head_speed)
    times = np.append(times, end)
    motion = spiral_motion(pitch, head_speed, 2 * math.pi * start_turn, dragon)
    gaps = smallest_gaps(motion, dragon, times)
    x, y, _, _ = motion.front(times, 2)  # the head's bench: where the head is
    return np.hypot(x[0], y[0]), gaps
