"""Task 3: the grazing NLP's smallest pitch against an independent search on the certificate."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from formulation.dragon import Dragon
from solvers.independent import rectangles, reference
from solvers.tasks.min_pitch import (
    AGREEMENT_TOL,
    BISECTION_TOL,
    Approach,
    BracketState,
    _shares,
    approach_end,
    bracket_pitch,
    bracket_trials,
    examine,
    examine_many,
    feasible_islands,
    min_pitch,
    smallest_pitch_estimate,
)

DRAGON = Dragon()


def gaps_at(pitch: float, t: float, start_turn: float = 16.0) -> np.ndarray:
    """Exact signed distances of all non-adjacent pairs at t (reference solver positions)."""
    theta = reference.spiral_chain(
        pitch, DRAGON.link_lengths, np.array([t]), 1.0, 2 * math.pi * start_turn
    )
    x, y = reference.spiral_points(pitch, theta)
    corners = rectangles.bench_corners(x[:, 0], y[:, 0], DRAGON)
    i, j = np.triu_indices(DRAGON.n_benches, k=2)
    return rectangles.signed_distance(corners[i], corners[j]).distance


def check(found, radius: float) -> None:
    low, high = found.bisection
    assert high - low <= 1e-6
    assert low - AGREEMENT_TOL <= found.pitch <= high + AGREEMENT_TOL
    assert found.above.feasible and not found.below.feasible
    assert found.above.certificate.min_gap_bound > 0
    assert found.nlp["max_constraint_residual"] <= 1e-10
    # the binding moment is on the approach: the head is still outside the disc
    assert found.head_radius >= radius - 1e-9
    # at the grazing moment the exact gap is ~0 and nothing overlaps
    gaps = gaps_at(found.pitch, found.t)
    assert abs(gaps.min()) <= 1e-8


@pytest.fixture(scope="module")
def contest():
    return min_pitch(pitches=(0.44, 0.45, 0.46), bisect=True)


@pytest.mark.slow
def test_contest_min_pitch(contest):
    check(contest, 4.5)
    # the head bench is the one that grazes: the longest bench on the tightest turn
    assert 0 in (contest.contact.corner_bench, contest.contact.edge_bench)


@pytest.mark.slow
def test_contest_binding_moment_is_before_the_disc(contest):
    """The nearest miss happens while the head is still outside the disc, not at its edge."""
    assert not contest.at_end
    assert contest.head_radius > 4.5 + 0.01


@pytest.mark.slow
@pytest.mark.parametrize(
    ("radius", "pitches"), [(3.5, (0.48, 0.49, 0.50)), (5.5, (0.42, 0.43, 0.44))]
)
def test_other_radius(radius, pitches):
    check(min_pitch(pitches=pitches, radius=radius, bisect=True), radius)


def fake(pitch: float, feasible: bool, gap: float = 0.1) -> Approach:
    certificate = SimpleNamespace(contact=not feasible, closest={"gap": gap})
    return Approach(pitch=pitch, t_end=1.0, certificate=certificate)


def test_islands_by_hand():
    """x . x x . . . -> the answer's run starts at index 4; island at 0.31."""
    pattern = [False, True, False, False, True, True, True]
    results = [fake(0.30 + 0.01 * k, f) for k, f in enumerate(pattern)]
    first, islands = feasible_islands(results)
    assert first == 4
    assert islands == [(pytest.approx(0.31), pytest.approx(0.31))]


def test_pitch_range_without_a_feasible_pitch():
    with pytest.raises(ValueError, match="pitch range"):
        feasible_islands([fake(0.30, False), fake(0.31, False)])
    with pytest.raises(ValueError, match="pitch range"):
        feasible_islands([fake(0.60, True), fake(0.61, True)])


def test_bad_radius():
    with pytest.raises(ValueError, match="radius"):
        approach_end(0.45, 0.0, 16.0, 1.0)
    with pytest.raises(ValueError, match="radius"):
        approach_end(0.45, 0.45 * 16 + 0.1, 16.0, 1.0)
    with pytest.raises(ValueError, match="radius"):
        min_pitch(pitches=(0.44, 0.46), radius=-1.0)


def _searched(threshold: float, miss, sweep: list[Approach], first: int):
    """bracket_pitch on fake certificates: free above ``threshold``, nearest miss ``miss(p)``."""
    rounds: list[list[float]] = []

    def examine_pitches(pitches: list[float]) -> list[Approach]:
        rounds.append(list(pitches))
        return [fake(p, p > threshold, miss(p) if p > threshold else 0.0) for p in pitches]

    bracket, visited = bracket_pitch(BracketState.of_sweep(sweep, first), examine_pitches)
    assert [a.pitch for a in visited] == [p for r in rounds for p in r]
    return bracket, rounds


def _sweep(threshold: float, miss, pitches=(0.44, 0.45, 0.46, 0.47, 0.48)) -> list[Approach]:
    return [fake(p, p > threshold, miss(p) if p > threshold else 0.0) for p in pitches]


