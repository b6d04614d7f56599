"""Importing the figure modules in a background thread (experiments.preload)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from experiments.preload import preload


def _fresh(code: str) -> str:
    """``code``'s output in a fresh interpreter, where nothing is imported yet."""
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout.strip()


def test_the_figure_modules_are_imported_by_the_thread():
    code = (
        "import sys, threading\n"
        "from experiments.preload import preload\n"
        "before = 'matplotlib.pyplot' in sys.modules\n"
        "p = preload()\n"
        "p.ready()\n"
        "threads = [t for t in threading.enumerate() if t.name.startswith('preload')]\n"
        "for t in threads: t.join(timeout=10)\n"
        "print(before, 'matplotlib.pyplot' in sys.modules, any(t.is_alive() for t in threads))"
    )
    # imported, and the thread ends (it may have ended already when ready() returned)
    assert _fresh(code) == "False True False"


@pytest.mark.parametrize(
    "script",
    [
        "experiments.q2_termination",
        "experiments.q3_min_pitch",
        "experiments.q4_turnaround",
        "experiments.q5_speed_limit",
        "experiments.design",
    ],
)
def test_the_tasks_import_matplotlib_only_to_draw(script):
    """q4 and q5 import matplotlib in the thread while they solve, not with the script;
    q3 in the thread once its certifying worker is started; q2 not at all (its
    figures are drawn in another process, experiments.drawing); the design in the
    thread while its loops run, and its pool's processes, which import the module
    for its jobs, not at all."""
    assert _fresh(f"import sys, {script}; print('matplotlib' in sys.modules)") == "False"


def test_a_failed_import_is_left_to_the_main_thread():
    """ready() does not raise: the caller's own import names what is missing."""
    waiting = preload("experiments.no_such_module")
    waiting.ready()
    with pytest.raises(ModuleNotFoundError, match="no_such_module"):
        import experiments.no_such_module  # noqa: F401
