"""Scenarios: one value that every task, file and study flows through.

A scenario is what a user changes to explore: the dragon, the path's
constants and the head's schedule. It is frozen (hashable, comparable,
picklable), validated at construction (a bad field raises at once, naming
the field and its allowed range), and changing one field gives a new one::

    from solvers import CoilingScenario

    spiral = CoilingScenario(pitch=0.6)
    motion = spiral.motion([0.0, 60.0])        # verified against the numpy solver
    later = spiral.replace(head_speed=1.5, n_benches=100)

Every task that applies is a method. Each returns a :class:`Result` that
keeps its scenario, the answer, and the agreement figures of the
independent checks that ran (the same ones the CLI runs); ``verify=False``
skips those checks, for speed, and the result then says it is unverified.

Each field's default, unit, range and meaning is written once, in its
``field(metadata=spec(...))``; the CLI's options, the scenario files
(:mod:`solvers.scenario_files`) and the JSON schema of the docs are generated
from it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any, ClassVar, Generic, TypeVar

import numpy as np

from formulation.dragon import CONTEST_DRAGON, Dragon
from formulation.turnaround import MAX_RADIUS, TurnaroundGeometry, s_curve
from formulation.validation import check_fields, spec
from solvers.tasks import coiling

if TYPE_CHECKING:  # imported where used: the sweep's module loads the certificate
    from solvers.tasks.min_pitch import CertifyingPool

T = TypeVar("T")

CONTEST_WINDOW = (-100.0, 100.0)
"""Task 4's window (s): the head 100 s before and after entering the S-curve."""


@dataclass(frozen=True)
class Result(Generic[T]):
    """A task's answer with the scenario it answers and the evidence that it is right.

    Attributes
    ----------
    scenario
        The scenario (and, for tasks with settings, ``settings``) it was computed for.
    answer
        The task's own result object (a trajectory, a termination, ...). Its
        attributes are also reachable on the result itself:
        ``result.time`` is ``result.answer.time``.
    verified
        True if every independent check of the task ran and passed (a check
        that fails raises instead); False if ``verify=False`` skipped them.
    checks
        The agreement figures of the checks that ran, name -> number (m, m/s
        or s, named in the key), e.g. ``{"position_m": 3.4e-13}``.
    settings
        The task's own settings, if it has any (e.g. the pitch search of Task 3).
    """

    scenario: Scenario
    answer: T
    verified: bool
    checks: Mapping[str, float] = field(default_factory=dict)
    settings: Any = None

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__") or name == "answer":
            raise AttributeError(name)
        return getattr(self.answer, name)


def _scenario_field(default: float, help: str, unit: str, high: float = math.inf, low=0.0):
    return field(default=default, metadata=spec(help, unit, low, high))


def _count_field(default: int, help: str, low: int, high: int):
    """A field of whole numbers in [low, high]."""
    return field(default=default, metadata=spec(help, low=low, high=high, low_open=False, kind=int))


class _ScenarioBase:
    """What both kinds of scenario share: flat fields, replace, validation."""

    kind: ClassVar[str]

    def __post_init__(self) -> None:
        if not isinstance(self.dragon, Dragon):
            raise ValueError(f"dragon must be a Dragon, got {self.dragon!r}")
        check_fields(self)
        self._check()

    def _check(self) -> None:  # pragma: no cover - overridden
        """Cross-field checks (e.g. the start turn against the pitch)."""

    @classmethod
    def flat_fields(cls) -> list[dataclasses.Field]:
        """The scenario's fields with the dragon's fields in place of ``dragon``."""
        own = [f for f in dataclasses.fields(cls) if f.name != "dragon"]
        return own + list(dataclasses.fields(Dragon))

    @classmethod
    def field_names(cls) -> list[str]:
        """The names of :meth:`flat_fields`: the keys of a scenario file."""
        return [f.name for f in cls.flat_fields()]

    @classmethod
    def from_flat(cls, values: Mapping[str, Any]) -> _ScenarioBase:
        """A scenario from flat fields (dragon fields at the top level); missing = default.

        The tail follows ``body_length`` unless ``tail_length`` is given
        (:meth:`formulation.dragon.Dragon.from_fields`).

        Raises
        ------
        ValueError
            For an unknown key (the message lists the allowed ones) or a bad value.
        """
        allowed = cls.field_names()
        unknown = sorted(set(values) - set(allowed))
        if unknown:
            raise ValueError(
                f"unknown key {unknown[0]!r} for a {cls.kind} scenario; allowed: "
                + ", ".join(allowed)
            )
        dragon_names = {f.name for f in dataclasses.fields(Dragon)}
        dragon = Dragon.from_fields(**{k: v for k, v in values.items() if k in dragon_names})
        return cls(dragon=dragon, **{k: v for k, v in values.items() if k not in dragon_names})

    def as_flat(self) -> dict[str, Any]:
        """Every field, the dragon's flattened in: the ``scenario`` section of ``qN.json``."""
        own = {
            f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "dragon"
        }
        return {**own, **dataclasses.asdict(self.dragon)}

    def replace(self, **changes: Any) -> _ScenarioBase:
        """A new scenario with some fields changed; dragon fields may be named directly.

        ``scenario.replace(pitch=0.6, n_benches=100)`` is
        ``dataclasses.replace(scenario, pitch=0.6, dragon=replace(dragon, n_benches=100))``.
        """
        return type(self).from_flat({**self.as_flat(), **changes})


