"""Figures drawn in another process while this one computes and writes.

matplotlib takes 0.7 to 1.2 s to import on the project's machine, and Task 2's
three figures about a second to draw. Task 2's certificate holds the
interpreter (many small numpy calls), so a thread (:mod:`experiments.preload`)
cannot hide the import. A spawned process can: it imports the figure modules on
the other core while the task computes, and then draws each figure as soon as
it is handed over, while this process computes the next figure's data and
writes its tables. It hands each figure back as PNG bytes, and this process
writes the files. (Two such processes were slower: their imports took the core
the task computes on.) The figures are the same bytes wherever they are drawn:
the drawing functions get the same arrays (pickled exactly) and matplotlib's
Agg backend is deterministic. The drawing process has matplotlib's default
settings: a change of ``rcParams`` or style in this process does not reach it.

On one core, or inside a pool's worker (``bench-dragon all``), each figure is
drawn here, at once, when it is handed over.
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator
from concurrent.futures import Future
from pathlib import Path
from types import TracebackType
from typing import Any

from experiments.atomic import atomic_write_bytes
from experiments.pools import InProcess, abandon, finish, side_process
from experiments.preload import FIGURES


class SideDrawing:
    """A process that draws figures: ``with SideDrawing() as drawing: drawing.draw(...)``.

    The process starts, and imports the figure modules, as the ``with`` block
    is entered (``beside=False``: the figures are drawn here). Leaving the
    block waits for every figure and raises the first drawing's error; leaving
    it by an error (or Ctrl-C) ends the process at once. The files are
    written here, atomically, so an ended drawing leaves nothing half-written.
    """

    def __init__(self, beside: bool = True) -> None:
        self._beside = beside
        self._pool = InProcess()
        self._drawn: list[tuple[Path, Future[bytes]]] = []

    def __enter__(self) -> SideDrawing:
        self._pool = side_process(imports=(FIGURES,)) if self._beside else InProcess()
        if isinstance(self._pool, InProcess):
            return self
        try:
            with _sigint_held():
                self._pool.submit(_nothing)  # a pool starts its process with its first job
        except BaseException:  # a Ctrl-C held back arrives as the block ends
            abandon(self._pool)
            raise
        return self

    def draw(self, figure: str, path: Path, /, *args: Any, **kwargs: Any) -> None:
        """Draw ``experiments.figures.<figure>(*args, **kwargs)``, to be saved as PNG at ``path``.

        The figure function is named, not passed, so that this process need
        not import matplotlib; the arguments are plain data (arrays, numbers,
        strings). They are pickled when the process takes the job, so they
        must not be changed after they are handed over.
        """
        future = self._pool.submit(_png, figure, args, kwargs)
        self._drawn.append((Path(path), future))

    def wait(self) -> list[Path]:
        """Save every figure handed so far, in order; their paths, or the first drawing's error.

        The PNG files are written here, atomically: a drawing process ended
        half way leaves nothing behind. After an error the figures after it are
        dropped: a later call (or the end of the block) neither saves them nor
        raises the error again.
        """
        drawn, self._drawn = self._drawn, []  # after an error, the figures left are dropped
        saved = []
        for path, future in drawn:
            try:
                png = future.result()
            except Exception as error:
                error.add_note(f"while drawing {path.name}")
                raise
            saved.append(atomic_write_bytes(path, png))
        return saved

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        if kind is not None:
            abandon(self._pool)
            return
        drawn = [future for _, future in self._drawn]
        try:
            self.wait()
        except BaseException:
            abandon(self._pool)
            raise
        finish(self._pool, drawn)


@contextlib.contextmanager
def _sigint_held() -> Iterator[None]:
    """SIGINT held back while the drawing process starts, which inherits the block.

    A terminal sends Ctrl-C to every process of the run. The drawing process
    then never sees it: ending them is this process's part (the ``with``
    block's exit), and one interrupted while it starts or waits would print a
    traceback. Only this thread holds it back: a Ctrl-C meanwhile is taken at
    once by another thread of this process (numpy's BLAS threads, say) or
    reaches this thread when the hold ends; it is not lost.
    """
    if not hasattr(signal, "pthread_sigmask"):  # not POSIX
        yield
        return
    held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, held)


def _nothing() -> None:
    """A job that starts the pool's process (which imports the figure modules)."""


def _png(figure: str, args: tuple, kwargs: dict[str, Any]) -> bytes:
    """The PNG of ``experiments.figures.<figure>(*args, **kwargs)``, as ``save_figure`` saves it."""
    from experiments import figures

    return figures.png_bytes(getattr(figures, figure)(*args, **kwargs))
