"""Task 4: the S-curve, the composite path and the turnaround motion, cross-checked.

The closed-form construction (``formulation.turnaround``) is checked against
the geometry it promises (tangency, radii, disc) and against the independent
numerical construction of ``solvers.independent.turnaround_reference``; the one-NLP motion
against that module's handle-by-handle solver, rigid-bench speeds and finite
differences.
"""

from __future__ import annotations

import json
import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from experiments.q4_turnaround import run
from formulation.dragon import Dragon
from formulation.paths import path_function
from formulation.turnaround import (
    MIN_ENTRY_THETA,
    SPIRAL_SERIES_ORDER,
    TurnaroundPath,
    s_curve,
    s_curve_length,
    spiral_polar_angle,
)
from solvers.independent import turnaround_reference as ref
from solvers.numerics.path_eval import PathEvaluator
from solvers.scenario import TurnaroundScenario
from solvers.tasks.turnaround import reference_curve, supported_times, turnaround_trajectory

DRAGON = Dragon()
LINKS = np.asarray(DRAGON.link_lengths)
TIMES = np.arange(-100.0, 101.0)
PITCH, RADIUS, RATIO = 1.7, 4.5, 2.0
POSITION_TOL = 1e-9  # m
SPEED_TOL = 1e-9  # m/s

geometries = st.tuples(
    st.floats(0.2, 5.0),  # pitch (m)
    st.floats(1.0, 20.0),  # disc radius (m)
    st.floats(0.05, 20.0),  # ratio r1 / r2
)


@pytest.fixture(scope="module")
def contest():
    return turnaround_trajectory(TIMES)


@pytest.fixture(scope="module")
def reference_motion():
    curve = reference_curve(s_curve(PITCH, RADIUS, RATIO))
    u = ref.chain(curve, LINKS, TIMES, 1.0)
    x, y = ref.points(curve, u)
    return curve, u, x, y, ref.rigid_bench_speeds(curve, u, 1.0)


def _direction(angle: float, turn: float) -> np.ndarray:
    """Direction of travel on an arc at polar angle ``angle`` (from its centre)."""
    sense = math.copysign(1.0, turn)
    return sense * np.array([-math.sin(angle), math.cos(angle)])


def _spiral_motion(pitch: float, theta: float) -> np.ndarray:
    """Unit direction of travel on the in-spiral (decreasing theta), by hand."""
    b = pitch / (2 * math.pi)
    tangent = b * np.array(
        [math.cos(theta) - theta * math.sin(theta), math.sin(theta) + theta * math.cos(theta)]
    )
    return -tangent / np.linalg.norm(tangent)


# --- the S-curve ---------------------------------------------------------------------------


def test_contest_s_curve_by_hand():
    """theta_E = 2 pi R / p, r1 + r2 = R sqrt(1 + theta^2) / theta, each arc turns 2 atan theta."""
    g = s_curve(PITCH, RADIUS, RATIO)
    theta = 2 * math.pi * RADIUS / PITCH
    total = RADIUS * math.hypot(1, theta) / theta
    assert g.entry_theta == pytest.approx(theta, rel=1e-15)
    assert g.arc2.radius == pytest.approx(total / 3, rel=1e-14)
    assert g.arc1.radius == pytest.approx(2 * total / 3, rel=1e-14)
    assert g.arc1.turn == pytest.approx(-2 * math.atan(theta), rel=1e-15)
    assert g.arc2.turn == pytest.approx(2 * math.atan(theta), rel=1e-15)
    assert g.length == pytest.approx(13.621245, abs=5e-7)
    # The tangent point divides the chord from entry to exit 2 : 1, so J = -P / 3.
    assert np.allclose(g.tangent_point, -np.asarray(g.entry) / 3, atol=1e-15, rtol=0)


