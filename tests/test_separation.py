"""The separating-line constraint of the termination NLP against the exact polygon test.

``solvers.numerics.separation`` maximises the margin of ``formulation.benches.separation``
with Ipopt; ``solvers.independent.rectangles`` computes the signed distance exactly with
numpy (vertex-edge distances, separating axes). They share no code.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from formulation.benches import bench_corners
from formulation.dragon import Dragon
from solvers.independent import rectangles
from solvers.numerics.separation import separating_line

TOL = 1e-9


def rectangle(cx: float, cy: float, angle: float, length: float, width: float) -> np.ndarray:
    """Corners (4, 2) counter-clockwise of a rectangle centred at (cx, cy)."""
    e = np.array([math.cos(angle), math.sin(angle)])
    n = np.array([-e[1], e[0]])
    half_l, half_w = length / 2, width / 2
    centre = np.array([cx, cy])
    return np.array(
        [
            centre + half_l * e + half_w * n,
            centre - half_l * e + half_w * n,
            centre - half_l * e - half_w * n,
            centre + half_l * e - half_w * n,
        ]
    )


def exact(a: np.ndarray, b: np.ndarray) -> float:
    return float(rectangles.signed_distance(a[None], b[None]).distance[0])


UNIT = rectangle(0.5, 0.5, 0.0, 1.0, 1.0)


@pytest.mark.parametrize(
    ("shift", "expected"),
    [
        ((1.5, 0.0), 0.5),  # apart by 0.5 along x
        ((1.0, 0.0), 0.0),  # edge on edge
        ((0.9, 0.0), -0.1),  # overlap by 0.1 along x: penetration depth 0.1
        ((2.0, 2.0), math.sqrt(2)),  # corner to corner along the diagonal
        ((1.0, 1.0), 0.0),  # corner on corner
        ((0.5, 0.5), -0.5),  # half a square deep along either axis
    ],
)
def test_unit_squares_by_hand(shift, expected):
    """Two unit squares, the second shifted: distances one can read off a sketch."""
    other = UNIT + np.array(shift)
    assert separating_line(UNIT, other)[0] == pytest.approx(expected, abs=TOL)
    assert exact(UNIT, other) == pytest.approx(expected, abs=TOL)


coordinate = st.floats(-3.0, 3.0)
angle = st.floats(0.0, 2 * math.pi)
length = st.floats(0.5, 4.0)
width = st.floats(0.1, 1.0)


@pytest.mark.slow
@settings(max_examples=150, deadline=None)
@given(coordinate, coordinate, angle, length, width, angle, length, width)
def test_random_pairs_agree_with_exact_test(cx, cy, angle_a, la, wa, angle_b, lb, wb):
    """Separated and overlapping pairs: the NLP margin is the exact signed distance."""
    a = rectangle(0.0, 0.0, angle_a, la, wa)
    b = rectangle(cx, cy, angle_b, lb, wb)
    assert separating_line(a, b)[0] == pytest.approx(exact(a, b), abs=TOL)


@settings(max_examples=60, deadline=None)
@given(angle, length, width, st.floats(0.0, 1.0), st.floats(0.0, math.pi / 2), st.floats(0.0, 0.2))
def test_corner_on_edge_and_near_touching(angle_a, la, wa, along, beta, gap):
    """A corner of B ``gap`` outside A's left side (0: touching): distance = gap.

    B has edges along f and g, both with a non-negative component along A's
    outward normal n, so all of B lies at least ``gap`` beyond that side, and
    its corner at the contact point projects onto the side: the distance is
    exactly ``gap``.
    """
    a = rectangle(0.0, 0.0, angle_a, la, wa)
    e = np.array([math.cos(angle_a), math.sin(angle_a)])
    n = np.array([-e[1], e[0]])
    contact = (along - 0.5) * la * e + (wa / 2 + gap) * n
    f = math.cos(beta) * n + math.sin(beta) * e
    g = math.sin(beta) * n - math.cos(beta) * e
    b = contact + np.array([0 * f, 1.0 * f, 1.0 * f + 0.3 * g, 0.3 * g])
    assert exact(a, b) == pytest.approx(gap, abs=TOL)
    assert separating_line(a, b)[0] == pytest.approx(gap, abs=TOL)


@settings(max_examples=40, deadline=None)
@given(angle, length, st.floats(-1.5, 1.5), st.floats(0.0, 0.3))
def test_parallel_edges(angle_a, la, slide, gap):
    """Two parallel benches side by side, ``gap`` apart across their long sides."""
    a = rectangle(0.0, 0.0, angle_a, la, 0.3)
    n = np.array([-math.sin(angle_a), math.cos(angle_a)])
    e = np.array([math.cos(angle_a), math.sin(angle_a)])
    b = rectangle(*(slide * e + (0.3 + gap) * n), angle_a, 2.2, 0.3)
    if abs(slide) > la / 2 + 1.1:  # they do not face each other: not this case
        return
    assert exact(a, b) == pytest.approx(gap, abs=TOL)
    assert separating_line(a, b)[0] == pytest.approx(gap, abs=TOL)


def test_formulation_corners_match_the_exact_modules_corners():
    """The CasADi bench corners and the numpy ones follow the same convention."""
    dragon = Dragon()
    rng = np.random.default_rng(7)
    x, y = rng.normal(size=3), rng.normal(size=3)
    ours = bench_corners((ca.DM(x[0]), ca.DM(y[0])), (ca.DM(x[1]), ca.DM(y[1])), dragon)
    ours = np.array([[float(cx), float(cy)] for cx, cy in ours])
    theirs = rectangles.bench_corners(x, y, dragon)[0]
    np.testing.assert_allclose(ours, theirs, atol=1e-15)
    # by hand: the front-left corner is a hole offset ahead of the front handle, half a width left
    e = np.array([x[0] - x[1], y[0] - y[1]]) / math.hypot(x[0] - x[1], y[0] - y[1])
    left = np.array([-e[1], e[0]])
    expected = np.array([x[0], y[0]]) + dragon.hole_offset * e + dragon.width / 2 * left
    np.testing.assert_allclose(ours[0], expected, atol=1e-15)
