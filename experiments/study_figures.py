"""The figure of a study: a line plot for one varied field, a heatmap for two."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from experiments.figures import plt, save_figure


def _number(value: Any) -> float:
    return float("nan") if value is None else float(value)


def study_figure(plan, rows: list[dict[str, Any]], path: Path) -> Path:
    """Draw the study's first answer against its varied fields and save it atomically.

    One field: the answer against it, failed variants marked with a cross on
    the axis. Two fields: a heatmap of the answer, failed cells blank and
    marked. More: the answer against the first field, one line per combination
    of the others.
    """
    from experiments.study import ANSWERS

    answer = ANSWERS[plan.task][0]
    names = list(plan.grid)
    fig, ax = plt.subplots(figsize=(7.5, 4.6))
    if len(names) == 2:
        _heatmap(ax, fig, plan, rows, answer)
    else:
        _lines(ax, plan, rows, answer)
    ax.set_title(f"{plan.task} study: {answer} ({len(rows)} variants)", fontsize=10)
    fig.tight_layout()
    return save_figure(fig, path)


def _lines(ax, plan, rows: list[dict], answer: str) -> None:
    first, others = next(iter(plan.grid)), list(plan.grid)[1:]
    groups: dict[tuple, list[dict]] = {}
    for row in rows:
        groups.setdefault(tuple(row[n] for n in others), []).append(row)
    for key, members in groups.items():
        members.sort(key=lambda r: r[first])
        x = np.array([_number(r[first]) for r in members])
        y = np.array([_number(r[answer]) if not r["error"] else np.nan for r in members])
        label = ", ".join(f"{n} = {v}" for n, v in zip(others, key, strict=True)) or None
        ax.plot(x, y, "o-", ms=4, lw=1.2, label=label)
        failed = np.isnan(y)
        if failed.any():
            ax.plot(
                x[failed],
                np.zeros(failed.sum()),
                "x",
                color="tab:red",
                transform=ax.get_xaxis_transform(),
            )
    if others:
        ax.legend(fontsize=7)
    ax.set_xlabel(_label(plan, first))
    ax.set_ylabel(answer)


def _heatmap(ax, fig, plan, rows: list[dict], answer: str) -> None:
    first, second = plan.grid
    xs, ys = plan.grid[first], plan.grid[second]
    values = np.full((len(ys), len(xs)), np.nan)
    for row in rows:
        if not row["error"] and row[answer] is not None:
            values[ys.index(row[second]), xs.index(row[first])] = float(row[answer])
    mesh = ax.pcolormesh(_edges(xs), _edges(ys), values, cmap="viridis", shading="flat")
    fig.colorbar(mesh, ax=ax, label=answer)
    failed = [row for row in rows if row["error"]]
    if failed:
        ax.plot(
            [row[first] for row in failed],
            [row[second] for row in failed],
            "x",
            color="tab:red",
            ms=6,
            label="no answer (the row's error)",
        )
        ax.legend(loc="upper right", fontsize=7)
    ax.set_yticks(ys)
    ax.set_xlabel(_label(plan, first))
    ax.set_ylabel(_label(plan, second))


def _edges(values: list) -> np.ndarray:
    """Cell edges halfway between values (evenly spaced or not), for ``pcolormesh``."""
    v = np.asarray(values, float)
    if v.size == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    middle = (v[1:] + v[:-1]) / 2
    return np.concatenate([[v[0] - (middle[0] - v[0])], middle, [v[-1] + (v[-1] - middle[-1])]])


def _label(plan, name: str) -> str:
    """A field's name with its unit, from the task's specs."""
    from experiments.tasks import BY_NAME

    unit = BY_NAME[plan.task].specs()[name]["unit"]
    return f"{name} ({unit})" if unit else name