@settings(max_examples=60, deadline=None)
@given(geometries)
def test_construction_is_tangent_everywhere(geometry):
    pitch, radius, ratio = geometry
    g = s_curve(pitch, radius, ratio)
    a1, a2 = g.arc1, g.arc2
    assert a1.radius / a2.radius == pytest.approx(ratio, rel=1e-13)
    c1, c2 = np.asarray(a1.centre), np.asarray(a2.centre)
    assert np.linalg.norm(c1 - c2) == pytest.approx(a1.radius + a2.radius, rel=1e-13)
    scale = 1e-13 * radius
    # Entry and exit on the disc boundary, the exit the entry's point reflection.
    assert math.hypot(*g.entry) == pytest.approx(radius, rel=1e-14)
    assert np.allclose(g.exit, -np.asarray(g.entry), atol=0)
    # The arcs join the points in order: entry -> tangent point -> exit.
    assert np.allclose(a1.point(0), g.entry, atol=scale, rtol=0)
    assert np.allclose(a1.point(1), g.tangent_point, atol=scale, rtol=0)
    assert np.allclose(a2.point(0), g.tangent_point, atol=scale, rtol=0)
    assert np.allclose(a2.point(1), g.exit, atol=scale, rtol=0)
    # Tangency: arc 1 leaves in the in-spiral's direction, arc 2 ends in the out-spiral's
    # (the out-spiral -p(theta), travelled with growing theta, has direction -p'(theta)), and
    # the arcs share their direction at the tangent point.
    motion = _spiral_motion(pitch, g.entry_theta)
    assert np.allclose(_direction(a1.start_angle, a1.turn), motion, atol=1e-13, rtol=0)
    assert np.allclose(_direction(a2.start_angle + a2.turn, a2.turn), motion, atol=1e-13, rtol=0)
    end1 = _direction(a1.start_angle + a1.turn, a1.turn)
    assert np.allclose(end1, _direction(a2.start_angle, a2.turn), atol=1e-13, rtol=0)
    assert a1.turn < 0 < a2.turn  # clockwise like the in-spiral, then counter-clockwise


@settings(max_examples=60, deadline=None)
@given(geometries)
def test_length_formula_matches_both_constructions(geometry):
    pitch, radius, ratio = geometry
    g = s_curve(pitch, radius, ratio)
    formula = s_curve_length(pitch, radius)
    assert g.length == pytest.approx(formula, rel=1e-13)
    independent = ref.construct_s_curve(pitch, radius, ratio)
    assert independent.length == pytest.approx(formula, rel=1e-12)
    assert independent.r2 == pytest.approx(g.arc2.radius, rel=1e-12)
    assert np.allclose(independent.tangent_point, g.tangent_point, atol=1e-12 * radius, rtol=0)


@settings(max_examples=30, deadline=None)
@given(geometries, st.floats(0.05, 20.0))
def test_the_length_does_not_depend_on_the_ratio(geometry, other_ratio):
    pitch, radius, ratio = geometry
    one = ref.construct_s_curve(pitch, radius, ratio)
    other = ref.construct_s_curve(pitch, radius, other_ratio)
    assert one.length == pytest.approx(other.length, rel=1e-12)


@settings(max_examples=30, deadline=None)
@given(geometries)
def test_the_s_curve_stays_in_the_disc(geometry):
    g = s_curve(*geometry)
    fractions = np.linspace(0, 1, 501)
    for arc in (g.arc1, g.arc2):
        radius = [math.hypot(*arc.point(f)) for f in fractions]
        assert max(radius) <= g.radius * (1 + 1e-13)


def test_entry_further_in_gives_a_shorter_curve():
    b = PITCH / (2 * math.pi)
    thetas = np.linspace(4.0, RADIUS / b, 7)
    lengths = [s_curve(PITCH, RADIUS, RATIO, entry_theta=t).length for t in thetas]
    assert np.all(np.diff(lengths) > 0)
    inner = s_curve(PITCH, RADIUS, RATIO, entry_theta=thetas[0])
    assert math.hypot(*inner.entry) == pytest.approx(b * thetas[0], rel=1e-14)
    assert np.allclose(inner.exit, -np.asarray(inner.entry), atol=0)


# --- the composite path --------------------------------------------------------------------


