"""The turnaround's design by the independent numpy side: the S-curve with any exit, the checks.

Expected values come from facts derivable by hand (the symmetric length
formula, tangency, the spirals' directions of motion, the chord-arc bound of
the passage) or from computations written here: dense sampling of the arcs,
all-pairs exact gaps, a bounded Brent maximisation of the speed ratio, full
checks of the points a grid rejected.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from formulation.dragon import CONTEST_DRAGON, Dragon
from solvers.independent import design_check as dc
from solvers.independent import turnaround_reference as ref
from solvers.independent.rectangles import bench_corners, signed_distance
from solvers.numerics.speed_window import sample_grid

PITCH, RADIUS = 1.7, 4.5
B = PITCH / (2 * math.pi)
TOP = RADIUS / B  # the entry angle on the disc's boundary
SMALL = Dragon(n_benches=10)
DESIGNS = [  # (entry_theta, exit_theta, ratio): symmetric, asymmetric both ways, turns > pi
    (TOP, TOP, 2.0),
    (TOP, 10.0, 2.0),
    (10.0, TOP, 2.0),
    (8.0, 16.0, 1.0),
    (16.0, 3.0, 0.5),
    (3.0, 3.0, 1.0),
    (12.97, 11.75, 1.0),
    (5.0, 14.0, 3.5),
]


def spiral(theta: float) -> np.ndarray:
    """p(theta) = b theta (cos theta, sin theta), by hand."""
    return B * theta * np.array([math.cos(theta), math.sin(theta)])


def spiral_direction(theta: float) -> np.ndarray:
    """p'(theta) / |p'(theta)|, by hand."""
    d = np.array(
        [math.cos(theta) - theta * math.sin(theta), math.sin(theta) + theta * math.cos(theta)]
    )
    return d / np.linalg.norm(d)


def tangent(curve: ref.SCurve, u: float) -> np.ndarray:
    tx, ty = ref.tangents(curve, np.array([u]))
    return np.array([tx[0], ty[0]])


def arc_points(curve: ref.SCurve, n: int) -> np.ndarray:
    x, y = ref.points(curve, -curve.length * np.linspace(0.0, 1.0, n))
    return np.column_stack([x, y])


# --- the S-curve with any exit -----------------------------------------------------------


@pytest.mark.parametrize("theta", [TOP, 12.0, 5.0, 2.0])
@pytest.mark.parametrize("ratio", [0.3, 1.0, 2.0, 4.0])
def test_symmetric_exit_is_the_default_curve_bit_for_bit(theta, ratio):
    default = ref.construct_s_curve(PITCH, RADIUS, ratio, theta)
    explicit = ref.construct_s_curve(PITCH, RADIUS, ratio, theta, theta)
    assert default == explicit  # every field, exactly
    assert default.theta_exit == default.theta_entry and default.s_exit == default.s_entry
    assert default.exit == (-default.entry[0], -default.entry[1])


@pytest.mark.parametrize("theta", [TOP, 12.0, 5.0, 2.0])
@pytest.mark.parametrize("ratio", [0.3, 1.0, 2.0, 4.0])
def test_symmetric_length_is_the_closed_form(theta, ratio):
    curve = ref.construct_s_curve(PITCH, RADIUS, ratio, theta, theta)
    formula = 2 * B * math.sqrt(1 + theta**2) * math.atan(theta)
    assert curve.length == pytest.approx(formula, rel=1e-12)


@pytest.mark.parametrize("design", DESIGNS)
def test_arcs_are_tangent_to_each_other_and_to_both_spirals(design):
    entry, exit_, ratio = design
    curve = ref.construct_s_curve(PITCH, RADIUS, ratio, entry, exit_)
    c1, c2, joint = (np.array(v) for v in (curve.centre1, curve.centre2, curve.tangent_point))
    p, x = np.array(curve.entry), np.array(curve.exit)
    np.testing.assert_allclose(p, spiral(entry), rtol=0, atol=1e-14)
    np.testing.assert_allclose(x, -spiral(exit_), rtol=0, atol=1e-14)
    assert np.linalg.norm(c1 - c2) == pytest.approx(curve.r1 + curve.r2, abs=1e-12)
    for point, centre, r in ((p, c1, curve.r1), (joint, c1, curve.r1), (joint, c2, curve.r2)):
        assert np.linalg.norm(point - centre) == pytest.approx(r, abs=1e-12)
    assert np.linalg.norm(x - c2) == pytest.approx(curve.r2, abs=1e-12)
    assert curve.r1 == pytest.approx(ratio * curve.r2, rel=1e-14)
    assert curve.turn1 < 0 < curve.turn2 and max(-curve.turn1, curve.turn2) < 2 * math.pi
    # tangents dp/du point against the motion, on both sides of P and X: at P the motion is
    # along decreasing theta; at X along -p(theta) with theta growing as u falls: p' / |p'| both
    tiny = 1e-11
    at_entry, at_exit = spiral_direction(entry), spiral_direction(exit_)
    for u, expected in (
        (0.0, at_entry),
        (-tiny, at_entry),
        (-curve.length + tiny, at_exit),
        (-curve.length - tiny, at_exit),
    ):
        np.testing.assert_allclose(tangent(curve, u), expected, rtol=0, atol=1e-9)
    joint_u = -curve.length1
    np.testing.assert_allclose(
        tangent(curve, joint_u + tiny), tangent(curve, joint_u - tiny), rtol=0, atol=1e-9
    )


def test_asymmetric_curves_turn_by_more_than_pi():
    curve = ref.construct_s_curve(PITCH, RADIUS, 2.0, TOP, 10.0)
    assert -curve.turn1 > math.pi


@pytest.mark.parametrize("design", DESIGNS)
def test_length_is_the_arc_length_of_the_points(design):
    """The polyline through dense points converges to L (error ~ L (h kappa)^2 / 24)."""
    entry, exit_, ratio = design
    curve = ref.construct_s_curve(PITCH, RADIUS, ratio, entry, exit_)
    points = arc_points(curve, 20001)
    polyline = np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1))
    assert polyline == pytest.approx(curve.length, rel=1e-8)
    np.testing.assert_allclose(points[0], curve.entry, atol=1e-14)
    np.testing.assert_allclose(points[-1], curve.exit, atol=1e-12)


@pytest.mark.parametrize("design", DESIGNS[1:6])
def test_the_out_spiral_starts_at_the_exit(design):
    """Beyond the exit the path is -p(theta) with theta = |q| / b, continuous at X, unit speed."""
    entry, exit_, ratio = design
    curve = ref.construct_s_curve(PITCH, RADIUS, ratio, entry, exit_)
    u = -curve.length - np.linspace(0.0, 30.0, 3001)
    x, y = ref.points(curve, u)
    theta = np.hypot(x, y) / B
    np.testing.assert_allclose(x, -B * theta * np.cos(theta), atol=1e-12)
    np.testing.assert_allclose(y, -B * theta * np.sin(theta), atol=1e-12)
    assert theta[0] == pytest.approx(exit_, rel=1e-13) and np.all(np.diff(theta) > 0)
    steps = np.hypot(np.diff(x), np.diff(y))
    np.testing.assert_allclose(steps, 0.01, rtol=1e-4)  # chords of 1 cm arcs
    assert curve.max_curvature >= (2 + exit_**2) / (B * (1 + exit_**2) ** 1.5) - 1e-12


@pytest.mark.parametrize(
    ("value", "match"),
    [
        (0.0, "exit_theta must be a finite number > 0"),
        (-1.0, "exit_theta"),
        (math.nan, "exit_theta"),
        (math.inf, "exit_theta"),
        ("3", "exit_theta"),
        (17.0, r"exit_theta must be in \(0, 16\.63\d*\] rad"),
    ],
)
def test_bad_exit_theta_is_refused(value, match):
    with pytest.raises(ValueError, match=match):
        ref.construct_s_curve(PITCH, RADIUS, 2.0, 10.0, value)


def test_bad_entry_theta_names_its_range():
    with pytest.raises(ValueError, match=r"entry_theta must be in \(0, 16\.63\d*\] rad"):
        ref.construct_s_curve(PITCH, RADIUS, 2.0, 17.0)


# --- the passage and the disc --------------------------------------------------------------


@pytest.mark.parametrize("design", DESIGNS)
def test_disc_excursion_matches_dense_sampling(design):
    entry, exit_, ratio = design
    curve = ref.construct_s_curve(PITCH, RADIUS, ratio, entry, exit_)
    exact = dc.disc_excursion(curve)
    sampled = np.max(np.hypot(*arc_points(curve, 200001).T))
    spacing = curve.length / 200000
    assert sampled <= exact + 1e-12
    assert sampled >= exact - spacing**2 / min(curve.r1, curve.r2)  # r (h / r)^2 / 2, doubled


@pytest.mark.parametrize(("design", "arc"), [((1.5, 4.51, 4.849), 1), ((11.7, 2.4, 0.476), 2)])
def test_disc_excursion_sees_an_interior_maximum(design, arc):
    """Here the farthest point lies inside an arc, at |C| + r, beyond all three joints."""
    entry, exit_, ratio = design
    curve = ref.construct_s_curve(PITCH, RADIUS, ratio, entry, exit_)
    centre, r = (curve.centre1, curve.r1) if arc == 1 else (curve.centre2, curve.r2)
    exact = dc.disc_excursion(curve)
    assert exact == pytest.approx(math.hypot(*centre) + r, abs=1e-15)
    joints = (curve.entry, curve.tangent_point, curve.exit)
    assert exact > max(math.hypot(*point) for point in joints) + 1e-3
    sampled = np.max(np.hypot(*arc_points(curve, 200001).T))
    assert exact - 1e-9 <= sampled <= exact + 1e-12


@pytest.mark.parametrize("design", DESIGNS[:4])
def test_passage_window_lets_the_tail_leave_the_s_curve(design):
    entry, exit_, ratio = design
    curve = ref.construct_s_curve(PITCH, RADIUS, ratio, entry, exit_)
    links = np.asarray(SMALL.link_lengths)
    start, end = dc.passage_window(curve, links)
    earliest = curve.length + links.sum()  # chord <= arc: the tail cannot have left before
    assert start == 0.0 and end >= earliest + 1.0
    tails = ref.chain(curve, links, np.array([earliest - 1e-9, end]), 1.0)[-1]
    assert tails[0] > -curve.length >= tails[1]


def test_passage_window_refuses_a_bad_margin():
    curve = ref.construct_s_curve(PITCH, RADIUS, 2.0)
    with pytest.raises(ValueError, match="margin must be a finite number > 0"):
        dc.passage_window(curve, SMALL.link_lengths, margin=0.0)


# --- one design's check (small dragon) -------------------------------------------------------


def brent_peak(curve, links, window, step=0.01) -> float:
    """rho* by a scan every ``step`` s and a bounded Brent maximisation around its best sample."""
    times = sample_grid(*window, step)
    u = ref.chain(curve, links, times, 1.0)
    envelope = ref.rigid_bench_speeds(curve, u, 1.0).max(axis=0)
    best = float(times[np.argmax(envelope)])

    def minus(t: float) -> float:
        at = ref.chain(curve, links, np.array([t]), 1.0)
        return -float(ref.rigid_bench_speeds(curve, at, 1.0).max())

    bounds = (max(window[0], best - 2 * step), min(window[1], best + 2 * step))
    found = minimize_scalar(minus, bounds=bounds, method="bounded", options={"xatol": 1e-10})
    return -found.fun


def brute_gaps(check: dc.DesignCheck, dragon) -> tuple[float, tuple[int, int], float]:
    """Smallest exact gap of all non-adjacent pairs at every sample of the check's grid."""
    curve = ref.construct_s_curve(PITCH, RADIUS, check.ratio, check.entry_theta, check.exit_theta)
    times = sample_grid(*check.window, check.step)
    u = ref.chain(curve, dragon.link_lengths, times, 1.0)
    x, y = ref.points(curve, u)
    corners = bench_corners(x, y, dragon)  # (benches, times, 4, 2)
    i, j = np.triu_indices(dragon.n_benches, 2)
    gaps = signed_distance(corners[i], corners[j]).distance  # (pairs, times)
    p, t = np.unravel_index(np.argmin(gaps), gaps.shape)
    return float(gaps[p, t]), (int(i[p]), int(j[p])), float(times[t])


