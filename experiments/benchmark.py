"""Speed measurements: ``python -m experiments.benchmark [--repeat N] [--json FILE]``.

Medians of several runs, because this machine is shared and noisy; targets are
printed beside the medians, and ratios compare with a plain-numpy yardstick.
Timed tests are avoided on purpose: the targets live here.
"""

from __future__ import annotations

import argparse
import math
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from experiments.atomic import atomic_write_json
from formulation.dragon import Dragon
from formulation.paths import ArchimedeanSpiral
from solvers import reference
from solvers.trajectory import TrajectorySolver


def median_seconds(run: Callable[[], object], repeat: int) -> tuple[float, list[float]]:
    """Median wall time of ``repeat`` calls of ``run`` (and all the times)."""
    times = []
    for _ in range(repeat):
        started = time.perf_counter()
        run()
        times.append(time.perf_counter() - started)
    return statistics.median(times), times


def _task1_nlp() -> None:
    solver = TrajectorySolver(ArchimedeanSpiral(0.55), Dragon(), 301)
    solver.solve(np.arange(301.0), 1.0, 32 * math.pi)


def _task1_reference() -> None:
    theta = reference.spiral_chain(
        0.55, np.asarray(Dragon().link_lengths), np.arange(301.0), 1.0, 32 * math.pi
    )
    reference.rigid_bench_speeds(0.55, theta, 1.0)


def _command(*args: str) -> Callable[[], None]:
    def run() -> None:
        with tempfile.TemporaryDirectory() as out:
            subprocess.run([sys.executable, "-m", *args, out], check=True, capture_output=True)

    return run


CASES: list[tuple[str, Callable[[], object], float | None, int]] = [
    ("task1: build NLP + solve + speeds (224 x 301)", _task1_nlp, 0.5, 1),
    ("task1: independent solver + speeds (224 x 301)", _task1_reference, 0.05, 4),
    (
        "task1: bench-dragon q1 end to end",
        _command("experiments.cli", "q1", "--quiet", "--out"),
        None,
        1,
    ),
    ("task1: plain-numpy + openpyxl script", _command("experiments.baselines.plain_q1"), None, 1),
]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m experiments.benchmark", description=__doc__)
    parser.add_argument("--repeat", type=int, default=5, help="runs per case (default 5)")
    parser.add_argument("--json", type=Path, help="also write the medians to this JSON file")
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error("--repeat must be >= 1")
    results = {}
    print(f"{'case':52s} {'median':>9s} {'target':>8s}   runs")
    for name, run, target, weight in CASES:
        run()  # warm-up: imports, caches
        median, runs = median_seconds(run, args.repeat * weight)
        results[name] = {"median_s": median, "runs_s": runs, "target_s": target}
        shown = f"{target:.3f}" if target else "-"
        flag = "" if target is None or median <= target else "  OVER TARGET"
        print(f"{name:52s} {median:8.3f}s {shown:>8s}   {len(runs)}{flag}")
    ours = results["task1: bench-dragon q1 end to end"]["median_s"]
    plain = results["task1: plain-numpy + openpyxl script"]["median_s"]
    print(f"ratio bench-dragon q1 / plain-numpy script: {ours / plain:.2f} (target <= 1)")
    results["ratio_q1_over_plain"] = ours / plain
    if args.json:
        atomic_write_json(args.json, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
