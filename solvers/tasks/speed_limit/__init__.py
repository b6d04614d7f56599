r"""The speed limit (Task 5): the largest constant head speed that keeps every handle <= a limit.

Why one number decides it: speeds scale with the head's speed
---------------------------------------------------------------
On a fixed path with the arc length u as parameter (``TurnaroundPath``), the
chain equations of one instant are

    g_0 = u_0 + v t = 0            (the head has come v t past the entry),
    g_{k+1} = (|p(u_k) - p(u_{k+1})|^2 - d_k^2) / (2 d_k) = 0.

Time enters only through sigma = v t, the distance the head has travelled:
g(u, t; v) = G(u, v t). So if U(sigma) is the dragon when the head is sigma
past the entry, G(U(sigma), sigma) = 0, then u(t) = U(v t) at every head speed
v: the dragon passes through the same configurations, only the clock differs.
Differentiating, du/dt = v U'(sigma), and since |p'(u)| = 1 (u is arc length)
handle k moves with speed

    |v_k(t)| = v |U_k'(v t)| = v rho_k(v t),

where rho_k(sigma) is its speed at head speed 1 m/s with the head at sigma:
the **speed ratio**. (The same from the implicit-function theorem: J_u du/dt =
-J_t = -(v, 0, ..., 0) and J_u depends on the configuration only, so du/dt is
linear in v.) Over the supported window the fastest handle moves at v rho*,
rho* = max over k and sigma of rho_k(sigma), and

    max head speed = limit / rho*.

rho_0 = 1 (the head), so rho* >= 1. A window of the passage is given as
times at 1 m/s, which are the head's distances past the entry in metres; at
head speed v the same passage takes the times divided by v.

How rho* is found, and checked
------------------------------
:func:`speed_limit` runs two routes that share no solving code and refuses the
answer unless they agree:

* ``nlp_route`` (:func:`speed_peak`): scans of the Task 4 model, a square NLP
  per joint crossing (the kinks of rho) and a maximisation NLP per smooth piece
  between them (the NLPs are built in ``formulation.speed_peak``).
* ``solvers.independent.speed_peak`` (:func:`independent_peak`): the
  handle-by-handle numpy solver's own dense scan of the window, a zoom
  refinement and central finite differences. With ``parallel=True`` it runs in
  a worker process while the NLP route runs here; the numbers are the same
  either way.

``answer`` holds the result, :class:`SpeedLimit`, its verification (the two
max head speeds within :data:`AGREEMENT_TOL`, the NLP's dragon at the peak
against the numpy solver's, the finite differences) and the further evidence
the run reports. The window and input checks, grids and brackets that both
routes use are in ``solvers.numerics.speed_window``.
"""

from __future__ import annotations

import os
import pickle
import sys
from collections.abc import Sequence
from pathlib import Path
from subprocess import PIPE, Popen

import numpy as np

from formulation.dragon import CONTEST_DRAGON, Dragon
from formulation.turnaround import TurnaroundGeometry, s_curve
from formulation.validation import require_positive
from solvers.independent.speed_peak import (
    FD_STEP,
    REFERENCE_STEP,
    ZOOM_POINTS,
    ZOOM_RESOLUTION,
    IndependentPeak,
    next_hill,
    peak_search,
    reference_ratios,
    sampled_peak,
)
from solvers.independent.turnaround_reference import SCurve
from solvers.numerics.speed_window import (
    BOUND_SAFETY,
    TIE_TOL,
    WINDOW_ROUNDING,
    check_window,
    possible_intervals,
    sample_grid,
    upper_bounds,
)
from solvers.tasks.speed_limit.answer import (
    AGREEMENT_TOL,
    FD_KINK_TOL,
    FD_TOL,
    PIECES,
    SpeedLimit,
    answer,
    bench_factors,
    bracket_check,
    direct_check,
    locate,
    peak_location,
    peak_shape,
    piece_of,
    ratios_near_peak,
    sampled_answers,
    verify,
)
from solvers.tasks.speed_limit.nlp_route import (
    CROSSING_SETTINGS,
    END_GAP,
    FINE_STEP,
    JOINTS,
    MAXIMISE_SETTINGS,
    MIDDLE_STEP,
    SCAN_STEP,
    Candidate,
    Crossing,
    PeakProblems,
    PeakState,
    SpeedPeak,
    peak_problems,
    speed_peak,
)
from solvers.tasks.turnaround import check_dragon_fits, reference_curve, supported_times

