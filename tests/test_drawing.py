"""Figures drawn in another process (experiments.drawing): the same bytes, errors, Ctrl-C;
and figures with fixed margins keep every label inside."""

from __future__ import annotations

import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from experiments import drawing, figures, pools
from experiments.drawing import SideDrawing
from experiments.pools import SIDE_BY_SIDE, InProcess, local_pool

TIMES = np.linspace(0.0, 10.0, 201)
GAPS = {"benches 1 and 9": 0.02 * np.cos(TIMES), "benches 1 and 10": 0.03 * np.sin(TIMES)}
ANGLE = np.linspace(0.0, 6 * np.pi, 400)
CORNERS = np.array([[[k, 0.0], [k + 0.8, 0.0], [k + 0.8, 0.3], [k, 0.3]] for k in range(4)])
FIGURES = {
    "pairs.png": ("pair_gaps_figure", (TIMES, GAPS, 4.0, "pairs"), {}),
    "gap.png": (
        "gap_history_figure",
        (TIMES, 0.05 * np.cos(TIMES), [(4.0, "contact")], "gap"),
        {"window": (2.0, 10.0), "after": (TIMES[100:], -0.01 * TIMES[100:])},
    ),
    "contact.png": (
        "contact_figure",
        (CORNERS[:, 0, 0], CORNERS[:, 0, 1], CORNERS, (1, 2), (1.8, 0.3)),
        {"path_xy": (ANGLE * np.cos(ANGLE) / 4, ANGLE * np.sin(ANGLE) / 4), "title": "contact"},
    ),
}
"""Each figure function of q2 with small data: file name -> (function, args, kwargs)."""

two_cores = pytest.mark.skipif(SIDE_BY_SIDE < 2, reason="one core: everything is drawn here")


def _hand_out(side: SideDrawing, out: Path) -> None:
    for name, (figure, args, kwargs) in FIGURES.items():
        side.draw(figure, out / name, *args, **kwargs)


@pytest.mark.parametrize("beside", [False, pytest.param(True, marks=two_cores)])
def test_figures_drawn_anywhere_are_the_bytes_save_figure_writes_here(tmp_path, beside):
    """Another process or this one: each file is the PNG of the figure saved in this process."""
    here = tmp_path / "here"
    here.mkdir()
    for name, (figure, args, kwargs) in FIGURES.items():
        figures.save_figure(getattr(figures, figure)(*args, **kwargs), here / name)
    out = tmp_path / "drawn"
    out.mkdir()
    with SideDrawing(beside) as side:
        assert isinstance(side._pool, InProcess) is not beside
        _hand_out(side, out)
    assert sorted(p.name for p in out.iterdir()) == sorted(FIGURES)
    for name in FIGURES:
        assert (out / name).read_bytes() == (here / name).read_bytes(), name


def test_a_failed_drawing_raises_its_error_naming_the_file_and_writes_nothing_after_it(tmp_path):
    figure, args, kwargs = FIGURES["pairs.png"]
    with pytest.raises(ValueError, match="same first dimension") as caught, SideDrawing() as side:
        side.draw(figure, tmp_path / "good.png", *args, **kwargs)
        side.draw(figure, tmp_path / "bad.png", TIMES[:5], GAPS, 4.0, "bad")
        side.draw(figure, tmp_path / "after.png", *args, **kwargs)
    assert "while drawing bad.png" in caught.value.__notes__
    assert sorted(p.name for p in tmp_path.iterdir()) == ["good.png"]
    here = SideDrawing(beside=False)
    with pytest.raises(AttributeError, match="no_such_figure"), here as side:
        side.draw("no_such_figure", tmp_path / "none.png")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["good.png"]


def test_an_error_caught_in_the_block_drops_the_figures_after_it(tmp_path):
    """``wait`` raises the first drawing's error once: leaving the block afterwards neither
    raises it again nor saves the figures after the failed one."""
    figure, args, kwargs = FIGURES["pairs.png"]
    with SideDrawing(beside=False) as side:
        side.draw(figure, tmp_path / "good.png", *args, **kwargs)
        side.draw(figure, tmp_path / "bad.png", TIMES[:5], GAPS, 4.0, "bad")
        side.draw(figure, tmp_path / "after.png", *args, **kwargs)
        with pytest.raises(ValueError, match="same first dimension") as caught:
            side.wait()
        assert caught.value.__notes__.count("while drawing bad.png") == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["good.png"]


@two_cores
def test_an_error_in_the_block_ends_the_drawing_process_at_once_and_writes_nothing(tmp_path):
    with pytest.raises(RuntimeError, match="the task failed"), SideDrawing() as side:
        processes = list(side._pool._processes.values())
        assert len(processes) == 1
        _hand_out(side, tmp_path)
        raise RuntimeError("the task failed")
    deadline = time.monotonic() + 10.0
    while any(p.is_alive() for p in processes) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert [p.exitcode for p in processes] == [-signal.SIGTERM]  # ended, not waited for
    assert list(tmp_path.iterdir()) == []


