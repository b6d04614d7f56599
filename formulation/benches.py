"""Benches as rectangles, and the signed-distance condition that two do not overlap.

Bench j is pinned at its front handle j and its rear handle j + 1. With
e the unit vector from the rear handle to the front one and n = e turned by
+90 degrees (to the left), its corners are

* 0 front-left  = p_j     + h e + (w/2) n
* 1 front-right = p_j     + h e - (w/2) n
* 2 rear-right  = p_{j+1} - h e - (w/2) n
* 3 rear-left   = p_{j+1} - h e + (w/2) n

(h the hole offset, w the width); edge i runs from corner i to corner i + 1:
0 the front end, 1 the right side, 2 the rear end, 3 the left side.

Non-overlap as a smooth constraint
----------------------------------
For convex sets A and B the signed distance is the best separating margin,

    sd(A, B) = max over unit n of [ min_{b in B} n.b - max_{a in A} n.a ],

the Euclidean distance when they are apart and minus the penetration depth
when they overlap. Writing n = (cos phi, sin phi) with its own angle phi and
an offset c of the separating line, sd >= delta holds if and only if some
(phi, c) satisfy

    n.a_k - c + delta/2 <= 0   for the 4 corners a_k of A,
    c - n.b_k + delta/2 <= 0   for the 4 corners b_k of B.

These 8 inequalities are smooth in (phi, c) and in the corners, so Ipopt can
handle them; they are exact (no smoothing of a max or min), and with
delta = 0 they say "A and B do not overlap" (touching allowed).
"""

from __future__ import annotations

import casadi as ca

from formulation.dragon import Dragon

CORNER_NAMES = ("front-left", "front-right", "rear-right", "rear-left")
EDGE_NAMES = ("front end", "right side", "rear end", "left side")


def bench_corners(
    front: tuple[ca.SX, ca.SX], rear: tuple[ca.SX, ca.SX], dragon: Dragon
) -> list[tuple[ca.SX, ca.SX]]:
    """The four corners (x, y) of a bench pinned at ``front`` and ``rear``.

    The hole offset and width are the dragon's; the order is the module's
    corner convention. Works for SX, MX and DM alike.
    """
    ex, ey = front[0] - rear[0], front[1] - rear[1]
    length = ca.sqrt(ex**2 + ey**2)
    ex, ey = ex / length, ey / length
    nx, ny = -ey, ex
    h, half = dragon.hole_offset, dragon.width / 2
    fx, fy = front[0] + h * ex, front[1] + h * ey
    rx, ry = rear[0] - h * ex, rear[1] - h * ey
    return [
        (fx + half * nx, fy + half * ny),
        (fx - half * nx, fy - half * ny),
        (rx - half * nx, ry - half * ny),
        (rx + half * nx, ry + half * ny),
    ]


def separation(
    corners_a: list[tuple[ca.SX, ca.SX]],
    corners_b: list[tuple[ca.SX, ca.SX]],
    angle: ca.SX,
    offset: ca.SX,
    margin: ca.SX | float = 0.0,
) -> ca.SX:
    """The 8 expressions that are all <= 0 iff the line (angle, offset) separates A and B.

    ``n = (cos angle, sin angle)`` points from A towards B; ``margin`` is the
    demanded signed distance delta (0: no overlap).
    """
    nx, ny = ca.cos(angle), ca.sin(angle)
    a_side = [nx * x + ny * y - offset + margin / 2 for x, y in corners_a]
    b_side = [offset - (nx * x + ny * y) + margin / 2 for x, y in corners_b]
    return ca.vertcat(*a_side, *b_side)


def pair_separations(
    x: ca.SX,
    y: ca.SX,
    pairs: tuple[tuple[int, int], ...],
    angles: ca.SX,
    offsets: ca.SX,
    dragon: Dragon,
) -> list[ca.SX]:
    """:func:`separation` of every pair (i, j), bench k pinned at handles k and k + 1.

    ``x``, ``y`` are the handles' coordinates, ``angles[p]``, ``offsets[p]`` the
    line of pair p. Returns one column: pair 0's 8 expressions, then pair 1's, ...

    The corners of the benches in the pairs and the separations are built as
    vectors, one element per bench or pair, the same operations on each element
    as :func:`bench_corners` and :func:`separation` on one: the same expressions
    and values, bit for bit, built by CasADi in one call per operation instead
    of one Python call per bench and pair (the shortest turnaround's 185 pairs:
    0.35 s -> 0.006 s).
    """
    if not pairs:
        return []
    benches = sorted({k for pair in pairs for k in pair})
    at = {k: n for n, k in enumerate(benches)}
    behind = [k + 1 for k in benches]
    corners = bench_corners((x[benches], y[benches]), (x[behind], y[behind]), dragon)
    a, b = [at[i] for i, _ in pairs], [at[j] for _, j in pairs]
    rows = separation(
        [(cx[a], cy[a]) for cx, cy in corners], [(cx[b], cy[b]) for cx, cy in corners],
        angles, offsets,
    )  # fmt: skip
    return [ca.vec(ca.reshape(rows, len(pairs), 8).T)]  # corner by corner -> pair by pair
