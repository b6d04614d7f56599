"""Animations: the dragon coiling in up to the termination moment, and turning around.

``bench-dragon animate q1|q2|q4`` writes ``q1_coiling.gif`` (from the start to
the termination moment), ``q2_termination.gif`` (the last turns before it,
slower) or ``q4_turnaround.gif`` (-100 s to 100 s) through matplotlib's
Pillow writer, and an MP4 beside it when ffmpeg is installed. The frames come
from the same solvers as the tasks (one NLP per animation) and every file is
written atomically.
"""

from __future__ import annotations

import math
import os
import shutil
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib import animation

from experiments.figures import plt
from experiments.progress import Progress
from formulation.dragon import Dragon
from formulation.paths import ArchimedeanSpiral
from formulation.turnaround import TurnaroundPath, s_curve
from solvers.numerics.path_eval import PathEvaluator
from solvers.tasks.coiling import coiling_trajectory
from solvers.tasks.termination import termination
from solvers.tasks.turnaround import turnaround_trajectory


@dataclass(frozen=True)
class AnimationSettings:
    """Which animation, and how it is sampled.

    Attributes
    ----------
    which
        ``q1`` (coiling in to the termination moment), ``q2`` (the last 60 s
        before it, recomputing the moment) or ``q4`` (the turnaround).
    frames
        Number of frames (2..2000).
    fps
        Frames per second of the file.
    """

    which: str = "q4"
    frames: int = 80
    fps: int = 12

    def validate(self) -> None:
        if self.which not in ("q1", "q2", "q4"):
            raise ValueError(f"which must be one of q1, q2, q4, got {self.which!r}")
        if not (isinstance(self.frames, int) and 2 <= self.frames <= 2000):
            raise ValueError(f"frames must be an integer in 2..2000, got {self.frames!r}")
        if not (isinstance(self.fps, int) and 1 <= self.fps <= 60):
            raise ValueError(f"fps must be an integer in 1..60, got {self.fps!r}")


def run(settings: AnimationSettings, out: Path, progress: Progress | None = None) -> dict:
    """Compute the frames, draw and write the animation into ``out``; return a summary."""
    settings.validate()
    progress = progress or Progress("animate", stream=None)
    out = Path(out)
    dragon = Dragon()
    with progress.step(f"solving the motion for {settings.frames} frames"):
        times, x, y, path_xy, title, name = _motion(settings, dragon)
    written = []
    with progress.step(f"drawing and writing {name}.gif"):
        figure, update = _figure(times, x, y, path_xy, title)
        frames = len(times)
        _save(figure, update, frames, out / f"{name}.gif", animation.PillowWriter(fps=settings.fps))
        written.append(f"{name}.gif")
        if shutil.which("ffmpeg"):
            writer = animation.FFMpegWriter(fps=settings.fps)
            _save(figure, update, frames, out / f"{name}.mp4", writer)
            written.append(f"{name}.mp4")
        plt.close(figure)
    return {"files": written, "frames": len(times), "from_s": times[0], "to_s": times[-1]}


def _save(
    figure: plt.Figure,
    update: Callable[[int], object],
    frames: int,
    path: Path,
    writer: animation.AbstractMovieWriter,
) -> None:
    """Draw frames 0 .. frames - 1 with ``update`` and write them atomically to ``path``.

    Into a private directory beside ``path``, then renamed (the writers pick the
    format from the file's extension, so the temporary file keeps the real name,
    in a directory of its own). The frames go to the writer directly, not through
    ``FuncAnimation.save``, which on a non-interactive canvas draws every frame
    twice (once for the screen that is not there, once for the file): the GIF
    took 4.6 s, of which 2.3 s were the drawings no one saw.
    """
    dpi = plt.rcParams["savefig.dpi"]
    with tempfile.TemporaryDirectory(dir=path.parent, prefix=f".{path.name}.") as private:
        draft = Path(private) / path.name
        with writer.saving(figure, str(draft), figure.dpi if dpi == "figure" else dpi):
            for frame in range(frames):
                update(frame)
                writer.grab_frame()
        os.replace(draft, path)


def _motion(settings: AnimationSettings, dragon: Dragon):
    if settings.which == "q4":
        times = np.linspace(-100.0, 100.0, settings.frames)
        motion = turnaround_trajectory(times, dragon=dragon)
        path = TurnaroundPath(s_curve(1.7, 4.5, 2.0))
        path_xy = PathEvaluator(path, path.params).points(np.linspace(-150.0, 470.0, 8000))
        return times, motion.x, motion.y, path_xy, "Turning around", "q4_turnaround"
    end = termination(dragon=dragon).time
    if settings.which == "q2":
        times = np.linspace(end - 60.0, end, settings.frames)
        name, title = "q2_termination", "The last minute before the first contact"
    else:
        times = np.linspace(0.0, end, settings.frames)
        name, title = "q1_coiling", "Coiling in up to the termination moment"
    motion = coiling_trajectory(times, dragon=dragon)
    spiral = ArchimedeanSpiral(0.55)
    angle = np.linspace(0, float(motion.u.max()) + 2 * math.pi, 6000)
    path_xy = PathEvaluator(spiral, spiral.params).points(angle)
    return times, motion.x, motion.y, path_xy, title, name


def _figure(times, x, y, path_xy, title):
    figure, ax = plt.subplots(figsize=(6, 6))
    reach = 1.05 * float(np.max(np.hypot(x, y)))
    ax.plot(*path_xy, color="0.85", lw=0.7, zorder=0)
    (chain,) = ax.plot(x[:, 0], y[:, 0], "-", color="tab:blue", lw=1.2)
    (head,) = ax.plot(x[0, :1], y[0, :1], "o", color="tab:red", ms=6, label="head")
    clock = ax.text(0.02, 0.96, "", transform=ax.transAxes, fontsize=11)
    ax.set_xlim(-reach, reach)
    ax.set_ylim(-reach, reach)
    ax.set_aspect("equal")
    ax.set_title(title)
    ax.legend(loc="lower left", fontsize=8)

    def update(frame: int):
        chain.set_data(x[:, frame], y[:, frame])
        head.set_data(x[0, frame : frame + 1], y[0, frame : frame + 1])
        clock.set_text(f"t = {times[frame]:.1f} s")
        return chain, head, clock

    return figure, update


if __name__ == "__main__":
    sys.exit(run(AnimationSettings(), Path("results"), Progress("animate")) and 0)
