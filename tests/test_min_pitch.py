"""Task 3: the grazing NLP's smallest pitch against an independent bisection on the certificate."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from formulation.dragon import Dragon
from solvers.independent import rectangles, reference
from solvers.tasks.min_pitch import (
    AGREEMENT_TOL,
    Approach,
    _foreseeable,
    _shares,
    approach_end,
    bisect_pitch,
    bisection_midpoints,
    examine,
    examine_many,
    feasible_islands,
    min_pitch,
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


def test_foreseen_midpoints_are_the_bisections():
    """With the threshold where guessed, the bisection visits exactly the foreseen pitches;
    with another one, the foreseen ones are a prefix (the rest is certified on demand)."""
    for threshold, guess in ((0.4503374, 0.4503374), (0.4531, 0.4503374)):
        visited = []

        def check(pitch, threshold=threshold, visited=visited):
            visited.append(pitch)
            return fake(pitch, pitch > threshold)

        bracket = bisect_pitch(0.45, 0.46, check)
        assert bracket[0] < threshold <= bracket[1]
        foreseen = bisection_midpoints(0.45, 0.46, guess)
        if threshold == guess:
            assert visited == foreseen
        else:
            pairs = zip(visited, foreseen, strict=False)
            common = next(k for k, (a, b) in enumerate(pairs) if a != b)
            assert 0 < common < len(foreseen)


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


def test_the_first_midpoints_are_foreseen_from_the_sweep():
    """Nearest misses growing linearly from 0.4503374 m: the bisection's first midpoints,
    those far from the extrapolated answer, are foreseen; none without two free pitches."""
    answer = 0.4503374
    sweep = [fake(0.44, False), fake(0.45, False)]
    sweep += [fake(p, True, p - answer) for p in (0.46, 0.47)]
    foreseen = _foreseeable(sweep, 2)
    visited = bisection_midpoints(0.45, 0.46, answer)
    assert 3 <= len(foreseen) < len(visited)
    assert foreseen == visited[: len(foreseen)]
    assert _foreseeable(sweep[:3], 2) == []
