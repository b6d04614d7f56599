"""The one-NLP trajectory against the independent handle-by-handle solver."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from formulation.dragon import Dragon
from formulation.paths import ArchimedeanSpiral
from solvers.independent import reference
from solvers.numerics.ipopt import IpoptSettings, SolveError
from solvers.numerics.path_eval import PathEvaluator
from solvers.numerics.roots import WrongRootError, check_nearest_roots
from solvers.numerics.trajectory import TrajectorySolver
from solvers.tasks.coiling import coiling_trajectory, reachable_time

DRAGON = Dragon()
POSITION_TOL = 1e-9  # m
SPEED_TOL = 1e-9  # m/s
RESIDUAL_TOL = 1e-10  # m


@pytest.fixture(scope="module")
def contest():
    return coiling_trajectory(np.arange(301.0))


def reference_motion(pitch, start_turn, head_speed, times):
    theta = reference.spiral_chain(
        pitch, np.asarray(DRAGON.link_lengths), times, head_speed, 2 * math.pi * start_turn
    )
    x, y = reference.spiral_points(pitch, theta)
    return theta, x, y, reference.rigid_bench_speeds(pitch, theta, head_speed)


def test_contest_case_agrees_with_independent_solver(contest):
    _, x, y, speed = reference_motion(0.55, 16, 1.0, contest.times)
    assert contest.x.shape == (224, 301)
    assert np.max(np.hypot(contest.x - x, contest.y - y)) <= POSITION_TOL
    assert np.max(np.abs(contest.speed - speed)) <= SPEED_TOL


def test_head_at_time_zero_by_hand(contest):
    # Polar angle 32 pi on a spiral of pitch 0.55 m: radius 16 x 0.55 = 8.8 m, on the +x axis.
    assert contest.x[0, 0] == pytest.approx(8.8, abs=1e-12)
    assert contest.y[0, 0] == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(contest.speed[0], 1.0, atol=1e-12, rtol=0)


def test_every_handle_lies_on_the_spiral(contest):
    b = 0.55 / (2 * math.pi)
    radius = np.hypot(contest.x, contest.y)
    angle = np.arctan2(contest.y, contest.x)
    assert np.max(np.abs(radius - b * contest.u)) <= 1e-12
    wrapped = np.angle(np.exp(1j * (angle - contest.u)))
    assert np.max(np.abs(wrapped)) <= 1e-12


def test_residuals_are_tight(contest):
    link = np.hypot(np.diff(contest.x, axis=0), np.diff(contest.y, axis=0))
    assert np.max(np.abs(link - DRAGON.link_lengths[:, None])) <= RESIDUAL_TOL
    s = reference.arc_length(0.55, contest.u[0])
    assert np.max(np.abs(s - (reference.arc_length(0.55, 32 * math.pi) - contest.times))) <= 1e-10
    assert contest.link_residual <= RESIDUAL_TOL
    assert contest.head_residual <= RESIDUAL_TOL


def test_handles_trail_behind_the_head(contest):
    assert np.all(np.diff(contest.u, axis=0) > 0)
    assert np.all(np.diff(contest.u[0]) < 0)  # the head coils in: its angle decreases


def test_speeds_three_ways(contest):
    """Implicit-function speeds vs the rigid-bench rule vs finite differences of the NLP."""
    theta, _, _, rigid = reference_motion(0.55, 16, 1.0, contest.times)
    assert np.max(np.abs(contest.speed - rigid)) <= SPEED_TOL
    h = 1e-3
    times = np.array([60.0, 180.0, 300.0])
    ahead = coiling_trajectory(times + h)
    behind = coiling_trajectory(times - h)
    fd = np.hypot(ahead.x - behind.x, ahead.y - behind.y) / (2 * h)
    # Truncation error of a central difference: h^2 / 6 |p'''|, and |p'''| <= v^3 / r^2 < 1
    # m/s^3 for r > 1 m; rounding adds ~1e-13 / h.
    assert np.max(np.abs(fd - contest.speed[:, times.astype(int)])) <= h**2


def test_rigid_bench_rule_on_the_nlp_velocities(contest):
    ex, ey = np.diff(contest.x, axis=0), np.diff(contest.y, axis=0)
    along = (np.diff(contest.vx, axis=0) * ex + np.diff(contest.vy, axis=0) * ey) / np.hypot(ex, ey)
    assert np.max(np.abs(along)) <= SPEED_TOL


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    pitch=st.floats(0.3, 2.0),
    start_radius=st.floats(8.0, 25.0),
    head_speed=st.floats(0.5, 2.0),
)
def test_random_pitch_and_start_agree_with_independent_solver(pitch, start_radius, head_speed):
    start_turn = start_radius / pitch
    latest = reachable_time(DRAGON, pitch, start_turn, head_speed)
    times = np.linspace(0.0, 0.9 * latest, 21)
    motion = coiling_trajectory(times, pitch, start_turn, head_speed)
    _, x, y, speed = reference_motion(pitch, start_turn, head_speed, times)
    assert np.max(np.hypot(motion.x - x, motion.y - y)) <= POSITION_TOL
    assert np.max(np.abs(motion.speed - speed)) <= SPEED_TOL
    assert motion.link_residual <= RESIDUAL_TOL


def test_far_root_is_detected():
    spiral = ArchimedeanSpiral(0.55)
    evaluator = PathEvaluator(spiral, spiral.params)
    good = coiling_trajectory(np.array([0.0])).u
    # Everything behind the head one turn further out: link 0 now spans more than a turn.
    bad = good.copy()
    bad[1:] += 2 * math.pi
    with pytest.raises(WrongRootError, match="handle 1"):
        check_nearest_roots(evaluator, DRAGON, bad, np.array([0.0]))


def test_far_root_of_the_link_equation_is_detected():
    """A genuine second root of link 0 (same length, one turn further) is rejected."""
    spiral = ArchimedeanSpiral(0.55)
    evaluator = PathEvaluator(spiral, spiral.params)
    b = spiral.b
    head = 32 * math.pi
    d = DRAGON.link_lengths[0]

    def distance(phi):
        return math.hypot(b * phi * math.cos(phi) - b * head, b * phi * math.sin(phi))

    lo, hi = head + 1.5 * math.pi, head + 2.5 * math.pi  # distance < d at 2 pi, > d at 2.5 pi
    assert distance(head + 2 * math.pi) < d < distance(hi)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if distance(mid) < d else (lo, mid)
    u = np.array([[head], [0.5 * (lo + hi)]])
    assert abs(distance(u[1, 0]) - d) < 1e-9
    two = Dragon(n_benches=1 + 1, head_length=DRAGON.head_length)
    with pytest.raises(WrongRootError):
        check_nearest_roots(evaluator, two, np.vstack([u, u[-1:] + 0.3]), np.array([0.0]))


def test_solver_failure_raises_with_status():
    solver = TrajectorySolver(
        ArchimedeanSpiral(0.55), DRAGON, 3, IpoptSettings(quasi_newton=True, max_iter=0)
    )
    with pytest.raises(SolveError) as caught:
        solver.solve(np.array([0.0, 1.0, 2.0]), 1.0, 32 * math.pi)
    assert caught.value.status == "Maximum_Iterations_Exceeded"
    assert "Maximum_Iterations_Exceeded" in str(caught.value)


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"pitch": 0.0}, "pitch"),
        ({"pitch": -0.55}, "pitch"),
        ({"pitch": math.nan}, "pitch"),
        ({"pitch": math.inf}, "pitch"),
        ({"head_speed": 0.0}, "head_speed"),
        ({"head_speed": -1.0}, "head_speed"),
        ({"start_turn": 1.0}, "start_turn"),
        ({"start_turn": -3.0}, "start_turn"),
    ],
)
def test_bad_input_names_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        coiling_trajectory(np.arange(3.0), **kwargs)


def test_time_past_the_centre_is_refused():
    latest = reachable_time(DRAGON, 0.55, 16, 1.0)
    # The head reaches the centre after s(32 pi) ~ 442 m; the model stops a little earlier.
    assert 400 < latest < reference.arc_length(0.55, 32 * math.pi)
    with pytest.raises(ValueError, match=r"times must be <= 432\.\d+ s"):
        coiling_trajectory(np.array([0.0, 500.0]))
