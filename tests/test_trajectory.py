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


def _far_root_cases():
    """(dragon, u) pairs that the nearest-root check must reject (see the tests above)."""
    spiral = ArchimedeanSpiral(0.55)
    good = coiling_trajectory(np.array([0.0, 7.0])).u
    shifted = good.copy()
    shifted[1:] += 2 * math.pi
    late = good.copy()
    late[150:] += 2 * math.pi  # a wrong root deep in the chain, in both columns
    return spiral, [(DRAGON, shifted, "handle 1 "), (DRAGON, late, "handle 150 ")]


def test_check_with_known_points_decides_as_without():
    """Handing the handles' points to the check changes none of its verdicts or messages."""
    spiral, cases = _far_root_cases()
    evaluator = PathEvaluator(spiral, spiral.params)
    for dragon, u, handle in cases:
        points = evaluator.points(u)
        with pytest.raises(WrongRootError, match=handle) as plain:
            check_nearest_roots(evaluator, dragon, u, np.array([0.0, 7.0]))
        with pytest.raises(WrongRootError, match=handle) as known:
            check_nearest_roots(evaluator, dragon, u, np.array([0.0, 7.0]), points=points)
        assert str(plain.value) == str(known.value)
    good = coiling_trajectory(np.array([0.0, 7.0])).u
    check_nearest_roots(
        evaluator, DRAGON, good, np.array([0.0, 7.0]), points=evaluator.points(good)
    )


def test_check_evaluates_the_last_sample_where_it_is_not_the_next_handle():
    """Where u_k + (u_{k+1} - u_k) does not round to u_{k+1}, the given point is not used.

    On the turnaround path u crosses zero; -0.75 + fl(0.25 + 2^-54 + 0.75) = 0.25, not
    0.25 + 2^-54, so the last sample of link 0 is not handle 1 and must be evaluated.
    """
    from formulation.turnaround import s_curve
    from solvers.numerics.roots import SAMPLES_PER_LINK, _samples_with_known_end
    from solvers.tasks.turnaround import TurnaroundPath

    geometry = s_curve(1.7, 4.5, 2.0)
    evaluator = PathEvaluator(TurnaroundPath(geometry), geometry.path_params())
    three = Dragon(n_benches=2, head_length=DRAGON.head_length)
    u = np.array([[-0.75], [0.25 + 2.0**-54], [1.2]])
    step = np.diff(u, axis=0)
    assert u[0, 0] + step[0, 0] != u[1, 0] and u[1, 0] + step[1, 0] == u[2, 0]
    x, y = evaluator.points(u)
    check_nearest_roots(evaluator, three, u, np.array([0.0]))
    check_nearest_roots(evaluator, three, u, np.array([0.0]), points=(x, y))
    fractions = np.arange(1, SAMPLES_PER_LINK + 1) / SAMPLES_PER_LINK
    inner = u[:-1, None, :] + fractions[None, :, None] * step[:, None, :]
    ahead_x, ahead_y = _samples_with_known_end(evaluator, inner, u, (x + np.nan, y + np.nan))
    expected_x, expected_y = evaluator.points(inner)
    # Link 0's last sample is evaluated (not the given NaN), link 1's is taken as given.
    assert np.array_equal(ahead_x[0], expected_x[0]) and np.array_equal(ahead_y[0], expected_y[0])
    assert np.isnan(ahead_x[1, -1]).all() and np.isnan(ahead_y[1, -1]).all()
    assert np.array_equal(ahead_x[1, :-1], expected_x[1, :-1])


@pytest.mark.parametrize("size", [1, 4095, 4096, 4097, 3 * 4096 + 5])
def test_chunked_path_evaluation_is_bitwise_the_scalar_function(size):
    """The fixed-size chunks give what the scalar function gives, for every column."""
    from formulation.paths import path_function
    from solvers.numerics.path_eval import CHUNK

    assert CHUNK == 4096
    spiral = ArchimedeanSpiral(0.55)
    evaluator = PathEvaluator(spiral, spiral.params)
    u = np.random.default_rng(size).uniform(0.0, 300.0, size)
    sample = evaluator(u.reshape(1, -1))
    assert sample.x.shape == (1, size)
    full = path_function(spiral)
    picks = np.unique(np.r_[0, size - 1, np.random.default_rng(1).integers(0, size, 20)])
    for j in picks:
        expected = [float(v) for v in full(u[j], spiral.params)]
        got = [float(getattr(sample, f)[0, j]) for f in ("x", "y", "dx_du", "dy_du", "s", "ds_du")]
        assert got == expected
    x, y = evaluator.points(u)
    assert np.array_equal(x, sample.x[0]) and np.array_equal(y, sample.y[0])


def test_cached_guess_map_equals_chain_guess():
    from solvers.numerics.initial_guess import chain_guess, head_parameters

    spiral = ArchimedeanSpiral(0.55)
    solver = TrajectorySolver(spiral, DRAGON, 3)
    evaluator = PathEvaluator(spiral, spiral.params)
    head = head_parameters(evaluator, np.array([400.0, 390.0, 380.0]), 32 * math.pi)
    mapped = solver._mapped_guess()
    assert solver._mapped_guess() is mapped  # built once
    got = np.asarray(mapped(head.reshape(1, -1), spiral.params), float)
    assert np.array_equal(got, chain_guess(solver.guess, head, spiral.params))


