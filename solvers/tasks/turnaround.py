"""Turning around (Task 4): the whole motion on in-spiral, S-curve and out-spiral.

This is the turnaround front-end of :class:`solvers.numerics.trajectory.TrajectorySolver`,
as ``solvers.tasks.coiling`` is the spiral one: it turns contest-style inputs (pitch,
disc radius, arc ratio, head speed, times) into a :class:`TurnaroundPath` and
the solver's inputs, refuses inputs the model cannot honour, and keeps one
built solver per (dragon, number of times): the geometry is a parameter of
the NLP, so another pitch, disc or ratio needs no rebuild.

The path parameter is the arc length behind the entry point, so the head
equation is simply u_0 = -v t (head_start = 0: the head reaches the entry at
t = 0). :func:`verify_turnaround` checks a trajectory against the independent
numpy solver in ``solvers.independent.turnaround_reference``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np

from formulation.dragon import CONTEST_DRAGON, Dragon
from formulation.paths import ArchimedeanSpiral, Path
from formulation.turnaround import (
    MIN_ENTRY_THETA,
    TurnaroundGeometry,
    TurnaroundPath,
    s_curve,
    s_curve_length,
)
from formulation.validation import require_number, require_positive
from solvers.independent import turnaround_reference as reference
from solvers.independent.bisection import bisect_root
from solvers.numerics.initial_guess import head_parameters
from solvers.numerics.path_eval import PathEvaluator
from solvers.numerics.trajectory import Trajectory, TrajectorySolver, threads_for
from solvers.numerics.verification import Agreement, compare

GUESS_SECANT_STEPS = 8
"""Secant steps per link in the initial guess: from the chord-corrected start they reach
rounding level wherever the model is accepted (worst seen over 25 random admissible
geometries and the boundary cases: 7e-12 m)."""
SECANT_RISE_FLOOR = 1e-13
"""A secant whose chords differ by less (m) has converged; the guess then chord-corrects."""
SPIRAL_ARC_LIMIT = 2.0e3
"""Largest arc length (m) along either spiral, measured from the entry or exit, that
the model supports. The spiral inversion alone holds to machine precision much further
(1e5 m), but the independent solver's Newton steps for the chain stop converging there
(from about 3000 m out on the contest's in-spiral); up to 2000 m both are tested
(``tests/test_turnaround.py``), and every reported motion is checked by both."""


def supported_times(head_speed: float, dragon: Dragon = CONTEST_DRAGON) -> tuple[float, float]:
    """The time window (s) in which the model holds, ``(earliest, latest)``.

    * Latest: the tail's rear handle must still be on the in-spiral, outside
      the entry. Each link's chord is shorter than its path arc, so the rear
      handle is more than the total link length behind the head: it is on the
      in-spiral while v t <= total link length (369.16 m for the contest's
      dragon). Then every handle behind the S-curve is on the in-spiral at
      least as far out as the entry, where the nearest-root certificate of
      ``docs/01-coiling-in.md`` applies, and the head is less than that far
      along the out-spiral.
    * Earliest: by the same chord-shorter-than-arc argument the tail's rear
      handle is at least v |t| + total link length behind the entry, never
      less. The earliest time is where this lower bound reaches
      :data:`SPIRAL_ARC_LIMIT`; the tail itself is then slightly further out,
      by the links' arc-minus-chord excess (about d^3 / (24 r^2) per link:
      under 1 mm in total for the contest's dragon and pitch, r ~ 230 m).
    """
    links = dragon.total_link_length
    return -(SPIRAL_ARC_LIMIT - links) / head_speed, links / head_speed


def check_dragon_fits(geometry: TurnaroundGeometry, dragon: Dragon = CONTEST_DRAGON) -> None:
    """Raise ``ValueError`` unless the dragon can move along this path at all.

    * Entry radius >= the half-turn radius of the longest link: behind a
      handle on the in-spiral the next handle is then within half a turn,
      where it is the only root (``ArchimedeanSpiral.half_turn_radius``). In a
      smaller disc the head's bench cannot follow the in-spiral into it.
    * Both arcs' radii >= half the longest link: the head's bench fits as a
      chord of either arc. With smaller arcs (a disc too small for the ratio)
      the distance behind a handle on the S-curve need not grow monotonically
      along the path: the guess and the nearest-root check of
      :func:`solvers.numerics.roots.check_nearest_roots` are then not safe (with the
      contest's dragon and disc, r2 = 1.35 m already gives a wrong guess), though
      the independent solver still finds the nearest root. The contest's
      r2 = 1.5027 m passes with 5 % to spare.
    * Pitch > bench width, if the dragon is longer than the in-spiral's turn
      outside the entry: then, when the head reaches the entry, benches lie
      side by side on neighbouring turns, one pitch apart, and overlap
      whatever their positions; the dragon does not fit.
    """
    spiral = ArchimedeanSpiral(geometry.pitch)
    link = float(dragon.link_lengths.max())
    needed = spiral.half_turn_radius(link)
    entry = geometry.b * geometry.entry_theta
    if entry < needed:
        raise ValueError(
            f"radius (the entry radius) must be >= {needed:.6f} m for pitch {geometry.pitch} m: "
            f"the disc is too small for the head's {link:.2f} m link to follow the in-spiral "
            f"into it; got entry radius {entry:.6f} m"
        )
    smallest = min(geometry.arc1.radius, geometry.arc2.radius)
    if 2 * smallest < link:
        raise ValueError(
            f"both arc radii must be >= half the longest link, {link / 2:.6f} m, for the head's "
            f"bench to fit as a chord of each arc; got r1 = {geometry.arc1.radius:.6f} m and "
            f"r2 = {geometry.arc2.radius:.6f} m: the disc (radius {geometry.radius} m) is too "
            f"small for ratio {geometry.ratio}"
        )
    turn = np.array([geometry.entry_theta, geometry.entry_theta + 2 * math.pi])
    s = PathEvaluator(spiral, spiral.params).arc_length(turn)
    if dragon.total_link_length > s[1] - s[0] and geometry.pitch <= dragon.width:
        raise ValueError(
            f"pitch must be > the bench width {dragon.width} m: the dragon is longer than a "
            f"turn of the in-spiral, so benches on neighbouring turns would overlap; the "
            f"dragon does not fit; got pitch {geometry.pitch!r} m"
        )


def turnaround_trajectory(
    times: np.ndarray,
    pitch: float = 1.7,
    radius: float = 4.5,
    ratio: float = 2.0,
    head_speed: float = 1.0,
    dragon: Dragon = CONTEST_DRAGON,
    entry_theta: float | None = None,
    exit_theta: float | None = None,
) -> Trajectory:
    """Every handle at every requested time while the dragon turns around.

    Parameters
    ----------
    times
        Times in seconds; t = 0 is the moment the head's front handle reaches
        the entry point, t < 0 it is still on the in-spiral. They must lie in
        :func:`supported_times`.
    pitch
        Pitch of the in-spiral (m), > the bench width.
    radius
        Radius of the turnaround disc (m), > 0.
    ratio
        Radius of the first arc over that of the second, > 0.
    head_speed
        Speed of the head's front handle along the path (m/s), > 0.
    dragon
        The dragon (default: the contest's).
    entry_theta
        Polar angle of the entry on the in-spiral (default: on the disc
        boundary), see :func:`formulation.turnaround.s_curve`.
    exit_theta
        Polar angle of the exit on the out-spiral (default: the entry's).

    Returns
    -------
    Trajectory
        ``u`` holds each handle's arc length behind the entry point.

    Raises
    ------
    ValueError
        For a bad parameter; the message names it and its allowed range.
    """
    head_speed = require_positive("head_speed", head_speed, "m/s")
    times = np.asarray(times, float).ravel()
    if times.size == 0 or not np.all(np.isfinite(times)):
        raise ValueError("times must be a non-empty array of finite numbers (s)")
    geometry = s_curve(pitch, radius, ratio, entry_theta, exit_theta)
    _check_geometry(geometry, dragon)
    earliest, latest = supported_times(head_speed, dragon)
    if times.max() > latest:
        raise ValueError(
            f"times must be <= {latest:.6f} s at head_speed {head_speed} m/s: later the "
            f"tail's rear handle leaves the in-spiral; got {times.max()} s"
        )
    if times.min() < earliest:
        raise ValueError(
            f"times must be >= {earliest:.6f} s at head_speed {head_speed} m/s: earlier the "
            f"tail is more than {SPIRAL_ARC_LIMIT:g} m out along the in-spiral; "
            f"got {times.min()} s"
        )
    return _solver(dragon, times.size).solve(times, head_speed, 0.0, geometry.path_params())


def _check_geometry(geometry: TurnaroundGeometry, dragon: Dragon) -> None:
    """The model covers ``geometry``: the entry within the spiral inversion's range, and the
    dragon fitting the path (:func:`check_dragon_fits`: the pitch and both arcs)."""
    radius = geometry.radius
    if min(geometry.entry_theta, geometry.exit_theta) < MIN_ENTRY_THETA:
        raise ValueError(
            f"the entry's polar angle must be >= {MIN_ENTRY_THETA} rad (the range of the "
            f"spiral inversion), i.e. pitch <= {2 * math.pi * radius / MIN_ENTRY_THETA:.6f} m "
            f"for radius {radius} m; got {geometry.entry_theta:.6f} rad"
        )
    check_dragon_fits(geometry, dragon)


def secant_chain_guess_function(path: Path, dragon: Dragon) -> ca.Function:
    """``guess(u_head, q) -> u``, the chain behind each head parameter to rounding level.

    Like :func:`solvers.numerics.initial_guess.chain_guess_function` it steps from each
    handle to the next by one link, but it solves the link's chord equation
    chord(step) = link to convergence: one chord correction (u is an arc
    length, so step = link is the chord-equals-arc start), then
    :data:`GUESS_SECANT_STEPS` secant steps, which need points only.

    Why not the default guess: its three chord corrections converge slowly
    where a link spans a tight arc (error factor 1 - step chord' / chord per
    pass, about 0.6 for the head's 2.86 m link on the contest's 1.5 m arc), so
    guesses are up to 0.14 m off and Ipopt needs four iterations. Why to
    rounding level and not just close: a guess whose residual is a little above
    Ipopt's ``constr_viol_tol`` sends Ipopt into restoration (seen: residual
    1.5e-10 m, 63 function evaluations and 1.8 s instead of 2 and 0.2 s),
    while a converged guess is accepted at iteration 0.

    Why it finds the nearest root: on an arc the chord is a concave increasing
    function of the step up to the half circle. Both starting steps are too
    short, and a secant through two points below the root of a concave
    function crosses the level ``link`` before the function does, so the
    iterates grow monotonically towards the nearest root and never pass it.
    Near a secant that no longer rises (converged) a chord correction is used.
    """
    here, link = ca.SX.sym("u"), ca.SX.sym("link")
    q = ca.SX.sym("q", len(path.params))
    x0, y0 = path.point(here, q)

    def chord(step: ca.SX) -> ca.SX:
        x1, y1 = path.point(here + step, q)
        return ca.sqrt((x1 - x0) ** 2 + (y1 - y0) ** 2)

    short, short_chord = link, chord(link)
    step = link * link / short_chord
    step_chord = chord(step)
    for _ in range(GUESS_SECANT_STEPS):
        rise = step_chord - short_chord
        rising = ca.fabs(rise) > SECANT_RISE_FLOOR
        secant = step + (link - step_chord) * (step - short) / ca.if_else(rising, rise, 1)
        short, short_chord = step, step_chord
        step = ca.if_else(rising, secant, step * link / step_chord)
        step_chord = chord(step)
    next_handle = ca.Function("next_handle", [here, link, q], [here + step])
    # On MX the mapaccum stays one call instead of 223 inlined copies: cheaper to build.
    head, shape = ca.MX.sym("u_head"), ca.MX.sym("q", len(path.params))
    behind = next_handle.mapaccum(dragon.n_benches)(head, ca.DM(dragon.link_lengths).T, shape)
    return ca.Function(
        "chain_guess", [head, shape], [ca.vertcat(head, behind.T)], ["u_head", "q"], ["u"]
    )


class TurnaroundSolver(TrajectorySolver):
    """:class:`TrajectorySolver` on a :class:`TurnaroundPath`, with a converged guess.

    The only changes are the initial guess (:func:`secant_chain_guess_function`,
    built in the parent's place by :meth:`guess_function`) and the threads:
    a slice of this path is costly (a spiral inversion and an arc per handle),
    so a large model spreads them over threads
    (:func:`solvers.numerics.trajectory.threads_for`); equations, Ipopt
    settings, checks and speeds are the parent's.
    """

    def __init__(self, dragon: Dragon, n_times: int) -> None:
        super().__init__(_TEMPLATE, dragon, n_times, threads=threads_for(n_times))

    def guess_function(self, path: Path, dragon: Dragon) -> ca.Function:
        if path is _TEMPLATE:  # this class's own path: the guess is shared
            return _secant_guess(dragon)
        return secant_chain_guess_function(path, dragon)


_TEMPLATE = TurnaroundPath(s_curve(1.7, 4.5, 2.0))
"""The turnaround path's expressions; the shape constants come with each solve."""


@functools.lru_cache(maxsize=8)
def _secant_guess(dragon: Dragon) -> ca.Function:
    """:func:`secant_chain_guess_function` on the turnaround path, built once per dragon and
    process (0.08 s): every solver of the dragon, whatever its number of slices, shares it."""
    return secant_chain_guess_function(_TEMPLATE, dragon)


def converged_chain(
    geometry: TurnaroundGeometry, time: float, dragon: Dragon = CONTEST_DRAGON
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every handle's parameter u and position (x, y) at ``time`` (s at 1 m/s), by the guess alone.

    The secant chain (:func:`secant_chain_guess_function`) steps from the head to
    the nearest root of each link to rounding level, with no NLP and none of
    :meth:`TurnaroundSolver.solve`'s checks: a start for an NLP that holds the
    chain equations itself (the shape NLP of
    :func:`solvers.tasks.shortest_turnaround.shortest_turnaround`), which need
    not build a solver of one slice (0.15 s) for it.

    Raises
    ------
    ValueError
        For a ``time`` outside :func:`supported_times` at 1 m/s, or a geometry the model does
        not cover (as :func:`turnaround_trajectory`).
    """
    time = require_number("time", time, *supported_times(1.0, dragon), "s", low_open=False)
    _check_geometry(geometry, dragon)
    q = geometry.path_params()
    evaluator = PathEvaluator(_TEMPLATE, q)
    target = evaluator.arc_length(np.array([0.0])) - time
    head = head_parameters(evaluator, target, 0.0)
    u = np.asarray(_secant_guess(dragon)(head[0], q), float).ravel()
    x, y = evaluator.points(u)
    return u, x, y


def geometry_trajectory(
    times: np.ndarray,
    geometry: TurnaroundGeometry,
    head_speed: float = 1.0,
    dragon: Dragon = CONTEST_DRAGON,
) -> Trajectory:
    """:func:`turnaround_trajectory` along ``geometry`` itself: its pitch, radius, ratio,
    entry and exit angles."""
    g = geometry
    return turnaround_trajectory(
        times, g.pitch, g.radius, g.ratio, head_speed, dragon, g.entry_theta, g.exit_theta
    )


@functools.lru_cache(maxsize=8)
def _solver(dragon: Dragon, n_times: int) -> TurnaroundSolver:
    return TurnaroundSolver(dragon, n_times)


def reference_curve(geometry: TurnaroundGeometry) -> reference.SCurve:
    """The independent solver's own construction of the same S-curve."""
    return reference.construct_s_curve(
        geometry.pitch,
        geometry.radius,
        geometry.ratio,
        geometry.entry_theta,
        exit_theta=geometry.exit_theta,
    )


@dataclass(frozen=True)
class LengthTable:
    """The S-curve's length against the ratio, by two constructions (:func:`lengths_by_ratio`).

    Attributes
    ----------
    rows
        Per ratio: r1, r2 (m), the turning angle (rad), the closed form's length
        and the independent construction's (m), and whether the head's link
        fits both arcs as a chord.
    formula
        L = 2 b sqrt(1 + theta_E^2) arctan(theta_E) (m), which has no ratio in it.
    largest_deviation
        The largest difference of any row's lengths from the formula (m).
    """

    rows: list[dict]
    formula: float
    largest_deviation: float


def lengths_by_ratio(
    pitch: float, radius: float, dragon: Dragon, ratios: Sequence[float]
) -> LengthTable:
    """The S-curve for each ratio, in closed form and by the independent solver.

    Two constructions that share no code, against the ratio-free formula:
    a check of the claim that adjusting the ratio cannot shorten the curve.
    ``head_link_fits_both_arcs`` says whether the dragon could take that
    S-curve at all (both radii at least half the longest link,
    :func:`check_dragon_fits`).
    """
    longest = float(dragon.link_lengths.max())
    rows = []
    for ratio in ratios:
        geometry = s_curve(pitch, radius, ratio)
        rows.append(
            {
                "ratio": ratio,
                "r1_m": geometry.arc1.radius,
                "r2_m": geometry.arc2.radius,
                "turning_angle_rad": abs(geometry.arc1.turn),
                "length_m": geometry.length,
                "independent_length_m": reference_curve(geometry).length,
                "head_link_fits_both_arcs": 2 * min(geometry.arc1.radius, geometry.arc2.radius)
                >= longest,
            }
        )
    formula = s_curve_length(pitch, radius)
    lengths = [row[key] for row in rows for key in ("length_m", "independent_length_m")]
    return LengthTable(rows, formula, max(abs(v - formula) for v in lengths))


def verify_turnaround(
    trajectory: Trajectory, geometry: TurnaroundGeometry, head_speed: float, dragon: Dragon
) -> Agreement:
    """Compare a turnaround trajectory with the handle-by-handle numpy solver.

    Raises
    ------
    VerificationError
        If a position differs by more than ``POSITION_TOL`` or a speed by more
        than ``SPEED_TOL``.
    """
    curve = reference_curve(geometry)
    u = reference.chain(curve, np.asarray(dragon.link_lengths), trajectory.times, head_speed)
    x, y = reference.points(curve, u)
    speed = reference.rigid_bench_speeds(curve, u, head_speed)
    return compare(trajectory, x, y, speed, "the turnaround NLP")


FIT_MARGIN = 1e-6
"""Metres by which the second arc's radius exceeds half the longest link at the shortest entry."""


def shortest_entry(
    pitch: float, radius: float, ratio: float, dragon: Dragon = CONTEST_DRAGON
) -> TurnaroundGeometry:
    """The S-curve entered as far inside the disc as the head's bench allows.

    The S-curve's length grows with the entry radius
    (``formulation.turnaround``), so entering further in shortens the
    turnaround; the arcs shrink with it, and the smaller one (the second for a
    ratio above 1, the first below) must keep a radius
    of at least half the longest link for the head's bench to fit as its chord
    (:func:`check_dragon_fits`). This returns the entry where that binds (plus
    ``FIT_MARGIN``), found by bisection on the entry radius.

    Raises
    ------
    ValueError
        If even the contest's entry on the disc's boundary does not fit.
    """
    contest = s_curve(pitch, radius, ratio)
    check_dragon_fits(contest, dragon)
    half_link = float(dragon.link_lengths.max()) / 2 + FIT_MARGIN
    b = contest.b

    def spare(entry_radius: float) -> float:
        geometry = s_curve(pitch, radius, ratio, entry_radius / b)
        return min(geometry.arc1.radius, geometry.arc2.radius) - half_link

    if spare(b * contest.entry_theta) < 0:
        raise ValueError(
            f"ratio {ratio} leaves the smaller arc within {FIT_MARGIN:g} m of half the longest "
            f"link ({half_link - FIT_MARGIN:.6f} m) already at the disc's boundary: there is "
            "no room to enter further in; choose a ratio nearer 1"
        )

    smallest = max(b * MIN_ENTRY_THETA, 1e-6)
    if spare(smallest) >= 0:
        return s_curve(pitch, radius, ratio, smallest / b)
    entry = bisect_root(spare, smallest, b * contest.entry_theta)
    return s_curve(pitch, radius, ratio, entry / b)