@pytest.mark.parametrize(
    ("pitch", "radius", "ratio"), [(1.7, 4.5, 2.0), (0.55, 4.5, 0.5), (3.0, 6.0, 7.0)]
)
def test_joints_are_continuous_in_position_and_tangent(pitch, radius, ratio):
    g = s_curve(pitch, radius, ratio)
    path = TurnaroundPath(g)
    along = path_function(path)
    for joint in g.joints:
        before = np.array([float(v) for v in along(joint - 1e-13, path.params)[:4]])
        after = np.array([float(v) for v in along(joint + 1e-13, path.params)[:4]])
        assert np.max(np.abs(before - after)) <= 1e-12, joint
        at = np.array([float(v) for v in along(joint, path.params)[:4]])
        assert np.max(np.abs(at - after)) <= 1e-12, joint  # no half derivative at the joint
        assert math.hypot(at[2], at[3]) == pytest.approx(1.0, abs=1e-13)


def test_path_agrees_with_the_independent_one_and_is_unit_speed():
    g = s_curve(PITCH, RADIUS, RATIO)
    path = TurnaroundPath(g)
    evaluator = PathEvaluator(path, path.params)
    curve = reference_curve(g)
    u = np.concatenate([np.linspace(-600.0, 600.0, 20001), np.array(g.joints)])
    sample = evaluator(u)
    x, y = ref.points(curve, u)
    tx, ty = ref.tangents(curve, u)
    assert np.max(np.hypot(sample.x - x, sample.y - y)) <= 1e-12
    assert np.max(np.hypot(sample.dx_du - tx, sample.dy_du - ty)) <= 1e-12
    assert np.max(np.abs(np.hypot(sample.dx_du, sample.dy_du) - 1.0)) <= 1e-13
    assert np.array_equal(sample.s, u)


def test_a_sample_on_one_piece_is_the_mixed_samples_entries(monkeypatch):
    """The reference samples a call on one piece without masks (the chain's usual call):
    bit for bit the entries of one call over all four pieces, and on the NLP's path."""
    g = s_curve(PITCH, RADIUS, RATIO)
    curve = reference_curve(g)
    evaluator = PathEvaluator(TurnaroundPath(g), TurnaroundPath(g).params)
    entry, tangent_point, exit_ = 0.0, -curve.length1, -curve.length
    pieces = [
        np.linspace(entry, 30.0, 41),
        np.linspace(tangent_point, entry, 41, endpoint=False),
        np.linspace(exit_, tangent_point, 41, endpoint=False),
        np.linspace(exit_ - 30.0, exit_, 41, endpoint=False),
    ]
    mixed = ref.tangents(curve, np.concatenate(pieces)), ref.points(curve, np.concatenate(pieces))
    # A call reaching a joint from below is on two pieces: split, as the mixed call splits it
    for u in (np.array([-1.0, entry]), np.array([tangent_point - 1.0, tangent_point])):
        together = (*ref.tangents(curve, u), *ref.points(curve, u))
        apart = [
            (*ref.tangents(curve, u[i : i + 1]), *ref.points(curve, u[i : i + 1])) for i in (0, 1)
        ]
        for k, whole in enumerate(together):
            np.testing.assert_array_equal(whole, [apart[0][k][0], apart[1][k][0]])

    def split(*args):
        raise AssertionError("a sample on one piece was split into pieces")

    monkeypatch.setattr(ref, "_pieces", split)
    for k, u in enumerate(pieces):
        alone = ref.tangents(curve, u), ref.points(curve, u)
        for whole, part in zip((*mixed[0], *mixed[1]), (*alone[0], *alone[1]), strict=True):
            np.testing.assert_array_equal(part, whole[41 * k : 41 * (k + 1)])
        sample = evaluator(u)
        assert np.max(np.hypot(sample.x - alone[1][0], sample.y - alone[1][1])) <= 1e-12
        assert np.max(np.hypot(sample.dx_du - alone[0][0], sample.dy_du - alone[0][1])) <= 1e-12


def _counted_chain(monkeypatch, curve, links, t):
    """Handle positions at moment t, and how many times the tracing sampled the path."""
    count, sample = [0], ref._distance_and_slope

    def counted(*args):
        count[0] += 1
        return sample(*args)

    with monkeypatch.context() as patched:
        patched.setattr(ref, "_distance_and_slope", counted)
        return ref.chain(curve, links, np.array([t]), 1.0)[:, 0], count[0]


