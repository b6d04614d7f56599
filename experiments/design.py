"""``bench-dragon design``: the shortest (A) and the fastest (B) admissible S-curves.

Runs the design NLP's exchange loop (``solvers.tasks.turnaround_design``) for
problem B (maximise the largest admissible head speed v* = limit / rho*) and
problem A (the shortest S-curve with no handle above the limit at the
scenario's head speed), checks each optimum and the contest's curve with the
independent numpy tools (``solvers.independent.design_check``: the whole
passage's peak speed ratio, sampled exact gaps and the exact certificate), and
writes ``design.json`` and ``design_curves.png``.

With ``grid_levels`` >= 1, B and A are also checked against the brute-force
grid and by perturbations before anything is built on them; the loop is local,
so where the grid finds a better design the loop runs again from it.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from experiments.atomic import atomic_write_json, atomic_write_text
from experiments.pools import local_pool
from experiments.preload import preload
from experiments.progress import Progress
from experiments.tasks import BY_NAME
from experiments.viewer import design_viewer_html
from formulation.turnaround import TurnaroundGeometry
from formulation.turnaround_design import DESIGN_NAMES
from solvers.independent.design_check import (
    brute_force_grid,
    check_design,
    default_bounds,
    no_better_than,
    perturbation_check,
)
from solvers.scenario import DesignSettings, TurnaroundScenario
from solvers.tasks.turnaround_design import (
    DesignError,
    DesignOptimum,
    best_of,
    objective,
    optimise_or_error,
    pareto_front,
    start_designs,
)

if TYPE_CHECKING:  # imported in a thread while the loops run (experiments.preload)
    import matplotlib.pyplot as plt

AGREEMENT_TOL = 1e-9
"""The NLP's rho* and the independent peak search's must agree to this (relative)."""


def run(
    scenario: TurnaroundScenario,
    settings: DesignSettings,
    out: Path,
    progress: Progress | None = None,
) -> dict:
    """Solve problems B and A, check them independently, write design.json and the figure.

    With ``settings.grid_levels`` >= 1 the brute-force grid and the perturbation
    check (:func:`_optimality`) come right after the multi-start, because the
    front (problem C), the independent sections and the figures are built on B
    and A, and the grid may replace either of them (a restart of the loop from
    the grid's best design).

    Raises
    ------
    ValueError
        If the limit is not above the head's speed (the head itself moves at
        the head speed, so no design can keep every handle below it).
    """
    check(scenario, settings)
    progress = progress or Progress("design", stream=None)
    out = Path(out)
    limit_ratio = settings.limit / scenario.head_speed
    common = {"pitch": scenario.pitch, "radius": scenario.radius, "dragon": scenario.dragon}
    theta_max = scenario.radius / (scenario.pitch / (2 * math.pi))
    contest_design = (theta_max, theta_max, scenario.ratio)
    bracket = (settings.min_ratio, settings.max_ratio)
    side_by_side = f"{settings.workers} process{'es' if settings.workers > 1 else ''}"
    with local_pool(settings.workers) as pool:
        # matplotlib is imported here, in a thread, and not by the pool's processes, which
        # import this module for its jobs but draw nothing
        figures = preload()
        with progress.step(
            f"problems B (fastest) and A (shortest) by the exchange loop ({side_by_side})"
        ):
            jobs = {
                name: [
                    pool.submit(
                        optimise_or_error,
                        name,
                        start=start,
                        limit_ratio=limit_ratio,
                        ratio_bounds=bracket,
                        **common,
                    )  # fmt: skip
                    for start in _starts(scenario, settings)
                ]
                for name in ("fastest", "shortest")
            }
            checked = pool.submit(_evidence, scenario, contest_design, limit_ratio)
            fastest, shortest = _solved(jobs, scenario, settings, limit_ratio)
        optimality = {}
        if settings.grid_levels:
            with progress.step(
                f"B and A: brute-force grid and perturbations, the exchange loop restarted from "
                f"the grid's best where it is better ({side_by_side})"
            ):
                grids = {
                    name: pool.submit(_optimality, name, found, scenario, settings, limit_ratio)
                    for name, found in (("fastest", fastest), ("shortest", shortest))
                }
                fastest, optimality["fastest"] = grids["fastest"].result()
                shortest, optimality["shortest"] = grids["shortest"].result()
        with progress.step(
            f"problem C: {settings.pareto_points} bounds of the front, each checked by the peak "
            f"search and sampled gaps; the contest's curve, B and A checked: peak search, gaps, "
            f"certificate over the passage ({side_by_side})"
        ):
            front_job = pool.submit(
                pareto_front,
                shortest=shortest,
                fastest=fastest,
                points=settings.pareto_points,
                ratio_bounds=bracket,
                **common,
            )
            checks = {
                name: pool.submit(_section, found, scenario, settings, limit_ratio)
                for name, found in (("fastest", fastest), ("shortest", shortest))
            }
            point_jobs = [
                pool.submit(_front_point, item, scenario, settings, limit_ratio)
                for item in front_job.result()
            ]
            results = {name: job.result() for name, job in checks.items()}
            contest = checked.result()
            points = [job.result() for job in point_jobs]
    for name, found in optimality.items():
        results[name].update(found)
    summary = {
        "task": "design",
        "scenario": BY_NAME["design"].section(scenario, settings),
        "limit_ratio": limit_ratio,
        "contest": contest,
        "fastest": results["fastest"],
        "shortest": results["shortest"],
        "pareto_front": [
            _front_entry(results["fastest"], "B"),
            *points,
            _front_entry(results["shortest"], "A"),
        ],
        "lengths_m": {
            "contest (entry and exit on the disc boundary)": contest["length_m"],
            "shortest admissible (A)": results["shortest"]["length_m"],
        },
    }
    figures.ready()
    from experiments.figures import save_figure

    with progress.step("drawing design_curves.png"):
        save_figure(
            curves_figure(
                scenario.radius,
                {
                    "contest": _geometry(scenario, theta_max, theta_max, scenario.ratio),
                    "A: shortest": shortest.geometry,
                    "B: fastest": fastest.geometry,
                },
            ),
            out / "design_curves.png",
        )
    with progress.step("the dragon on B: design_viewer.html (motion checked independently)"):
        html = design_viewer_html(
            scenario, fastest.geometry, "Design B: the fastest admissible S-curve"
        )
        atomic_write_text(out / "design_viewer.html", html)
    with progress.step("drawing design_pareto.png"):
        save_figure(pareto_figure(summary), out / "design_pareto.png")
    summary["seconds"] = dict(progress.seconds)
    atomic_write_json(out / "design.json", summary)
    return summary


def check(scenario: TurnaroundScenario, settings: DesignSettings) -> None:
    """Refuse a limit at or below the head speed, naming it (the head itself moves that fast).

    Raises
    ------
    ValueError
        If ``settings.limit <= scenario.head_speed``.
    """
    if settings.limit <= scenario.head_speed:
        raise ValueError(
            f"limit must be > the head speed {scenario.head_speed} m/s (the head's own speed: "
            f"no design keeps every handle below it), got {settings.limit} m/s"
        )


class NoAdmissibleDesignError(ValueError):
    """The disc and the ratio bracket hold no admissible S-curve for the dragon and limit."""


EMPTINESS_GRID = (7, 7, 9)
"""Points per variable (theta_E, theta_X, k) of the coarse grid that looks for any admissible
design when both exchange loops fail or B is above the limit."""


def _solved(jobs: dict, scenario, settings, limit_ratio: float) -> tuple:
    """B and A from their jobs; if there is none to be had, why, by name.

    Raises
    ------
    NoAdmissibleDesignError
        If the fastest design (B) is above the limit or neither loop converged,
        and the independent coarse grid over the disc and the ratio bracket
        finds no admissible design either: the disc is too small, or the
        bracket too narrow, for this dragon at this limit.
    DesignError
        If a loop failed although the grid finds an admissible design.
    """
    found, failures = {}, {}
    for name, started in jobs.items():
        try:
            found[name] = best_of(name, [job.result() for job in started])
        except DesignError as error:
            failures[name] = error
    fastest = found.get("fastest")
    if fastest is not None and fastest.peak_ratio <= limit_ratio and not failures:
        return fastest, found["shortest"]
    if fastest is not None and fastest.peak_ratio > limit_ratio:
        why = f"the fastest design B has rho* = {fastest.peak_ratio:.9g}"
    else:
        why = f"the exchange loops failed ({'; '.join(map(str, failures.values()))})"
    bracket = (settings.min_ratio, settings.max_ratio)
    grid = brute_force_grid(
        scenario.pitch, scenario.radius, scenario.dragon, limit_ratio, "shortest",
        bounds=(*default_bounds(scenario.pitch, scenario.radius)[:2], bracket),
        coarse=EMPTINESS_GRID, levels=0, workers=1,
    )  # fmt: skip
    if grid.best is not None:
        raise DesignError(
            f"{why}, but the independent grid finds the admissible design {grid.best}; "
            "the loops' failure is the solver's, not the problem's"
        )
    raise NoAdmissibleDesignError(
        f"radius, min_ratio and max_ratio: the disc of radius {scenario.radius} m with the "
        f"arc ratio in [{bracket[0]}, {bracket[1]}] holds no admissible S-curve for this "
        f"dragon at limit {settings.limit} m/s (rho* <= {limit_ratio:.9g}): {why}, and none of "
        f"the {len(grid.points)} designs of the independent grid is admissible; a larger "
        "radius, a wider ratio bracket or a higher limit is needed"
    )


def _starts(scenario, settings) -> list:
    """The multi-start's first ``settings.starts`` starts, their ratio clipped into the bracket."""
    low, high = settings.min_ratio, settings.max_ratio
    return [
        None if start is None else (*start[:2], min(max(start[2], low), high))
        for start in start_designs(scenario.pitch, scenario.radius)[: settings.starts]
    ]


