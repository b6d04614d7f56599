"""All five tasks in one run, a short animation, and ``summary.md`` with every answer and file.

Each task runs with its default (contest) settings and writes into the same
directory; the summary is written last, from the tasks' own JSON summaries and
tables, so it cannot disagree with them.
"""

from __future__ import annotations

import importlib
import sys
from dataclasses import dataclass
from pathlib import Path

from experiments.atomic import atomic_write_text
from experiments.progress import Progress

TASKS = (
    ("q1", "experiments.q1_coiling", "CoilingSettings", "Task 1: coiling in"),
    ("q2", "experiments.q2_termination", "TerminationSettings", "Task 2: termination moment"),
    ("q3", "experiments.q3_min_pitch", "MinPitchSettings", "Task 3: smallest pitch"),
    ("q4", "experiments.q4_turnaround", "Q4Settings", "Task 4: turnaround"),
    ("q5", "experiments.q5_speed_limit", "SpeedLimitSettings", "Task 5: speed limit"),
)
"""(name, module with ``run``, its settings class, title), in the order they run."""


@dataclass(frozen=True)
class AllSettings:
    """``bench-dragon all`` has no options of its own: every task uses the contest's values."""


def available_tasks() -> list[tuple[str, object, type, str]]:
    """Every task with its module and settings class (a missing script is an error)."""
    found = []
    for name, module_name, settings_name, title in TASKS:
        module = importlib.import_module(module_name)
        found.append((name, module, getattr(module, settings_name), title))
    return found


def run(settings: AllSettings, out: Path, progress: Progress | None = None) -> dict:
    """Run every task into ``out`` and write ``summary.md``; return the summaries by task."""
    out = Path(out)
    summaries = {}
    for name, module, settings_class, _ in available_tasks():
        task_progress = Progress(name, stream=progress.stream if progress else None)
        summaries[name] = module.run(settings_class(), out, task_progress)
        if progress is not None:
            progress.seconds[name] = sum(task_progress.seconds.values())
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
    for name, _, _, title in TASKS:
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
            f"ratio; shortest collision-free {q4['shortest_collision_free']['length_m']:.6f} m |"
        )
    if "q5" in summaries:
        rows.append(f"| 5 | largest head speed {summaries['q5']['max_head_speed']:.6f} m/s |")
    return rows


if __name__ == "__main__":
    sys.exit(run(AllSettings(), Path("results"), Progress("all")) and 0)
