"""The chain constraints of one time slice: head on schedule, every link rigid.

For handle parameters u_0 .. u_n (n = number of benches) at time t:

* head:  s(u_0) - s(u_start) + v t = 0   - the head's front handle has moved
  v t along the path since t = 0 (s is the arc length, which grows towards
  the tail, hence the sign);
* link k: (|p(u_k) - p(u_{k+1})|^2 - d_k^2) / (2 d_k) = 0  - handles k and k+1
  are one link length d_k apart.

The squared distance keeps the residual smooth; dividing by 2 d_k makes it
equal to |p_k - p_{k+1}| - d_k to first order, so it reads in metres.

These n + 1 equations in n + 1 unknowns are the whole kinematic model; which
of their several roots is the physical one is decided by the initial guess and
certified afterwards (``solvers.numerics.roots``).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from formulation.dragon import Dragon
from formulation.paths import Path


@dataclass(frozen=True)
class SliceLayout:
    """How the slice parameter vector ``q`` is laid out.

    ``q = [path shape constants..., head speed v (m/s), head start parameter u_start]``.
    """

    n_path_params: int

    @property
    def size(self) -> int:
        return self.n_path_params + 2

    def split(self, q: ca.SX | ca.MX) -> tuple[ca.SX | ca.MX, ca.SX | ca.MX, ca.SX | ca.MX]:
        """Split ``q`` into (path constants, head speed, head start parameter)."""
        k = self.n_path_params
        return q[:k], q[k], q[k + 1]

    def pack(self, path_params: np.ndarray, head_speed: float, head_start: float) -> np.ndarray:
        """Numeric ``q`` for the given path constants, head speed and start."""
        return np.concatenate([np.asarray(path_params, float), [head_speed, head_start]])


def chain_residual(
    path: Path,
    dragon: Dragon,
    u: ca.SX,
    t: ca.SX,
    q: ca.SX,
    layout: SliceLayout,
    points: tuple[ca.SX, ca.SX] | None = None,
) -> ca.SX:
    """Residuals (n_handles,) of the head equation and every link equation.

    Parameters
    ----------
    path
        The curve every handle lies on.
    dragon
        Supplies the link lengths.
    u
        Handle parameters, shape ``(n_handles, 1)``, head first.
    t
        Time in seconds (scalar symbol).
    q
        Slice parameters, laid out as ``layout`` says.
    layout
        The layout of ``q``.
    points
        ``path.point(u, shape)``, if the caller has built it already: an NLP
        whose other rows use the same points then holds one copy of their
        expressions, not two (SX does not merge equal expressions by itself),
        and CasADi derives half as much.
    """
    shape, speed, start = layout.split(q)
    x, y = path.point(u, shape) if points is None else points
    head = path.arc_length(u[0], shape) - path.arc_length(start, shape) + speed * t
    d = ca.DM(dragon.link_lengths)
    dx = x[:-1] - x[1:]
    dy = y[:-1] - y[1:]
    links = (dx**2 + dy**2 - d**2) / (2 * d)
    return ca.vertcat(head, links)


def chain_function(path: Path, dragon: Dragon) -> tuple[ca.Function, SliceLayout]:
    """The slice residual as a CasADi Function ``chain(u, t, q) -> g``.

    Built on SX (scalar expressions), which is what makes the mapped NLP and its
    derivatives cheap to evaluate. Built once per (path, dragon) and process, as
    is :func:`chain_jacobian_function` of it: a Function never changes, every
    model built on it reads the path's constants from ``q``, and building the
    two took about 0.1 s each for the turnaround, at every solver and NLP build.
    A path that cannot be hashed gets a new Function at every call.
    """
    try:
        return _cached_chain_function(path, dragon)
    except TypeError:  # unhashable: nothing to key a cache on
        return _build_chain_function(path, dragon)


@functools.lru_cache(maxsize=32)
def _cached_chain_function(path: Path, dragon: Dragon) -> tuple[ca.Function, SliceLayout]:
    return _build_chain_function(path, dragon)


def _build_chain_function(path: Path, dragon: Dragon) -> tuple[ca.Function, SliceLayout]:
    layout = SliceLayout(n_path_params=len(path.params))
    u = ca.SX.sym("u", dragon.n_handles)
    t = ca.SX.sym("t")
    q = ca.SX.sym("q", layout.size)
    g = chain_residual(path, dragon, u, t, q, layout)
    return ca.Function("chain", [u, t, q], [g], ["u", "t", "q"], ["g"]), layout


@functools.lru_cache(maxsize=32)
def chain_jacobian_function(chain: ca.Function) -> ca.Function:
    """``chain_jacobian(u, t, q) -> (dg_du, dg_dt)`` of one time slice.

    These are the two Jacobians of the implicit-function theorem; dg_du is
    lower bidiagonal (the head equation involves u_0 alone, link k involves
    u_k and u_{k+1}).
    """
    u, t, q = (ca.SX.sym(name, chain.size1_in(i)) for i, name in enumerate(("u", "t", "q")))
    g = chain(u, t, q)
    return ca.Function(
        "chain_jacobian",
        [u, t, q],
        [ca.jacobian(g, u), ca.jacobian(g, t)],
        ["u", "t", "q"],
        ["dg_du", "dg_dt"],
    )