GRAZE = 4.202549969820469
"""s: on the disc of radius 2.2 m (k = 1) f = |p(w) - p(u)| behind the head grazes d here, a
double root to rounding; before it handle 1 is 13 m back, after it 0.3 m (it jumps)."""


def _graze_setup():
    """The radius-2.2 m curve (the reference's), the head's link, its length d, and the
    first root of f = d behind a head at u: the NLP's path sampled every 0.11 mm, then brentq
    (independent of the reference and its tracing)."""
    from scipy.optimize import brentq

    g = s_curve(PITCH, 2.2, 1.0)
    links = Dragon(n_benches=2).link_lengths[:1]
    d = float(links[0])
    evaluator = PathEvaluator(TurnaroundPath(g), TurnaroundPath(g).params)

    def first_root(u: float) -> tuple[float, callable]:
        head = evaluator(np.array([u]))

        def f(w):
            sample = evaluator(np.atleast_1d(w))
            dx, dy = sample.x - head.x[0], sample.y - head.y[0]
            return np.hypot(dx, dy) - d, (dx * sample.dx_du + dy * sample.dy_du) / np.hypot(dx, dy)

        w = np.linspace(u + d, u + d + 11.0, 100_001)
        k = int(np.argmax(f(w)[0] >= 0))  # the first sample at or beyond d
        return brentq(lambda v: float(f(v)[0][0]), w[k - 1], w[k], xtol=1e-14), f

    return reference_curve(g), links, d, first_root


@pytest.mark.parametrize("t", [pytest.param(4.202549, marks=pytest.mark.slow), 4.20255])
def test_tracing_near_a_fold_finds_the_first_root_in_few_steps(monkeypatch, t):
    """Just before and just after the graze (:data:`GRAZE`): the chain's handle 1 is the first
    root to 1e-9 m, in under 100 samplings, where the gap alone takes over 6,000 before the
    graze (to the same root, 1e-12 m) and gives up after 10,000 steps just after it."""
    curve, links, _, first_root = _graze_setup()
    u, samples = _counted_chain(monkeypatch, curve, links, t)
    first, _ = first_root(-t)
    assert u[0] == -t and samples < 100
    assert abs(u[1] - first) <= 1e-9, (u[1], first)

    monkeypatch.setattr(ref, "_PLAIN_TRACE", 10**9)
    if t < GRAZE:
        plain, plain_samples = _counted_chain(monkeypatch, curve, links, t)
        assert plain_samples > 6000 and abs(plain[1] - u[1]) <= 1e-12
    else:
        with pytest.raises(RuntimeError, match="did not reach the nearest root in 10000 steps"):
            _counted_chain(monkeypatch, curve, links, t)


def test_tracing_stalls_at_the_graze_alone_or_among_other_moments():
    """At the graze the tracing stalls at the double root (it does not step past it on
    rounding): the same error for the moment alone and inside a batch of regular ones."""
    curve, links, _, _ = _graze_setup()
    for times in ([GRAZE], [4.2, GRAZE, 4.21]):
        with pytest.raises(RuntimeError, match=r"stalled at a double root \(\|f - d\| <= 1e-13"):
            ref.chain(curve, links, np.array(times), 1.0)


def test_the_bounded_tracing_step_never_passes_the_first_root():
    """From random points short of handle 1's first root, around the graze: the step that the
    curvature bound allows ends short of the root (found independently), and where it is
    longer than the gap, f stays below d all along it (the NLP's path, sampled densely)."""
    curve, _, d, first_root = _graze_setup()
    bound = 2 / d + curve.max_curvature
    rng = np.random.default_rng(7)
    longer = 0
    for t in (4.20254, 4.20256):  # before the graze (root 13 m back) and after (0.3 m)
        root, f = first_root(-t)
        lo = -t + d + rng.uniform(0.0, 1.0, 40) ** 2 * (root + t - d)  # many close to -t + d
        value, slope = f(lo)
        step = ref._bounded_step(-value, slope, d, bound)
        assert np.all(step >= -value) and np.all(lo + step <= root), (t, root)
        for start, h in zip(lo[step > -value], step[step > -value], strict=True):
            assert f(np.linspace(start, start + h, 2001))[0].max() < 0
            longer += 1
    assert longer >= 20  # the bound, not the gap, set most of these steps


