"""Task 5: the largest head speed, checked by a search of the tests' own.

The contest's answer (from the experiment script, which also writes its
files) and answers for other limits and paths are compared with a dense
search by the handle-by-handle numpy solver written here: a global scan of
the window and a bounded Brent maximisation around the peak. The scaling law
behind the whole method is checked on the Task 4 model directly.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from experiments.q5_speed_limit import SpeedLimitSettings, run
from formulation.dragon import Dragon
from formulation.turnaround import s_curve
from solvers.independent import turnaround_reference as ref
from solvers.tasks.speed_limit import (
    check_window,
    independent_peak,
    sample_grid,
    speed_limit,
    speed_peak,
    supported_window,
)
from solvers.tasks.turnaround import reference_curve, turnaround_trajectory

DRAGON = Dragon()
LINKS = np.asarray(DRAGON.link_lengths)
AGREEMENT = 1e-6  # m/s


def envelope(curve: ref.SCurve, times: np.ndarray) -> np.ndarray:
    """Largest rigid-bench speed ratio over the handles at each time (numpy solver)."""
    u = ref.chain(curve, LINKS, np.atleast_1d(np.asarray(times, float)), 1.0)
    return ref.rigid_bench_speeds(curve, u, 1.0).max(axis=0)


def dense_peak(curve: ref.SCurve, window, around: float) -> tuple[float, float]:
    """(largest ratio, time): a global scan every 0.2 s, then 1 ms samples and Brent near the peak.

    The global scan only has to confirm that nothing elsewhere comes close;
    the refinement is bounded to +-2 ms of the best 1 ms sample near ``around``.
    """
    coarse = envelope(curve, sample_grid(*window, 0.2))
    lo, hi = max(window[0], around - 0.25), min(window[1], around + 0.25)
    fine_t = np.linspace(lo, hi, 501)
    fine = envelope(curve, fine_t)
    best = fine_t[np.argmax(fine)]
    found = minimize_scalar(
        lambda t: -envelope(curve, np.array([t]))[0],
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
    return run(SpeedLimitSettings(), out), out


def test_contest_answer_matches_a_dense_independent_search(contest):
    summary, _ = contest
    curve = reference_curve(s_curve(1.7, 4.5, 2.0))
    peak_time = summary["answer"]["time_at_1_m_per_s_s"]
    ratio, moment = dense_peak(curve, supported_window(DRAGON), peak_time)
    assert abs(2.0 / ratio - summary["max_head_speed"]) <= AGREEMENT
    assert abs(moment - peak_time) <= 1e-5
    assert summary["independent"]["max_head_speed_disagreement_m_per_s"] <= AGREEMENT
    assert abs(summary["direct_check"]["difference_from_limit_m_per_s"]) <= 1e-9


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


def test_coarse_sampling_misses_the_fourth_significant_digit(contest):
    summary, _ = contest
    exact = summary["max_head_speed"]
    by_step = {row["step_s"]: row for row in summary["sampling"]}
    tenth = by_step[0.1]["max_head_speed_it_gives_m_per_s"]
    second = by_step[1.0]["max_head_speed_it_gives_m_per_s"]
    assert f"{tenth:.4g}" != f"{exact:.4g}" and f"{tenth:.3g}" == f"{exact:.3g}"
    assert second > tenth > exact  # a sampled maximum can only be too small a ratio


def test_contest_files_are_written(contest):
    summary, out = contest
    assert json.loads((out / "q5.json").read_text("utf-8")) == summary
    assert (out / "q5_speeds.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []


# --- the scaling law -------------------------------------------------------------------------


@pytest.mark.parametrize("speed", [0.5, 1.2462663581574847, 3.0])
def test_every_speed_scales_with_the_head_speed(speed):
    times = np.array([-50.0, 0.0, 9.5, 14.48, 30.0, 100.0])
    slow = turnaround_trajectory(times)
    fast = turnaround_trajectory(times / speed, head_speed=speed)
    np.testing.assert_allclose(fast.speed, speed * slow.speed, rtol=0, atol=1e-12 * speed)
    np.testing.assert_allclose(fast.u, slow.u, rtol=0, atol=1e-11)


# --- other limits and paths, cross-checked the same way ------------------------------------


@pytest.mark.parametrize("limit", [1.5, 2.5])
def test_other_limits_scale_the_answer(limit, contest):
    summary, _ = contest
    result = speed_limit(limit, window=(13.0, 16.0))
    ratio = summary["answer"]["peak_speed_ratio"]
    assert abs(result.max_head_speed - limit / ratio) <= 1e-9
    assert result.disagreement <= AGREEMENT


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


def test_a_kink_is_found_and_named():
    """Handle 3 alone, just before it reaches the tangent point: its ratio peaks at the kink."""
    geometry = s_curve(1.7, 4.5, 2.0)
    peak = speed_peak(geometry, (15.5, 15.65), handles=[3])
    independent = independent_peak(geometry, (15.5, 15.65), handles=[3])
    assert peak.kind == "kink"
    assert (peak.crossing.handle, peak.crossing.joint) == (3, "tangent point")
    assert abs(peak.ratio - independent.ratio) <= 1e-9
    assert abs(peak.time - independent.time) <= 1e-6


def test_a_window_end_is_reported_as_such():
    geometry = s_curve(1.7, 4.5, 2.0)
    peak = speed_peak(geometry, (14.0, 14.45))
    assert peak.kind == "window end" and abs(peak.time - 14.45) <= 1e-7
    assert abs(peak.ratio - envelope(reference_curve(geometry), [14.45])[0]) <= 1e-9


# --- bad input -------------------------------------------------------------------------------


@pytest.mark.parametrize("limit", [0.0, -2.0, math.nan, math.inf, "2", True, None])
def test_bad_limit_is_refused(limit):
    with pytest.raises(ValueError, match="limit"):
        speed_limit(limit)


@pytest.mark.parametrize(
    "window",
    [(10.0, 5.0), (0.0, math.inf), (math.nan, 1.0), (0.0, 400.0), (-2e5, 0.0), (1.0,), "ab"],
)
def test_bad_window_is_refused(window):
    with pytest.raises(ValueError, match="window"):
        speed_limit(2.0, window=window)


def test_window_end_by_rounding_is_accepted():
    latest = supported_window(DRAGON)[1]
    assert check_window((0.0, 369.16)) == (0.0, latest)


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
