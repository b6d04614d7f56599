"""Tests of ``solvers.independent.rectangles``: bench corners and the exact signed distance.

Expected values are derived by hand, or computed independently by brute force:
the support-function form max over unit n of [min_B n.q - max_A n.p] maximised
over a fine grid of directions with local refinement (valid apart and
overlapping), dense sampling of both boundaries (an upper bound of the distance
when apart) and the area of the intersection polygon by clipping (overlap).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from formulation.dragon import Dragon
from solvers.independent.rectangles import (
    CORNER_NAMES,
    EDGE_NAMES,
    RectangleFrames,
    bench_corners,
    bench_frames,
    frames_from_corners,
    separating_axis_gap,
    signed_distance,
)


def rectangle(cx: float, cy: float, angle: float, length: float, width: float) -> np.ndarray:
    """Corners (4, 2) in the bench convention: front-left, front-right, rear-right, rear-left."""
    e = np.array([math.cos(angle), math.sin(angle)])
    n = np.array([-e[1], e[0]])
    c = np.array([cx, cy])
    hl, hw = length / 2, width / 2
    return np.array(
        [c + hl * e + hw * n, c + hl * e - hw * n, c - hl * e - hw * n, c - hl * e + hw * n]
    )


def sd(a: np.ndarray, b: np.ndarray) -> float:
    return float(signed_distance(a, b).distance)


# --------------------------------------------------------------------------- #
# independent brute force
# --------------------------------------------------------------------------- #
def support_margin(a: np.ndarray, b: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """f(n) = min_B n.q - max_A n.p for n = (cos angle, sin angle); vertices suffice."""
    n = np.stack([np.cos(angle), np.sin(angle)])
    return (b @ n).min(axis=0) - (a @ n).max(axis=0)


def brute_signed_distance(a: np.ndarray, b: np.ndarray) -> float:
    """max over unit n of f(n): 7200 directions, then three zooms on every local maximum.

    Each zoom samples 2001 directions over the neighbourhood of the best so far,
    1000 times narrower each time (final resolution ~1e-12 rad). Zooming, not
    a smooth local optimiser, because f has kinks (the optimum of an overlap is
    at one).
    """
    grid = np.linspace(0.0, 2 * math.pi, 7200, endpoint=False)
    values = support_margin(a, b, grid)
    peaks = np.flatnonzero((values >= np.roll(values, 1)) & (values >= np.roll(values, -1)))
    best = -math.inf
    for k in peaks:
        centre, half = grid[k], grid[1] - grid[0]
        for _ in range(3):
            local = centre + np.linspace(-half, half, 2001)
            f = support_margin(a, b, local)
            centre, half = local[int(np.argmax(f))], half / 1000
            best = max(best, float(f.max()))
    return best


def intersection_area(a: np.ndarray, b: np.ndarray) -> float:
    """Area of the intersection of two convex polygons (Sutherland-Hodgman clipping)."""

    def side(p, c, e):  # > 0 on the left of the directed edge c -> e
        return (e[0] - c[0]) * (p[1] - c[1]) - (e[1] - c[1]) * (p[0] - c[0])

    orient = 1.0 if side(b[2], b[0], b[1]) > 0 else -1.0  # b's orientation
    poly = [tuple(p) for p in a]
    for c, e in zip(b, np.roll(b, -1, axis=0), strict=True):
        out = []
        for p, r in zip(poly, poly[1:] + poly[:1], strict=True):
            sp, sr = orient * side(p, c, e), orient * side(r, c, e)
            if sp >= 0:
                out.append(p)
            if sp * sr < 0:
                w = sp / (sp - sr)
                out.append((p[0] + w * (r[0] - p[0]), p[1] + w * (r[1] - p[1])))
        poly = out
        if not poly:
            return 0.0
    x, y = np.array(poly).T
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def boundary(corners: np.ndarray, n: int) -> tuple[np.ndarray, float]:
    """n points per edge on the boundary, and the largest gap between neighbours."""
    s = np.linspace(0.0, 1.0, n, endpoint=False)[:, None]
    ends = np.roll(corners, -1, axis=0)
    points = np.concatenate([c + s * (e - c) for c, e in zip(corners, ends, strict=True)])
    spacing = max(np.linalg.norm(e - c) for c, e in zip(corners, ends, strict=True)) / n
    return points, spacing


# --------------------------------------------------------------------------- #
# hand-derived facts
# --------------------------------------------------------------------------- #
UNIT = rectangle(0.5, 0.5, 0.0, 1.0, 1.0)


@pytest.mark.parametrize(
    ("shift", "expected"),
    [
        ((1.5, 0.0), 0.5),  # apart by 0.5 along x
        ((1.0, 0.0), 0.0),  # edge on edge
        ((0.9, 0.0), -0.1),  # overlap by 0.1 along x
        ((2.0, 2.0), math.sqrt(2.0)),  # corner to corner along the diagonal
        ((1.0, 1.0), 0.0),  # corner on corner
        ((0.5, 0.5), -0.5),  # half a square deep along either axis
        ((0.0, 0.0), -1.0),  # coincident: translate by a full side to separate
        ((0.0, -1.25), 0.25),  # below
    ],
)
def test_unit_squares_by_hand(shift, expected):
    """Two axis-aligned unit squares, the second shifted: read off a sketch."""
    other = UNIT + np.array(shift)
    assert sd(UNIT, other) == pytest.approx(expected, abs=1e-12)
    assert sd(other, UNIT) == pytest.approx(expected, abs=1e-12)


def test_overlap_is_the_support_function_form_not_the_projection_overlap():
    """A small rectangle inside a long one: the shortest separating translation.

    A = [0, 10] x [0, 1], B = [4, 5] x [0.4, 0.6]. Along x, B must move by
    min(10 - 4, 5 - 0) = 5; along y by min(1 - 0.4, 0.6 - 0) = 0.6; so
    sd = -0.6 (the overlap of the y projections, 0.2, would be another thing).
    """
    a = rectangle(5.0, 0.5, 0.0, 10.0, 1.0)
    b = rectangle(4.5, 0.5, 0.0, 1.0, 0.2)
    assert sd(a, b) == pytest.approx(-0.6, abs=1e-12)
    assert brute_signed_distance(a, b) == pytest.approx(-0.6, abs=1e-9)


def test_corner_to_corner_witness():
    """Diagonal squares: the closest points are the facing corners, sqrt(2) apart."""
    other = UNIT + np.array([2.0, 2.0])
    res = signed_distance(UNIT, other)
    np.testing.assert_allclose(res.point_a, [1.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(res.point_b, [2.0, 2.0], atol=1e-12)


def test_corner_in_edge_witness_names():
    """B's rear-left corner 0.05 m beside A's left side: that corner, that edge.

    A is a bench along +x (left side at y = +0.15). B points up and to the left
    (30 degrees from the y axis), its rear-left corner at (0.3, 0.2); all of B
    lies above that corner, whose foot (0.3, 0.15) is inside A's left side.
    """
    a = rectangle(0.0, 0.0, 0.0, 2.2, 0.3)
    tip = np.array([0.3, 0.15 + 0.05])
    turn = math.radians(30.0)
    e_b = np.array([-math.sin(turn), math.cos(turn)])
    n_b = np.array([-e_b[1], e_b[0]])
    centre = tip + 1.1 * e_b - 0.15 * n_b  # rear-left corner = centre - 1.1 e + 0.15 n
    b = rectangle(*centre, math.atan2(e_b[1], e_b[0]), 2.2, 0.3)
    res = signed_distance(a, b)
    assert float(res.distance) == pytest.approx(0.05, abs=1e-12)
    assert int(res.corner_of) == 1  # a corner of B against an edge of A
    assert CORNER_NAMES[int(res.corner)] == "rear-left"
    assert EDGE_NAMES[int(res.edge)] == "left side"
    np.testing.assert_allclose(res.point_b, tip, atol=1e-12)
    np.testing.assert_allclose(res.point_a, [0.3, 0.15], atol=1e-12)
    swapped = signed_distance(b, a)
    assert int(swapped.corner_of) == 0 and int(swapped.corner) == int(res.corner)


# --------------------------------------------------------------------------- #
# bench corners
# --------------------------------------------------------------------------- #
def test_bench_corners_by_hand():
    """A bench along +x, front handle at (d, 0), rear at (0, 0)."""
    dragon = Dragon()
    d, h, w = 1.65, dragon.hole_offset, dragon.width
    corners = bench_corners(np.array([d, 0.0]), np.array([0.0, 0.0]), dragon)
    assert corners.shape == (1, 4, 2)
    expected = [[d + h, w / 2], [d + h, -w / 2], [-h, -w / 2], [-h, w / 2]]
    np.testing.assert_allclose(corners[0], expected, atol=1e-15)
    assert CORNER_NAMES == ("front-left", "front-right", "rear-right", "rear-left")
    assert EDGE_NAMES == ("front end", "right side", "rear end", "left side")


def test_bench_corners_trailing_shape_and_frames():
    """(n_handles, n_times) in, (n_benches, n_times, 4, 2) out; frames agree with corners."""
    rng = np.random.default_rng(3)
    dragon = Dragon()
    x, y = rng.normal(size=(2, 6, 5))
    corners = bench_corners(x, y, dragon)
    assert corners.shape == (5, 5, 4, 2)
    np.testing.assert_allclose(bench_corners(x[:, 2], y[:, 2], dragon), corners[:, 2])
    mine, theirs = bench_frames(x, y, dragon), frames_from_corners(corners)
    for name in ("cx", "cy", "ux", "uy", "vx", "vy", "half_u", "half_v"):
        np.testing.assert_allclose(getattr(mine, name), getattr(theirs, name), atol=1e-12)
    # length = handle distance + 2 hole offsets, width = the dragon's
    length = np.linalg.norm(corners[:, :, 0] - corners[:, :, 3], axis=-1)
    handle = np.hypot(np.diff(x, axis=0), np.diff(y, axis=0))
    np.testing.assert_allclose(length, handle + 2 * dragon.hole_offset, atol=1e-12)


def test_bench_shape_is_any_value_with_width_and_hole_offset():
    """Not a Dragon: a plain value with the two attributes gives the same hand-derived bench."""

    class Shape:
        width = 0.4
        hole_offset = 0.2

    d, h, w = 1.0, Shape.hole_offset, Shape.width
    corners = bench_corners(np.array([d, 0.0]), np.array([0.0, 0.0]), Shape())
    expected = [[d + h, w / 2], [d + h, -w / 2], [-h, -w / 2], [-h, w / 2]]
    np.testing.assert_allclose(corners[0], expected, atol=1e-15)
    frames = bench_frames(np.array([d, 0.0]), np.array([0.0, 0.0]), Shape())
    assert float(frames.half_u[0]) == pytest.approx(d / 2 + h, abs=1e-15)
    assert float(frames.half_v[0]) == pytest.approx(w / 2, abs=1e-15)


def test_bench_corners_bad_input():
    dragon = Dragon()
    with pytest.raises(ValueError, match="same shape"):
        bench_corners(np.zeros(3), np.zeros(4), dragon)
    with pytest.raises(ValueError, match="coincide"):
        bench_corners(np.array([1.0, 1.0]), np.array([2.0, 2.0]), dragon)


# --------------------------------------------------------------------------- #
# random pairs against brute force
# --------------------------------------------------------------------------- #
coordinate = st.floats(-3.0, 3.0)
angle = st.floats(0.0, 2 * math.pi)
length = st.floats(0.5, 4.0)
width = st.floats(0.1, 1.0)


@settings(max_examples=200, deadline=None)
@given(coordinate, coordinate, angle, length, width, angle, length, width)
def test_random_pairs_match_the_support_function_maximum(cx, cy, ang_a, la, wa, ang_b, lb, wb):
    """Apart or overlapping: the value is max_n [min_B n.q - max_A n.p].

    Every direction gives a lower bound, so the value may not be below the
    brute-force maximum at all (to rounding), and it must be close above it.
    """
    a = rectangle(0.0, 0.0, ang_a, la, wa)
    b = rectangle(cx, cy, ang_b, lb, wb)
    value = sd(a, b)
    brute = brute_signed_distance(a, b)
    assert brute - 1e-12 <= value <= brute + 1e-9
    assert sd(b, a) == pytest.approx(value, abs=1e-12)


@settings(max_examples=100, deadline=None)
@given(coordinate, coordinate, angle, length, width, angle, length, width)
def test_random_pairs_against_sampling(cx, cy, ang_a, la, wa, ang_b, lb, wb):
    """Apart: sampled boundaries bound the distance from above; overlap: a shared area."""
    a = rectangle(0.0, 0.0, ang_a, la, wa)
    b = rectangle(cx, cy, ang_b, lb, wb)
    res = signed_distance(a, b)
    value = float(res.distance)
    if value > 0:
        pa, step_a = boundary(a, 100)
        pb, step_b = boundary(b, 100)
        sampled = np.min(np.linalg.norm(pa[:, None, :] - pb[None, :, :], axis=-1))
        assert value <= sampled + 1e-12
        assert sampled <= value + step_a + step_b
        # the witness points realise the distance
        assert np.linalg.norm(res.point_b - res.point_a) == pytest.approx(value, abs=1e-12)
    # the interiors intersect exactly when the value is negative
    area = intersection_area(a, b)
    if value > 1e-12:
        assert area < 1e-12
    elif value < -1e-9:
        assert area > 0.0


@settings(max_examples=60, deadline=None)
@given(angle, length, width, st.floats(0.0, 1.0), st.floats(0.0, math.pi / 2), length, width)
def test_corner_touching_an_edge(ang_a, la, wa, along, beta, lb, wb):
    """B's corner placed exactly on A's left side, B turned away: distance 0."""
    a = rectangle(0.0, 0.0, ang_a, la, wa)
    e = np.array([math.cos(ang_a), math.sin(ang_a)])
    n = np.array([-e[1], e[0]])
    contact = (along - 0.5) * la * e + (wa / 2) * n
    # B's edges from the contact corner along f and g, both pointing away from A
    f = math.cos(beta) * n + math.sin(beta) * e
    g = math.sin(beta) * n - math.cos(beta) * e
    b = contact + np.array([0 * f, lb * f, lb * f + wb * g, wb * g])
    assert sd(a, b) == pytest.approx(0.0, abs=1e-12)
    assert sd(b, a) == pytest.approx(0.0, abs=1e-12)


@settings(max_examples=60, deadline=None)
@given(angle, length, st.floats(-1.5, 1.5), st.floats(-0.1, 0.3))
def test_parallel_edges(ang_a, la, slide, gap):
    """Two parallel benches side by side across their long sides: distance = gap.

    Negative gaps overlap across the sides; the shortest separating translation
    is then -gap as long as it is shorter than the overlap along the length.
    """
    a = rectangle(0.0, 0.0, ang_a, la, 0.3)
    e = np.array([math.cos(ang_a), math.sin(ang_a)])
    n = np.array([-e[1], e[0]])
    along = la / 2 + 1.1 - abs(slide)  # overlap of the two lengths
    assume(along > 0.05 and along > -gap + 1e-6)
    b = rectangle(*(slide * e + (0.3 + gap) * n), ang_a, 2.2, 0.3)
    res = signed_distance(a, b)
    assert float(res.distance) == pytest.approx(gap, abs=1e-12)
    if gap > 0:  # a tie of several vertex-edge candidates: any of them, consistent
        assert np.linalg.norm(res.point_b - res.point_a) == pytest.approx(gap, abs=1e-12)


@settings(max_examples=60, deadline=None)
@given(coordinate, coordinate, angle, angle, angle, st.floats(-5, 5), st.floats(-5, 5))
def test_rotation_and_translation_invariance(cx, cy, ang_a, ang_b, turn, tx, ty):
    a = rectangle(0.0, 0.0, ang_a, 2.2, 0.3)
    b = rectangle(cx, cy, ang_b, 3.41, 0.3)
    rot = np.array([[math.cos(turn), -math.sin(turn)], [math.sin(turn), math.cos(turn)]])
    move = np.array([tx, ty])
    assert sd(a @ rot.T + move, b @ rot.T + move) == pytest.approx(sd(a, b), abs=1e-12)


@settings(max_examples=60, deadline=None)
@given(coordinate, coordinate, angle, length, width, angle, length, width)
def test_separating_axis_gap_is_a_lower_bound_and_exact_when_overlapping(
    cx, cy, ang_a, la, wa, ang_b, lb, wb
):
    a = rectangle(0.0, 0.0, ang_a, la, wa)
    b = rectangle(cx, cy, ang_b, lb, wb)
    s = float(separating_axis_gap(frames_from_corners(a), frames_from_corners(b)))
    exact = sd(a, b)
    assert s <= exact + 1e-12
    if s <= 0:
        assert s == pytest.approx(exact, abs=1e-12)
    elif s > 1e-12:  # below, touching rectangles may give a rounding-sized s > 0 and exact 0
        assert exact > 0
    else:
        assert exact == pytest.approx(0.0, abs=1e-12)


# --------------------------------------------------------------------------- #
# degenerate input, broadcasting, errors
# --------------------------------------------------------------------------- #
def test_degenerate_rectangles_do_not_give_nan():
    """A segment (zero width) and a point (zero size) against a unit square."""
    segment = np.array([[2.0, 0.5], [2.0, 0.5], [3.0, 0.5], [3.0, 0.5]])  # zero width
    point = np.array([[0.5, 3.0]] * 4)
    res = signed_distance(np.stack([UNIT, UNIT, segment]), np.stack([segment, point, point]))
    assert np.all(np.isfinite(res.distance))
    np.testing.assert_allclose(res.distance, [1.0, 2.0, math.hypot(1.5, 2.5)], atol=1e-12)
    assert sd(UNIT, np.array([[0.5, 0.5]] * 4)) == pytest.approx(-0.5, abs=1e-12)


def test_broadcasting_and_shapes():
    many = np.stack([UNIT + np.array([k, 0.0]) for k in (1.5, 2.0, 3.0)])
    res = signed_distance(UNIT, many)
    assert res.distance.shape == (3,)
    assert res.point_a.shape == (3, 2)
    np.testing.assert_allclose(res.distance, [0.5, 1.0, 2.0], atol=1e-12)
    grid = signed_distance(many[:, None], many[None, :])
    assert grid.distance.shape == (3, 3)
    np.testing.assert_allclose(grid.distance, grid.distance.T, atol=1e-12)


@pytest.mark.parametrize("shape", [(3, 4000), (1, 20000), (20000,)])
def test_separating_axis_gap_of_large_broadcast_batches(shape):
    """Batches larger than one block, broadcast from a column of A's and a row of B's.

    A and B are unit squares turned by the same angle phi, so in their common
    frame the value is max(|dx'|, |dy'|) - 1 (the two axis pairs coincide),
    with (dx', dy') the centre offset in that frame.
    """
    phi = 0.3
    c, s = math.cos(phi), math.sin(phi)
    rng = np.random.default_rng(7)
    n_a, n_b = (1, shape[0]) if len(shape) == 1 else shape
    a_pos = rng.uniform(-3, 3, size=(2, n_a, 1))
    b_pos = rng.uniform(-3, 3, size=(2, 1, n_b))
    if len(shape) == 1:
        a_pos, b_pos = a_pos[:, 0], b_pos[:, 0]  # (2, 1) against (2, n)

    def squares(pos):
        return RectangleFrames(pos[0], pos[1], c, s, -s, c, 0.5, np.full(pos[0].shape, 0.5))

    value = separating_axis_gap(squares(a_pos), squares(b_pos))
    assert value.shape == shape
    dx, dy = b_pos[0] - a_pos[0], b_pos[1] - a_pos[1]
    along, across = dx * c + dy * s, -dx * s + dy * c
    expected = np.maximum(np.abs(along), np.abs(across)) - 1.0
    np.testing.assert_allclose(value, np.broadcast_to(expected, shape), atol=1e-12)


def test_bad_corners_raise():
    with pytest.raises(ValueError, match=r"\(\.\.\., 4, 2\)"):
        signed_distance(np.zeros((3, 2)), UNIT)
    with pytest.raises(ValueError, match="finite"):
        signed_distance(UNIT, np.full((4, 2), np.nan))
