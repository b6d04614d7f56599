"""Jobs run side by side in forked copies of this process (the drawing process's).

A process that has done its expensive imports (q2's drawing process: matplotlib)
can run several jobs at once by forking: each copy starts with everything
loaded, runs one job and sends its outcome back through a pipe. That is safe
only where nothing of the process breaks in a fork, so a process opts in with
:func:`allow`, which refuses where CasADi is loaded (its threads do not survive a
fork) and where a copy cannot be made to end with its parent. The drawing
process has one other thread, OpenBLAS's, which prepares itself for a fork
(``pthread_atfork``).

A copy ends with the process that forked it (Linux's parent-death signal,
SIGTERM): a copy left running after its parent was ended would hold the
parent's inherited pipes open (a ``ProcessPoolExecutor``'s, for one, whose
owner then waits for it). A copy inherits the parent's signal mask, so one
forked from the drawing process holds SIGINT back as that process does.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import pickle
import signal
import sys
import traceback
from collections.abc import Callable, Sequence
from typing import Any

Outcome = Any
"""What a job returned, or the exception it raised (an ``Exception``, as a value)."""

_PR_SET_PDEATHSIG, _PR_GET_PDEATHSIG = 1, 2
"""prctl's options for the signal sent when the parent ends (linux/prctl.h)."""

_prctl: Callable[..., int] | None = None
"""libc's prctl, once :func:`allow` found that it works here; None: no copies are forked."""
_copies = 0
"""Copies forked by this process so far (:func:`copies_forked`)."""


def allow() -> bool:
    """Let :func:`side_by_side` fork copies of this process, where that is safe; whether it is.

    Safe on Linux, where a copy can be made to end with its parent (``prctl``,
    tried here once, so that a copy need not load anything), in a process that
    has not loaded CasADi.
    """
    global _prctl
    if not sys.platform.startswith("linux") or "casadi" in sys.modules:
        return False
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
        current = ctypes.c_int()
        if prctl(_PR_GET_PDEATHSIG, ctypes.byref(current), 0, 0, 0) != 0:
            return False
    except (OSError, AttributeError):  # no libc prctl
        return False
    _prctl = prctl
    return True


def copies_forked() -> int:
    """How many copies this process has forked (for the tests: did the jobs run side by side)."""
    return _copies


def side_by_side(
    function: Callable[..., Any], jobs: Sequence[tuple], elsewhere: bool = True
) -> list[Outcome]:
    """``function(*job)`` for every job, in order; a job's exception is its entry.

    The first job runs here and each other one in a forked copy, all at once,
    if :func:`allow` let this process fork (and CasADi is still not loaded);
    otherwise one after the other, here. ``elsewhere``: the outcomes are sent
    to another process, so each exception also carries its traceback as a note
    (pickling drops the traceback itself).
    """
    fork = _prctl is not None and "casadi" not in sys.modules
    others: list[Callable[[], Outcome]] = []
    try:
        for job in jobs[1:]:
            others.append(_in_copy(function, job) if fork else _here(function, job, elsewhere))
        first = _here(function, jobs[0], elsewhere)()
    finally:  # every copy forked is waited for, whatever happens here
        rest = [other() for other in others]
    return [first, *rest]


def _here(function: Callable[..., Any], job: tuple, elsewhere: bool) -> Callable[[], Outcome]:
    """``function(*job)`` run here, now: a function that returns its outcome."""
    try:
        outcome = function(*job)
    except Exception as error:  # noqa: BLE001 - the caller raises it for its job
        if elsewhere:
            error.add_note("".join(traceback.format_exception(error)).rstrip())
        outcome = error
    return lambda: outcome


def _in_copy(function: Callable[..., Any], job: tuple) -> Callable[[], Outcome]:
    """``function(*job)`` run by a forked copy of this process: a function that waits for it.

    The copy pickles the outcome into a pipe and ends without cleaning up
    after this process (``os._exit``). Where no copy can be made (no pipe or
    no process left), the job runs here.
    """
    global _copies
    try:
        read, write = os.pipe()
    except OSError:
        return _here(function, job, elsewhere=True)
    parent = os.getpid()
    try:
        pid = os.fork()
    except OSError:
        os.close(read)
        os.close(write)
        return _here(function, job, elsewhere=True)
    if pid == 0:  # the copy
        status = 1
        try:
            os.close(read)
            _end_with(parent)
            answer = pickle.dumps(_here(function, job, elsewhere=True)())
            with os.fdopen(write, "wb") as pipe:
                pipe.write(answer)
            status = 0
        finally:
            os._exit(status)
    _copies += 1
    os.close(write)

    def wait() -> Outcome:
        with os.fdopen(read, "rb") as pipe:
            answer = pipe.read()  # to the end first: the copy blocks on a full pipe
        _, status = os.waitpid(pid, 0)
        with contextlib.suppress(Exception):  # a cut-off answer is no answer
            return pickle.loads(answer)
        return RuntimeError(
            f"the copy of this process running {getattr(function, '__name__', function)} "
            f"ended without an answer (exit code {os.waitstatus_to_exitcode(status)})"
        )

    return wait


def _end_with(parent: int) -> None:
    """In a copy: be sent SIGTERM when ``parent`` ends; end now if it has ended already."""
    if _prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0) != 0 or os.getppid() != parent:
        os._exit(1)
