"""Tests of the independent reference solver ``solvers.independent.reference``.

Every expected value here is derived by hand from the problem statement (pitch,
start angle, link lengths, head speed) or checked by an independent computation
(Cartesian distances, dense scans, numerical quadrature); no numbers are copied
from other solvers.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad

from solvers.independent.reference import (
    arc_length,
    chain_behind,
    finite_difference_speeds,
    rigid_bench_speeds,
    spiral_chain,
    spiral_chains,
    spiral_points,
    spiral_states,
)

PITCH = 0.55
THETA_START = 32.0 * math.pi
V = 1.0
LINKS = np.r_[3.41 - 2 * 0.275, np.full(222, 2.20 - 2 * 0.275)]  # 2.86, 1.65 x 222
TIMES = np.arange(0.0, 301.0)


@pytest.fixture(scope="module")
def contest():
    theta = spiral_chain(PITCH, LINKS, TIMES, V, THETA_START)
    x, y = spiral_points(PITCH, theta)
    return theta, x, y


def _tangent_unit(pitch, theta):
    """Unit tangent in the direction of decreasing theta (the direction of motion)."""
    b = pitch / (2 * math.pi)
    tx = b * (np.cos(theta) - theta * np.sin(theta))
    ty = b * (np.sin(theta) + theta * np.cos(theta))
    n = np.hypot(tx, ty)
    return -tx / n, -ty / n


def _check_nearest_roots(pitch, d, theta, n_grid):
    """Cartesian check: |p_{k+1} - p_k| = d_k and distance < d_k strictly inside."""
    x, y = spiral_points(pitch, theta)
    dist = np.hypot(np.diff(x, axis=0), np.diff(y, axis=0))
    np.testing.assert_allclose(dist, np.broadcast_to(d[:, None], dist.shape), rtol=0, atol=1e-12)
    assert np.all(np.diff(theta, axis=0) > 0)
    frac = np.linspace(0.0, 1.0, n_grid)[1:-1]
    for k in range(d.size):
        for j in range(theta.shape[1]):
            g = theta[k, j] + frac * (theta[k + 1, j] - theta[k, j])
            gx, gy = spiral_points(pitch, g)
            inner = np.hypot(gx - x[k, j], gy - y[k, j])
            assert inner.max() < d[k], (k, j, inner.max())


# --------------------------------------------------------------------------- #
# the geometric identity used by the solver
# --------------------------------------------------------------------------- #
@given(
    theta1=st.floats(0.1, 300.0),
    delta=st.floats(1e-6, math.pi),
    pitch=st.floats(0.1, 3.0),
)
def test_law_of_cosines_form_and_monotonicity(theta1, delta, pitch):
    b = pitch / (2 * math.pi)
    r1, r2 = b * theta1, b * (theta1 + delta)
    x1, y1 = spiral_points(pitch, np.array(theta1))
    x2, y2 = spiral_points(pitch, np.array(theta1 + delta))
    direct = (x2 - x1) ** 2 + (y2 - y1) ** 2
    formula = (b * delta) ** 2 + 4 * r1 * r2 * math.sin(delta / 2) ** 2
    assert formula == pytest.approx(float(direct), rel=1e-9, abs=1e-12)
    deriv = (
        2 * b * b * delta + 4 * b * r1 * math.sin(delta / 2) ** 2 + 2 * r1 * r2 * math.sin(delta)
    )
    assert deriv > 0


# --------------------------------------------------------------------------- #
# contest dragon (Task 1 setting)
# --------------------------------------------------------------------------- #
def test_shape(contest):
    theta, x, y = contest
    assert theta.shape == (224, 301)
    assert x.shape == y.shape == theta.shape


def test_head_start_position(contest):
    # r = b * 32 pi = (0.55 / 2 pi) * 32 pi = 16 * 0.55 = 8.8, polar angle 32 pi == 0 (mod 2 pi)
    _, x, y = contest
    assert abs(x[0, 0] - 8.8) < 1e-12
    assert abs(y[0, 0]) < 1e-12


def test_head_moves_clockwise(contest):
    theta, _, _ = contest
    assert np.all(np.diff(theta[0]) < 0)
    assert theta[0, 0] == pytest.approx(THETA_START, abs=1e-12)


def test_link_distances(contest):
    _, x, y = contest
    dist = np.hypot(np.diff(x, axis=0), np.diff(y, axis=0))
    assert np.max(np.abs(dist - LINKS[:, None])) < 1e-12


def test_theta_increasing_and_nearest_root(contest):
    theta, _, _ = contest
    delta = np.diff(theta, axis=0)
    assert np.all(delta > 0)
    assert np.all(delta <= math.pi)  # far from the centre the root is in (0, pi]
    cols = np.arange(0, 301, 25)
    _check_nearest_roots(PITCH, LINKS, theta[:, cols], n_grid=401)


def test_head_arc_length_closed_form(contest):
    theta, _, _ = contest
    s = arc_length(PITCH, theta[0])
    s0 = float(arc_length(PITCH, np.array(THETA_START)))
    assert np.max(np.abs((s0 - s) - V * TIMES)) < 1e-11


def test_head_arc_length_quadrature(contest):
    # independent of the closed form: integrate |dp/dtheta| = b sqrt(1 + theta^2)
    theta, _, _ = contest
    b = PITCH / (2 * math.pi)
    for j in (1, 60, 137, 300):
        length, _ = quad(lambda q: b * math.sqrt(1 + q * q), theta[0, j], THETA_START, epsabs=1e-13)
        assert length == pytest.approx(V * TIMES[j], abs=1e-9)


def test_head_speed(contest):
    theta, _, _ = contest
    speeds = rigid_bench_speeds(PITCH, theta, V)
    np.testing.assert_allclose(speeds[0], V, rtol=0, atol=1e-12)
    fd = finite_difference_speeds(PITCH, LINKS, TIMES[::30], V, THETA_START)
    np.testing.assert_allclose(fd[0], V, rtol=0, atol=1e-7)


def test_rigid_matches_finite_differences(contest):
    theta, _, _ = contest
    speeds = rigid_bench_speeds(PITCH, theta, V)
    fd = finite_difference_speeds(PITCH, LINKS, TIMES, V, THETA_START)
    assert np.max(np.abs(speeds - fd)) < 1e-7


def test_rigid_bench_rule(contest):
    theta, x, y = contest
    speeds = rigid_bench_speeds(PITCH, theta, V)
    ex, ey = _tangent_unit(PITCH, theta)
    vx, vy = speeds * ex, speeds * ey
    lhs = (vx[:-1] - vx[1:]) * (x[:-1] - x[1:]) + (vy[:-1] - vy[1:]) * (y[:-1] - y[1:])
    assert np.max(np.abs(lhs)) < 1e-10
    assert np.all(speeds > 0)


def test_velocity_direction_matches_motion(contest):
    # the handles move towards decreasing theta: finite-difference displacement
    # is anti-parallel to dp/dtheta
    h = 1e-4
    t = np.array([10.0, 200.0])
    th_p = spiral_chain(PITCH, LINKS, t + h, V, THETA_START)
    th_m = spiral_chain(PITCH, LINKS, t - h, V, THETA_START)
    assert np.all(th_p < th_m)


# --------------------------------------------------------------------------- #
# random spirals (hypothesis)
# --------------------------------------------------------------------------- #
@settings(max_examples=40, deadline=None)
@given(
    pitch=st.floats(0.3, 2.0),
    turns=st.floats(4.0, 20.0),
    speed=st.floats(0.2, 3.0),
    links=st.lists(st.floats(0.3, 3.0), min_size=1, max_size=25),
    data=st.data(),
)
def test_random_spirals(pitch, turns, speed, links, data):
    b = pitch / (2 * math.pi)
    theta_start = 2 * math.pi * turns
    d = np.array(links)
    # keep the head at radius >= 2 * max link (well outside the centre)
    theta_min = 2 * d.max() / b
    if theta_min >= theta_start:
        theta_start = theta_min + 2 * math.pi
    s_gap = float(arc_length(pitch, np.array(theta_start)) - arc_length(pitch, np.array(theta_min)))
    t_max = s_gap / speed
    frac = np.array(data.draw(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=4)))
    times = frac * t_max

    theta = spiral_chain(pitch, d, times, speed, theta_start)
    assert theta.shape == (d.size + 1, times.size)
    s = arc_length(pitch, theta[0])
    s0 = float(arc_length(pitch, np.array(theta_start)))
    np.testing.assert_allclose(s0 - s, speed * times, rtol=1e-13, atol=1e-10)
    assert np.all(np.diff(theta, axis=0) <= math.pi)
    _check_nearest_roots(pitch, d, theta, n_grid=101)

    speeds = rigid_bench_speeds(pitch, theta, speed)
    np.testing.assert_allclose(speeds[0], speed, rtol=1e-13)
    x, y = spiral_points(pitch, theta)
    ex, ey = _tangent_unit(pitch, theta)
    vx, vy = speeds * ex, speeds * ey
    lhs = (vx[:-1] - vx[1:]) * (x[:-1] - x[1:]) + (vy[:-1] - vy[1:]) * (y[:-1] - y[1:])
    assert np.max(np.abs(lhs)) < 1e-10 * max(1.0, speed)


# --------------------------------------------------------------------------- #
# nearest root beyond pi (head close to the centre)
# --------------------------------------------------------------------------- #
def test_beyond_pi_root_is_nearest():
    b = PITCH / (2 * math.pi)
    theta0 = 0.5 / b  # head at radius 0.5 m
    d = np.r_[2.86, np.full(4, 1.65)]
    r1 = 0.5
    # D^2(pi) = (b pi)^2 + 4 r1 (r1 + b pi) < 2.86^2, so the first link needs Delta > pi
    assert (b * math.pi) ** 2 + 4 * r1 * (r1 + b * math.pi) < 2.86**2
    times = np.array([0.0, 0.05, 0.1])
    theta = spiral_chain(PITCH, d, times, V, theta0)
    assert np.all(theta[1] - theta[0] > math.pi)
    # dense scan (Cartesian) over the whole gap: distance strictly below d before the root
    _check_nearest_roots(PITCH, d, theta, n_grid=200_001)
    # a root beyond pi would be missed by a scheme confined to (0, pi]; check that no
    # point of the spiral with Delta in (0, pi] is at distance >= 2.86
    g = theta[0, 0] + np.linspace(0, math.pi, 10_001)[1:]
    gx, gy = spiral_points(PITCH, g)
    x, y = spiral_points(PITCH, theta)
    assert np.hypot(gx - x[0, 0], gy - y[0, 0]).max() < 2.86
    # rigid speeds still agree with finite differences (smaller h: large curvature)
    speeds = rigid_bench_speeds(PITCH, theta, V)
    fd = finite_difference_speeds(PITCH, d, times, V, theta0, h=1e-5)
    assert np.max(np.abs(speeds - fd)) < 1e-7


@settings(max_examples=25, deadline=None)
@given(
    radius=st.floats(0.05, 1.2),
    link=st.floats(2.0, 3.0),
    pitch=st.floats(0.3, 2.0),
)
def test_beyond_pi_random(radius, link, pitch):
    b = pitch / (2 * math.pi)
    theta0 = radius / b
    d = np.array([link])
    theta = spiral_chain(pitch, d, np.array([0.0]), 1.0, theta0)
    _check_nearest_roots(pitch, d, theta, n_grid=100_001)


# --------------------------------------------------------------------------- #
# input validation
# --------------------------------------------------------------------------- #
@pytest.mark.parametrize("pitch", [0.0, -0.55, math.nan, math.inf])
def test_bad_pitch(pitch):
    with pytest.raises(ValueError, match="pitch"):
        spiral_chain(pitch, LINKS, TIMES, V, THETA_START)
    with pytest.raises(ValueError, match="pitch"):
        spiral_points(pitch, np.array([1.0]))
    with pytest.raises(ValueError, match="pitch"):
        rigid_bench_speeds(pitch, np.array([[10.0], [11.0]]), V)
    with pytest.raises(ValueError, match="pitch"):
        finite_difference_speeds(pitch, LINKS, TIMES, V, THETA_START)


@pytest.mark.parametrize("speed", [0.0, -1.0, math.nan])
def test_bad_head_speed(speed):
    with pytest.raises(ValueError, match="head_speed"):
        spiral_chain(PITCH, LINKS, TIMES, speed, THETA_START)
    with pytest.raises(ValueError, match="head_speed"):
        rigid_bench_speeds(PITCH, np.array([[10.0], [11.0]]), speed)


def test_times_past_centre():
    s0 = float(arc_length(PITCH, np.array(THETA_START)))
    with pytest.raises(ValueError, match="times"):
        spiral_chain(PITCH, LINKS, np.array([0.0, s0 / V]), V, THETA_START)
    with pytest.raises(ValueError, match="times"):
        spiral_chain(PITCH, LINKS, np.array([0.0, 1e4]), V, THETA_START)
    with pytest.raises(ValueError, match="times"):
        spiral_chain(PITCH, LINKS, np.array([0.0, math.nan]), V, THETA_START)
    # just before the centre is still fine
    spiral_chain(PITCH, LINKS[:3], np.array([0.999 * s0 / V]), V, THETA_START)


@pytest.mark.parametrize("links", [np.array([2.86, -1.65]), np.array([0.0]), np.array([])])
def test_bad_link_lengths(links):
    with pytest.raises(ValueError, match="link_lengths"):
        spiral_chain(PITCH, links, TIMES, V, THETA_START)


@pytest.mark.parametrize("theta_start", [0.0, -1.0, math.inf])
def test_bad_theta_start(theta_start):
    with pytest.raises(ValueError, match="theta_start"):
        spiral_chain(PITCH, LINKS, TIMES, V, theta_start)


def test_bad_theta_and_h():
    with pytest.raises(ValueError, match="theta"):
        rigid_bench_speeds(PITCH, np.array([[10.0], [-1.0]]), V)
    with pytest.raises(ValueError, match="^h must"):
        finite_difference_speeds(PITCH, LINKS, TIMES, V, THETA_START, h=0.0)


# --------------------------------------------------------------------------- #
# fast paths of the solvers (the same results as the general paths)
# --------------------------------------------------------------------------- #
def test_mixed_regular_and_beyond_pi_times():
    """Times with the head far out and times with it near the centre, in one call.

    The Newton loop stops on the regular times alone when some are not; the others
    are solved by the scan beyond pi. Both kinds must give the nearest roots.
    """
    links = np.r_[2.86, np.full(9, 1.65)]
    s_start = float(arc_length(PITCH, THETA_START))
    times = np.array([0.0, 100.0, s_start - 1.0, s_start - 0.6, 200.0])
    theta = spiral_chain(PITCH, links, times, V, THETA_START)
    assert np.diff(theta[:2], axis=0).max() > math.pi  # some link is beyond pi
    _check_nearest_roots(PITCH, links, theta, 400)
    for j, t in enumerate(times):  # each time alone gives the same chain
        alone = spiral_chain(PITCH, links, np.array([t]), V, THETA_START)[:, 0]
        np.testing.assert_allclose(theta[:, j], alone, rtol=2e-15, atol=0)


def _calls():
    """Calls of different pitches, speeds, starts and sizes (one without times, one with
    times near the centre, where a link is beyond pi)."""
    rng = np.random.default_rng(7)
    calls = []
    for k in range(12):
        pitch, speed, start = 0.3 + 0.05 * k, 0.8 + 0.1 * (k % 4), 2 * math.pi * (14 + k % 5)
        s_start = float(arc_length(pitch, start))
        times = np.sort(rng.uniform(0.0, 0.9 * s_start / speed, int(rng.integers(1, 60))))
        calls.append((pitch, times, speed, start))
    calls.append((0.55, np.empty(0), 1.0, THETA_START))
    s_start = float(arc_length(PITCH, THETA_START))
    calls.append((PITCH, np.array([0.0, s_start - 1.0, s_start - 0.6]), V, THETA_START))
    return calls


def test_chains_of_several_calls_are_those_of_the_calls_one_by_one():
    """Bit for bit: each call's Newton iterations stop where they would on its own.

    (Concatenating the times of several calls into one call may change the last
    bit of some angles: the iterations then run until all the times converged.)
    """
    links = LINKS[:40]
    calls = _calls()
    pitches, times, speeds, starts = (list(column) for column in zip(*calls, strict=True))
    together = spiral_chains(pitches, links, times, speeds, starts)
    for (pitch, times, speed, start), theta in zip(calls, together, strict=True):
        np.testing.assert_array_equal(theta, spiral_chain(pitch, links, times, speed, start))


def test_states_of_several_calls_are_points_and_rigid_speeds_along_the_tangent():
    links = LINKS[:40]
    calls = _calls()
    pitches, times, speeds, starts = (list(column) for column in zip(*calls, strict=True))
    states = spiral_states(pitches, links, times, speeds, starts)
    for (pitch, times, speed, start), (x, y, vx, vy) in zip(calls, states, strict=True):
        theta = spiral_chain(pitch, links, times, speed, start)
        px, py = spiral_points(pitch, theta)
        np.testing.assert_array_equal(x, px)
        np.testing.assert_array_equal(y, py)
        rigid = rigid_bench_speeds(pitch, theta, speed) if times.size else np.empty_like(x)
        np.testing.assert_allclose(np.hypot(vx, vy), rigid, rtol=1e-14, atol=0)
        tx, ty = _tangent_unit(pitch, theta)  # unit tangent towards smaller theta
        along = (vx * tx + vy * ty) / np.maximum(np.hypot(vx, vy), 1e-300)
        np.testing.assert_allclose(np.abs(along), 1.0, rtol=0, atol=1e-12)
        assert np.all(along[0] > 0)  # the head moves towards the centre


def test_several_calls_need_one_entry_each():
    with pytest.raises(ValueError, match="one entry per call"):
        spiral_chains([PITCH, PITCH], LINKS, [TIMES], [V, V], [THETA_START, THETA_START])
    with pytest.raises(ValueError, match="pitch"):
        spiral_chains([PITCH, -1.0], LINKS, [TIMES, TIMES], [V, V], [THETA_START] * 2)


@pytest.fixture(scope="module")
def turnaround_curve():
    from solvers.independent import turnaround_reference as ref

    return ref, ref.construct_s_curve(1.7, 4.5, 2.0)


def test_turnaround_sample_fast_paths_match_masked_path(turnaround_curve):
    """Arrays on one spiral skip the piece masks; the values are those of the masked path."""
    ref, curve = turnaround_curve
    inward = np.linspace(0.0, 400.0, 37)
    outward = -curve.length - np.linspace(1e-3, 400.0, 37)
    arcs = -curve.length * np.linspace(0.0, 1.0, 11)[1:-1]
    mixed = np.concatenate([inward, arcs, outward])
    together = ref._sample(curve, mixed)
    for part, sl in ((inward, slice(0, 37)), (outward, slice(46, 83))):
        alone = ref._sample(curve, part)
        for a, b in zip(alone, together, strict=True):
            np.testing.assert_allclose(a, b[sl], rtol=0, atol=1e-12)
    tx, ty = together[2], together[3]
    np.testing.assert_allclose(np.hypot(tx, ty), 1.0, rtol=0, atol=1e-15)


def test_turnaround_motion_matches_chain_points_and_speeds(turnaround_curve):
    """motion() reuses the chain's own samples: the same as points/tangents of chain()."""
    ref, curve = turnaround_curve
    times = np.array([-1250.0, -100.0, -3.0, 0.0, 7.5, 100.0, 280.0])  # supported at 1.3 m/s
    x, y, vx, vy = ref.motion(curve, LINKS, 1.3)(times)
    u = ref.chain(curve, LINKS, times, 1.3)
    px, py = ref.points(curve, u)
    np.testing.assert_allclose(x, px, rtol=0, atol=1e-11)
    np.testing.assert_allclose(y, py, rtol=0, atol=1e-11)
    np.testing.assert_allclose(
        np.hypot(vx, vy), ref.rigid_bench_speeds(curve, u, 1.3), rtol=1e-13, atol=0
    )
    np.testing.assert_allclose(
        np.hypot(np.diff(x, axis=0), np.diff(y, axis=0)),
        np.broadcast_to(LINKS[:, None], (LINKS.size, times.size)),
        rtol=0,
        atol=1e-12,
    )


