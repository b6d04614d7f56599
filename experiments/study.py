"""Parameter studies: one task over a grid of scenario fields, on any executor, resumable.

``bench-dragon study q2 --vary pitch=0.50:0.70:0.01 --vary head_speed=0.8,1.0,1.2`` runs
Task 2 for every combination, each variant through the scenario API, so each
answer is checked by the task's independent methods exactly as in a single run.

* **Any field varies**: every key the task accepts (its scenario, the dragon,
  its settings; :meth:`experiments.tasks.Task.specs`).
* **A failing variant does not stop the study**: its row records the error's
  class and message.
* **Nothing is lost**: after every finished row ``study.csv`` is rewritten
  atomically, so Ctrl-C leaves a valid file of the rows done; running the same
  study into the same directory skips them.
* **Any executor**: a ``concurrent.futures.Executor`` runs the rows (a local
  process pool by default, a ``dask.distributed`` client's executor on a
  cluster). A row is a pure function of its values (:func:`run_variant`), so it
  is the same on any worker.
"""

from __future__ import annotations

import csv
import io
import itertools
import json
import math
import sys
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import Executor, Future, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from experiments.atomic import atomic_write_json, atomic_write_text
from experiments.pools import local_pool
from experiments.tasks import BY_NAME, TASKS, Task
from formulation.validation import check_value
from solvers.numerics.ipopt import casadi_interrupted

STUDY_TASKS = tuple(task.name for task in TASKS)
"""The tasks a study can run: q1 .. q5."""
MAX_VARIANTS = 10_000
"""Most rows in one study (a typo in a step should not queue a million solves)."""


# --------------------------------------------------------------------------- the grid
def parse_values(name: str, text: str, spec: dict) -> list:
    """The values of one ``--vary`` field: ``a:b:step`` (inclusive) or ``v1,v2,...``.

    Each value is checked against the field's spec (kind and range), so a bad
    grid fails before anything runs.
    """
    text = text.strip()
    kind = spec["kind"]
    try:
        if ":" in text:
            start, stop, step = (float(part) for part in text.split(":"))
            if not (math.isfinite(start) and math.isfinite(stop) and step > 0 and stop >= start):
                raise ValueError
            count = math.floor((stop - start) / step + 1e-9) + 1
            if count > MAX_VARIANTS:
                raise ValueError
            raw = [round(start + k * step, 12) for k in range(count)]
        else:
            raw = [part.strip() for part in text.split(",") if part.strip()]
            if not raw:
                raise ValueError
            raw = [_literal(part, kind) for part in raw]
        if kind is int:
            raw = [int(v) if float(v).is_integer() else v for v in raw]
    except ValueError:
        raise ValueError(
            f"--vary {name}: expected a range a:b:step (b >= a, step > 0) or a list v1,v2,... "
            f"of {kind.__name__} values, got {text!r}"
        ) from None
    return [check_value(name, value, spec) for value in raw]


def _literal(text: str, kind: type) -> Any:
    if kind is bool:
        if text.lower() not in ("true", "false"):
            raise ValueError(text)
        return text.lower() == "true"
    return float(text)


def parse_vary(items: Sequence[str], task: Task) -> dict[str, list]:
    """``["pitch=0.5:0.7:0.01", ...]`` as ``{"pitch": [...], ...}``, checked against the task."""
    specs = task.specs()
    grid: dict[str, list] = {}
    for item in items:
        name, sep, values = item.partition("=")
        name = name.strip().replace("-", "_")
        if not sep:
            raise ValueError(f"--vary must be FIELD=VALUES, got {item!r}")
        if name not in specs:
            raise ValueError(
                f"--vary: unknown field {name!r} for {task.name}; allowed: {', '.join(specs)}"
            )
        if name in grid:
            raise ValueError(f"--vary: field {name!r} is given twice")
        grid[name] = parse_values(name, values, specs[name])
    if not grid:
        raise ValueError("a study needs at least one --vary FIELD=VALUES")
    return grid


