"""Task 5's peak by the handle-by-handle numpy solver alone: the independent route.

The NLP route (``solvers.tasks.speed_limit``) finds rho*, the largest speed ratio of
any handle over a window of the passage, with CasADi and Ipopt. This module finds
it again with ``solvers.independent.turnaround_reference`` only, which shares no
code with ``formulation``: its own S-curve, chain solver and rigid-bench speeds.

1. **Scan** the window every :data:`REFERENCE_STEP` s (ten times finer than the
   NLP route's scan) and bracket the largest sampled ratio as the NLP route does
   (``solvers.numerics.speed_window.possible_intervals``).
2. **Zoom** from the best sample of every bracket: each level samples +-2
   spacings around the best sample a hundred times more densely, down to
   :data:`ZOOM_RESOLUTION`.
3. **Finite differences**: central differences of the positions check the peak
   speed once more, independently of the rigid-bench rule (unless the caller
   only wants the peak's moment and ratio, as the design loop's zooms do).

It also reads the evidence off its scan that the run reports: what a coarser
grid would have found (:func:`sampled_peak`), whether a coarser grid would have
bracketed the peak at every phase (:func:`bracket_phases`), and the next hill
of the envelope (:func:`next_hill`).

This module imports no CasADi and nothing of ``formulation`` but
``formulation.validation`` (through ``solvers.numerics.speed_window``). Times are
in s at 1 m/s, i.e. the head's distance past the entry in metres. Run as
``python -m solvers.independent.speed_peak`` it is a worker process for
:func:`peak_search` (:func:`serve`), which lets the NLP route run meanwhile.
"""

from __future__ import annotations

import math
import pickle
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from solvers.independent import turnaround_reference as reference
from solvers.numerics.speed_window import (
    TIE_TOL,
    check_handles,
    check_step,
    check_window,
    possible_intervals,
    sample_grid,
)

REFERENCE_STEP = 0.05
"""Grid step (s) of the independent solver's own scan of the whole window."""
ZOOM_RESOLUTION = 1e-10
"""The zoom stops when its sample spacing (s) is below this."""
ZOOM_POINTS = 401
"""Samples per zoom level across +-2 spacings around the best sample (spacing / 100).

Few levels of many samples: most of a chain solve's work is per handle, not
per time (8 links: 2.8 ms for 401 times, 1.7 ms for 41), so half as many levels
of 401 samples reach the resolution sooner than levels of 41 (an 8-bench design
run, one each: 23 s with 401, 29 s with 41)."""
FD_STEP = 1e-4
"""Time step (s) of the central finite differences."""


@dataclass(frozen=True)
class IndependentPeak:
    """rho* by the handle-by-handle numpy solver alone (no CasADi).

    Attributes
    ----------
    ratio, time, handle, tied_handles
        The largest rigid-bench speed ratio, its moment (s at 1 m/s) and the
        handles that reach it.
    finite_difference_ratio
        |p(t + h) - p(t - h)| / (2 h) of ``handle`` at ``time`` (h = :data:`FD_STEP`);
        None if the caller did not ask for it (``peak_search(finite_differences=False)``).
    peak_parameters
        The path parameter u of every handle at ``time``, from the chain solved
        at that moment alone (the one that confirms the ratio).
    grid_step, grid_times, grid_envelope, grid_handle
        The dense scan of the whole window: its step (s), times, every
        sample's largest ratio and the handle that has it.
    zoom_levels
        Levels of the zoom refinement.
    seconds
        Wall time of the scan and of the zoom.
    """

    ratio: float
    time: float
    handle: int
    tied_handles: tuple[int, ...]
    finite_difference_ratio: float | None
    grid_step: float
    grid_times: np.ndarray
    grid_envelope: np.ndarray
    grid_handle: np.ndarray
    zoom_levels: int
    peak_parameters: np.ndarray
    seconds: dict = field(default_factory=dict)

    @property
    def regular_samples(self) -> int:
        """Samples on the regular grid (the window's end is appended when off it)."""
        times, n = self.grid_times, self.grid_times.size
        on_grid = abs(times[-1] - (times[0] + self.grid_step * (n - 1))) <= 1e-9 * self.grid_step
        return n if on_grid else n - 1

    def stride(self, step: float) -> int:
        """How many scan steps make ``step``; a ``ValueError`` unless it is a multiple."""
        every = round(step / self.grid_step)
        if every < 1 or abs(every * self.grid_step - step) > 1e-9 * step:
            raise ValueError(
                f"step must be a multiple of the scan's {self.grid_step:g} s, got {step!r}"
            )
        return every


