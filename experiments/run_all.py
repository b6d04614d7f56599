"""All five tasks in one run, a short animation, and ``summary.md`` with every answer and file.

Each task runs with its default (contest) settings and writes into the same
directory; the summary is written last, from the tasks' own JSON summaries and
tables, so it cannot disagree with them. The tasks share nothing and write
files of their own names, so they run side by side in a pool of processes
(the longest first); each task's answer is what it is in a run of its own.
"""

from __future__ import annotations

import dataclasses
import importlib
import sys
from pathlib import Path

from experiments.atomic import atomic_write_text
from experiments.pools import SIDE_BY_SIDE, abandon, finish, local_pool
from experiments.progress import Progress
from experiments.tasks import TASKS
from formulation.dragon import CONTEST_DRAGON, Dragon

LONGEST_FIRST = ("q3", "q4", "q5", "q2", "q1")
"""The order in which the tasks are handed to the pool: the longest first balances two cores."""
ANIMATION = "animation"
"""The job that draws the q4 animation, handed to the pool after the tasks."""


def run(dragon: Dragon, settings: None, out: Path, progress: Progress | None = None) -> dict:
    """Run every task into ``out`` with ``dragon`` and write ``summary.md``; return the summaries.

    Every task takes its contest scenario with this dragon in it; ``settings``
    is None (``all`` has no settings of its own). The tasks, and then the
    animation, run in up to two processes; a line reports each one as it
    finishes. If one fails, the others still finish and write their files, then
    the first failure is raised.
    """
    out = Path(out)
    fields = dataclasses.asdict(dragon)
    stream = progress.stream if progress else None
    done: dict[str, tuple[dict, float]] = {}
    with local_pool(SIDE_BY_SIDE) as pool:
        jobs = {name: pool.submit(_run_task, name, fields, out) for name in LONGEST_FIRST}
        jobs[ANIMATION] = pool.submit(_animate, out)
        try:
            failure = _collect(jobs, done, stream)
        except BaseException:  # Ctrl-C: nothing queued is started, nothing running goes on
            abandon(pool)
            raise
        finish(pool, jobs.values())
    if failure is not None:
        raise failure
    summaries = {}
    for task in TASKS:
        summaries[task.name] = done[task.name][0]
        if progress is not None:
            progress.seconds[task.name] = done[task.name][1]
    summaries[ANIMATION] = done[ANIMATION][0]
    atomic_write_text(out / "summary.md", summary_markdown(summaries, out))
    return summaries


def _collect(jobs: dict, done: dict, stream) -> Exception | None:
    """Wait for every job, in order, into ``done``; report each; return the first failure."""
    failure = None
    for name, job in jobs.items():
        try:
            done[name] = job.result()
        except Exception as error:  # noqa: BLE001 - raised by the caller, after the others finish
            if failure is not None:  # the first is raised (and printed by the CLI)
                print(f"[all] {name} failed too: {error}", file=sys.stderr, flush=True)
            failure = failure or error
            continue
        if stream is not None:
            print(f"[all] {name} done in {done[name][1]:.2f} s", file=stream, flush=True)
    return failure


def _run_task(name: str, fields: dict, out: Path) -> tuple[dict, float]:
    """Task ``name`` with the contest scenario and dragon ``fields``: (its summary, seconds)."""
    task = next(task for task in TASKS if task.name == name)
    scenario, task_settings = task.resolve(fields)
    task_progress = Progress(task.name, stream=None)
    summary = importlib.import_module(task.module).run(scenario, task_settings, out, task_progress)
    return summary, sum(task_progress.seconds.values())


def _animate(out: Path) -> tuple[dict, float]:
    """The q4 animation's 40 frames drawn into ``out``: (its summary, seconds)."""
    from experiments import animate

    movie = Progress("animate", stream=None)
    summary = animate.run(animate.AnimationSettings("q4", frames=40), out, movie)
    return summary, sum(movie.seconds.values())


def summary_markdown(summaries: dict, out: Path) -> str:
    """The answers of all tasks, their 7-handle tables and links to every file."""
    lines = ["# bench-dragon: results", ""]
    answers = _answers(summaries)
    if answers:
        lines += ["| task | answer |", "| :--- | :--- |", *answers, ""]
    for task in TASKS:
        name, title = task.name, task.title
        if name not in summaries:
            continue
        lines += [f"## {title}", ""]
        table = out / f"{name}_table.md"
        if table.exists():
            lines += [table.read_text(encoding="utf-8").rstrip(), ""]
        files = sorted(p.name for p in out.glob(f"{name}*")) + sorted(
            p.name for p in out.glob(f"result{name[1]}.xlsx")
        )
        lines += [", ".join(f"[{f}]({f})" for f in files), ""]
        lines += [f"![{f}]({f})" for f in files if f.endswith(".png")] + [""]
    if "animation" in summaries:
        files = summaries["animation"]["files"]
        lines += ["## Animation", "", *(f"![{f}]({f})" for f in files), ""]
    return "\n".join(lines)


def _answers(summaries: dict) -> list[str]:
    rows = []
    if "q2" in summaries:
        q2 = summaries["q2"]
        i, j = q2["contact"]["benches"]
        rows.append(
            f"| 2 | termination at t = {q2['termination_time']:.6f} s (benches {i} and {j} touch) |"
        )
    if "q3" in summaries:
        rows.append(f"| 3 | smallest pitch {summaries['q3']['min_pitch']:.6f} m |")
    if "q4" in summaries:
        q4 = summaries["q4"]
        rows.append(
            f"| 4 | S-curve length {q4['s_curve']['length_m']:.6f} m, the same for every arc "
            "ratio; shortest under the arc-fit assumption "
            f"{q4['shortest_collision_free']['length_m']:.6f} m |"
        )
    if "q5" in summaries:
        rows.append(f"| 5 | largest head speed {summaries['q5']['max_head_speed']:.6f} m/s |")
    return rows


if __name__ == "__main__":
    sys.exit(run(CONTEST_DRAGON, None, Path("results"), Progress("all")) and 0)