def test_sparse_fallback_gives_the_forward_substitution_rates():
    """The general sparse solve (for a Jacobian that is not the chain's) agrees with the
    bidiagonal forward substitution on the same system."""
    from solvers.numerics.trajectory import _forward_substitution, _sparse_solve

    small = Dragon(n_benches=12)
    times = np.array([0.0, 20.0, 40.0])
    solver = TrajectorySolver(ArchimedeanSpiral(0.55), small, times.size)
    moving = solver.solve(times, 1.0, 32 * math.pi)
    q = solver.model.layout.pack(solver.path.params, 1.0, 32 * math.pi)
    dg_du, dg_dt = solver.model.sensitivity(moving.u, times.reshape(1, -1), q)
    rows, cols = solver._sensitivity_pattern()
    values, rhs = np.asarray(dg_du.nonzeros()), -np.asarray(dg_dt, float)
    n = small.n_handles
    general = solver.model.unpack(_sparse_solve(rows + n * (cols // n), cols, values, rhs))
    chain = _forward_substitution(rows, cols % n, cols // n, values, rhs)
    np.testing.assert_allclose(general, chain, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(chain, moving.du_dt, rtol=0, atol=0)


def test_threaded_slices_give_the_serial_numbers_bit_for_bit():
    """Slices evaluated on two threads: the answer does not change at all."""
    from solvers.numerics.trajectory import THREADED_SLICES, THREADS, threads_for

    small = Dragon(n_benches=12)
    times = np.linspace(0.0, 60.0, 70)
    threaded = TrajectorySolver(ArchimedeanSpiral(0.55), small, times.size, threads=2)
    serial = TrajectorySolver(ArchimedeanSpiral(0.55), small, times.size)
    assert (threaded.threads, serial.threads) == (2, 1)
    a, b = (s.solve(times, 1.0, 32 * math.pi) for s in (threaded, serial))
    for field in ("u", "du_dt", "x", "y", "vx", "vy"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    assert threads_for(THREADED_SLICES - 1) == 1 and threads_for(THREADED_SLICES) == THREADS


@pytest.mark.parametrize("n_times", [1, 5])
@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("kind", ["spiral", "turnaround"])
def test_the_assembled_jacobian_is_casadis_of_the_mapped_nlp(kind, threads, n_times):
    """The slices' Jacobians put on the diagonal, or CasADi's derivative of the whole mapped
    NLP: the same sparsity and, at random points, the same values bit for bit.

    The shape constants come with p and differ from the built path's own.
    """
    import casadi as ca

    from formulation.trajectory import trajectory_nlp
    from formulation.turnaround import TurnaroundPath, s_curve

    if kind == "spiral":
        path, shape = ArchimedeanSpiral(0.55), ArchimedeanSpiral(0.7).params
    else:
        path = TurnaroundPath(s_curve(1.7, 4.5, 2.0))
        shape = s_curve(1.5, 4.0, 1.3).path_params()
    small = Dragon(n_benches=6)
    model = trajectory_nlp(path, small, n_times, threads)
    mine = model.derivatives()["jac_g"]
    casadis = ca.nlpsol("whole", "ipopt", model.nlp, {"print_time": False}).get_function(
        "nlp_jac_g"
    )
    assert mine.sparsity_out(1) == casadis.sparsity_out(1)
    assert mine.sparsity_out(1).nnz() == n_times * (2 * small.n_handles - 1)  # bidiagonal
    rng = np.random.default_rng(5)
    for _ in range(3):
        u = rng.uniform(-3.0, 40.0, model.n_handles * n_times)
        p = model.parameters(rng.uniform(0, 10, n_times), shape, 1.0, 30.0)
        for want, got in zip(casadis(u, p), mine(u, p), strict=True):
            want, got = np.asarray(ca.densify(want)), np.asarray(ca.densify(got))
            assert np.abs(want).max() > 0.1
            np.testing.assert_array_equal(got, want)


def test_ctrl_c_while_ipopt_iterates_is_an_interrupt_not_a_failure():
    """A real SIGINT in the middle of Ipopt's iterations raises KeyboardInterrupt.

    CasADi swallows the KeyboardInterrupt there and ends the solve with
    ``NonIpopt_Exception_Thrown``, which would otherwise read as a failed solve.
    """
    import os
    import signal
    import threading

    import casadi as ca

    from solvers.numerics.ipopt import IpoptProblem

    n = 3000
    x = ca.SX.sym("x", n)
    rosenbrock = ca.sum1((1 - x[:-1]) ** 2 + 100 * (x[1:] - x[:-1] ** 2) ** 2)
    nlp = {"x": x, "p": ca.SX.sym("p", 0), "f": rosenbrock, "g": ca.SX(0, 1)}
    problem = IpoptProblem(nlp, IpoptSettings(tol=1e-14, max_iter=100_000), "slow")
    before = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a plain Python process
    timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT))
    try:
        timer.start()
        with pytest.raises(KeyboardInterrupt, match="slow: interrupted"):
            problem.solve(np.full(n, -1.2), np.zeros(0))  # minutes to max_iter otherwise
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, before)