def test_spiral_angle_inverts_arc_length(turnaround_curve):
    ref, _ = turnaround_curve
    s = np.geomspace(1e-6, 1e5, 200)
    theta = ref.spiral_angle(1.7, s)
    np.testing.assert_allclose(arc_length(1.7, theta), s, rtol=4e-15, atol=0)


def test_spiral_angle_from_a_nearby_angle_is_the_same_root(turnaround_curve):
    """A start near the root (below, above, far below, at zero, unknown) gives the root of
    the usual start, to rounding."""
    ref, _ = turnaround_curve
    b = 1.7 / (2 * math.pi)
    s = np.geomspace(1e-3, 1e5, 200)
    root = ref._spiral_angle(b, s)
    starts = (root * (1 - 1e-6), root * (1 + 1e-3), root / 3, np.zeros(s.shape), 1e-300 + 0 * s)
    for near in (*starts, np.full(s.shape, np.nan)):
        theta = ref._spiral_angle(b, s, near)
        np.testing.assert_allclose(theta, root, rtol=4e-16, atol=0)
        np.testing.assert_allclose(arc_length(1.7, theta), s, rtol=4e-15, atol=0)


def test_spiral_angle_away_from_the_centre_starts_from_its_expansion(turnaround_curve):
    """Where sqrt(2 s / b) >= 2 everywhere the inversion ignores ``near`` (its start, the
    large-angle expansion, is two Newton steps from the root): any ``near``, the same root."""
    ref, _ = turnaround_curve
    b = 1.7 / (2 * math.pi)
    s = np.geomspace(2 * b * (1 + 1e-12), 1e5, 200)  # sqrt(2 s / b) > 2 past rounding
    root = ref._spiral_angle(b, s)
    for near in (np.zeros(s.shape), root * (1 + 1e-3), np.full(s.shape, np.nan)):
        np.testing.assert_array_equal(ref._spiral_angle(b, s, near), root)
    np.testing.assert_allclose(arc_length(1.7, root), s, rtol=4e-15, atol=0)


