"""Shared fixtures: small dragons for the fast tier, and runs made once per session.

The ``slow`` marker (registered in ``pyproject.toml``) marks what needs contest-scale runs;
``python -m pytest -m "not slow"`` is the fast tier a developer runs while working.
"""

from __future__ import annotations

import fcntl
import gc
import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from experiments.allocator import keep_freed_memory
from formulation.dragon import Dragon

ROOT = Path(__file__).resolve().parents[1]

SMALL_DRAGON = Dragon(n_benches=10)
"""Ten of the contest's benches: every task runs on it in about a second."""

SMALL_RUNS: dict[str, list[str]] = {
    "q1": ["--n-benches", "20", "--pitch", "0.6", "--t-end", "30", "--step", "0.5"],
    "q2": ["--n-benches", "30", "--head-speed", "1.7", "--width", "0.31"],
    "q3": ["--n-benches", "25", "--sweep-from", "0.40", "--sweep-to", "0.50"]
    + ["--sweep-step", "0.02", "--no-bisect"],
    "q4": ["--n-benches", "30", "--ratio", "1.6"],
    "q5": ["--n-benches", "30", "--ratio", "1.8", "--limit", "2.5"],
}
"""CLI options of one small, non-default run of every task (each a few seconds)."""


HEAVIEST_FIRST = (
    "test_turnaround_design.py",
    "test_design_independent.py",
    "test_docs.py",
    "test_viewer.py",
    "test_min_pitch.py",
    "test_scenario_files.py",
    "test_notebooks.py",
    "test_study.py",
    "test_certificate.py",
    "test_site_offline.py",
    "test_soak.py",
    "test_termination.py",
    "test_speed_limit.py",
    "test_cli.py",
    "test_drawing.py",
    "test_writers.py",
    "test_turnaround.py",
    "test_run_all.py",
    "test_separation.py",
    "test_tools.py",
)
"""Test files that take longest (full suite, then fast tier), longest first; the rest follow.

The files handed out last decide how long one worker waits for the other at the end,
so the list goes on down to the files of a few seconds (the rest take under two)."""


YOUNG_OBJECTS = 50_000
"""Objects allocated between two collections of the young generation (Python's default: 700).

Each full collection walks every object a test process has imported (CasADi, matplotlib,
openpyxl, dask: over half a million), and reading a contest xlsx makes some 10^5 cell
objects, so at the default the two test processes spent about 10 s of CPU in the collector
over the suite; with this, 1.9 s (timed by a ``gc.callbacks`` hook). Only the tests'
own processes: what a test starts (``bench-dragon``, pool workers) runs as a user's does.
"""


def pytest_configure(config: pytest.Config) -> None:
    """The suite's processes raise glibc's thresholds from the start, as ``bench-dragon`` does.

    The tests that call ``experiments.cli.main`` in this process raise them
    (:mod:`experiments.allocator`), and from then on the processes a test
    starts inherit them: set here, before pytest-xdist starts its workers,
    every test runs with them whatever the order the tests are run in.

    They also collect garbage less often (:data:`YOUNG_OBJECTS`).
    """
    keep_freed_memory()
    gc.set_threshold(YOUNG_OBJECTS, *gc.get_threshold()[1:])


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Run the longest test files first, each file's tests in their order.

    pytest-xdist (``--dist loadfile --no-loadscope-reorder``, pyproject.toml)
    hands whole files to the workers in this order: two to each at the start,
    then one more to each worker that runs low. A long file handed out last
    would keep one worker busy while the other waits. Its own default order
    (most tests first) put the design tests, few and long, near the end.
    """
    rank = {name: k for k, name in enumerate(HEAVIEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable


@pytest.fixture
def small_dragon() -> Dragon:
    return SMALL_DRAGON


def _made_once(tmp_path_factory, name: str, make) -> Path:
    """``<shared>/<name>``, made by ``make(root)`` once per test session.

    With pytest-xdist the directory is shared by all workers of the session:
    the first to need it makes it (under a lock) in the directory the workers
    share, the others wait for it and read it. ``make`` returns the errors
    (empty: it succeeded); every worker reports the first one's failure at once.
    """
    base = tmp_path_factory.getbasetemp()
    shared = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    root = shared / name
    with open(shared / f"{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (root / "complete").exists() and not (root / "failed").exists():
            root.mkdir(parents=True, exist_ok=True)
            errors = make(root)
            (root / ("failed" if errors else "complete")).write_text(errors, encoding="utf-8")
    if (root / "failed").exists():
        pytest.fail((root / "failed").read_text(encoding="utf-8"))
    return root


@pytest.fixture(scope="session")
def small_results(tmp_path_factory) -> dict[str, Path]:
    """Task name -> the output directory of its :data:`SMALL_RUNS` run, made once per session.

    Each is a separate ``bench-dragon`` process, as a user runs it; they run side
    by side, once for all the workers (:func:`_made_once`).
    """
    root = _made_once(tmp_path_factory, "small-runs", _run_small)
    return {task: root / task for task in SMALL_RUNS}


def _run_small(root: Path) -> str:
    """Every :data:`SMALL_RUNS` run into ``root / task``, side by side; the failed runs' errors."""
    runs = {}
    for task, options in SMALL_RUNS.items():
        out = root / task
        out.mkdir(parents=True, exist_ok=True)
        command = [sys.executable, "-m", "experiments.cli", task, *options, "--out", str(out)]
        pipes = {"stdout": subprocess.PIPE, "stderr": subprocess.PIPE}
        runs[task] = subprocess.Popen([*command, "--quiet"], text=True, cwd=ROOT, **pipes)
    errors = [f"{task}: {run.communicate()[1]}" for task, run in runs.items()]
    return "\n".join(
        error for error, run in zip(errors, runs.values(), strict=True) if run.returncode
    )


