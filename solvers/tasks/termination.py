"""Task 2: the termination moment, by the termination NLP, certified independently.

The run has three parts that check each other:

1. The certificate (:mod:`solvers.independent.certificate`, plain numpy, exact rectangle
   test, no CasADi) walks the motion from ``t_start`` and certifies (under its
   rate-regularity assumption, checked at every refinement midpoint) that no two
   non-adjacent benches touch before a time t_lo, and that a pair overlaps at
   t_hi = t_lo + 1e-7 s. It also locates the contact in a coarse scan interval.
2. The termination NLP (:mod:`formulation.termination`) is solved by Ipopt
   inside that scan interval only: maximise t subject to the chain at t and a
   separating line for every candidate pair. Started at the interval's left
   end, which the certificate has proved free, it climbs to the contact.
3. The NLP's answer must lie in the certificate's bracket (within
   ``AGREEMENT_TOL``), the exact signed distance of the contacting pair must be
   zero there (within ``CONTACT_TOL``) and no pair may overlap; otherwise the
   run fails.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from formulation.benches import bench_corners
from formulation.dragon import CONTEST_DRAGON, Dragon
from formulation.grazing import Contact
from formulation.paths import ArchimedeanSpiral
from formulation.termination import termination_nlp
from formulation.validation import require_number
from solvers.independent import certificate as cert
from solvers.independent import rectangles
from solvers.numerics.ipopt import IpoptProblem, IpoptSettings, SolveError
from solvers.numerics.trajectory import Trajectory
from solvers.tasks.coiling import coiling_trajectory, reachable_time

AGREEMENT_TOL = 1e-6
"""Largest accepted |t_NLP - t_certificate| (s)."""
CONTACT_TOL = 1e-9
"""Largest accepted |signed distance| of the contacting pair at the answer (m)."""
CANDIDATE_GAP = 0.05
"""Pairs closer than this (m) at the bracket's start, middle or end enter the NLP."""
SCAN_STEP = 1.0
"""Width (s) of the scan interval the NLP is started in."""
ANGLES = np.linspace(0.0, 2 * np.pi, 720, endpoint=False)
"""Directions tried for the starting separating line of each candidate pair."""

MAX_HALVINGS = 6
"""How often the scan interval may be halved when Ipopt loses feasibility on it."""
END_TOL = 1e-9
"""An NLP answer within this (s) of its interval's end sits on the end: no contact in it."""

TERMINATION_SETTINGS = IpoptSettings(tol=1e-10, constr_viol_tol=1e-11, residual_tol=1e-10)
CERTIFICATE_SETTINGS = cert.CertificateSettings(motion_batch=1024)
"""One certificate alone: a call of the reference solver costs about as much as a thousand
more times, so its rounds compute their points in fewer, larger calls. On the contest: 7
calls instead of 14, 1.09 s -> 0.83 s, the same evaluations and the same bracket. (A sweep
shares its calls among the pitches and keeps the default.)"""


class NoContactError(ValueError):
    """No two benches touch in the interval examined: there is no termination moment."""


@dataclass(frozen=True)
class Termination:
    """The termination moment and its evidence.

    Attributes
    ----------
    time
        The termination moment from the NLP (s).
    trajectory
        Every handle's position and velocity at ``time`` (one-slice NLP).
    pair
        The contacting benches (i, j), i < j, 0 = the head bench.
    corner, edge
        Which corner touches which edge: ``corner`` = (bench, corner name),
        ``edge`` = (bench, edge name), from the exact test at ``time``.
    contact_gap
        Exact signed distance of the pair at ``time`` (m), ~0: the smallest
        over all non-adjacent pairs (the pair is the closest one).
    certificate
        The independent certificate (bracket, certified minimum gap, near miss).
    bracket
        The scan interval the NLP was solved in.
    nlp
        Ipopt's status, iterations, residual and the number of candidate pairs.
    seconds
        Where the time went.
    """

    time: float
    trajectory: Trajectory
    pair: tuple[int, int]
    corner: tuple[int, str]
    edge: tuple[int, str]
    contact_gap: float
    certificate: cert.Certificate
    bracket: tuple[float, float]
    nlp: dict
    seconds: dict = field(default_factory=dict)

    @property
    def disagreement(self) -> float:
        """Distance (s) of the NLP's time from the certificate's bracket."""
        lo, hi = self.certificate.t_lo, self.certificate.t_hi
        return max(0.0, lo - self.time, self.time - hi)


