"""Task 3: the grazing NLP's smallest pitch against an independent search on the certificate."""

from __future__ import annotations

import math
from contextlib import contextmanager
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
    assert high - low <= BISECTION_TOL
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
        # estimates inside the bracket that are wrong: a line aiming at 0.4501, or one
        # that lies, with a kink, about where the curve bends
        (0.4531, lambda p: 2 * (p - 0.4501), 45),
        (0.4531, lambda p: max(p - 0.4541, 0.3 * (p - 0.4531) ** 2), 45),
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


def test_the_first_round_is_the_sweep_s_estimate_and_a_lone_free_pitch_bisects():
    """With the contest's law the first round brackets the threshold around the parabola
    through the sweep's three free pitches, whose root is the threshold (a line: exact);
    with one free pitch in the sweep there is no estimate, and it bisects."""
    miss = lambda p: p - 0.4503374  # noqa: E731
    sweep = _sweep(0.4503374, miss)
    _, rounds = _searched(0.4503374, miss, sweep, 2)
    low, high = rounds[0]
    assert low < 0.4503374 < high and high - low <= 0.9 * BISECTION_TOL + 1e-15
    assert len(rounds) == 1
    assert bracket_trials(BracketState.of_sweep(sweep[:3], 2)) == [0.455]


def test_an_island_inside_the_bracket_drops_out():
    """The answer is where the free run reaching the top starts: a free pitch below a
    proven contact is an island, so the bracket is the contact and the free pitch above."""
    state = BracketState(0.45, 0.46, ((0.46, 0.01), (0.47, 0.02)))
    after = state.after([fake(0.455, False), fake(0.452, True, 0.002)])
    assert (after.low, after.high) == (0.455, 0.46)
    assert after.misses == ((0.46, 0.01), (0.47, 0.02))
    assert after.estimate == pytest.approx(0.45)  # the line through the two it had
    assert after.widths == (pytest.approx(0.01),)
    after = state.after([fake(0.452, True, 0.002), fake(0.457, True, 0.007)])
    assert (after.low, after.high) == (0.45, 0.452)
    assert after.misses == ((0.452, 0.002), (0.457, 0.007), (0.46, 0.01))
    outside = state.after([fake(0.44, True, 0.1), fake(0.47, False)])  # ignored
    assert (outside.low, outside.high, outside.misses) == (0.45, 0.46, state.misses)


def test_shares_balance_the_estimated_costs():
    assert _shares([1.0] * 5, 1) == [[0, 1, 2, 3, 4]]
    assert _shares([1.0] * 5, 2) == [[1, 3], [0, 2, 4]]  # alternately, the odd one to a worker
    assert _shares([1.0] * 5, 3) == [[2], [1, 4], [0, 3]]
    assert _shares([5.0, 1.0, 1.0, 1.0, 1.0, 1.0], 2) == [[1, 2, 3, 4, 5], [0]]
    here, worker = _shares([1.0] * 31, 2)  # the contest sweep: 15 pitches here, 16 there
    assert here == list(range(1, 31, 2)) and worker == list(range(0, 31, 2))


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
    line = 0.46 - 0.0146 / 1.48  # g = 0.0146 and 0.0294 at 0.46 and 0.47: slope 1.48
    assert guess == pytest.approx(0.45, abs=1e-15)
    assert error == pytest.approx(line - 0.45, rel=1e-9)
    assert smallest_pitch_estimate(misses[:2]) == (pytest.approx(line, abs=1e-15), None)
    # concave: g = (p - 0.45)(1.5 - p), the root at 0.45 and not the far one at 1.5
    concave = [(p, (p - 0.45) * (1.5 - p)) for p in (0.46, 0.47, 0.5)]
    assert smallest_pitch_estimate(concave)[0] == pytest.approx(0.45, abs=1e-15)
    assert smallest_pitch_estimate(misses[:1]) == (None, None)
    assert smallest_pitch_estimate([(0.46, 0.02), (0.47, 0.01)]) == (None, None)  # falling
    assert smallest_pitch_estimate([(0.46, 0.01), (0.46, 0.02)]) == (None, None)  # one pitch
    twice = smallest_pitch_estimate([*misses[:2], (0.47, 0.0294)])  # no parabola: the line
    assert twice == (pytest.approx(line, abs=1e-15), None)
    nan = smallest_pitch_estimate([(0.46, 0.01), (0.47, float("nan"))])
    assert nan == (None, None)


def _fake_task(monkeypatch, threshold: float) -> list[tuple]:
    """Replace min_pitch's certificates and NLP by fakes: free above ``threshold``, the
    nearest miss growing 1 m per m. Returns the log of what is certified where, in order:
    ("examine_many", pool, pitches), ("examine_later", pool, pitches) when a worker is
    given pitches, and ("awaited",) when its answers are asked for."""
    import solvers.tasks.min_pitch as task

    log: list[tuple] = []

    def approaches(pitches):
        return [fake(p, p > threshold, max(p - threshold, 0.0)) for p in pitches]

    def here(chosen, *_, pool=None, **__):
        log.append(("examine_many", pool, list(chosen)))
        return approaches(chosen)

    def later(chosen, *args):
        log.append(("examine_later", args[-1], list(chosen)))
        found = approaches(chosen)
        return lambda: log.append(("awaited",)) or found

    grazing = {"pitch": threshold, "t": 216.3, "contact": None, "head_radius": 4.57}
    grazing |= {"head_polar_angle": 63.8, "at_end": False, "nlp": {}}
    monkeypatch.setattr(task, "examine_many", here)
    monkeypatch.setattr(task, "examine_later", later)
    monkeypatch.setattr(task, "_solve_grazing", lambda *_: grazing)
    return log


