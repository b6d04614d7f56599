"""Independent reference solver for the bench dragon on an Archimedean spiral.

This module is a second, self-contained implementation used to check the main
(CasADi/Ipopt) solver.  It deliberately shares no code with the rest of the
project: it only uses numpy.

Geometry
--------
The spiral is ``r = b * theta`` with ``b = pitch / (2 pi)``; the point at polar
angle ``theta`` is ``p(theta) = b theta (cos theta, sin theta)``.  Handles are
numbered ``0..n``; handle 0 is the head's front handle.  The head moves along the
spiral towards smaller polar angle at constant speed ``v``.  The arc length from
the centre is

    s(theta) = (b / 2) * (theta * sqrt(1 + theta^2) + asinh(theta)),

(check: ds/dtheta = |dp/dtheta| = b * sqrt(1 + theta^2), and
d/dtheta [theta sqrt(1+theta^2) + asinh theta] = sqrt(1+theta^2)
+ theta^2 / sqrt(1+theta^2) + 1 / sqrt(1+theta^2) = 2 sqrt(1+theta^2)),
so the head satisfies ``s(theta_0(t)) = s(theta_start) - v t``.

Nearest root behind a handle
----------------------------
Handle ``k+1`` is the smallest ``theta_{k+1} > theta_k`` with
``|p(theta_{k+1}) - p(theta_k)| = d_k``.  Write ``Delta = theta_{k+1} - theta_k``,
``r1 = b theta_k`` and ``r2 = r1 + b Delta``.  By the law of cosines

    D^2(Delta) = r1^2 + r2^2 - 2 r1 r2 cos(Delta)
               = (r2 - r1)^2 + 2 r1 r2 (1 - cos Delta)
               = (b Delta)^2 + 4 r1 r2 sin^2(Delta / 2).

Differentiating (dr2/dDelta = b):

    dD^2/dDelta = 2 b^2 Delta + 4 b r1 sin^2(Delta / 2) + 2 r1 r2 sin(Delta).

On ``(0, pi]`` every term is >= 0 and the first is > 0, so ``D^2`` is strictly
increasing there.  Hence if ``D^2(pi) >= d^2`` the unique root in ``(0, pi]`` is
the nearest one; we find it with a bracketed (safeguarded) Newton iteration.
If ``D^2(pi) < d^2`` (handle close to the centre) the nearest root lies beyond
``pi`` where ``D^2`` need not be monotone; it is then found by a rigorous
left-to-right scan: on an interval ``[a, c]`` with ``|f'| <= L`` we have
``max f <= (f(a) + f(c) + L (c - a)) / 2``, so intervals where this bound is
negative provably contain no root; other intervals are halved.  Since
``D >= r2 - r1 = b Delta``, the root satisfies ``Delta <= d / b``, which bounds
the scan.

Speeds
------
The velocity of handle ``k`` is ``thetadot_k * T(theta_k)`` with tangent
``T(theta) = dp/dtheta = b (cos theta - theta sin theta, sin theta + theta cos theta)``
and ``thetadot_k < 0``.  A bench is rigid, so with ``u = p_k - p_{k+1}``:
``thetadot_k T_k . u = thetadot_{k+1} T_{k+1} . u``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from formulation.validation import require_positive

__all__ = [
    "arc_length",
    "chain_behind",
    "finite_difference_speeds",
    "front_links",
    "rigid_bench_speeds",
    "spiral_chain",
    "spiral_chains",
    "spiral_points",
    "spiral_states",
    "step_behind",
]

_TWO_PI = 2.0 * math.pi
_MAX_NEWTON = 60
_REL_STEP_TOL = 1e-15


# --------------------------------------------------------------------------- #
# validation
# --------------------------------------------------------------------------- #
def _check_link_lengths(link_lengths: np.ndarray) -> np.ndarray:
    d = np.asarray(link_lengths, dtype=float)
    if d.ndim != 1 or d.size == 0:
        raise ValueError(
            f"link_lengths must be a non-empty 1-D array of finite values > 0, got shape {d.shape}"
        )
    if not np.all(np.isfinite(d)) or np.any(d <= 0.0):
        raise ValueError("link_lengths must contain only finite values > 0 (range (0, inf))")
    return d


def front_links(link_lengths: np.ndarray, handles: int) -> np.ndarray:
    """The links of the chain's first ``handles`` handles, head first.

    A chain solved from the head backwards gives those handles from these
    links alone, bit for bit as in the whole chain (:func:`spiral_states`, the
    turnaround's reference motion).

    Raises
    ------
    ValueError
        If ``handles`` is not an integer in [2, number of handles].
    """
    links = np.asarray(link_lengths, dtype=float)
    most = links.size + 1
    if not (isinstance(handles, int | np.integer) and 2 <= handles <= most):
        raise ValueError(
            f"handles must be an integer in [2, {most}] (the chain's handles), got {handles!r}"
        )
    return links[: int(handles) - 1]


def _check_times(times: np.ndarray, s_start: float, head_speed: float) -> np.ndarray:
    t = np.asarray(times, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"times must be a 1-D array, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError("times must contain only finite values")
    t_max = s_start / head_speed
    if t.size and np.max(t) >= t_max:
        raise ValueError(
            "times must satisfy s(theta_start) - head_speed * t > 0 (the head must not "
            f"reach the centre), i.e. t < {t_max!r}; got max(times) = {np.max(t)!r}"
        )
    return t


def _check_theta(theta: np.ndarray) -> np.ndarray:
    th = np.asarray(theta, dtype=float)
    if th.ndim < 1 or th.shape[0] < 2:
        raise ValueError(f"theta must have shape (n_handles >= 2, ...), got shape {th.shape}")
    if not np.all(np.isfinite(th)) or np.any(th <= 0.0):
        raise ValueError("theta must contain only finite values > 0 (range (0, inf))")
    return th


# --------------------------------------------------------------------------- #
# spiral primitives
# --------------------------------------------------------------------------- #
def arc_length(pitch: float, theta: np.ndarray) -> np.ndarray:
    """Arc length of the spiral from the centre to polar angle ``theta``.

    Parameters
    ----------
    pitch : float
        Spiral pitch (distance between turns), in metres, > 0.
    theta : array_like
        Polar angles (>= 0).

    Returns
    -------
    numpy.ndarray
        ``(b/2) * (theta*sqrt(1+theta^2) + asinh(theta))`` with ``b = pitch/(2 pi)``.
    """
    return arc_length_b(require_positive("pitch", pitch) / _TWO_PI, theta)


def arc_length_b(b: float, theta: np.ndarray) -> np.ndarray:
    """:func:`arc_length` for ``b = pitch / (2 pi)``, unchecked: for inner loops whose
    caller has checked the pitch once."""
    th = np.asarray(theta, dtype=float)
    return 0.5 * b * (th * np.sqrt(1.0 + th * th) + np.arcsinh(th))


class _Calls:
    """The columns of one vectorised pass, grouped by the call they belong to.

    :func:`spiral_chain` iterates until every time of its call has converged, so
    the last digits of a time's result depend on the other times of the call.
    When several calls are solved in one pass (:func:`spiral_chains`), every
    group of columns stops iterating where its own call would have stopped, so
    that each column gets the same bits as in a call of its own.

    Parameters
    ----------
    sizes : sequence of int
        Number of columns (times) of each call, each > 0, in column order.
    """

    def __init__(self, sizes: Sequence[int]) -> None:
        self.sizes = np.asarray(sizes, dtype=np.int64)
        self.starts = np.concatenate([[0], np.cumsum(self.sizes)[:-1]])
        self.single = self.sizes.size <= 1
        self.running = np.ones(self.sizes.size, dtype=bool)
        self.columns: np.ndarray | None = None  # None: every column still iterates

    def restart(self) -> _Calls:
        """Every call iterates again (the start of a new iteration)."""
        self.running[:] = True
        self.columns = None
        return self

    def keep(self, new: np.ndarray, old: np.ndarray) -> np.ndarray:
        """``new`` in the columns of the calls still iterating, ``old`` in the others."""
        return new if self.columns is None else np.where(self.columns, new, old)

    def stop(self, converged: np.ndarray) -> bool:
        """End the calls whose columns have all converged; True when no call is left."""
        if self.single:
            return bool(converged.all())
        self.running &= ~np.logical_and.reduceat(converged, self.starts)
        if not self.running.any():
            return True
        self.columns = np.repeat(self.running, self.sizes)
        return False


def _head_theta(b, s_target: np.ndarray, calls: _Calls) -> np.ndarray:
    """Solve ``s(theta) = s_target`` (s_target > 0) by Newton's method.

    ``b`` is a number or one value per column; ``calls`` groups the columns.
    """
    # s is increasing and convex (s'' = b theta / sqrt(1 + theta^2) >= 0), so Newton
    # started from an over-estimate decreases monotonically to the root.  Since
    # theta sqrt(1 + theta^2) >= theta^2 and asinh(theta) >= 0, s(theta) >= b theta^2 / 2,
    # hence sqrt(2 s / b) >= theta is such an over-estimate.
    th = np.sqrt(2.0 * s_target / b)
    calls.restart()
    for _ in range(_MAX_NEWTON):
        q = np.sqrt(1.0 + th * th)
        f = 0.5 * b * (th * q + np.arcsinh(th)) - s_target
        step = f / (b * q)
        th = calls.keep(th - step, th)
        if calls.stop(np.abs(step) <= _REL_STEP_TOL * th):
            break
    return th


def _f_and_df(b: float, r1, d2, delta):
    """Residual D^2 - d^2 and its derivative in Delta."""
    half = 0.5 * delta
    sh = np.sin(half)
    ch = np.cos(half)
    sh2 = sh * sh
    r2 = r1 + b * delta
    bd = b * delta
    f = bd * bd + 4.0 * r1 * r2 * sh2 - d2
    df = 2.0 * b * bd + 4.0 * b * r1 * sh2 + 4.0 * r1 * r2 * sh * ch
    return f, df


def _first_root_beyond_pi(b: float, r1: float, d: float) -> float:
    """Nearest root Delta > pi of D^2(Delta) = d^2 when D^2(pi) < d^2 (scalar).

    Rigorous scan: f < 0 is proven on [pi, a]; interval [a, c] is cleared when the
    Lipschitz bound (f(a) + f(c) + L (c - a)) / 2 < 0, else it is halved.
    """
    d2 = d * d
    hi = d / b  # D >= b Delta, so f(hi) >= 0

    def f(x: float) -> float:
        s = math.sin(0.5 * x)
        bx = b * x
        return bx * bx + 4.0 * r1 * (r1 + bx) * s * s - d2

    # |f'| <= 2 b^2 Delta + 4 b r1 + 2 r1 r2 <= L on [0, hi]
    lip = 2.0 * b * b * hi + 4.0 * b * r1 + 2.0 * r1 * (r1 + b * hi)
    a = math.pi
    fa = f(a)
    step = 0.05
    tol = 1e-10
    lo_br = hi_br = None
    while a < hi:
        c = min(a + step, hi)
        fc = f(c)
        if 0.5 * (fa + fc + lip * (c - a)) < 0.0:
            a, fa = c, fc  # no root in [a, c]
            step *= 2.0
            continue
        if c - a <= tol:
            if fc >= 0.0:
                lo_br, hi_br = a, c
                break
            a, fa = c, fc  # near-tangency below d (|f| tiny): cannot refine further
            continue
        step = 0.5 * (c - a)
    if lo_br is None:
        lo_br, hi_br = a, hi
    # refine inside the tiny bracket: safeguarded Newton
    x = 0.5 * (lo_br + hi_br)
    for _ in range(_MAX_NEWTON):
        fx, dfx = _f_and_df(b, r1, d2, x)
        fx = float(fx)
        dfx = float(dfx)
        if fx < 0.0:
            lo_br = x
        else:
            hi_br = x
        xn = x - fx / dfx if dfx != 0.0 else 0.5 * (lo_br + hi_br)
        if not (lo_br < xn < hi_br):
            xn = 0.5 * (lo_br + hi_br)
        if abs(xn - x) <= _REL_STEP_TOL * (x + r1 / b):
            x = xn
            break
        x = xn
    return x


def _next_delta(
    b, theta1: np.ndarray, theta1_lo: np.ndarray, d: float, calls: _Calls
) -> np.ndarray:
    """Nearest Delta > 0 with |p(theta1 + Delta) - p(theta1)| = d, vectorised.

    ``theta1_lo`` is the low-order part of the polar angle (see :func:`spiral_chain`);
    ``b`` is a number or one value per column, ``calls`` groups the columns.
    """
    r1 = b * theta1 + b * theta1_lo
    d2 = d * d
    # initial guess: chord on the circle of radius r1, then one fixed-point pass of
    # sin^2(Delta/2) = (d^2 - (b Delta)^2) / (4 r1 r2)
    x = np.minimum(0.5 * d / r1, 1.0)
    chord = 2.0 * np.arcsin(x)
    num = d2 - (b * chord) ** 2
    x = np.minimum(np.sqrt(np.maximum(num, 0.0) / (4.0 * r1 * (r1 + b * chord))), 1.0)
    delta = 2.0 * np.arcsin(x)
    if (num <= 0.0).any():  # b * chord >= d only very near the centre; keep a guess > 0
        delta = np.where(num > 0.0, delta, chord)

    bpi = b * math.pi
    f_pi = bpi * bpi + 4.0 * r1 * (r1 + bpi) - d2
    regular = f_pi >= 0.0
    all_regular = bool(regular.all())
    if not all_regular:
        delta = np.where(regular, delta, 0.5 * math.pi)
    # safeguarded Newton on the bracket (0, pi] where f is strictly increasing; the
    # arithmetic is that of _f_and_df, inlined, and the reductions are array methods
    # (the per-call overhead of np.all matters at ~3 steps x 220 links x 240 calls)
    lo = np.zeros_like(theta1)
    hi = np.full_like(theta1, math.pi)
    two_b = 2.0 * b
    four_b_r1 = 4.0 * b * r1
    four_r1 = 4.0 * r1
    calls.restart()
    for _ in range(_MAX_NEWTON):
        half = 0.5 * delta
        sh = np.sin(half)
        sh2 = sh * sh
        bd = b * delta
        r1r2 = four_r1 * (r1 + bd)
        f = bd * bd + r1r2 * sh2 - d2
        df = two_b * bd + four_b_r1 * sh2 + r1r2 * sh * np.cos(half)
        neg = f < 0.0
        lo = np.where(neg, delta, lo)
        hi = np.where(neg, hi, delta)
        new = delta - f / df
        bad = (new < lo) | (new > hi)
        if bad.any():
            new = np.where(bad, 0.5 * (lo + hi), new)
        step = new - delta
        delta = calls.keep(new, delta)
        converged = np.abs(step) <= _REL_STEP_TOL * (theta1 + delta)
        if not all_regular:  # the roots beyond pi are found below
            converged |= ~regular
        if calls.stop(converged):
            break
    if not all_regular:
        b = np.broadcast_to(b, r1.shape)
        for i in np.flatnonzero(~regular):  # rare: handle within about d/2 of the centre
            delta[i] = _first_root_beyond_pi(float(b[i]), float(r1[i]), d)
    return delta


# --------------------------------------------------------------------------- #
# public API
# --------------------------------------------------------------------------- #
def spiral_chain(
    pitch: float,
    link_lengths: np.ndarray,
    times: np.ndarray,
    head_speed: float,
    theta_start: float,
) -> np.ndarray:
    """Polar angles of all handles, solved handle by handle, vectorised over time.

    Parameters
    ----------
    pitch : float
        Spiral pitch in metres, finite and > 0.
    link_lengths : array_like, shape (n_links,)
        Distance between handle ``k`` and ``k+1``, in metres, each finite and > 0.
    times : array_like, shape (m,)
        Times in seconds.  Each must satisfy ``s(theta_start) - head_speed * t > 0``
        (the head has not reached the centre).
    head_speed : float
        Head speed along the spiral in m/s, finite and > 0.
    theta_start : float
        Polar angle of the head at ``t = 0`` (radians), finite and > 0.

    Returns
    -------
    numpy.ndarray, shape (n_links + 1, m)
        ``theta[k, j]`` is the polar angle of handle ``k`` at ``times[j]``;
        ``theta[k+1] - theta[k]`` is the nearest root behind handle ``k``.

    Raises
    ------
    ValueError
        If any argument is outside its allowed range (the message names it).
    """
    return spiral_chains([pitch], link_lengths, [times], [head_speed], [theta_start])[0]


def spiral_chains(
    pitches: Sequence[float],
    link_lengths: np.ndarray,
    times: Sequence[np.ndarray],
    head_speeds: Sequence[float],
    theta_starts: Sequence[float],
) -> list[np.ndarray]:
    """:func:`spiral_chain` for several calls at once, in one vectorised pass.

    Call ``k`` is ``spiral_chain(pitches[k], link_lengths, times[k], head_speeds[k],
    theta_starts[k])``, and its result is that call's, bit for bit: the Newton
    iterations of each call's times stop where they would in a call of its own.
    One pass costs about as much as one call with all the times, which is far
    less than the calls one by one when each has few times (the per-link work
    of a call does not depend on its number of times).

    Parameters
    ----------
    pitches, times, head_speeds, theta_starts : sequence
        One entry per call, all of the same length; each as in :func:`spiral_chain`.
    link_lengths : array_like, shape (n_links,)
        As in :func:`spiral_chain`, the same for every call.

    Returns
    -------
    list of numpy.ndarray
        The result of each call, shape ``(n_links + 1, len(times[k]))``.

    Raises
    ------
    ValueError
        If any argument is outside its allowed range (the message names it), or
        the sequences differ in length.
    """
    theta, _, _, columns = _solve_calls(pitches, link_lengths, times, head_speeds, theta_starts)
    return [_columns(theta, k) for k in columns]


def spiral_states(
    pitches: Sequence[float],
    link_lengths: np.ndarray,
    times: Sequence[np.ndarray],
    head_speeds: Sequence[float],
    theta_starts: Sequence[float],
    handles: int | None = None,
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """Positions and velocities of all handles for several calls, in one vectorised pass.

    The arguments are those of :func:`spiral_chains`; ``handles`` (default: all)
    asks for the first ``handles`` handles only, head first. The chain is solved
    from the head backwards, so these do not depend on the handles behind them,
    and they are the first rows of the whole chain's arrays bit for bit, at a
    fraction of the cost when few are asked for. For call ``k``, with
    ``theta`` its :func:`spiral_chain`, the positions are
    ``spiral_points(pitches[k], theta)`` and the velocities the speeds
    ``rigid_bench_speeds(pitches[k], theta, head_speeds[k])`` times the unit
    tangent dp/dtheta / |dp/dtheta|, dp/dtheta = b (cos t - t sin t, sin t + t cos t),
    in the direction of decreasing theta, except behind a link whose rigidity
    condition thetadot_k (T_k . u) = thetadot_{k+1} (T_{k+1} . u) has factors
    T_k . u and T_{k+1} . u of opposite signs: there thetadot changes sign (the
    handle behind briefly moves outwards). Every value is the one of these
    functions called for that call alone, bit for bit.

    Returns
    -------
    list of tuple of numpy.ndarray
        ``(x, y, vx, vy)`` of each call, each of shape ``(n_links + 1, len(times[k]))``,
        in m and m/s.

    Raises
    ------
    ValueError
        As :func:`spiral_chains`.
    """
    links = _check_link_lengths(link_lengths)
    if handles is not None:
        links = front_links(links, handles)
    theta, b, v, columns = _solve_calls(pitches, links, times, head_speeds, theta_starts)
    state = _handle_state(b, v, theta)
    return [tuple(_columns(a, k) for a in state) for k in columns]


def _solve_calls(pitches, link_lengths, times, head_speeds, theta_starts):
    """Check the calls and solve their chains in one pass.

    Returns the polar angles of all the calls' times as columns of one array,
    b and the head speed (numbers for one call, else one value per column) and
    the columns of each call (a slice, or None for a call without times).
    """
    if not len(pitches) == len(times) == len(head_speeds) == len(theta_starts):
        raise ValueError(
            "pitches, times, head_speeds and theta_starts must have one entry per call, got "
            f"{len(pitches)}, {len(times)}, {len(head_speeds)} and {len(theta_starts)}"
        )
    starts = []
    for pitch, head_speed, theta_start in zip(pitches, head_speeds, theta_starts, strict=True):
        b = require_positive("pitch", pitch) / _TWO_PI
        v = require_positive("head_speed", head_speed)
        th_s = require_positive("theta_start", theta_start)
        starts.append((b, v, 0.5 * b * (th_s * math.sqrt(1.0 + th_s * th_s) + math.asinh(th_s))))
    d = _check_link_lengths(link_lengths)
    checked = [_check_times(t, s, v) for t, (_, v, s) in zip(times, starts, strict=True)]
    busy = [k for k, t in enumerate(checked) if t.size]
    sizes = [checked[k].size for k in busy]
    if len(busy) == 1:  # one call: b and v are numbers, as in a call of its own
        b, v = starts[busy[0]][:2]
    else:
        b = np.repeat([starts[k][0] for k in busy], sizes).reshape(-1)
        v = np.repeat([starts[k][1] for k in busy], sizes).reshape(-1)
    target = [starts[k][2] - starts[k][1] * checked[k] for k in busy]
    theta = _chain(b, np.concatenate(target) if busy else np.empty(0), d, _Calls(sizes))
    columns: list[slice | None] = [None] * len(checked)
    ends = np.cumsum(sizes)
    for k, end, size in zip(busy, ends, sizes, strict=True):
        columns[k] = slice(int(end) - size, int(end))
    return theta, b, v, columns


def _columns(a: np.ndarray, k: slice | None) -> np.ndarray:
    """Columns ``k`` of ``a`` as an array of their own (no columns: none)."""
    if k is None:
        return np.empty((a.shape[0], 0))
    return a if k.stop - k.start == a.shape[1] else np.ascontiguousarray(a[:, k])


def chain_behind(pitch: float, link_lengths: np.ndarray, head_theta: np.ndarray) -> np.ndarray:
    """Polar angles of the handles behind heads at polar angles ``head_theta``.

    The chain of :func:`spiral_chain`, started from the head's polar angle
    instead of a time: a caller that has a handle on the spiral continues the
    chain behind it (the turnaround's reference solver does the same one link at
    a time, with :func:`step_behind`).

    Parameters
    ----------
    pitch, link_lengths
        As in :func:`spiral_chain`.
    head_theta : array_like, shape (m,)
        Polar angle of the first handle of each chain (radians), finite and > 0.

    Returns
    -------
    numpy.ndarray, shape (n_links + 1, m)
        Row 0 is ``head_theta``; ``theta[k+1] - theta[k]`` is the nearest root
        behind handle ``k``.

    Raises
    ------
    ValueError
        If any argument is outside its allowed range (the message names it).
    """
    b = require_positive("pitch", pitch) / _TWO_PI
    th = np.asarray(head_theta, dtype=float)
    if th.ndim != 1 or not np.all(np.isfinite(th) & (th > 0.0)):
        raise ValueError("head_theta must be a 1-D array of finite values > 0 (range (0, inf))")
    calls = _Calls([th.size])
    return _chain_from(b, th, _check_link_lengths(link_lengths), calls)


def _chain(b, s_target: np.ndarray, d: np.ndarray, calls: _Calls) -> np.ndarray:
    """The polar angles of all handles for the head's arc lengths ``s_target`` (one per column)."""
    return _chain_from(b, _head_theta(b, s_target, calls), d, calls)


def _chain_from(b, hi: np.ndarray, d: np.ndarray, calls: _Calls) -> np.ndarray:
    """The polar angles of all handles behind heads at polar angles ``hi`` (one per column)."""
    out = np.empty((d.size + 1, hi.size))
    out[0] = hi
    # theta_k is carried as an unevaluated sum hi + lo (compensated summation), so the
    # rounding of theta_k + Delta_k does not accumulate along the 200+ links: each
    # returned theta is within about half an ulp of the exact chain.
    lo = np.zeros_like(hi)
    for k in range(d.size):
        hi, lo = step_behind(b, hi, lo, float(d[k]), calls)
        out[k + 1] = hi
    return out


def step_behind(
    b: float, hi: np.ndarray, lo: np.ndarray, d: float, calls: _Calls | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The polar angles, as compensated sums ``hi + lo``, of the handles ``d`` behind ``hi + lo``.

    One link of the chain (:func:`chain_behind`), unchecked: ``b = pitch / (2 pi)``,
    ``hi`` > 0 finite, ``lo`` its low-order part (zeros for an angle known only to
    rounding), ``d`` > 0. The turnaround's reference solver steps the handles it has
    on the in-spiral with it, one link at a time. ``calls`` (this module's own
    grouping of columns into calls, :class:`_Calls`) is for :func:`spiral_chains`;
    by default the columns are one call.
    """
    delta = _next_delta(b, hi, lo, d, _Calls([hi.size]) if calls is None else calls)
    s_new = hi + delta  # TwoSum(hi, delta)
    bv = s_new - hi
    lo = lo + ((hi - (s_new - bv)) + (delta - bv))
    hi = s_new + lo  # renormalise
    lo = lo - (hi - s_new)
    return hi, lo


def spiral_points(pitch: float, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cartesian coordinates of spiral points.

    Parameters
    ----------
    pitch : float
        Spiral pitch in metres, finite and > 0.
    theta : array_like
        Polar angles (any shape).

    Returns
    -------
    x, y : numpy.ndarray
        ``b theta cos theta`` and ``b theta sin theta``, same shape as ``theta``.
    """
    b = require_positive("pitch", pitch) / _TWO_PI
    th = np.asarray(theta, dtype=float)
    r = b * th
    return r * np.cos(th), r * np.sin(th)


def rigid_bench_speeds(pitch: float, theta: np.ndarray, head_speed: float) -> np.ndarray:
    """Handle speeds from the rigid-bench rule.

    Each handle moves along the spiral tangent, in the direction of decreasing
    polar angle; the head moves at ``head_speed``.  For a bench between handles
    ``k`` and ``k+1`` the velocity components along the bench are equal:
    ``(v_k - v_{k+1}) . (p_k - p_{k+1}) = 0``.

    Parameters
    ----------
    pitch : float
        Spiral pitch in metres, finite and > 0.
    theta : array_like, shape (n_handles, ...)
        Polar angles of the handles, handle index first (e.g. the output of
        :func:`spiral_chain`); finite and > 0.
    head_speed : float
        Head speed in m/s, finite and > 0.

    Returns
    -------
    numpy.ndarray
        Speeds (m/s), same shape as ``theta``.

    Raises
    ------
    ValueError
        If any argument is outside its allowed range (the message names it).
    """
    p = require_positive("pitch", pitch)
    v = require_positive("head_speed", head_speed)
    th = _check_theta(theta)
    b = p / _TWO_PI
    c, s = np.cos(th), np.sin(th)
    r = b * th
    x, y = r * c, r * s
    tx, ty = b * (c - th * s), b * (s + th * c)  # dp/dtheta
    return _rigid_speeds(b, v, th, tx, ty, x[:-1] - x[1:], y[:-1] - y[1:])


def _rigid_speeds(b, v, th, tx, ty, ux, uy) -> np.ndarray:
    """The rigid-bench rule: speeds from the tangents dp/dtheta and u = p_k - p_{k+1}."""
    ratio = (tx[:-1] * ux + ty[:-1] * uy) / (tx[1:] * ux + ty[1:] * uy)
    tnorm = b * np.sqrt(1.0 + th * th)
    thetadot = np.empty_like(th)
    thetadot[0] = -v / tnorm[0]
    thetadot[1:] = thetadot[0] * np.cumprod(ratio, axis=0)
    return np.abs(thetadot) * tnorm


def _handle_state(b, v, th: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Positions and velocities (see :func:`spiral_states`); b and v numbers or per column."""
    c, s = np.cos(th), np.sin(th)
    r = b * th
    x, y = r * c, r * s
    tx, ty = c - th * s, s + th * c  # dp/dtheta divided by b
    ux, uy = x[:-1] - x[1:], y[:-1] - y[1:]
    speed = _rigid_speeds(b, v, th, b * tx, b * ty, ux, uy)
    flip = np.sign((tx[:-1] * ux + ty[:-1] * uy) * (tx[1:] * ux + ty[1:] * uy))
    sign = np.concatenate([np.ones_like(th[:1]), np.cumprod(flip, axis=0)])
    scale = -sign * speed / np.hypot(tx, ty)  # the head moves towards smaller theta
    return x, y, scale * tx, scale * ty


def finite_difference_speeds(
    pitch: float,
    link_lengths: np.ndarray,
    times: np.ndarray,
    head_speed: float,
    theta_start: float,
    h: float = 1e-4,
) -> np.ndarray:
    """Handle speeds from central finite differences of positions.

    Parameters
    ----------
    pitch, link_lengths, times, head_speed, theta_start
        As in :func:`spiral_chain`; ``times + h`` must also be valid times.
    h : float, optional
        Time step in seconds, finite and > 0 (default ``1e-4``).

    Returns
    -------
    numpy.ndarray, shape (n_links + 1, m)
        ``|p(t + h) - p(t - h)| / (2 h)`` for every handle and time.

    Raises
    ------
    ValueError
        If any argument is outside its allowed range (the message names it).
    """
    hh = require_positive("h", h)
    t = np.asarray(times, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"times must be a 1-D array, got shape {t.shape}")
    th = spiral_chain(
        pitch, link_lengths, np.concatenate([t - hh, t + hh]), head_speed, theta_start
    )
    x, y = spiral_points(pitch, th)
    m = t.size
    return np.hypot(x[:, m:] - x[:, :m], y[:, m:] - y[:, :m]) / (2.0 * hh)
