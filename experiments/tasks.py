"""The table of tasks: what each reads (scenario kind, settings), and its options.

Every option of every task, every key of a scenario file and every entry of
a result's ``scenario`` section is one field of a scenario, a dragon or a
task's settings dataclass, with its unit, range and help in the field's
metadata (:func:`formulation.validation.spec`). This module turns those
fields into a task's allowed keys, and a mapping of values into the
scenario and settings objects that run it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from formulation.dragon import Dragon
from formulation.validation import field_spec
from solvers.scenario import (
    CoilingScenario,
    DesignScenario,
    DesignSettings,
    PitchSearch,
    SpeedLimitSettings,
    TimeGrid,
    TurnaroundScenario,
)


@dataclass(frozen=True)
class Task:
    """One sub-command of ``bench-dragon``.

    Attributes
    ----------
    name
        The sub-command (``q1`` .. ``q5``, ``all``).
    module
        The experiment script with ``run(scenario, settings, out, progress)``.
    title, help, description
        Its title in ``summary.md``, its one-line help and its ``--help`` text.
    scenario
        The scenario class it reads (``Dragon`` for ``all``: the dragon alone).
    settings
        Its own settings class, or None.
    unused
        Scenario fields the task does not read (Task 3's pitch is the unknown;
        Task 5's head speed is the answer): they are neither options nor keys.
    """

    name: str
    module: str
    title: str
    help: str
    description: str
    scenario: type
    settings: type | None = None
    unused: tuple[str, ...] = ()

    def fields(self) -> list[dataclasses.Field]:
        """The task's fields in option order: scenario, dragon, then its settings."""
        if self.scenario is Dragon:
            own = list(dataclasses.fields(Dragon))
        else:
            own = [f for f in self.scenario.flat_fields() if f.name not in self.unused]
        extra = dataclasses.fields(self.settings) if self.settings else ()
        return [f for f in [*own, *extra] if field_spec(f) is not None]

    def specs(self) -> dict[str, dict]:
        """Allowed key -> its spec metadata: the task's options and scenario-file keys."""
        return {f.name: field_spec(f) for f in self.fields()}

    def defaults(self) -> dict[str, Any]:
        """Key -> the contest's value: each field's default, read without solving anything."""
        return {f.name: f.default for f in self.fields()}

    def resolve(self, values: Mapping[str, Any]) -> tuple[Any, Any]:
        """The scenario and settings objects for these values (missing keys: defaults).

        Raises
        ------
        ValueError
            For an unknown key or a bad value, naming it.
        """
        allowed = self.specs()
        unknown = sorted(set(values) - set(allowed))
        if unknown:
            raise ValueError(
                f"unknown key {unknown[0]!r} for {self.name}; allowed: {', '.join(allowed)}"
            )
        settings_names = (
            {f.name for f in dataclasses.fields(self.settings)} if self.settings else set()
        )
        own = {k: v for k, v in values.items() if k not in settings_names}
        settings = (
            self.settings(**{k: v for k, v in values.items() if k in settings_names})
            if self.settings
            else None
        )
        if self.scenario is Dragon:
            return Dragon.from_fields(**own), settings
        return self.scenario.from_flat(own), settings

    def section(self, scenario: Any, settings: Any) -> dict[str, Any]:
        """The resolved values of every key: the ``scenario`` section of ``qN.json``."""
        values = dataclasses.asdict(scenario) if self.scenario is Dragon else scenario.as_flat()
        if settings is not None:
            values.update(dataclasses.asdict(settings))
        return {name: values[name] for name in self.specs()}


TASKS: tuple[Task, ...] = (
    Task(
        "q1",
        "experiments.q1_coiling",
        "Task 1: coiling in",
        "Task 1: every handle's position and speed while coiling in (result1.xlsx)",
        "Task 1: positions (m) and speeds (m/s) of all handles at every time step while the "
        "head coils in clockwise along the spiral. Writes result1.xlsx (contest dragon and "
        "grid only), q1_table.md/.csv, q1.json and q1_dragon.png.",
        CoilingScenario,
        TimeGrid,
    ),
    Task(
        "q2",
        "experiments.q2_termination",
        "Task 2: termination moment",
        "Task 2: the termination moment, when two benches first touch (result2.xlsx)",
        "Task 2: the first moment (s) at which two non-adjacent benches touch while coiling "
        "in, found by a termination NLP (maximise t subject to the chain and a signed-distance "
        "non-overlap constraint) and certified by an exact rectangle test over the whole "
        "motion. Writes result2.xlsx (contest dragon only), q2_table.md/.csv, q2.json, "
        "q2_contact.png, q2_gap.png and q2_pairs.png.",
        CoilingScenario,
    ),
    Task(
        "q3",
        "experiments.q3_min_pitch",
        "Task 3: smallest pitch",
        "Task 3: the smallest pitch that reaches the turnaround disc without collision",
        "Task 3: the smallest spiral pitch (m) for which the head reaches the turnaround disc "
        "with no two benches touching at any moment of the approach. Sweeps the pitch (each "
        "certified by an exact rectangle test), solves a grazing NLP with the pitch as a "
        "variable, and confirms it by certificates at the answer +- 1e-6 m and by an "
        "independent search on the certificate alone (--no-bisect skips it). Writes q3.json, "
        "q3_pitch_sweep.png, q3_contact.png and q3_approach.png.",
        CoilingScenario,
        PitchSearch,
        unused=("pitch",),
    ),
    Task(
        "q4",
        "experiments.q4_turnaround",
        "Task 4: turnaround",
        "Task 4: the S-shaped turnaround, every handle from -100 s to 100 s (result4.xlsx)",
        "Task 4: the dragon coils in, turns around inside the disc along two tangent circular "
        "arcs and coils out; positions (m) and speeds (m/s) of all handles every second from "
        "-100 s to 100 s (t = 0: the head enters the S-curve). Writes result4.xlsx (contest "
        "dragon only), q4_table.md/.csv, q4.json, q4_path.png and q4_speeds.png.",
        TurnaroundScenario,
    ),
    Task(
        "q5",
        "experiments.q5_speed_limit",
        "Task 5: speed limit",
        "Task 5: the largest head speed that keeps every handle at or below the limit",
        "Task 5: along the Task 4 path, the largest constant head speed (m/s) for which no "
        "handle moves faster than --limit. The speeds scale with the head speed, so it is the "
        "limit over the largest speed ratio, found by a scan and an NLP over the head's "
        "position and cross-checked by an independent numpy search. Writes q5.json and "
        "q5_speeds.png.",
        TurnaroundScenario,
        SpeedLimitSettings,
        unused=("head_speed",),
    ),
)
"""The contest's tasks, in the order ``bench-dragon all`` runs them."""

ALL = Task(
    "all",
    "experiments.run_all",
    "All tasks",
    "every task with the contest's values (or another dragon), and summary.md",
    "Runs Tasks 1-5 into --out and writes summary.md (the answers, the 7-handle tables, "
    "links to every file and figure). Every task uses the contest's values; the dragon's "
    "options (or a --scenario file of dragon keys) give every task another dragon.",
    Dragon,
)

DESIGN = Task(
    "design",
    "experiments.design",
    "Designing the turnaround",
    "the shortest and the fastest admissible S-curves, entry, exit and ratio free",
    "Designs the turnaround: the S-curve's entry angle, exit angle and arc ratio are the "
    "decision variables of an NLP whose peak speed ratio over the whole passage is handled "
    "by local reduction in an exchange loop. Problem B maximises the largest admissible head "
    "speed (limit / rho*); problem A finds the shortest S-curve with no handle above --limit "
    "at the head speed. Each optimum and the contest's curve are checked by the independent "
    "numpy tools (peak search, sampled exact gaps, the exact certificate). Writes design.json "
    "and design_curves.png.",
    DesignScenario,
    DesignSettings,
    unused=("ratio",),
)

BY_NAME: dict[str, Task] = {task.name: task for task in (*TASKS, ALL, DESIGN)}
"""Sub-command -> its task."""