def test_spiral_inversion_reaches_machine_precision():
    """From the smallest entry angle to ~10^6 m out, for any pitch: theta(s(theta)) = theta."""
    theta = np.geomspace(MIN_ENTRY_THETA, 2e4, 5001)
    g = theta * np.sqrt(1 + theta**2) + np.arcsinh(theta)  # 2 s / b, independent of b
    s, b = ca.SX.sym("s"), ca.SX.sym("b")
    invert = ca.Function("invert", [s, b], [spiral_polar_angle(s, b)]).map(theta.size)
    for pitch in (0.3, 1.7, 10.0):
        bb = pitch / (2 * math.pi)
        back = np.asarray(invert((bb / 2 * g).reshape(1, -1), bb)).ravel()
        assert np.max(np.abs(back - theta) / theta) <= 1e-15


@pytest.mark.parametrize("theta", [1.3, MIN_ENTRY_THETA, 10.0, 40.0, 2e4])
def test_the_series_about_a_root_has_the_inverse_functions_derivatives(theta):
    """Given theta as its root, the inversion's value and its first four derivatives in s.

    By the implicit function theorem, with s'(theta) = b Q and Q = sqrt(1 + theta^2):
    theta' = 1 / (b Q), theta'' = -theta / (b^2 Q^4), theta''' = (3 theta^2 - 1) / (b^3 Q^7)
    and theta'''' = theta (13 - 15 theta^2) / (b^4 Q^10) (each the last one's derivative in
    theta, over b Q). 1.3 rad is below the entry's floor, where a spiral point is evaluated
    only to be discarded. From 10 rad on the Newton steps' derivatives agree as well.
    """
    b = 1.7 / (2 * math.pi)
    q = math.sqrt(1 + theta**2)
    s = b / 2 * (theta * q + math.asinh(theta))
    closed = [theta, 1 / (b * q), -theta / (b**2 * q**4), (3 * theta**2 - 1) / (b**3 * q**7)]
    closed.append(theta * (13 - 15 * theta**2) / (b**4 * q**10))
    arc, root = ca.SX.sym("s"), ca.SX.sym("root")
    angles = [spiral_polar_angle(arc, b, root)]
    if theta >= 10.0:  # nearer the centre Newton's steps leave 4e-12 in the fourth (at 2 rad)
        angles.append(spiral_polar_angle(arc, b))
    for angle in angles:
        derivatives = [angle]
        for _ in range(SPIRAL_SERIES_ORDER):
            derivatives.append(ca.jacobian(derivatives[-1], arc))
        values = ca.Function("derivatives", [arc, root], derivatives)(s, theta)
        relative = [abs(float(v) - c) / abs(c) for v, c in zip(values, closed, strict=True)]
        assert max(relative) <= 2e-15, relative


# --- the motion ----------------------------------------------------------------------------


def test_motion_agrees_with_the_independent_solver(contest, reference_motion):
    _, u, x, y, speed = reference_motion
    assert contest.x.shape == (224, 201)
    assert np.max(np.hypot(contest.x - x, contest.y - y)) <= POSITION_TOL
    assert np.max(np.abs(contest.u - u)) <= POSITION_TOL
    assert np.max(np.abs(contest.speed - speed)) <= SPEED_TOL  # IFT vs rigid-bench rule
    assert contest.rigid_bench_residual <= SPEED_TOL
    assert contest.link_residual <= 1e-10
    assert contest.status == "Solve_Succeeded"


