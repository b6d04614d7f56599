"""How the bench dragon is solved; the scenario API is the front door.

``from solvers import CoilingScenario, TurnaroundScenario`` is the one import a
user needs. The names are loaded on first use (PEP 562), so that importing one
of the independent numpy modules (``solvers.independent``) does not load CasADi.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "CoilingScenario": "solvers.scenario",
    "TurnaroundScenario": "solvers.scenario",
    "Result": "solvers.scenario",
    "TimeGrid": "solvers.scenario",
    "PitchSearch": "solvers.scenario",
    "SpeedLimitSettings": "solvers.scenario",
    "Dragon": "formulation.dragon",
    "CONTEST_DRAGON": "formulation.dragon",
    "load_scenario": "solvers.scenario_files",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'solvers' has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
