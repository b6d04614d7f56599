"""Importing the figure modules in a background thread while a task computes.

matplotlib takes about 0.7 s to import, before a task can draw. The tasks spend
most of their time in CasADi, Ipopt and numpy, which let another Python thread
run meanwhile, so a thread that imports the figure modules during the solve
makes that time nearly free: ``bench-dragon q5`` ran in 4.40 s instead of 5.21 s
with the import in a thread (one measurement; the solve itself took as long).
The figures are still drawn in the main thread, after :func:`Preload.ready`.

A task whose heavy part holds the interpreter (many small numpy calls, as the
certificates do) gains little from the thread itself. Task 3 uses it all the
same, for another reason: imported before its certifying worker was started,
matplotlib kept the worker's core idle for 0.65 s. In a thread started after
the worker, the worker starts at once, and the import shares this process's
interpreter with this process's share of the sweep, which is why that share is
the smaller one (:func:`solvers.tasks.min_pitch._shares`). Both together: q3
took 8.50 s instead of 9.22 s (medians of 5 runs each, ``python -m
experiments.benchmark --against 9466611 --only "bench-dragon q3"``).
"""

from __future__ import annotations

import contextlib
import importlib
from concurrent.futures import Future, ThreadPoolExecutor

FIGURES = "experiments.figures"
"""The module that sets matplotlib's backend and imports pyplot (the slow part)."""


class Preload:
    """Modules being imported in a background thread (:func:`preload`)."""

    def __init__(self, future: Future) -> None:
        self._future = future

    def ready(self) -> None:
        """Wait until the modules are imported.

        If the thread's import failed, the error is left for the main thread's
        own import of the module to raise (or to succeed, for an import that
        only failed because two threads imported at once).
        """
        with contextlib.suppress(Exception):  # the caller's own import says what is wrong
            self._future.result()


def preload(*modules: str) -> Preload:
    """Start importing ``modules`` (default: the figure modules) in a background thread."""
    pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="preload")
    future = pool.submit(lambda: [importlib.import_module(m) for m in modules or (FIGURES,)])
    pool.shutdown(wait=False)
    return Preload(future)