@pytest.fixture(scope="module")
def contest_curve_small():
    return dc.check_design(PITCH, RADIUS, TOP, TOP, 2.0, SMALL)


def test_contest_curve_is_admissible_for_the_small_dragon(contest_curve_small):
    check = contest_curve_small
    curve = ref.construct_s_curve(PITCH, RADIUS, 2.0)
    assert check.status == "admissible" and check.admissible and check.feasible
    assert check.length == curve.length and check.r1 == curve.r1 and check.r2 == curve.r2
    assert check.max_radius == pytest.approx(RADIUS, abs=1e-12) and check.inside_disc
    assert check.peak_ratio == pytest.approx(
        brent_peak(curve, SMALL.link_lengths, check.window), abs=1e-9
    )
    assert check.finite_difference_ratio == pytest.approx(check.peak_ratio, abs=1e-6)
    assert check.sampled_ratio <= check.peak_ratio + 1e-12


def test_sampled_gap_is_the_all_pairs_minimum(contest_curve_small):
    gap, pair, moment = brute_gaps(contest_curve_small, SMALL)
    assert contest_curve_small.min_gap == pytest.approx(gap, abs=1e-12)
    assert contest_curve_small.min_gap_pair == pair
    assert contest_curve_small.min_gap_time == pytest.approx(moment, abs=1e-12)
    assert not contest_curve_small.sampled_contact