def _geometry(scenario, theta_e, theta_x, ratio) -> TurnaroundGeometry:
    from formulation.turnaround import s_curve

    return s_curve(scenario.pitch, scenario.radius, ratio, theta_e, theta_x)


def _evidence(scenario: TurnaroundScenario, design, limit_ratio: float) -> dict:
    check = check_design(
        scenario.pitch,
        scenario.radius,
        *design,
        scenario.dragon,
        limit_ratio=limit_ratio,
        certify_contacts=True,
    )
    found = check.as_dict()
    found["length_m"] = check.length
    found["max_head_speed_m_per_s"] = (
        None if check.peak_ratio is None else limit_ratio * scenario.head_speed / check.peak_ratio
    )
    return found


def _section(found: DesignOptimum, scenario, settings, limit_ratio: float) -> dict:
    design = tuple(found.design.values())
    evidence = _evidence(scenario, design, limit_ratio)
    independent = evidence.get("peak_ratio")
    agreement = None if independent is None else abs(independent - found.peak_ratio)
    if agreement is None or agreement > AGREEMENT_TOL * found.peak_ratio:
        raise RuntimeError(
            f"the {found.problem} design's rho* {found.peak_ratio!r} (NLP) and the independent "
            f"peak search's {independent!r} disagree by more than {AGREEMENT_TOL:g} (relative); "
            f"the independent check says: {evidence.get('irregular_reason') or evidence['status']}"
        )
    return {
        "design": found.design,
        "length_m": found.length,
        "peak_speed_ratio": found.peak_ratio,
        "max_head_speed_m_per_s": found.max_head_speed(settings.limit),
        "peaks": found.peaks,
        "active_constraints": found.active,
        "near_pairs": found.near_pairs,
        "geometry": found.geometry.as_dict(),
        "exchange_rounds": found.exchanges,
        "multi_start": found.extra.get("starts", []),
        "independent": evidence,
        "independent_minus_nlp_peak_ratio": agreement,
        "seconds": found.seconds,
    }


