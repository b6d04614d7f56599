"""Scenario files and reproducible runs: TOML in, ``qN.json`` out, and ``qN.json`` in again."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from experiments.cli import main
from experiments.tasks import BY_NAME, TASKS
from solvers.scenario_files import ScenarioFileError, load_scenario

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "variant.toml"


def _without_timings(value):
    """A result JSON with its wall-clock timings removed: everything else must repeat."""
    if isinstance(value, dict):
        return {k: _without_timings(v) for k, v in value.items() if k != "seconds"}
    if isinstance(value, list):
        return [_without_timings(v) for v in value]
    return value


def test_the_example_file_runs_and_its_values_reach_the_json(tmp_path, bench_dragon):
    args = ("q2", "--scenario", str(EXAMPLE), "--out", str(tmp_path), "--quiet")
    done = bench_dragon(*args, console=True, timeout=600)
    assert done.returncode == 0, done.stderr
    summary = json.loads((tmp_path / "q2.json").read_text(encoding="utf-8"))
    scenario = summary["scenario"]
    assert (scenario["pitch"], scenario["head_speed"], scenario["start_turn"]) == (0.58, 1.2, 14.0)
    assert (scenario["n_benches"], scenario["width"]) == (100, 0.32)
    assert scenario["tail_length"] == scenario["body_length"] == 2.0
    assert scenario["head_length"] == 3.41  # not in the file: the contest's value
    assert summary["verified"] is True
    assert not (tmp_path / "result2.xlsx").exists()  # the template holds 224 handles only


def test_options_override_the_file(tmp_path):
    assert (
        main(
            ["q1", "--scenario", str(EXAMPLE), "--pitch", "0.7", "--t-end", "2"]
            + ["--out", str(tmp_path), "--quiet"]
        )
        == 0
    )
    scenario = json.loads((tmp_path / "q1.json").read_text(encoding="utf-8"))["scenario"]
    assert scenario["pitch"] == 0.7 and scenario["head_speed"] == 1.2 and scenario["t_end"] == 2.0


BAD_FILES = [
    ("colour = 'red'\n", "unknown key 'colour'; allowed keys: pitch, start_turn"),
    ("pitch = '0.55'\n", "key 'pitch': pitch must be a finite number in (0, 100] m"),
    ("pitch = -1.0\n", "key 'pitch': pitch must be a finite number in (0, 100] m, got -1.0"),
    ("pitch = nan\n", "key 'pitch'"),
    ("head_speed = inf\n", "key 'head_speed'"),
    ("n_benches = 12.5\n", "key 'n_benches': n_benches must be an integer in [2, 5000]"),
    ("n_benches = true\n", "key 'n_benches'"),
    ("pitch = = 0.5\n", "not valid TOML"),
    ("[dragon]\nn_benches = 3\n", "unknown key 'dragon'"),
    ("t_end = 300\n", "unknown key 't_end'"),  # a q1 key, not one of q2's
]


@pytest.mark.parametrize(("text", "needle"), BAD_FILES)
def test_a_bad_file_is_one_line_exit_2_and_no_output(tmp_path, bench_dragon, text, needle):
    path = tmp_path / "bad.toml"
    path.write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    console = (text, needle) == BAD_FILES[0]  # one case as the console script (conftest)
    done = bench_dragon("q2", "--scenario", str(path), "--out", str(out), console=console)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and str(path) in lines[0], done.stderr
    assert not out.exists()


def test_a_missing_file_and_bad_json(tmp_path, capsys):
    """Refused by name with exit code 2 and nothing written (in this process: the
    console script's own process is tested by the other files' runs)."""
    from experiments.cli import main

    out = tmp_path / "out"
    bad = tmp_path / "bad.json"
    bad.write_text("{pitch: 1}", encoding="utf-8")
    nan = tmp_path / "nan.json"
    nan.write_text('{"scenario": {"pitch": NaN}}', encoding="utf-8")
    for path, needle in (
        (tmp_path / "nope.toml", "does not exist"),
        (bad, "not valid JSON"),
        (nan, "key 'pitch'"),
    ):
        assert main(["q1", "--scenario", str(path), "--out", str(out)]) == 2, needle
        assert needle in capsys.readouterr().err and not out.exists()


KEY_VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**6), max_value=10**6),
    st.booleans(),
    st.text(max_size=5),
    st.none(),
)


@settings(max_examples=150, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(
    key=st.sampled_from([*BY_NAME["q1"].specs(), "bogus", "Pitch", ""]),
    value=KEY_VALUES,
)
def test_fuzzed_values_are_accepted_checked_or_refused_by_name(key, value):
    """Any key and value: a checked value of the field's kind, or a ScenarioFileError naming it."""
    specs = BY_NAME["q1"].specs()
    try:
        checked = _check({key: value}, specs)
    except ScenarioFileError as error:
        assert repr(key) in str(error)
        return
    spec = specs[key]
    got = checked[key]
    assert isinstance(got, spec["kind"])
    if spec["kind"] is not bool:
        assert math.isfinite(got) and spec["low"] <= got <= spec["high"]


def _check(values, specs):
    from solvers.scenario_files import check_scenario_values

    return check_scenario_values(values, specs, "fuzz.toml")


def test_load_scenario_reads_toml_and_the_section_of_a_result(tmp_path):
    specs = BY_NAME["q4"].specs()
    toml = tmp_path / "s.toml"
    toml.write_text("ratio = 1.5\nn_benches = 30\n", encoding="utf-8")
    assert load_scenario(toml, specs) == {"ratio": 1.5, "n_benches": 30}
    result = tmp_path / "q4.json"
    result.write_text(json.dumps({"task": "q4", "scenario": {"ratio": 1.5}}), encoding="utf-8")
    assert load_scenario(result, specs) == {"ratio": 1.5}


@pytest.mark.slow
@pytest.mark.parametrize("task", [task.name for task in TASKS])
def test_a_result_json_repeats_its_run_exactly(tmp_path, small_results, bench_dragon, task):
    """``bench-dragon qN --scenario qN.json`` gives the same numbers, to the last bit."""
    first, second = small_results[task], tmp_path / "second"
    args = (task, "--scenario", str(first / f"{task}.json"), "--out", str(second), "--quiet")
    again = bench_dragon(*args, console=True, timeout=600)
    assert again.returncode == 0, again.stderr
    one, two = (
        json.loads((d / f"{task}.json").read_text(encoding="utf-8")) for d in (first, second)
    )
    assert one["scenario"] == two["scenario"]
    assert set(one["scenario"]) == set(BY_NAME[task].specs())
    assert _without_timings(one) == _without_timings(two)