def test_finite_differences_agree_to_their_truncation_error(contest, reference_motion):
    curve, u, *_ = reference_motion
    h = 1e-4
    fd = ref.finite_difference_speeds(curve, LINKS, TIMES, 1.0, h)
    error = np.abs(fd - contest.speed)
    # A handle whose speed has a kink inside [t - h, t + h] (the curvature under it or
    # under a handle ahead jumps at a joint) has a first-order error, h |jump of dv/dt| / 4;
    # elsewhere the error is h^2 / 6 |p'''| plus rounding, ~1e-12 m / h.
    joints = np.array(s_curve(PITCH, RADIUS, RATIO).joints)
    kink = (np.abs(u[:, :, None] - joints).min(axis=2) <= 2 * h).any(axis=0)
    assert np.flatnonzero(kink).tolist() == [100]  # only t = 0: the head is on the entry
    assert np.max(error[:, ~kink]) <= 1e-7
    assert np.max(error[:, kink]) <= 2e-6


def test_head_schedule_and_in_spiral_before_the_entry(contest):
    head = contest.u[0]
    assert np.array_equal(head, -TIMES)
    assert math.hypot(contest.x[0, 100], contest.y[0, 100]) == pytest.approx(RADIUS, abs=1e-12)
    assert np.allclose(contest.speed[0], 1.0, atol=1e-12, rtol=0)
    b = PITCH / (2 * math.pi)
    before = contest.times < 0
    x, y = contest.x[:, before], contest.y[:, before]
    r, angle = np.hypot(x, y), np.arctan2(y, x)
    # r = b theta for a polar angle theta = angle + 2 pi m: the winding mismatch is ~0.
    mismatch = b * (np.mod(r / b - angle + math.pi, 2 * math.pi) - math.pi)
    assert np.max(np.abs(mismatch)) <= 1e-9
    assert np.all(r >= RADIUS - 1e-12)
    assert np.all(np.diff(contest.u, axis=0) > 0)


def test_every_handle_is_the_nearest_root_behind(contest):
    """A dense scan between neighbours: the distance stays below the link length."""
    g = s_curve(PITCH, RADIUS, RATIO)
    curve = reference_curve(g)
    window = (contest.times >= 0) & (contest.times <= 30)  # the S-curve is occupied
    u = contest.u[:, window]
    fractions = np.linspace(0, 1, 65)[1:-1]
    inner = u[:-1, None, :] + fractions[None, :, None] * np.diff(u, axis=0)[:, None, :]
    fx, fy = ref.points(curve, u[:-1])
    x, y = ref.points(curve, inner)
    distance = np.hypot(x - fx[:, None, :], y - fy[:, None, :])
    assert np.all(distance < LINKS[:, None, None])


@pytest.mark.parametrize(
    ("pitch", "radius", "ratio"), [(1.7, 4.5, 1.0), (1.2, 4.5, 1.5), (2.5, 5.5, 0.7)]
)
def test_one_built_model_serves_other_geometries(pitch, radius, ratio):
    times = np.linspace(-20.0, 60.0, 21)
    motion = turnaround_trajectory(times, pitch, radius, ratio, head_speed=1.3)
    curve = ref.construct_s_curve(pitch, radius, ratio)
    u = ref.chain(curve, LINKS, times, 1.3)
    x, y = ref.points(curve, u)
    assert np.max(np.hypot(motion.x - x, motion.y - y)) <= POSITION_TOL
    assert np.max(np.abs(motion.speed - ref.rigid_bench_speeds(curve, u, 1.3))) <= SPEED_TOL


# --- bad input -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"pitch": 0.0}, "pitch"),
        ({"pitch": -1.7}, "pitch"),
        ({"pitch": math.nan}, "pitch"),
        ({"radius": 0.0}, "radius"),
        ({"radius": math.inf}, "radius"),
        ({"ratio": 0.0}, "ratio"),
        ({"ratio": -2.0}, "ratio"),
        ({"entry_theta": 0.0}, "entry_theta"),
        ({"entry_theta": 17.0}, r"entry_theta must be in \(0, radius / b\]"),
    ],
)
def test_bad_geometry_is_refused(kwargs, message):
    arguments = {"pitch": PITCH, "radius": RADIUS, "ratio": RATIO, **kwargs}
    with pytest.raises(ValueError, match=message):
        s_curve(**arguments)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"radius": 0.9}, "disc is too small"),
        ({"radius": 3.0}, r"r2 = 1\.00\d+ m: the disc \(radius 3\.0 m\) is too small for ratio 2"),
        ({"ratio": 5.0}, "is too small for ratio 5"),
        ({"ratio": 0.2}, "is too small for ratio 0.2"),
        ({"pitch": 0.25}, "dragon does not fit"),
        ({"ratio": 0.0}, "ratio"),
        ({"pitch": -1.0}, "pitch"),
        ({"head_speed": 0.0}, "head_speed"),
        ({"pitch": 15.0}, r"pitch <= 14\.137167 m"),
    ],
)
def test_bad_motion_input_is_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        turnaround_trajectory(np.arange(3.0), **kwargs)


