"""Numeric evaluation of a path through its CasADi expressions.

The solvers need points, tangents and arc lengths of many handles at once;
``formulation.paths.path_function`` is evaluated on flattened parameter arrays
and the results are given back in the caller's shape.

How, and why so: the scalar SX function is mapped once over a fixed number of
columns (:data:`CHUNK`) and that one map serves every call, chunk after
chunk, the last chunk padded. A map per distinct size would be rebuilt for
every new array size (building a map of 10^5 columns takes a tenth of a
second), and calling the scalar function with a row dispatches column by
column, ten times slower. The chunks are fed through CasADi's function
buffer, which reads the parameters from and writes the results into numpy
memory directly: no DM is created or converted, which costs as much as the
evaluation itself. Every column is evaluated by the same scalar instructions
whatever the chunking, so the values are the ones a single map would give,
bit for bit.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from formulation.paths import Path, path_function, point_function

CHUNK = 4096
"""Columns of the one mapped function per path function (a few per cent of calling overhead)."""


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
        """Every output of ``function`` at every entry of ``u``, each in the shape of ``u``."""
        u = np.asarray(u, float)
        flat = u.ravel()
        n_out = function.n_out()
        if flat.size == 0:
            return [np.empty(u.shape) for _ in range(n_out)]
        mapped = _mapped(function, CHUNK)
        chunks = -(-flat.size // CHUNK)
        padded = np.empty(chunks * CHUNK)
        padded[: flat.size] = flat
        padded[flat.size :] = flat[-1]  # any admissible parameter; its results are dropped
        # The map takes q once per column (column-major: q repeated CHUNK times).
        shape = np.ascontiguousarray(np.tile(self.q.ravel(), CHUNK))
        if shape.size != mapped.nnz_in(1):
            raise ValueError(
                f"q must have {mapped.nnz_in(1) // CHUNK} shape constants, got {self.q.size}"
            )
        results = [np.empty(chunks * CHUNK) for _ in range(n_out)]
        buffer, evaluate = mapped.buffer()
        buffer.set_arg(1, memoryview(shape))
        for i in range(chunks):
            span = slice(i * CHUNK, (i + 1) * CHUNK)
            buffer.set_arg(0, memoryview(padded[span]))
            for k, result in enumerate(results):
                buffer.set_res(k, memoryview(result[span]))
            evaluate()
        return [result[: flat.size].reshape(u.shape) for result in results]


@functools.lru_cache(maxsize=64)
def _mapped(function: ca.Function, size: int) -> ca.Function:
    # A map over exactly `size` columns runs as one compiled loop; built once per
    # path function (CHUNK columns) and reused by every evaluation.
    return function.map(size, "serial")


@functools.lru_cache(maxsize=16)
def _path_functions(path: Path) -> tuple[ca.Function, ca.Function]:
    return path_function(path), point_function(path)