GRID_TOL = {"shortest": 1e-6, "fastest": 1e-9}
"""How much better (m of L, or of rho*) than the NLP's optimum a grid point may be."""


def _optimality(
    problem: str, found: DesignOptimum, scenario, settings, limit_ratio: float
) -> tuple[DesignOptimum, dict]:
    """The brute-force grid and the perturbation check of one optimum, and the optimum kept.

    The exchange loop is local: when an admissible grid point beats its optimum
    by more than ``GRID_TOL``, the loop runs again from that point
    (:func:`_restart`) and the better of the two optima is kept, then checked
    again against the same grid and by perturbations.

    Returns
    -------
    tuple
        The optimum kept (the multi-start's, or the restart's with the
        multi-start's record) and the ``brute_force_grid``, ``perturbations``
        and ``grid_restart`` (None if no restart was needed) entries of its
        section.

    Raises
    ------
    RuntimeError
        If the optimum kept is still beaten by the grid or a perturbed design,
        or the restart failed (naming the loop's optimum and the restart).
    """
    common = (scenario.pitch, scenario.radius, scenario.dragon)
    bounds = _grid_bounds(scenario, settings)
    # workers=1: the design's own pool already runs B's and A's grids side by side, and
    # ``--workers 1`` is one process. The grid's default pool would fork two more processes,
    # from a worker that has CasADi loaded (which does not survive a fork safely: local_pool).
    grid = brute_force_grid(
        *common, limit_ratio=limit_ratio, problem=problem, bounds=bounds,
        levels=settings.grid_levels, workers=1,
    )  # fmt: skip
    kept, restart = found, None
    if _beaten(grid, found):
        restart = _restart(problem, grid, scenario, settings, limit_ratio)
        kept = _better(problem, found, restart)
    moved = None
    if not _beaten(grid, kept):
        moved = perturbation_check(
            *common, tuple(kept.design.values()), problem=problem, limit_ratio=limit_ratio,
            steps=(1e-3,), bounds=bounds,
        )  # fmt: skip
    if moved is None or not moved.locally_optimal:
        raise RuntimeError(_beaten_message(problem, found, grid, restart, moved))
    return kept, {
        "brute_force_grid": _grid_entry(grid, settings.grid_levels),
        "perturbations": _perturbation_entry(moved),
        "grid_restart": None if restart is None else _restart_entry(restart),
    }