def test_near_pairs_are_every_pair_the_brute_force_sees_within_reach():
    """near_pairs against all pairs at all samples by the exact polygon distance.

    Every pair whose smallest gap over the samples is within reach is reported,
    with that gap and a sample where it occurs, nearest first.
    """
    curve = ref.construct_s_curve(PITCH, RADIUS, 2.0)
    times = np.arange(0.0, 40.0, 0.05)
    u = ref.chain(curve, SMALL.link_lengths, times, 1.0)
    x, y = ref.points(curve, u)
    corners = bench_corners(x, y, SMALL)
    i, j = np.triu_indices(SMALL.n_benches, 2)
    gaps = signed_distance(corners[i], corners[j]).distance  # (pairs, times)
    smallest = {(int(a), int(b)): float(g) for a, b, g in zip(i, j, gaps.min(axis=1), strict=True)}
    near = 2.0
    found = dc.near_pairs(x, y, SMALL, near, most=100)
    assert found, "the contest's curve brings benches of the small dragon within 2 m"
    within = {pair: g for pair, g in smallest.items() if g <= near}
    assert {pair for pair, _, _ in found} == set(within)
    for pair, sample, gap in found:
        assert gap == pytest.approx(within[pair], abs=1e-12)
        assert gaps[list(smallest).index(pair), sample] == pytest.approx(gap, abs=1e-12)
    assert found[0][0] == min(smallest, key=smallest.get)
    assert [g for _, _, g in found] == sorted(g for _, _, g in found)


