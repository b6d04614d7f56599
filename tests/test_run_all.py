"""The summary of ``bench-dragon all``: answers and links from the tasks' own outputs."""

from __future__ import annotations

import importlib
import inspect

from experiments.run_all import summary_markdown
from experiments.tasks import TASKS


def test_summary_lists_answers_tables_and_files(tmp_path):
    (tmp_path / "q2_table.md").write_text("| | 412.473838 s |\n| :--- | ---: |\n", encoding="utf-8")
    (tmp_path / "q2_contact.png").write_bytes(b"png")
    (tmp_path / "result2.xlsx").write_bytes(b"xlsx")
    summaries = {
        "q2": {"termination_time": 412.4738376828, "contact": {"benches": [0, 8]}},
        "q3": {"min_pitch": 0.450337393},
    }
    text = summary_markdown(summaries, tmp_path)
    assert "| 2 | termination at t = 412.473838 s (benches 0 and 8 touch) |" in text
    assert "| 3 | smallest pitch 0.450337 m |" in text
    assert "| | 412.473838 s |" in text  # the task's own table, copied
    assert "[result2.xlsx](result2.xlsx)" in text and "![q2_contact.png](q2_contact.png)" in text
    assert "Task 1" not in text  # no q1 summary given: no section


def test_every_task_script_is_found_and_runs_a_scenario():
    assert [task.name for task in TASKS] == ["q1", "q2", "q3", "q4", "q5"]
    for task in TASKS:
        module = importlib.import_module(task.module)
        names = list(inspect.signature(module.run).parameters)
        assert len(names) == 4 and names[0] == "scenario" and names[2:] == ["out", "progress"]


def test_animation_is_a_gif_and_bad_settings_are_refused(tmp_path):
    import pytest

    from experiments.animate import AnimationSettings, run

    summary = run(AnimationSettings("q4", frames=3, fps=5), tmp_path)
    assert summary["files"][0] == "q4_turnaround.gif"
    assert (tmp_path / "q4_turnaround.gif").read_bytes()[:6] in (b"GIF89a", b"GIF87a")
    from PIL import Image  # matplotlib's own dependency

    with Image.open(tmp_path / "q4_turnaround.gif") as gif:
        assert gif.n_frames == 3  # one per frame, each drawn once
    assert summary["from_s"] == -100.0 and summary["to_s"] == 100.0
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
    for bad in (AnimationSettings("q3"), AnimationSettings(frames=1), AnimationSettings(fps=0)):
        with pytest.raises(ValueError):
            run(bad, tmp_path)


def test_every_figure_in_the_docs_is_written_by_an_experiment_script():
    """No hand-drawn figure: each one the docs show is named by a script that saves it."""
    from pathlib import Path

    from experiments.docs_figures import figures_shown

    scripts = " ".join(p.read_text("utf-8") for p in Path("experiments").glob("*.py"))
    shown = figures_shown()
    assert {"q1_dragon.png", "q2_gap.png", "q3_pitch_sweep.png"} <= shown
    for name in shown:
        stem = name.removesuffix(".png")
        assert f'"{name}"' in scripts or f"{stem}" in scripts, name


def test_local_pool_runs_jobs_here_or_in_fresh_processes_with_the_same_results():
    """One worker runs each job at once in this process; more spawn processes."""
    import math
    from concurrent.futures import ProcessPoolExecutor

    import pytest

    from experiments.pools import InProcess, local_pool

    with local_pool(1) as here:
        assert isinstance(here, InProcess)
        assert here.submit(math.hypot, 3.0, 4.0).result() == 5.0
        failed = here.submit(math.sqrt, -1.0)
        with pytest.raises(ValueError, match="math domain error"):
            failed.result()
    with local_pool(2) as pool:
        assert isinstance(pool, ProcessPoolExecutor)
        assert pool.submit(math.hypot, 3.0, 4.0).result() == 5.0


def _nested_pool_kind() -> str:
    from experiments.pools import local_pool

    with local_pool(2) as pool:
        return type(pool).__name__


def test_a_pool_inside_a_pool_worker_runs_its_jobs_in_that_worker():
    """The outer pool keeps the cores busy: a nested pool spawns nothing (bench-dragon all, q4)."""
    from experiments.pools import local_pool

    assert _nested_pool_kind() == "ProcessPoolExecutor"  # here, outside any pool
    with local_pool(2) as pool:
        assert pool.submit(_nested_pool_kind).result() == "InProcess"


def _raise_solve_error() -> None:
    from solvers.numerics.ipopt import SolveError

    raise SolveError("trajectory: Ipopt returned 'Infeasible_Problem_Detected'", "Infeasible", 0.5)