def variants(grid: Mapping[str, Sequence]) -> list[dict[str, Any]]:
    """Every combination of the grid's values, the first field varying slowest."""
    names = list(grid)
    rows = [dict(zip(names, combo, strict=True)) for combo in itertools.product(*grid.values())]
    if len(rows) > MAX_VARIANTS:
        raise ValueError(f"a study may have at most {MAX_VARIANTS} variants, got {len(rows)}")
    return rows


# --------------------------------------------------------------------------- one row
ANSWERS: dict[str, tuple[str, ...]] = {
    "q1": ("max_handle_speed_m_per_s", "tail_distance_from_centre_m"),
    "q2": ("termination_time", "contact_bench_i", "contact_bench_j"),
    "q3": ("min_pitch", "binding_time_s"),
    "q4": ("s_curve_length_m", "certified_min_gap_m", "max_handle_speed_m_per_s"),
    "q5": ("max_head_speed", "peak_speed_ratio"),
}
"""The answer columns of each task's rows."""


def _answers(task: str, scenario: Any, settings: Any) -> tuple[dict[str, float], bool]:
    """The task's answers for one variant, through the scenario API, and whether verified."""
    if task == "q1":
        result = scenario.motion(settings.times())
        end = result.x[-1, -1], result.y[-1, -1]
        found = {
            "max_handle_speed_m_per_s": float(result.speed.max()),
            "tail_distance_from_centre_m": float(math.hypot(*end)),
        }
    elif task == "q2":
        result = scenario.termination()
        i, j = result.pair
        found = {"termination_time": result.time, "contact_bench_i": i, "contact_bench_j": j}
    elif task == "q3":
        result = scenario.min_pitch(settings, workers=1)
        found = {"min_pitch": result.pitch, "binding_time_s": result.t}
    elif task == "q4":
        from experiments.q4_turnaround import task_times

        times = task_times(scenario)
        result = scenario.motion(times)
        clearance = scenario.clearance((float(times[0]), float(times[-1])))
        found = {
            "s_curve_length_m": scenario.geometry.length,
            "certified_min_gap_m": clearance.checks["certified_min_gap_m"],
            "max_handle_speed_m_per_s": float(result.speed.max()),
        }
        return found, result.verified and clearance.verified
    else:
        result = scenario.speed_limit(settings.limit)
        found = {"max_head_speed": result.max_head_speed, "peak_speed_ratio": result.peak.ratio}
    return found, result.verified


def run_variant(task: str, values: Mapping[str, Any]) -> dict[str, Any]:
    """One row of a study: the variant's values, its answers, verified, error, seconds.

    A pure function of its arguments (picklable, deterministic), so it gives
    the same row on any worker. Every exception becomes the row's ``error``
    (``ClassName: message``); nothing escapes but ``KeyboardInterrupt``.

    The solvers keep built NLPs in per-process caches that are not safe to
    call from two threads at once, so rows in one process run one at a time
    (:data:`_ONE_AT_A_TIME`): a thread pool gives right rows, only no speed-up.
    Processes (the default pool, dask workers) run in parallel.
    """
    with _ONE_AT_A_TIME:
        return _run_variant(task, values)


_ONE_AT_A_TIME = threading.Lock()


def _run_variant(task: str, values: Mapping[str, Any]) -> dict[str, Any]:
    started = time.perf_counter()
    row: dict[str, Any] = dict(values)
    row.update(dict.fromkeys(ANSWERS[task], None))
    try:
        scenario, settings = BY_NAME[task].resolve(values)
        found, verified = _answers(task, scenario, settings)
        row.update(found)
        row["verified"], row["error"] = verified, ""
    except Exception as error:  # noqa: BLE001 - a failed variant is data, not a crash
        if casadi_interrupted(error):  # Ctrl-C during a solve: stop, the row is not done
            raise KeyboardInterrupt from error
        row["verified"], row["error"] = False, f"{type(error).__name__}: {error}"
    row["seconds"] = time.perf_counter() - started
    return row


