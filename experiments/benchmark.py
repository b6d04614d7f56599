"""Speed measurements: ``python -m experiments.benchmark [--repeat N] [--json FILE]``.

Medians of several runs, because this machine is shared and noisy; targets are
printed beside the medians, and ratios compare with a plain-numpy yardstick.
Timed tests are avoided on purpose: the targets live here.

``--against REV`` measures a change: every case that runs as a command (the end-to-end
runs and the test tiers) runs alternately in this checkout and in a temporary git
worktree of revision ``REV``, with the same Python, and the ratio of the medians is
printed. A shared machine's speed drifts from minute to minute, often by more than
a change gains; runs taken in turns share the drift.

Each tree's packages are byte-compiled first (:func:`byte_compile`), so that the cases
measure what a user's second run takes even where Python may not write its bytecode.
"""

from __future__ import annotations

import argparse
import math
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from experiments.atomic import atomic_write_json
from formulation.dragon import Dragon
from formulation.paths import ArchimedeanSpiral
from solvers.independent import reference
from solvers.numerics.trajectory import TrajectorySolver


def median_seconds(run: Callable[[], object], repeat: int) -> tuple[float, list[float]]:
    """Median time of ``repeat`` calls of ``run`` (and all the times).

    A case that returns a number reports its own duration (the part of its work
    the target is about); otherwise the wall time of the call is used.
    """
    times = []
    for _ in range(repeat):
        started = time.perf_counter()
        reported = run()
        wall = time.perf_counter() - started
        times.append(float(reported) if isinstance(reported, float) else wall)
    return statistics.median(times), times


PROC_STAT = Path("/proc/stat")
"""Linux's CPU time counters, read for the hypervisor's share (:func:`steal_ticks`)."""


def steal_ticks(stat: Path = PROC_STAT) -> tuple[int, int] | None:
    """(steal, total) clock ticks of all CPUs since boot, from ``/proc/stat``; None without it.

    Steal is the time a virtual machine's CPUs were ready to run but the hypervisor ran
    something else: on a shared machine it makes every wall time longer, by a share
    that changes from minute to minute (up to a third at times here), and no CPU time shows
    it. Total is user + nice + system + idle + iowait + irq + softirq + steal (guest
    time is counted in user already).
    """
    try:
        fields = stat.read_text(encoding="ascii").split("\n", 1)[0].split()
    except OSError:
        return None
    if not fields or fields[0] != "cpu":
        return None
    ticks = [int(value) for value in fields[1:9]]
    return (ticks[7] if len(ticks) > 7 else 0), sum(ticks)


def _cpu_seconds() -> float:
    """CPU seconds of this process and of its children that have ended (user + system)."""
    own, children = (
        resource.getrusage(resource.RUSAGE_SELF),
        resource.getrusage(resource.RUSAGE_CHILDREN),
    )
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def measured(run: Callable[[], object], repeat: int) -> dict:
    """:func:`median_seconds` of ``run``, with the CPU seconds per run and the steal share.

    The CPU seconds are this process's and its children's (a command case's processes
    are its children); the steal share is the hypervisor's share of the machine's time
    over the runs (None where ``/proc/stat`` is not there). Both say how far a wall time
    was the machine's rather than the code's.
    """
    cpu, ticks = _cpu_seconds(), steal_ticks()
    median, runs = median_seconds(run, repeat)
    after = steal_ticks()
    share = None
    if ticks is not None and after is not None and after[1] > ticks[1]:
        share = (after[0] - ticks[0]) / (after[1] - ticks[1])
    return {
        "median_s": median,
        "runs_s": runs,
        "cpu_s_per_run": (_cpu_seconds() - cpu) / len(runs),
        "steal_share": share,
    }


def _task1_solve() -> dict:
    solver = TrajectorySolver(ArchimedeanSpiral(0.55), Dragon(), 301)
    return solver.solve(np.arange(301.0), 1.0, 32 * math.pi).seconds


def _task1_nlp() -> float:
    clock = _task1_solve()
    return clock["build"] + clock["guess"] + clock["solve"] + clock["speeds"]


def _task1_reference() -> None:
    theta = reference.spiral_chain(
        0.55, np.asarray(Dragon().link_lengths), np.arange(301.0), 1.0, 32 * math.pi
    )
    reference.rigid_bench_speeds(0.55, theta, 1.0)


def _task4_nlp() -> float:
    from formulation.turnaround import s_curve
    from solvers.tasks.turnaround import TurnaroundSolver

    solver = TurnaroundSolver(Dragon(), 201)
    clock = solver.solve(np.arange(-100.0, 101.0), 1.0, 0.0, s_curve(1.7, 4.5, 2.0).path_params())
    return clock.seconds["build"] + sum(clock.seconds[k] for k in ("guess", "solve", "speeds"))


ROOT = Path(__file__).resolve().parent.parent
"""The checkout this benchmark belongs to."""