@pytest.mark.parametrize(("workers", "bisect"), [(2, True), (1, True), (2, False), (1, False)])
def test_every_pitch_is_certified_once_and_the_checks_always(monkeypatch, workers, bisect):
    """min_pitch's orchestration with fake certificates (free above 0.4503374 m, nearest
    miss growing 1 m per m) and a fake NLP: a worker certifies the search's first round
    while the NLP is solved and this process certifies the +-1e-6 m checks meanwhile
    (without a worker: with the next round, or alone), that round is not certified again,
    and nothing is certified twice."""
    import solvers.tasks.min_pitch as task

    threshold = 0.4503374
    log = _fake_task(monkeypatch, threshold)
    opened: list[object] = []

    @contextmanager
    def pool(n):
        opened.append(object() if n > 1 else None)
        yield opened[-1]

    monkeypatch.setattr(task, "certifying_pool", pool)
    found = min_pitch(pitches=(0.44, 0.45, 0.46, 0.47, 0.48), bisect=bisect, workers=workers)
    certified = [p for entry in log if len(entry) == 3 for p in entry[2]]
    early = [entry[2] for entry in log if entry[0] == "examine_later"]
    assert len(certified) == len(set(certified))  # nothing twice
    assert found.above.pitch == threshold + 1e-6 and found.below.pitch == threshold - 1e-6
    assert found.above.feasible and not found.below.feasible
    searched = [a.pitch for a in found.search]
    checks = {threshold + 1e-6, threshold - 1e-6}
    assert set(certified) == {0.44, 0.45, 0.46, 0.47, 0.48, *searched, *checks}
    if not bisect:
        assert found.bisection is None and searched == [] and early == []
        return
    low, high = found.bisection
    assert low < threshold < high and high - low <= BISECTION_TOL
    assert early == ([searched[:2]] if workers > 1 else [])
    if workers > 1:  # the checks are certified here between the worker's start and its end
        pair = [threshold + 1e-6, threshold - 1e-6]
        after_sweep = [("examine_later", opened[0], searched[:2]), ("examine_many", None, pair)]
        assert log[1:] == [*after_sweep, ("awaited",)]


@pytest.mark.parametrize(
    "miss",
    [
        lambda p: (p - 0.4503374) * (1 + 3 * (p - 0.4503374)),
        lambda p: (p - 0.4503374) * (1 + 30 * (p - 0.4503374)),
        lambda p: (p - 0.4503374) * (1 - 20 * (p - 0.4503374)),
    ],
)
def test_a_smooth_nearest_miss_is_bracketed_in_one_round(miss):
    """Nearest misses that bend a little (the contest's law with curvature): the parabola
    through the sweep's free pitches is off by far less than its distance from the line
    says, and the first round's pair, never wider than 0.9 tol, closes the bracket."""
    state = BracketState.of_sweep(_sweep(0.4503374, miss), 2)
    _, error = smallest_pitch_estimate(state.misses)
    assert error > 0.45 * BISECTION_TOL  # the distance from the line alone: a wider pair
    bracket, rounds = _searched(0.4503374, miss, _sweep(0.4503374, miss), 2)
    assert len(rounds) == 1
    low, high = rounds[0]
    assert high - low <= 0.9 * BISECTION_TOL + 1e-15
    assert bracket == (low, high) and low < 0.4503374 < high


def test_the_pair_is_never_wider_than_nine_tenths_of_the_tolerance():
    """Whatever the estimate's error, both pitches of a round lie within 0.9 tol."""
    rng = np.random.default_rng(7)
    paired = 0
    for _ in range(200):
        low = 0.45 + rng.uniform(0, 1e-3)
        high = low + rng.uniform(1e-6, 1e-2)
        p = np.sort(high + rng.uniform(0, 2e-2, 3))
        slope, bend = rng.uniform(0.2, 3), rng.uniform(-50, 50)
        root = rng.uniform(low, high)
        misses = tuple((float(q), float(slope * (q - root) + bend * (q - root) ** 2)) for q in p)
        trials = bracket_trials(BracketState(low, high, misses))
        assert all(low < q < high for q in trials)
        assert max(trials) - min(trials) <= 0.9 * BISECTION_TOL + 1e-15
        paired += len(trials) == 2
    assert paired >= 50  # most rounds are pairs around an estimate, not bisection steps


def test_a_pool_given_is_used_and_none_is_started(monkeypatch):
    """min_pitch certifies in the caller's open pool (q3 then computes a figure's data in
    it): the sweep and the search's first round go there, the checks are certified here,
    no pool of its own is started and the caller's is not shut down."""
    import solvers.tasks.min_pitch as task

    class Given:
        def shutdown(self, *_, **__):
            raise AssertionError("min_pitch shut the caller's pool down")

    def refuse(_):
        raise AssertionError("min_pitch started a pool of its own")

    threshold, given = 0.4503374, Given()
    log = _fake_task(monkeypatch, threshold)
    monkeypatch.setattr(task, "certifying_pool", refuse)
    found = min_pitch(pitches=(0.44, 0.45, 0.46, 0.47, 0.48), bisect=True, pool=given)
    # the sweep, the first round (a worker), the checks (here)
    where = [entry[:2] for entry in log if len(entry) == 3]
    assert where == [("examine_many", given), ("examine_later", given), ("examine_many", None)]
    assert found.bisection[0] < threshold < found.bisection[1]
