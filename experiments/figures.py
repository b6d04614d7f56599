"""Figures of the dragon, drawn with matplotlib's non-interactive backend."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from experiments.atomic import atomic_write_bytes  # noqa: E402

DPI = 120
"""The resolution of every PNG figure (dots per inch)."""
PNG_COMPRESSION = 1
"""zlib level of every PNG (Pillow's default is 6). The image is the same, lossless; level 1
writes Task 2's three figures in 0.35 instead of 0.47 s, and 8 % larger (508 against 469 kB).
Task 2 waits for them at its end, so that time is on its critical path."""

GAP_HISTORY_MARGINS = {"left": 0.088, "right": 0.97, "bottom": 0.14, "top": 0.91, "wspace": 0.2}
"""Margins of :func:`gap_history_figure` with its zoom (fractions of 12 x 4.2 in):
``tight_layout``'s for gaps of tens of metres (five-digit millimetre labels) over hours.
Finding them took 0.07 s of the figure's 0.25 s, on Task 2's critical path (the drawing
process's tail)."""
GAP_HISTORY_MARGINS_ONE = {"left": 0.16, "right": 0.97, "bottom": 0.14, "top": 0.91}
"""The same without the zoom (6.5 x 4.2 in)."""
PAIR_GAPS_MARGINS = {"left": 0.085, "right": 0.985, "bottom": 0.14, "top": 0.91}
"""Margins of :func:`pair_gaps_figure` (9 x 4.2 in; its gaps are drawn from -40 to 60 mm):
``tight_layout``'s on Task 2's contest, with room. Finding them took 0.045 s of 0.175 s."""


def save_figure(fig: plt.Figure, path: Path, dpi: int = DPI) -> Path:
    """Save ``fig`` as PNG atomically (its :func:`png_bytes`) and close it."""
    return atomic_write_bytes(Path(path), png_bytes(fig, dpi))


def png_bytes(fig: plt.Figure, dpi: int = DPI) -> bytes:
    """``fig`` as a PNG file's content: what :func:`save_figure` writes, or a drawing returns.

    Parameters
    ----------
    fig
        The figure; it is closed.
    dpi
        Resolution, that of :func:`save_figure` by default.

    Returns
    -------
    bytes
        The PNG file's content.
    """
    buffer = io.BytesIO()
    try:
        fig.savefig(buffer, dpi=dpi, format="png", pil_kwargs={"compress_level": PNG_COMPRESSION})
    finally:
        plt.close(fig)
    return buffer.getvalue()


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


def bench_polygons(ax: plt.Axes, corners: np.ndarray, benches, **style) -> None:
    """Draw the rectangles of ``benches`` from ``corners`` (n_benches, 4, 2).

    One collection for all of them (a patch each takes ~2 ms per bench to add).
    """
    from matplotlib.collections import PolyCollection

    ax.add_collection(PolyCollection([corners[j] for j in benches], closed=True, **style))


def contact_figure(
    x: np.ndarray,
    y: np.ndarray,
    corners: np.ndarray,
    pair: tuple[int, int],
    point: tuple[float, float],
    path_xy: tuple[np.ndarray, np.ndarray],
    title: str,
    zoom: float = 0.12,
) -> plt.Figure:
    """The dragon as rectangles at one moment, the touching pair red, a zoomed inset.

    Parameters
    ----------
    x, y
        Handle positions at the moment, shape (n_handles,).
    corners
        Bench corners, shape (n_benches, 4, 2).
    pair
        The touching benches.
    point
        Where they touch; the inset shows ``zoom`` metres around it.
    path_xy
        Points of the path to draw underneath.
    """
    fig, ax = plt.subplots(figsize=(7.5, 7.5))
    reach = 1.3 * float(np.hypot(x[0], y[0])) + 2.5
    shown = [j for j in range(corners.shape[0]) if np.min(np.hypot(*corners[j].T)) < reach]
    inset = ax.inset_axes([0.62, 0.62, 0.36, 0.36])
    for axis in (ax, inset):
        axis.plot(*path_xy, color="0.85", lw=0.8, zorder=0)
        bench_polygons(axis, corners, shown, fc="tab:blue", ec="navy", alpha=0.25, lw=0.6)
        bench_polygons(axis, corners, pair, fc="tab:red", ec="darkred", alpha=0.5, lw=0.8)
        axis.plot(x, y, ".", color="navy", ms=2)
        axis.plot(*point, "x", color="black", ms=8)
        axis.set_aspect("equal")
    ax.plot(x[0], y[0], "o", color="tab:red", ms=6, label="head's front handle")
    ax.set_xlim(-reach, reach)
    ax.set_ylim(-reach, reach)
    inset.set_xlim(point[0] - zoom, point[0] + zoom)
    inset.set_ylim(point[1] - zoom, point[1] + zoom)
    inset.set_xticks([])
    inset.set_yticks([])
    ax.indicate_inset_zoom(inset, edgecolor="black")
    ax.legend(loc="lower left", fontsize=8)
    ax.set_title(title)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    return fig


def gap_history_figure(
    times: np.ndarray,
    gaps: np.ndarray,
    marks: list[tuple[float, str]],
    title: str,
    window: tuple[float, float] | None = None,
    after: tuple[np.ndarray, np.ndarray] | None = None,
) -> plt.Figure:
    """The smallest gap between non-adjacent benches over time, with marked moments.

    ``after`` (times, gaps) is drawn dashed: the motion past the first contact,
    where the gap is negative (overlap) and may come back up.
    """
    fig, axes = plt.subplots(1, 2 if window else 1, figsize=(12 if window else 6.5, 4.2))
    fig.subplots_adjust(**(GAP_HISTORY_MARGINS if window else GAP_HISTORY_MARGINS_ONE))
    axes = np.atleast_1d(axes)
    for ax, limits in zip(axes, [None, window], strict=False):
        inside = slice(None) if limits is None else (times >= limits[0]) & (times <= limits[1])
        ax.plot(times[inside], 1000 * gaps[inside], "-", color="tab:blue", lw=0.9)
        if after is not None:
            ax.plot(
                after[0],
                1000 * after[1],
                "--",
                color="tab:orange",
                lw=0.9,
                label="after the first contact",
            )
            ax.legend(loc="upper right", fontsize=8)
        ax.axhline(0.0, color="black", lw=0.6)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("smallest gap (mm)")
        if limits is not None:
            ax.set_xlim(*limits)
            ax.set_ylim(-60, 60)
            ax.set_title("zoom on the last turns")
        for t, _ in marks:
            ax.axvline(t, color="tab:red", lw=0.8, ls="--")
        for t, label in marks:  # once every line is drawn: the limits are the panel's
            _mark_label(ax, t, label)
    axes[0].set_title(title, fontsize=10)
    return fig


def _mark_label(ax: plt.Axes, t: float, label: str, fontsize: float = 8) -> None:
    """``label`` beside the vertical line at ``t``: right of it if it fits, else left, else
    centred on it as far as the panel allows. Its width is estimated (0.6 em a character,
    generous for prose in the default font; digits are 0.64 em) from the axes' place in the
    figure, so nothing has to be drawn to place it."""
    low, high = ax.get_xlim()
    width = ax.get_position().width * ax.figure.get_figwidth()  # the panel's, in inches
    at = (t - low) / (high - low) * width
    need = 0.6 * fontsize / 72 * len(label) + 0.1
    if need <= width - at:
        ha, dx = "left", 4.0
    elif need <= at:
        ha, dx = "right", -4.0
    else:  # shifted (in points) to keep it inside the panel, where it is narrower than that
        ha, dx = "center", 72 * (min(max(at, need / 2), max(width - need / 2, need / 2)) - at)
    ax.annotate(label, (t, 0), textcoords="offset points", xytext=(dx, 8), ha=ha, fontsize=fontsize)


def pair_gaps_figure(
    times: np.ndarray, gaps: dict[str, np.ndarray], contact: float, title: str
) -> plt.Figure:
    """Exact gaps of benches (mm) over time, one line per labelled pair; the contact marked.

    Parameters
    ----------
    times
        The times (s).
    gaps
        Each pair's label and its signed distance (m) at ``times``.
    contact
        The moment of the first contact (s), drawn dashed.
    """
    fig, ax = plt.subplots(figsize=(9, 4.2))
    for label, gap in gaps.items():
        ax.plot(times, 1000 * gap, lw=1.0, label=label)
    ax.axhline(0.0, color="black", lw=0.6)
    ax.axvline(contact, color="tab:red", ls="--", lw=0.8)
    ax.set_ylim(-40, 60)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("exact gap (mm)")
    ax.set_title(title)
    ax.legend(fontsize=7, ncol=3, loc="upper right")
    fig.subplots_adjust(**PAIR_GAPS_MARGINS)
    return fig
