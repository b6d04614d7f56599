"""Run-time cross-checks of the NLP against the independent reference solver.

``solvers.independent.reference`` is plain numpy and shares no code with the CasADi model:
it solves the chain handle by handle and gets speeds from the rigid-bench rule.
Every trajectory the project reports is compared with it here, and a
disagreement above the tolerance stops the run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formulation.dragon import Dragon
from solvers.independent import reference
from solvers.numerics.trajectory import Trajectory

POSITION_TOL = 1e-9
"""Largest accepted disagreement of a handle position (m)."""
SPEED_TOL = 1e-9
"""Largest accepted disagreement of a handle speed (m/s)."""


class VerificationError(RuntimeError):
    """The NLP and the independent solver disagree beyond the tolerance."""


@dataclass(frozen=True)
class Agreement:
    """Largest disagreements between the NLP and the reference solver."""

    position: float
    speed: float

    def as_dict(self) -> dict:
        return {"position_m": self.position, "speed_m_per_s": self.speed}


def verify_coiling(
    trajectory: Trajectory,
    pitch: float,
    start_turn: float,
    head_speed: float,
    dragon: Dragon,
) -> Agreement:
    """Compare a coiling-in trajectory with the handle-by-handle solver.

    Raises
    ------
    VerificationError
        If a position differs by more than ``POSITION_TOL`` or a speed by more
        than ``SPEED_TOL``.
    """
    theta = reference.spiral_chain(
        pitch, np.asarray(dragon.link_lengths), trajectory.times, head_speed, 2 * np.pi * start_turn
    )
    x, y = reference.spiral_points(pitch, theta)
    speed = reference.rigid_bench_speeds(pitch, theta, head_speed)
    return compare(trajectory, x, y, speed, "the NLP")


def compare(
    trajectory: Trajectory, x: np.ndarray, y: np.ndarray, speed: np.ndarray, what: str
) -> Agreement:
    """Largest disagreements of ``trajectory`` with independent positions and speeds.

    Raises
    ------
    VerificationError
        If a position differs by more than ``POSITION_TOL`` or a speed by more
        than ``SPEED_TOL``; the message names ``what`` was compared.
    """
    agreement = Agreement(
        position=float(np.max(np.hypot(x - trajectory.x, y - trajectory.y))),
        speed=float(np.max(np.abs(speed - trajectory.speed))),
    )
    if not (agreement.position <= POSITION_TOL and agreement.speed <= SPEED_TOL):
        raise VerificationError(
            f"{what} and the independent solver disagree: positions by "
            f"{agreement.position:.3e} m (allowed {POSITION_TOL:.0e}), speeds by "
            f"{agreement.speed:.3e} m/s (allowed {SPEED_TOL:.0e})"
        )
    return agreement
