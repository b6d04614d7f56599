"""Task 5: the largest head speed, checked by a search of the tests' own.

The contest's answer (from the experiment script, which also writes its
files) and answers for other limits and paths are compared with a dense
search by the handle-by-handle numpy solver written here: a global scan of
the window and a bounded Brent maximisation around the peak. The scaling law
behind the whole method is checked on the Task 4 model directly. The pieces
(the NLPs' rows, the grids and brackets, what is read off the independent
scan) are checked on inputs whose answers follow by hand.
"""

from __future__ import annotations

import inspect
import json
import math
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import minimize_scalar

import formulation.speed_peak
import solvers.tasks.speed_limit as speed_limit_package
from experiments.q5_speed_limit import run
from formulation.dragon import Dragon, prefix_dragon
from formulation.speed_peak import speed_peak_nlps
from formulation.turnaround import TurnaroundPath, s_curve
from solvers.independent import turnaround_reference as ref
from solvers.independent.speed_peak import (
    IndependentPeak,
    bracket_phases,
    next_hill,
    sampled_peak,
)
from solvers.numerics.speed_window import TIE_TOL, check_handles, possible_intervals
from solvers.scenario import SpeedLimitSettings, TurnaroundScenario
from solvers.tasks.speed_limit import (
    FINE_STEP,
    PeakState,
    check_window,
    independent_peak,
    peak_problems,
    ratios_near_peak,
    reference_ratios,
    sample_grid,
    speed_limit,
    speed_limit_within,
    speed_peak,
    supported_window,
)
from solvers.tasks.turnaround import reference_curve, supported_times, turnaround_trajectory

DRAGON = Dragon()
LINKS = np.asarray(DRAGON.link_lengths)
AGREEMENT = 1e-6  # m/s


def envelope(curve: ref.SCurve, times: np.ndarray, links: np.ndarray = LINKS) -> np.ndarray:
    """Largest rigid-bench speed ratio over the handles at each time (numpy solver)."""
    u = ref.chain(curve, links, np.atleast_1d(np.asarray(times, float)), 1.0)
    return ref.rigid_bench_speeds(curve, u, 1.0).max(axis=0)


def dense_peak(
    curve: ref.SCurve, window, around: float, links: np.ndarray = LINKS
) -> tuple[float, float]:
    """(largest ratio, time): a global scan every 0.2 s, then 1 ms samples and Brent near the peak.

    The global scan only has to confirm that nothing elsewhere comes close;
    the refinement is bounded to +-2 ms of the best 1 ms sample near ``around``.
    """
    coarse = envelope(curve, sample_grid(*window, 0.2), links)
    lo, hi = max(window[0], around - 0.25), min(window[1], around + 0.25)
    fine_t = np.linspace(lo, hi, 501)
    fine = envelope(curve, fine_t, links)
    best = fine_t[np.argmax(fine)]
    found = minimize_scalar(
        lambda t: -envelope(curve, np.array([t]), links)[0],
        bounds=(max(lo, best - 2e-3), min(hi, best + 2e-3)),
        method="bounded",
        options={"xatol": 1e-10},
    )
    ratio = max(-found.fun, fine.max())
    assert coarse.max() <= ratio * (1 + 1e-12), "the global scan found a larger ratio elsewhere"
    return ratio, float(found.x)


# --- the contest's answer, through the experiment script -------------------------------------


@pytest.fixture(scope="module")
def contest(tmp_path_factory):
    out = tmp_path_factory.mktemp("q5")
    return run(TurnaroundScenario(), SpeedLimitSettings(), out), out


@pytest.mark.slow
def test_contest_answer_matches_a_dense_independent_search(contest):
    summary, _ = contest
    curve = reference_curve(s_curve(1.7, 4.5, 2.0))
    peak_time = summary["answer"]["time_at_1_m_per_s_s"]
    ratio, moment = dense_peak(curve, supported_window(DRAGON), peak_time)
    assert abs(2.0 / ratio - summary["max_head_speed"]) <= AGREEMENT
    assert abs(moment - peak_time) <= 1e-5
    assert summary["independent"]["max_head_speed_disagreement_m_per_s"] <= AGREEMENT
    assert abs(summary["direct_check"]["difference_from_limit_m_per_s"]) <= 1e-9


