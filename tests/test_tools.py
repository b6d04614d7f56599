"""The project's tools around the tasks: the benchmark, its yardstick, the docs' studies, the
vendored math renderer. Each is checked without doing its full (slow or networked) job."""

from __future__ import annotations

import io
import math
import sys
import tarfile
from pathlib import Path

import numpy as np
import openpyxl
import pytest

from experiments import benchmark, docs_studies, vendor_docs_assets
from experiments.baselines import plain_q1
from experiments.study import plan_study
from solvers.independent import reference

README = benchmark.ROOT / "README.md"


def test_benchmark_takes_medians_and_every_case_has_a_known_target(monkeypatch):
    compiled = []
    monkeypatch.setattr(benchmark, "byte_compile", compiled.append)
    times = iter([0.3, 0.1, 0.2])
    median, runs = benchmark.median_seconds(lambda: next(times), 3)
    assert (median, runs) == (0.2, [0.3, 0.1, 0.2])  # reported durations are used as given
    names = [name for name, *_ in benchmark.CASES]
    assert len(names) == len(set(names))
    for name, run, target, weight in benchmark.CASES:
        assert callable(run) and weight > 0, name
        assert target is None or target > 0, name
    assert benchmark.main(["--only", "no case has this name", "--repeat", "1"]) == 0
    assert compiled == [benchmark.ROOT]


def test_the_benchmark_counts_its_childrens_cpu_and_the_hypervisors_share(tmp_path):
    import subprocess

    burn = "import time\nt = time.process_time()\nwhile time.process_time() - t < 0.2: pass"
    found = benchmark.measured(lambda: subprocess.run([sys.executable, "-c", burn], check=True), 2)
    assert found["cpu_s_per_run"] >= 0.2 and len(found["runs_s"]) == 2
    stat = tmp_path / "stat"
    # user nice system idle iowait irq softirq steal guest guest_nice, then the per-CPU lines
    stat.write_text("cpu  100 5 50 800 10 3 2 30 7 0\ncpu0 50 2 25 400 5 1 1 15 3 0\n")
    assert benchmark.steal_ticks(stat) == (30, 1000)
    assert benchmark.steal_ticks(tmp_path / "none") is None
    stat.write_text("intr 1 2 3\n")
    assert benchmark.steal_ticks(stat) is None


def test_the_benchmark_ci_and_readme_byte_compile_the_same_packages():
    command = "python -m compileall -q " + " ".join(benchmark.PACKAGES)
    for name in benchmark.PACKAGES:
        assert (benchmark.ROOT / name / "__init__.py").is_file(), name
    for text in ((benchmark.ROOT / ".ci" / "run").read_text(), README.read_text()):
        assert f".venv/bin/{command}" in text


def test_the_benchmark_byte_compiles_a_tree_where_python_may_not(tmp_path, monkeypatch):
    """With ``PYTHONDONTWRITEBYTECODE`` set, an import writes no bytecode; the benchmark's
    compile does, where the import system reads it."""
    import importlib.util
    import subprocess

    package = tmp_path / "pkg"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "mod.py").write_text("VALUE = 1\n")
    cached = Path(importlib.util.cache_from_source(str(package / "mod.py")))
    monkeypatch.setenv("PYTHONDONTWRITEBYTECODE", "1")
    subprocess.run([sys.executable, "-c", "import pkg.mod"], check=True, cwd=tmp_path)
    assert not cached.exists()
    monkeypatch.setattr(benchmark, "PACKAGES", ("pkg",))
    benchmark.byte_compile(tmp_path)
    assert cached.is_file()
    (package / "broken.py").write_text("def broken(:\n")
    with pytest.raises(benchmark.CaseFailedError, match="compileall .* exited with 1"):
        benchmark.byte_compile(tmp_path)


def test_a_failed_case_is_recorded_with_its_output_and_the_others_still_run(
    tmp_path, monkeypatch, capsys
):
    import json

    failing = benchmark._command("experiments.no_such_module")
    cases = [("fails", failing, 1.0, 0.2), ("runs", lambda: 0.25, 1.0, 1)]
    monkeypatch.setattr(benchmark, "CASES", cases)

    def no_bytecode(root):
        raise benchmark.CaseFailedError("-m compileall exited with 1: a module does not compile")

    monkeypatch.setattr(benchmark, "byte_compile", no_bytecode)
    out = tmp_path / "bench.json"
    assert benchmark.main(["--repeat", "1", "--json", str(out)]) == 0
    results = json.loads(out.read_text())
    assert "does not compile" in results["byte_compile"]["failed"]  # and the cases still ran:
    assert "exited with 1" in results["fails"]["failed"]
    assert "No module named experiments.no_such_module" in results["fails"]["failed"]
    assert results["runs"]["median_s"] == 0.25
    assert results["runs"]["cpu_s_per_run"] >= 0
    steal = results["runs"]["steal_share"]
    assert steal is None or 0 <= steal <= 1
    assert "FAILED" in capsys.readouterr().out