def test_chain_behind_a_head_angle_is_the_chain_of_its_time(contest):
    """Started from the head's polar angles, the chain is the one of the times, bit for bit.

    Started from a later handle it agrees to an ulp: the handle's angle is the
    rounded one, without the low part of the compensated sum.
    """
    theta = contest[0]
    np.testing.assert_array_equal(chain_behind(PITCH, LINKS, theta[0]), theta)
    behind = chain_behind(PITCH, LINKS[5:], theta[5])
    np.testing.assert_allclose(behind, theta[5:], rtol=2.3e-16, atol=0)


@pytest.mark.parametrize("head", [np.array([0.0, 3.0]), np.array([np.nan]), np.ones((2, 2))])
def test_chain_behind_refuses_bad_head_angles(head):
    with pytest.raises(ValueError, match="head_theta"):
        chain_behind(PITCH, LINKS, head)


@pytest.mark.parametrize("join_columns", [None, 4])
def test_turnaround_chain_on_the_in_spiral_is_the_sphere_traced_one(
    turnaround_curve, monkeypatch, join_columns
):
    """Behind a handle on the in-spiral the chain is solved in polar angles (Task 1's step).

    The handle-by-handle sphere tracing in arc length, the other method of the
    module, gives the same handles to its Newton tolerance (measured: 1.1e-12 m).
    With 41 times (fewer than ``_JOIN_COLUMNS``) every column leaves the tracing
    at the handle where the last of them reaches the in-spiral; with
    ``_JOIN_COLUMNS = 4`` they leave it at many different handles.
    """
    ref, curve = turnaround_curve
    times = np.linspace(-100.0, 100.0, 41)
    if join_columns is not None:
        monkeypatch.setattr(ref, "_JOIN_COLUMNS", join_columns)
    joins = []
    join = ref._InSpiralTail.join
    monkeypatch.setattr(
        ref._InSpiralTail, "join", lambda tail, k, *args: joins.append(k) or join(tail, k, *args)
    )
    fast = ref.chain_with_rates(curve, LINKS, times, 1.0)
    assert len(joins) == 1 if join_columns is None else len(joins) > 10
    traced = _sphere_traced(ref, curve, times)
    for a, b in zip(fast, traced, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-11)