def test_a_ctrl_c_while_sigint_is_held_arrives_when_the_hold_ends():
    """Sent to this thread, which starts the process (another thread may take one at once).

    Python's own handler is installed for the test, as in a plain Python process:
    what an earlier test of this worker left installed must not decide it. The
    thread must not hold SIGINT back already, or the hold's end would keep it held.
    """
    assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, ()), "held before"
    reached = []
    before = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt), drawing._sigint_held():
            signal.pthread_kill(threading.get_ident(), signal.SIGINT)
            time.sleep(0.05)
            reached.append("the end of the hold")  # not interrupted before
    finally:
        signal.signal(signal.SIGINT, before)
    assert reached == ["the end of the hold"]
    assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, ()), "still held"


@two_cores
@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="no /proc")
def test_the_drawing_process_blocks_sigint():
    """A terminal's Ctrl-C goes to every process of the run; the drawing process never sees it."""
    with SideDrawing() as side:
        (process,) = side._pool._processes.values()
        status = Path(f"/proc/{process.pid}/status").read_text()
    blocked = int(
        next(line for line in status.splitlines() if line.startswith("SigBlk:")).split()[1], 16
    )
    assert blocked & (1 << (signal.SIGINT - 1))
    here = Path("/proc/self/status").read_text()
    mine = int(
        next(line for line in here.splitlines() if line.startswith("SigBlk:")).split()[1], 16
    )
    assert not mine & (1 << (signal.SIGINT - 1))  # this process gets it again