def test_a_crossing_design_shows_its_contact():
    """Entering deep inside and leaving at the boundary: arc 1 crosses the in-spiral's next turn."""
    dragon = Dragon(n_benches=14)
    check = dc.check_design(PITCH, RADIUS, 8.74, TOP, 1.0, dragon)
    gap, pair, _ = brute_gaps(check, dragon)
    assert gap < 0 and check.sampled_contact and check.status == "contact"
    assert check.min_gap == pytest.approx(gap, abs=1e-12) and check.min_gap_pair == pair
    assert not check.admissible and check.regular and check.inside_disc


def test_a_known_irregular_design_is_inadmissible():
    """Symmetric, ratio 2, entered at 15.35 rad: r2 < half the head's link, the chain locks."""
    check = dc.check_design(PITCH, RADIUS, 15.35, 15.35, 2.0, SMALL)
    assert check.r2 < SMALL.link_lengths[0] / 2
    assert not check.regular and check.status == "irregular" and not check.admissible
    assert "chain solver failed" in check.irregular_reason or "jumps" in check.irregular_reason
    assert check.peak_ratio is None


def test_a_design_outside_the_disc_is_inadmissible():
    """Arc 2 bulges past the boundary (short benches keep the chain regular on its arcs)."""
    short = Dragon.from_fields(n_benches=10, head_length=1.0, body_length=1.0, hole_offset=0.1)
    check = dc.check_design(PITCH, RADIUS, 11.7, 2.4, 0.476, short, step=0.1)
    assert check.max_radius > RADIUS + 0.1 and not check.inside_disc and check.regular
    assert check.status == "outside_disc" and not check.admissible and not check.feasible


def test_the_limit_decides_between_admissible_and_too_fast(contest_curve_small):
    rho = contest_curve_small.peak_ratio
    strict = dc.check_design(PITCH, RADIUS, TOP, TOP, 2.0, SMALL, limit_ratio=rho - 1e-6)
    assert strict.status == "too_fast" and strict.feasible and not strict.admissible