@pytest.mark.slow
def test_contest_peak_is_where_the_summary_says(contest):
    summary, _ = contest
    answer, where = summary["answer"], summary["where"]
    assert answer["kind"] == "smooth maximum"
    assert answer["handle"]["index"] == 3
    assert [h["index"] for h in answer["handles_at_the_limit"]] == [3, 4, 5, 6, 7]
    assert where["head"]["piece"] == "out-spiral"
    assert where["peak_handle"]["piece"] == "first arc"
    before, after = answer["last_kink_before"], answer["first_kink_after"]
    assert before["time_s"] < answer["time_at_1_m_per_s_s"] < after["time_s"]
    assert summary["contest_window"]["same_as_whole_passage"]
    assert summary["max_head_speed"] == answer["max_head_speed_m_per_s"]
    # Each scan's bracket lies in the one before and holds the peak; the fine scan
    # samples the middle scan's bracket only.
    search, t = summary["search"], answer["time_at_1_m_per_s_s"]
    for outer, inner in (
        ("bracket_s", "middle_bracket_s"),
        ("middle_bracket_s", "candidate_spans_s"),
    ):
        for lo, hi in search[inner]:
            assert any(a - 1e-9 <= lo <= hi <= b + 1e-9 for a, b in search[outer]), (inner, lo, hi)
        assert any(lo <= t <= hi for lo, hi in search[inner]), inner
    ((lo, hi),) = search["middle_bracket_s"]
    assert answer["fine_scan_s"] == pytest.approx([lo, hi], abs=1e-9)
    assert search["fine_samples"] == round((hi - lo) / search["fine_step_s"]) + 1


@pytest.mark.slow
def test_coarse_sampling_misses_the_fourth_significant_digit(contest):
    summary, _ = contest
    exact = summary["max_head_speed"]
    by_step = {row["step_s"]: row for row in summary["sampling"]}
    tenth = by_step[0.1]["max_head_speed_it_gives_m_per_s"]
    second = by_step[1.0]["max_head_speed_it_gives_m_per_s"]
    assert f"{tenth:.4g}" != f"{exact:.4g}" and f"{tenth:.3g}" == f"{exact:.3g}"
    assert second > tenth > exact  # a sampled maximum can only be too small a ratio


