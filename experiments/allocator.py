"""glibc's allocator told to keep the memory numpy frees, for the run's next arrays.

The certificates and the reference solvers make and drop arrays of 0.1 to
tens of MB thousands of times. By default glibc maps each large array afresh
(``mmap``, above a threshold that it raises only as such arrays are freed) and
gives the heap's free top back to the system (above the trim threshold), so
the next array of the same size has its pages faulted in afresh. On Task 2's
certificate, a call in a fresh process: 71,000 page faults and 0.26 s of
system time; the next calls 24,000 to 37,000 faults. With both thresholds
raised the next calls fault 10 times at most, and a call takes about 0.8
instead of 0.9 to 1.0 s. Only where the memory comes from changes: the files
of q2, q4 and q5 came out the same, byte for byte (the JSON files but for
their wall times), with and without.

Both thresholds go together: raising one alone fixes the other at its start
value, and then every large array's pages are faulted in afresh (Task 2's
certificate took twice as long with the trim threshold alone raised).
"""

from __future__ import annotations

import ctypes
import os
import platform
import sys

MMAP_THRESHOLD = 64 << 20
"""Bytes: arrays up to this size come from the heap, where freed memory is reused."""
TRIM_THRESHOLD = 256 << 20
"""Bytes of free memory at the heap's top that are kept rather than given back."""

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # mallopt's parameter numbers (malloc.h)
ENVIRONMENT = {
    "MALLOC_MMAP_THRESHOLD_": str(MMAP_THRESHOLD),
    "MALLOC_TRIM_THRESHOLD_": str(TRIM_THRESHOLD),
}
"""What the processes started from here read when they start (glibc's own variables)."""


def keep_freed_memory() -> bool:
    """Raise glibc's mmap and trim thresholds here and in the processes started from here.

    This process calls ``mallopt``; the processes it starts (pools' workers,
    the drawing process, subprocesses) inherit :data:`ENVIRONMENT`, which glibc
    reads as they start.

    Returns
    -------
    bool
        Whether the thresholds were raised: not where the C library is not
        glibc (macOS, Windows, musl), and not where the user has set either
        threshold already, by its variable or glibc's tunables (their choice
        is kept). If glibc refused the second (it accepts both from 2.26 on),
        the first stays raised and the processes started later get neither.
    """
    if not sys.platform.startswith("linux") or platform.libc_ver()[0] != "glibc":
        return False
    tunables = os.environ.get("GLIBC_TUNABLES", "")
    if any(name in os.environ for name in ENVIRONMENT) or any(
        f"glibc.malloc.{name}_threshold" in tunables for name in ("mmap", "trim")
    ):
        return False
    try:
        libc = ctypes.CDLL(None)
        done = libc.mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1
        done = done and libc.mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
    except (OSError, AttributeError):
        return False
    if done:
        os.environ.update(ENVIRONMENT)
    return done
