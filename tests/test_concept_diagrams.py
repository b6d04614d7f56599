"""The concept diagrams: the script writes five real PNGs, and the numbers behind them hold.

Each geometric test checks a figure's helper against a fact derived by hand or
by another route (PROBLEM.md's dimensions, a 3-4-5 triangle, the exact
rectangle test, a finite-difference tangent, the solver's own speeds), not
against the helper's own formula.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from experiments import concept_diagrams as cd
from formulation.turnaround import s_curve
from solvers.independent.rectangles import signed_distance

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def test_draw_all_writes_the_five_figures(tmp_path):
    import matplotlib.image as mpimg

    written = cd.draw_all(tmp_path / "figures")  # the folder is created
    assert [p.name for p in written] == list(cd.FIGURES)
    assert sorted(p.name for p in (tmp_path / "figures").iterdir()) == sorted(cd.FIGURES)
    for path in written:
        assert path.read_bytes()[:8] == PNG_SIGNATURE, path
        image = mpimg.imread(path)
        assert image.shape[0] > 300 and image.shape[1] > 600, (path, image.shape)
        rgb = np.round(image[..., :3] * 255).astype(np.uint32)
        colours = np.unique((rgb[..., 0] << 16) | (rgb[..., 1] << 8) | rgb[..., 2])
        assert colours.size > 100, (path, colours.size)  # drawn, not blank


def test_main_passes_the_output_folder(tmp_path, monkeypatch, capsys):
    seen = []
    monkeypatch.setattr(cd, "draw_all", lambda out: seen.append(out) or [out / "a.png"])
    assert cd.main(["--out", str(tmp_path)]) == 0
    assert seen == [tmp_path]
    assert "a.png" in capsys.readouterr().out
    assert cd.main([]) == 0 and seen[-1] == cd.DEFAULT_OUT
    assert cd.DEFAULT_OUT.parts[-2:] == ("docs", "figures")


# --- 1. the bench ---------------------------------------------------------------------------


def test_bench_has_the_contest_dimensions_and_the_code_numbering():
    b = cd.bench_layout()
    c = b.corners
    # PROBLEM.md: body bench 2.20 m x 0.30 m, holes 0.275 m from each end, link 1.65 m
    assert np.linalg.norm(c[0] - c[3]) == pytest.approx(2.20, abs=1e-12)  # left side
    assert np.linalg.norm(c[1] - c[2]) == pytest.approx(2.20, abs=1e-12)  # right side
    assert np.linalg.norm(c[0] - c[1]) == pytest.approx(0.30, abs=1e-12)  # front end
    assert np.linalg.norm(b.front - b.rear) == pytest.approx(1.65, abs=1e-12)
    front_end_mid = 0.5 * (c[0] + c[1])
    assert np.linalg.norm(front_end_mid - b.front) == pytest.approx(0.275, abs=1e-12)
    # corner 0 is front-left: ahead of the front handle, to the left of e (rear -> front)
    e = b.front - b.rear
    for k, (ahead, left) in enumerate([(True, True), (True, False), (False, False), (False, True)]):
        rel = c[k] - 0.5 * (b.front + b.rear)
        assert (rel @ e > 0) == ahead and (e[0] * rel[1] - e[1] * rel[0] > 0) == left, k
    assert cd.CORNER_NAMES == ("front-left", "front-right", "rear-right", "rear-left")


# --- 2. sag ---------------------------------------------------------------------------------


def test_sag_of_a_3_4_5_chord():
    # chord 3 in a circle of radius 2.5: half chord 1.5, apothem 2 (3-4-5), so the sag is 0.5
    assert cd.chord_sag(2.5, 3.0) == pytest.approx(0.5, abs=1e-15)
    # the end 0.6 m beyond the handle: legs 2 and 2.1 give 2.9 (20-21-29), 0.4 outside
    assert cd.end_offset(2.5, 3.0, 0.6) == pytest.approx(0.4, abs=1e-15)
    r, d = 3.005418, 1.65
    assert cd.chord_sag(r, d) == pytest.approx(r - math.sqrt(r * r - d * d / 4), rel=1e-15)
    assert cd.chord_sag(100.0, 1.65) == pytest.approx(1.65**2 / 800, rel=1e-4)
    with pytest.raises(ValueError, match="chord"):
        cd.chord_sag(1.0, 2.5)


# --- 3. the separating line -----------------------------------------------------------------


def test_separating_line_at_contact_has_three_active_rows():
    ex = cd.contact_example()
    n = np.array([math.cos(ex.phi), math.sin(ex.phi)])
    # opposite sides of the line n.z = c (touching allowed)
    assert np.all(ex.corners_a @ n <= ex.c + 1e-12)
    assert np.all(ex.corners_b @ n >= ex.c - 1e-12)
    # the exact, independent rectangle test: they touch
    assert abs(float(signed_distance(ex.corners_a, ex.corners_b).distance)) < 1e-12
    # the model's rows: all <= 0; active are the touched edge's ends and the touching corner
    assert np.all(ex.rows <= 1e-12)
    edge = ex.touched_edge
    expected = {edge, (edge + 1) % 4, 4 + ex.touching_corner}
    assert set(np.flatnonzero(ex.active)) == expected
    assert np.allclose(ex.rows[:4], ex.corners_a @ n - ex.c, atol=1e-14)
    assert np.allclose(ex.rows[4:], ex.c - ex.corners_b @ n, atol=1e-14)


# --- 4. the S-curve -------------------------------------------------------------------------


def test_s_curve_tangent_point_divides_the_chord_k_to_1():
    g = s_curve(1.7, 4.5, 2.0)
    P, X, J = (np.array(v) for v in (g.entry, g.exit, g.tangent_point))
    k = g.ratio
    assert pytest.approx(P + (X - P) * k / (1 + k), abs=1e-12) == J
    assert np.linalg.norm(J - P) / np.linalg.norm(X - J) == pytest.approx(k, rel=1e-12)
    assert pytest.approx([0.903952, 1.197026], abs=1e-6) == J  # docs/04 §1.2
    # T: a finite difference of the in-spiral, travelled towards decreasing theta
    T, n = cd.entry_frame(g)
    h, th = 1e-6, g.entry_theta

    def spiral(t):
        return g.b * t * np.array([math.cos(t), math.sin(t)])

    step = spiral(th - h) - spiral(th + h)
    assert pytest.approx(step / np.linalg.norm(step), abs=1e-8) == T
    assert n == pytest.approx([T[1], -T[0]], abs=1e-15)  # T turned clockwise
    assert np.array(g.arc1.centre) == pytest.approx(P + g.arc1.radius * n, abs=1e-12)
    alpha = math.acos(T @ (X - P) / np.linalg.norm(X - P))
    assert alpha == pytest.approx(math.atan(g.entry_theta), abs=1e-12)
    assert abs(g.arc1.turn) == pytest.approx(2 * alpha, abs=1e-12)


# --- 5. the straddling bench ----------------------------------------------------------------


def test_straddling_head_bench_and_the_rigid_bench_rule():
    from solvers import TurnaroundScenario

    s = cd.straddle_example()
    assert s.u[0] < 0.0 < s.u[1]  # front on arc 1, rear on the in-spiral
    assert math.hypot(s.x[0] - s.x[1], s.y[0] - s.y[1]) == pytest.approx(2.86, abs=1e-9)
    assert math.hypot(s.x[1] - s.x[2], s.y[1] - s.y[2]) == pytest.approx(1.65, abs=1e-9)
    # the angles from the solver's velocities instead of the path's tangents
    motion = TurnaroundScenario().motion([s.time], verify=False)
    vx, vy = motion.vx[:, 0], motion.vy[:, 0]
    axis = np.array([s.x[0] - s.x[1], s.y[0] - s.y[1]]) / 2.86
    for k, angle in ((0, s.front_angle), (1, s.rear_angle)):
        v = np.array([vx[k], vy[k]])
        assert math.acos(axis @ v / np.linalg.norm(v)) == pytest.approx(angle, abs=1e-9)
    # rigid bench: |v_rear| cos b = |v_front| cos a
    assert s.speed[1] * math.cos(s.rear_angle) == pytest.approx(
        s.speed[0] * math.cos(s.front_angle), abs=1e-12
    )
    assert s.speed[0] == pytest.approx(1.0, abs=1e-12)
    assert s.front_angle != pytest.approx(s.rear_angle, abs=1e-3)  # a joint: the angles differ


def test_straddle_refuses_a_bench_that_does_not_straddle():
    with pytest.raises(ValueError, match="straddle"):
        cd.straddle_example(time=-5.0)
