"""The ``bench-dragon`` command as a user meets it: files, messages, exit codes."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import openpyxl
import pytest

from experiments.cli import main
from solvers.independent import reference


@pytest.fixture(scope="module")
def q1_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    assert main(["q1", "--quiet", "--out", str(out)]) == 0
    return out


def test_q1_writes_every_file(q1_run):
    names = {p.name for p in q1_run.iterdir()}
    assert names == {"result1.xlsx", "q1_table.md", "q1_table.csv", "q1.json", "q1_dragon.png"}
    assert (q1_run / "q1_dragon.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_q1_summary(q1_run):
    summary = json.loads((q1_run / "q1.json").read_text(encoding="utf-8"))
    assert summary["scenario"] == {
        "pitch": 0.55,
        "start_turn": 16.0,
        "head_speed": 1.0,
        "n_benches": 223,
        "head_length": 3.41,
        "body_length": 2.2,
        "tail_length": 2.2,
        "width": 0.3,
        "hole_offset": 0.275,
        "t_end": 300.0,
        "step": 1.0,
    }
    assert summary["verified"] is True
    assert summary["solver"]["status"] == "Solve_Succeeded"
    assert summary["solver"]["max_link_residual_m"] <= 1e-10
    assert summary["independent_solver_disagreement"]["position_m"] <= 1e-9
    assert {"build", "solve", "speeds"} <= set(summary["seconds"]["solver"])


def test_q1_xlsx_holds_the_independent_solution(q1_run):
    """Every cell of result1.xlsx equals the numpy solver's value rounded to 6 decimals."""
    theta = reference.spiral_chain(
        0.55, np.r_[2.86, np.full(222, 1.65)], np.arange(301.0), 1.0, 32 * math.pi
    )
    x, y = reference.spiral_points(0.55, theta)
    speed = reference.rigid_bench_speeds(0.55, theta, 1.0)
    book = openpyxl.load_workbook(q1_run / "result1.xlsx", read_only=True)
    cells = np.array(list(book["位置"].iter_rows(min_row=2, min_col=2, values_only=True)), float)
    speeds = np.array(list(book["速度"].iter_rows(min_row=2, min_col=2, values_only=True)), float)
    assert cells.shape == (448, 301) and speeds.shape == (224, 301)
    # 6-decimal rounding: within half a unit of the 6th decimal (plus the 1e-9 m agreement).
    assert np.max(np.abs(cells[0::2] - x)) <= 5e-7 + 1e-9
    assert np.max(np.abs(cells[1::2] - y)) <= 5e-7 + 1e-9
    assert np.max(np.abs(speeds - speed)) <= 5e-7 + 1e-9
    assert np.array_equal(cells, np.round(cells, 6))


def test_q1_table_rows(q1_run):
    lines = (q1_run / "q1_table.csv").read_text(encoding="utf-8").splitlines()
    assert lines[0] == ",0 s,60 s,120 s,180 s,240 s,300 s"
    assert lines[1].startswith("龙头x (m),8.800000,")
    assert len(lines) == 1 + 7 * 3


BAD_OPTIONS = [
    ("--pitch", "-0.55", "pitch"),
    ("--pitch", "0", "pitch"),
    ("--pitch", "nan", "--pitch"),
    ("--pitch", "abc", "--pitch"),
    ("--head-speed", "0", "head_speed"),
    ("--start-turn", "1", "start_turn"),
    ("--t-end", "1000", "times must be <="),
    ("--t-end", "-5", "t_end"),
    ("--step", "0", "step"),
]


@pytest.mark.parametrize(("option", "value", "needle"), BAD_OPTIONS)
def test_bad_option_is_one_line_exit_2_and_no_file(tmp_path, bench_dragon, option, value, needle):
    out = tmp_path / "out"
    console = (option, value, needle) == BAD_OPTIONS[0]  # one as the console script
    done = bench_dragon("q1", "--out", str(out), option, value, console=console)
    assert done.returncode == 2
    assert needle in done.stderr
    assert "Traceback" not in done.stderr
    assert not out.exists() or not any(out.iterdir())


def test_output_directory_whose_parent_is_missing(tmp_path, capsys):
    with pytest.raises(SystemExit) as caught:
        main(["q1", "--out", str(tmp_path / "no" / "such")])
    assert caught.value.code == 2
    assert "does not exist" in capsys.readouterr().err


def test_help_explains_options_with_units(capsys):
    with pytest.raises(SystemExit):
        main(["q1", "--help"])
    text = capsys.readouterr().out
    for option, unit in [("--pitch", "m"), ("--head-speed", "m/s"), ("--t-end", "s")]:
        assert option in text and unit in text


BAD_VALUES = [
    ("q2", "--pitch", "-1", "pitch"),
    ("q2", "--pitch", "1e300", "pitch"),
    ("q2", "--head-speed", "nan", "--head-speed"),
    ("q2", "--start-turn", "0", "start_turn"),
    ("q3", "--radius", "-4.5", "radius"),
    ("q3", "--radius", "1e9", "radius"),
    ("q3", "--sweep-step", "0", "sweep_step"),
    ("q3", "--sweep-from", "0.7", "sweep_to"),
    ("q3", "--head-speed", "zero", "--head-speed"),
    ("q4", "--ratio", "0", "ratio"),
    ("q4", "--ratio", "-2", "ratio"),
    ("q4", "--radius", "0.5", "radius"),
    ("q4", "--pitch", "0.2", "pitch"),
    ("q4", "--pitch", "inf", "--pitch"),
    ("q4", "--head-speed", "-1", "head_speed"),
    ("q4", "--radius", "1e300", "radius"),
    ("q3", "--head-speed", "1e300", "head_speed"),
    ("q2", "--head-speed", "1e300", "head_speed"),
    ("q5", "--limit", "0", "limit"),
    ("q5", "--limit", "1e300", "limit"),
    ("q5", "--radius", "1e300", "radius"),
    ("q5", "--ratio", "nan", "--ratio"),
    ("q1", "--step", "abc", "--step"),
    ("q1", "--t-end", "1e300", "step"),
    ("q3", "--n-benches", "1", "n_benches"),
    ("q3", "--n-benches", "2.5", "--n-benches"),
    ("q3", "--width", "-0.3", "width"),
    ("q3", "--hole-offset", "5", "hole_offset"),
]


