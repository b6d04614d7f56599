"""The root of a scalar function that changes sign on an interval, by bisection.

Why not ``scipy.optimize.brentq``: importing ``scipy.optimize`` takes about half
a second (it loads most of scipy), and the two scalar roots the turnaround needs
(the reference S-curve's second radius, the closed form's shortest entry) were
the only reason any task loaded it. Bisection needs nothing, and it halves the
bracket until the two ends are neighbouring floats (or ``xtol`` apart), so with
``xtol = 0`` the answer is the root to the last bit, whatever the function's
shape, as long as it changes sign exactly once in the bracket.
"""

from __future__ import annotations

import math
from collections.abc import Callable

__all__ = ["bisect_root"]


def bisect_root(f: Callable[[float], float], lo: float, hi: float, xtol: float = 0.0) -> float:
    """A root of ``f`` in ``[lo, hi]``, where ``f(lo)`` and ``f(hi)`` differ in sign.

    Parameters
    ----------
    f
        A continuous function of one float.
    lo, hi
        The bracket, finite, ``lo < hi``; ``f`` must be >= 0 at one end and < 0 at
        the other (a zero at an end is returned as it is).
    xtol
        Stop once the bracket is at most this wide (>= 0); 0 runs until its ends
        are neighbouring floats.

    Returns
    -------
    float
        The end of the final bracket where ``|f|`` is smaller.

    Raises
    ------
    ValueError
        If the bracket is not finite and increasing, ``xtol`` is negative, ``f``
        has the same sign (or a NaN) at both ends, or ``f`` is NaN inside.
    """
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"the bracket must be finite with lo < hi; got [{lo!r}, {hi!r}]")
    if not xtol >= 0:
        raise ValueError(f"xtol must be >= 0; got {xtol!r}")
    f_lo, f_hi = f(lo), f(hi)
    if f_lo == 0:
        return lo
    if f_hi == 0:
        return hi
    if not ((f_lo > 0 and f_hi < 0) or (f_lo < 0 and f_hi > 0)):
        raise ValueError(
            f"f must change sign on [{lo!r}, {hi!r}]; got f(lo) = {f_lo!r}, f(hi) = {f_hi!r}"
        )
    while hi - lo > xtol:
        mid = 0.5 * lo + 0.5 * hi  # no overflow for ends near the largest floats
        if not lo < mid < hi:  # neighbouring floats
            break
        f_mid = f(mid)
        if f_mid == 0:
            return mid
        if math.isnan(f_mid):
            raise ValueError(f"f is NaN at {mid!r}, inside the bracket [{lo!r}, {hi!r}]")
        if (f_mid > 0) == (f_lo > 0):
            lo, f_lo = mid, f_mid
        else:
            hi, f_hi = mid, f_mid
    return lo if abs(f_lo) <= abs(f_hi) else hi