def test_times_outside_the_model_are_refused():
    earliest, latest = supported_times(1.0, DRAGON)
    assert latest == pytest.approx(DRAGON.total_link_length)  # 369.16 m at 1 m/s
    with pytest.raises(ValueError, match="tail's rear handle leaves the in-spiral"):
        turnaround_trajectory(np.array([0.0, latest + 1.0]))
    with pytest.raises(ValueError, match="more than 2000 m out"):
        turnaround_trajectory(np.array([earliest - 1.0, 0.0]))
    with pytest.raises(ValueError, match="times"):
        turnaround_trajectory(np.array([]))


# --- the task script -----------------------------------------------------------------------


@pytest.mark.slow
def test_run_writes_every_file(tmp_path):
    summary = run(TurnaroundScenario(), None, tmp_path)
    for name in (
        "result4.xlsx",
        "q4_table.md",
        "q4_table.csv",
        "q4.json",
        "q4_path.png",
        "q4_speeds.png",
    ):
        assert (tmp_path / name).stat().st_size > 0, name
    saved = json.loads((tmp_path / "q4.json").read_text())
    assert saved["s_curve"]["length_m"] == pytest.approx(13.621245, abs=5e-7)
    assert saved["independent_solver_disagreement"]["position_m"] <= POSITION_TOL
    spread = saved["shortening"]["largest_deviation_from_formula_m"]
    assert spread <= 1e-12
    table = (tmp_path / "q4_table.csv").read_text().splitlines()
    assert table[0] == ",-100 s,-50 s,0 s,50 s,100 s"
    assert table[1].startswith("龙头x (m),") and len(table) == 22
    assert summary["solver"]["status"] == "Solve_Succeeded"


def test_shortest_entry_binds_the_head_link_by_the_independent_construction():
    """Entering further in: the independent construction's smaller arc is half the head link."""
    from solvers.tasks.turnaround import FIT_MARGIN, shortest_entry

    dragon = Dragon()
    geometry = shortest_entry(1.7, 4.5, 2.0, dragon)
    curve = ref.construct_s_curve(1.7, 4.5, 2.0, geometry.entry_theta)
    half_link = float(dragon.link_lengths.max()) / 2
    assert min(curve.r1, curve.r2) == pytest.approx(half_link + FIT_MARGIN, abs=1e-9)
    assert geometry.b * geometry.entry_theta < 4.5
    assert curve.length < ref.construct_s_curve(1.7, 4.5, 2.0).length


@pytest.mark.parametrize("ratio", [0.5, 1.0])
def test_shortest_entry_keeps_the_smaller_arc_wide_enough(ratio):
    """Below ratio 1 the first arc is the smaller one; it is the one that binds."""
    from solvers.tasks.turnaround import FIT_MARGIN, shortest_entry

    geometry = shortest_entry(1.7, 4.5, ratio, DRAGON)
    curve = ref.construct_s_curve(1.7, 4.5, ratio, geometry.entry_theta)
    assert min(curve.r1, curve.r2) == pytest.approx(LINKS.max() / 2 + FIT_MARGIN, abs=1e-9)
    assert curve.r1 == pytest.approx(ratio * curve.r2, rel=1e-12)