@pytest.mark.parametrize(("task", "option", "value", "needle"), BAD_VALUES)
def test_every_task_refuses_bad_values(tmp_path, bench_dragon, task, option, value, needle):
    """A one-line message naming the option, exit status 2, no traceback, no file."""
    out = tmp_path / "out"
    console = (task, option, value, needle) == BAD_VALUES[0]  # one as the console script
    done = bench_dragon(task, "--out", str(out), option, value, console=console)
    assert done.returncode == 2, done.stderr
    message = done.stderr.strip().splitlines()[-1]  # after the progress lines or the usage
    assert needle in message
    assert "Traceback" not in done.stderr
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.parametrize("task", ["q1", "q2", "q3", "q4", "all"])
def test_output_path_that_is_a_file(tmp_path, bench_dragon, task):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    done = bench_dragon(task, "--out", str(blocker / "out"), console=task == "q1")
    assert done.returncode == 2
    assert "does not exist" in done.stderr or "not a directory" in done.stderr
    assert "Traceback" not in done.stderr


@pytest.mark.slow
@pytest.mark.parametrize(
    ("delay", "to"), [(0.4, "group"), (0.7, "group"), (0.8, "run"), (2.5, "group"), (4.0, "run")]
)
def test_interrupt_leaves_no_half_written_file(tmp_path, delay, to):
    """Ctrl-C at some moment of a run: exit 130, no temporary file, every file complete.

    A terminal sends it to every process of the run (``group``): q2's drawing
    process then gets it too, while it starts, imports or waits.
    """
    import os
    import signal
    import time

    out = tmp_path / "out"
    run = subprocess.Popen(
        [sys.executable, "-m", "experiments.cli", "q2", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    time.sleep(delay)
    if to == "group":
        os.killpg(run.pid, signal.SIGINT)
    else:
        run.send_signal(signal.SIGINT)
    _, err = run.communicate(timeout=120)
    # 0: it finished before the signal; -SIGINT: it came after the run's last line, and
    # Python ends by the signal itself, which a shell reports as 130 too
    assert run.returncode in (0, 130, -signal.SIGINT), err
    assert "Traceback" not in err
    names = [p.name for p in out.iterdir()] if out.exists() else []
    assert not [n for n in names if n.endswith(".tmp")]
    for name in names:
        if name.endswith(".json"):
            json.loads((out / name).read_text(encoding="utf-8"))
        if name.endswith(".xlsx"):
            openpyxl.load_workbook(out / name, read_only=True).close()


def test_version_names_the_installed_package(capsys):
    from importlib import metadata

    with pytest.raises(SystemExit) as caught:
        main(["--version"])
    assert caught.value.code == 0
    assert capsys.readouterr().out.strip() == f"bench-dragon {metadata.version('bench-dragon')}"


@pytest.mark.parametrize("task", ["q1", "q2", "q3", "q4", "q5", "all"])
def test_every_task_takes_the_dragon_and_a_scenario_file(capsys, task):
    with pytest.raises(SystemExit):
        main([task, "--help"])
    text = capsys.readouterr().out
    for option in ("--n-benches", "--head-length", "--body-length", "--tail-length", "--width"):
        assert option in text, (task, option)
    assert "--hole-offset" in text and "--scenario" in text


def test_all_takes_only_the_dragon_from_a_scenario_file(tmp_path, bench_dragon):
    path = tmp_path / "s.toml"
    path.write_text("pitch = 0.6\n", encoding="utf-8")
    out = tmp_path / "out"
    done = bench_dragon("all", "--scenario", str(path), "--out", str(out))
    assert done.returncode == 2
    assert "unknown key 'pitch'; allowed keys: n_benches, head_length" in done.stderr
    assert not out.exists()


def test_the_defaults_shown_in_help_are_the_resolved_scenarios():
    """``Task.defaults`` reads the field defaults without solving; they must be what runs."""
    from experiments.tasks import BY_NAME

    for task in BY_NAME.values():
        assert task.defaults() == task.section(*task.resolve({})), task.name


def test_ctrl_c_inside_a_casadi_call_is_an_interrupt(monkeypatch, capsys, ctrl_c_in_casadi):
    """CasADi turns Ctrl-C during a solve into a RuntimeError; the CLI still exits with 130."""
    import experiments.cli as cli

    monkeypatch.setattr(cli, "_run_task", ctrl_c_in_casadi)
    assert main(["q2", "--quiet"]) == 130
    assert "interrupted; no partial file was left" in capsys.readouterr().err

    def fail(*_):
        raise RuntimeError("trajectory: Ipopt returned 'Infeasible_Problem_Detected'")

    monkeypatch.setattr(cli, "_run_task", fail)
    assert main(["q2", "--quiet"]) == cli.EXIT_FAILURE  # any other RuntimeError is a failure
