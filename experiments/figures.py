"""Figures of the dragon, drawn with matplotlib's non-interactive backend."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from experiments.atomic import atomic_write  # noqa: E402


def save_figure(fig: plt.Figure, path: Path, dpi: int = 120) -> Path:
    """Save ``fig`` as PNG atomically and close it."""
    try:
        return atomic_write(Path(path), lambda tmp: fig.savefig(tmp, dpi=dpi, format="png"))
    finally:
        plt.close(fig)


def dragon_snapshots(
    x: np.ndarray,
    y: np.ndarray,
    times: np.ndarray,
    path_xy: tuple[np.ndarray, np.ndarray],
    title: str,
) -> plt.Figure:
    """One panel per time: the path, the chain of handles, the head marked.

    Parameters
    ----------
    x, y
        Handle positions, shape (n_handles, len(times)).
    times
        The times of the columns (s).
    path_xy
        Points of the path to draw underneath.
    """
    n = len(times)
    cols = min(3, n)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.2 * rows), squeeze=False)
    reach = 1.05 * float(np.max(np.hypot(x, y)))
    for ax, j in zip(axes.flat, range(n), strict=False):
        ax.plot(*path_xy, color="0.85", lw=0.8, zorder=0)
        ax.plot(x[:, j], y[:, j], "-", color="tab:blue", lw=1.2, label="benches")
        ax.plot(x[:, j], y[:, j], ".", color="tab:blue", ms=2)
        ax.plot(x[0, j], y[0, j], "o", color="tab:red", ms=6, label="head's front handle")
        ax.plot(x[-1, j], y[-1, j], "s", color="tab:green", ms=4, label="tail's rear handle")
        ax.set_title(f"t = {times[j]:g} s")
        ax.set_aspect("equal")
        ax.set_xlim(-reach, reach)
        ax.set_ylim(-reach, reach)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    axes.flat[0].legend(loc="lower left", fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    return fig
