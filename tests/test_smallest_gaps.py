"""The gap figures' smallest gap over all pairs, and the approach figure's data."""

from __future__ import annotations

import math

import numpy as np
import pytest

from formulation.dragon import CONTEST_DRAGON
from solvers.independent import rectangles
from solvers.independent.certificate import spiral_motion
from solvers.tasks.min_pitch import approach_end


def _every_pair(motion, dragon, times: np.ndarray) -> np.ndarray:
    """Smallest exact signed distance over every non-adjacent pair, no screening."""
    x, y, _, _ = motion(times)
    corners = rectangles.bench_corners(x, y, dragon)  # (bench, time, 4, 2)
    i, j = np.triu_indices(dragon.n_benches, k=2)
    return np.array(
        [rectangles.signed_distance(corners[i, k], corners[j, k]).distance.min() for k in
         range(times.size)]
    )  # fmt: skip


@pytest.mark.parametrize("pitch", [0.55, 0.45])
def test_the_screened_smallest_gap_is_the_exact_one_wherever_it_is_small(pitch) -> None:
    """Before, at and after the contest's first contact (pitch 0.55 m, 412.47 s) and on the
    approach at 0.45 m: every pair's exact signed distance, unscreened, gives the same
    smallest gap where it is below 1 cm, and never a smaller one."""
    from experiments.smallest_gaps import smallest_gaps

    motion = spiral_motion(pitch, 1.0, 2 * math.pi * 16, CONTEST_DRAGON)
    end = 412.5 if pitch == 0.55 else approach_end(pitch, 4.5, 16.0, 1.0)
    times = np.linspace(end - 20.0, end, 21)
    screened = smallest_gaps(motion, CONTEST_DRAGON, times)
    exact = _every_pair(motion, CONTEST_DRAGON, times)
    small = exact < 0.01
    assert small.any() and (~small).any()
    assert np.all(np.abs(screened[small] - exact[small]) <= 1e-12)
    assert np.all(screened <= exact + 1e-12)  # separating axes: a lower bound elsewhere


def test_the_approach_ends_with_the_head_on_the_disc() -> None:
    """The approach figure's last point: the head's front handle at the disc's radius, and
    the smallest gap there that of every pair."""
    from experiments.smallest_gaps import approach_gaps

    end = approach_end(0.5, 4.5, 16.0, 1.0)
    radius, gaps = approach_gaps(0.5, 16.0, 1.0, CONTEST_DRAGON, end)
    assert radius.shape == gaps.shape and radius.size == 2001
    assert radius[-1] == pytest.approx(4.5, abs=1e-9)
    assert np.all(np.diff(radius) < 0)  # coiling in
    motion = spiral_motion(0.5, 1.0, 2 * math.pi * 16, CONTEST_DRAGON)
    assert gaps[-1] <= _every_pair(motion, CONTEST_DRAGON, np.array([end]))[0] + 1e-12


def test_the_gaps_module_loads_neither_matplotlib_nor_casadi() -> None:
    """It runs in q3's certifying worker while the figures are drawn: a fresh interpreter
    that imports it has loaded neither."""
    import subprocess
    import sys

    probe = "import sys, experiments.smallest_gaps as g; print(*(m in sys.modules for m in ("
    probe += "'matplotlib', 'casadi')))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
