"""Parameter studies: the grid, failing rows, resuming, any executor, the files."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from experiments.study import parse_vary, plan_study, run_variant, study, variants
from experiments.tasks import BY_NAME

ROOT = Path(__file__).resolve().parents[1]
SMALL_Q2 = {"n_benches": 20}
"""Twenty benches: Task 2 in a fraction of a second (the head touches bench 8 or so, well
before the tail matters)."""


def _rows(path: Path) -> list[dict]:
    with path.open(encoding="utf-8", newline="") as handle:
        return list(csv.DictReader(handle))


def test_vary_parses_ranges_and_lists_and_checks_each_value():
    grid = parse_vary(["pitch=0.50:0.56:0.02", "head-speed=0.8,1.0"], BY_NAME["q2"])
    assert grid == {"pitch": [0.5, 0.52, 0.54, 0.56], "head_speed": [0.8, 1.0]}
    assert parse_vary(["n_benches=10:12:1"], BY_NAME["q2"]) == {"n_benches": [10, 11, 12]}
    assert len(variants(grid)) == 8 and variants(grid)[1] == {"pitch": 0.5, "head_speed": 1.0}
    with pytest.raises(ValueError, match="unknown field 'colour' for q2; allowed: pitch"):
        parse_vary(["colour=1,2"], BY_NAME["q2"])
    with pytest.raises(ValueError, match="pitch must be a finite number in"):
        parse_vary(["pitch=-1,0.5"], BY_NAME["q2"])
    with pytest.raises(ValueError, match="expected a range a:b:step"):
        parse_vary(["pitch=0.5:0.4:0.01"], BY_NAME["q2"])
    with pytest.raises(ValueError, match="limit"):
        parse_vary(["limit=2,3"], BY_NAME["q2"])  # a q5 setting, not a q2 field
    assert parse_vary(["limit=2,3"], BY_NAME["q5"]) == {"limit": [2.0, 3.0]}


def test_rows_follow_the_physics_and_a_failing_variant_is_recorded(tmp_path):
    """At head speed v the dragon passes the same configurations at times / v."""
    rows = study("q2", SMALL_Q2, {"head_speed": [1.0, 2.0], "pitch": [0.55, 0.9]}, workers=1)
    assert [(r["head_speed"], r["pitch"]) for r in rows] == [
        (1.0, 0.55),
        (1.0, 0.9),
        (2.0, 0.55),
        (2.0, 0.9),
    ]
    slow, fast = rows[0], rows[2]
    assert slow["verified"] and fast["verified"] and not slow["error"]
    assert fast["termination_time"] == pytest.approx(slow["termination_time"] / 2, abs=1e-6)
    for failed in (rows[1], rows[3]):  # nothing touches at pitch 0.9 m: a named error, a row
        assert failed["error"].startswith("NoContactError: no two benches touch")
        assert failed["termination_time"] is None and failed["verified"] is False


def test_a_row_is_the_same_on_any_executor():
    grid = {"pitch": [0.53, 0.56]}
    local = study("q2", SMALL_Q2, grid, workers=1)
    with ThreadPoolExecutor(max_workers=2) as pool:
        threaded = study("q2", SMALL_Q2, grid, pool)
    strip = [{k: v for k, v in r.items() if k != "seconds"} for r in local]
    assert strip == [{k: v for k, v in r.items() if k != "seconds"} for r in threaded]


def test_files_resume_and_refuse_another_study(tmp_path):
    grid = {"pitch": [0.53, 0.55, 0.57]}
    first = study("q2", SMALL_Q2, grid, workers=1, out=tmp_path)
    table = _rows(tmp_path / "study.csv")
    assert [float(r["pitch"]) for r in table] == grid["pitch"]
    assert [float(r["termination_time"]) for r in table] == [r["termination_time"] for r in first]
    saved = json.loads((tmp_path / "study.json").read_text(encoding="utf-8"))
    assert saved["plan"]["base_scenario"]["n_benches"] == 20 and saved["n_done"] == 3
    assert (tmp_path / "study.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # an interrupted run: the last row is missing from the table; the re-run adds only it
    lines = (tmp_path / "study.csv").read_text(encoding="utf-8").splitlines()
    (tmp_path / "study.csv").write_text("\n".join(lines[:-1]) + "\n", encoding="utf-8")
    again = study("q2", SMALL_Q2, grid, workers=1, out=tmp_path)
    assert [r["seconds"] for r in again[:2]] == [float(r["seconds"]) for r in table[:2]]
    assert len(_rows(tmp_path / "study.csv")) == 3
    with pytest.raises(ValueError, match="holds another study"):
        study("q2", SMALL_Q2, {"pitch": [0.6]}, workers=1, out=tmp_path)


def test_two_fields_draw_a_heatmap_and_the_plan_resolves_the_base(tmp_path):
    plan = plan_study("q2", SMALL_Q2, {"pitch": [0.53, 0.55], "head_speed": [1.0, 1.5]})
    assert plan.base == BY_NAME["q2"].section(*BY_NAME["q2"].resolve(SMALL_Q2))
    study(plan.task, plan.base, plan.grid, workers=2, out=tmp_path)
    assert len(_rows(tmp_path / "study.csv")) == 4
    assert (tmp_path / "study.png").stat().st_size > 10_000


def test_run_variant_never_raises_for_a_bad_value():
    row = run_variant("q2", {"pitch": -1.0})
    assert row["error"].startswith("ValueError: pitch must be a finite number")


@pytest.mark.slow
def test_cli_study_ctrl_c_keeps_a_valid_table_and_the_rerun_completes(tmp_path):
    out = tmp_path / "out"
    command = [sys.executable, "-m", "experiments.cli", "study", "q2"]
    command += ["--vary", "pitch=0.52:0.60:0.01", "--vary", "n_benches=20", "--workers", "1"]
    command += ["--out", str(out)]
    run = subprocess.Popen(command, cwd=ROOT, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(_lines(out / "study.csv")) < 3:
        time.sleep(0.05)
    run.send_signal(signal.SIGINT)
    _, err = run.communicate(timeout=120)
    assert run.returncode in (0, 130), err
    assert "Traceback" not in err
    kept = _rows(out / "study.csv")
    assert 1 <= len(kept) <= 9 and [n.name for n in out.iterdir() if n.suffix == ".tmp"] == []
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    final = _rows(out / "study.csv")
    assert [r["pitch"] for r in final] == [repr(round(0.52 + 0.01 * k, 12)) for k in range(9)]
    assert final[: len(kept)] == kept or {r["pitch"] for r in kept} <= {r["pitch"] for r in final}


def _lines(path: Path) -> list[str]:
    return path.read_text(encoding="utf-8").splitlines() if path.exists() else []


def test_cli_refuses_a_bad_grid_with_one_line(tmp_path, bench_dragon):
    done = bench_dragon("study", "q2", "--vary", "pitch=abc", "--out", str(tmp_path / "out"))
    assert done.returncode == 2 and "--vary pitch: expected a range" in done.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_a_dask_local_cluster_runs_the_same_rows(tmp_path):
    distributed = pytest.importorskip("distributed", reason="pip install -e '.[cluster]'")
    grid = {"pitch": [0.53, 0.56]}
    local = study("q2", SMALL_Q2, grid, workers=1)
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True) as cluster,
        distributed.Client(cluster) as client,
    ):
        remote = study("q2", SMALL_Q2, grid, client.get_executor(), out=tmp_path)
        done = subprocess.run(
            [sys.executable, "-m", "experiments.cli", "study", "q2", "--vary", "pitch=0.53,0.56"]
            + ["--vary", "n_benches=20", "--scheduler", cluster.scheduler_address]
            + ["--out", str(tmp_path / "cli"), "--quiet"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=300,
        )
    assert done.returncode == 0, done.stderr
    strip = [{k: v for k, v in r.items() if k != "seconds"} for r in local]
    assert strip == [{k: v for k, v in r.items() if k != "seconds"} for r in remote]
    assert len(_rows(tmp_path / "cli" / "study.csv")) == 2


def test_ctrl_c_inside_a_solve_stops_the_study_and_is_not_a_failed_row(
    monkeypatch, ctrl_c_in_casadi
):
    """A row interrupted inside CasADi raises KeyboardInterrupt: it is not recorded as done."""
    import experiments.study as study

    monkeypatch.setattr(study, "_answers", ctrl_c_in_casadi)
    with pytest.raises(KeyboardInterrupt):
        study.run_variant("q2", {"pitch": 0.55})

    def fail(*_):
        raise RuntimeError("termination: Ipopt returned 'Infeasible_Problem_Detected'")

    monkeypatch.setattr(study, "_answers", fail)
    row = study.run_variant("q2", {"pitch": 0.55})
    assert row["verified"] is False and row["error"].startswith("RuntimeError: termination")