def test_as_dict_is_plain_json(contest_curve_small):
    found = json.loads(json.dumps(contest_curve_small.as_dict(), allow_nan=False))
    assert found["status"] == "admissible" and found["admissible"] is True
    assert found["peak_ratio"] == contest_curve_small.peak_ratio
    assert found["window"] == list(contest_curve_small.window)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"exit_theta": 17.0}, "exit_theta must be in"),
        ({"entry_theta": 0.0}, "entry_theta"),
        ({"ratio": -1.0}, "ratio must be a finite number > 0"),
        ({"limit_ratio": 0.0}, "limit_ratio must be a finite number > 0"),
        ({"step": math.nan}, "step must be a finite number > 0"),
        ({"certify_contacts": 1}, "certify_contacts must be true or false"),
        ({"workers": 3}, r"workers must be an integer in \[1, 2\]"),
    ],
)
def test_check_design_refuses_bad_input(kwargs, match):
    arguments = {"entry_theta": TOP, "exit_theta": TOP, "ratio": 2.0, **kwargs}
    with pytest.raises(ValueError, match=match):
        dc.check_design(PITCH, RADIUS, dragon=SMALL, **arguments)


# --- the grid (small dragon) -------------------------------------------------------------


GRID = {"coarse": (3, 3, 3), "refine": 5, "levels": 1, "step": 0.1}


@pytest.fixture(scope="module")
def shortest_small():
    return dc.brute_force_grid(PITCH, RADIUS, SMALL, 2.0, "shortest", **GRID)


@pytest.fixture(scope="module")
def fastest_small():
    return dc.brute_force_grid(PITCH, RADIUS, SMALL, 2.0, "fastest", **GRID)


def full(point: dc.GridPoint, dragon=SMALL, step=0.1) -> dc.DesignCheck:
    return dc.check_design(PITCH, RADIUS, *point.design.as_tuple(), dragon, 2.0, step)


def evidence_value(point: dc.GridPoint, dragon=SMALL) -> float:
    """The screen's evidence against a point, recomputed here: a speed, a secant speed, a gap."""
    entry, exit_, ratio = point.design.as_tuple()
    curve = ref.construct_s_curve(PITCH, RADIUS, ratio, entry, exit_)
    evidence = point.evidence
    if evidence["kind"] == "contact":
        i, j = evidence["pair"]
        u = ref.chain(curve, dragon.link_lengths[: j + 1], np.array([evidence["time"]]), 1.0)
        corners = bench_corners(*ref.points(curve, u[:, 0]), dragon)
        return float(signed_distance(corners[i], corners[j]).distance)
    k, times = evidence["handle"], np.array(evidence["times"])
    u = ref.chain(curve, dragon.link_lengths[:k], times, 1.0)
    if evidence["kind"] == "speed":
        return float(ref.rigid_bench_speeds(curve, u, 1.0)[k, 0])
    return abs(u[k, 1] - u[k, 0]) / (times[1] - times[0])


def test_shortest_grid_rejects_every_shorter_point_with_proof(shortest_small):
    grid = shortest_small
    best = grid.best
    assert best is not None and best.status == "admissible" and grid.best_check.admissible
    assert grid.best_check.length == best.length
    admissible = [p for p in grid.points if p.status == "admissible"]
    levels = {p.level for p in grid.points}
    best_by = {n: min(p.length for p in admissible if p.level <= n) for n in levels}
    statuses = set()
    for point in grid.points:  # in increasing L per level: rejected below the best, then left
        statuses.add(point.status)
        if point.status == "not_evaluated":
            assert point.length >= best_by[point.level]
        elif point.status != "admissible":
            assert point.length <= best_by[point.level]
        if point.status == "screen_too_fast":  # a speed above the limit, recomputed
            assert point.rho_kind == "lower_bound" and point.rho > 2.0
            assert evidence_value(point) == pytest.approx(point.rho, rel=1e-9)
        elif point.status == "screen_contact":
            assert evidence_value(point) <= 1e-12
    assert statuses <= {
        "admissible",
        "not_evaluated",
        "screen_too_fast",
        "screen_contact",
        "screen_irregular",
        "outside_disc",
        "too_fast",
        "contact",
        "irregular",
    }
    assert min(p.length for p in admissible) == best.length


