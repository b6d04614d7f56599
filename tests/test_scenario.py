"""The scenario API: one value per variant, validated at once, verified results, one import."""

from __future__ import annotations

import dataclasses
import math
import pickle
import subprocess
import sys

import numpy as np
import pytest

from solvers import CoilingScenario, Dragon, TurnaroundScenario
from solvers.independent import reference

SMALL = Dragon(n_benches=12)


def test_scenarios_are_frozen_hashable_comparable_values():
    a, b = CoilingScenario(), CoilingScenario(pitch=0.55, start_turn=16, head_speed=1)
    assert a == b and hash(a) == hash(b)  # 16 and 16.0 are the same scenario
    assert isinstance(b.start_turn, float)
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.pitch = 0.6
    assert {a, b, CoilingScenario(pitch=0.6)} == {a, CoilingScenario(pitch=0.6)}
    turn = TurnaroundScenario()
    assert pickle.loads(pickle.dumps(turn)) == turn
    assert pickle.loads(pickle.dumps(a)) == a


def test_replace_changes_one_field_and_reaches_into_the_dragon():
    base = CoilingScenario()
    later = base.replace(head_speed=1.5, n_benches=100)
    assert later.head_speed == 1.5 and later.dragon.n_benches == 100
    assert later.pitch == base.pitch and later.dragon.head_length == base.dragon.head_length
    assert base.head_speed == 1.0  # the original is untouched
    assert dataclasses.replace(base, pitch=0.6) == base.replace(pitch=0.6)


@pytest.mark.parametrize(
    ("kind", "field", "value", "range_text"),
    [
        (CoilingScenario, "pitch", -0.55, "(0, 100] m"),
        (CoilingScenario, "pitch", math.nan, "(0, 100] m"),
        (CoilingScenario, "pitch", "0.55", "(0, 100] m"),
        (CoilingScenario, "head_speed", True, "(0, 100] m/s"),
        (CoilingScenario, "head_speed", 0, "(0, 100] m/s"),
        (CoilingScenario, "start_turn", 1e9, "(0, 10000] turns"),
        (TurnaroundScenario, "radius", -1, "(0, 1000] m"),
        (TurnaroundScenario, "ratio", 0, "> 0"),
        (TurnaroundScenario, "pitch", math.inf, "(0, 100] m"),
    ],
)
def test_a_bad_field_raises_at_construction_naming_it_and_its_range(kind, field, value, range_text):
    with pytest.raises(ValueError) as caught:
        kind(**{field: value})
    message = str(caught.value)
    assert message.startswith(f"{field} must be") and range_text in message


def test_cross_field_checks_name_the_field():
    with pytest.raises(ValueError, match="start_turn must be >= 2.35"):
        CoilingScenario(start_turn=1.0)  # inside the half-turn radius (2.86 - 0.275) / 2 / 0.55
    with pytest.raises(ValueError, match="radius"):
        TurnaroundScenario(radius=0.5)
    with pytest.raises(ValueError, match="n_benches must be an integer in"):
        CoilingScenario().replace(n_benches=1)
    with pytest.raises(ValueError, match="dragon must be a Dragon"):
        CoilingScenario(dragon={"n_benches": 3})


def test_the_tail_follows_the_body_unless_given():
    assert CoilingScenario.from_flat({"body_length": 2.0}).dragon.tail_length == 2.0
    assert CoilingScenario.from_flat(
        {"body_length": 2.0, "tail_length": 2.5}
    ).dragon.tail_length == (2.5)
    with pytest.raises(ValueError, match="unknown key 'colour'.*allowed: pitch, start_turn"):
        CoilingScenario.from_flat({"colour": "red"})


def test_motion_is_verified_by_default_and_matches_the_numpy_solver():
    scenario = CoilingScenario(pitch=0.6, head_speed=1.3, dragon=SMALL)
    times = np.array([0.0, 10.0, 55.5])
    result = scenario.motion(times)
    assert result.verified and result.scenario is scenario
    assert result.checks["position_m"] <= 1e-9 and result.checks["speed_m_per_s"] <= 1e-9
    # the expected values: the handle-by-handle solver, which shares no code with the NLP
    theta = reference.spiral_chain(0.6, np.asarray(SMALL.link_lengths), times, 1.3, 32 * math.pi)
    x, y = reference.spiral_points(0.6, theta)
    assert np.max(np.hypot(result.x - x, result.y - y)) <= 1e-9
    # the head at t = 0, by hand: polar angle 32 pi on r = 0.6 theta / (2 pi), on +x
    assert result.x[0, 0] == pytest.approx(16 * 0.6, abs=1e-12)
    assert result.y[0, 0] == pytest.approx(0.0, abs=1e-12)


def test_verify_false_says_so():
    result = CoilingScenario(dragon=SMALL).motion([0.0, 1.0], verify=False)
    assert result.verified is False and dict(result.checks) == {}
    assert result.answer.x.shape == (SMALL.n_handles, 2)


def test_turnaround_motion_and_clearance_on_a_small_dragon():
    scenario = TurnaroundScenario(dragon=SMALL)
    earliest, latest = scenario.supported_times()
    assert latest == pytest.approx(float(SMALL.link_lengths.sum()))  # the tail still outside
    result = scenario.motion([-5.0, 0.0, 5.0])
    assert result.verified and result.checks["position_m"] <= 1e-9
    assert result.u[0, 1] == pytest.approx(0.0, abs=1e-12)  # t = 0: the head at the entry
    clearance = scenario.clearance((-5.0, 5.0))
    assert clearance.verified and clearance.checks["certified_min_gap_m"] > 0


def test_one_import_line_and_no_casadi_until_a_scenario_is_used():
    code = (
        "import sys, solvers\n"
        "assert 'casadi' not in sys.modules, 'importing solvers loaded casadi'\n"
        "from solvers import CoilingScenario\n"
        "print(CoilingScenario().pitch)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "0.55"
