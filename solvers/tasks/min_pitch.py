"""Task 3: the smallest pitch at which the head reaches the turnaround disc untouched.

For a pitch p the approach is the motion from t = 0 until the head's front
handle reaches the disc of radius R; p is feasible when no two non-adjacent
benches touch during the whole approach. The condition is semi-infinite (every
moment counts), and the worst moment need not be the last one.

Three methods, each checking the others:

* a **sweep** over pitches, each certified by the exact certificate
  (:mod:`solvers.independent.certificate`): feasible or not, the nearest miss, the contact;
  it brackets the answer and shows whether feasibility is monotone;
* the **grazing NLP** (:mod:`formulation.grazing`), pitch as a decision
  variable: at the smallest feasible pitch the binding pair's gap has a
  minimum of exactly zero in time (or reaches zero as the approach ends);
* the certificate at p* + 1e-6 m (no contact) and p* - 1e-6 m (contact), and,
  on request (``bisect=True``, always in the tests), an **independent
  bisection** on the pitch with the certificate alone.
"""

from __future__ import annotations

import functools
import math
import multiprocessing as mp
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field

import numpy as np

from formulation.dragon import CONTEST_DRAGON, Dragon
from formulation.grazing import Contact, grazing_nlp
from formulation.paths import ArchimedeanSpiral
from formulation.validation import require_positive
from solvers.independent import certificate as cert
from solvers.independent import rectangles
from solvers.numerics.ipopt import IpoptProblem, IpoptSettings
from solvers.numerics.path_eval import PathEvaluator
from solvers.tasks.coiling import MAX_HEAD_SPEED, coiling_trajectory
from solvers.tasks.termination import candidate_pairs, witness

PITCH_TOL = 1e-6
"""Certificates at answer +- this (m) must say feasible / infeasible."""
BISECTION_TOL = 5e-7
"""Width (m) the independent bisection narrows its bracket to."""
AGREEMENT_TOL = 1e-6
"""Largest accepted |p_NLP - p_bisection| (m)."""

WORKERS = min(2, os.cpu_count() or 1)
"""Processes for the sweep: the certificates of different pitches are independent."""

GRAZING_SETTINGS = IpoptSettings(tol=1e-12, constr_viol_tol=1e-12, residual_tol=1e-10)


@dataclass(frozen=True)
class Approach:
    """One pitch examined over the whole approach by the certificate."""

    pitch: float
    t_end: float
    certificate: cert.Certificate

    @property
    def feasible(self) -> bool:
        return not self.certificate.contact

    @property
    def smallest_gap(self) -> float:
        """The nearest miss (feasible) or 0 at the first contact (m)."""
        return float(self.certificate.closest.get("gap", np.inf)) if self.feasible else 0.0


@dataclass(frozen=True)
class MinPitch:
    """The smallest pitch and its evidence."""

    pitch: float
    t: float
    contact: Contact
    head_radius: float
    head_polar_angle: float
    at_end: bool
    bisection: tuple[float, float] | None
    above: Approach
    below: Approach
    sweep: list[Approach]
    islands: list[tuple[float, float]]
    nlp: dict
    seconds: dict = field(default_factory=dict)


class MinPitchError(RuntimeError):
    """The NLP's pitch is not confirmed by the certificates."""


def approach_end(pitch: float, radius: float, start_turn: float, head_speed: float) -> float:
    """Time (s) at which the head's front handle reaches the disc of ``radius``.

    Raises
    ------
    ValueError
        If the radius is not positive, or the head starts inside the disc.
    """
    radius = require_positive("radius", radius, "m")
    head_speed = require_positive("head_speed", head_speed, "m/s", MAX_HEAD_SPEED)
    spiral = ArchimedeanSpiral(pitch)
    start = spiral.polar_angle_of_turn(start_turn)
    if radius >= spiral.b * start:
        raise ValueError(
            f"radius must be < {spiral.b * start:.6f} m, the head's start radius for pitch "
            f"{pitch} m and start_turn {start_turn}; got {radius!r}"
        )
    s = PathEvaluator(spiral, spiral.params).arc_length(np.array([start, radius / spiral.b]))
    return float((s[0] - s[1]) / head_speed)


def examine(
    pitch: float,
    radius: float = 4.5,
    start_turn: float = 16.0,
    head_speed: float = 1.0,
    dragon: Dragon = CONTEST_DRAGON,
) -> Approach:
    """Certify the approach at ``pitch``: contact or not, nearest miss."""
    t_end = approach_end(pitch, radius, start_turn, head_speed)
    motion = cert.spiral_motion(pitch, head_speed, 2 * math.pi * start_turn, dragon)
    # locate=False: a proven contact ends the search (where exactly is not needed here)
    settings = cert.CertificateSettings(locate=False)
    return Approach(pitch, t_end, cert.certify(motion, dragon, 0.0, t_end, settings))


