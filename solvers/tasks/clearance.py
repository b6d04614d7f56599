"""The turnaround's clearance: the certified smallest gap between benches over a window.

The exact certificate of Task 2 (:mod:`solvers.independent.certificate`) runs
on the independent solver's motion along the composite path
(:mod:`solvers.independent.turnaround_reference`), so the clearance shares no
code with the NLP that produced the motion it vouches for.
"""

from __future__ import annotations

from formulation.dragon import Dragon
from formulation.turnaround import TurnaroundGeometry
from solvers.independent import turnaround_reference
from solvers.independent.certificate import Certificate, CertificateSettings, certify
from solvers.tasks.turnaround import reference_curve

RATE_MARGIN = 1.0
"""The certificate's rate inflation on the turnaround: the speeds kink where handles cross
the path's joints, so the margin is wider than the spiral's 0.5."""


class ContactError(RuntimeError):
    """Two non-adjacent benches touch during a motion that was meant to be collision-free."""


def turnaround_clearance(
    geometry: TurnaroundGeometry,
    head_speed: float,
    dragon: Dragon,
    window: tuple[float, float],
) -> Certificate:
    """Certify that no two non-adjacent benches touch in ``window`` (s); the smallest gap.

    Raises
    ------
    ContactError
        If the certificate proves a contact (the message names the pair and the moment).
    """
    motion = turnaround_reference.motion(reference_curve(geometry), dragon.link_lengths, head_speed)
    settings = CertificateSettings(rate_margin=RATE_MARGIN)
    found = certify(motion, dragon, float(window[0]), float(window[1]), settings)
    if found.contact:
        raise ContactError(
            f"benches {found.pair} touch at {found.t_hi:.6f} s during the turnaround "
            f"(pitch {geometry.pitch} m, radius {geometry.radius} m, ratio {geometry.ratio})"
        )
    return found
