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
  on request (``bisect=True``, always in the tests), an **independent search**
  on the pitch with the certificate alone (:func:`bracket_pitch`): estimates
  of where the nearest miss reaches zero, safeguarded by bisection, narrow the
  sweep's bracket to 5e-7 m without the NLP.

The certificates of different pitches are independent, so they are computed
together (:func:`solvers.independent.certificate.certify_many`, which shares
the reference solver's calls among them) and shared between this process and
``workers - 1`` worker processes. The search's first round depends on the sweep
alone, so a worker certifies it while this process solves the NLP and then
certifies p* +- 1e-6 m (with one process, those go with the search's first
round). That decides only what is computed when: the search runs on the
certificates' answers alone.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager, nullcontext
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
"""Width (m) the independent search narrows its bracket to."""
MAX_BRACKET_ROUNDS = 3 * 64
"""Rounds of the independent search before it gives up: it at least halves its bracket
every three rounds, and 64 halvings take any bracket of the sweep to BISECTION_TOL."""
AGREEMENT_TOL = 1e-6
"""Largest accepted distance (m) of the NLP's pitch from the independent search's bracket."""

WORKERS = min(2, os.cpu_count() or 1)
"""Processes (this one included) that certify pitches: the certificates of different
pitches are independent."""

CERTIFICATE_SETTINGS = cert.CertificateSettings(locate=False)
"""A proven contact ends the search (where exactly is not needed here)."""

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
    search: tuple[Approach, ...]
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
    return examine_many([pitch], radius, start_turn, head_speed, dragon)[0]


def examine_many(
    pitches: Sequence[float],
    radius: float = 4.5,
    start_turn: float = 16.0,
    head_speed: float = 1.0,
    dragon: Dragon = CONTEST_DRAGON,
    report: Callable[[Approach], None] | None = None,
    pool: CertifyingPool | None = None,
    costs: Sequence[float] | None = None,
) -> list[Approach]:
    """:func:`examine` every pitch, all together, in the order given.

    The certificates are computed side by side (:func:`certify_many`), shared
    between this process and the workers of ``pool`` (:func:`certifying_pool`;
    None: all here) by their estimated ``costs`` (default: alternately; in
    seconds, as :func:`_cost`).
    ``report`` is called with each result as it is ready: this process's as
    each ends, a worker's when its share is done.
    """
    pitches = [float(p) for p in pitches]
    parts = 1 + (pool.size if pool is not None else 0)
    costs = list(costs) if costs is not None else [1.0] * len(pitches)
    here, *elsewhere = _shares(costs, parts)
    later = [
        (
            share,
            examine_later(
                [pitches[k] for k in share], radius, start_turn, head_speed, dragon, pool
            ),
        )
        for share in elsewhere
        if share
    ]
    results: list[Approach | None] = [None] * len(pitches)

    def done(k: int, approach: Approach) -> None:
        results[k] = approach
        if report is not None:
            report(approach)

    mine = [pitches[k] for k in here]
    motions, intervals = _jobs(mine, radius, start_turn, head_speed, dragon)
    cert.certify_many(
        motions,
        dragon,
        intervals,
        CERTIFICATE_SETTINGS,
        report=lambda k, c: done(here[k], Approach(mine[k], intervals[k][1], c)),
    )
    for share, wait in later:
        for k, approach in zip(share, wait(), strict=True):
            done(k, approach)
    return results


def examine_later(
    pitches: Sequence[float],
    radius: float,
    start_turn: float,
    head_speed: float,
    dragon: Dragon,
    pool: CertifyingPool,
) -> Callable[[], list[Approach]]:
    """Start certifying ``pitches`` (side by side) in a worker of ``pool``.

    Returns a function that waits for their approaches, in the order given.
    """
    pitches = [float(p) for p in pitches]
    motions, intervals = _jobs(pitches, radius, start_turn, head_speed, dragon)
    future = pool.executor.submit(
        cert.certify_many, motions, dragon, intervals, CERTIFICATE_SETTINGS
    )

    def wait() -> list[Approach]:
        found = future.result()
        return [Approach(p, t, c) for p, (_, t), c in zip(pitches, intervals, found, strict=True)]

    return wait


def _jobs(
    pitches: list[float], radius: float, start_turn: float, head_speed: float, dragon: Dragon
) -> tuple[list[cert.SpiralMotion], list[tuple[float, float]]]:
    """The motions and the time intervals (the whole approach) of the pitches' certificates."""
    theta_start = 2 * math.pi * start_turn
    motions = [cert.spiral_motion(p, head_speed, theta_start, dragon) for p in pitches]
    return motions, [(0.0, approach_end(p, radius, start_turn, head_speed)) for p in pitches]


def _shares(costs: list[float], parts: int) -> list[list[int]]:
    """Indices of ``parts`` shares balanced by cost (largest first, to the least loaded).

    Equal costs go round the shares in turn, so that neighbouring pitches (of
    similar cost) go to different processes. The first share is this process's,
    and a tie goes to the last share (a worker's) first, the first item's too (the
    costliest goes to a worker): this process also starts the workers, reports
    progress and, in Task 3, imports the figure modules meanwhile. With the first
    share taking ties, this process's 16 of the contest sweep's 31 pitches ended
    0.3 to 0.9 s after the worker's 15; now it takes 15.
    """
    shares: list[list[int]] = [[] for _ in range(parts)]
    load = [0.0] * parts
    for k in sorted(range(len(costs)), key=lambda k: -costs[k]):  # stable: in order if equal
        part = min(range(parts), key=lambda q: (load[q], -q))  # least loaded, the last if tied
        shares[part].append(k)
        load[part] += costs[k]
    return [sorted(share) for share in shares]


@dataclass(frozen=True)
class CertifyingPool:
    """Worker processes for :func:`examine_many` (see :func:`certifying_pool`)."""

    executor: ProcessPoolExecutor
    size: int


@contextmanager
def certifying_pool(workers: int) -> Iterator[CertifyingPool | None]:
    """``workers - 1`` worker processes for :func:`examine_many` (None if ``workers`` <= 1).

    They are started at once, so that their start overlaps the work of this
    process, and serve every :func:`examine_many` in the block. A script that
    uses them needs the ``if __name__ == "__main__":`` guard (spawned workers).
    """
    if workers <= 1:
        yield None
        return
    with ProcessPoolExecutor(max_workers=workers - 1, mp_context=mp.get_context("spawn")) as pool:
        for _ in range(workers - 1):
            pool.submit(int)  # start the workers now
        yield CertifyingPool(pool, workers - 1)


def sweep(
    pitches: Sequence[float],
    radius: float = 4.5,
    start_turn: float = 16.0,
    head_speed: float = 1.0,
    dragon: Dragon = CONTEST_DRAGON,
    report: Callable[[Approach], None] | None = None,
    workers: int = WORKERS,
) -> list[Approach]:
    """:func:`examine` every pitch, in ``workers`` processes (this one included), in order.

    ``report`` is called with each result as it arrives (for a progress display).
    """
    with certifying_pool(workers) as pool:
        return examine_many(pitches, radius, start_turn, head_speed, dragon, report, pool)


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


@dataclass(frozen=True)
class BracketState:
    """Where the independent search for the smallest pitch stands (:func:`bracket_pitch`).

    ``low`` touches, ``high`` is free, ``misses`` are the (pitch, nearest miss) of the
    three smallest free pitches known (from ``high`` up, by pitch); ``estimate`` is
    the previous round's estimate of the smallest pitch, ``widths`` the bracket's
    widths before the previous two rounds, oldest first.
    """

    low: float
    high: float
    misses: tuple[tuple[float, float], ...]
    estimate: float | None = None
    widths: tuple[float, ...] = ()

    @staticmethod
    def of_sweep(results: list[Approach], first: int) -> BracketState:
        """The sweep's bracket: its last contact below ``first``, the free run from there."""
        free = tuple((r.pitch, r.smallest_gap) for r in results[first : first + 3])
        return BracketState(results[first - 1].pitch, results[first].pitch, free)

    def after(self, approaches: list[Approach]) -> BracketState:
        """The bracket once ``approaches`` (pitches inside it) are certified.

        The answer is where the free run that reaches the top of the sweep starts
        (:func:`feasible_islands`), so ``low`` becomes the highest contact proven
        inside and ``high`` the smallest free pitch above it; a free pitch below a
        contact is an island, and drops out.
        """
        inside = [a for a in approaches if self.low < a.pitch < self.high]
        low = max([self.low] + [a.pitch for a in inside if not a.feasible])
        free = [(a.pitch, a.smallest_gap) for a in inside if a.feasible and a.pitch > low]
        misses = sorted([*self.misses, *free])[:3]
        widths = (*self.widths[-1:], self.high - self.low)
        estimate = smallest_pitch_estimate(self.misses)[0]
        return BracketState(low, misses[0][0], tuple(misses), estimate, widths)


def smallest_pitch_estimate(
    misses: Sequence[tuple[float, float]],
) -> tuple[float | None, float | None]:
    """Where the nearest miss reaches zero, from (pitch, nearest miss) of free pitches.

    The parabola through the three smallest, and the size of its difference from
    the line through the two smallest (an estimate of the line's error, larger
    than the parabola's); the line alone (and None) with two. (None, None) without
    two nearest misses growing with the pitch.
    """
    if len(misses) < 2:
        return None, None
    (p1, g1), (p2, g2) = misses[:2]
    if not (p2 > p1 and g2 > g1 > 0.0):
        return None, None
    slope = (g2 - g1) / (p2 - p1)
    line = p1 - g1 / slope
    if len(misses) < 3:
        return line, None
    p3, g3 = misses[2]
    if not p3 > p2:
        return line, None
    bend = ((g3 - g2) / (p3 - p2) - slope) / (p3 - p1)
    # g1 + slope x + bend x (x - (p2 - p1)) = 0 in x = p - p1; the root nearest x = 0, in
    # the form that does not cancel (the other root is far when the parabola is nearly a line)
    b = slope + bend * (p1 - p2)
    disc = b * b - 4 * bend * g1
    if disc < 0.0 or b <= 0.0:
        return line, None
    parabola = p1 - 2 * g1 / (b + math.sqrt(disc))
    return parabola, abs(parabola - line)


def bracket_trials(state: BracketState, tol: float = BISECTION_TOL) -> list[float]:
    """The pitches the next round of :func:`bracket_pitch` certifies (side by side).

    Two pitches around the estimate of the smallest pitch
    (:func:`smallest_pitch_estimate`). ``margin`` below it: the estimate's
    likely error, the parabola's distance from the line; with only two free
    pitches (no parabola), four times the change of the estimate since the
    previous round, or a sixteenth of the bracket in the first; at least
    ``tol / 10`` and at most ``0.45 tol``. Above it by what makes the pair 0.9
    ``tol`` wide: a free pitch costs the certificate about 1/sqrt(its nearest
    miss), so it is placed no nearer than it must be. So every round can close
    the bracket: the distance from the line overstates the parabola's own error
    (on the contest 4.4e-7 m against 3.7e-9 m), and a pair that wide needed a
    second round. The cap also holds for the line's estimates (two free
    pitches), whose margin would otherwise be a sixteenth of a bracket of at
    least 3.6e-6 m. Pitches outside the bracket are left out; the midpoint
    instead (a bisection step) if none is left, when there is no estimate inside
    the bracket, or when the last two rounds did not halve it.
    """
    low, high = state.low, state.high
    middle = [0.5 * (low + high)]
    guess, error = smallest_pitch_estimate(state.misses)
    stalled = len(state.widths) == 2 and high - low > 0.5 * state.widths[0]
    if guess is None or not low < guess < high or stalled:
        return middle
    if error is None:
        error = (high - low) / 16 if state.estimate is None else 4 * abs(guess - state.estimate)
    margin = min(max(tol / 10, error), 0.45 * tol)
    above = 0.9 * tol - margin  # >= margin
    return [p for p in (guess - margin, guess + above) if low < p < high] or middle


def bracket_pitch(
    state: BracketState,
    examine_pitches: Callable[[list[float]], list[Approach]],
    tol: float = BISECTION_TOL,
) -> tuple[tuple[float, float], list[Approach]]:
    """Narrow ``[state.low`` (contact), ``state.high`` (no contact)] to ``tol`` with the
    certificate alone; returns the bracket and the approaches it certified, in order.

    Above the smallest pitch the certificate's nearest miss grows about linearly
    with the pitch (by about 1 m per m on the contest), so the parabola through
    the three smallest free pitches (or the line through two) estimates where it
    reaches zero. Each round certifies the pitches of :func:`bracket_trials`
    (``examine_pitches``, side by side) and keeps the narrower bracket they
    prove. The estimates only choose where to look: low touches and high is free
    at every step, whatever the nearest misses do, and when two rounds have not
    halved the bracket the next is a bisection step, so it at least halves every
    three rounds.
    """
    visited: list[Approach] = []
    for _ in range(MAX_BRACKET_ROUNDS):
        if state.high - state.low <= tol:
            return (state.low, state.high), visited
        found = examine_pitches(bracket_trials(state, tol))
        visited += found
        state = state.after(found)
    raise MinPitchError(
        f"min pitch: the independent search left [{state.low:.9f}, {state.high:.9f}] m "
        f"wider than {tol:.1e} m after {MAX_BRACKET_ROUNDS} rounds"
    )


def _cost(pitch: float, guess: float) -> float:
    """Estimated seconds of the certificate at ``pitch`` if the smallest pitch is ``guess``.

    A pitch just above the smallest one passes its pair at a tiny gap, which
    the certificate resolves with about 1/sqrt(gap) more times; below it the
    first contact ends the search early.
    """
    return 0.35 + (8e-4 / math.sqrt(pitch - guess) if pitch > guess else 0.0)


def min_pitch(
    pitches: Sequence[float] = tuple(np.round(np.arange(0.30, 0.6001, 0.01), 2)),
    radius: float = 4.5,
    start_turn: float = 16.0,
    head_speed: float = 1.0,
    dragon: Dragon = CONTEST_DRAGON,
    report: Callable[[Approach], None] | None = None,
    bisect: bool = False,
    workers: int = WORKERS,
    pool: CertifyingPool | None = None,
) -> MinPitch:
    """The smallest pitch of the feasible range that reaches the top of ``pitches``.

    The NLP's answer is always confirmed by certificates at +- ``PITCH_TOL``;
    with ``bisect`` it is also compared with an independent search in the
    sweep's bracket by the certificate alone (:func:`bracket_pitch`, two more
    certificates on the contest). The
    certificates are shared among ``workers`` processes, this one included
    (see :func:`certifying_pool`); 1 runs all in this process. A ``pool``
    already open (:func:`certifying_pool`) is used instead of ``workers``, and
    stays open for the caller's further work.

    Raises
    ------
    ValueError
        Bad radius, or a pitch range without a feasible pitch (or without an
        infeasible one below it).
    MinPitchError
        If the NLP, the independent search and the certificates disagree.
    """
    clock: dict[str, float] = {}
    started = time.perf_counter()
    for pitch in (pitches[0], pitches[-1]):
        approach_end(float(pitch), radius, start_turn, head_speed)
    with nullcontext(pool) if pool is not None else certifying_pool(workers) as pool:

        def examined(chosen: Sequence[float], **how) -> list[Approach]:
            return examine_many(chosen, radius, start_turn, head_speed, dragon, pool=pool, **how)

        results = examined(pitches, report=report)
        first, islands = feasible_islands(results)
        clock["sweep"] = time.perf_counter() - started

        started = time.perf_counter()
        state = BracketState.of_sweep(results, first)
        # while the NLP is solved, a worker certifies the independent search's first round,
        # which the sweep alone decides
        early = bracket_trials(state) if bisect and pool is not None else []
        ahead = (
            examine_later(early, radius, start_turn, head_speed, dragon, pool) if early else None
        )
        grazing = _solve_grazing(results[first], radius, start_turn, head_speed, dragon)
        clock["grazing NLP"] = time.perf_counter() - started

        started = time.perf_counter()
        checks = [grazing["pitch"] + PITCH_TOL, grazing["pitch"] - PITCH_TOL]
        certified: dict[float, Approach] = {}
        if ahead is not None:
            # the checks, here, while the worker finishes the first round
            here = examine_many(checks, radius, start_turn, head_speed, dragon)
            certified.update((a.pitch, a) for a in here)
            certified.update((a.pitch, a) for a in ahead())

        def examine_pitches(chosen: list[float]) -> list[Approach]:
            missing = [p for p in chosen if p not in certified]
            if missing or not chosen:  # the checks go with the first round to certify
                missing += [p for p in checks if p not in certified]
            if missing:
                costs = [_cost(p, grazing["pitch"]) for p in missing]
                certified.update((a.pitch, a) for a in examined(missing, costs=costs))
            return [certified[p] for p in chosen]

        bracket, search = bracket_pitch(state, examine_pitches) if bisect else (None, [])
        examine_pitches([])  # the checks, if the search certified nothing itself
        above, below = certified[checks[0]], certified[checks[1]]
    clock["certificates" + (" and independent search" if bisect else "")] = (
        time.perf_counter() - started
    )
    result = MinPitch(
        pitch=grazing["pitch"],
        t=grazing["t"],
        contact=grazing["contact"],
        head_radius=grazing["head_radius"],
        head_polar_angle=grazing["head_polar_angle"],
        at_end=grazing["at_end"],
        bisection=bracket,
        search=tuple(search),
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
            f"the NLP's pitch {result.pitch:.9f} m is outside the independent search's bracket "
            f"[{low:.9f}, {high:.9f}] m by more than {AGREEMENT_TOL:.0e} m"
        )
    if not result.above.feasible:
        problems.append(f"at {result.above.pitch:.9f} m (answer + {PITCH_TOL:.0e}) benches touch")
    if result.below.feasible:
        problems.append(f"at {result.below.pitch:.9f} m (answer - {PITCH_TOL:.0e}) nothing touches")
    if problems:
        raise MinPitchError("min pitch: " + "; ".join(problems))
