"""Exact signed distance of two rectangles (benches), vectorised with numpy.

This module is part of the project's independent check of the CasADi/Ipopt
model: it uses numpy only and imports nothing of ``formulation/``. A bench's
shape comes from any value with a ``hole_offset`` and a ``width``
(:class:`BenchShape`; ``formulation.dragon.Dragon`` is one).

Benches as rectangles
---------------------
Bench j is pinned at its front handle p_j and its rear handle p_{j+1}. With
e = (p_j - p_{j+1}) / |p_j - p_{j+1}| (rear to front) and n = e turned by +90
degrees (to the left), h the hole offset and w the width, its corners are

* 0 front-left  = p_j     + h e + (w/2) n
* 1 front-right = p_j     + h e - (w/2) n
* 2 rear-right  = p_{j+1} - h e - (w/2) n
* 3 rear-left   = p_{j+1} - h e + (w/2) n

and edge i runs from corner i to corner (i + 1) % 4: 0 the front end, 1 the
right side, 2 the rear end, 3 the left side (:data:`CORNER_NAMES`,
:data:`EDGE_NAMES`). This is the convention of the CasADi model.

Signed distance
---------------
For convex sets A and B the signed distance is the best separating margin

    sd(A, B) = max over unit n of f(n),   f(n) = min_{q in B} n.q - max_{p in A} n.p.

With the support function h_S(n) = max_{s in S} n.s, f(n) = -h_{A-B}(n) where
A - B is the Minkowski difference. If A and B are disjoint, 0 lies outside
A - B and max_n f(n) = dist(0, A - B) = the Euclidean distance of A and B. If
they overlap, 0 lies inside A - B and max_n f(n) = -(distance of 0 from the
boundary of A - B) = minus the penetration depth (the shortest translation that
separates them). That boundary point lies on a face of the polygon A - B, and
its faces are parallel to edges of A or of B: for overlapping polygons an
optimal n is an outward edge normal of A or of B.

For two rectangles with centres c_A, c_B, unit axes (u, v) and half extents
(l, m), the support along a unit direction n is n.c + l |n.u| + m |n.v|, so
over the axis pair {n, -n}

    max(f(n), f(-n)) = |n.(c_B - c_A)| - (l_A |n.u_A| + m_A |n.v_A|)
                                        - (l_B |n.u_B| + m_B |n.v_B|).

The separating-axis value s = the largest of this over the four axes u_A, v_A,
u_B, v_B is therefore max f over the eight edge normals, and

* s > 0 if and only if A and B are disjoint (separating-axis theorem), and
  then s <= sd (it is f at particular directions);
* s <= 0 if and only if they intersect, and then sd = s exactly (the optimum is
  an edge normal). Note that -s is the smallest *translation* that separates
  the projections, min(a_hi - b_lo, b_hi - a_lo) per axis, which is the
  support-function form; it is larger than the length of the overlap of the
  projections when one projection contains the other.

When the rectangles are apart, the closest pair of points has a vertex of A or
of B among it, so sd = the smallest of the 32 vertex-to-segment distances
(4 corners of A to 4 edges of B and vice versa); a zero-length segment is its
start point, so degenerate rectangles give no NaN. When they touch or overlap,
sd = s, and the witness is the corner of one rectangle deepest along the best
axis with the facing edge of the other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Protocol

import numpy as np

__all__ = [
    "CORNER_NAMES",
    "EDGE_NAMES",
    "BenchShape",
    "RectangleFrames",
    "SignedDistance",
    "bench_corners",
    "bench_frames",
    "frames_from_corners",
    "separating_axis_gap",
    "signed_distance",
]

CORNER_NAMES: tuple[str, ...] = ("front-left", "front-right", "rear-right", "rear-left")
"""Names of corners 0..3 of a bench."""
EDGE_NAMES: tuple[str, ...] = ("front end", "right side", "rear end", "left side")
"""Names of edges 0..3 of a bench; edge i runs from corner i to corner (i + 1) % 4."""

_TINY = np.finfo(float).tiny
_BLOCK = 2048
"""Rectangle pairs per block of the vertex-to-segment distances."""
_AXIS_BLOCK = 8192
"""Rectangle pairs per block of the separating-axis values."""


class BenchShape(Protocol):
    """What fixes a bench's rectangle besides its two handles.

    ``formulation.dragon.Dragon`` has these attributes; so may any other value
    (this module does not import the formulation).
    """

    @property
    def width(self) -> float:
        """Width of every bench (m)."""
        ...

    @property
    def hole_offset(self) -> float:
        """Distance (m) from a hole centre to the nearer end of its bench."""
        ...


@dataclass(frozen=True)
class RectangleFrames:
    """Rectangles as centre, unit axes and half extents (arrays of a common shape).

    Attributes
    ----------
    cx, cy : numpy.ndarray
        Centre.
    ux, uy : numpy.ndarray
        First unit axis (for a bench: e, rear to front).
    vx, vy : numpy.ndarray
        Second unit axis, perpendicular to the first (for a bench: n, to the left).
    half_u, half_v : numpy.ndarray
        Half extents along the two axes (for a bench: half length, half width).
    """

    cx: np.ndarray
    cy: np.ndarray
    ux: np.ndarray
    uy: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    half_u: np.ndarray
    half_v: np.ndarray


_FRAME_FIELDS = fields(RectangleFrames)


@dataclass(frozen=True)
class SignedDistance:
    """Signed distance of rectangle pairs and the features that realise it.

    Attributes
    ----------
    distance : numpy.ndarray, shape (...)
        Euclidean distance when apart, minus the penetration depth when the
        interiors intersect, 0 when touching.
    corner_of : numpy.ndarray of int, shape (...)
        0: a corner of A against an edge of B; 1: a corner of B against an
        edge of A.
    corner, edge : numpy.ndarray of int, shape (...)
        Index (0..3) of that corner and of that edge, in the input order.
    point_a, point_b : numpy.ndarray, shape (..., 2)
        Witness points on the boundaries of A and B: the closest pair when
        apart (|point_b - point_a| = distance); when overlapping, the deepest
        corner along the best separating axis and the nearest point of the
        facing edge to it.
    """

    distance: np.ndarray
    corner_of: np.ndarray
    corner: np.ndarray
    edge: np.ndarray
    point_a: np.ndarray
    point_b: np.ndarray


# --------------------------------------------------------------------------- #
# benches
# --------------------------------------------------------------------------- #
def _bench_axes(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, ...]:
    """Handles split into front/rear, the unit vector e (rear to front) and the distance."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim < 1 or x.shape[0] < 2:
        raise ValueError(
            f"x and y must have the same shape (n_handles >= 2, ...), got {x.shape} and {y.shape}"
        )
    dx, dy = x[:-1] - x[1:], y[:-1] - y[1:]
    d = np.sqrt(dx * dx + dy * dy)
    if not np.all(d > 0):
        raise ValueError("x, y: the two handles of a bench must not coincide (distance > 0)")
    return x[:-1], y[:-1], x[1:], y[1:], dx / d, dy / d, d