def test_fastest_grid_best_is_not_beaten_by_any_point(fastest_small):
    grid = fastest_small
    best = grid.best
    assert best is not None and grid.best_check.feasible and best.rho_kind == "value"
    assert best.rho == grid.best_check.peak_ratio
    for point in grid.points:
        if point.status == "not_better":  # a speed at least the best rho*, recomputed
            assert point.rho >= best.rho
            assert evidence_value(point) == pytest.approx(point.rho, rel=1e-9)
        elif point.status == "admissible":
            assert point.rho >= best.rho
        elif point.status == "screen_contact":
            assert evidence_value(point) <= 1e-12


def test_no_better_than(shortest_small, fastest_small):
    for grid, value in ((shortest_small, shortest_small.best.length), (fastest_small, None)):
        value = grid.objective(grid.best) if value is None else value
        assert dc.no_better_than(grid, value, 1e-9)
        assert dc.no_better_than(grid, value - 0.5, 1e-9)
        assert not dc.no_better_than(grid, value + 0.5, 1e-9)
    with pytest.raises(ValueError, match="tolerance must be a finite number >= 0"):
        dc.no_better_than(shortest_small, 1.0, -1.0)


def test_grid_reports_progress_and_plain_json():
    seen = []
    grid = dc.brute_force_grid(
        PITCH,
        RADIUS,
        SMALL,
        2.0,
        "shortest",
        coarse=2,
        levels=0,
        step=0.1,
        progress=lambda done, total: seen.append((done, total)),
    )
    assert seen[-1] == (8, 8) and len(grid.points) == 8
    assert [done for done, _ in seen] == sorted(done for done, _ in seen)
    json.dumps(grid.as_dict(), allow_nan=False)


@pytest.mark.parametrize("problem", ["shortest", "fastest"])
def test_workers_do_not_change_the_grid(problem):
    arguments = {"coarse": 3, "refine": 3, "levels": 1, "step": 0.1}
    alone = dc.brute_force_grid(PITCH, RADIUS, SMALL, 2.0, problem, workers=1, **arguments)
    shared = dc.brute_force_grid(PITCH, RADIUS, SMALL, 2.0, problem, workers=2, **arguments)
    assert alone.points == shared.points and alone.best == shared.best


def test_check_design_in_two_processes_is_the_same(contest_curve_small):
    shared = dc.check_design(PITCH, RADIUS, TOP, TOP, 2.0, SMALL, workers=2)
    assert dataclasses.replace(shared, seconds={}) == dataclasses.replace(
        contest_curve_small, seconds={}
    )


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"problem": "longest"}, "problem must be one of"),
        ({"workers": 0}, "workers must be an integer >= 1"),
        ({"bounds": ((1.0, 16.0), (2.0, 16.0), (0.5, 2.0))}, "entry_theta lower bound"),
        ({"bounds": ((2.0, 16.0), (2.0, 17.0), (0.5, 2.0))}, "exit_theta upper bound"),
        ({"bounds": ((2.0, 16.0), (2.0, 16.0), (0.0, 2.0))}, "ratio lower bound"),
        ({"bounds": ((2.0, 16.0), (2.0, 16.0))}, "bounds must be three"),
        ({"bounds": ((2.0, 16.0), (2.0, 16.0), 3.0)}, "ratio bounds must be a pair"),
        ({"coarse": (1, 3, 3)}, "coarse must be an integer >= 2"),
        ({"refine": 1}, "refine must be an integer >= 2"),
        ({"limit_ratio": -2.0}, "limit_ratio"),
    ],
)
def test_grid_refuses_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        dc.brute_force_grid(PITCH, RADIUS, SMALL, **kwargs)


def test_perturbations_of_the_shortest_grid_point(shortest_small):
    best = shortest_small.best
    found = dc.perturbation_check(
        PITCH, RADIUS, SMALL, best.design, "shortest", steps=(1e-2,), step=0.1
    )
    assert found.base.admissible and len(found.neighbours) == 6
    for neighbour in found.neighbours:
        assert neighbour.status in {"worse", "inadmissible", "better", "out_of_bounds"}
        if neighbour.status == "worse":  # longer, by the construction alone
            values = neighbour.design.as_tuple()
            curve = ref.construct_s_curve(PITCH, RADIUS, values[2], *values[:2])
            assert curve.length >= best.length and neighbour.objective == curve.length
    assert found.locally_optimal == all(n.status != "better" for n in found.neighbours)
    json.dumps(found.as_dict(), allow_nan=False)


