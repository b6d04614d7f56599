"""All five tasks in one run, a short animation, and ``summary.md`` with every answer and file.

Each task runs with its default (contest) settings and writes into the same
directory; the summary is written last, from the tasks' own JSON summaries and
tables, so it cannot disagree with them.
"""

from __future__ import annotations

import dataclasses
import importlib
import sys
from pathlib import Path

from experiments.atomic import atomic_write_text
from experiments.progress import Progress
from experiments.tasks import TASKS
from formulation.dragon import CONTEST_DRAGON, Dragon


def run(dragon: Dragon, settings: None, out: Path, progress: Progress | None = None) -> dict:
    """Run every task into ``out`` with ``dragon`` and write ``summary.md``; return the summaries.

    Every task takes its contest scenario with this dragon in it; ``settings``
    is None (``all`` has no settings of its own).
    """
    out = Path(out)
    summaries = {}
    fields = dataclasses.asdict(dragon)
    for task in TASKS:
        scenario, task_settings = task.resolve(fields)
        task_progress = Progress(task.name, stream=progress.stream if progress else None)
        module = importlib.import_module(task.module)
        summaries[task.name] = module.run(scenario, task_settings, out, task_progress)
        if progress is not None:
            progress.seconds[task.name] = sum(task_progress.seconds.values())
    from experiments import animate

    movie = Progress("animate", stream=progress.stream if progress else None)
    summaries["animation"] = animate.run(animate.AnimationSettings("q4", frames=40), out, movie)
    atomic_write_text(out / "summary.md", summary_markdown(summaries, out))
    return summaries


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