def test_shape_nlp_finds_the_closed_form_shortest_entry():
    """The NLP over the entry angle (with non-overlap rows) lands on the arc-fit optimum."""
    from formulation.turnaround_shape import shape_parameters
    from solvers.tasks.shortest_turnaround import shortest_turnaround

    theta = ca.SX.sym("theta")
    q = ca.Function("q", [theta], [shape_parameters(PITCH, theta, RATIO)])
    for entry in (s_curve(PITCH, RADIUS, RATIO).entry_theta, 12.0):
        numeric = s_curve(PITCH, RADIUS, RATIO, entry).path_params()
        assert np.max(np.abs(np.asarray(q(entry)).ravel() - numeric)) <= 1e-12
    found = shortest_turnaround(PITCH, RADIUS, RATIO)
    curve = ref.construct_s_curve(PITCH, RADIUS, RATIO, found.entry_theta)
    assert found.disagreement <= 1e-9
    assert found.length == pytest.approx(curve.length, abs=1e-9)
    assert found.n_pairs > 0 and found.separation_multipliers_max <= 1e-6  # not binding


def test_the_converged_chain_is_the_solved_and_the_independent_chain(contest, reference_motion):
    """The shape NLP's start (the secant chain alone, no NLP) is the dragon the motion NLP
    solves and checks, and the independent chain's, at whole seconds and at 30.16 s."""
    from solvers.tasks.turnaround import converged_chain

    geometry = s_curve(PITCH, RADIUS, RATIO)
    _, u_ref, x_ref, y_ref, _ = reference_motion
    for k in (0, 95, 100, 113, 130, 200):  # -100 s (on the in-spiral) .. 100 s
        u, x, y = converged_chain(geometry, TIMES[k], DRAGON)
        assert np.max(np.abs(u - contest.u[:, k])) <= POSITION_TOL
        assert np.max(np.abs(u - u_ref[:, k])) <= POSITION_TOL
        assert np.max(np.hypot(x - contest.x[:, k], y - contest.y[:, k])) <= POSITION_TOL
        assert np.max(np.hypot(x - x_ref[:, k], y - y_ref[:, k])) <= POSITION_TOL
    curve = reference_curve(geometry)
    u, x, y = converged_chain(geometry, 30.16, DRAGON)
    x_30, y_30 = ref.points(curve, ref.chain(curve, LINKS, np.array([30.16]), 1.0))
    assert np.max(np.hypot(x - x_30[:, 0], y - y_30[:, 0])) <= POSITION_TOL


def test_the_shape_nlps_moment_must_be_one_the_model_covers():
    from solvers.tasks.shortest_turnaround import shortest_turnaround
    from solvers.tasks.turnaround import converged_chain

    covered = r"must be a finite number in \[-1630.84, 369.16\] s"
    for time in (math.nan, 370.0):
        with pytest.raises(ValueError, match="time " + covered):
            converged_chain(s_curve(PITCH, RADIUS, RATIO), time, DRAGON)
    for moment in (math.nan, 400.0, -2000.0):
        with pytest.raises(ValueError, match="moment " + covered):
            shortest_turnaround(moment=moment)


@pytest.mark.parametrize(("pitch", "n_benches"), [(1.7, 223), (2.5, 40)])
def test_the_earliest_supported_moment_is_solved_and_checked(pitch, n_benches):
    """At the window's early end both solvers agree: the limit is what both were tested to."""
    scenario = TurnaroundScenario(pitch=pitch, dragon=Dragon(n_benches=n_benches))
    earliest, _ = scenario.supported_times()
    result = scenario.motion([earliest, earliest / 2])
    assert result.verified and result.checks["position_m"] <= POSITION_TOL


def test_the_reference_motions_front_is_the_whole_chains_rows():
    """The first handles of the turnaround's reference motion, for the certificate's rounds:
    bit for bit the first rows of the whole chain, on the S-curve and on the in-spiral."""
    motion = ref.motion(reference_curve(s_curve(PITCH, RADIUS, RATIO)), LINKS, 1.0)
    times = np.array([-60.0, -5.0, 3.0, 10.0, 30.16])
    whole = motion(times)
    for handles in (2, 9, 40):
        front = motion.front(times, handles)
        for full, part in zip(whole, front, strict=True):
            assert part.shape == (handles, times.size)
            np.testing.assert_array_equal(part, full[:handles])
    for bad in (1, LINKS.size + 2, 3.0):
        with pytest.raises(ValueError, match="handles must be an integer"):
            motion.front(times, bad)