def test_perturbation_at_the_boundary_is_out_of_bounds():
    found = dc.perturbation_check(
        PITCH, RADIUS, SMALL, (TOP, TOP, 1.0), "fastest", steps=(1e-3,), step=0.1
    )
    moved_out = [n for n in found.neighbours if n.variable != "ratio" and n.delta > 0]
    assert moved_out and all(n.status == "out_of_bounds" for n in moved_out)


def test_perturbation_refuses_an_inadmissible_design():
    dragon = Dragon(n_benches=14)  # long enough for the crossing design's contact
    with pytest.raises(ValueError, match="design must be admissible"):
        dc.perturbation_check(PITCH, RADIUS, dragon, (8.74, TOP, 1.0), "shortest", step=0.1)


# --- contest scale -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def contest_curve_certified():
    """The contest curve checked for the contest dragon, with the certificate: one run for the
    tests of its peak and of its certificate (the certificate only adds a field)."""
    return dc.check_design(PITCH, RADIUS, TOP, TOP, 2.0, CONTEST_DRAGON, certify_contacts=True)


@pytest.mark.slow
def test_contest_curve_peak_over_the_whole_passage(contest_curve_certified):
    check = contest_curve_certified
    curve = ref.construct_s_curve(PITCH, RADIUS, 2.0)
    links = CONTEST_DRAGON.link_lengths
    assert check.admissible and check.window[1] >= curve.length + links.sum()
    assert check.peak_ratio == pytest.approx(brent_peak(curve, links, check.window, 0.05), abs=1e-9)
    assert check.min_gap > 0.2


@pytest.mark.slow
def test_contest_irregular_design_is_inadmissible():
    check = dc.check_design(PITCH, RADIUS, 15.35, 15.35, 2.0, CONTEST_DRAGON)
    assert check.status == "irregular" and not check.admissible


@pytest.mark.slow
@pytest.mark.parametrize("problem", ["shortest", "fastest"])
def test_contest_grid(problem):
    """In one process: a pool gives the same grid (``test_workers_do_not_change_the_grid``),
    and beside the test suite's other worker it only adds CPU (28 instead of 24 s here)."""
    grid = dc.brute_force_grid(PITCH, RADIUS, CONTEST_DRAGON, 2.0, problem, workers=1)
    assert grid.best is not None and grid.best_check is not None
    assert grid.best_check.feasible and (problem == "fastest" or grid.best_check.admissible)
    assert dc.no_better_than(grid, grid.objective(grid.best), 0.0)
    symmetric = ref.construct_s_curve(PITCH, RADIUS, 2.0)
    if problem == "shortest":
        assert grid.best.length < symmetric.length  # the contest's curve is not the shortest
    else:
        assert grid.best.rho < 1.3  # well below the contest curve's 1.60


@pytest.mark.slow
def test_certificate_agrees_with_the_sampled_gap(contest_curve_certified):
    check = contest_curve_certified
    certificate = check.certificate
    assert not certificate["contact"] and 0 < certificate["min_gap_bound"] <= check.min_gap
    assert check.min_gap - certificate["min_gap_bound"] < 0.01


def test_approaching_an_irregular_design_the_peak_ratio_grows_without_bound():
    """Symmetric k = 2 curves entering ever deeper below the arc-fit limit (15.8242 rad).

    r2 falls towards where the head's 2.86 m link can no longer be a chord of arc 2
    while its rear handle is on arc 1: the denominator of the rigid-bench rule for
    handle 1 goes to zero there (docs chapter 6, section 2.4 and Exercise 2). The
    independent peak search over the head's passage sees handle 1's largest ratio
    rise steeply, and the product with the rule's denominator stays its numerator.
    """
    from solvers.independent.speed_peak import peak_search

    peaks = []
    for theta in (15.8242, 15.81, 15.80, 15.79):
        curve = ref.construct_s_curve(PITCH, RADIUS, 2.0, theta)
        links = CONTEST_DRAGON.link_lengths[:1]
        found = peak_search(curve, links, (0.0, curve.length + 3.0), 0.01, handles=[1])
        peaks.append(found.ratio)
        # The rule at the peak: rho_1 = cos a_0 / cos b_0, with the bench direction e_0.
        u = ref.chain(curve, links, np.array([found.time]), 1.0)[:, 0]
        x, y = ref.points(curve, u)
        tx, ty = ref.tangents(curve, u)
        e = np.array([x[0] - x[1], y[0] - y[1]]) / math.hypot(x[0] - x[1], y[0] - y[1])
        cos_a, cos_b = -(tx[0] * e[0] + ty[0] * e[1]), -(tx[1] * e[0] + ty[1] * e[1])
        assert abs(cos_a / cos_b) == pytest.approx(found.ratio, rel=1e-9)
    assert all(later > earlier for earlier, later in zip(peaks, peaks[1:], strict=False))
    assert peaks[0] > 2.0 and peaks[-1] > 5 * peaks[0], peaks