__all__ = [
    "AGREEMENT_TOL",
    "BOUND_SAFETY",
    "CONTEST_WINDOW",
    "CROSSING_SETTINGS",
    "END_GAP",
    "FD_KINK_TOL",
    "FD_STEP",
    "FD_TOL",
    "FINE_STEP",
    "JOINTS",
    "MAXIMISE_SETTINGS",
    "MIDDLE_STEP",
    "PIECES",
    "REFERENCE_STEP",
    "SCAN_STEP",
    "TIE_TOL",
    "WINDOW_ROUNDING",
    "WINDOW_START",
    "ZOOM_POINTS",
    "ZOOM_RESOLUTION",
    "Candidate",
    "Crossing",
    "IndependentPeak",
    "PeakProblems",
    "PeakState",
    "SpeedLimit",
    "SpeedPeak",
    "bench_factors",
    "bracket_check",
    "check_limit",
    "check_window",
    "direct_check",
    "independent_peak",
    "locate",
    "next_hill",
    "peak_location",
    "peak_problems",
    "peak_shape",
    "piece_of",
    "possible_intervals",
    "ratios_near_peak",
    "reference_ratios",
    "sample_grid",
    "sampled_answers",
    "sampled_peak",
    "speed_limit",
    "speed_limit_within",
    "speed_peak",
    "supported_window",
    "upper_bounds",
    "verify",
]

WINDOW_START = -100.0
"""Default start of the window (s at 1 m/s): the head 100 m out on the in-spiral. Before
the entry every handle is on the in-spiral and, as on the Task 1 spiral
(docs/01-coiling-in.md), each is slower than the one in front: the largest ratio there is
the head's 1 (the scan confirms it to rounding)."""
CONTEST_WINDOW = (-100.0, 100.0)
"""The contest's Task 4 window (s at 1 m/s)."""


def supported_window(
    dragon: Dragon = CONTEST_DRAGON, start: float = WINDOW_START
) -> tuple[float, float]:
    """The default window (s at 1 m/s): from ``start`` to the last supported moment.

    The end is ``supported_times(1.0)[1]``, when the tail's rear handle would
    leave the in-spiral (369.16 s for the contest's dragon).
    """
    return float(start), float(supported_times(1.0, dragon)[1])


def check_limit(limit: float) -> float:
    """``limit`` (m/s) as a float, or a ``ValueError`` unless it is finite, > 0 and <= 100.

    (Beyond 100 m/s the answer's absolute tolerance of 1e-6 m/s is below the
    rounding of the speeds.)
    """
    return require_positive("limit", limit, "m/s", 100.0)


def independent_peak(
    geometry: TurnaroundGeometry,
    window: tuple[float, float],
    dragon: Dragon = CONTEST_DRAGON,
    step: float = REFERENCE_STEP,
    handles: Sequence[int] | None = None,
) -> IndependentPeak:
    """rho* over ``window`` by the numpy solver alone (``solvers.independent.speed_peak``).

    ``window`` must lie in ``supported_times(1.0, dragon)`` as for the NLP
    route; the numpy solver builds its own S-curve for ``geometry``.
    """
    window = check_window(window, supported_times(1.0, dragon))
    return peak_search(reference_curve(geometry), dragon.link_lengths, window, step, handles)


def _start_numpy_route(curve: SCurve, links: np.ndarray, window: tuple[float, float]) -> Popen:
    """:func:`peak_search` in a worker process of its own (numpy only, no CasADi loaded)."""
    root = str(Path(__file__).resolve().parents[3])  # the directory that holds solvers/
    paths = [root, *filter(None, [os.environ.get("PYTHONPATH")])]
    worker = Popen(
        [sys.executable, "-m", "solvers.independent.speed_peak"],
        stdin=PIPE,
        stdout=PIPE,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(paths)},
    )
    pickle.dump((curve, links, window), worker.stdin)
    worker.stdin.close()
    return worker