class TerminationError(RuntimeError):
    """The NLP's termination time is not confirmed by the independent checks."""


def termination(
    pitch: float = 0.55,
    start_turn: float = 16.0,
    head_speed: float = 1.0,
    dragon: Dragon = CONTEST_DRAGON,
    t_start: float = 0.0,
) -> Termination:
    """The first moment two non-adjacent benches touch, from ``t_start`` on.

    Parameters
    ----------
    pitch, start_turn, head_speed, dragon
        As for :func:`solvers.tasks.coiling.coiling_trajectory`.
    t_start
        Where the examination starts (s), >= 0; the benches must be apart then.

    Raises
    ------
    ValueError
        For a bad parameter, or if benches already overlap at ``t_start``.
    NoContactError
        If nothing touches before the model's last time (head near the centre).
    TerminationError
        If the NLP and the certificate disagree.
    """
    clock: dict[str, float] = {}
    started = time.perf_counter()
    t_start = require_number("t_start", t_start, 0.0, unit="s", low_open=False)
    start = coiling_trajectory(np.array([t_start]), pitch, start_turn, head_speed, dragon)
    _require_apart(start, dragon, t_start)
    t_end = reachable_time(dragon, pitch, start_turn, head_speed)
    motion = cert.spiral_motion(pitch, head_speed, 2 * math.pi * start_turn, dragon)
    certificate = cert.certify(motion, dragon, t_start, t_end, CERTIFICATE_SETTINGS)
    clock["certificate"] = time.perf_counter() - started
    if not certificate.contact:
        raise NoContactError(
            f"no two benches touch between t_start = {t_start} s and {t_end:.6f} s, when "
            f"the head comes within the half-turn radius of the centre (pitch {pitch} m); "
            f"the smallest gap is at least {certificate.min_gap_bound:.6f} m"
        )

    started = time.perf_counter()
    t_a = t_start + SCAN_STEP * math.floor((certificate.t_lo - t_start) / SCAN_STEP)
    t_b = min(t_a + SCAN_STEP, t_end)
    scenario = (pitch, start_turn, head_speed, dragon)
    solution, t_star, (t_a, t_b), pairs = _latest_free_time(scenario, t_a, t_b)
    clock["termination NLP"] = time.perf_counter() - started

    started = time.perf_counter()
    at = coiling_trajectory(np.array([t_star]), pitch, start_turn, head_speed, dragon)
    contact = _exact_contact(at, dragon)
    clock["checks"] = time.perf_counter() - started
    result = Termination(
        time=t_star,
        trajectory=at,
        pair=contact["pair"],
        corner=contact["corner"],
        edge=contact["edge"],
        contact_gap=contact["gap"],
        certificate=certificate,
        bracket=(t_a, t_b),
        nlp={
            "status": solution.status,
            "iterations": solution.iterations,
            "max_constraint_residual": solution.residual,
            "candidate_pairs": len(pairs),
        },
        seconds=clock,
    )
    _confirm(result)
    return result


def _solve_termination_nlp(scenario: tuple, t_a: float, t_b: float):
    """Maximise t in [t_a, t_b] subject to the chain and a separating line per candidate pair."""
    pitch, start_turn, head_speed, dragon = scenario
    moments = [
        coiling_trajectory(np.array([t]), pitch, start_turn, head_speed, dragon)
        for t in (t_a, (t_a + t_b) / 2, t_b)
    ]
    pairs, angles, offsets = candidate_pairs(moments, dragon)
    model = termination_nlp(ArchimedeanSpiral(pitch), dragon, pairs)
    problem = IpoptProblem(model.nlp, TERMINATION_SETTINGS, "termination")
    lbg, ubg = model.constraint_bounds()
    lbx, ubx = model.variable_bounds(t_a, t_b)
    q = model.layout.pack([pitch], head_speed, 2 * math.pi * start_turn)
    x0 = model.pack(moments[0].u[:, 0], t_a, angles, offsets)
    solution = problem.solve(x0, q, lbg, ubg, lbx, ubx)
    return solution, float(model.unpack(solution.x)[1]), pairs


