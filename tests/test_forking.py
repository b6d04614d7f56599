"""Jobs side by side in forked copies (experiments.forking): outcomes in order, each job in
its own copy, errors with their tracebacks, a copy without an answer, and where it refuses.

The forking runs in a fresh interpreter (a subprocess): this test process may have loaded
CasADi and runs threads of its own (pytest-xdist's), which a fork must not copy.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from experiments import forking

ROOT = Path(__file__).resolve().parents[1]

linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="copies fork on Linux")


JOBS = """
import json, os
from experiments import forking

def job(kind, size=0):
    if kind == "fail":
        raise ValueError("no such bench")
    if kind == "vanish":
        os._exit(3)
    return [os.getpid(), "x" * size]

def described(outcome):
    if isinstance(outcome, BaseException):
        return {"error": type(outcome).__name__, "text": str(outcome),
                "notes": getattr(outcome, "__notes__", [])}
    return {"pid": outcome[0], "size": len(outcome[1])}
"""


def _fresh(code: str) -> dict:
    """Run :data:`JOBS` and then ``code`` in a fresh interpreter; the JSON it prints last."""
    run = subprocess.run(
        [sys.executable, "-c", JOBS + textwrap.dedent(code)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
        check=False,
    )
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout.splitlines()[-1])


@linux
def test_each_job_runs_in_its_own_copy_and_the_outcomes_come_back_in_order():
    """Three copies beside this process; a 1 MB answer (16 pipe buffers) comes back whole."""
    found = _fresh(
        """
        allowed = forking.allow()
        jobs = [("ok", 10), ("ok", 1_000_000), ("fail",), ("ok", 5)]
        outcomes = [described(o) for o in forking.side_by_side(job, jobs)]
        print(json.dumps({"allowed": allowed, "me": os.getpid(), "outcomes": outcomes,
                          "copies": forking.copies_forked()}))
        """
    )
    assert found["allowed"] is True
    first, big, failed, last = found["outcomes"]
    assert first == {"pid": found["me"], "size": 10}  # the first job runs here
    assert big["size"] == 1_000_000 and last["size"] == 5
    pids = {found["me"], big["pid"], last["pid"]}
    assert len(pids) == 3, "two jobs ran in the same process"
    assert found["copies"] == 3
    assert (failed["error"], failed["text"]) == ("ValueError", "no such bench")
    (note,) = failed["notes"]  # the copy's traceback, which pickling would have dropped
    assert note.startswith("Traceback") and "in job" in note and "no such bench" in note


@linux
def test_a_copy_that_ends_without_an_answer_is_an_error_naming_its_exit_code():
    found = _fresh(
        """
        forking.allow()
        outcomes = forking.side_by_side(job, [("ok",), ("vanish",), ("ok",)])
        print(json.dumps([described(o) for o in outcomes]))
        """
    )
    assert [o.get("error") for o in found] == [None, "RuntimeError", None]
    assert "running job ended without an answer (exit code 3)" in found[1]["text"]


def test_no_copies_where_casadi_is_loaded_or_forking_was_not_allowed():
    """With CasADi loaded :func:`allow` refuses; not allowed, the jobs run here, in order."""
    found = _fresh(
        """
        import casadi
        allowed = forking.allow()
        outcomes = forking.side_by_side(job, [("ok",), ("fail",), ("ok",)], elsewhere=False)
        print(json.dumps({"allowed": allowed, "me": os.getpid(),
                          "outcomes": [described(o) for o in outcomes],
                          "copies": forking.copies_forked()}))
        """
    )
    assert found["allowed"] is False and found["copies"] == 0
    first, failed, last = found["outcomes"]
    assert first["pid"] == last["pid"] == found["me"]
    assert failed["error"] == "ValueError" and failed["notes"] == []  # raised here: no note


def test_this_process_forks_nothing_unless_it_was_allowed():
    """The test process never called :func:`allow`: its jobs run here."""
    before = forking.copies_forked()
    outcomes = forking.side_by_side(lambda k: k * k, [(2,), (3,)])
    assert outcomes == [4, 9] and forking.copies_forked() == before