@dataclass(frozen=True)
class CoilingScenario(_ScenarioBase):
    """Coiling in clockwise along an Archimedean spiral (Tasks 1-3).

    Attributes
    ----------
    pitch
        Spiral pitch (m).
    start_turn
        The turn the head starts on, at polar angle 2 pi start_turn, on +x.
    head_speed
        Speed of the head's front handle along the spiral (m/s).
    dragon
        The dragon (default: the contest's).
    """

    kind: ClassVar[str] = "coiling"

    pitch: float = _scenario_field(0.55, "spiral pitch", "m", coiling.MAX_PITCH)
    start_turn: float = _scenario_field(
        16.0, "turn on which the head starts (on +x)", "turns", coiling.MAX_START_TURN
    )
    head_speed: float = _scenario_field(
        1.0, "speed of the head's front handle", "m/s", coiling.MAX_HEAD_SPEED
    )
    dragon: Dragon = CONTEST_DRAGON

    def _check(self) -> None:
        coiling.check_start(self.pitch, self.start_turn, self.dragon)

    def reachable_time(self) -> float:
        """Latest time (s) the model holds: the head still outside the half-turn radius."""
        return coiling.reachable_time(self.dragon, self.pitch, self.start_turn, self.head_speed)

    def motion(self, times: Iterable[float] | float, *, verify: bool = True) -> Result:
        """Every handle at the given times (s), as one NLP; checked against the numpy solver.

        Returns
        -------
        Result
            ``answer`` is a :class:`solvers.numerics.trajectory.Trajectory`
            (``x``, ``y``, ``speed``: (handles, times) arrays).
        """
        from solvers.numerics.verification import verify_coiling

        times = np.atleast_1d(np.asarray(times, float))
        found = coiling.coiling_trajectory(
            times, self.pitch, self.start_turn, self.head_speed, self.dragon
        )
        if not verify:
            return Result(self, found, False)
        agreement = verify_coiling(found, self.pitch, self.start_turn, self.head_speed, self.dragon)
        return Result(self, found, True, agreement.as_dict())

    def termination(self, *, verify: bool = True) -> Result:
        """The first contact of two non-adjacent benches (Task 2).

        The termination NLP and the exact-rectangle certificate always check
        each other (the answer is the NLP's time within the certificate's
        bracket); ``verify`` adds the comparison of the dragon at that moment
        with the numpy solver.
        """
        from solvers.numerics.verification import verify_coiling
        from solvers.tasks.termination import termination

        found = termination(self.pitch, self.start_turn, self.head_speed, self.dragon)
        checks = {"nlp_minus_certificate_s": found.time - found.certificate.t_hi}
        if not verify:
            return Result(self, found, False, checks)
        agreement = verify_coiling(
            found.trajectory, self.pitch, self.start_turn, self.head_speed, self.dragon
        )
        return Result(self, found, True, {**checks, **agreement.as_dict()})

    def min_pitch(
        self,
        search: PitchSearch | None = None,
        *,
        verify: bool = True,
        report=None,
        workers: int | None = None,
        pool: CertifyingPool | None = None,
        **changes: Any,
    ) -> Result:
        """The smallest pitch that reaches the turnaround disc untouched (Task 3).

        This scenario's pitch is not used (it is the unknown); its dragon,
        start turn and head speed are. ``search`` (or keyword changes of the
        default :class:`PitchSearch`) gives the disc and the sweep.

        The certificates at the answer +- 1e-6 m always run; ``verify`` (and
        ``search.bisect``) adds the independent search of the pitch by the
        certificate alone, without which the result is marked unverified.
        ``workers`` processes sweep the pitches (default: up to 2; 1 inside a
        study's own worker processes), or, instead of ``workers``, those of an
        open ``pool`` (:func:`solvers.tasks.min_pitch.certifying_pool`), which
        stays open.
        """
        from solvers.tasks.min_pitch import WORKERS, min_pitch

        search = dataclasses.replace(search or PitchSearch(), **changes)
        found = min_pitch(
            search.pitches(),
            search.radius,
            self.start_turn,
            self.head_speed,
            self.dragon,
            report=report,
            bisect=verify and search.bisect,
            workers=WORKERS if workers is None else workers,
            pool=pool,
        )
        checks = {
            "pitch_above_nearest_miss_m": found.above.smallest_gap,
            "pitch_below_contact": float(not found.below.feasible),
        }
        if found.bisection is not None:
            low, high = found.bisection
            checks["bisection_low_m"], checks["bisection_high_m"] = low, high
        return Result(self, found, found.bisection is not None, checks, search)

    def at_pitch(self, pitch: float) -> CoilingScenario:
        """The same scenario with another pitch (e.g. the answer of :meth:`min_pitch`)."""
        return self.replace(pitch=pitch)