def _latest_free_time(scenario: tuple, t_a: float, t_b: float):
    """The termination NLP on the scan interval, halving it where Ipopt loses feasibility.

    From a guess at the free start t_a, Ipopt can step t past the contact
    into overlap and stall there (``Infeasible_Problem_Detected``; seen at
    pitch 0.5 m on the contest's dragon), or reach the interval's end on a
    configuration off the true chain (seen at pitch 0.61 m, 0.8 m/s, in a
    study). The interval is then halved, using the NLP alone: on the first
    half, an answer below the half's end is the contact; an answer on the end
    means everything is free up to it, and the contact lies in the second
    half. The certificate's bracket is not used here, so it still checks the
    NLP's answer independently afterwards.

    Returns
    -------
    (solution, t_star, (t_a, t_b), pairs)
        The solve, its time, the interval it was solved on, the pairs it kept apart.
    """
    a, b, halvings = t_a, t_b, 0
    while True:
        try:
            solution, t_star, pairs = _solve_termination_nlp(scenario, a, b)
            if b >= t_b and t_star >= b - END_TOL:
                # "free to the end of the scan interval": but the interval was chosen because
                # a contact lies in it, so Ipopt reached a configuration off the true chain
                raise SolveError(
                    f"termination: the NLP found no contact in [{a}, {b}] s, which holds one",
                    solution.status,
                    solution.residual,
                )
        except SolveError:
            if halvings == MAX_HALVINGS:
                raise
            halvings += 1
            b = (a + b) / 2  # the first half
            continue
        if t_star < b - END_TOL:  # a contact inside
            return solution, t_star, (a, b), pairs
        a, b = b, t_b  # free up to b: the contact lies after it


def _require_apart(trajectory: Trajectory, dragon: Dragon, t_start: float) -> None:
    contact = _exact_contact(trajectory, dragon)
    if contact["gap"] < 0 and t_start == 0:
        i, j = contact["pair"]
        raise ValueError(
            f"pitch is too small for this dragon: at t = 0 benches {i} and {j} already overlap "
            f"by {-contact['gap']:.6f} m; choose a larger pitch (or start_turn)"
        )
    if contact["gap"] < 0:
        i, j = contact["pair"]
        raise ValueError(
            f"t_start must be a time at which no benches overlap: at t_start = {t_start} s "
            f"benches {i} and {j} already overlap by {-contact['gap']:.6f} m (start earlier)"
        )


def _exact_contact(trajectory: Trajectory, dragon: Dragon) -> dict:
    """The closest non-adjacent pair by the exact test, its gap and witness features."""
    corners = rectangles.bench_corners(trajectory.x[:, 0], trajectory.y[:, 0], dragon)
    i, j = np.triu_indices(dragon.n_benches, k=2)
    sd = rectangles.signed_distance(corners[i], corners[j])
    k = int(np.argmin(sd.distance))
    pair = (int(i[k]), int(j[k]))
    contact = witness(sd, k, pair)
    return {
        "pair": pair,
        "gap": float(sd.distance[k]),
        "corner": (contact.corner_bench, rectangles.CORNER_NAMES[contact.corner]),
        "edge": (contact.edge_bench, rectangles.EDGE_NAMES[contact.edge]),
    }


def witness(sd: rectangles.SignedDistance, k, pair: tuple[int, int]) -> Contact:
    """Entry ``k`` of the exact test of ``pair`` as a corner of one bench against an edge."""
    first, second = pair
    corner_bench, edge_bench = (first, second) if int(sd.corner_of[k]) == 0 else (second, first)
    return Contact(corner_bench, int(sd.corner[k]), edge_bench, int(sd.edge[k]))


def _confirm(result: Termination) -> None:
    problems = []
    if result.disagreement > AGREEMENT_TOL:
        problems.append(
            f"the NLP's time {result.time:.9f} s is {result.disagreement:.3e} s outside the "
            f"certificate's bracket [{result.certificate.t_lo:.9f}, "
            f"{result.certificate.t_hi:.9f}] s (allowed {AGREEMENT_TOL:.0e} s)"
        )
    if abs(result.contact_gap) > CONTACT_TOL:
        problems.append(
            f"at the NLP's time the closest benches {result.pair} are "
            f"{result.contact_gap:.3e} m apart by the exact test, not touching "
            f"(allowed {CONTACT_TOL:.0e} m)"
        )
    if problems:
        raise TerminationError("termination: " + "; ".join(problems))


