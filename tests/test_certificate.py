"""Tests of ``solvers.independent.certificate``: certified first contact and minimum gap.

The certificate's claims are checked independently of it: positions from the
reference solver, the exact signed distance of every non-adjacent pair at the
bracket and just before it, a dense scan before the contact, and synthetic
motions whose contact time or minimum gap is known by hand.
"""

from __future__ import annotations

import dataclasses
import math
import pickle
from dataclasses import dataclass

import numpy as np
import pytest

from formulation.dragon import Dragon
from solvers.independent import reference
from solvers.independent.certificate import (
    CertificateSettings,
    SpiralMotion,
    certify,
    certify_many,
    spiral_motion,
)
from solvers.independent.rectangles import bench_corners, signed_distance

DRAGON = Dragon()
PITCH, SPEED, THETA_START = 0.55, 1.0, 32 * math.pi
FIRST, SECOND = np.triu_indices(DRAGON.n_benches, k=2)  # every non-adjacent pair
ALARM = (1 + 0.5 / 2) / (1 + 0.5)  # the default rate margin is 0.5; half of it may be used


def dragon_corners(pitch: float, speed: float, times) -> np.ndarray:
    """Bench corners (n_benches, n_times, 4, 2) from the reference solver."""
    theta = reference.spiral_chain(
        pitch, DRAGON.link_lengths, np.asarray(times, dtype=float), speed, THETA_START
    )
    x, y = reference.spiral_points(pitch, theta)
    return bench_corners(x, y, DRAGON)


def pair_gaps(corners: np.ndarray, first=FIRST, second=SECOND) -> np.ndarray:
    """Exact signed distance (n_pairs, n_times) of the given pairs."""
    return signed_distance(corners[first], corners[second]).distance


def model_limit(pitch: float, speed: float = 1.0) -> float:
    """Time at which the head reaches the half-turn radius of the head link (end of the model)."""
    b = pitch / (2 * math.pi)
    floor = (DRAGON.link_lengths[0] - pitch / 2) / 2 / b
    s = reference.arc_length(pitch, np.array([THETA_START, floor]))
    return float(s[0] - s[1]) / speed


@pytest.mark.parametrize("pitch", [0.55, 0.8])
def test_spiral_motion_velocities_are_the_derivatives_of_the_positions(pitch):
    """Central differences of the positions, also in the last 0.15 s of the model.

    There the handle behind the head moves outwards for a moment (its polar
    angle grows), so a velocity is not always along decreasing theta.
    """
    end = model_limit(pitch)
    times = np.array([0.0, 200.0, end - 1.0, end - 0.05, end - 1e-3])
    step = 1e-5
    motion = spiral_motion(pitch, SPEED, THETA_START, DRAGON)
    _, _, vx, vy = motion(times)
    xp, yp, _, _ = motion(times + step)
    xm, ym, _, _ = motion(times - step)
    np.testing.assert_allclose(vx, (xp - xm) / (2 * step), atol=1e-6)
    np.testing.assert_allclose(vy, (yp - ym) / (2 * step), atol=1e-6)
    links = DRAGON.link_lengths
    theta = reference.spiral_chain(pitch, links, end - 0.05 + np.array([0, step]), 1.0, THETA_START)
    assert theta[1, 1] > theta[1, 0]  # handle 1 moves outwards 0.05 s before the end


@pytest.fixture(scope="module")
def contest():
    motion = spiral_motion(PITCH, SPEED, THETA_START, DRAGON)
    return certify(motion, DRAGON, 0.0, 430.0)