def _both_routes(
    geometry: TurnaroundGeometry,
    window: tuple[float, float],
    dragon: Dragon,
    scan_step: float,
    parallel: bool,
) -> tuple[SpeedPeak, IndependentPeak]:
    """The NLP route here and the numpy route, in a worker process if ``parallel``.

    The worker is ended at once if the NLP route fails or is interrupted. If
    it gives no answer (it could not start) the numpy route runs here after
    the NLP route, as with ``parallel=False``; an error of the numpy route
    itself is raised here as it is.
    """
    links = dragon.link_lengths
    if not (parallel and sys.executable):
        peak = speed_peak(geometry, window, dragon, scan_step)
        return peak, peak_search(reference_curve(geometry), links, window)
    check_dragon_fits(geometry, dragon)  # a path the dragon cannot follow: fail before starting
    curve = reference_curve(geometry)
    worker = _start_numpy_route(curve, links, window)
    try:
        peak = speed_peak(geometry, window, dragon, scan_step)
        output = worker.stdout.read()
        worker.wait()
    finally:
        if worker.poll() is None:
            worker.kill()
            worker.wait()
        worker.stdout.close()
    if worker.returncode != 0 or not output:
        return peak, peak_search(curve, links, window)
    succeeded, found = pickle.loads(output)  # from the worker this function started
    if not succeeded:
        raise found
    return peak, found


def speed_limit(
    limit: float = 2.0,
    pitch: float = 1.7,
    radius: float = 4.5,
    ratio: float = 2.0,
    window: tuple[float, float] | None = None,
    dragon: Dragon = CONTEST_DRAGON,
    scan_step: float = SCAN_STEP,
    *,
    parallel: bool = False,
) -> SpeedLimit:
    """The largest constant head speed for which no handle ever exceeds ``limit``.

    Parameters
    ----------
    limit
        Largest allowed handle speed (m/s), finite and > 0.
    pitch, radius, ratio
        The Task 4 path: in-spiral pitch (m), disc radius (m), r1 / r2.
    window
        The part of the passage that counts, ``(start, end)`` in s at 1 m/s
        (the head's distance past the entry, m); default
        :func:`supported_window`, the part of the passage the model supports.
    dragon
        The dragon.
    scan_step
        Grid step (s) of the NLP route's scan.
    parallel
        Run the independent route in a worker process while the NLP route
        runs here: on two cores the answer then takes the NLP route's time
        instead of the sum (``bench-dragon q5`` does). The numbers are the
        same. Default False: both routes run here, one after the other.

    Raises
    ------
    ValueError
        For a bad input; the message names it and its range.
    solvers.numerics.ipopt.SolveError
        If an NLP fails.
    VerificationError
        If the independent max head speed differs by more than
        :data:`AGREEMENT_TOL`, the peak state disagrees with the numpy solver,
        or the finite differences disagree with rho*.
    """
    limit = check_limit(limit)
    geometry = s_curve(pitch, radius, ratio)
    supported = supported_times(1.0, dragon)
    window = check_window(supported_window(dragon) if window is None else window, supported)
    peak, independent = _both_routes(geometry, window, dragon, scan_step, parallel)
    seconds = {**peak.seconds, **{f"independent {k}": v for k, v in independent.seconds.items()}}
    return answer(limit, geometry, window, dragon, peak, independent, seconds)


def speed_limit_within(
    result: SpeedLimit, window: tuple[float, float], *, parallel: bool = False
) -> tuple[SpeedLimit, bool]:
    """The answer when only ``window`` counts, and whether it is ``result`` itself.

    Only the part of ``window`` in the supported passage counts (a short
    dragon's passage may end before the contest's 100 s). If that part lies
    inside ``result.window`` and holds its peak, that peak is the window's
    peak as well; otherwise the part is searched on its own (``parallel`` as
    for :func:`speed_limit`).
    """
    earliest, latest = supported_times(1.0, result.dragon)
    start, end = check_window(window)
    start, end = check_window((max(start, earliest), min(end, latest)), (earliest, latest))
    inside = (
        result.window[0] <= start and end <= result.window[1] and start <= result.peak.time <= end
    )
    if inside:
        return result, True
    geometry = result.geometry
    own = speed_limit(
        result.limit,
        geometry.pitch,
        geometry.radius,
        geometry.ratio,
        window=(start, end),
        dragon=result.dragon,
        parallel=parallel,
    )
    return own, False