@dataclass(frozen=True)
class TurnaroundScenario(_ScenarioBase):
    """Coiling in, turning around on the S-curve inside the disc, coiling out (Tasks 4-5).

    Attributes
    ----------
    pitch
        Pitch of the in-spiral (m); the out-spiral is its point reflection.
    radius
        Radius of the turnaround disc (m).
    ratio
        Radius of the first arc over that of the second.
    head_speed
        Speed of the head's front handle along the path (m/s).
    dragon
        The dragon (default: the contest's).
    """

    kind: ClassVar[str] = "turnaround"

    pitch: float = _scenario_field(1.7, "pitch of the in-spiral", "m", coiling.MAX_PITCH)
    radius: float = _scenario_field(4.5, "radius of the turnaround disc", "m", MAX_RADIUS)
    ratio: float = _scenario_field(2.0, "first arc's radius over the second's", "")
    head_speed: float = _scenario_field(
        1.0, "speed of the head's front handle", "m/s", coiling.MAX_HEAD_SPEED
    )
    dragon: Dragon = CONTEST_DRAGON

    def _check(self) -> None:
        from solvers.tasks.turnaround import check_dragon_fits

        check_dragon_fits(self.geometry, self.dragon)

    @cached_property
    def geometry(self) -> TurnaroundGeometry:
        """The S-curve in closed form: arcs, centres, entry, exit, tangent point."""
        return s_curve(self.pitch, self.radius, self.ratio)

    def supported_times(self) -> tuple[float, float]:
        """The window (s) in which the model holds at this head speed."""
        from solvers.tasks.turnaround import supported_times

        return supported_times(self.head_speed, self.dragon)

    def motion(self, times: Iterable[float] | float, *, verify: bool = True) -> Result:
        """Every handle at the given times (s; t = 0: the head enters the S-curve).

        Checked against the independent turnaround solver (numpy and scipy),
        which constructs the S-curve its own way.

        Returns
        -------
        Result
            ``answer`` is a :class:`solvers.numerics.trajectory.Trajectory`.
        """
        return Result(self, *_turnaround_motion(self, self.geometry, times, verify))

    def clearance(self, window: tuple[float, float] = CONTEST_WINDOW) -> Result:
        """The certified smallest gap between non-adjacent benches over ``window`` (s).

        The exact certificate on the independent solver's motion; it is
        itself the independent check, so the result is always verified.

        Raises
        ------
        solvers.tasks.clearance.ContactError
            If two benches touch in the window.
        """
        from solvers.tasks.clearance import turnaround_clearance

        found = turnaround_clearance(self.geometry, self.head_speed, self.dragon, window)
        return Result(self, found, True, {"certified_min_gap_m": found.min_gap_bound})

    def shortest(self, *, verify: bool = True, times: Sequence[float] | None = None) -> Result:
        """The shortest S-curve inside the disc under the arc-fit condition, entered further in.

        The shape NLP's entry angle is checked against the closed form (always);
        ``verify`` adds the motion along the shorter curve at ``times``
        (default: the contest's -100 .. 100 s), checked against the
        independent solver and certified free of contacts over their span.

        Returns
        -------
        Result
            ``answer`` is a :class:`ShortestCurve`.
        """
        from solvers.tasks.clearance import turnaround_clearance
        from solvers.tasks.shortest_turnaround import shortest_turnaround

        by_nlp = shortest_turnaround(self.pitch, self.radius, self.ratio, dragon=self.dragon)
        geometry = s_curve(self.pitch, self.radius, self.ratio, by_nlp.closed_form_entry_theta)
        checks = {"shape_nlp_minus_closed_form_rad": by_nlp.disagreement}
        if not verify:
            return Result(self, ShortestCurve(geometry, by_nlp), False, checks)
        times = (
            np.arange(CONTEST_WINDOW[0], CONTEST_WINDOW[1] + 1)
            if times is None
            else np.asarray(times, float)
        )
        motion, _, agreement = _turnaround_motion(self, geometry, times, True)
        window = (float(times.min()), float(times.max()))
        clearance = turnaround_clearance(geometry, self.head_speed, self.dragon, window)
        checks.update(agreement)
        checks["certified_min_gap_m"] = clearance.min_gap_bound
        return Result(self, ShortestCurve(geometry, by_nlp, motion, clearance), True, checks)

    def speed_limit(self, limit: float | None = None, *, verify: bool = True) -> Result:
        """The largest head speed with no handle faster than ``limit`` (Task 5).

        The NLP route and the independent numpy peak search always check each
        other (the answer is refused if they differ by more than 1e-6 m/s);
        this scenario's head speed is not used (the answer is a head speed).
        """
        from solvers.tasks.speed_limit import speed_limit

        settings = SpeedLimitSettings() if limit is None else SpeedLimitSettings(limit=limit)
        found = speed_limit(settings.limit, self.pitch, self.radius, self.ratio, dragon=self.dragon)
        checks = {
            "independent_minus_nlp_m_per_s": found.disagreement,
            "position_m": found.position_disagreement,
            "speed_ratio": found.ratio_disagreement,
            "finite_difference_speed_ratio": found.finite_difference_disagreement,
        }
        return Result(self, found, True, checks, settings)