# --------------------------------------------------------------------------- #
# the contest case
# --------------------------------------------------------------------------- #
def test_contest_bracket_and_contacting_pair(contest):
    """A 1e-7 s bracket; the pair overlaps at t_hi and does not at t_lo (independently)."""
    assert contest.contact
    assert 0.0 < contest.t_hi - contest.t_lo <= 1e-7
    assert 412.0 < contest.t_lo < 413.0
    i, j = contest.pair
    assert i == 0 and j >= 2  # the head bench and a bench on the next turn out
    gap = pair_gaps(dragon_corners(PITCH, SPEED, [contest.t_lo, contest.t_hi]), [i], [j])[0]
    assert gap[1] <= 0.0
    assert gap[0] >= -1e-9
    assert contest.gap_lo == pytest.approx(gap[0], abs=1e-12)
    assert contest.gap_hi == pytest.approx(gap[1], abs=1e-12)
    # the witness names a corner of one bench of the pair and an edge of the other
    (corner_bench, corner), (edge_bench, edge) = contest.corner, contest.edge
    assert {corner_bench, edge_bench} == {i, j}
    assert 0 <= corner < 4 and 0 <= edge < 4


def test_contest_all_pairs_apart_just_before_the_bracket(contest):
    """Every non-adjacent pair is apart before t_lo; at t_hi the closest pair overlaps."""
    before = contest.t_lo - np.array([3.0, 1.0, 0.1, 1e-2, 1e-4, 1e-6])
    times = np.concatenate([before, [contest.t_lo, contest.t_hi]])
    gaps = pair_gaps(dragon_corners(PITCH, SPEED, times))
    assert np.all(gaps[:, :-2] > 0.0)
    assert gaps[:, -2].min() >= -1e-9
    assert gaps[:, -1].min() <= 0.0
    k = int(np.argmin(gaps[:, -1]))
    assert (FIRST[k], SECOND[k]) == contest.pair


def test_contest_dense_scan_before_the_contact(contest):
    """An independent scan of the last 3 s before t_lo (every 20 ms): no contact.

    Only pairs whose circumscribed circles come within 0.1 m are scanned
    (their gaps are otherwise larger). The scan also sees the near miss the
    certificate reports, at about the same gap.
    """
    times = np.linspace(contest.t_lo - 3.0, contest.t_lo, 151)
    corners = dragon_corners(PITCH, SPEED, times)
    centre = corners.mean(axis=2)
    radius = np.linalg.norm(corners - centre[:, :, None, :], axis=-1).max(axis=(1, 2))
    circles = np.linalg.norm(centre[FIRST] - centre[SECOND], axis=-1).min(axis=1)
    near = np.flatnonzero(circles - radius[FIRST] - radius[SECOND] < 0.1)
    gaps = pair_gaps(corners, FIRST[near], SECOND[near])
    assert np.all(gaps[:, :-1] > 0.0)
    other = [(FIRST[k], SECOND[k]) != contest.pair for k in near]
    scanned = float(gaps[other].min())
    assert contest.closest["gap"] == pytest.approx(scanned, abs=1e-5)


def test_contest_certificate_record(contest):
    """Bounds, near miss, history and counters are consistent with each other."""
    assert 0.0 <= contest.min_gap_bound <= max(contest.gap_lo, 0.0) + 1e-12
    near = contest.closest
    assert tuple(near["pair"]) != contest.pair
    assert near["time"] <= contest.t_lo
    assert 0.0 < near["gap"] < 0.005  # a near miss of a few millimetres or less
    t, g = contest.history_times, contest.history_min_gap
    assert t.size == g.size > 100
    assert np.all(np.diff(t) > 0) and t[0] == 0.0 and t[-1] <= contest.t_hi
    assert np.all(g[t < contest.t_lo] > 0.0)
    assert contest.n_motion_calls >= 2
    assert contest.n_pair_evaluations >= FIRST.size
    assert contest.max_rate_ratio <= ALARM
    assert contest.grid_step == 4.0 and contest.seconds > 0.0