@pytest.mark.parametrize(
    ("threshold", "miss", "most_rounds"),
    [
        # the contest's law: the nearest miss grows by about 1 m per m of pitch
        (0.4503374, lambda p: p - 0.4503374, 2),
        # curved: the parabola through three free pitches finds it in a few rounds
        (0.4531, lambda p: 0.8 * (p - 0.4531) + 40 * (p - 0.4531) ** 2, 6),
        # no longer smooth at the threshold, or misleading: the nearest miss does not say
        # where the contact starts; the bisection steps bound the rounds (three per halving)
        (0.4599, lambda p: math.sqrt(p - 0.4599), 45),
        (0.4501, lambda p: (p - 0.4501) ** 2, 45),
        (0.4517, lambda p: 0.01, 45),
        (0.4501, lambda p: 0.3 - p, 45),
    ],
)
def test_the_search_brackets_the_threshold_by_the_answers_alone(threshold, miss, most_rounds):
    """Whatever the nearest misses do, the bracket holds the threshold and is within the
    tolerance; when they grow about linearly (the contest) it takes one or two rounds."""
    bracket, rounds = _searched(threshold, miss, _sweep(threshold, miss), 2)
    assert bracket[0] < threshold < bracket[1]
    assert bracket[1] - bracket[0] <= BISECTION_TOL
    assert len(rounds) <= most_rounds
    assert all(0.45 < p < 0.46 for r in rounds for p in r)


def test_the_first_round_is_foreseen_from_the_sweep_alone():
    """The search's first round is bracket_trials of the sweep's state (a worker certifies
    it while the NLP is solved); with one free pitch in the sweep it is a bisection step."""
    miss = lambda p: p - 0.4503374  # noqa: E731
    sweep = _sweep(0.4503374, miss)
    _, rounds = _searched(0.4503374, miss, sweep, 2)
    assert rounds[0] == bracket_trials(BracketState.of_sweep(sweep, 2))
    assert len(rounds[0]) == 2 and rounds[0][0] < 0.4503374 < rounds[0][1]
    assert bracket_trials(BracketState.of_sweep(sweep[:3], 2)) == [0.455]


def test_a_free_pitch_below_a_touching_one_ends_the_bracket_there():
    """Taken in the order of their pitches, as one at a time would be: the free lower trial
    ends the bracket, and the touching one above it is then outside."""
    state = BracketState(0.45, 0.46, ((0.46, 0.01), (0.47, 0.02)))
    after = state.after([fake(0.455, False), fake(0.452, True, 0.002)])
    assert (after.low, after.high) == (0.45, 0.452)
    assert after.misses == ((0.452, 0.002), (0.46, 0.01), (0.47, 0.02))
    assert after.estimate == pytest.approx(0.45)  # the line through the two it had
    assert after.widths == (pytest.approx(0.01),)


def test_shares_balance_the_estimated_costs():
    assert _shares([1.0] * 5, 1) == [[0, 1, 2, 3, 4]]
    assert _shares([1.0] * 5, 2) == [[0, 2, 4], [1, 3]]  # alternately
    assert _shares([5.0, 1.0, 1.0, 1.0, 1.0, 1.0], 2) == [[0], [1, 2, 3, 4, 5]]


def test_pitches_examined_together_are_examined_one_by_one(small_dragon):
    """examine_many (certificates side by side) gives each pitch's own certificate."""
    pitches = [0.40, 0.45]
    together = examine_many(pitches, radius=4.5, dragon=small_dragon)
    for pitch, approach in zip(pitches, together, strict=True):
        alone = examine(pitch, radius=4.5, dragon=small_dragon)
        assert approach.pitch == alone.pitch and approach.t_end == alone.t_end
        assert approach.feasible == alone.feasible
        assert approach.certificate.min_gap_bound == alone.certificate.min_gap_bound
        assert approach.certificate.closest == alone.certificate.closest


def test_the_estimate_is_the_parabola_and_its_error_the_line_s_distance():
    """g = (p - 0.45)(p + 1) at three pitches: the parabola's root is 0.45 (to rounding),
    the line through the two smallest reaches zero where a hand calculation says."""
    misses = [(p, (p - 0.45) * (p + 1)) for p in (0.46, 0.47, 0.5)]
    guess, error = smallest_pitch_estimate(misses)
    (p1, g1), (p2, g2) = misses[:2]
    line = p1 - g1 * (p2 - p1) / (g2 - g1)
    assert guess == pytest.approx(0.45, abs=1e-15)
    assert error == pytest.approx(abs(line - 0.45), rel=1e-9)
    assert smallest_pitch_estimate(misses[:2]) == (pytest.approx(line, abs=1e-15), None)
    assert smallest_pitch_estimate(misses[:1]) == (None, None)
    assert smallest_pitch_estimate([(0.46, 0.02), (0.47, 0.01)]) == (None, None)  # falling