def bench_corners(x: np.ndarray, y: np.ndarray, dragon: BenchShape) -> np.ndarray:
    """Corners of every bench from the handle positions, in the module's convention.

    Parameters
    ----------
    x, y : array_like, shape (n_handles, ...)
        Handle positions (m), handle index first; any trailing shape (e.g.
        ``(n_handles, n_times)``). Bench j spans handles j and j + 1.
    dragon : BenchShape
        Supplies the hole offset and the width (e.g. a Dragon).

    Returns
    -------
    numpy.ndarray, shape (n_handles - 1, ..., 4, 2)
        Corners front-left, front-right, rear-right, rear-left of each bench.

    Raises
    ------
    ValueError
        If the shapes differ, there are fewer than 2 handles, or two handles of
        a bench coincide.
    """
    fx, fy, rx, ry, ex, ey, _ = _bench_axes(x, y)
    h, half = dragon.hole_offset, 0.5 * dragon.width
    nx, ny = -ey, ex
    fx, fy = fx + h * ex, fy + h * ey
    rx, ry = rx - h * ex, ry - h * ey
    corners = [
        (fx + half * nx, fy + half * ny),
        (fx - half * nx, fy - half * ny),
        (rx - half * nx, ry - half * ny),
        (rx + half * nx, ry + half * ny),
    ]
    return np.stack([np.stack(c, axis=-1) for c in corners], axis=-2)