# --------------------------------------------------------------------------- the study
@dataclass(frozen=True)
class StudyPlan:
    """What a study runs: the task, the base values, the varied fields and their values."""

    task: str
    base: dict[str, Any]
    grid: dict[str, list]

    def rows(self) -> list[dict[str, Any]]:
        """The full values of every variant: the base with the varied fields set."""
        return [{**self.base, **changes} for changes in variants(self.grid)]

    def columns(self) -> list[str]:
        return [*self.grid, *ANSWERS[self.task], "verified", "error", "seconds"]

    def key(self, row: Mapping[str, Any]) -> tuple:
        """What identifies a row for resuming: its varied values, as the CSV writes them."""
        return tuple(_cell(row[name]) for name in self.grid)

    def as_dict(self) -> dict[str, Any]:
        return {"task": self.task, "base_scenario": self.base, "vary": self.grid}


def plan_study(task: str, base: Mapping[str, Any], grid: Mapping[str, Sequence]) -> StudyPlan:
    """Check the task, the base values and the grid; the plan with the base fully resolved."""
    if task not in STUDY_TASKS:
        raise ValueError(f"task must be one of {', '.join(STUDY_TASKS)}, got {task!r}")
    spec = BY_NAME[task]
    resolved = spec.section(*spec.resolve(base))
    checked = {}
    for name, values in grid.items():
        if name not in resolved:
            raise ValueError(
                f"unknown field {name!r} for {task}; allowed: {', '.join(spec.specs())}"
            )
        checked[name] = [check_value(name, v, spec.specs()[name]) for v in values]
    variants(checked)  # refuses a grid that is too large
    return StudyPlan(task, resolved, checked)


def study(
    task: str,
    base: Mapping[str, Any] | None = None,
    grid: Mapping[str, Sequence] | None = None,
    executor: Executor | None = None,
    *,
    workers: int = 2,
    out: Path | None = None,
    progress: TextIO | None = None,
) -> list[dict[str, Any]]:
    """Run ``task`` for every combination of ``grid`` over ``base``; return the rows.

    Parameters
    ----------
    task
        ``q1`` .. ``q5``.
    base
        Field values every variant starts from (missing: the contest's), e.g.
        a scenario's ``BY_NAME[task].section(scenario, settings)``.
    grid
        Field -> the values it takes, e.g. ``{"pitch": [0.5, 0.55], "head_speed": [1.0]}``.
    executor
        Any ``concurrent.futures.Executor`` (e.g. ``distributed.Client(...).get_executor()``);
        default: a local process pool of ``workers`` processes (in-process for 1).
    out
        A directory for ``study.csv``, ``study.json`` and the figure; rows already
        in its ``study.csv`` (of the same study) are not run again.
    progress
        A stream for the progress line (rows done, failed, ETA), or None.

    Returns
    -------
    list of dict
        One row per variant, in grid order: the varied fields, the answers,
        ``verified``, ``error`` (empty if none) and ``seconds``.
    """
    plan = plan_study(task, base or {}, grid or {})
    done: dict[tuple, dict] = {}
    if out is not None:
        out = Path(out)
        out.mkdir(exist_ok=True)
        done = _resume(plan, out)
        _write_summary(plan, out, list(done.values()), workers, figure=False)
    pending = [row for row in plan.rows() if plan.key(row) not in done]
    display = _Display(len(plan.rows()), done.values(), progress)

    def finished(row: dict) -> None:
        done[plan.key(row)] = {name: row[name] for name in plan.columns()}
        display.update(failed=bool(row["error"]))
        if out is not None:
            _write_rows(plan, out, done)

    try:
        if executor is None and workers <= 1:
            for values in pending:
                finished(run_variant(task, values))
        elif executor is None:
            with local_pool(workers) as pool:
                _drain(pool, task, pending, finished)
        else:
            _drain(executor, task, pending, finished)
    finally:
        display.close()
    rows = [done[plan.key(row)] for row in plan.rows() if plan.key(row) in done]
    if out is not None:
        _write_summary(plan, out, rows, workers)
    return rows


def _drain(executor: Executor, task: str, pending: list, finished: Callable[[dict], None]) -> None:
    futures: list[Future] = [executor.submit(run_variant, task, values) for values in pending]
    try:
        for future in as_completed(futures):
            finished(future.result())
    except BaseException:
        for future in futures:
            future.cancel()
        raise