Scenario = CoilingScenario | TurnaroundScenario


@dataclass(frozen=True)
class DesignScenario(TurnaroundScenario):
    """A :class:`TurnaroundScenario` for designing the turnaround (``bench-dragon design``).

    The contest's curve (``ratio``) is only compared with the designs, so it need
    not fit the dragon: the arc-fit condition that Tasks 4-5 assume is neither
    necessary nor sufficient for admissibility (docs chapter 6), and the design
    task reports what the independent check finds on that curve instead. A disc
    that holds no admissible S-curve at all is refused by the design task itself.
    """

    def _check(self) -> None:
        self.geometry  # noqa: B018 - the contest's curve must exist (its constants are checked)


def _turnaround_motion(
    scenario: TurnaroundScenario,
    geometry: TurnaroundGeometry,
    times: Iterable[float] | float,
    verify: bool,
) -> tuple[Any, bool, dict]:
    """(trajectory, verified, agreement) of the scenario's dragon on ``geometry``."""
    from solvers.tasks.turnaround import geometry_trajectory, verify_turnaround

    times = np.atleast_1d(np.asarray(times, float))
    found = geometry_trajectory(times, geometry, scenario.head_speed, scenario.dragon)
    if not verify:
        return found, False, {}
    agreement = verify_turnaround(found, geometry, scenario.head_speed, scenario.dragon)
    return found, True, agreement.as_dict()


@dataclass(frozen=True)
class ShortestCurve:
    """The shortest S-curve under the arc-fit condition, and the evidence for it.

    Attributes
    ----------
    geometry
        The shorter S-curve (entered at the closed form's entry angle).
    shape_nlp
        The shape NLP's answer (entry angle, length, multipliers, status).
    motion
        The dragon's motion along it (None if not verified).
    clearance
        Its certificate: no contact, and the smallest gap (None if not verified).
    """

    geometry: TurnaroundGeometry
    shape_nlp: Any
    motion: Any = None
    clearance: Any = None

    @property
    def length(self) -> float:
        """Length of the shorter S-curve (m)."""
        return self.geometry.length


