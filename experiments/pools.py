"""Where the experiment scripts run their side-by-side jobs: fresh processes, or this one.

The jobs (the tasks of ``bench-dragon all``, the design's loops and checks,
the rows of a study, q2's figures) are deterministic and share nothing, so
their answers do not depend on where they run.
"""

from __future__ import annotations

import contextlib
import importlib
import multiprocessing as mp
import os
import time
from collections.abc import Callable, Iterable
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from typing import Any


class InProcess(Executor):
    """An executor that runs each call at once, in this process (one worker).

    A call's error is handed to the caller by ``result()``, as a pool's would
    be; Ctrl-C (and ``SystemExit``) are not errors of the call and stop the
    caller at once.
    """

    def submit(self, fn, /, *args, **kwargs) -> Future:
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as error:  # noqa: BLE001 - handed to the caller by result()
            future.set_exception(error)
        return future


SIDE_BY_SIDE = min(2, os.cpu_count() or 1)
"""Processes the experiment scripts use side by side by default: two, or one on one core."""

MANAGER_JOIN_TIMEOUT = 5.0
"""Longest wait (s) of :func:`abandon` for a pool's own thread to let its ended workers go."""

_IN_POOL_WORKER = False
"""True in a process of a :func:`local_pool` (set by its initializer)."""


def local_pool(workers: int) -> Executor:
    """A pool of ``workers`` fresh (spawned) processes, or this process alone for 1.

    Spawned rather than forked: CasADi and the BLAS threads do not survive a fork
    safely, and a spawned worker imports only what its job needs. Inside a
    worker of a pool the jobs run in that worker: the outer pool already keeps
    the cores busy (``bench-dragon all`` runs q4, whose shortest curve would
    otherwise get a process of its own, in such a worker).
    """
    if workers <= 1 or _IN_POOL_WORKER:
        return InProcess()
    return _spawned(workers)


def side_process(imports: tuple[str, ...] = ()) -> Executor:
    """One fresh (spawned) process beside this one, as :func:`local_pool` starts them.

    Parameters
    ----------
    imports
        Modules the process imports as it starts (a failed import is left to
        the job's own import, which names what is missing).

    Returns
    -------
    Executor
        A one-process pool; :class:`InProcess` (this process) on one core or
        inside a worker of a pool, whose pool already keeps the cores busy.
    """
    if SIDE_BY_SIDE <= 1 or _IN_POOL_WORKER:
        return InProcess()
    return _spawned(1, imports)


def _spawned(workers: int, imports: tuple[str, ...] = ()) -> ProcessPoolExecutor:
    return ProcessPoolExecutor(
        max_workers=workers,
        mp_context=mp.get_context("spawn"),
        initializer=_start_worker,
        initargs=(imports,),
    )


def timed(job: Callable[..., Any], /, *args: Any, **kwargs: Any) -> tuple[Any, float]:
    """``job(*args, **kwargs)`` and the seconds it took, measured where it ran."""
    started = time.perf_counter()
    return job(*args, **kwargs), time.perf_counter() - started


def abandon(pool: Executor) -> None:
    """Stop ``pool`` at once: its queued jobs are cancelled, its worker processes ended.

    It returns once the pool's thread has let the ended processes go.

    For Ctrl-C or a failure of the caller, whose pool would otherwise run every
    queued job to its end before the ``with`` block lets go. (A
    ``ProcessPoolExecutor`` has no public way to end a running job, so its
    processes are taken from CPython's attribute.) Jobs write their files
    atomically, so an ended job leaves nothing half-written.
    """
    if isinstance(pool, ProcessPoolExecutor):
        workers = list((getattr(pool, "_processes", None) or {}).values())
        manager = getattr(pool, "_executor_manager_thread", None)
        pool.shutdown(wait=False, cancel_futures=True)
        for worker in workers:
            worker.terminate()
        if manager is not None:
            # It joins the ended workers and closes its wake-up pipe. Left running, it
            # may close that pipe while CPython 3.11's exit hook writes to it, which
            # prints an OSError traceback (seen with Ctrl-C on a loaded machine).
            manager.join(timeout=MANAGER_JOIN_TIMEOUT)


def finish(pool: Executor, jobs: Iterable[Future]) -> None:
    """Close ``pool``; ``jobs`` are those of its jobs that may not have ended yet.

    A worker that is let go finalizes its interpreter before it exits, and
    ``shutdown(wait=True)`` waits for that: 0.1 to 0.2 s for q2's drawing
    process, which has matplotlib loaded, at the end of a 2.5 s task. A
    worker whose jobs have all ended holds nothing that is not in their
    results already, so it is ended at once instead (:func:`abandon`). A pool
    with a job still pending or running is shut down as usual: it waits.
    """
    if all(job.done() for job in jobs):
        abandon(pool)
    else:
        pool.shutdown(wait=True)


def _start_worker(imports: tuple[str, ...] = ()) -> None:
    global _IN_POOL_WORKER
    _IN_POOL_WORKER = True
    for module in imports:
        with contextlib.suppress(Exception):  # a job's own import says what is wrong
            importlib.import_module(module)