def test_yes_no_answer_without_locating(contest):
    """locate=False proves a contact with fewer motion calls; its bracket is still valid."""
    motion = spiral_motion(PITCH, SPEED, THETA_START, DRAGON)
    quick = certify(motion, DRAGON, 0.0, 430.0, CertificateSettings(locate=False))
    assert quick.contact
    assert quick.n_motion_calls < contest.n_motion_calls
    assert quick.t_lo <= contest.t_hi and quick.t_hi >= contest.t_lo
    i, j = quick.pair
    assert pair_gaps(dragon_corners(PITCH, SPEED, [quick.t_hi]), [i], [j])[0, 0] <= 0.0


def test_contact_is_not_monotone_in_time(contest):
    """After the first contact the benches come apart again, then touch anew.

    At 415.1 s, 2.6 s after it, no pair overlaps (brute force); started there,
    the certificate finds a second first contact, of another pair. Started
    inside the overlap, it reports the contact at t_start.
    """
    motion = spiral_motion(PITCH, SPEED, THETA_START, DRAGON)
    apart = 415.1
    assert pair_gaps(dragon_corners(PITCH, SPEED, [apart])).min() > 0.0
    again = certify(motion, DRAGON, apart, 432.0)
    assert again.contact and again.pair != contest.pair and again.t_lo > apart
    inside = certify(motion, DRAGON, contest.t_hi + 0.3, 432.0)
    assert inside.contact and inside.t_lo == inside.t_hi == contest.t_hi + 0.3
    assert inside.gap_lo <= 0.0 and inside.min_gap_bound <= inside.gap_lo


@pytest.mark.slow
# --------------------------------------------------------------------------- #
# other speeds, pitches and intervals
# --------------------------------------------------------------------------- #
def test_double_head_speed_halves_the_contact_time(contest):
    """t(2 m/s) = t(1 m/s) / 2.

    The chain at time t depends on t only through the head's arc-length
    position s(theta_0) = s(theta_start) - v t: every other handle follows from
    the rigid links, which are geometric. So the dragon at time t with speed v
    is the dragon at time v t with speed 1, and a contact, a property of the
    configuration, happens at t_c(v) = t_c(1) / v. Both brackets are 1e-7 s wide.
    """
    fast = certify(spiral_motion(PITCH, 2.0, THETA_START, DRAGON), DRAGON, 0.0, 215.0)
    assert fast.contact and fast.pair == contest.pair
    assert fast.t_lo == pytest.approx(contest.t_lo / 2, abs=1e-6)
    assert fast.t_hi == pytest.approx(contest.t_hi / 2, abs=1e-6)


def test_smaller_pitch_contacts_earlier():
    """Pitch 0.45 m: a contact of the head with a bench on the next turn out, earlier."""
    cert = certify(spiral_motion(0.45, SPEED, THETA_START, DRAGON), DRAGON, 0.0, 340.0)
    assert cert.contact and cert.t_hi - cert.t_lo <= 1e-7
    assert cert.t_hi < 412.0 and cert.pair[0] == 0
    gaps = pair_gaps(dragon_corners(0.45, SPEED, [cert.t_lo - 1e-3, cert.t_hi]))
    assert gaps[:, 0].min() > 0.0 and gaps[:, 1].min() <= 0.0


@pytest.mark.slow
@pytest.mark.parametrize("pitch", [0.8, 1.0])
def test_wider_pitches_never_touch_within_the_model(pitch):
    """Pitches 0.8 and 1.0 m: no contact until the head reaches the half-turn radius.

    The certified bound is checked against the exact gaps of all pairs at times
    around the certificate's near miss, and the near miss against the bound.
    """
    t_end = model_limit(pitch)
    cert = certify(spiral_motion(pitch, SPEED, THETA_START, DRAGON), DRAGON, 0.0, t_end)
    assert not cert.contact and cert.t_lo is None and cert.pair is None
    assert cert.min_gap_bound > 0.1
    assert cert.min_gap_bound <= cert.closest["gap"] <= cert.min_gap_bound + 1e-4 + 1e-12
    times = np.clip(cert.closest["time"] + np.array([-1.0, -0.1, 0.0, 0.1, 1.0]), 0.0, t_end)
    gaps = pair_gaps(dragon_corners(pitch, SPEED, times))
    assert gaps.min() >= cert.min_gap_bound
    assert gaps.min() <= cert.closest["gap"] + 1e-12