@pytest.mark.slow
def test_contest_files_are_written(contest):
    summary, out = contest
    assert json.loads((out / "q5.json").read_text("utf-8")) == summary
    assert (out / "q5_speeds.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []


@pytest.mark.slow
def test_bench_factors_multiply_to_the_ratios(contest):
    """rho_{j+1} = rho_j cos a_j / cos b_j from rho_0 = 1; the factor is 1 on one circle."""
    summary, _ = contest
    benches = summary["benches"]
    products = np.cumprod([row["factor"] for row in benches])
    ratios = [row["rear_handle_ratio"] for row in benches]
    np.testing.assert_allclose(products, ratios, rtol=1e-9)
    for handle in summary["answer"]["handles_at_the_limit"]:
        ratio = ratios[handle["index"] - 1]  # bench j's rear handle is handle j + 1
        assert ratio == pytest.approx(summary["answer"]["peak_speed_ratio"], rel=1e-9)
    for row in benches:
        if row["front_handle_piece"] == row["rear_handle_piece"] in ("first arc", "second arc"):
            assert abs(row["factor"] - 1) <= 1e-9
            assert row["front_angle_deg"] == pytest.approx(row["rear_angle_deg"], abs=1e-6)


@pytest.mark.slow
def test_the_nlps_front_holds_every_handle_that_can_share_the_peak(contest):
    """The peak NLPs hold the front of the chain: behind it, the numpy chain stays below the
    tie over the whole candidate span, and the whole dragon's NLP gives the same peak."""
    summary, _ = contest
    n = summary["search"]["nlp_handles"]
    answer = summary["answer"]
    tied = [h["index"] for h in answer["handles_at_the_limit"]]
    assert max(tied) + 1 < n < DRAGON.n_handles / 10  # the last tied bench's rear handle held
    geometry = s_curve(1.7, 4.5, 2.0)
    rho = answer["peak_speed_ratio"]
    for lo, hi in summary["search"]["candidate_spans_s"]:
        _, _, _, rates = ref.chain_with_rates(
            reference_curve(geometry), LINKS, np.linspace(lo, hi, 1401), 1.0
        )
        assert np.abs(rates[n:]).max() < rho * (1 - TIE_TOL)
    (lo, hi) = summary["search"]["candidate_spans_s"][0]
    t = answer["time_at_1_m_per_s_s"]
    motion = turnaround_trajectory(np.array([t]))
    seed = PeakState(t, motion.u[:, 0], motion.du_dt[:, 0])
    whole, front = peak_problems(DRAGON), peak_problems(prefix_dragon(DRAGON, n - 1))
    q = whole.nlps.layout.pack(geometry.path_params(), 1.0, 0.0)
    by_whole = whole.maximise_ratio(tied[0], seed, (lo, hi), q)
    by_front = front.maximise_ratio(tied[0], seed, (lo, hi), q)
    assert by_front.u.size == n and by_whole.u.size == DRAGON.n_handles
    assert abs(by_front.ratio(tied[0]) - by_whole.ratio(tied[0])) <= 1e-12
    assert abs(by_front.time - by_whole.time) <= 1e-9
    assert np.max(np.abs(by_front.u - by_whole.u[:n])) <= 1e-9


@pytest.mark.slow
def test_peak_shape_follows_the_quadratic_model(contest):
    """A sample half a step from a smooth maximum falls short by about |rho''| h^2 / 8."""
    summary, _ = contest
    shape = summary["peak_shape"]
    rho = summary["answer"]["peak_speed_ratio"]
    assert shape["second_derivative_per_s2"] < 0
    for row in shape["samples_half_a_step_either_side"]:
        shortfall = rho - row["largest_ratio"]
        assert shortfall > 0
        assert shortfall == pytest.approx(row["quadratic_estimate_of_the_shortfall"], rel=0.2)
    # half-width of a 0.1 % drop: rho'' d^2 / 2 = 1e-3 rho
    width = shape["half_width_of_a_0.1_percent_drop_s"]
    assert abs(shape["second_derivative_per_s2"]) * width**2 / 2 == pytest.approx(1e-3 * rho)


@pytest.mark.slow
def test_every_bracket_grid_holds_the_peak_and_sampling_rows_are_consistent(contest):
    summary, _ = contest
    for row in summary["bracket_check"]:
        assert row["phases"] == round(row["step_s"] / 0.05)
        assert row["phases_bracketing_the_peak"] == row["phases"]
    exact = summary["max_head_speed"]
    for row in summary["sampling"]:
        assert row["largest_sampled_ratio"] <= summary["answer"]["peak_speed_ratio"]
        assert row["max_head_speed_it_gives_m_per_s"] == pytest.approx(
            2.0 / row["largest_sampled_ratio"], rel=1e-15
        )
        assert row["error_m_per_s"] >= 0 and row["relative_error"] * exact == pytest.approx(
            row["error_m_per_s"], rel=1e-12
        )


# --- the scaling law -------------------------------------------------------------------------


@pytest.mark.parametrize("speed", [0.5, 1.2462663581574847, 3.0])
def test_every_speed_scales_with_the_head_speed(speed):
    times = np.array([-50.0, 0.0, 9.5, 14.48, 30.0, 100.0])
    slow = turnaround_trajectory(times)
    fast = turnaround_trajectory(times / speed, head_speed=speed)
    np.testing.assert_allclose(fast.speed, speed * slow.speed, rtol=0, atol=1e-12 * speed)
    np.testing.assert_allclose(fast.u, slow.u, rtol=0, atol=1e-11)


# --- other limits and paths, cross-checked the same way ------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("limit", [1.5, 2.5])
def test_other_limits_scale_the_answer(limit, contest):
    summary, _ = contest
    result = speed_limit(limit, window=(13.0, 16.0))
    ratio = summary["answer"]["peak_speed_ratio"]
    assert abs(result.max_head_speed - limit / ratio) <= 1e-9
    assert result.disagreement <= AGREEMENT


@pytest.mark.slow
@pytest.mark.parametrize(
    ("pitch", "radius", "ratio", "window"),
    [(1.7, 4.5, 1.5, None), (1.7, 5.0, 2.0, (-10.0, 60.0))],
)
def test_other_paths_match_a_dense_independent_search(pitch, radius, ratio, window):
    result = speed_limit(2.0, pitch, radius, ratio, window=window)
    curve = reference_curve(s_curve(pitch, radius, ratio))
    dense, moment = dense_peak(curve, result.window, result.peak.time)
    assert abs(2.0 / dense - result.max_head_speed) <= AGREEMENT
    assert abs(moment - result.peak.time) <= 1e-5
    assert result.disagreement <= AGREEMENT


@pytest.fixture(scope="module")
def around_the_peak():
    """The contest's path, only 13..16 s counting (both routes, in this process)."""
    return speed_limit(2.0, window=(13.0, 16.0))


@pytest.mark.slow
def test_the_second_process_gives_the_same_numbers(around_the_peak):
    """The independent route run in a second process is the same computation."""
    here = around_the_peak
    there = speed_limit(2.0, window=(13.0, 16.0), parallel=True)
    assert there.max_head_speed == here.max_head_speed
    assert there.independent_max_head_speed == here.independent_max_head_speed
    assert there.independent.time == here.independent.time
    np.testing.assert_array_equal(there.independent.grid_envelope, here.independent.grid_envelope)
    assert there.finite_difference_ratio == here.finite_difference_ratio


def _fake_worker(code: str):
    """A stand-in for the numpy route's worker: a process that runs ``code`` instead."""

    def start(curve, links, window):
        pipe = subprocess.PIPE
        return subprocess.Popen([sys.executable, "-c", code], stdin=pipe, stdout=pipe)

    return start


@pytest.mark.slow
def test_a_worker_without_an_answer_is_replaced_and_its_error_raised(around_the_peak, monkeypatch):
    monkeypatch.setattr(speed_limit_package, "_start_numpy_route", _fake_worker("pass"))
    here = speed_limit(2.0, window=(13.0, 16.0), parallel=True)  # no answer: run here
    assert here.independent.ratio == around_the_peak.independent.ratio
    failing = (
        "import pickle, sys; pickle.dump((False, ValueError('numpy failed')), sys.stdout.buffer)"
    )
    monkeypatch.setattr(speed_limit_package, "_start_numpy_route", _fake_worker(failing))
    with pytest.raises(ValueError, match="numpy failed"):
        speed_limit(2.0, window=(13.0, 16.0), parallel=True)


@pytest.mark.slow
def test_a_window_is_searched_again_only_without_the_peak(around_the_peak):
    whole = around_the_peak
    same, reused = speed_limit_within(whole, (14.0, 15.0))
    assert reused and same is whole
    part, reused = speed_limit_within(whole, (15.0, 16.0))
    assert not reused and part.window == (15.0, 16.0)
    assert part.peak.ratio <= whole.peak.ratio  # a maximum over part of the window
    assert 15.0 <= part.peak.time <= 16.0


def test_a_short_dragon_matches_a_dense_independent_search():
    """30 benches: the passage ends at 50.71 s, so the contest's window counts up to there."""
    dragon = Dragon(n_benches=30)
    result = speed_limit(2.5, ratio=1.8, dragon=dragon)
    assert result.window == supported_window(dragon)
    curve = reference_curve(s_curve(1.7, 4.5, 1.8))
    links = np.asarray(dragon.link_lengths)
    dense, moment = dense_peak(curve, result.window, result.peak.time, links)
    assert abs(2.5 / dense - result.max_head_speed) <= AGREEMENT
    assert abs(moment - result.peak.time) <= 1e-5
    same, reused = speed_limit_within(result, (-100.0, 100.0))
    assert reused and same is result
    # The zoom's closer look (the front of the chain only) has the fine scan's values.
    times, ratios = ratios_near_peak(result, 0.6, 9)
    assert ratios.shape == (9, times.size) and np.all(np.abs(times - result.peak.time) <= 0.6)
    fine = result.peak.fine
    shared, here, there = np.intersect1d(times, fine.times, return_indices=True)
    assert shared.size == fine.times.size  # the fine scan lies inside the zoom here
    np.testing.assert_allclose(ratios[:, here], fine.speed[:9, there], rtol=0, atol=1e-12)
    _, independent = reference_ratios(curve, links, times)  # the numpy chain's own speeds
    np.testing.assert_allclose(ratios, np.abs(independent[:9]), rtol=0, atol=1e-9)


@pytest.mark.parametrize("middle_step", [0.1, 0.07])
def test_the_middle_scan_leaves_the_fine_scan_the_same_moments_and_peak(middle_step):
    """The middle scan keeps the stretches that may hold the peak; the fine scan samples
    them with the moments, bit for bit, that the fine grid of the whole bracket has there,
    covers each stretch to its ends (also for a middle step that is not a multiple of the
    fine one, 0.07 s), and finds the same peak as that grid without a middle scan."""
    dragon, geometry = Dragon(n_benches=30), s_curve(1.7, 4.5, 1.8)
    window = supported_window(dragon)
    narrowed = speed_peak(geometry, window, dragon, middle_step=middle_step)
    whole = speed_peak(geometry, window, dragon, middle_step=FINE_STEP)  # no middle scan
    assert whole.middle is None and whole.middle_bracket == whole.bracket
    assert narrowed.bracket == whole.bracket
    assert narrowed.middle is not None and narrowed.middle.times.size > 1
    fine = narrowed.fine.times
    kept = np.isin(whole.fine.times, fine)
    assert kept.sum() == fine.size < whole.fine.times.size  # a subset, bit for bit
    np.testing.assert_array_equal(narrowed.fine.speed, whole.fine.speed[:, kept])
    for lo, hi in narrowed.middle_bracket:
        assert any(a <= lo < hi <= b for a, b in whole.bracket)
        inside = fine[(fine >= lo - FINE_STEP) & (fine <= hi + FINE_STEP)]
        assert inside.min() <= lo + 1e-12 and inside.max() >= hi - 1e-12, (lo, hi, inside)
        assert np.diff(inside).max() <= FINE_STEP * (1 + 1e-9)  # no gap inside the stretch
    assert any(lo <= narrowed.time <= hi for lo, hi in narrowed.middle_bracket)
    assert abs(narrowed.ratio - whole.ratio) <= 1e-12 * whole.ratio
    assert abs(narrowed.time - whole.time) <= 1e-9
    assert narrowed.tied_handles == whole.tied_handles and narrowed.kind == whole.kind


@pytest.mark.parametrize(
    ("dragon", "window", "handles"),
    [(Dragon(n_benches=3), (-10.0, 0.0), None), (Dragon(n_benches=10), (13.0, 16.0), [0])],
)
def test_a_peak_of_the_head_alone_is_its_own_ratio(dragon, window, handles):
    """Only the head in the race (before the entry every handle behind it is slower, or only
    the head counts): rho* = 1 exactly, the head's own ratio, on a front of two benches."""
    peak = speed_peak(s_curve(1.7, 4.5, 2.0), window, dragon, handles=handles)
    assert peak.tied_handles == (0,) and peak.handle == 0
    assert peak.ratio == pytest.approx(1.0, abs=1e-12)
    assert peak.state.u.size == 3  # handles 0..2: the smallest dragon, two benches


@pytest.mark.slow
def test_a_kink_is_found_and_named():
    """Handle 3 alone, just before it reaches the tangent point: its ratio peaks at the kink."""
    geometry = s_curve(1.7, 4.5, 2.0)
    peak = speed_peak(geometry, (15.5, 15.65), handles=[3])
    independent = independent_peak(geometry, (15.5, 15.65), handles=[3])
    assert peak.kind == "kink"
    assert (peak.crossing.handle, peak.crossing.joint) == (3, "tangent point")
    assert abs(peak.ratio - independent.ratio) <= 1e-9
    assert abs(peak.time - independent.time) <= 1e-6


@pytest.mark.slow
def test_a_window_end_is_reported_as_such():
    geometry = s_curve(1.7, 4.5, 2.0)
    peak = speed_peak(geometry, (14.0, 14.45))
    assert peak.kind == "window end" and abs(peak.time - 14.45) <= 1e-7
    assert abs(peak.ratio - envelope(reference_curve(geometry), [14.45])[0]) <= 1e-9


# --- the pieces ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def nlps():
    return speed_peak_nlps(TurnaroundPath(s_curve(1.7, 4.5, 2.0)), DRAGON)


def test_the_peak_nlps_have_one_degree_of_freedom_and_a_square_crossing(nlps):
    n = DRAGON.n_handles
    assert nlps.maximise["x"].numel() == 2 * n + 1 and nlps.maximise["g"].numel() == 2 * n
    assert nlps.crossing["g"].numel() == 2 * n + 1  # square
    source = inspect.getsource(formulation.speed_peak)
    assert not any(word in source for word in ("nlpsol", "rootfinder", "qpsol"))


def test_the_peak_nlps_hold_on_the_task_4_motion(nlps):
    """Rows vanish at the trajectory's (u, du/dt, t); the objective is w_k; u_k - joint."""
    geometry = s_curve(1.7, 4.5, 2.0)
    motion = turnaround_trajectory(np.array([14.48]))
    u, w = motion.u[:, 0], motion.du_dt[:, 0]
    q = nlps.layout.pack(geometry.path_params(), 1.0, 0.0)
    x = nlps.pack(u, w, 14.48)
    rows = ca.Function("g", [nlps.maximise["x"], nlps.maximise["p"]], [nlps.maximise["g"]])
    objective = ca.Function("f", [nlps.maximise["x"], nlps.maximise["p"]], [nlps.maximise["f"]])
    residual = np.asarray(rows(x, nlps.maximise_parameters(q, 3)), float)
    assert np.max(np.abs(residual)) <= 1e-10
    assert float(objective(x, nlps.maximise_parameters(q, 3))) == w[3]
    crossing = ca.Function("g", [nlps.crossing["x"], nlps.crossing["p"]], [nlps.crossing["g"]])
    last = np.asarray(crossing(x, nlps.crossing_parameters(q, 2, -9.0))).ravel()[-1]
    assert last == pytest.approx(u[2] + 9.0, abs=1e-15)
    back = nlps.unpack(x)
    np.testing.assert_array_equal(back[0], u)
    np.testing.assert_array_equal(back[1], w)
    assert back[2] == 14.48
    lbx, ubx = nlps.time_bounds((1.0, 2.0))
    assert (lbx[-1], ubx[-1]) == (1.0, 2.0) and np.all(np.isinf(lbx[:-1]))


def test_a_grid_contains_the_grids_of_its_multiples():
    tenth, whole = sample_grid(-100.0, 369.16, 0.1), sample_grid(-100.0, 369.16, 1.0)
    assert tenth[-1] == whole[-1] == 369.16  # the end is appended
    np.testing.assert_allclose(tenth[:-1:10], whole[:-1], rtol=0, atol=1e-12)
    assert np.any(np.abs(tenth - 14.5) <= 1e-12)


def test_brackets_hold_the_maximum_of_a_smooth_function():
    """sin on a coarse grid: the bracket of the best sample holds pi / 2 (and only there)."""
    times = sample_grid(0.0, 2 * math.pi, 0.3)
    runs = possible_intervals(times, np.sin(times))
    assert len(runs) == 1
    i, j = runs[0]
    assert times[i] <= math.pi / 2 <= times[j]
    assert possible_intervals(times, np.sin(times), level=2.0) == []


def test_handles_and_windows_are_checked():
    np.testing.assert_array_equal(check_handles([5, 3, 5], 224), [3, 5])
    np.testing.assert_array_equal(check_handles(None, 4), [0, 1, 2, 3])
    assert check_window((1.0, 2.0)) == (1.0, 2.0)
    assert check_window((1.0, 2.0 + 1e-13), (0.0, 2.0)) == (1.0, 2.0)  # rounding: clipped


def _scan(times: np.ndarray, envelope: np.ndarray, step: float) -> IndependentPeak:
    """An independent result holding only a given scan (the peak fields are unused)."""
    return IndependentPeak(
        ratio=float(envelope.max()),
        time=float(times[np.argmax(envelope)]),
        handle=0,
        tied_handles=(0,),
        finite_difference_ratio=0.0,
        grid_step=step,
        grid_times=times,
        grid_envelope=envelope,
        grid_handle=np.arange(times.size) % 7,
        zoom_levels=0,
        peak_parameters=np.zeros(1),
    )


def test_what_coarser_grids_read_off_a_scan():
    """A parabola with its top at 3.3 s, scanned every 0.1 s from 0 s."""
    times = sample_grid(0.0, 10.0, 0.1)
    scan = _scan(times, 5.0 - (times - 3.3) ** 2, 0.1)
    ratio, moment, handle = sampled_peak(scan, 1.0)
    assert moment == pytest.approx(3.0) and ratio == pytest.approx(5.0 - 0.09)
    assert handle == 30 % 7
    assert sampled_peak(scan, 0.1)[1] == pytest.approx(3.3)
    with pytest.raises(ValueError, match="multiple"):
        sampled_peak(scan, 0.25)
    row = bracket_phases(scan, 0.5, 3.3)
    assert row["phases"] == 5 and row["phases_bracketing_the_peak"] == 5
    assert row["phases_with_one_bracket"] == 5


def test_the_next_hill_of_a_scan():
    """Two bumps, at 2 s (height 3) and 7 s (height 2); nothing before 0 s."""
    times = sample_grid(0.0, 10.0, 0.05)
    bumps = 3 * np.exp(-((times - 2) ** 2)) + 2 * np.exp(-((times - 7) ** 2))
    hill = next_hill(_scan(times, bumps, 0.05))
    assert hill["peak_hill_s"][0] == 0.0 and 2.0 < hill["peak_hill_s"][1] < 7.0
    assert hill["at_time_s"] == pytest.approx(7.0, abs=0.05)
    assert hill["next_highest_sampled_ratio"] == pytest.approx(2.0, abs=1e-2)
    assert hill["largest_ratio_before_the_entry"] is None
    single = next_hill(_scan(times, -((times - 5) ** 2), 0.05))
    assert single["at_time_s"] is None  # one hill fills the window


# --- bad input -------------------------------------------------------------------------------


@pytest.mark.parametrize("limit", [0.0, -2.0, math.nan, math.inf, "2", True, None])
def test_bad_limit_is_refused(limit):
    with pytest.raises(ValueError, match="limit"):
        speed_limit(limit)


@pytest.mark.parametrize(
    "window",
    [
        (10.0, 5.0),
        (0.0, math.inf),
        (math.nan, 1.0),
        (0.0, 400.0),
        (-2e5, 0.0),
        (1.0,),
        "ab",
        ("0", "10"),
        (True, 10.0),
    ],
)
def test_bad_window_is_refused(window):
    with pytest.raises(ValueError, match="window"):
        speed_limit(2.0, window=window)


def test_window_end_by_rounding_is_accepted():
    latest = supported_window(DRAGON)[1]
    assert check_window((0.0, 369.16), supported_times(1.0, DRAGON)) == (0.0, latest)


@pytest.mark.parametrize("handles", [[], [224], [-1], [1.5]])
def test_bad_handles_are_refused(handles):
    with pytest.raises(ValueError, match="handles"):
        speed_peak(s_curve(1.7, 4.5, 2.0), (13.0, 16.0), handles=handles)


def test_bad_path_and_step_are_refused():
    with pytest.raises(ValueError, match="ratio"):
        speed_limit(2.0, ratio=-1.0)
    with pytest.raises(ValueError, match="arc radii"):
        speed_limit(2.0, ratio=3.0, window=(0.0, 20.0))
    with pytest.raises(ValueError, match="scan_step"):
        speed_limit(2.0, window=(0.0, 20.0), scan_step=0.0)