def test_a_root_on_the_handles_own_arc_is_the_circles(turnaround_curve):
    """Where the nearest root is on the front handle's arc it is read off the circle; the
    sphere tracing and Newton's method find the same root to 1e-12 m, and beyond the arc's
    end (or for a link longer than the arc's diameter) the circle gives none."""
    ref, curve = turnaround_curve
    u = -curve.length * np.linspace(0.0, 1.0, 201)[1:-1]
    for d in (1.65, 2.86):
        px, py, _, _ = ref._sample(curve, u)
        circle = ref._same_arc_root(curve, u, d)
        traced, _ = ref._traced_root(curve, u, d, px, py, ref._MAX_TRACE)
        on = np.isfinite(circle)
        assert 50 < on.sum() < u.size  # on both arcs, and not where the root is past an end
        np.testing.assert_allclose(circle[on], traced[on], rtol=0, atol=1e-12)
        # NaN exactly where the traced root is not on the front handle's arc
        first = (u >= -curve.length1) & (traced <= 0.0)
        second = (u < -curve.length1) & (traced <= -curve.length1)
        np.testing.assert_array_equal(on, first | second)
    assert np.isnan(ref._same_arc_root(curve, u, 2 * curve.r1 + 0.1)).all()
    # Longer than arc 2's diameter, shorter than arc 1's: arc 1's roots only
    d = 2 * curve.r2 + 0.1
    circle = ref._same_arc_root(curve, u, d)
    assert np.isnan(circle[u < -curve.length1]).all() and np.isfinite(circle).any()
    on = np.isfinite(circle)
    px, py, _, _ = ref._sample(curve, u[on])
    traced, _ = ref._traced_root(curve, u[on], d, px, py, ref._MAX_TRACE)
    np.testing.assert_allclose(circle[on], traced, rtol=0, atol=1e-12)