def test_on_one_core_the_figures_are_drawn_here(monkeypatch, tmp_path):
    monkeypatch.setattr(pools, "SIDE_BY_SIDE", 1)
    with SideDrawing() as side:
        assert isinstance(side._pool, InProcess)
        figure, args, kwargs = FIGURES["pairs.png"]
        side.draw(figure, tmp_path / "pairs.png", *args, **kwargs)
    assert (tmp_path / "pairs.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _drawn_in_a_pool_worker(out) -> list[str]:
    with SideDrawing() as side:
        kind = type(side._pool).__name__
        _hand_out(side, out)
    return [kind, *sorted(p.name for p in out.iterdir())]


@pytest.mark.slow  # a process that imports matplotlib; local_pool's own test covers the rule
def test_inside_a_pool_worker_the_figures_are_drawn_in_that_worker(tmp_path):
    """bench-dragon all runs the tasks in a pool: no process of its own per figure there."""
    with local_pool(2) as pool:
        assert pool.submit(_drawn_in_a_pool_worker, tmp_path).result() == [
            "InProcess",
            *sorted(FIGURES),
        ]


def layout_faults(fig) -> list[str]:
    """What a figure with fixed margins may get wrong: texts sticking out of the figure,
    and an axes' tick labels or axis label reaching into another axes' frame.

    Measured on the drawn figure (its renderer's text extents), not from the margins.
    """
    from matplotlib.text import Text

    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    page = fig.bbox
    faults = []

    def inside(box) -> bool:
        return (page.x0 - 1 <= box.x0 and box.x1 <= page.x1 + 1
                and page.y0 - 1 <= box.y0 and box.y1 <= page.y1 + 1)  # fmt: skip

    axes = [(ax, axis) for ax in fig.axes for axis in (ax.xaxis, ax.yaxis)]
    ticks = {id(label) for _, axis in axes for label in axis.get_ticklabels(which="both")}
    for text in fig.findobj(Text):
        if id(text) in ticks or not text.get_visible() or not text.get_text().strip():
            continue  # tick labels are measured with their axis: only the drawn ones count
        if not inside(text.get_window_extent(renderer)):
            faults.append(f"{text.get_text()!r} sticks out of the figure")
    for ax, axis in axes:
        box = axis.get_tightbbox(renderer)  # the drawn tick labels and the axis label
        if box is None:
            continue
        name = f"{type(axis).__name__} of {ax.get_title() or ax.get_label() or 'an axes'!r}"
        if not inside(box):
            faults.append(f"the {name} sticks out of the figure")
        if any(other is not ax and box.overlaps(other.bbox) for other in fig.axes):
            faults.append(f"the {name} reaches into another axes")
    return faults


@pytest.mark.parametrize(
    "fields",
    [
        {},
        pytest.param({"head_speed": 100.0}, marks=pytest.mark.slow),
        pytest.param({"pitch": 5.0, "radius": 12.0}, marks=pytest.mark.slow),
    ],
    ids=["small-dragon", "fast-head", "wide-path"],
)
def test_q4_figures_with_fixed_margins_keep_every_label_inside(fields):
    """q4's two figures use fixed margins (tight_layout's on the contest, with room): a
    faster head (wider speed labels) or a wider path (wider coordinates) must still fit."""
    from experiments.q4_turnaround import TABLE_TIMES, path_figure, speeds_figure, task_times
    from formulation.dragon import Dragon
    from solvers.scenario import TurnaroundScenario

    scenario = TurnaroundScenario(dragon=Dragon(n_benches=10), **fields)
    times = task_times(scenario)
    motion = scenario.motion(times, verify=False).answer
    columns = np.searchsorted(times, TABLE_TIMES[np.isin(TABLE_TIMES, times)])
    for fig in (path_figure(scenario.geometry, motion, columns), speeds_figure(motion)):
        try:
            assert layout_faults(fig) == []
        finally:
            figures.plt.close(fig)


@pytest.mark.parametrize("limit", [2.0, pytest.param(100.0, marks=pytest.mark.slow)])
def test_q5_figure_with_fixed_margins_keeps_every_label_inside(limit):
    """q5's figure has fixed margins too (``experiments.q5_speed_limit.MARGINS``): the
    contest's limit and the largest the scenario allows (wider speed labels) must fit."""
    from experiments.q5_speed_limit import speeds_figure
    from formulation.dragon import Dragon
    from solvers.tasks.speed_limit import speed_limit

    fig = speeds_figure(speed_limit(limit, dragon=Dragon(n_benches=10)))
    try:
        assert layout_faults(fig) == []
    finally:
        figures.plt.close(fig)


@pytest.mark.parametrize("window", [True, False], ids=["with-zoom", "without"])
@pytest.mark.parametrize("scale", [0.2, 20.0], ids=["contest-like", "gaps-of-metres"])
def test_q2_figures_with_fixed_margins_keep_every_label_inside(scale, window):
    """q2's gap history and pair gaps have fixed margins too (``experiments.figures``):
    gaps of tens of metres (five-digit millimetre labels) over hours must fit, and each
    moment's label stays inside its panel, wherever the moment falls in it."""
    times = np.linspace(0.0, 430.0 if scale < 1 else 9000.0, 301)
    gaps = scale * np.cos(times / times[-1] * 20) - scale / 2
    drawn = []
    # the moment early, in the middle, late, and a label too long for either side of it
    for at, extra in ((30, ""), (150, ""), (280, ""), (150, " (and a longer note)")):
        t = float(times[at])
        label = f"first contact {t:.4f} s, benches 100 & 108{extra}"
        zoom = (t - 15.0, float(times[-1])) if window else None
        drawn.append(
            figures.gap_history_figure(
                times,
                gaps,
                [(t, label)],
                "Smallest gap between non-adjacent benches (certified part)",
                window=zoom,
                after=(times[at:], -gaps[at:]),
            )  # fmt: skip
        )
    pairs = {f"benches 100 and {j}": scale * np.sin(times / 7 + j) for j in range(102, 109)}
    title = f"Bench 100 against the benches of the next turn; first contact {times[-1]:.4f} s"
    drawn.append(figures.pair_gaps_figure(times, pairs, float(times[150]), title))
    for fig in drawn:
        try:
            assert layout_faults(fig) == []
            renderer = fig.canvas.get_renderer()
            for ax in fig.axes:
                for text in ax.texts:
                    box = text.get_window_extent(renderer)
                    assert ax.bbox.x0 <= box.x0 and box.x1 <= ax.bbox.x1, text.get_text()
                    assert ax.bbox.y0 <= box.y0 and box.y1 <= ax.bbox.y1, text.get_text()
        finally:
            figures.plt.close(fig)


def test_a_png_holds_the_figure_s_pixels_exactly_at_the_fast_level(tmp_path):
    """The fast zlib level (figures.PNG_COMPRESSION) reaches the file and loses nothing: the
    file decodes to the figure's own rendering, pixel for pixel, and keeps matplotlib's
    metadata."""
    from PIL import Image

    figure, args, kwargs = FIGURES["contact.png"]
    fig = getattr(figures, figure)(*args, **kwargs)
    try:
        fig.set_dpi(figures.DPI)  # the canvas renders at the PNG's resolution
        fig.canvas.draw()
        rendered = np.asarray(fig.canvas.buffer_rgba()).copy()
        path = figures.save_figure(fig, tmp_path / "contact.png")
    finally:
        figures.plt.close(fig)  # save_figure closes it too; closing again does nothing
    with Image.open(path) as image:
        assert image.info["Software"].startswith("Matplotlib")
        assert np.array_equal(np.asarray(image.convert("RGBA")), rendered)
    data = path.read_bytes()
    header = data[data.index(b"IDAT") + 4 :][:2]  # the image data's zlib header
    # deflate with a 32 KiB window, and the level's class: 0 for 0-1, 1 for 2-5, 2 for 6
    # (Pillow's default), 3 for 7-9
    level_class = [0, 0, 1, 1, 1, 1, 2, 3, 3, 3][figures.PNG_COMPRESSION]
    assert header[0] == 0x78 and header[1] >> 6 == level_class, header
