"""Numeric evaluation of a path through its CasADi expressions.

The solvers need points, tangents and arc lengths of many handles at once;
``formulation.paths.path_function`` is evaluated on flattened parameter arrays
and the results are given back in the caller's shape.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from formulation.paths import Path, path_function, point_function


@dataclass(frozen=True)
class PathSample:
    """Point, tangent and arc length at an array of parameters (all the same shape)."""

    x: np.ndarray
    y: np.ndarray
    dx_du: np.ndarray
    dy_du: np.ndarray
    s: np.ndarray
    ds_du: np.ndarray


@dataclass
class PathEvaluator:
    """Evaluate ``path`` numerically for shape constants ``q``."""

    path: Path
    q: np.ndarray
    _full: ca.Function = field(init=False, repr=False)
    _points: ca.Function = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._full = _path_functions(self.path)[0]
        self._points = _path_functions(self.path)[1]
        self.q = np.asarray(self.q, float)

    def __call__(self, u: np.ndarray) -> PathSample:
        """Points, tangents and arc lengths at ``u``."""
        return PathSample(*self._evaluate(self._full, u))

    def points(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points (x, y) only: cheaper when no derivative is needed."""
        x, y = self._evaluate(self._points, u)
        return x, y

    def arc_length(self, u: np.ndarray) -> np.ndarray:
        """Arc length at ``u`` (same shape)."""
        return self(u).s

    def _evaluate(self, function: ca.Function, u: np.ndarray) -> list[np.ndarray]:
        u = np.asarray(u, float)
        out = _mapped(function, u.size)(u.reshape(1, -1), self.q)
        return [np.asarray(v, float).reshape(u.shape) for v in out]


@functools.lru_cache(maxsize=64)
def _mapped(function: ca.Function, size: int) -> ca.Function:
    # A map over exactly `size` columns runs as one compiled loop; calling the
    # scalar function with a row would dispatch column by column, ten times
    # slower. Building a large map costs milliseconds, hence the cache.
    return function.map(size, "serial")


@functools.lru_cache(maxsize=16)
def _path_functions(path: Path) -> tuple[ca.Function, ca.Function]:
    return path_function(path), point_function(path)
