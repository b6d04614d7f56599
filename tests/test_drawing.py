"""Figures drawn in other processes (experiments.drawing): the same bytes, errors, Ctrl-C."""

from __future__ import annotations

import time

import numpy as np
import pytest

from experiments import figures
from experiments.drawing import SideDrawing
from experiments.pools import local_pool

TIMES = np.linspace(0.0, 10.0, 201)
GAPS = {"benches 1 and 9": 0.02 * np.cos(TIMES), "benches 1 and 10": 0.03 * np.sin(TIMES)}


def _hand_out(drawing: SideDrawing, out) -> None:
    drawing.draw("pair_gaps_figure", out / "pairs.png", TIMES, GAPS, 4.0, "pairs")
    drawing.draw(
        "gap_history_figure",
        out / "gap.png",
        TIMES,
        0.05 * np.cos(TIMES),
        [(4.0, "contact")],
        "gap",
        window=(2.0, 10.0),
    )


@pytest.mark.parametrize("beside", [False, True])
def test_figures_drawn_anywhere_are_the_bytes_save_figure_writes_here(tmp_path, beside):
    """Another process or this one: each file is the PNG of the figure saved in this process."""
    here = tmp_path / "here"
    here.mkdir()
    figures.save_figure(figures.pair_gaps_figure(TIMES, GAPS, 4.0, "pairs"), here / "pairs.png")
    out = tmp_path / "drawn"
    out.mkdir()
    with SideDrawing(beside) as drawing:
        _hand_out(drawing, out)
    assert sorted(p.name for p in out.iterdir()) == ["gap.png", "pairs.png"]
    assert (out / "pairs.png").read_bytes() == (here / "pairs.png").read_bytes()
    assert (out / "gap.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_failed_drawing_raises_its_error_and_leaves_no_file(tmp_path):
    with pytest.raises(ValueError, match="same first dimension"), SideDrawing() as drawing:
        drawing.draw("pair_gaps_figure", tmp_path / "bad.png", TIMES[:5], GAPS, 4.0, "bad")
    assert list(tmp_path.iterdir()) == []
    with (
        pytest.raises(AttributeError, match="no_such_figure"),
        SideDrawing(beside=False) as drawing,
    ):
        drawing.draw("no_such_figure", tmp_path / "none.png")
    assert list(tmp_path.iterdir()) == []


def test_an_error_in_the_block_ends_the_drawing_process_and_writes_nothing(tmp_path):
    with pytest.raises(RuntimeError, match="the task failed"), SideDrawing() as drawing:
        processes = list(drawing._pool._processes.values())
        assert len(processes) == 1
        _hand_out(drawing, tmp_path)
        raise RuntimeError("the task failed")
    deadline = time.monotonic() + 10.0
    while any(p.is_alive() for p in processes) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(p.is_alive() for p in processes)
    assert list(tmp_path.iterdir()) == []


def _drawn_in_a_pool_worker(out) -> list[str]:
    with SideDrawing() as drawing:
        kind = type(drawing._pool).__name__
        _hand_out(drawing, out)
    return [kind, *sorted(p.name for p in out.iterdir())]


@pytest.mark.slow  # a process that imports matplotlib; local_pool's own test covers the rule
def test_inside_a_pool_worker_the_figures_are_drawn_in_that_worker(tmp_path):
    """bench-dragon all runs the tasks in a pool: no process of its own per figure there."""
    with local_pool(2) as pool:
        assert pool.submit(_drawn_in_a_pool_worker, tmp_path).result() == [
            "InProcess",
            "gap.png",
            "pairs.png",
        ]