def test_interval_well_before_the_contact_is_free():
    """[0, 300] s is certified contact-free, with a tight positive minimum gap."""
    motion = spiral_motion(PITCH, SPEED, THETA_START, DRAGON)
    cert = certify(motion, DRAGON, 0.0, 300.0)
    assert not cert.contact
    assert cert.min_gap_bound > 0.1
    assert cert.closest["gap"] - cert.min_gap_bound <= 1e-4 + 1e-12
    times = np.array([0.0, 100.0, 200.0, cert.closest["time"], 300.0])
    assert pair_gaps(dragon_corners(PITCH, SPEED, times)).min() >= cert.min_gap_bound


def same_certificate(mine, theirs) -> None:
    """Every field equal (arrays element by element), but the wall time."""
    for f in dataclasses.fields(mine):
        if f.name == "seconds":
            continue
        a, b = getattr(mine, f.name), getattr(theirs, f.name)
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b)
        else:
            assert a == b, f.name


def test_certificates_side_by_side_are_those_one_by_one():
    """certify_many shares the reference solver's calls, and changes no certificate.

    Three spiral motions (evaluated together) and a plain callable (evaluated
    alone), with contacts and without, located and not; 30 benches.
    """
    dragon = Dragon(n_benches=30)
    wrapped = spiral_motion(0.5, SPEED, THETA_START, dragon)

    def plain(times):  # not a SpiralMotion: called on its own
        return wrapped(times)

    motions = [
        spiral_motion(0.45, SPEED, THETA_START, dragon),
        spiral_motion(0.55, 1.3, THETA_START, dragon),
        spiral_motion(0.45, SPEED, 2 * math.pi * 12, dragon),
        plain,
    ]
    intervals = [(150.0, 260.0), (0.0, 40.0), (40.0, 80.0), (0.0, 30.0)]
    reported = []
    for settings in (CertificateSettings(), CertificateSettings(locate=False)):
        reported.clear()
        together = certify_many(
            motions, dragon, intervals, settings, report=lambda k, _: reported.append(k)
        )
        assert sorted(reported) == [0, 1, 2, 3]
        assert [c.contact for c in together] == [True, False, True, False]
        for motion, (t_start, t_end), mine in zip(motions, intervals, together, strict=True):
            same_certificate(mine, certify(motion, dragon, t_start, t_end, settings))


def test_certificates_side_by_side_need_an_interval_each():
    with pytest.raises(ValueError, match="intervals"):
        certify_many([spiral_motion(PITCH, SPEED, THETA_START, DRAGON)], DRAGON, [])


def test_spiral_motion_is_a_picklable_value():
    """Sent to worker processes: the copy moves the same, bit for bit."""
    motion = spiral_motion(PITCH, SPEED, THETA_START, DRAGON)
    copy = pickle.loads(pickle.dumps(motion))
    for a, b in zip(motion(np.array([0.0, 10.0])), copy(np.array([0.0, 10.0])), strict=True):
        np.testing.assert_array_equal(a, b)


# --------------------------------------------------------------------------- #
# synthetic motions with hand-computed answers
# --------------------------------------------------------------------------- #
TRIO = Dragon(n_benches=3, head_length=2.2)  # three 2.2 m benches: one non-adjacent pair
LINK = float(TRIO.link_lengths[0])  # 1.65 m


def line_motion(start_a, vel_a, start_c, vel_c, offset=0.0):
    """Bench 0 pointing +x, front handle at start_a + vel_a t; bench 2 pointing -x,
    front handle at start_c + vel_c t, shifted by ``offset`` in y. Bench 1 joins
    them (its length changes; it is adjacent to both and not tested)."""

    def motion(times):
        t = np.asarray(times, dtype=float)
        a = start_a + vel_a * t
        c = start_c + vel_c * t
        zero = np.zeros_like(t)
        x = np.stack([a, a - LINK, c, c + LINK])
        y = np.stack([zero, zero, zero + offset, zero + offset])
        vx = np.stack([zero + vel_a, zero + vel_a, zero + vel_c, zero + vel_c])
        return x, y, vx, np.zeros_like(x)

    return motion