def test_the_benchmark_compares_with_another_revision_in_turns(capsys):
    """``--against REV``: runs alternate between this checkout and a worktree of REV."""
    import subprocess

    seen = []
    here, there = benchmark.compare(lambda root: seen.append(root), Path("/elsewhere"), 2)
    assert seen == [benchmark.ROOT, Path("/elsewhere")] * 2 and len(here) == len(there) == 2
    with benchmark._worktree("HEAD") as tree:
        assert (tree / "experiments" / "benchmark.py").is_file()
        listed = subprocess.run(["git", "worktree", "list"], capture_output=True, text=True)
        assert str(tree) in listed.stdout
    assert not tree.exists()
    listed = subprocess.run(["git", "worktree", "list"], capture_output=True, text=True)
    assert str(tree) not in listed.stdout
    with pytest.raises(SystemExit) as exit_:
        benchmark.main(["--against", "no-such-revision", "--only", "plain"])
    assert exit_.value.code == 2
    assert "against: 'no-such-revision' is not a revision" in capsys.readouterr().err
    in_process = [name for name, run, *_ in benchmark.CASES if not getattr(run, "command", 0)]
    assert "task1: build NLP + solve + speeds (224 x 301)" in in_process  # not compared


def _small_template(path: Path) -> Path:
    """A workbook with result1.xlsx's two sheets and nothing else (loads in milliseconds)."""
    book = openpyxl.Workbook()
    book.active.title = "位置"
    book.create_sheet("速度")
    book.save(path)
    return path


@pytest.mark.parametrize(
    "small",
    [True, pytest.param(False, marks=pytest.mark.slow)],
    ids=["small-template", "contest-template"],
)
def test_the_yardstick_writes_the_independent_solution(tmp_path, small):
    """The plain script fills result1.xlsx with the reference solver's numbers, by hand.

    The contest's template takes openpyxl seconds to load and save; the fast tier
    fills a small one with the same sheets.
    """
    template = _small_template(tmp_path / "template.xlsx") if small else None
    out = tmp_path / "out"
    out.mkdir()
    plain_q1.main(out, seconds=5, template=template)  # the benchmark fills all 301 seconds
    book = openpyxl.load_workbook(out / "result1.xlsx", read_only=True)
    rows = book["位置"].iter_rows(min_row=2, max_row=2, min_col=2, max_col=6, values_only=True)
    head = next(rows)
    theta = reference.spiral_chain(
        0.55, np.r_[2.86, np.full(222, 1.65)], np.arange(5.0), 1.0, 32 * math.pi
    )
    x, _ = reference.spiral_points(0.55, theta)
    assert head[0] == pytest.approx(8.8, abs=5e-7)  # the head at t = 0, by hand
    assert np.max(np.abs(np.array(head, float) - x[0])) <= 5e-7


@pytest.mark.parametrize("name", sorted(docs_studies.DOCS_STUDIES))
def test_the_docs_studies_are_valid_plans_whose_figures_the_docs_show(name):
    from experiments.docs_figures import figures_shown

    task, base, grid = docs_studies.DOCS_STUDIES[name]
    plan = plan_study(task, base, grid)
    assert len(plan.rows()) == math.prod(len(v) for v in grid.values())
    assert f"{name}.png" in figures_shown()


def _tarball(path: Path, names: list[str]) -> Path:
    with tarfile.open(path, "w:gz") as tar:
        for name in names:
            data = name.encode()
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    return path


def test_the_vendoring_keeps_only_what_the_site_loads(tmp_path):
    names = [
        "package/LICENSE",
        "package/es5/tex-mml-chtml.js",
        "package/es5/tex-svg.js",
        "package/es5/output/chtml/fonts/woff-v2/MathJax_Main-Regular.woff",
        "package/es5/input/tex/extensions/boldsymbol.js",
        "package/es5/input/tex/extensions/all-packages.js",
        "package/ts/core.ts",
    ]
    kept = vendor_docs_assets.extract(_tarball(tmp_path / "m.tgz", names), tmp_path / "out")
    assert kept == [
        "LICENSE",
        "input/tex/extensions/boldsymbol.js",
        "output/chtml/fonts/woff-v2/MathJax_Main-Regular.woff",
        "tex-mml-chtml.js",
    ]
    assert (tmp_path / "out" / "SOURCE.txt").read_text("utf-8").startswith("MathJax 3.2.2")
    committed = vendor_docs_assets.DEST
    assert (committed / "tex-mml-chtml.js").is_file() and (committed / "LICENSE").is_file()