def test_a_chain_of_no_time_is_empty(turnaround_curve):
    ref, curve = turnaround_curve
    u, x, y, rate = ref.chain_with_rates(curve, LINKS[:3], np.empty(0), 1.0)
    assert u.shape == x.shape == y.shape == rate.shape == (4, 0)
    w, sample = ref._next_handle(curve, np.empty(0), 1.65, np.empty(0), np.empty(0))
    assert w.shape == (0,) and all(part.shape == (0,) for part in sample)


def _sphere_traced(ref, curve, times):
    """u, x, y and rates with every handle found by ``_next_handle`` (no in-spiral tail)."""
    u = np.empty((LINKS.size + 1, times.size))
    u[0] = -times
    front = ref._sample(curve, u[0])
    rows = [front]
    for k, d in enumerate(LINKS):
        u[k + 1], front = ref._next_handle(curve, u[k], float(d), front[0], front[1])
        rows.append(front)
    sample = tuple(np.stack(part) for part in zip(*rows, strict=True))
    return u, sample[0], sample[1], ref._rigid_bench_rates(curve, u, 1.0, sample)


def test_bisection_finds_the_root_to_the_last_bit():
    """sqrt(2) as the root of x^2 - 2: the bracket ends next to it (numpy's sqrt is exact)."""
    from solvers.independent.bisection import bisect_root

    root = bisect_root(lambda x: x * x - 2.0, 0.0, 2.0)
    assert abs(root - math.sqrt(2.0)) <= math.ulp(math.sqrt(2.0))
    assert bisect_root(lambda x: 2.0 - x * x, 0.0, 2.0) == pytest.approx(math.sqrt(2.0), abs=4e-16)
    assert bisect_root(lambda x: x - 1.0, 1.0, 3.0) == 1.0  # a zero at an end
    coarse = bisect_root(lambda x: x - 0.3, 0.0, 1.0, xtol=1e-3)
    assert abs(coarse - 0.3) <= 1e-3
    assert bisect_root(lambda x: x - 1e300, -1e308, 1e308) == pytest.approx(1e300, rel=1e-15)
    with pytest.raises(ValueError, match="NaN at"):  # not taken for a sign
        bisect_root(lambda x: math.nan if 0.4 < x < 0.6 else x - 0.5, 0.0, 1.0)