def _grid_bounds(scenario, settings) -> tuple[tuple[float, float], ...]:
    """The design space of the grid and the perturbations: the disc's angles, and the ratio
    bracket the loop may use, narrowed to the grid's default ratios (``default_bounds``: 0.25
    to 4) where it is wider; a bracket outside those is searched as given. The checks then
    never hold against the loop a design it may not use."""
    angles, angles_x, (grid_lo, grid_hi) = default_bounds(scenario.pitch, scenario.radius)
    lo, hi = max(settings.min_ratio, grid_lo), min(settings.max_ratio, grid_hi)
    if lo >= hi:
        lo, hi = settings.min_ratio, settings.max_ratio
    return angles, angles_x, (lo, hi)


def _beaten(grid, found: DesignOptimum) -> bool:
    """Whether an admissible grid point beats ``found`` by more than ``GRID_TOL``."""
    value = objective(grid.problem, found)
    return not no_better_than(grid, value, GRID_TOL[grid.problem])


def _restart(problem: str, grid, scenario, settings, limit_ratio: float) -> tuple:
    """(start, optimum or DesignError): the exchange loop from the grid's best design (which
    lies in the loop's ratio bracket: :func:`_grid_bounds`)."""
    best = grid.best
    start = (best.entry_theta, best.exit_theta, best.ratio)
    found = optimise_or_error(
        problem, start=start, limit_ratio=limit_ratio,
        ratio_bounds=(settings.min_ratio, settings.max_ratio),
        pitch=scenario.pitch, radius=scenario.radius, dragon=scenario.dragon,
    )  # fmt: skip
    return start, found


def _better(problem: str, found: DesignOptimum, restart: tuple) -> DesignOptimum:
    """The better of the multi-start's optimum and the restart's, with the multi-start's record."""
    again = restart[1]
    if isinstance(again, DesignError):
        return found
    if objective(problem, again) >= objective(problem, found):
        return found
    starts = found.extra.get("starts", [])
    return dataclasses.replace(again, extra={**again.extra, "starts": starts})


def _beaten_message(problem: str, found: DesignOptimum, grid, restart, moved) -> str:
    """Why the optimum of ``problem`` is refused, naming the loop's and the restart's."""
    beating = grid.objective(grid.best) if grid.best is not None else None
    if restart is None:  # the grid did not beat it, so a perturbation did
        return f"the {problem} design {found.design} is beaten by a perturbed design"
    start, again = restart
    said = (
        f"the {problem} design {found.design} is beaten by the brute-force grid's best "
        f"{beating!r}, and the exchange loop restarted from the grid's best {start}"
    )
    if isinstance(again, DesignError):
        return f"{said} failed: {again}"
    value = objective(problem, again)
    why = "a perturbed design beats it" if moved is not None else "the grid's best still beats it"
    return f"{said} ended at {again.design} with {value!r}: {why}"


def _grid_entry(grid, levels: int) -> dict:
    best = grid.best
    return {
        "levels": levels,
        "points": len(grid.points),
        "full_checks": grid.n_full_checks,
        "best": None if best is None else dataclasses.asdict(best),
        "none_better_beyond": GRID_TOL[grid.problem],
        "seconds": grid.seconds,
    }