def _command(*args: str) -> Callable[..., None]:
    """``python -m ARGS OUT`` with a fresh output directory, run from ``root``.

    ``python -m`` puts the working directory first on the import path, so the
    code measured is that of ``root`` (this checkout, or another revision's worktree).
    """

    def run(root: Path = ROOT) -> None:
        with tempfile.TemporaryDirectory() as out:
            _run_checked([sys.executable, "-m", *args, out], root)

    run.command = True
    return run


class CaseFailedError(RuntimeError):
    """A measured command failed: its exit status and the end of its output."""


FAILURE_LINES = 15
"""Lines of a failed command's output that the benchmark prints and records."""


def _run_checked(command: list[str], root: Path) -> None:
    """Run ``command`` in ``root``; if it fails, raise :class:`CaseFailedError` with its output."""
    done = subprocess.run(command, capture_output=True, text=True, cwd=root)
    if done.returncode != 0:
        tail = (done.stdout + done.stderr).strip().splitlines()[-FAILURE_LINES:]
        raise CaseFailedError(
            f"{' '.join(command[1:])} exited with {done.returncode}:\n" + "\n".join(tail)
        )


PACKAGES = ("formulation", "solvers", "experiments")
"""The project's packages, byte-compiled before any case runs (:func:`byte_compile`). Not
``tests``: pytest compiles the test files itself, after rewriting their asserts."""


def byte_compile(root: Path = ROOT) -> None:
    """Write the bytecode of ``root``'s packages into their ``__pycache__``, once.

    Every case that runs as a command starts fresh Python processes (the test
    suite about a hundred), and each imports the project. Python caches the
    compiled modules at the first import, so on a developer's machine every
    later run reads them; where the environment forbids writing them
    (``PYTHONDONTWRITEBYTECODE``, set on many CI images and on these machines)
    each process compiles them again, 0.1 to 0.3 s apiece, and the suite
    measured that rather than its tests: about 20 s of its CPU. ``compileall``
    writes them whatever that setting says, as the warm-up runs fill the other
    caches. Nothing a case computes depends on it.

    Raises
    ------
    CaseFailedError
        If a module does not compile (the cases that import it fail on their own).
    """
    _run_checked([sys.executable, "-m", "compileall", "-q", *PACKAGES], root)


def _byte_compiled(root: Path) -> str | None:
    """:func:`byte_compile` ``root``; what failed, printed, or None. The cases run either way."""
    try:
        byte_compile(root)
    except CaseFailedError as error:
        print(f"byte-compiling {root} failed; the cases run uncompiled:\n{error}")
        return str(error)
    return None


def _pytest(*args: str) -> Callable[..., None]:
    """The test suite (or a tier of it) as a developer runs it, from the project's root."""

    def run(root: Path = ROOT) -> None:
        _run_checked([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args], root)

    run.command = True
    return run


CASES: list[tuple[str, Callable[[], object], float | None, float]] = [
    # (name, run, target in s or None, runs per --repeat)
    ("task1: build NLP + solve + speeds (224 x 301)", _task1_nlp, 0.5, 1),
    ("task1: the same, with the run-time root/residual checks", _task1_solve, None, 1),
    ("task1: independent solver + speeds (224 x 301)", _task1_reference, 0.05, 4),
    (
        "task1: bench-dragon q1 end to end",
        _command("experiments.cli", "q1", "--quiet", "--out"),
        None,
        1,
    ),
    ("task1: plain-numpy + openpyxl script", _command("experiments.baselines.plain_q1"), None, 1),
    (
        "task2: bench-dragon q2 end to end",
        _command("experiments.cli", "q2", "--quiet", "--out"),
        2.0,
        1,
    ),
    (
        "task3: bench-dragon q3 end to end (31-pitch sweep)",
        _command("experiments.cli", "q3", "--quiet", "--out"),
        8.0,
        0.6,
    ),
    ("task4: build NLP + solve + speeds (224 x 201)", _task4_nlp, 1.0, 1),
    (
        "task5: bench-dragon q5 end to end",
        _command("experiments.cli", "q5", "--quiet", "--out"),
        5.0,
        0.6,
    ),
    (
        "all: bench-dragon all end to end",
        _command("experiments.cli", "all", "--quiet", "--out"),
        25.0,
        0.2,
    ),
    (
        "task4: bench-dragon q4 end to end (certificates, shortest curve)",
        _command("experiments.cli", "q4", "--quiet", "--out"),
        6.0,
        0.6,
    ),
    (
        "design: bench-dragon design end to end (A, B, front, checks)",
        _command("experiments.cli", "design", "--quiet", "--out"),
        90.0,
        0.2,
    ),
    (
        "study: 50-variant q2 study, 2 workers",
        _command(
            "experiments.cli",
            "study",
            "q2",
            "--vary",
            "pitch=0.45:0.63:0.02",
            "--vary",
            "head_speed=0.8,1.0,1.2,1.4,1.6",
            "--workers",
            "2",
            "--quiet",
            "--out",
        ),
        60.0,
        0.2,
    ),
    ('tests: the fast tier, python -m pytest -m "not slow"', _pytest("-m", "not slow"), 60.0, 0.2),
    ("tests: the full suite, python -m pytest", _pytest(), 150.0, 0.2),
]