def bench_frames(x: np.ndarray, y: np.ndarray, dragon: BenchShape) -> RectangleFrames:
    """Centre, axes (e, n) and half extents of every bench from the handle positions.

    The same rectangles as :func:`bench_corners` (the holes sit symmetrically,
    so the centre is the midpoint of the two handles), in the form the
    separating-axis test needs, without building corners.

    Parameters
    ----------
    x, y : array_like, shape (n_handles, ...)
        Handle positions (m), handle index first.
    dragon : BenchShape
        Supplies the hole offset and the width (e.g. a Dragon).

    Returns
    -------
    RectangleFrames
        Arrays of shape (n_handles - 1, ...).
    """
    fx, fy, rx, ry, ex, ey, d = _bench_axes(x, y)
    return RectangleFrames(
        cx=0.5 * (fx + rx),
        cy=0.5 * (fy + ry),
        ux=ex,
        uy=ey,
        vx=-ey,
        vy=ex,
        half_u=0.5 * d + dragon.hole_offset,
        half_v=np.full_like(d, 0.5 * dragon.width),
    )


# --------------------------------------------------------------------------- #
# generic rectangles
# --------------------------------------------------------------------------- #
def _check_corners(corners: np.ndarray, name: str) -> np.ndarray:
    c = np.asarray(corners, dtype=float)
    if c.ndim < 2 or c.shape[-2:] != (4, 2):
        raise ValueError(f"{name} must have shape (..., 4, 2), got {c.shape}")
    if not np.all(np.isfinite(c)):
        raise ValueError(f"{name} must contain only finite coordinates")
    return c


def frames_from_corners(corners: np.ndarray) -> RectangleFrames:
    """Centre, axes and half extents of rectangles given by their corners.

    Parameters
    ----------
    corners : array_like, shape (..., 4, 2)
        Corners of rectangles in cyclic order (either orientation, any first
        corner). Degenerate rectangles (a segment or a point) are allowed.

    Returns
    -------
    RectangleFrames
        Arrays of shape (...): the centre, u along ``m_0 - m_2``, v = u turned
        by +90 degrees, and the half extents along u and v.

    Notes
    -----
    With m_i the midpoint of edge i, ``m_0 - m_2`` spans one axis and
    ``m_3 - m_1`` the other; their lengths are the full extents. For a bench
    in the module's convention these are 2 (d/2 + h) e and w n. A zero-length
    axis (degenerate rectangle) is replaced by the perpendicular of the other
    one, or by (1, 0) for a point, so no NaN arises.
    """
    c = np.asarray(corners, dtype=float)
    c0, c1, c2, c3 = (c[..., k, :] for k in range(4))
    along = 0.5 * (c0 + c1 - c2 - c3)  # m_0 - m_2
    across = 0.5 * (c0 + c3 - c1 - c2)  # m_3 - m_1
    la = np.sqrt(along[..., 0] ** 2 + along[..., 1] ** 2)
    lc = np.sqrt(across[..., 0] ** 2 + across[..., 1] ** 2)
    ux, uy = _unit_or(along, la, -across[..., 1], across[..., 0], lc)
    vx, vy = -uy, ux
    centre = 0.25 * (c0 + c1 + c2 + c3)
    return RectangleFrames(
        cx=centre[..., 0],
        cy=centre[..., 1],
        ux=ux,
        uy=uy,
        vx=vx,
        vy=vy,
        half_u=0.5 * la,
        half_v=0.5 * lc,
    )


def _unit_or(vec: np.ndarray, length: np.ndarray, alt_x, alt_y, alt_length):
    """``vec / length``; where ``length`` is 0, the unit of (alt_x, alt_y), else (1, 0)."""
    ok = length > 0
    alt_ok = alt_length > 0
    safe = np.where(ok, length, 1.0)
    alt_safe = np.where(alt_ok, alt_length, 1.0)
    ux = np.where(ok, vec[..., 0] / safe, np.where(alt_ok, alt_x / alt_safe, 1.0))
    uy = np.where(ok, vec[..., 1] / safe, np.where(alt_ok, alt_y / alt_safe, 0.0))
    return ux, uy


