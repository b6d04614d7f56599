"""The general S-curve (entry and exit free) and the design NLP's exchange loop.

Expected values come from the independent construction
(``solvers.independent.turnaround_reference``, brentq on the tangency equation),
from geometric facts (tangency, the spirals' directions of motion) and from the
independent peak search on the optimum.
"""

from __future__ import annotations

import dataclasses
import math

import casadi as ca
import numpy as np
import pytest

from formulation.biarc import biarc_constants_function
from formulation.dragon import CONTEST_DRAGON
from formulation.turnaround import MIN_ENTRY_THETA, TurnaroundPath, s_curve
from formulation.turnaround_design import prefix_dragon
from solvers.independent import turnaround_reference as reference

PITCH, RADIUS = 1.7, 4.5
THETA_MAX = RADIUS / (PITCH / (2 * math.pi))
DESIGNS = [(THETA_MAX, THETA_MAX - 1.0, 2.0), (12.0, THETA_MAX, 0.7), (9.0, 14.0, 1.3)]


def _motion_direction(theta: float) -> np.ndarray:
    """The direction of motion on both spirals at polar angle theta, -(e_r + theta e_t) / w."""
    e_r = np.array([math.cos(theta), math.sin(theta)])
    e_t = np.array([-math.sin(theta), math.cos(theta)])
    v = -(e_r + theta * e_t)
    return v / np.linalg.norm(v)