def reference_ratios(
    curve: reference.SCurve, link_lengths: np.ndarray, times: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Handles' parameters and rigid-bench speed ratios at ``times`` (n_handles x n_times).

    The rates come from the same chain solve, from the points and tangents it
    evaluated at the handles (``chain_with_rates``), not from the path sampled
    again at the handles' parameters.
    """
    u, _, _, rate = reference.chain_with_rates(
        curve, np.asarray(link_lengths), np.asarray(times, float), 1.0
    )
    return u, np.abs(rate)


def _zoom(
    curve: reference.SCurve,
    link_lengths: np.ndarray,
    handles: np.ndarray,
    centre: float,
    spacing: float,
    window: tuple[float, float],
) -> tuple[float, float, int]:
    """Refine a best sample: resample +-2 spacings around it 100 times denser, repeatedly.

    Near the top the envelope (the largest ratio over the handles) is
    unimodal, smooth or with a kink, so its maximum stays within one spacing
    of the best sample and each level keeps it. Returns (time, ratio, levels).
    """
    levels = 0
    ratio = -math.inf
    while spacing > ZOOM_RESOLUTION:
        offsets = np.linspace(-2, 2, ZOOM_POINTS)
        times = np.unique(np.clip(centre + spacing * offsets, *window))
        try:
            ratios = reference_ratios(curve, link_lengths, times)[1]
        except RuntimeError as error:  # e.g. a fold of the chain the zoom climbed towards
            raise RuntimeError(
                f"{error}, zooming in on t = {centre:.9g} s "
                f"(samples {spacing * (offsets[1] - offsets[0]):.3g} s apart)"
            ) from error
        envelope = ratios[handles].max(axis=0)
        best = int(np.argmax(envelope))
        centre, ratio = float(times[best]), float(envelope[best])
        spacing *= 4 / (ZOOM_POINTS - 1)
        levels += 1
    return centre, ratio, levels


def peak_search(
    curve: reference.SCurve,
    link_lengths: np.ndarray,
    window: tuple[float, float],
    step: float = REFERENCE_STEP,
    handles: Sequence[int] | None = None,
    scanned: np.ndarray | None = None,
    finite_differences: bool = True,
) -> IndependentPeak:
    """rho* over ``window`` by the numpy solver: dense scan, bracket, zoom, finite differences
    (``finite_differences``).

    Every run of the bracket is zoomed from its best sample and the best
    result is kept.

    Parameters
    ----------
    curve
        The S-curve, as the numpy solver constructs it.
    link_lengths
        Distance between handles k and k + 1 (m).
    window
        ``(start, end)`` in s at 1 m/s; the caller keeps it inside the passage
        its model supports.
    step
        Grid step (s) of the scan; for a window shorter than eight steps, an
        eighth of the window.
    handles
        Only these handles count (default: all).
    scanned
        The scan's ratios if the caller has them: |rate| of every handle at
        ``sample_grid(*window, step)`` from its own ``chain_with_rates`` of this
        curve and these links at 1 m/s, shape (len(link_lengths) + 1, n_times):
        all handles, whatever ``handles`` chooses. The same chain solve at the
        same times gives the same numbers, bit for bit, so a caller that has
        solved it (the design check) need not have it solved twice; the
        result's ``seconds["scan"]`` is then only the time to read it.
    finite_differences
        Whether to check the peak speed by central differences as well; a caller
        that only wants the peak's moment and ratio (the design loop, which seeds
        its NLP with them) need not solve the two chains they take.

    Raises
    ------
    ValueError
        If ``scanned`` does not have that shape.
    RuntimeError
        If the chain solver fails, or if the peak the zoom ends at is not found
        again by the chain solved at its moment alone (a chain that folds there,
        where the ratio has no finite maximum).
    """
    links = np.asarray(link_lengths, float)
    window = check_window(window)
    chosen = check_handles(handles, links.size + 1)
    step = check_step("step", step, window)
    started = time.perf_counter()
    times = sample_grid(*window, step)
    if scanned is None:
        ratios = reference_ratios(curve, links, times)[1][chosen]
    else:
        wanted = (links.size + 1, times.size)
        if np.shape(scanned) != wanted:
            raise ValueError(
                f"scanned must have shape {wanted} (handles, scan times), got {np.shape(scanned)}"
            )
        ratios = np.asarray(scanned, float)[chosen]
    envelope, handle = ratios.max(axis=0), chosen[ratios.argmax(axis=0)]
    seconds = {"scan": time.perf_counter() - started}
    started = time.perf_counter()
    found = []
    for i, j in possible_intervals(times, envelope):
        best = i + int(np.argmax(envelope[i : j + 1]))
        found.append(_zoom(curve, links, chosen, float(times[best]), step, window))
    peak_time, ratio, levels = max(found, key=lambda item: item[1])
    u_at, ratios_at = reference_ratios(curve, links, np.array([peak_time]))
    at = ratios_at[chosen, 0]
    tied = tuple(int(k) for k in chosen[at >= ratio * (1 - TIE_TOL)])
    if not tied:  # e.g. where a handle's nearest root folds away and the ratio is unbounded
        raise RuntimeError(
            f"the peak ratio {ratio:.9g} zoomed to at t = {peak_time:.9g} s is not found again "
            f"by the chain solved at that moment alone (largest ratio {np.max(at):.9g}): "
            f"the chain is ill-conditioned there"
        )
    difference = None
    if finite_differences:
        speeds = reference.finite_difference_speeds(
            curve, links, np.array([peak_time]), 1.0, FD_STEP
        )
        difference = float(speeds[tied[0], 0])
    seconds["zoom"] = time.perf_counter() - started
    return IndependentPeak(
        ratio=ratio,
        time=peak_time,
        handle=tied[0],
        tied_handles=tied,
        finite_difference_ratio=difference,
        grid_step=step,
        grid_times=times,
        grid_envelope=envelope,
        grid_handle=handle,
        zoom_levels=levels,
        peak_parameters=u_at[:, 0],
        seconds=seconds,
    )


def state_disagreement(
    curve: reference.SCurve,
    link_lengths: np.ndarray,
    moment: float,
    u: np.ndarray,
    w: np.ndarray,
    handle: int,
) -> tuple[float, float, float]:
    """Another solver's dragon (parameters ``u``, rates ``w``) against the numpy solver's.

    Returns the largest position difference (m) at ``moment``, the largest
    speed-ratio difference (rigid-bench rule against |w|) and the
    finite-difference speed ratio of ``handle`` there.
    """
    links = np.asarray(link_lengths, float)
    at = np.array([moment])
    own_u, ratios = reference_ratios(curve, links, at)
    x, y = reference.points(curve, own_u[:, 0])
    other_x, other_y = reference.points(curve, np.asarray(u, float))
    position = float(np.max(np.hypot(x - other_x, y - other_y)))
    ratio = float(np.max(np.abs(ratios[:, 0] - np.abs(w))))
    difference = reference.finite_difference_speeds(curve, links, at, 1.0, FD_STEP)
    return position, ratio, float(difference[handle, 0])


def sampled_peak(independent: IndependentPeak, step: float) -> tuple[float, float, int]:
    """What sampling the window every ``step`` s from its start finds: (ratio, time, handle).

    Read off the independent scan, whose grid contains the grid of every
    multiple of its step (``step`` must be one).
    """
    index = np.arange(0, independent.regular_samples, independent.stride(step))
    j = int(index[np.argmax(independent.grid_envelope[index])])
    return (
        float(independent.grid_envelope[j]),
        float(independent.grid_times[j]),
        int(independent.grid_handle[j]),
    )


def bracket_phases(independent: IndependentPeak, step: float, peak_time: float) -> dict:
    """Would a scan of step ``step`` have bracketed ``peak_time``, at every phase of its grid?

    Each grid (step ``step``, starting k scan steps after the window's start)
    is read off the independent scan and bracketed by
    :func:`solvers.numerics.speed_window.possible_intervals`, as the NLP route
    brackets its own scan.
    """
    every = independent.stride(step)
    found = []
    for phase in range(every):
        index = np.arange(phase, independent.regular_samples, every)
        times, values = independent.grid_times[index], independent.grid_envelope[index]
        runs = possible_intervals(times, values)
        inside = any(times[i] <= peak_time <= times[j] for i, j in runs)
        found.append((inside, len(runs), sum(times[j] - times[i] for i, j in runs)))
    return {
        "step_s": step,
        "phases": every,
        "phases_bracketing_the_peak": sum(inside for inside, _, _ in found),
        "phases_with_one_bracket": sum(count == 1 for _, count, _ in found),
        "widest_bracket_s": max(width for _, _, width in found),
    }


def next_hill(independent: IndependentPeak) -> dict:
    """The second-highest hill of the sampled envelope, and the largest ratio before the entry.

    The peak's hill is the stretch of the scan around the best sample on which
    the largest ratio falls monotonically to either side; the highest sample
    outside it is the next local peak (None if the hill fills the window).
    """
    times, envelope = independent.grid_times, independent.grid_envelope
    lo = hi = int(np.argmax(envelope))
    while lo > 0 and envelope[lo - 1] <= envelope[lo]:
        lo -= 1
    while hi < envelope.size - 1 and envelope[hi + 1] <= envelope[hi]:
        hi += 1
    outside = np.r_[0:lo, hi + 1 : envelope.size]
    j = int(outside[np.argmax(envelope[outside])]) if outside.size else None
    before = times < 0
    return {
        "peak_hill_s": [float(times[lo]), float(times[hi])],
        "next_highest_sampled_ratio": None if j is None else float(envelope[j]),
        "at_time_s": None if j is None else float(times[j]),
        "handle": None if j is None else int(independent.grid_handle[j]),
        "largest_ratio_before_the_entry": float(envelope[before].max()) if before.any() else None,
    }


def serve() -> None:
    """Worker: :func:`peak_search` on arguments pickled on stdin, the answer pickled on stdout.

    The answer is ``(True, result)`` or ``(False, error)``; an interrupted
    worker (Ctrl-C reaches the whole process group) ends without output.
    """
    try:
        arguments = pickle.load(sys.stdin.buffer)
        try:
            answer = (True, peak_search(*arguments))
        except Exception as error:  # raised again by the caller
            answer = (False, error)
        pickle.dump(answer, sys.stdout.buffer)
    except KeyboardInterrupt:
        sys.exit(130)


if __name__ == "__main__":
    # Run through the module's own name, so that the result's classes unpickle in the caller.
    from solvers.independent.speed_peak import serve as _serve

    _serve()
