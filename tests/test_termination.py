"""Task 2: the termination NLP against the independent certificate (exact test + bisection)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from formulation.dragon import Dragon
from solvers.independent import rectangles, reference
from solvers.tasks.coiling import reachable_time
from solvers.tasks.termination import NoContactError, termination

AGREEMENT = 1e-6  # s, NLP time vs the certificate's bracket
CONTACT = 1e-9  # m, exact signed distance of the touching pair at the NLP's time
RESIDUAL = 1e-10  # m, chain equations at the NLP's time

DRAGON = Dragon()


def exact_gaps(pitch: float, head_speed: float, start_turn: float, t: float) -> np.ndarray:
    """Signed distances of all non-adjacent pairs at t, from the reference solver."""
    theta = reference.spiral_chain(
        pitch, DRAGON.link_lengths, np.array([t]), head_speed, 2 * math.pi * start_turn
    )
    x, y = reference.spiral_points(pitch, theta)
    corners = rectangles.bench_corners(x[:, 0], y[:, 0], DRAGON)
    i, j = np.triu_indices(DRAGON.n_benches, k=2)
    return rectangles.signed_distance(corners[i], corners[j]).distance


@pytest.fixture(scope="module")
def contest():
    return termination()


def test_contest_time_agrees_with_the_certificate(contest):
    cert = contest.certificate
    assert cert.contact
    assert cert.t_hi - cert.t_lo <= 1e-7
    assert cert.t_lo - AGREEMENT <= contest.time <= cert.t_hi + AGREEMENT
    assert 0 <= contest.nlp["max_constraint_residual"] <= RESIDUAL
    assert contest.trajectory.link_residual <= RESIDUAL
    assert contest.nlp["status"] == "Solve_Succeeded"


def test_contest_contact_is_exact_and_nothing_else_overlaps(contest):
    """At the NLP's time, by the reference solver's positions and the exact test."""
    gaps = exact_gaps(0.55, 1.0, 16.0, contest.time)
    assert gaps.min() >= -CONTACT
    assert abs(gaps.min()) <= CONTACT
    assert abs(contest.contact_gap) <= CONTACT
    # a millisecond earlier every pair is clearly apart, a millisecond later one overlaps
    assert exact_gaps(0.55, 1.0, 16.0, contest.time - 1e-3).min() > 0
    assert exact_gaps(0.55, 1.0, 16.0, contest.time + 1e-3).min() < 0


def test_contest_contact_is_the_head_bench_on_the_next_turn(contest):
    """The head bench is the longest and sits on the tightest turn: it touches first."""
    i, j = contest.pair
    assert i == 0 and j > 2
    assert contest.certificate.min_gap_bound > 0


@pytest.mark.slow
@pytest.mark.parametrize(("pitch", "head_speed"), [(0.6, 1.0), (0.62, 1.5), (0.5, 0.8)])
def test_other_pitches(pitch, head_speed):
    found = termination(pitch=pitch, head_speed=head_speed)
    cert = found.certificate
    assert cert.t_lo - AGREEMENT <= found.time <= cert.t_hi + AGREEMENT
    assert abs(found.contact_gap) <= CONTACT
    assert exact_gaps(pitch, head_speed, 16.0, found.time).min() >= -CONTACT


@pytest.mark.slow
def test_head_speed_scales_time(contest):
    """The chain depends on the distance travelled v t only: doubling v halves the time."""
    fast = termination(head_speed=2.0)
    assert fast.time == pytest.approx(contest.time / 2, abs=AGREEMENT)
    assert fast.pair == contest.pair


def test_start_past_a_contact_is_refused(contest):
    later = contest.time + 0.3  # the pair overlaps here (it is the first contact)
    with pytest.raises(ValueError, match="t_start"):
        termination(t_start=later)


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError, match="pitch"):
        termination(pitch=-0.5)
    with pytest.raises(ValueError, match="t_start"):
        termination(t_start=-1.0)
    # benches on neighbouring turns overlap from the start: the pitch is named, not t_start
    with pytest.raises(ValueError, match="pitch is too small"):
        termination(pitch=0.35)


@pytest.mark.slow
@pytest.mark.parametrize("pitch", [0.8, 1.0])
def test_no_contact_case_gives_a_clear_message(pitch):
    """From 0.64 m on nothing touches before the head is within the half-turn radius.

    The exact test at the model's last moment agrees: every pair is apart.
    """
    with pytest.raises(NoContactError, match="no two benches touch"):
        termination(pitch=pitch)
    last = reachable_time(DRAGON, pitch, 16.0, 1.0)
    assert exact_gaps(pitch, 1.0, 16.0, last).min() > 0.1


@pytest.mark.slow
@pytest.mark.parametrize(("pitch", "speed"), [(0.45, 1.0), (0.5, 1.0), (0.5, 1.5), (0.61, 0.8)])
def test_scan_intervals_where_ipopt_first_fails_are_answered(pitch, speed):
    """From the scan interval's start Ipopt can stall in overlap, or end on a configuration
    off the true chain (it did at these scenarios, the last two found by a study).

    The driver then halves the interval by the NLP alone; the answer must still be the
    first contact: inside the certificate's bracket, exact gap 0, all free just before,
    and at the moment the head speed predicts (the same configuration at v t).
    """
    found = termination(pitch, head_speed=speed)
    cert = found.certificate
    assert cert.t_lo - AGREEMENT <= found.time <= cert.t_hi + AGREEMENT
    gaps = exact_gaps(pitch, speed, 16.0, found.time)
    assert abs(gaps.min()) <= CONTACT
    assert exact_gaps(pitch, speed, 16.0, found.time - 1e-3).min() > 0
    assert found.bracket[1] - found.bracket[0] < 1.0  # it was halved
    at_unit_speed = termination(pitch, head_speed=1.0).time if speed != 1.0 else found.time
    assert found.time == pytest.approx(at_unit_speed / speed, abs=AGREEMENT)