def test_every_project_error_crosses_a_process_pool_intact():
    """A failure in a pool's worker reaches the caller as itself, not as a broken pool."""
    import importlib
    import inspect
    import pickle

    import pytest

    from experiments.pools import local_pool
    from solvers.numerics.ipopt import SolveError

    modules = [
        "solvers.tasks.min_pitch",
        "solvers.tasks.turnaround_design",
        "solvers.tasks.clearance",
        "solvers.tasks.termination",
        "solvers.tasks.shortest_turnaround",
        "solvers.independent.certificate",
        "solvers.numerics.initial_guess",
        "solvers.numerics.ipopt",
        "solvers.numerics.verification",
        "solvers.numerics.roots",
        "solvers.scenario_files",
        "experiments.design",
    ]
    found = []
    for name in modules:
        module = importlib.import_module(name)
        for _, cls in inspect.getmembers(module, inspect.isclass):
            if issubclass(cls, Exception) and cls.__module__ == name:
                found.append(cls)
    assert len(found) >= 14
    for cls in found:
        own = cls.__dict__.get("__init__")  # the classes with arguments of their own
        count = len(inspect.signature(own).parameters) - 1 if own else 1
        args = ("a message", "a status", 0.25) if cls is SolveError else (1.5, 0.8)
        error = cls(*args[:count]) if count > 1 else cls("a message")
        copy = pickle.loads(pickle.dumps(error))
        assert type(copy) is cls and str(copy) == str(error), cls
        assert vars(copy) == vars(error), cls
    with local_pool(2) as pool, pytest.raises(SolveError, match="Infeasible_Problem") as caught:
        pool.submit(_raise_solve_error).result()
    assert (caught.value.status, caught.value.residual) == ("Infeasible", 0.5)


def _sleep_and_mark(path: str) -> None:
    import pathlib
    import time

    time.sleep(0.4)
    pathlib.Path(path).touch()


def test_an_abandoned_pool_runs_nothing_more(tmp_path):
    """Ctrl-C in the caller: queued jobs are cancelled and running ones ended, at once."""
    import time

    from experiments.pools import abandon, local_pool

    marks = [tmp_path / f"job-{k}" for k in range(6)]
    with local_pool(2) as pool:
        jobs = [pool.submit(_sleep_and_mark, str(mark)) for mark in marks]
        jobs[0].result()  # the first two have run, the other four wait
        started = time.perf_counter()
        abandon(pool)
    assert time.perf_counter() - started < 0.35  # not another 0.4 s per queued pair
    time.sleep(0.6)  # a job that went on would have marked its file by now
    assert marks[0].exists() and sum(mark.exists() for mark in marks) <= 2


def test_finish_ends_idle_workers_at_once_and_waits_for_a_running_job(tmp_path):
    """Every job ended: the workers are ended (SIGTERM), not let go to finalize their
    interpreters (exit code 0). A job still running is waited for, and ends normally."""
    import signal

    import pytest

    from experiments.pools import SIDE_BY_SIDE, finish, local_pool

    if SIDE_BY_SIDE < 2:
        pytest.skip("one core: no process beside this one")
    for running in (False, True):
        mark = tmp_path / f"running-{running}"
        pool = local_pool(2)
        jobs = [pool.submit(_sleep_and_mark, str(mark))]
        if not running:
            jobs[0].result()
        workers = list(pool._processes.values())  # CPython's attribute, as abandon uses it
        finish(pool, jobs)
        assert mark.exists() and jobs[0].result() is None
        codes = {worker.exitcode for worker in workers}
        assert codes == ({0} if running else {-signal.SIGTERM}), (running, codes)


def _figures_imported() -> bool:
    import sys

    return "matplotlib.pyplot" in sys.modules


def test_a_side_process_imports_its_modules_as_it_starts_and_a_failed_import_breaks_nothing():
    import pytest

    from experiments.pools import SIDE_BY_SIDE, side_process

    if SIDE_BY_SIDE < 2:
        pytest.skip("one core: no process beside this one")
    with side_process(imports=("experiments.figures",)) as pool:
        assert pool.submit(_figures_imported).result() is True
    with side_process(imports=("experiments.no_such_module",)) as pool:
        assert pool.submit(_figures_imported).result() is False


def _interrupted() -> None:
    raise KeyboardInterrupt


def test_ctrl_c_in_a_job_run_here_stops_the_caller_at_once():
    """Not kept for result() (bench-dragon all on one core, q2's figures there)."""
    import pytest

    from experiments.pools import InProcess

    with pytest.raises(KeyboardInterrupt):
        InProcess().submit(_interrupted)