# --------------------------------------------------------------------------- files
def _cell(value: Any) -> str:
    """A value as the CSV holds it (floats by ``repr``, so they read back exactly)."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


def rows_csv(plan: StudyPlan, rows: Iterable[Mapping[str, Any]]) -> str:
    """The rows as CSV text, the plan's columns in order."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(plan.columns())
    for row in rows:
        writer.writerow([_cell(row[name]) for name in plan.columns()])
    return buffer.getvalue()


def _write_rows(plan: StudyPlan, out: Path, done: Mapping[tuple, dict]) -> None:
    order = {plan.key(row): k for k, row in enumerate(plan.rows())}
    rows = [done[key] for key in sorted(done, key=order.__getitem__)]
    atomic_write_text(out / "study.csv", rows_csv(plan, rows))


def _resume(plan: StudyPlan, out: Path) -> dict[tuple, dict]:
    """The rows of an earlier run of the same study in ``out`` (none if there is none).

    Raises
    ------
    ValueError
        If ``out`` holds another study (other task, base or grid): resuming it
        would mix two studies in one table.
    """
    saved, table = out / "study.json", out / "study.csv"
    if saved.exists():
        previous = json.loads(saved.read_text(encoding="utf-8"))
        if previous.get("plan") != json.loads(json.dumps(plan.as_dict())):
            raise ValueError(
                f"out: {out} holds another study (task, base scenario or grid differ); "
                "use another --out"
            )
    if not table.exists():
        return {}
    with table.open(encoding="utf-8", newline="") as handle:
        reader = csv.DictReader(handle)
        if reader.fieldnames != plan.columns():
            raise ValueError(f"out: {table} has other columns than this study; use another --out")
        rows = list(reader)
    wanted = {plan.key(row) for row in plan.rows()}
    return {
        key: _parsed(plan, row)
        for row in rows
        if (key := tuple(row[n] for n in plan.grid)) in wanted
    }


def _parsed(plan: StudyPlan, row: Mapping[str, str]) -> dict[str, Any]:
    """A CSV row back as values (the varied fields and answers as numbers)."""
    parsed: dict[str, Any] = {}
    for name, text in row.items():
        if name == "error":
            parsed[name] = text
        elif name == "verified":
            parsed[name] = text == "true"
        elif text == "":
            parsed[name] = None
        elif text in ("true", "false"):
            parsed[name] = text == "true"
        else:
            number = float(text)
            parsed[name] = int(number) if number.is_integer() and "." not in text else number
    return parsed


def _write_summary(
    plan: StudyPlan, out: Path, rows: list[dict], workers: int, figure: bool = True
) -> None:
    """``study.json`` (the plan, the settings and the rows) and, at the end, the figure."""
    from experiments.study_figures import study_figure

    atomic_write_json(
        out / "study.json",
        {
            "plan": plan.as_dict(),
            "settings": {"workers": workers},
            "n_variants": len(plan.rows()),
            "n_done": len(rows),
            "n_failed": sum(1 for row in rows if row["error"]),
            "rows": rows,
        },
    )
    if figure and rows:
        study_figure(plan, rows, out / "study.png")


class _Display:
    """One line on a stream: rows done of all, rows failed, elapsed and ETA."""

    def __init__(self, total: int, already: Iterable[dict], stream: TextIO | None) -> None:
        rows = list(already)
        self.total, self.done, self.stream = total, len(rows), stream
        self.failed = sum(1 for row in rows if row["error"])
        self.started, self.fresh = time.perf_counter(), 0
        self._show()

    def update(self, failed: bool) -> None:
        self.done += 1
        self.fresh += 1
        self.failed += failed
        self._show()

    def _show(self) -> None:
        if self.stream is None:
            return
        elapsed = time.perf_counter() - self.started
        left = self.total - self.done
        eta = f"{elapsed / self.fresh * left:.0f} s" if self.fresh else "?"
        self.stream.write(
            f"\r[study] {self.done}/{self.total} rows, {self.failed} failed, "
            f"{elapsed:.0f} s elapsed, ETA {eta}   "
        )
        self.stream.flush()

    def close(self) -> None:
        if self.stream is not None:
            self.stream.write("\n")
            self.stream.flush()


if __name__ == "__main__":  # pragma: no cover - the CLI is `bench-dragon study`
    sys.exit("use: bench-dragon study TASK --vary FIELD=VALUES ...")