def test_head_on_contact_time_by_hand():
    """Front ends approaching: gap = (c - h) - (a + h) = c0 - 2h - (v_a + v_c) t.

    With h = 0.275 m, v_a = 0.7 m/s, v_c = 0.4 m/s and c0 = 2h + 1.1 e, the
    contact is at t* = e seconds.
    """
    t_star = math.e
    c0 = 2 * TRIO.hole_offset + 1.1 * t_star
    cert = certify(line_motion(0.0, 0.7, c0, -0.4), TRIO, 0.0, 10.0)
    assert cert.contact and cert.pair == (0, 2)
    assert cert.t_hi - cert.t_lo <= 1e-7
    assert cert.t_lo - 1e-12 <= t_star <= cert.t_hi + 1e-12
    # front end against front end
    (_, corner), (_, edge) = cert.corner, cert.edge
    assert edge == 0 and corner in (0, 1)


def test_side_by_side_minimum_gap_by_hand():
    """Bench 2 passes bench 0 at 0.5 m between centre lines: smallest gap 0.5 - 0.3 m."""
    cert = certify(line_motion(0.0, 0.0, 6.0, -1.0, offset=0.5), TRIO, 0.0, 12.0)
    assert not cert.contact
    assert cert.closest["gap"] == pytest.approx(0.2, abs=1e-12)
    assert 0.2 - 1e-4 - 1e-12 <= cert.min_gap_bound <= 0.2


@pytest.mark.parametrize(
    "motion",
    [
        line_motion(0.0, 0.7, 2 * TRIO.hole_offset + 1.1 * math.e, -0.4),  # head-on contact
        line_motion(0.0, 0.0, 6.0, -1.0, offset=0.5),  # side by side, no contact
    ],
    ids=["contact", "near-miss"],
)
def test_motion_batch_changes_the_work_only(motion):
    """Where the motion is computed does not change the certificate.

    The line motions are closed-form, so their value at a time does not depend
    on the other times of a call: one call per bisection level
    (motion_batch = 0) and one call per round (motion_batch larger than any
    round) must give the same certificate, only with more motion calls.
    """
    per_level = certify(motion, TRIO, 0.0, 12.0, CertificateSettings(motion_batch=0))
    per_round = certify(motion, TRIO, 0.0, 12.0, CertificateSettings(motion_batch=10**9))
    assert per_level.n_motion_calls > per_round.n_motion_calls
    for f in dataclasses.fields(per_level):
        if f.name in ("n_motion_calls", "seconds"):
            continue
        mine, theirs = getattr(per_level, f.name), getattr(per_round, f.name)
        if isinstance(mine, np.ndarray):
            np.testing.assert_array_equal(mine, theirs)
        else:
            assert mine == theirs, f.name


def test_coarse_grid_is_refined_when_the_rates_peak_between_grid_points():
    """Reported speeds peak half way between the 4 s grid points: the search is redone at 2 s.

    Bench 0 and bench 2 stand 3 m apart (circle bound), the velocities say
    they approach at 2 (1 + 5 sin^2(pi t / 4)) m/s: equal at the grid points,
    six times larger at the midpoints.
    """

    def motion(times):
        x, y, _, _ = line_motion(0.0, 0.0, 5.55, 0.0)(times)
        speed = 1.0 + 5.0 * np.sin(np.pi * np.asarray(times) / 4.0) ** 2
        vx = np.stack([speed, speed, -speed, -speed])
        return x, y, vx, np.zeros_like(vx)

    # a loose gap_tol: a tight bound of a constant gap would need tiny intervals throughout
    cert = certify(motion, TRIO, 0.0, 8.0, CertificateSettings(gap_tol=1.0))
    assert not cert.contact
    assert cert.grid_step == 2.0 and cert.max_turn == 0.6
    assert cert.max_rate_ratio <= ALARM