def test_symmetric_biarc_is_the_contest_closed_form() -> None:
    g = s_curve(PITCH, RADIUS, 2.0)
    c = np.asarray(biarc_constants_function()(PITCH, g.entry_theta, g.entry_theta, 2.0)).ravel()
    expected = [*g.arc1.centre, g.arc1.radius, g.arc1.start_angle, g.arc1.turn]
    expected += [*g.arc2.centre, g.arc2.radius, g.arc2.start_angle, g.arc2.turn]
    np.testing.assert_allclose(c[:10], expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(c[10:], g.tangent_point, rtol=0, atol=1e-12)


@pytest.mark.parametrize("theta_e, theta_x, ratio", DESIGNS)
def test_general_biarc_agrees_with_the_independent_construction(theta_e, theta_x, ratio) -> None:
    g = s_curve(PITCH, RADIUS, ratio, theta_e, theta_x)
    ref = reference.construct_s_curve(PITCH, RADIUS, ratio, theta_e, exit_theta=theta_x)
    for mine, theirs in (
        (g.arc1.centre, ref.centre1),
        (g.arc2.centre, ref.centre2),
        (g.tangent_point, ref.tangent_point),
        (g.exit, ref.exit),
    ):
        np.testing.assert_allclose(mine, theirs, rtol=0, atol=1e-9)
    np.testing.assert_allclose(
        [g.arc1.radius, g.arc2.radius, g.arc1.turn, g.arc2.turn, g.length],
        [ref.r1, ref.r2, ref.turn1, ref.turn2, ref.length],
        rtol=0,
        atol=1e-9,
    )


@pytest.mark.parametrize("theta_e, theta_x, ratio", DESIGNS)
def test_general_biarc_is_tangent_everywhere(theta_e, theta_x, ratio) -> None:
    g = s_curve(PITCH, RADIUS, ratio, theta_e, theta_x)
    c1, c2 = np.array(g.arc1.centre), np.array(g.arc2.centre)
    assert np.linalg.norm(c2 - c1) == pytest.approx(g.arc1.radius + g.arc2.radius, abs=1e-12)
    assert g.arc1.radius / g.arc2.radius == pytest.approx(ratio, rel=1e-12)
    # Arc 1 starts at P moving along the in-spiral; arc 2 ends at X moving along the out-spiral.
    np.testing.assert_allclose(g.arc1.point(0.0), g.entry, atol=1e-12)
    np.testing.assert_allclose(g.arc2.point(1.0), g.exit, atol=1e-12)
    np.testing.assert_allclose(g.arc1.point(1.0), g.tangent_point, atol=1e-12)
    np.testing.assert_allclose(g.arc2.point(0.0), g.tangent_point, atol=1e-12)
    for arc, fraction, theta in ((g.arc1, 0.0, theta_e), (g.arc2, 1.0, theta_x)):
        angle = arc.start_angle + fraction * arc.turn
        sense = math.copysign(1.0, arc.turn)
        tangent = sense * np.array([-math.sin(angle), math.cos(angle)])
        np.testing.assert_allclose(tangent, _motion_direction(theta), atol=1e-12)


def test_path_runs_onto_the_out_spiral_at_the_exit() -> None:
    g = s_curve(PITCH, RADIUS, 1.3, 9.0, 14.0)
    path = TurnaroundPath(g)
    u = ca.SX.sym("u")
    point = ca.Function("p", [u], list(path.point(u, ca.DM(path.params))))
    for du, expected in ((0.0, g.exit), (-1e-9, g.exit)):
        np.testing.assert_allclose(np.ravel(point(-g.length + du)), expected, atol=2e-9)
    # Further on, the point is -p(theta) with the spiral arc length measured from theta_X.
    ref = reference.construct_s_curve(PITCH, RADIUS, 1.3, 9.0, exit_theta=14.0)
    beyond = -g.length - 5.0
    x, y = reference.points(ref, np.array([beyond]))
    np.testing.assert_allclose(np.ravel(point(beyond)), [x[0], y[0]], atol=1e-9)


def test_an_exit_outside_the_disc_is_refused_by_name() -> None:
    with pytest.raises(ValueError, match="exit_theta must be in"):
        s_curve(PITCH, RADIUS, 1.0, 10.0, THETA_MAX * 1.01)


def test_design_refuses_a_limit_at_the_head_speed_and_writes_nothing(tmp_path, capsys) -> None:
    from experiments.cli import main

    out = tmp_path / "design"
    assert main(["design", "--limit", "1.0", "--head-speed", "1.0", "--out", str(out)]) == 2
    assert "limit must be > the head speed 1.0 m/s" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.slow
@pytest.mark.parametrize(
    ("options", "names"),
    [
        (["--radius", "2.2"], "radius, min_ratio and max_ratio"),
        (["--min-ratio", "6", "--max-ratio", "8"], "radius, min_ratio and max_ratio"),
    ],
)
def test_a_design_space_without_admissible_curves_is_refused_and_nothing_is_written(
    tmp_path, capsys, options, names
) -> None:
    """A disc too small for the head's bench, or a bracket of very unequal arcs: no design.

    Independently of the loops and the grid that the error rests on, the
    numpy check finds every symmetric curve on the disc's boundary in the
    space inadmissible (or too fast).
    """
    from experiments.cli import main
    from solvers.independent.design_check import check_design

    out = tmp_path / "design"
    # one process: the refusal is made in this process from the loops' results, so a pool
    # would only add the start of two processes (13 instead of 7 s of CPU here)
    args = ["design", "--n-benches", "5", "--workers", "1", "--quiet", "--out", str(out)]
    args += options
    assert main(args) == 2
    error = capsys.readouterr().err
    assert names in error and "holds no admissible S-curve" in error, error
    assert not out.exists()
    radius = float(options[1]) if options[0] == "--radius" else RADIUS
    ratios = (6.0, 7.0, 8.0) if options[0] == "--min-ratio" else (0.25, 1.0, 4.0)
    top = radius / (PITCH / (2 * math.pi))
    dragon = prefix_dragon(CONTEST_DRAGON, 5)
    for ratio in ratios:
        check = check_design(PITCH, radius, top, top, ratio, dragon, limit_ratio=2.0)
        assert not check.admissible, (ratio, check.as_dict())


def test_a_ratio_bracket_must_be_ordered_and_nothing_is_written(tmp_path, capsys) -> None:
    from experiments.cli import main

    out = tmp_path / "design"
    assert main(["design", "--min-ratio", "2", "--max-ratio", "1", "--out", str(out)]) == 2
    assert "min_ratio must be < max_ratio" in capsys.readouterr().err
    assert not out.exists()


def _near_pair_is_held(found: dict) -> None:
    """The NLP held a separating line for the independent check's nearest pair if it is
    within NEAR_PAIR, and those rows are inactive (the pair is far from touching)."""
    from solvers.tasks.turnaround_design import NEAR_PAIR

    independent = found["independent"]
    pairs = [near["pair"] for near in found["near_pairs"]]
    if independent["min_gap"] <= NEAR_PAIR:
        assert independent["min_gap_pair"] in pairs, (pairs, independent["min_gap_pair"])
    assert all(near["multiplier"] <= 1e-8 for near in found["near_pairs"])
    assert independent["min_gap"] > 0.1


def _answers(value):
    """A design.json without its wall times (keys with "seconds" in their names)."""
    if isinstance(value, dict):
        return {k: _answers(v) for k, v in value.items() if "seconds" not in k}
    if isinstance(value, list):
        return [_answers(v) for v in value]
    return value


@pytest.mark.slow
def test_design_answers_do_not_depend_on_the_workers(tmp_path) -> None:
    """One process or a pool of two: the same design.json, bit for bit, but for wall times.

    With 6 benches the peaks are the contest dragon's (they sit on the first
    handles), so B, A and one point of the front between them are all solved:
    the same three designs as with 8 benches, at 7 instead of 10 s a run.
    """
    import json

    from experiments.cli import main

    summaries = []
    for workers in ("1", "2"):
        out = tmp_path / f"workers-{workers}"
        args = ["design", "--n-benches", "6", "--pareto-points", "1", "--workers", workers]
        assert main([*args, "--quiet", "--out", str(out)]) == 0
        summaries.append(json.loads((out / "design.json").read_text()))
    one, two = (_answers(s) for s in summaries)
    assert one["fastest"] == two["fastest"] and one["shortest"] == two["shortest"]
    assert one["pareto_front"] == two["pareto_front"]
    # A's nearest pair (the head and bench 5, about 0.45 m apart) is one of the NLP's.
    assert one["shortest"]["independent"]["min_gap"] < 0.5
    _near_pair_is_held(one["shortest"])
    # The front's point lies between B and A, and the independent peak search agrees with it.
    b, point, a = one["pareto_front"]
    assert b["peak_speed_ratio"] < point["peak_speed_ratio"] < a["peak_speed_ratio"]
    assert a["length_m"] < point["length_m"] < b["length_m"]
    assert abs(point["independent_peak_ratio"] - point["peak_speed_ratio"]) <= 1e-9


def test_the_design_problem_must_be_named() -> None:
    from solvers.tasks.turnaround_design import optimise_design

    with pytest.raises(ValueError, match="problem must be 'shortest' or 'fastest'"):
        optimise_design("quickest")


@pytest.mark.slow
def test_design_command_end_to_end_on_a_short_dragon(tmp_path) -> None:
    """``bench-dragon design`` with 12 benches: files, and each claim checked independently.

    With the default two processes: the only test that runs B's and A's grids and
    perturbation checks (``_optimality``) in the design's pool.
    """
    import json

    from experiments.cli import main

    out = tmp_path / "design"
    args = ["design", "--n-benches", "12", "--pareto-points", "0", "--grid-levels", "1"]
    args += ["--starts", "3"]
    args += ["--quiet", "--out", str(out)]
    assert main(args) == 0
    for name in ("design.json", "design_curves.png", "design_pareto.png", "design_viewer.html"):
        assert (out / name).stat().st_size > 0, name
    summary = json.loads((out / "design.json").read_text())
    fastest, shortest, contest = summary["fastest"], summary["shortest"], summary["contest"]
    for found in (fastest, shortest):
        independent = found["independent"]
        assert independent["admissible"], independent
        assert abs(independent["peak_ratio"] - found["peak_speed_ratio"]) <= 1e-9
        assert independent["certificate"]["contact"] is False
        assert independent["max_radius"] <= RADIUS + 1e-9
        # The multi-start kept its best local optimum.
        tried = [start for start in found["multi_start"] if "failed" not in start]
        assert len(found["multi_start"]) == 3 and tried
        key = "length_m" if found is shortest else "peak_speed_ratio"
        assert found[key] == min(start[key] for start in tried)
        _near_pair_is_held(found)
        # The grid and the perturbations found nothing better (the run raises otherwise),
        # so the loop did not run again from the grid's best.
        assert found["perturbations"]["locally_optimal"]
        assert found["brute_force_grid"]["full_checks"] >= 1
        assert found["grid_restart"] is None
    # B lets the head go faster than the contest curve; A is shorter and within the limit.
    assert fastest["independent"]["peak_ratio"] < contest["peak_ratio"]
    assert shortest["independent"]["peak_ratio"] <= summary["limit_ratio"]
    assert shortest["length_m"] < contest["length_m"]
    # The front's ends: B, then A, which is shorter (the bounds between are pareto_front's, slower).
    ends = summary["pareto_front"]
    assert [p["label"] for p in ends] == ["B", "A"]
    assert ends[1]["length_m"] < ends[0]["length_m"]


@pytest.mark.parametrize(
    ("bracket", "ratios"),
    [((0.1, 10.0), (0.25, 4.0)), ((0.5, 2.0), (0.5, 2.0)), ((6.0, 8.0), (6.0, 8.0))],
)
def test_the_grid_searches_only_ratios_the_loop_may_use(bracket, ratios) -> None:
    """The grid's own ratios (0.25 to 4) where the bracket is wider, the bracket where it is
    narrower, and a bracket outside them as given; the angles are the disc's."""
    from experiments.design import _grid_bounds
    from solvers.independent.design_check import MIN_ANGLE
    from solvers.scenario import DesignScenario, DesignSettings

    settings = DesignSettings(min_ratio=bracket[0], max_ratio=bracket[1])
    bounds = _grid_bounds(DesignScenario(), settings)
    assert bounds == ((MIN_ANGLE, THETA_MAX), (MIN_ANGLE, THETA_MAX), ratios)


def _optimality_with(monkeypatch, restart_result, grid_length=8.0, locally_optimal=True):
    """``experiments.design._optimality`` of a loop optimum of L = 9 m against a stand-in grid
    whose best is ``grid_length`` m, and a stand-in loop that returns ``restart_result``."""
    import types

    import experiments.design as design
    from solvers.independent.design_check import GridPoint
    from solvers.scenario import DesignScenario, DesignSettings

    best = GridPoint(15.4, 8.1, 1.0, grid_length, 1.7, "value", "admissible", 1)
    grid = types.SimpleNamespace(
        problem="shortest", best=best, points=(best,), n_full_checks=1, seconds=0.0,
        objective=lambda point: point.length,
    )  # fmt: skip
    calls = []
    monkeypatch.setattr(design, "brute_force_grid", lambda *a, **k: grid)
    monkeypatch.setattr(design, "no_better_than", lambda g, value, tol: value <= grid_length + tol)
    monkeypatch.setattr(
        design, "optimise_or_error", lambda *a, **k: calls.append(k["start"]) or restart_result
    )
    monkeypatch.setattr(
        design,
        "perturbation_check",
        lambda *a, **k: types.SimpleNamespace(locally_optimal=locally_optimal, neighbours=()),
    )
    found = types.SimpleNamespace(
        design={"entry_theta": 16.6, "exit_theta": 16.6, "ratio": 1.0}, length=9.0,
        peak_ratio=2.0, extra={"starts": ["the multi-start's record"]},
    )  # fmt: skip
    settings = DesignSettings(grid_levels=1)
    return design._optimality("shortest", found, DesignScenario(), settings, 2.0), calls


@dataclasses.dataclass(frozen=True)
class _Optimum:
    """A stand-in for ``DesignOptimum``: the fields ``_optimality`` reads of a restart's."""

    design: dict
    length: float
    peak_ratio: float = 2.0
    seconds: float = 1.0
    extra: dict = dataclasses.field(default_factory=dict)


def test_a_failed_or_worse_restart_is_refused_naming_both(monkeypatch) -> None:
    """The grid's best beats the loop; the loop restarted there fails, ends no better, or
    ends better but a perturbed design beats it."""
    from solvers.tasks.turnaround_design import DesignError

    with pytest.raises(RuntimeError, match=r"restarted from the grid's best .* failed: stalled"):
        _optimality_with(monkeypatch, DesignError("stalled"))
    worse = _Optimum({"entry_theta": 15.0}, 9.5)
    with pytest.raises(RuntimeError, match=r"ended at .* 9\.5: the grid's best still beats it"):
        _optimality_with(monkeypatch, worse)
    better = _Optimum({"entry_theta": 15.0}, 7.9)
    with pytest.raises(RuntimeError, match=r"ended at .* 7\.9: a perturbed design beats it"):
        _optimality_with(monkeypatch, better, locally_optimal=False)


def test_a_better_restart_is_kept_with_the_multi_starts_record(monkeypatch) -> None:
    again = _Optimum({"entry_theta": 15.5, "exit_theta": 8.2, "ratio": 1.3}, 7.5)
    (kept, entries), calls = _optimality_with(monkeypatch, again)
    assert calls == [(15.4, 8.1, 1.0)]  # from the grid's best
    assert (kept.design, kept.length) == (again.design, 7.5)
    assert kept.extra["starts"] == ["the multi-start's record"]
    start = {"entry_theta": 15.4, "exit_theta": 8.1, "ratio": 1.0}
    assert entries["grid_restart"]["start"] == start
    assert entries["grid_restart"]["length_m"] == 7.5
    assert entries["perturbations"]["locally_optimal"] is True


@pytest.mark.slow
def test_a_grid_point_better_than_the_loop_restarts_the_loop_there() -> None:
    """On 8 benches the loop's A (8.327664 m, the contest dragon's) is beaten by the grid.

    A deep exit that only a short dragon can use (with a 10th bench the head would
    touch it) is shorter: the brute-force grid finds it, the loop runs again from
    the grid's best and ends shorter still. The kept design is checked here by the
    independent numpy check, not by the loop's own numbers.
    """
    from experiments.design import GRID_TOL, _optimality
    from formulation.dragon import Dragon
    from solvers.independent.design_check import check_design
    from solvers.scenario import DesignScenario, DesignSettings
    from solvers.tasks.turnaround_design import optimise_design

    dragon = Dragon(n_benches=8)
    found = optimise_design("shortest", PITCH, RADIUS, dragon, 2.0)  # the symmetric start
    scenario, settings = DesignScenario(dragon=dragon), DesignSettings(grid_levels=1)
    kept, entries = _optimality("shortest", found, scenario, settings, 2.0)
    grid_best, restart = entries["brute_force_grid"]["best"], entries["grid_restart"]
    assert grid_best["status"] == "admissible" and grid_best["length"] < found.length
    assert restart["start"] == {k: grid_best[k] for k in ("entry_theta", "exit_theta", "ratio")}
    assert (restart["design"], restart["length_m"]) == (kept.design, kept.length)
    assert kept.length <= grid_best["length"] + GRID_TOL["shortest"]
    assert entries["perturbations"]["locally_optimal"]
    check = check_design(PITCH, RADIUS, *kept.design.values(), dragon, limit_ratio=2.0)
    assert check.admissible, check.as_dict()
    assert abs(check.length - kept.length) <= 1e-9
    assert abs(check.peak_ratio - kept.peak_ratio) <= 1e-9
    assert check.peak_ratio <= 2.0 + 1e-9


@pytest.mark.parametrize("objective", ["length", "peak"])
def test_the_assembled_derivatives_are_casadis_of_the_whole_nlp(objective) -> None:
    """Block by block (cached per kind of block) or derived by CasADi from the whole NLP:
    the constraint Jacobian and the Lagrangian's Hessian have the same sparsity and, at
    random points, the same values to rounding.

    Smooth peaks, a peak at each joint and two near pairs, on 6 benches.
    """
    from formulation.turnaround_design import NearMoment, PeakMoment, turnaround_design_nlp

    peaks = (
        PeakMoment(1, (1, "entry")),
        PeakMoment(2),
        PeakMoment(3, (2, "tangent point")),
        PeakMoment(4),
        PeakMoment(5, (5, "exit")),
    )
    nears = (NearMoment((0, 4)), NearMoment((1, 5)))
    dragon = prefix_dragon(CONTEST_DRAGON, 6)
    model = turnaround_design_nlp(PITCH, RADIUS, dragon, peaks, nears, objective)
    for j, block in enumerate(model.blocks[: len(peaks)]):  # a peak's rows, by their names
        kinds = ("chain", "rates", "accelerations") if block.smooth else ("chain", "rates")
        wanted = {f"peak {j} {kind}" for kind in kinds}
        rows = [row for row, name in enumerate(model.row_names) if name in wanted]
        assert block.kinematic_rows() == rows, (j, block.kinematic_rows(), rows)
    assembled = model.derivatives()
    whole = ca.nlpsol("whole", "ipopt", model.nlp, {"print_time": False})
    rng = np.random.default_rng(11)
    pieces = set()  # which pieces the peak blocks' handles were on: in, arcs, out
    for name, derived in (("jac_g", "nlp_jac_g"), ("hess_lag", "nlp_hess_l")):
        mine, casadis = assembled[name], whole.get_function(derived)
        for k in range(mine.n_out()):
            assert mine.sparsity_out(k) == casadis.sparsity_out(k), (name, k)
        for _ in range(3):
            x = 5.0 * rng.normal(size=model.n_x)  # handles on every piece, out-spiral too
            x[:3] = rng.uniform(MIN_ENTRY_THETA, THETA_MAX, 2).tolist() + [rng.uniform(0.5, 2.0)]
            args = [x, rng.uniform(0, 20, model.nlp["p"].numel())]
            length = float(model.functions["length"](x[:3]))
            for block in model.blocks[: len(peaks)]:
                u = x[block.start : block.start + block.n_handles]
                pieces |= set(np.where(u >= 0, "in", np.where(u < -length, "out", "arcs")))
            if name == "hess_lag":
                args += [rng.uniform(0.5, 2.0), rng.normal(size=len(model.row_names))]
            for want, got in zip(casadis.call(args), mine.call(args), strict=True):
                want, got = np.asarray(ca.densify(want)), np.asarray(ca.densify(got))
                assert np.abs(want).max() > 1.0, name
                assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max(), name
    assert pieces == {"in", "arcs", "out"}, pieces


def test_a_design_ending_a_rounding_step_beyond_its_bound_is_put_back_on_it() -> None:
    """Ipopt ended one exit angle 3e-11 rad above theta_max (the 8-bench shortest design):
    the design read from the decision vector keeps the bounds, a point inside is read
    unchanged, bit for bit, and a violation beyond rounding is refused."""
    from formulation.turnaround_design import turnaround_design_nlp

    model = turnaround_design_nlp(PITCH, RADIUS, prefix_dragon(CONTEST_DRAGON, 3), (), (), "length")
    x = np.zeros(model.n_x)
    x[:3] = THETA_MAX - 1.0, THETA_MAX + 3e-11, 10.0 + 1e-9
    assert model.design(x).tolist() == [THETA_MAX - 1.0, THETA_MAX, 10.0]
    x[:3] = 2.0 - 1e-10, 12.0, 0.1 - 1e-12  # MIN_ENTRY_THETA = 2 rad and the ratio's 0.1
    assert model.design(x).tolist() == [2.0, 12.0, 0.1]
    x[:3] = 2.0, 12.0, 0.1
    design = model.design(x)
    design[0] = 5.0  # a copy: the decision vector is not changed through it
    assert x[0] == 2.0
    x[:3] = THETA_MAX - 1.0, THETA_MAX + 1e-6, 2.0  # beyond rounding: refused
    with pytest.raises(ValueError, match="beyond its bounds"):
        model.design(x)


def test_a_base_irregular_when_scanned_again_after_a_rejection_is_a_design_error(monkeypatch):
    """After a rejected step the loop scans its base again with the new peaks tracked; if
    that scan finds the chain irregular, the loop ends with a DesignError naming the base
    (which the multi-start records), not with the scan's own exception."""
    import solvers.tasks.turnaround_design as td

    calls = []
    look = td._look

    def third_fails(*args, **kwargs):
        calls.append(args[1].n_benches)
        if len(calls) == 3:
            raise td._IrregularError("handle 2 jumps by 1 m near t = 3 s")
        return look(*args, **kwargs)

    monkeypatch.setattr(td, "_look", third_fails)
    monkeypatch.setattr(td, "_worse", lambda *args: True)  # every new scan rejects its step
    with pytest.raises(td.DesignError, match=r"scanned again with the handles \[.*\] tracked"):
        td.optimise_design("shortest", PITCH, RADIUS, prefix_dragon(CONTEST_DRAGON, 4), 2.0)
    assert len(calls) == 3
    calls.clear()
    found = td.optimise_or_error("shortest", PITCH, RADIUS, prefix_dragon(CONTEST_DRAGON, 4), 2.0)
    assert isinstance(found, td.DesignError) and "handle 2 jumps" in str(found)