def _axis_values(a: RectangleFrames, b: RectangleFrames) -> tuple[np.ndarray, ...]:
    """max(f(n), f(-n)) on the axes u_A, v_A, u_B, v_B, and the projections of c_B - c_A."""
    tx, ty = b.cx - a.cx, b.cy - a.cy
    uu = a.ux * b.ux + a.uy * b.uy  # u_A.u_B
    uv = a.ux * b.vx + a.uy * b.vy  # u_A.v_B
    vu = a.vx * b.ux + a.vy * b.uy  # v_A.u_B
    vv = a.vx * b.vx + a.vy * b.vy  # v_A.v_B
    auu, auv, avu, avv = np.abs(uu), np.abs(uv), np.abs(vu), np.abs(vv)
    p0 = tx * a.ux + ty * a.uy
    p1 = tx * a.vx + ty * a.vy
    p2 = tx * b.ux + ty * b.uy
    p3 = tx * b.vx + ty * b.vy
    s0 = np.abs(p0) - a.half_u - (b.half_u * auu + b.half_v * auv)
    s1 = np.abs(p1) - a.half_v - (b.half_u * avu + b.half_v * avv)
    s2 = np.abs(p2) - b.half_u - (a.half_u * auu + a.half_v * avu)
    s3 = np.abs(p3) - b.half_v - (a.half_u * auv + a.half_v * avv)
    return (s0, s1, s2, s3), (p0, p1, p2, p3)