def test_rates_that_never_settle_raise():
    """Speeds oscillating much faster than any grid: the rate assumption cannot be kept."""

    def motion(times):
        x, y, _, _ = line_motion(0.0, 0.0, 5.55, 0.0)(times)
        speed = 1.0 + 5.0 * np.sin(np.pi * np.asarray(times) / 0.0137) ** 2
        vx = np.stack([speed, speed, -speed, -speed])
        return x, y, vx, np.zeros_like(vx)

    with pytest.raises(RuntimeError, match="midpoint"):
        certify(motion, TRIO, 0.0, 40.0, CertificateSettings(gap_tol=1.0))


# --------------------------------------------------------------------------- #
# bad input
# --------------------------------------------------------------------------- #
@pytest.mark.parametrize(
    ("t_start", "t_end", "name"),
    [
        (5.0, 5.0, "t_end"),
        (6.0, 5.0, "t_end"),
        (math.nan, 10.0, "t_start"),
        (0.0, math.inf, "t_end"),
        ("0", 10.0, "t_start"),
    ],
)
def test_bad_interval_raises_value_error_naming_it(t_start, t_end, name):
    motion = line_motion(0.0, 0.0, 6.0, 0.0)
    with pytest.raises(ValueError, match=name):
        certify(motion, TRIO, t_start, t_end)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"time_tol": 0.0}, r"time_tol must be a finite number > 0 s"),
        ({"time_tol": -1e-7}, r"time_tol must be a finite number > 0 s"),
        ({"time_tol": math.nan}, r"time_tol must be a finite number > 0 s"),
        ({"grid_step": 0.0}, r"grid_step must be a finite number > 0 s"),
        ({"grid_step": math.inf}, r"grid_step must be a finite number > 0 s"),
        ({"gap_tol": -1.0}, r"gap_tol must be a finite number > 0 m"),
        ({"rate_margin": -0.1}, r"rate_margin must be a finite number > 0"),
        ({"max_turn": 0.0}, r"max_turn must be a finite number > 0 rad"),
        ({"near_gap": True}, r"near_gap must be a finite number > 0 m"),
        ({"exact_below": "0.05"}, r"exact_below must be a finite number > 0 m"),
        ({"levels_per_round": 0}, r"levels_per_round must be an integer in \[1, 12\]"),
        ({"levels_per_round": 13}, r"levels_per_round must be an integer in \[1, 12\]"),
        ({"levels_per_round": 6.0}, r"levels_per_round must be an integer in \[1, 12\]"),
        ({"locate": 1}, r"locate must be true or false"),
        ({"motion_batch": -1}, r"motion_batch must be an integer >= 0"),
        ({"motion_batch": 2.5}, r"motion_batch must be an integer >= 0"),
    ],
)
def test_bad_setting_raises_value_error_naming_it_and_its_range(kwargs, message):
    with pytest.raises(ValueError, match=message):
        CertificateSettings(**kwargs)