def _perturbation_entry(moved) -> dict:
    """The perturbation check's verdict and every neighbour's, as plain JSON."""
    return {
        "locally_optimal": moved.locally_optimal,
        "neighbours": [
            {
                "variable": n.variable,
                "delta": n.delta,
                "status": n.status,
                "objective": n.objective,
            }
            for n in moved.neighbours
        ],  # fmt: skip
    }


def _restart_entry(restart: tuple) -> dict:
    """The restart from the grid's best: its start and the optimum it reached."""
    start, again = restart
    return {
        "start": dict(zip(DESIGN_NAMES, start, strict=True)),
        "design": again.design,
        "length_m": again.length,
        "peak_speed_ratio": again.peak_ratio,
        "seconds": again.seconds,
    }


def _front_entry(section: dict, label: str) -> dict:
    return {
        "label": label,
        "bound_rho_bar": section["peak_speed_ratio"],
        "length_m": section["length_m"],
        "peak_speed_ratio": section["peak_speed_ratio"],
        "max_head_speed_m_per_s": section["max_head_speed_m_per_s"],
        "design": section["design"],
    }


def _front_point(item, scenario, settings, limit_ratio: float) -> dict:
    """One bound of the front: its optimum, checked by the independent peak search."""
    if isinstance(item, DesignError):
        return {"label": "", "failed": str(item)}
    check = check_design(
        scenario.pitch, scenario.radius, *item.design.values(), scenario.dragon,
        limit_ratio=limit_ratio,
    )  # fmt: skip
    return {
        "label": "",
        "length_m": item.length,
        "peak_speed_ratio": item.peak_ratio,
        "max_head_speed_m_per_s": item.max_head_speed(settings.limit),
        "design": item.design,
        "independent_peak_ratio": check.peak_ratio,
        "independent_sampled_min_gap_m": check.min_gap,
    }


def pareto_figure(summary: dict) -> plt.Figure:
    """Length against the largest admissible head speed: the front, A, B and the contest."""
    from experiments.figures import plt

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    front = [p for p in summary["pareto_front"] if "length_m" in p]
    speeds = [p["max_head_speed_m_per_s"] for p in front]
    ax.plot(
        speeds,
        [p["length_m"] for p in front],
        "o",
        color="tab:blue",
        label="front: optima measured",
    )
    for p in front:
        if p["label"]:
            ax.annotate(p["label"], (p["max_head_speed_m_per_s"], p["length_m"]),
                        textcoords="offset points", xytext=(6, 4))  # fmt: skip
    contest = summary["contest"]
    if contest["max_head_speed_m_per_s"] is not None:
        ax.plot(contest["max_head_speed_m_per_s"], contest["length_m"], "s", color="0.2",
                label="contest curve")  # fmt: skip
    else:  # the contest's ratio on this disc: the chain is not regular, so it has no v*
        ax.plot([], [], "s", color="0.2", label=f"contest curve: {contest['status']}")
    ax.set_xlabel("largest admissible head speed v* (m/s)")
    ax.set_ylabel("S-curve length L (m)")
    ax.set_title("The trade-off: shorter S-curves need a slower head")
    ax.grid(alpha=0.3)
    ax.legend()
    return fig


def curves_figure(radius: float, curves: dict[str, TurnaroundGeometry]) -> plt.Figure:
    """The S-curves drawn together in the disc, each with its entry and exit."""
    from experiments.figures import plt

    fig, ax = plt.subplots(figsize=(6.4, 6.4))
    phi = np.linspace(0, 2 * np.pi, 400)
    ax.plot(radius * np.cos(phi), radius * np.sin(phi), color="0.6", lw=1, label="disc")
    for (name, g), colour in zip(curves.items(), ("0.2", "tab:orange", "tab:blue"), strict=False):
        points = [g.arc1.point(f) for f in np.linspace(0, 1, 200)]
        points += [g.arc2.point(f) for f in np.linspace(0, 1, 200)]
        x, y = np.array(points).T
        ax.plot(x, y, color=colour, lw=2, label=f"{name}: L = {g.length:.4f} m, k = {g.ratio:.4g}")
        ax.plot(*zip(g.entry, g.exit, strict=True), "o", color=colour, ms=4)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("The contest's S-curve and the designed ones (dots: entry and exit)")
    ax.legend(loc="lower left", fontsize=8)
    return fig