def separating_axis_gap(a: RectangleFrames, b: RectangleFrames) -> np.ndarray:
    """The separating-axis value s of rectangle pairs (cheap).

    ``s = max f(n)`` over the eight outward edge normals (see the module
    docstring): positive if and only if the rectangles are disjoint, and then a
    lower bound of their distance; otherwise exactly the signed distance (minus
    the penetration depth, 0 when touching).

    Parameters
    ----------
    a, b : RectangleFrames
        Broadcastable arrays.

    Returns
    -------
    numpy.ndarray
        s, of the broadcast shape.
    """
    parts = [np.asarray(getattr(r, f.name), dtype=float) for r in (a, b) for f in _FRAME_FIELDS]
    shape = np.broadcast_shapes(*(p.shape for p in parts))
    size = math.prod(shape)
    if size <= _AXIS_BLOCK:
        return _max_of_four(_axis_values(a, b)[0])
    # blocks along the first axis: the ~30 temporaries stay in cache (element-wise, so the
    # values do not depend on the blocking)
    parts = [np.broadcast_to(p, shape) for p in parts]
    out = np.empty(shape)
    rows = max(1, _AXIS_BLOCK * shape[0] // size)
    n = len(_FRAME_FIELDS)
    for lo in range(0, shape[0], rows):
        block = [p[lo : lo + rows] for p in parts]
        values, _ = _axis_values(RectangleFrames(*block[:n]), RectangleFrames(*block[n:]))
        out[lo : lo + rows] = _max_of_four(values)
    return out


def _max_of_four(values) -> np.ndarray:
    s0, s1, s2, s3 = values
    return np.maximum(np.maximum(s0, s1), np.maximum(s2, s3))


def _subset(frames: RectangleFrames, index: np.ndarray) -> RectangleFrames:
    return RectangleFrames(*(getattr(frames, f.name)[index] for f in fields(frames)))


def _assign(targets, index: np.ndarray, values) -> None:
    for target, value in zip(targets, values, strict=True):
        target[index] = value


def _take(corners: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``corners[..., index[...], :]`` for corners (..., 4, 2) and index (...)."""
    return np.take_along_axis(corners, index[..., None, None], axis=-2)[..., 0, :]


def _closest_on_segment(points: np.ndarray, start: np.ndarray, end: np.ndarray) -> np.ndarray:
    """Closest points of the segments [start, end] to ``points`` (all (..., 2)).

    A zero-length segment gives its start point (no division by zero).
    """
    seg = end - start
    len2 = seg[..., 0] ** 2 + seg[..., 1] ** 2
    t = ((points - start) * seg).sum(axis=-1) / np.maximum(len2, _TINY)
    return start + np.clip(t, 0.0, 1.0)[..., None] * seg


def _facing(edge_rect, corner_rect, dx, dy, value):
    """Witnesses along the direction (dx, dy) from ``edge_rect`` towards ``corner_rect``.

    The facing edge is the one of ``edge_rect`` farthest along the direction;
    the candidates are the two corners of ``corner_rect`` least far along it
    (two, because of parallel edges). Returns, per candidate, the edge and
    corner indices, the corner, the nearest point of the edge, whether the
    corner's foot lies inside the edge, and the margin realised (``value``
    minus how much farther that corner lies than the nearest one). Arrays are
    (N, 2, ...).
    """
    xs, ys = edge_rect[..., 0], edge_rect[..., 1]
    twice_mid = (xs + np.roll(xs, -1, axis=1)) * dx[:, None]
    twice_mid += (ys + np.roll(ys, -1, axis=1)) * dy[:, None]
    edge = np.argmax(twice_mid, axis=1)
    reach = corner_rect[..., 0] * dx[:, None] + corner_rect[..., 1] * dy[:, None]
    corner = np.argpartition(reach, 1, axis=1)[:, :2]
    q = np.take_along_axis(corner_rect, corner[..., None], axis=1)  # (N, 2, 2)
    start = _take(edge_rect, edge)[:, None, :]
    seg = _take(edge_rect, (edge + 1) % 4)[:, None, :] - start
    len2 = seg[..., 0] ** 2 + seg[..., 1] ** 2
    t = ((q - start) * seg).sum(axis=-1) / np.maximum(len2, _TINY)
    inside = (len2 > 0.0) & (t >= 0.0) & (t <= 1.0)
    foot = start + np.clip(t, 0.0, 1.0)[..., None] * seg
    farther = np.take_along_axis(reach, corner, axis=1) - reach.min(axis=1)[:, None]
    return np.repeat(edge[:, None], 2, axis=1), corner, q, foot, inside, value[:, None] - farther


def _face_witness(a, b, fa, fb, values, proj):
    """Corner/edge features and points of the best separating axis (touching, overlap).

    The best axis of A and the best axis of B are both tried, each with two
    candidate corners; among the candidates that realise the separating-axis
    value s (to rounding), one whose corner projects inside the facing edge is
    preferred (for touching benches, then the corner lies on that edge).
    Returns ``corner_of, corner, edge, point_a, point_b``, arrays over N.
    """
    s0, s1, s2, s3 = values
    use_v_a, use_v_b = s1 > s0, s3 > s2
    axes = []
    for use_v, frame, pa, pb, value, sign in (
        (use_v_a, fa, proj[0], proj[1], np.maximum(s0, s1), 1.0),  # edge of A, corner of B
        (use_v_b, fb, proj[2], proj[3], np.maximum(s2, s3), -1.0),  # edge of B, corner of A
    ):
        side = sign * np.where(np.where(use_v, pb, pa) >= 0.0, 1.0, -1.0)
        dx = side * np.where(use_v, frame.vx, frame.ux)
        dy = side * np.where(use_v, frame.vy, frame.uy)
        axes.append((dx, dy, value))
    cands = [_facing(a, b, *axes[0]), _facing(b, a, *axes[1])]
    edge, corner, q, foot, inside, realised = (
        np.concatenate([c[k] for c in cands], axis=1) for k in range(6)
    )  # (N, 4): corners of B (2), then corners of A (2)
    best = np.maximum(axes[0][2], axes[1][2])
    scale = 1.0 + np.max(np.abs(a), axis=(1, 2)) + np.max(np.abs(b), axis=(1, 2))
    ok = realised >= (best - 1e-12 * scale)[:, None]
    k = np.argmax(2 * ok + (ok & inside), axis=1)[:, None]
    rows = np.arange(a.shape[0])[:, None]
    of_b = k[:, 0] < 2  # a corner of B against an edge of A
    q, foot = q[rows, k][:, 0], foot[rows, k][:, 0]
    point_a = np.where(of_b[:, None], foot, q)
    point_b = np.where(of_b[:, None], q, foot)
    pick = np.take_along_axis
    return (
        of_b.astype(int),
        pick(corner, k, axis=1)[:, 0],
        pick(edge, k, axis=1)[:, 0],
        point_a,
        point_b,
    )


def _vertex_segment(a: np.ndarray, b: np.ndarray):
    """Smallest of the 32 vertex-to-segment distances of rectangle pairs (N, 4, 2).

    Returns the distance and the features and points realising it.
    """
    n = a.shape[0]
    d2 = np.empty((n, 2, 4, 4))  # (pair, corner_of, corner, edge)
    for lo in range(0, n, _BLOCK):  # blocks: the (block, 4, 4) temporaries stay in cache
        part = slice(lo, lo + _BLOCK)
        for k, (corners, edges) in enumerate(((a[part], b[part]), (b[part], a[part]))):
            sx, sy = edges[:, None, :, 0], edges[:, None, :, 1]
            ex = np.roll(edges[..., 0], -1, axis=1)[:, None, :] - sx
            ey = np.roll(edges[..., 1], -1, axis=1)[:, None, :] - sy
            rx, ry = corners[:, :, None, 0] - sx, corners[:, :, None, 1] - sy
            t = np.clip((rx * ex + ry * ey) / np.maximum(ex * ex + ey * ey, _TINY), 0.0, 1.0)
            d2[part, k] = (rx - t * ex) ** 2 + (ry - t * ey) ** 2
    best = np.argmin(d2.reshape(n, 32), axis=1)
    corner_of, rest = np.divmod(best, 16)
    corner, edge = np.divmod(rest, 4)
    rows = np.arange(n)
    mine = (corner_of == 0)[:, None]
    own = np.where(mine, a[rows, corner], b[rows, corner])
    other = np.where(mine[..., None], b, a)
    foot = _closest_on_segment(own, other[rows, edge], other[rows, (edge + 1) % 4])
    distance = np.sqrt(d2.reshape(n, 32)[rows, best])
    return distance, corner_of, corner, edge, np.where(mine, own, foot), np.where(mine, foot, own)


def signed_distance(a: np.ndarray, b: np.ndarray) -> SignedDistance:
    """Exact signed distance of pairs of filled rectangles, vectorised.

    Parameters
    ----------
    a, b : array_like, shape (..., 4, 2)
        Corners of rectangles in cyclic order (the bench convention, or any
        cyclic order), broadcastable against each other. Degenerate rectangles
        (zero length or width) are allowed.

    Returns
    -------
    SignedDistance
        ``distance`` = max over unit n of [min_{q in B} n.q - max_{p in A} n.p]:
        the Euclidean distance when apart, minus the penetration depth when the
        interiors intersect, 0 when touching; with the witness features.

    Raises
    ------
    ValueError
        If the shapes are not (..., 4, 2) or a coordinate is not finite.

    Notes
    -----
    The separating-axis value decides overlap and is the answer then (the
    witness is the deepest corner along the best axis); for separated pairs
    the answer is the smallest of the 32 vertex-to-segment distances (see the
    module docstring).
    """
    a = _check_corners(a, "a")
    b = _check_corners(b, "b")
    a, b = np.broadcast_arrays(a, b)
    lead = a.shape[:-2]
    a, b = a.reshape(-1, 4, 2), b.reshape(-1, 4, 2)
    fa, fb = frames_from_corners(a), frames_from_corners(b)
    values, proj = _axis_values(fa, fb)
    distance = np.maximum(np.maximum(values[0], values[1]), np.maximum(values[2], values[3]))
    n = distance.size
    corner_of, corner, edge = (np.zeros(n, dtype=int) for _ in range(3))
    point_a, point_b = np.zeros((n, 2)), np.zeros((n, 2))
    apart = np.flatnonzero(distance > 0.0)
    meet = np.flatnonzero(~(distance > 0.0))
    features = (corner_of, corner, edge, point_a, point_b)
    if apart.size:
        distance[apart], *found = _vertex_segment(a[apart], b[apart])
        _assign(features, apart, found)
    if meet.size:
        found = _face_witness(
            a[meet],
            b[meet],
            _subset(fa, meet),
            _subset(fb, meet),
            [v[meet] for v in values],
            [p[meet] for p in proj],
        )
        _assign(features, meet, found)
    return SignedDistance(
        distance.reshape(lead),
        corner_of.reshape(lead),
        corner.reshape(lead),
        edge.reshape(lead),
        point_a.reshape(lead + (2,)),
        point_b.reshape(lead + (2,)),
    )