@pytest.fixture
def bench_dragon(capfd):
    """``bench_dragon(*args, console=False)``: ``bench-dragon ARGS``'s exit status and output.

    With ``console=True`` it is the console script in its own process, as a user
    runs it. Otherwise it is ``experiments.cli.main(args)`` in this process: the
    function the console script ends with (``sys.exit(main())``), so the same
    exit status and messages, without a Python start-up (about 0.5 s) per case.
    The warnings a script would print go to its stderr here too (Python's
    default filters hide the deprecations), and an uncaught error fails the test
    where the script would print a traceback; what C code writes to the file
    descriptors is caught too (``capfd``). Each parametrized test of the
    command's refusals runs one case as the console script, the others here.

    Returns a :class:`subprocess.CompletedProcess` (``returncode``, ``stdout``,
    ``stderr``).
    """

    def run(*args: str, console: bool = False, timeout: float = 300) -> subprocess.CompletedProcess:
        command = [sys.executable, "-m", "experiments.cli", *args]
        if console:
            return subprocess.run(
                command, capture_output=True, text=True, timeout=timeout, cwd=ROOT
            )
        from experiments.cli import main

        capfd.readouterr()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            for category in (DeprecationWarning, PendingDeprecationWarning):
                warnings.simplefilter("ignore", category)
            try:
                code = main(list(args))
            except SystemExit as stop:  # argparse's refusals
                code = 0 if stop.code is None else stop.code if isinstance(stop.code, int) else 1
        out, err = capfd.readouterr()
        err += "".join(
            warnings.formatwarning(w.message, w.category, w.filename, w.lineno, w.line)
            for w in caught
        )
        return subprocess.CompletedProcess(command, code, out, err)

    return run


@pytest.fixture(scope="session")
def docs_site(tmp_path_factory) -> Path:
    """The docs site, built by ``mkdocs build --strict`` once per session (all workers).

    Skipped if mkdocs, mkdocs-material or pymdown-extensions is not installed
    (``pip install -e '.[test]'``).
    """
    for module in ("mkdocs", "material", "pymdownx"):
        pytest.importorskip(module)
    return _made_once(tmp_path_factory, "docs-site", _build_site) / "site"


def _build_site(root: Path) -> str:
    build = subprocess.run(
        # not --quiet: it hides the warnings that --strict counts, and the build then passes
        [sys.executable, "-m", "mkdocs", "build", "--strict"]
        + ["--config-file", str(ROOT / "mkdocs.yml"), "--site-dir", str(root / "site")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    if build.returncode:
        return f"mkdocs build --strict failed:\n{(build.stdout + build.stderr)[-4000:]}"
    return ""


def _ctrl_c_in_casadi(*_) -> None:
    """Ctrl-C inside a CasADi call: CasADi raises its RuntimeError naming KeyboardInterrupt."""
    import casadi as ca

    class Interrupted(ca.Callback):
        def __init__(self) -> None:
            ca.Callback.__init__(self)
            self.construct("interrupted", {})

        def eval(self, arg):
            raise KeyboardInterrupt

    stop = Interrupted()
    x = ca.MX.sym("x")
    ca.Function("solve", [x], [2 * stop(x)])(1.0)


@pytest.fixture
def ctrl_c_in_casadi():
    """A function that, called with any arguments, is interrupted inside a CasADi call."""
    return _ctrl_c_in_casadi