RATIOS = [
    (
        "task1: bench-dragon q1 end to end",
        "task1: plain-numpy + openpyxl script",
        "q1_over_plain",
    ),
]


@contextmanager
def _worktree(revision: str) -> Iterator[Path]:
    """A temporary git worktree of ``revision`` (detached), removed afterwards."""
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--verify", f"{revision}^{{commit}}"],
            check=True, capture_output=True, text=True, cwd=ROOT,
        ).stdout.strip()  # fmt: skip
    except (OSError, subprocess.CalledProcessError) as error:
        raise ValueError(f"against: {revision!r} is not a revision of {ROOT}") from error
    with tempfile.TemporaryDirectory() as parent:
        tree = Path(parent) / "against"
        git = ["git", "worktree"]
        subprocess.run([*git, "add", "--detach", str(tree), commit], check=True,
                       capture_output=True, cwd=ROOT)  # fmt: skip
        try:
            yield tree
        finally:
            subprocess.run([*git, "remove", "--force", str(tree)], capture_output=True, cwd=ROOT)


def compare(
    run: Callable[..., object], other: Path, repeat: int
) -> tuple[list[float], list[float]]:
    """Wall times of ``run`` here and in ``other``, taken in turns (``repeat`` each)."""
    here, there = [], []
    for k in range(2 * repeat):
        started = time.perf_counter()
        run(other if k % 2 else ROOT)
        (there if k % 2 else here).append(time.perf_counter() - started)
    return here, there


def _against(cases: list, revision: str, repeat: int) -> dict:
    """``--against``: every command case here and at ``revision``, in turns, and the ratio."""
    results = {}
    print(f"{'case':60s} {'here':>9s} {revision[:9]:>9s} {'ratio':>6s}   runs")
    with _worktree(revision) as other:
        for tree in (ROOT, other):
            if failed := _byte_compiled(tree):
                results[f"byte_compile {tree}"] = {"failed": failed}
        for name, run, _, weight in cases:
            if not getattr(run, "command", False):
                print(f"{name:60s} (runs in this process: not compared)")
                continue
            runs = max(1, round(repeat * weight))
            try:
                here, there = compare(run, other, runs)
            except CaseFailedError as error:
                results[name] = {"failed": str(error)}
                print(f"{name:60s}   FAILED\n{error}")
                continue
            ratio = statistics.median(here) / statistics.median(there)
            results[name] = {"here_s": here, "against_s": there, "ratio": ratio}
            print(
                f"{name:60s} {statistics.median(here):8.3f}s {statistics.median(there):8.3f}s "
                f"{ratio:6.2f}   {runs}"
            )
    return {"against": revision, "cases": results}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m experiments.benchmark", description=__doc__)
    parser.add_argument("--repeat", type=int, default=5, help="runs per case (default 5)")
    parser.add_argument("--json", type=Path, help="also write the medians to this JSON file")
    parser.add_argument("--only", default="", help="run only the cases whose name contains this")
    parser.add_argument(
        "--against", metavar="REV", help="compare with git revision REV, runs taken in turns"
    )
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error("--repeat must be >= 1")
    if args.against:
        chosen = [case for case in CASES if args.only in case[0]]
        try:
            results = _against(chosen, args.against, args.repeat)
        except ValueError as error:
            parser.error(str(error))
        if args.json:
            atomic_write_json(args.json, results)
        return 0
    results = {}
    if failed := _byte_compiled(ROOT):
        results["byte_compile"] = {"failed": failed}
    print(f"{'case':60s} {'median':>9s} {'target':>8s}   runs  cpu/run steal")
    for name, run, target, weight in CASES:
        if args.only not in name:
            continue
        try:
            if weight >= 1:
                run()  # warm-up: imports, caches (long cases are their own warm-up)
            found = measured(run, max(1, round(args.repeat * weight)))
        except CaseFailedError as error:  # the other cases are still measured, and recorded
            results[name] = {"failed": str(error), "target_s": target}
            print(f"{name:60s}   FAILED\n{error}")
            continue
        results[name] = found | {"target_s": target}
        median, steal = found["median_s"], found["steal_share"]
        shown = f"{target:.3f}" if target else "-"
        flag = "" if target is None or median <= target else "  OVER TARGET"
        stolen = "-" if steal is None else f"{steal:.0%}"
        print(
            f"{name:60s} {median:8.3f}s {shown:>8s}   {len(found['runs_s'])}"
            f"   {found['cpu_s_per_run']:7.2f}s {stolen:>5s}{flag}"
        )
    for ours, plain, key in RATIOS:
        if ours in results and plain in results:
            ratio = results[ours]["median_s"] / results[plain]["median_s"]
            print(f"ratio {key}: {ratio:.2f} (target <= 0.7)")
            results[f"ratio_{key}"] = ratio
    if args.json:
        atomic_write_json(args.json, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
