"""Random valid-looking scenarios on small dragons, for every task: checked answer or named error.

Each example either returns a result whose independent checks ran and passed
(and whose numbers are finite), or raises one of the project's named errors
with a message: a ``ValueError`` naming what is wrong, or one of the
solvers' own ``RuntimeError`` classes (a solver status, a failed
cross-check, no contact). Anything else (a bare ``RuntimeError``, an
``IndexError``, a NaN in an answer) fails the test. Examples are drawn
deterministically (``derandomize``), so CI sees the same ones every run.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from solvers import CoilingScenario, Dragon, TurnaroundScenario

SOAK = settings(
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)

dragons = st.builds(
    Dragon,
    n_benches=st.integers(8, 40),
    head_length=st.floats(2.0, 4.0),
    body_length=st.floats(1.2, 2.6),
    tail_length=st.floats(1.2, 2.6),
    width=st.floats(0.15, 0.4),
    hole_offset=st.floats(0.15, 0.3),
)


def named(error: BaseException) -> bool:
    """True if ``error`` is one the project raises on purpose, with a message."""
    if not str(error).strip():
        return False
    if isinstance(error, ValueError):
        return True
    module = type(error).__module__
    return isinstance(error, RuntimeError) and module.split(".")[0] in ("solvers", "formulation")


def attempt(make, run):
    """Build the scenario and run the task; return the result, or None after a named error."""
    try:
        scenario = make()
        return run(scenario)
    except Exception as error:  # noqa: BLE001 - the point is to look at every kind
        assert named(error), f"{type(error).__module__}.{type(error).__name__}: {error}"
        return None


def finite(*values: float) -> bool:
    return all(np.all(np.isfinite(np.asarray(v, float))) for v in values)


@settings(SOAK, max_examples=30)
@given(
    dragon=dragons,
    pitch=st.floats(0.3, 2.0),
    start_turn=st.floats(2.0, 20.0),
    head_speed=st.floats(0.2, 3.0),
    fraction=st.floats(0.0, 1.0),
)
def test_soak_coiling_motion(dragon, pitch, start_turn, head_speed, fraction):
    def run(scenario):
        when = fraction * scenario.reachable_time()
        return scenario.motion([0.0, when])

    result = attempt(lambda: CoilingScenario(pitch, start_turn, head_speed, dragon), run)
    if result is not None:
        assert result.verified and result.checks["position_m"] <= 1e-9
        assert finite(result.x, result.y, result.speed)


@pytest.mark.slow
@settings(SOAK, max_examples=20)
@given(
    dragon=dragons,
    pitch=st.floats(0.35, 0.6),
    start_turn=st.floats(6.0, 16.0),
    head_speed=st.floats(0.5, 2.0),
)
def test_soak_termination(dragon, pitch, start_turn, head_speed):
    result = attempt(
        lambda: CoilingScenario(pitch, start_turn, head_speed, dragon), lambda s: s.termination()
    )
    if result is not None:
        assert result.verified and result.checks["position_m"] <= 1e-9
        assert 0 <= result.time <= result.scenario.reachable_time()
        assert abs(result.contact_gap) <= 1e-8 and finite(result.time)


@pytest.mark.slow
@settings(SOAK, max_examples=6)
@given(
    dragon=dragons,
    low=st.floats(0.2, 0.35),
    radius=st.floats(3.5, 6.0),
)
def test_soak_min_pitch(dragon, low, radius):
    def run(scenario):
        return scenario.min_pitch(
            radius=radius, sweep_from=low, sweep_to=low + 0.3, sweep_step=0.05
        )

    result = attempt(lambda: CoilingScenario(dragon=dragon), run)
    if result is not None:
        assert low <= result.pitch <= low + 0.3 and finite(result.pitch)
        assert result.verified  # the bisection ran and agreed (else MinPitchError)


@pytest.mark.slow
@settings(SOAK, max_examples=15)
@given(
    dragon=dragons,
    pitch=st.floats(0.8, 2.5),
    radius=st.floats(2.5, 6.0),
    ratio=st.floats(0.6, 3.0),
    head_speed=st.floats(0.5, 2.0),
    moment=st.floats(-1.0, 1.0),
)
def test_soak_turnaround_motion_and_clearance(dragon, pitch, radius, ratio, head_speed, moment):
    def run(scenario):
        earliest, latest = scenario.supported_times()
        t = moment * (latest if moment > 0 else min(-earliest, 60.0))
        motion = scenario.motion([t])
        window = (max(earliest, -20.0), min(latest, 20.0))
        return motion, scenario.clearance(window)

    found = attempt(lambda: TurnaroundScenario(pitch, radius, ratio, head_speed, dragon), run)
    if found is not None:
        motion, clearance = found
        assert motion.verified and motion.checks["position_m"] <= 1e-9
        assert finite(motion.x, motion.speed)
        assert clearance.checks["certified_min_gap_m"] > 0


@pytest.mark.slow
@settings(SOAK, max_examples=6)
@given(
    dragon=dragons,
    pitch=st.floats(1.2, 2.5),
    radius=st.floats(3.5, 6.0),
    ratio=st.floats(1.0, 3.0),
    limit=st.floats(1.5, 4.0),
)
def test_soak_speed_limit(dragon, pitch, radius, ratio, limit):
    result = attempt(
        lambda: TurnaroundScenario(pitch, radius, ratio, dragon=dragon),
        lambda s: s.speed_limit(limit),
    )
    if result is not None:
        assert result.verified and result.checks["independent_minus_nlp_m_per_s"] <= 1e-6
        assert 0 < result.max_head_speed <= limit and math.isfinite(result.max_head_speed)