@functools.lru_cache(maxsize=4)
def _corner_function(dragon: Dragon) -> ca.Function:
    """``corners(front, rear) -> (cx, cy)`` of every bench, from the formulation's corners.

    ``front`` and ``rear`` are (2, n_benches): the handles pinning each bench;
    ``cx``, ``cy`` are (4, n_benches). One bench's expressions, mapped over the
    benches: building the whole dragon's instead took 0.26 s.
    """
    front, rear = ca.SX.sym("front", 2), ca.SX.sym("rear", 2)
    corners = bench_corners((front[0], front[1]), (rear[0], rear[1]), dragon)
    cx, cy = (ca.vertcat(*(c[k] for c in corners)) for k in (0, 1))
    one = ca.Function("bench_corners", [front, rear], [cx, cy])
    return one.map(dragon.n_benches, "serial")


def _corners(x: np.ndarray, y: np.ndarray, dragon: Dragon) -> tuple[np.ndarray, np.ndarray]:
    """Corners (x, y) of every bench, each (n_benches, 4), for handles at ``x``, ``y``."""
    handles = np.stack([x, y])
    cx, cy = _corner_function(dragon)(handles[:, :-1], handles[:, 1:])
    return np.asarray(cx).T, np.asarray(cy).T


def candidate_pairs(
    moments: list[Trajectory], dragon: Dragon
) -> tuple[list[tuple[int, int]], np.ndarray, np.ndarray]:
    """Pairs that may touch within the bracket, with a starting separating line for each.

    ``moments`` are the dragon at the bracket's start, middle and end. A pair enters
    when its best separating margin over ``ANGLES`` is below ``CANDIDATE_GAP``
    at any of them; the margin over a finite set of directions is a lower bound
    of the signed distance. A pair left out that closes in between anyway is
    caught by the exact test of all pairs at the answer. The best direction at
    the start and the mid-line there give Ipopt a feasible start.
    """
    i, j = np.triu_indices(dragon.n_benches, k=2)
    margins, lines = [], []
    for moment in moments:
        margin, line = separating_margins(moment.x[:, 0], moment.y[:, 0], dragon, i, j)
        margins.append(margin)
        lines.append(line)
    keep = np.min(margins, axis=0) < CANDIDATE_GAP
    if not np.any(keep):
        raise RuntimeError(f"no pair of benches is within {CANDIDATE_GAP} m in the bracket")
    angles, offsets = lines[0]
    pairs = list(zip(i[keep].tolist(), j[keep].tolist(), strict=True))
    return pairs, angles[keep], offsets[keep]


def separating_margins(
    x: np.ndarray, y: np.ndarray, dragon: Dragon, i: np.ndarray, j: np.ndarray
) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """Best margin over ``ANGLES`` of the pairs (i, j), with its line (angle, offset).

    Pairs whose circumscribed circles are more than ``CANDIDATE_GAP`` apart get
    the circles' gap, a lower bound too, without trying directions.
    """
    cx, cy = _corners(np.asarray(x, float), np.asarray(y, float), dragon)
    centre = np.stack([cx.mean(axis=1), cy.mean(axis=1)], axis=1)
    reach = np.hypot(cx - centre[:, :1], cy - centre[:, 1:]).max(axis=1)
    margin = np.hypot(*(centre[i] - centre[j]).T) - reach[i] - reach[j]
    angle = np.arctan2(*(centre[j] - centre[i])[:, ::-1].T)
    offset = np.zeros(i.size)
    near = np.flatnonzero(margin < CANDIDATE_GAP)
    project = cx[:, :, None] * np.cos(ANGLES) + cy[:, :, None] * np.sin(ANGLES)
    ahead, behind = project[j[near]].min(axis=1), project[i[near]].max(axis=1)
    best = (ahead - behind).argmax(axis=1)
    rows = np.arange(near.size)
    margin[near] = (ahead - behind)[rows, best]
    angle[near] = ANGLES[best]
    offset[near] = (ahead + behind)[rows, best] / 2
    return margin, (angle, offset)