@pytest.mark.parametrize(
    ("lo", "hi", "xtol", "match"),
    [
        (1.0, 0.0, 0.0, "lo < hi"),
        (0.0, math.inf, 0.0, "finite"),
        (0.0, 1.0, -1.0, "xtol"),
        (2.0, 3.0, 0.0, "change sign"),
    ],
)
def test_bisection_refuses_a_bad_bracket(lo, hi, xtol, match):
    from solvers.independent.bisection import bisect_root

    with pytest.raises(ValueError, match=match):
        bisect_root(lambda x: x - 1.0, lo, hi, xtol)


def test_states_of_the_first_handles_are_the_whole_chains_rows():
    """spiral_states(handles=m): the first m rows of the whole chain, bit for bit."""
    whole = spiral_states([PITCH], LINKS, [TIMES], [V], [THETA_START])[0]
    front = spiral_states([PITCH], LINKS, [TIMES], [V], [THETA_START], handles=10)[0]
    for full, part in zip(whole, front, strict=True):
        assert part.shape == (10, TIMES.size)
        np.testing.assert_array_equal(part, full[:10])
    for bad in (1, LINKS.size + 2, 2.5):
        with pytest.raises(ValueError, match="handles must be an integer"):
            spiral_states([PITCH], LINKS, [TIMES], [V], [THETA_START], handles=bad)