def test_a_peak_search_handed_the_checks_scan_is_the_one_that_solves_it():
    """The design check hands the peak search the |rates| of its own chain solve at the
    scan's times (one solve fewer); the search ends where it ends when it solves the
    scan itself, bit for bit, and the check is the one with the search in a pool, which
    solves it in the worker (``workers=2``). A scan of the wrong shape is refused by name."""
    from solvers.independent.speed_peak import peak_search
    from solvers.numerics.speed_window import sample_grid

    curve = ref.construct_s_curve(PITCH, RADIUS, 1.0, 12.97, 11.75)
    links = SMALL.link_lengths
    window = dc.passage_window(curve, links)
    _, _, _, rate = ref.chain_with_rates(curve, links, sample_grid(*window, 0.05), 1.0)
    solved = peak_search(curve, links, window, 0.05)
    handed = peak_search(curve, links, window, 0.05, scanned=np.abs(rate))
    for name in ("ratio", "time", "handle", "tied_handles", "finite_difference_ratio"):
        assert getattr(handed, name) == getattr(solved, name), name
    for name in ("grid_times", "grid_envelope", "grid_handle"):
        assert np.array_equal(getattr(handed, name), getattr(solved, name)), name
    # Without the finite differences (the design loop's zooms): the same peak, and the
    # handles' parameters there are the chain's at that moment alone, bit for bit.
    bare = peak_search(curve, links, window, 0.05, finite_differences=False)
    assert bare.finite_difference_ratio is None and solved.finite_difference_ratio > 0
    for name in ("ratio", "time", "handle", "tied_handles"):
        assert getattr(bare, name) == getattr(solved, name), name
    at = ref.chain(curve, links, np.array([solved.time]), 1.0)[:, 0]
    assert np.array_equal(bare.peak_parameters, at) and np.array_equal(solved.peak_parameters, at)
    with pytest.raises(ValueError, match=r"scanned must have shape \(11, "):
        peak_search(curve, links, window, 0.05, scanned=np.abs(rate)[:, 1:])
    pooled = dc.check_design(PITCH, RADIUS, 12.97, 11.75, 1.0, SMALL, workers=2)
    alone = dc.check_design(PITCH, RADIUS, 12.97, 11.75, 1.0, SMALL)
    assert alone.regular and alone.peak_ratio == solved.ratio
    assert _without_seconds(pooled.as_dict()) == _without_seconds(alone.as_dict())


def _without_seconds(found: dict) -> dict:
    return {key: value for key, value in found.items() if key != "seconds"}


def test_a_peak_search_over_a_folding_chain_raises_naming_the_moment():
    """Across a jump of handle 1's nearest root (an irregular design, found so by the
    check's bisection) the zoom climbs an unbounded ratio towards the fold, where the
    chain's tracing stalls at the double root (had it stepped past, the chain solved at
    the zoom's last moment alone would not give the peak again); the search says so and
    where, not an IndexError, and the design check's peak step records the design as
    irregular, with that reason."""
    from solvers.independent.speed_peak import peak_search

    check = dc.check_design(PITCH, RADIUS, 12.97, 11.75, 2.0, SMALL)
    assert check.status == "irregular" and "handle 1 jumps" in check.irregular_reason
    curve = ref.construct_s_curve(PITCH, RADIUS, 2.0, 12.97, 11.75)
    window = dc.passage_window(curve, SMALL.link_lengths)
    folds = r"(?=.*(stalled at a double root|is not found again))(?=.*t = 11\.89\d* s)"
    with pytest.raises(RuntimeError, match=folds):
        peak_search(curve, SMALL.link_lengths, window, 0.05)
    # the check's own peak step (run only on designs whose samples show no jump) takes it
    # as an irregular design
    found, _ = dc._peak(curve, SMALL.link_lengths, window, 0.05)
    assert found["regular"] is False
    assert found["irregular_reason"].startswith("the peak search failed: ")
    assert "t = 11.89" in found["irregular_reason"]