def sweep(
    pitches: Sequence[float],
    radius: float = 4.5,
    start_turn: float = 16.0,
    head_speed: float = 1.0,
    dragon: Dragon = CONTEST_DRAGON,
    report: Callable[[Approach], None] | None = None,
    workers: int = WORKERS,
) -> list[Approach]:
    """:func:`examine` every pitch, in ``workers`` processes, in the order given.

    ``report`` is called with each result as it arrives (for a progress display).
    """
    job = functools.partial(
        _examine_pitch, radius=radius, start_turn=start_turn, head_speed=head_speed, dragon=dragon
    )
    pitches = [float(p) for p in pitches]
    if workers <= 1 or len(pitches) < 2:
        results = []
        for pitch in pitches:
            results.append(job(pitch))
            if report is not None:
                report(results[-1])
        return results
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as pool:
        futures = {pool.submit(job, pitch): k for k, pitch in enumerate(pitches)}
        results: list[Approach | None] = [None] * len(pitches)
        for future in as_completed(futures):
            results[futures[future]] = future.result()
            if report is not None:
                report(results[futures[future]])
    return results


def _examine_pitch(pitch: float, **kwargs) -> Approach:
    return examine(pitch, **kwargs)


def feasible_islands(results: list[Approach]) -> tuple[int, list[tuple[float, float]]]:
    """Index of the first pitch of the last feasible run, and earlier feasible runs.

    The answer lies between the last infeasible pitch and the start of the
    feasible run that continues to the end of the sweep; feasible runs below
    it are islands, reported separately.
    """
    feasible = [r.feasible for r in results]
    if not feasible[-1]:
        raise ValueError(
            f"pitch range has no feasible pitch at its top ({results[-1].pitch} m): every "
            "pitch up to there collides; sweep higher pitches"
        )
    if all(feasible):
        raise ValueError(
            f"pitch range must start with an infeasible pitch: {results[0].pitch} m is "
            "already collision-free; sweep lower pitches"
        )
    first = len(feasible) - 1
    while feasible[first - 1]:
        first -= 1
    islands, k = [], 0
    while k < first:
        if feasible[k]:
            start = k
            while feasible[k + 1] and k + 1 < first:
                k += 1
            islands.append((results[start].pitch, results[k].pitch))
        k += 1
    return first, islands


def bisect_pitch(
    low: float, high: float, examine_pitch: Callable[[float], Approach], tol: float = BISECTION_TOL
) -> tuple[float, float]:
    """Narrow [low (contact), high (no contact)] to ``tol`` with the certificate alone."""
    while high - low > tol:
        middle = 0.5 * (low + high)
        if examine_pitch(middle).feasible:
            high = middle
        else:
            low = middle
    return low, high


def min_pitch(
    pitches: Sequence[float] = tuple(np.round(np.arange(0.30, 0.6001, 0.01), 2)),
    radius: float = 4.5,
    start_turn: float = 16.0,
    head_speed: float = 1.0,
    dragon: Dragon = CONTEST_DRAGON,
    report: Callable[[Approach], None] | None = None,
    bisect: bool = False,
    workers: int = WORKERS,
) -> MinPitch:
    """The smallest pitch of the feasible range that reaches the top of ``pitches``.

    The NLP's answer is always confirmed by certificates at +- ``PITCH_TOL``;
    with ``bisect`` it is also compared with an independent bisection of the
    sweep's bracket by the certificate alone (~15 more certificates). With
    ``workers`` > 1 the sweep runs in that many processes (a script that calls
    this then needs the ``if __name__ == "__main__":`` guard); 1 runs in-process.

    Raises
    ------
    ValueError
        Bad radius, or a pitch range without a feasible pitch (or without an
        infeasible one below it).
    MinPitchError
        If the NLP, the bisection and the certificates disagree.
    """
    clock: dict[str, float] = {}
    started = time.perf_counter()
    for pitch in (pitches[0], pitches[-1]):
        approach_end(float(pitch), radius, start_turn, head_speed)
    results = sweep(pitches, radius, start_turn, head_speed, dragon, report, workers)
    first, islands = feasible_islands(results)
    clock["sweep"] = time.perf_counter() - started

    started = time.perf_counter()
    grazing = _solve_grazing(results[first], radius, start_turn, head_speed, dragon)
    clock["grazing NLP"] = time.perf_counter() - started

    started = time.perf_counter()

    def check(pitch: float) -> Approach:
        return examine(pitch, radius, start_turn, head_speed, dragon)

    bracket = None
    if bisect:
        bracket = bisect_pitch(results[first - 1].pitch, results[first].pitch, check)
    above, below = sweep(
        [grazing["pitch"] + PITCH_TOL, grazing["pitch"] - PITCH_TOL],
        radius,
        start_turn,
        head_speed,
        dragon,
        workers=workers,
    )
    clock["certificates" + (" and bisection" if bisect else "")] = time.perf_counter() - started
    result = MinPitch(
        pitch=grazing["pitch"],
        t=grazing["t"],
        contact=grazing["contact"],
        head_radius=grazing["head_radius"],
        head_polar_angle=grazing["head_polar_angle"],
        at_end=grazing["at_end"],
        bisection=bracket,
        above=above,
        below=below,
        sweep=results,
        islands=islands,
        nlp=grazing["nlp"],
        seconds=clock,
    )
    _confirm(result)
    return result