def test_settings_document_every_field_and_revalidate_on_replace():
    """Each field carries its unit, allowed range and meaning (the project's one field spec,
    as for the scenarios); replace() checks again."""
    for f in dataclasses.fields(CertificateSettings):
        spec = f.metadata["spec"]
        assert {"help", "unit", "low", "high", "kind"} <= set(spec), f.name
        assert spec["help"], f.name
    halved = dataclasses.replace(CertificateSettings(), grid_step=2.0)
    assert halved.grid_step == 2.0 and halved.time_tol == CertificateSettings().time_tol
    with pytest.raises(ValueError, match="grid_step"):
        dataclasses.replace(CertificateSettings(), grid_step=-2.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        CertificateSettings().grid_step = 1.0  # type: ignore[misc]


def test_settings_must_be_certificate_settings():
    with pytest.raises(ValueError, match="settings"):
        certify(line_motion(0.0, 0.0, 6.0, 0.0), TRIO, 0.0, 10.0, {"grid_step": 1.0})


def test_motion_of_the_wrong_shape_raises():
    def motion(times):
        x, y, vx, vy = line_motion(0.0, 0.0, 6.0, 0.0)(times)
        return x[:3], y[:3], vx[:3], vy[:3]

    with pytest.raises(ValueError, match="shape"):
        certify(motion, TRIO, 0.0, 10.0)


# --------------------------------------------------------------------------- #
# the dragon is any value with the bench geometry
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class PlainBenches:
    """Not a Dragon: just the attributes the certificate reads (BenchGeometry)."""

    n_benches: int
    link_lengths: np.ndarray
    width: float
    hole_offset: float


def test_any_bench_geometry_is_accepted():
    """Three 2.2 m benches given as a plain value: the head-on contact at t* = e s again."""
    h = 0.275
    plain = PlainBenches(3, np.full(3, 2.2 - 2 * h), 0.3, h)
    assert plain.link_lengths[0] == pytest.approx(LINK, abs=1e-15)
    t_star = math.e
    cert = certify(line_motion(0.0, 0.7, 2 * h + 1.1 * t_star, -0.4), plain, 0.0, 10.0)
    assert cert.contact and cert.pair == (0, 2)
    assert cert.t_lo - 1e-12 <= t_star <= cert.t_hi + 1e-12


def test_rounds_ask_a_spiral_for_the_front_of_the_chain_only(monkeypatch):
    """Near the contest's contact the rounds need benches 0..8 (and a few more) only, and a
    spiral motion is asked for that prefix. The certificate is the one of the same motion
    called for every handle (a plain callable): the prefix rows are the chain's own, and on
    the contest's spiral the per-time scales (the largest turn and speed) are the head's
    bench's, inside every prefix (checked below)."""
    motion = spiral_motion(PITCH, SPEED, THETA_START, DRAGON)
    asked = []
    many = SpiralMotion.many

    def recording(motions, times, handles=None):
        asked.extend(handles or [None])
        return many(motions, times, handles)

    monkeypatch.setattr(SpiralMotion, "many", staticmethod(recording))
    prefix = certify(motion, DRAGON, 400.0, 420.0)
    monkeypatch.setattr(SpiralMotion, "many", staticmethod(many))
    assert asked[0] == DRAGON.n_handles  # the initial grid: the whole chain
    assert min(asked) <= 12 < DRAGON.n_handles  # the last rounds: the front benches
    assert prefix.pair == (0, 8)
    whole = certify(lambda times: motion(times), DRAGON, 400.0, 420.0)
    same_certificate(prefix, whole)
    moments = np.linspace(400.0, 420.0, 41)
    x, y, vx, vy = motion(moments)
    for part, full in zip(motion.front(moments, 10), (x, y, vx, vy), strict=True):
        np.testing.assert_array_equal(part, full[:10])
    ex, ey = x[:-1] - x[1:], y[:-1] - y[1:]
    omega = (ex * (vy[:-1] - vy[1:]) - ey * (vx[:-1] - vx[1:])) / (ex * ex + ey * ey)
    assert np.all(np.argmax(np.abs(omega), axis=0) < 9)
    assert np.all(np.argmax(np.hypot(vx, vy), axis=0) < 10)


def test_a_motion_of_mixed_shapes_is_refused():
    """x, y, vx, vy must share one shape: the whole chain's, or the prefix asked for."""

    def mixed(times):
        x, y, vx, vy = spiral_motion(PITCH, SPEED, THETA_START, DRAGON)(times)
        return x, y, vx[:10], vy

    with pytest.raises(ValueError, match="one shape"):
        certify(mixed, DRAGON, 0.0, 10.0)