@dataclass(frozen=True)
class TimeGrid:
    """The times of a motion table (Task 1): 0, step, 2 step, ... up to t_end."""

    t_end: float = field(
        default=300.0, metadata=spec("last time", "s", 0.0, math.inf, low_open=False)
    )
    step: float = field(default=1.0, metadata=spec("time step", "s", 0.0))

    def __post_init__(self) -> None:
        check_fields(self)
        self.times()

    def times(self) -> np.ndarray:
        """The grid, validated: at most 100 000 times."""
        count = math.floor(self.t_end / self.step + 1e-9) + 1
        if count > 100_000:
            raise ValueError(
                f"step must be >= t_end / 99999 = {self.t_end / 99_999:g} s "
                f"(at most 100000 times), got {self.step!r}"
            )
        return self.step * np.arange(count)


@dataclass(frozen=True)
class PitchSearch:
    """Where Task 3 looks for the smallest pitch: the disc and the swept pitches."""

    radius: float = field(
        default=4.5, metadata=spec("radius of the turnaround disc", "m", 0.0, MAX_RADIUS)
    )
    sweep_from: float = field(
        default=0.30, metadata=spec("smallest swept pitch", "m", 0.0, coiling.MAX_PITCH)
    )
    sweep_to: float = field(
        default=0.60, metadata=spec("largest swept pitch", "m", 0.0, coiling.MAX_PITCH)
    )
    sweep_step: float = field(
        default=0.01, metadata=spec("pitch step of the sweep", "m", 0.0, coiling.MAX_PITCH)
    )
    bisect: bool = field(
        default=True,
        metadata=spec(
            "also search the pitch by the certificate alone, an independent check (~1 s)",
            kind=bool,
        ),
    )

    def __post_init__(self) -> None:
        check_fields(self)
        self.pitches()

    def pitches(self) -> np.ndarray:
        """The swept pitches: 3 to 400 of them from ``sweep_from`` to ``sweep_to``."""
        if self.sweep_to <= self.sweep_from:
            raise ValueError(
                f"sweep_to must be > sweep_from = {self.sweep_from} m, got {self.sweep_to!r}"
            )
        count = math.floor((self.sweep_to - self.sweep_from) / self.sweep_step + 1e-9) + 1
        if not 3 <= count <= 400:
            raise ValueError(
                f"sweep_step must give 3..400 pitches between {self.sweep_from} and "
                f"{self.sweep_to} m, got {self.sweep_step!r} ({count} pitches)"
            )
        return np.round(self.sweep_from + self.sweep_step * np.arange(count), 12)


@dataclass(frozen=True)
class SpeedLimitSettings:
    """What Task 5 asks: the largest allowed speed of any handle."""

    limit: float = field(
        default=2.0, metadata=spec("largest allowed speed of any handle", "m/s", 0.0, 100.0)
    )

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class DesignSettings:
    """What the turnaround design asks: the speed limit, and how many points of the front."""

    limit: float = field(
        default=2.0, metadata=spec("largest allowed speed of any handle", "m/s", 0.0, 100.0)
    )
    pareto_points: int = _count_field(
        2, "points of the length / speed front besides A and B", 0, 50
    )
    grid_levels: int = _count_field(
        0,
        "refinement levels of the brute-force grid, which also turns on the perturbation "
        "check and restarts the loop from the grid's best where that is better (0: neither; "
        "minutes at contest scale)",
        0,
        8,
    )
    starts: int = _count_field(
        1,
        "starts of the multi-start of A and B: 1 the symmetric curve on the disc's boundary, "
        "2 also entering 1 rad deeper, 3 also exiting 1 rad deeper; the best is kept",
        1,
        3,
    )
    min_ratio: float = field(
        default=0.1,
        metadata=spec("smallest arc ratio k = r1 / r2 the designs may use", "", 0.0, 100.0),
    )
    max_ratio: float = field(
        default=10.0,
        metadata=spec("largest arc ratio k = r1 / r2 the designs may use", "", 0.0, 100.0),
    )
    workers: int = _count_field(
        2,
        "processes that solve and check the designs side by side (the answers do not depend on it)",
        1,
        64,
    )

    def __post_init__(self) -> None:
        check_fields(self)
        if self.min_ratio >= self.max_ratio:
            raise ValueError(
                f"min_ratio must be < max_ratio (the bracket of the arc ratio), got "
                f"min_ratio {self.min_ratio!r} and max_ratio {self.max_ratio!r}"
            )