def _solve_grazing(
    feasible: Approach, radius: float, start_turn: float, head_speed: float, dragon: Dragon
) -> dict:
    """Polish the sweep's first feasible pitch to the grazing pitch with the NLP.

    The nearest miss of that pitch gives the binding pair, its corner and
    edge, the moment and the chain; if the nearest miss is the approach's last
    moment, the contact is demanded at the disc instead of a minimum in time.
    """
    closest = feasible.certificate.closest
    if "time" not in closest:
        raise MinPitchError(
            f"min pitch: the certificate at {feasible.pitch} m recorded no exact gap to start "
            "the grazing NLP from"
        )
    t0 = float(closest["time"])
    at_end = feasible.t_end - t0 < 1e-6 * max(1.0, feasible.t_end)
    start = coiling_trajectory(np.array([t0]), feasible.pitch, start_turn, head_speed, dragon)
    contact = _contact_features(start, dragon, tuple(closest["pair"]))
    others, angles, offsets = candidate_pairs([start], dragon)
    keep = [k for k, pair in enumerate(others) if pair != tuple(closest["pair"])]
    pairs = tuple(others[k] for k in keep)
    spiral = ArchimedeanSpiral(feasible.pitch)
    model = grazing_nlp(
        spiral,
        dragon,
        contact,
        pairs,
        radius=lambda u0, shape: shape[0] / (2 * math.pi) * u0,
        at_end=at_end,
    )
    problem = IpoptProblem(model.nlp, GRAZING_SETTINGS, "grazing")
    lbg, ubg = model.constraint_bounds()
    x0 = model.pack(
        start.u[:, 0], start.du_dt[:, 0], t0, spiral.params, angles[keep], offsets[keep]
    )
    solution = problem.solve(x0, np.array([head_speed, 2 * math.pi * start_turn, radius]), lbg, ubg)
    parts = model.unpack(solution.x)
    pitch = float(parts["shape"][0])
    u0 = float(parts["u"][0])
    return {
        "pitch": pitch,
        "t": parts["t"],
        "contact": contact,
        "head_radius": pitch / (2 * math.pi) * u0,
        "head_polar_angle": u0,
        "at_end": at_end,
        "nlp": {
            "status": solution.status,
            "iterations": solution.iterations,
            "max_constraint_residual": solution.residual,
            "other_pairs": len(pairs),
        },
    }


def _contact_features(moment, dragon: Dragon, pair: tuple[int, int]) -> Contact:
    """Which corner of the pair is nearest to which edge, by the exact test."""
    corners = rectangles.bench_corners(moment.x[:, 0], moment.y[:, 0], dragon)
    i, j = pair
    return witness(rectangles.signed_distance(corners[i], corners[j]), (), pair)


def _confirm(result: MinPitch) -> None:
    problems = []
    low, high = result.bisection or (-np.inf, np.inf)
    if not low - AGREEMENT_TOL <= result.pitch <= high + AGREEMENT_TOL:
        problems.append(
            f"the NLP's pitch {result.pitch:.9f} m is outside the bisection's bracket "
            f"[{low:.9f}, {high:.9f}] m by more than {AGREEMENT_TOL:.0e} m"
        )
    if not result.above.feasible:
        problems.append(f"at {result.above.pitch:.9f} m (answer + {PITCH_TOL:.0e}) benches touch")
    if result.below.feasible:
        problems.append(f"at {result.below.pitch:.9f} m (answer - {PITCH_TOL:.0e}) nothing touches")
    if problems:
        raise MinPitchError("min pitch: " + "; ".join(problems))
