"""Concept diagrams for the teaching pages, computed from the project's own geometry.

``python -m experiments.concept_diagrams [--out DIR]`` (default ``docs/figures``)
draws five figures. Nothing in them is placed by hand: every corner, arc,
centre and angle comes from the code the solvers use, so a diagram cannot
drift from the model it explains.

* ``concept_bench.png``: one body bench of the contest dragon with its holes,
  handles, link length and the corner/edge numbering of
  ``solvers.independent.rectangles`` and ``formulation.benches``.
* ``concept_sag.png``: a bench whose handles lie on a circle: the chord, the
  sag of the arc and the bench's overhang off the curve.
* ``concept_separating_line.png``: two benches at contact, the separating line
  (phi, c) of ``formulation.benches.separation`` and its active rows.
* ``concept_s_curve.png``: the S-curve construction of Task 4
  (``formulation.turnaround.s_curve``).
* ``concept_straddle.png``: the head bench straddling the entry joint in a
  solved motion, with the two angles of the rigid-bench rule.

The numbers behind each figure come from a small public helper (``bench_layout``,
``chord_sag``, ``contact_example``, ``straddle_example``, ...) so that the tests
can check them against independent facts.
"""

from __future__ import annotations

import argparse
import functools
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np
from matplotlib.patches import Arc as ArcPatch
from matplotlib.patches import Circle, FancyArrowPatch, Polygon

from experiments.figures import plt, save_figure
from formulation.benches import CORNER_NAMES as MODEL_CORNER_NAMES
from formulation.benches import EDGE_NAMES as MODEL_EDGE_NAMES
from formulation.benches import separation
from formulation.dragon import CONTEST_DRAGON, Dragon
from formulation.turnaround import Arc, TurnaroundGeometry, TurnaroundPath, s_curve
from solvers.independent.rectangles import CORNER_NAMES, EDGE_NAMES, bench_corners
from solvers.numerics.path_eval import PathEvaluator

__all__ = [
    "FIGURES",
    "BenchLayout",
    "ContactExample",
    "Straddle",
    "bench_layout",
    "chord_sag",
    "contact_example",
    "draw_all",
    "draw_bench",
    "draw_s_curve",
    "draw_sag",
    "draw_separating_line",
    "draw_straddle",
    "end_offset",
    "entry_frame",
    "main",
    "straddle_example",
]

DEFAULT_OUT = Path(__file__).resolve().parent.parent / "docs" / "figures"
"""Where the figures go by default: the docs' figure folder."""
FIGURES = (
    "concept_bench.png",
    "concept_sag.png",
    "concept_separating_line.png",
    "concept_s_curve.png",
    "concept_straddle.png",
)
"""The file names :func:`draw_all` writes, in order."""
CONTEST_PITCH, CONTEST_RADIUS, CONTEST_RATIO = 1.7, 4.5, 2.0
"""Task 4's in-spiral pitch (m), disc radius (m) and arc ratio r1 / r2."""
STRADDLE_TIME = 1.5
"""Moment (s, t = 0: the head at the entry) of the straddle figure: the head's
front handle is 1.5 m along arc 1, its rear handle 1.44 m back on the in-spiral."""

if MODEL_CORNER_NAMES != CORNER_NAMES or MODEL_EDGE_NAMES != EDGE_NAMES:  # pragma: no cover
    raise ImportError("the model's and the independent check's corner/edge names differ")

ACTIVE = "tab:red"
INACTIVE = "0.45"
BENCH_FACE = "#f3d9a4"
BENCH_EDGE = "#8a5a14"
_WIDTH, _HEIGHT = 7.0, 5.0


# --------------------------------------------------------------------------- #
# small drawing helpers
# --------------------------------------------------------------------------- #
def _arrow(ax: plt.Axes, start, end, color="black", lw=1.4, style="-|>", **kw) -> None:
    """A straight arrow from ``start`` to ``end`` in data coordinates."""
    ax.add_patch(
        FancyArrowPatch(
            tuple(start), tuple(end), arrowstyle=style, mutation_scale=12, color=color, lw=lw, **kw
        )
    )


def _dimension(ax: plt.Axes, start, end, text: str, offset=(0.0, 0.0), fontsize=9) -> None:
    """A two-headed dimension line from ``start`` to ``end``, its text at the middle."""
    _arrow(ax, start, end, style="<|-|>", lw=0.9, shrinkA=0, shrinkB=0)
    middle = 0.5 * (np.asarray(start, float) + np.asarray(end, float)) + np.asarray(offset)
    ax.text(*middle, text, ha="center", va="center", fontsize=fontsize, backgroundcolor="white")


def _angle_arc(ax: plt.Axes, centre, radius, start_deg, end_deg, color, lw=1.3) -> None:
    """The arc of an angle at ``centre`` from ``start_deg`` counter-clockwise to ``end_deg``."""
    ax.add_patch(
        ArcPatch(
            tuple(centre),
            2 * radius,
            2 * radius,
            theta1=start_deg,
            theta2=end_deg,
            color=color,
            lw=lw,
        )
    )


def _bench(ax: plt.Axes, corners: np.ndarray, **style) -> None:
    """One bench rectangle from its four corners (4, 2)."""
    kw = {"fc": BENCH_FACE, "ec": BENCH_EDGE, "lw": 1.4, "alpha": 0.9, **style}
    ax.add_patch(Polygon(corners, closed=True, **kw))


def _finish(ax: plt.Axes, title: str) -> None:
    """Equal aspect, metre labels, a light grid and the title."""
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, color="0.92", lw=0.6)
    ax.set_axisbelow(True)
    ax.set_title(title, fontsize=11)


def _direction_deg(v) -> float:
    return math.degrees(math.atan2(v[1], v[0]))


def _ccw_span(a_deg: float, b_deg: float) -> tuple[float, float]:
    """The two directions ordered so that the smaller angle between them runs counter-clockwise."""
    if (b_deg - a_deg) % 360.0 <= 180.0:
        return a_deg, a_deg + (b_deg - a_deg) % 360.0
    return b_deg, b_deg + (a_deg - b_deg) % 360.0


# --------------------------------------------------------------------------- #
# 1. one bench
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class BenchLayout:
    """A body bench lying along +x, front to the right, in the model's convention.

    Attributes
    ----------
    front, rear
        Handle (hole centre) positions (m): bench j's handles j and j + 1.
    corners
        Corners 0..3 (front-left, front-right, rear-right, rear-left), shape (4, 2).
    link
        Distance between the two handles (m), ``dragon.link_lengths[1]``.
    length, width, hole_offset, hole_diameter
        The bench's length, width, hole offset and hole diameter (m).
    """

    front: np.ndarray
    rear: np.ndarray
    corners: np.ndarray
    link: float
    length: float
    width: float
    hole_offset: float
    hole_diameter: float


def bench_layout(dragon: Dragon = CONTEST_DRAGON, hole_diameter: float = 0.055) -> BenchLayout:
    """A body bench of ``dragon`` centred at the origin, pointing along +x.

    The corners come from ``solvers.independent.rectangles.bench_corners``, the
    same numbering as ``formulation.benches.bench_corners``, so the labels of
    the figure are the code's. ``hole_diameter`` is the contest's 5.5 cm
    (:class:`~formulation.dragon.Dragon` does not carry it: the model needs
    only the hole centres).
    """
    link = float(dragon.link_lengths[1])
    front, rear = np.array([link / 2, 0.0]), np.array([-link / 2, 0.0])
    corners = bench_corners(np.array([front[0], rear[0]]), np.array([front[1], rear[1]]), dragon)
    return BenchLayout(
        front=front,
        rear=rear,
        corners=corners[0],
        link=link,
        length=float(dragon.bench_lengths[1]),
        width=dragon.width,
        hole_offset=dragon.hole_offset,
        hole_diameter=hole_diameter,
    )


def draw_bench(path: Path, dragon: Dragon = CONTEST_DRAGON) -> Path:
    """``concept_bench.png``: holes, handles, link length, corner and edge numbering."""
    b = bench_layout(dragon)
    h, half, end = b.hole_offset, b.width / 2, b.length / 2
    fig, ax = plt.subplots(figsize=(_WIDTH, 3.9))
    zoom = ax.inset_axes([1.3, 0.3, 0.5, 0.5], transform=ax.transData)
    for axis in (ax, zoom):
        _bench(axis, b.corners)
        for p in (b.front, b.rear):
            axis.add_patch(Circle(tuple(p), b.hole_diameter / 2, fc="white", ec="black", lw=1.0))
            axis.plot(*p, "o", color="tab:blue", ms=3.5, zorder=5)
    r = b.hole_diameter / 2
    zoom.set_xlim(b.front[0] - 2.2 * r, b.front[0] + 2.2 * r)
    zoom.set_ylim(-2.2 * r, 2.2 * r)
    zoom.set_aspect("equal")
    zoom.set_xticks([])
    zoom.set_yticks([])
    _dimension(zoom, b.front + [-r, -1.4 * r], b.front + [r, -1.4 * r], "", fontsize=7)
    zoom.set_title(f"hole \u00d8 {100 * b.hole_diameter:.1f} cm", fontsize=8, pad=2)
    ax.indicate_inset_zoom(zoom, edgecolor="0.4")
    for p, name in (
        (b.front, "front handle $p_j$\n(hole centre)"),
        (b.rear, "rear handle $p_{j+1}$\n(hole centre)"),
    ):
        ax.annotate(
            name,
            p,
            xytext=(p[0] - 0.15, 0.45),
            ha="center",
            fontsize=9,
            color="tab:blue",
            arrowprops={"arrowstyle": "->", "color": "tab:blue", "lw": 0.9},
        )
    # numbering: corners outside, above and below the ends; edges beside and inside
    for k in range(4):
        x, y = b.corners[k]
        right, top = x > 0, y > 0
        ax.plot(x, y, "s", color="tab:purple", ms=5, zorder=5)
        ax.text(
            x + (0.02 if right else -0.02),
            y + (0.04 if top else -0.04),
            f"corner {k}: {CORNER_NAMES[k]}",
            ha="left" if right else "right",
            va="bottom" if top else "top",
            fontsize=8,
            color="tab:purple",
        )
        mid = 0.5 * (b.corners[k] + b.corners[(k + 1) % 4])
        name = f"edge {k}\n{EDGE_NAMES[k]}" if k in (0, 2) else f"edge {k}: {EDGE_NAMES[k]}"
        if k in (0, 2):  # the ends: beside the bench
            ax.text(
                mid[0] + (0.04 if k == 0 else -0.04),
                0.0,
                name,
                ha="left" if k == 0 else "right",
                va="center",
                fontsize=8,
                color="tab:green",
            )
        else:  # the sides: inside, along the edge
            ax.text(
                -0.42, 0.55 * mid[1], name, ha="center", va="center", fontsize=8, color="tab:green"
            )
    # frame of the bench: e rear -> front, n = e turned left
    origin = np.array([0.18, -0.02])
    _arrow(ax, origin, origin + [0.32, 0.0], color="tab:red", shrinkA=0, shrinkB=0)
    _arrow(ax, origin, origin + [0.0, 0.14], color="tab:red", shrinkA=0, shrinkB=0)
    ax.text(*(origin + [0.34, 0.0]), "$e$", color="tab:red", va="center", fontsize=10)
    ax.text(*(origin + [0.02, 0.12]), "$n$", color="tab:red", va="center", fontsize=10)
    # dimensions
    _dimension(ax, b.rear + [0, -0.34], b.front + [0, -0.34], f"link d = {b.link:.2f} m")
    for lo, hi in ((b.front[0], end), (-end, b.rear[0])):
        _dimension(ax, (lo, -0.34), (hi, -0.34), "")
        ax.text(0.5 * (lo + hi), -0.42, f"h = {h:.3f} m", ha="center", va="top", fontsize=8)
    _dimension(ax, (-end, -0.62), (end, -0.62), f"length {b.length:.2f} m")
    _dimension(ax, (-end - 0.45, -half), (-end - 0.45, half), "")
    ax.text(-end - 0.48, 0.0, f"width\n{b.width:.2f} m", ha="right", va="center", fontsize=8)
    for x in (-end, b.rear[0], b.front[0], end):
        ax.plot([x, x], [-0.66, -0.02 if abs(x) < end else -half], color="0.6", lw=0.5, ls=":")
    for y in (half, -half):
        ax.plot([-end - 0.5, -end], [y, y], color="0.6", lw=0.5, ls=":")
    _arrow(ax, (-0.25, 0.62), (0.25, 0.62), color="0.3", lw=1.0)
    ax.text(0.0, 0.66, "towards the head", ha="center", va="bottom", fontsize=8, color="0.3")
    ax.set_xlim(-1.9, 1.9)
    ax.set_ylim(-0.75, 0.9)
    _finish(ax, "One body bench of the contest dragon (bench j spans handles j and j+1)")
    fig.tight_layout()
    return save_figure(fig, path)


# --------------------------------------------------------------------------- #
# 2. sag and overhang
# --------------------------------------------------------------------------- #
def chord_sag(radius: float, chord: float) -> float:
    """Largest distance (m) between a circle's arc and its chord of length ``chord``.

    ``r - sqrt(r^2 - d^2/4)`` (the chord's midpoint is ``sqrt(r^2 - d^2/4)``
    from the centre); about ``d^2 / (8 r)`` when ``d << r``. It is why a
    bench cuts inside a curved path between its handles.

    Raises
    ------
    ValueError
        If the chord is longer than the diameter.
    """
    if not 0.0 < chord <= 2.0 * radius:
        raise ValueError(f"chord must be in (0, 2 radius] = (0, {2 * radius}] m, got {chord!r}")
    return radius - math.sqrt(radius**2 - chord**2 / 4)


def end_offset(radius: float, chord: float, hole_offset: float) -> float:
    """How far (m) a bench's end, ``hole_offset`` beyond its handle, lies outside the circle.

    The bench's end point on its centre line is ``sqrt(r^2 - d^2/4)`` from the
    centre across and ``d/2 + h`` along, so its distance from the centre is
    ``sqrt(r^2 + h (d + h))``: the overhang leaves the curve by that minus r,
    about ``h (d + h) / (2 r)``.
    """
    chord_sag(radius, chord)  # the same range check
    return math.sqrt(radius**2 + hole_offset * (chord + hole_offset)) - radius


def draw_sag(path: Path, dragon: Dragon = CONTEST_DRAGON) -> Path:
    """``concept_sag.png``: a body bench on the contest's second arc (radius r2), to scale.

    The second arc is drawn because its sag is large enough to see; the
    numbers of the first arc, where the approximations are closer, are listed
    beside it.
    """
    geometry = s_curve(CONTEST_PITCH, CONTEST_RADIUS, CONTEST_RATIO)
    r, d, h = geometry.arc2.radius, float(dragon.link_lengths[1]), dragon.hole_offset
    sag, off = chord_sag(r, d), end_offset(r, d, h)
    apothem = r - sag
    front, rear = np.array([-d / 2, apothem]), np.array([d / 2, apothem])
    corners = bench_corners(np.array([front[0], rear[0]]), np.array([front[1], rear[1]]), dragon)[0]
    fig = plt.figure(figsize=(_WIDTH, 5.6))
    ax = fig.add_axes((0.1, 0.3, 0.88, 0.63))
    angles = np.linspace(0.0, 2 * np.pi, 721)
    ax.plot(
        r * np.cos(angles),
        r * np.sin(angles),
        color="tab:blue",
        lw=1.6,
        label=f"path: circle of radius r = {r:.3f} m",
    )
    _bench(ax, corners, alpha=0.55)
    ax.plot(*np.array([front, rear]).T, "-", color="black", lw=1.4, label="chord between handles")
    ax.plot(*np.array([front, rear]).T, "o", color="black", ms=5, zorder=6)
    ax.plot(0, 0, "+", color="black", ms=9)
    ax.text(0.05, -0.04, "centre", fontsize=8, ha="left", va="top")
    for p in (front, rear):
        ax.plot([0, p[0]], [0, p[1]], color="0.5", lw=0.8, ls="--")
    ax.text(-0.5, 0.55, "r", fontsize=10, ha="right", va="center", color="0.3")
    ax.plot([0, 0], [0, r], color="0.5", lw=0.8, ls="--")
    ax.text(0.04, 0.5 * apothem, "$\\sqrt{r^2 - d^2/4}$", fontsize=9, color="0.3")
    _dimension(ax, (0.0, apothem), (0.0, r), "")
    ax.annotate(
        f"sag s = {100 * sag:.1f} cm",
        (0.0, apothem + sag / 2),
        xytext=(0.3, r + 0.25),
        fontsize=9,
        arrowprops={"arrowstyle": "->", "lw": 0.8},
    )
    _dimension(ax, (-d / 2, apothem - 0.28), (d / 2, apothem - 0.28), f"d = {d:.2f} m")
    # the overhang at both ends, and how far its end leaves the circle (radially)
    off_curve = []
    for sign in (-1.0, 1.0):
        handle = np.array([sign * d / 2, apothem])
        tip = np.array([sign * (d / 2 + h), apothem])
        ax.plot(*np.array([handle, tip]).T, color="tab:red", lw=2.6, solid_capstyle="butt")
        off_curve.append(np.array([tip / np.linalg.norm(tip) * r, tip]))
        ax.plot(*off_curve[-1].T, color="tab:purple", lw=2.0)
    ax.annotate(
        f"overhang: h = {h:.3f} m\nbeyond each handle",
        (d / 2 + h / 2, apothem),
        xytext=(0.95, 1.85),
        fontsize=8,
        color="tab:red",
        arrowprops={"arrowstyle": "->", "color": "tab:red", "lw": 0.8},
    )
    ax.annotate(
        f"the bench's end is\n{100 * off:.1f} cm off the curve",
        off_curve[0].mean(axis=0),
        xytext=(-1.8, 1.85),
        fontsize=8,
        color="tab:purple",
        arrowprops={"arrowstyle": "->", "color": "tab:purple", "lw": 0.8},
    )
    ax.legend(loc="lower left", fontsize=8)
    ax.set_xlim(-1.85, 1.85)
    ax.set_ylim(-0.3, 2.2)
    _finish(ax, "Sag and overhang: a bench is a chord of the curve its handles lie on")
    fig.text(
        0.03,
        0.19,
        f"d = {d:.2f} m (body link), h = {h:.3f} m (hole offset)\n"
        "sag:  $s = r - \\sqrt{r^2 - d^2/4} \\approx d^2/(8r)$\n"
        "end off the curve:  $\\sqrt{r^2 + h(d+h)} - r \\approx h(d+h)/(2r)$",
        fontsize=9,
        va="top",
    )
    for x, arc, name in ((0.58, geometry.arc2, "arc 2 (drawn)"), (0.79, geometry.arc1, "arc 1")):
        rr = arc.radius
        fig.text(
            x,
            0.19,
            f"{name}\nr = {rr:.4f} m\n"
            f"s = {chord_sag(rr, d):.4f} m\n  \u2248 {d**2 / (8 * rr):.4f} m\n"
            f"end off {end_offset(rr, d, h):.4f} m\n  \u2248 {h * (d + h) / (2 * rr):.4f} m",
            fontsize=8.5,
            va="top",
            family="monospace",
        )
    return save_figure(fig, path)


# --------------------------------------------------------------------------- #
# 3. the separating line at contact
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class ContactExample:
    """Two benches at contact and the line that separates them.

    Attributes
    ----------
    corners_a, corners_b
        Corners (4, 2) of bench A and bench B, the model's numbering.
    phi, c
        The line n.z = c with n = (cos phi, sin phi), pointing from A to B.
    rows
        The 8 rows of ``formulation.benches.separation`` (delta = 0): rows 0-3
        ``n.a_k - c`` for A's corners, rows 4-7 ``c - n.b_k`` for B's; all <= 0.
    touching_corner
        The corner of B that touches A's edge (its row is 4 + this).
    touched_edge
        The edge of A it touches (its end corners' rows are active too).
    """

    corners_a: np.ndarray
    corners_b: np.ndarray
    phi: float
    c: float
    rows: np.ndarray
    touching_corner: int
    touched_edge: int

    @property
    def active(self) -> np.ndarray:
        """Which of the 8 rows are active (zero to rounding): the corners on the line."""
        return np.abs(self.rows) <= 1e-12


def _tidy(value: float) -> float:
    """``value`` with rounding noise (and minus zero) shown as 0."""
    return value if abs(value) > 1e-12 else 0.0


def _rotate(points: np.ndarray, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return points @ np.array([[c, s], [-s, c]])


def contact_example(
    dragon: Dragon = CONTEST_DRAGON,
    tilt_deg: float = 15.0,
    relative_deg: float = 30.0,
    contact_along: float = -0.45,
    shift: tuple[float, float] = (1.65, 1.3),
) -> ContactExample:
    """Two body benches, B's corner on A's left side (edge 3), and their separating line.

    A lies along ``tilt_deg``; B is turned ``relative_deg`` against it, and
    moved so that its corner nearest to A touches A's left side
    ``contact_along`` metres ahead of A's centre. The only separating line at
    such a contact is the edge's own line, so phi = tilt + 90 degrees (n is
    A's left normal, pointing towards B) and c is the edge's offset; the rows
    come from the model's ``separation``.
    """
    d = float(dragon.link_lengths[1])
    a = bench_corners(np.array([d / 2, -d / 2]), np.zeros(2), dragon)[0]
    turn = math.radians(relative_deg)
    e = np.array([math.cos(turn), math.sin(turn)])
    b = bench_corners(
        np.array([d / 2 * e[0], -d / 2 * e[0]]), np.array([d / 2, -d / 2]) * e[1], dragon
    )[0]
    k = int(np.argmin(b[:, 1]))  # B's lowest corner touches A's left side y = w/2
    b = b + (np.array([contact_along, dragon.width / 2]) - b[k])
    tilt = math.radians(tilt_deg)
    a, b = _rotate(a, tilt) + shift, _rotate(b, tilt) + shift
    phi = tilt + math.pi / 2
    n = np.array([math.cos(phi), math.sin(phi)])
    c = float(n @ a[3])  # edge 3 (left side) runs from corner 3 to corner 0
    rows = separation([tuple(p) for p in a], [tuple(p) for p in b], phi, c)
    return ContactExample(a, b, phi, c, np.asarray(ca.DM(rows)).ravel(), k, 3)


def draw_separating_line(path: Path, dragon: Dragon = CONTEST_DRAGON) -> Path:
    """``concept_separating_line.png``: the line (phi, c), both benches, the active rows."""
    ex = contact_example(dragon)
    n = np.array([math.cos(ex.phi), math.sin(ex.phi)])
    along = np.array([n[1], -n[0]])  # n turned clockwise: along the line, A's forward sense
    foot = ex.c * n
    fig = plt.figure(figsize=(_WIDTH, _HEIGHT))
    ax = fig.add_axes((0.08, 0.1, 0.6, 0.8))
    _bench(ax, ex.corners_a, fc="#cfe3f5", ec="tab:blue")
    _bench(ax, ex.corners_b, fc="#f8dcc4", ec="tab:orange")
    points = np.vstack([ex.corners_a, ex.corners_b, [[0.0, 0.0]]])
    span = points @ along
    s = np.array([span.min() - 0.3, span.max() + 0.3]) - foot @ along
    ax.plot(
        *(foot + s[:, None] * along).T,
        color="black",
        lw=1.2,
        label=r"separating line $n\cdot z = c$",
    )
    for corners, name, colour in (
        (ex.corners_a, "A", "tab:blue"),
        (ex.corners_b, "B", "tab:orange"),
    ):
        ax.text(*corners.mean(axis=0), name, fontsize=14, color=colour, ha="center", va="center")
    # origin, phi and c
    ax.plot(0, 0, "ko", ms=4)
    ax.text(0.03, -0.04, "O", ha="left", va="top", fontsize=10)
    ax.plot([0, 0.5], [0, 0], color="0.4", lw=0.8)
    _angle_arc(ax, (0, 0), 0.22, 0.0, math.degrees(ex.phi), "tab:green")
    mid = 0.5 * ex.phi
    ax.text(
        0.3 * math.cos(mid),
        0.3 * math.sin(mid),
        r"$\varphi$",
        color="tab:green",
        fontsize=12,
        ha="center",
        va="center",
    )
    ax.plot(*np.array([[0.0, 0.0], foot]).T, color="tab:green", lw=1.0, ls="--")
    ax.text(
        *(0.55 * foot - 0.05 * along),
        f"c = {ex.c:.3f} m",
        color="tab:green",
        fontsize=9,
        rotation=math.degrees(ex.phi) - 180 * (n[0] < 0),
        ha="center",
        va="center",
        rotation_mode="anchor",
        backgroundcolor="white",
    )
    corner = np.array([foot + 0.07 * along, foot + 0.07 * along - 0.07 * n, foot - 0.07 * n])
    ax.plot(*corner.T, color="tab:green", lw=0.8)  # the right angle at the foot
    _arrow(ax, foot, foot + 0.45 * n, color="tab:red", shrinkA=0, shrinkB=0)
    ax.text(
        *(foot + 0.4 * n + 0.08 * along),
        r"$n = (\cos\varphi, \sin\varphi)$",
        color="tab:red",
        fontsize=9,
        ha="left",
        va="center",
    )
    # corners and their rows
    for corners, first in ((ex.corners_a, 0), (ex.corners_b, 4)):
        centre = corners.mean(axis=0)
        for k, p in enumerate(corners):
            row = first + k
            on = bool(ex.active[row])
            colour = ACTIVE if on else INACTIVE
            ax.plot(*p, "o", color=colour, ms=7 if on else 4, zorder=6)
            u = (corners[0] + corners[1] - corners[2] - corners[3]) / 2  # rear -> front
            v = (corners[0] + corners[3] - corners[1] - corners[2]) / 2  # right -> left
            rel = p - centre
            away = 0.12 * np.sign(rel @ u) * u / np.linalg.norm(u)
            away = away + 0.09 * np.sign(rel @ v) * v / np.linalg.norm(v)
            ax.text(
                *(p + away),
                f"row {row}",
                color=colour,
                fontsize=8,
                ha="center",
                va="center",
                fontweight="bold" if on else "normal",
            )
    shown = np.vstack([points, foot + 0.75 * n])
    lo, hi = shown.min(axis=0) - 0.3, shown.max(axis=0) + 0.3
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.legend(loc="lower right", fontsize=8)
    _finish(ax, "Two benches at contact and their separating line")
    rows = "\n".join(
        f"{i}  {'A' if i < 4 else 'B'} {CORNER_NAMES[i % 4]:<12} {_tidy(v):+.3f}"
        + (" *" if ex.active[i] else "")
        for i, v in enumerate(ex.rows)
    )
    fig.text(
        0.7,
        0.88,
        "separation() rows, \u03b4 = 0:\n"
        r"$n\cdot a_k - c \leq 0$  (rows 0-3, A)"
        "\n"
        r"$c - n\cdot b_k \leq 0$  (rows 4-7, B)",
        fontsize=8.5,
        va="top",
    )
    fig.text(
        0.7, 0.7, "row  corner       value (m)\n" + rows, fontsize=8, va="top", family="monospace"
    )
    fig.text(
        0.7,
        0.4,
        f"* active (= 0): the corners on\nthe line, drawn in red.\n\n"
        f"B's corner {ex.touching_corner} ({CORNER_NAMES[ex.touching_corner]})\n"
        f"touches A's edge {ex.touched_edge} ({EDGE_NAMES[ex.touched_edge]}).\n"
        "The only separating line is\nthat edge's own line, so its two\n"
        "end corners and the touching\ncorner give 3 active rows.\n\n"
        f"\u03c6 = {math.degrees(ex.phi):.1f}\u00b0, c = {ex.c:.3f} m",
        fontsize=8.5,
        va="top",
    )
    return save_figure(fig, path)


# --------------------------------------------------------------------------- #
# 4. the S-curve
# --------------------------------------------------------------------------- #
def entry_frame(geometry: TurnaroundGeometry) -> tuple[np.ndarray, np.ndarray]:
    """The direction of motion T and the right-hand normal n at the entry P (module docstring).

    ``T = -(e_r + theta_E e_t) / w`` and ``n = (e_t - theta_E e_r) / w``, as in
    ``formulation.turnaround``; n is T turned clockwise by 90 degrees.
    """
    theta = geometry.entry_theta
    e_r = np.array([math.cos(theta), math.sin(theta)])
    e_t = np.array([-math.sin(theta), math.cos(theta)])
    w = math.hypot(1.0, theta)
    return -(e_r + theta * e_t) / w, (e_t - theta * e_r) / w


def _arc_points(arc, n: int = 200) -> np.ndarray:
    return np.array([arc.point(f) for f in np.linspace(0.0, 1.0, n)])


def draw_s_curve(path: Path, geometry: TurnaroundGeometry | None = None) -> Path:
    """``concept_s_curve.png``: disc, spirals, P with T and n, C1, C2, alpha, J on the chord."""
    g = geometry or s_curve(CONTEST_PITCH, CONTEST_RADIUS, CONTEST_RATIO)
    P, X, J = (np.array(v) for v in (g.entry, g.exit, g.tangent_point))
    C1, C2 = np.array(g.arc1.centre), np.array(g.arc2.centre)
    T, n = entry_frame(g)
    D = X - P
    alpha = math.atan(g.entry_theta)
    fig = plt.figure(figsize=(_WIDTH, 5.2))
    ax = fig.add_axes((0.08, 0.09, 0.56, 0.84))
    t = np.linspace(0, 2 * np.pi, 400)
    ax.fill(g.radius * np.cos(t), g.radius * np.sin(t), color="0.95", zorder=0)
    ax.plot(
        g.radius * np.cos(t),
        g.radius * np.sin(t),
        color="0.5",
        lw=0.8,
        ls="--",
        label=f"turnaround disc, R = {g.radius:g} m",
    )
    theta = np.linspace(g.entry_theta, g.entry_theta + 1.5 * np.pi, 400)
    spiral = g.b * theta * np.array([np.cos(theta), np.sin(theta)])
    ax.plot(*spiral, color="tab:blue", lw=1.4, label="in-spiral (clockwise, inwards)")
    ax.plot(*(-spiral), color="tab:green", lw=1.4, label="out-spiral (counter-clockwise)")
    a1, a2 = _arc_points(g.arc1), _arc_points(g.arc2)
    ax.plot(
        *a1.T, color="tab:red", lw=2.2, label=f"arc 1, $r_1$ = {g.arc1.radius:.3f} m, clockwise"
    )
    ax.plot(
        *a2.T, color="tab:purple", lw=2.2, label=f"arc 2, $r_2$ = {g.arc2.radius:.3f} m, counter-c."
    )
    # centres and radii
    for C, ends, name, colour in (
        (C1, (P, J), "$C_1$", "tab:red"),
        (C2, (J, X), "$C_2$", "tab:purple"),
    ):
        ax.plot(*C, "x", color=colour, ms=8, mew=2)
        for q in ends:
            ax.plot(*np.array([C, q]).T, color=colour, lw=0.7, ls="--")
        ax.text(C[0] + 0.2, C[1] - 0.1, name, color=colour, fontsize=11, va="top")
    # chord P -> X through J
    ax.plot(*np.array([P, X]).T, color="black", lw=0.8, ls="-.", label="chord D = X \u2212 P")
    for q, name, dxy, ha in (
        (P, "P (entry)", (0.25, -0.2), "left"),
        (X, "X = \u2212P (exit)", (-0.2, 0.25), "right"),
        (J, "J", (0.25, -0.45), "left"),
    ):
        ax.plot(*q, "o", color="black", ms=5, zorder=6)
        ax.text(q[0] + dxy[0], q[1] + dxy[1], name, fontsize=10, ha=ha)
    ax.annotate(
        f"J divides PX\n$|PJ| : |JX|$ = {g.ratio:g} : 1",
        J,
        xytext=(1.5, -2.3),
        fontsize=9,
        arrowprops={"arrowstyle": "->", "lw": 0.8},
    )
    # T and n at P, alpha between T and D
    _arrow(ax, P, P + 1.7 * T, color="tab:orange", lw=2.0, shrinkA=0, shrinkB=0, zorder=7)
    _arrow(ax, P, P + 1.7 * n, color="tab:brown", lw=2.0, shrinkA=0, shrinkB=0, zorder=7)
    ax.text(*(P + 1.7 * T + [-0.15, 0.2]), "T", color="tab:orange", fontsize=12, ha="center")
    ax.text(*(P + 1.7 * n + [0.2, 0.0]), "n", color="tab:brown", fontsize=12, va="center")
    lo, hi = _ccw_span(_direction_deg(T), _direction_deg(D))
    _angle_arc(ax, P, 0.9, lo, hi, "black")
    mid = math.radians(0.5 * (lo + hi))
    ax.text(
        P[0] + 1.15 * math.cos(mid),
        P[1] + 1.15 * math.sin(mid),
        r"$\alpha$",
        fontsize=12,
        ha="center",
        va="center",
    )
    ax.set_xlim(-6.3, 6.3)
    ax.set_ylim(-6.3, 6.3)
    _finish(ax, f"Task 4's S-curve: two tangent arcs, $r_1 : r_2$ = k = {g.ratio:g}")
    fig.legend(loc="upper left", bbox_to_anchor=(0.655, 0.93), fontsize=8, frameon=False)
    text = (
        f"pitch {g.pitch:g} m; entry on the disc:\n"
        f"$\\theta_E = 2\\pi R / p$ = {g.entry_theta:.4f} rad\n\n"
        "T: direction of motion at P (and X)\n"
        "n: T turned clockwise by 90\u00b0\n"
        "$C_1 = P + r_1 n$,   $C_2 = X - r_2 n$\n"
        f"$r_1 + r_2 = |D|^2 / (2 D\\cdot n)$ = {g.arc1.radius + g.arc2.radius:.4f} m\n\n"
        "$\\alpha$: angle between T and D,\n"
        f"$\\alpha = \\arctan\\theta_E$ = {math.degrees(alpha):.3f}\u00b0\n"
        f"each arc turns by $2\\alpha$ = {math.degrees(2 * alpha):.3f}\u00b0\n\n"
        f"$J = P + \\frac{{k}}{{1+k}} D$ = ({J[0]:.4f}, {J[1]:.4f}) m\n"
        f"length $L = 2\\alpha(r_1 + r_2)$ = {g.length:.4f} m"
    )
    fig.text(0.665, 0.09, text, ha="left", va="bottom", fontsize=8)
    return save_figure(fig, path)


# --------------------------------------------------------------------------- #
# 5. a bench straddling the entry joint
# --------------------------------------------------------------------------- #
@dataclass(frozen=True)
class Straddle:
    """The head bench at one moment of the Task 4 motion, across the entry joint.

    Attributes
    ----------
    time
        The moment (s); t = 0: the head's front handle at the entry P.
    geometry
        The S-curve.
    u, x, y, speed
        Path parameters, positions and speeds (m/s) of all handles at ``time``
        (u > 0 on the in-spiral, -L1 <= u <= 0 on arc 1).
    motion_x, motion_y
        Unit directions of motion of all handles (minus the path's tangent,
        which points towards the tail).
    bench
        The bench shown (0: the head), spanning handles ``bench`` and ``bench + 1``.
    front_angle, rear_angle
        a_j and b_j of docs/05 §2 (rad): the angles between the bench (rear to
        front) and the directions of motion of its front and rear handle.
    """

    time: float
    geometry: TurnaroundGeometry
    u: np.ndarray
    x: np.ndarray
    y: np.ndarray
    speed: np.ndarray
    motion_x: np.ndarray
    motion_y: np.ndarray
    bench: int
    front_angle: float
    rear_angle: float


@functools.lru_cache(maxsize=4)
def straddle_example(time: float = STRADDLE_TIME, bench: int = 0) -> Straddle:
    """Solve the contest's Task 4 motion at ``time`` and measure ``bench``'s two angles.

    The motion is the project's (``TurnaroundScenario().motion``, checked
    there against the independent solver); the tangents come from the
    CasADi path (``PathEvaluator``), as in ``solvers.tasks.speed_limit``'s
    ``bench_factors``.

    Raises
    ------
    ValueError
        If the bench does not straddle the entry joint at ``time`` (front
        handle on arc 1, rear handle on the in-spiral).
    """
    from solvers import TurnaroundScenario

    scenario = TurnaroundScenario()
    motion = scenario.motion([time])
    geometry = scenario.geometry
    u = np.asarray(motion.u)[:, 0]
    if not (-geometry.arc1.length < u[bench] < 0.0 < u[bench + 1]):
        raise ValueError(
            f"bench {bench} does not straddle the entry at t = {time} s "
            f"(u = {u[bench]:.3f}, {u[bench + 1]:.3f} m)"
        )
    path = TurnaroundPath(geometry)
    sample = PathEvaluator(path, path.params)(u)
    mx, my = -sample.dx_du, -sample.dy_du
    x, y = np.asarray(motion.x)[:, 0], np.asarray(motion.y)[:, 0]
    axis = np.array([x[bench] - x[bench + 1], y[bench] - y[bench + 1]])
    axis /= np.linalg.norm(axis)
    front = math.acos(float(np.clip(axis @ [mx[bench], my[bench]], -1, 1)))
    rear = math.acos(float(np.clip(axis @ [mx[bench + 1], my[bench + 1]], -1, 1)))
    return Straddle(
        time, geometry, u, x, y, np.asarray(motion.speed)[:, 0], mx, my, bench, front, rear
    )


def draw_straddle(path: Path, example: Straddle | None = None) -> Path:
    """``concept_straddle.png``: the head bench across P, with a_0 and b_0 at its handles."""
    s = example or straddle_example()
    g, j = s.geometry, s.bench
    corners = bench_corners(s.x, s.y, CONTEST_DRAGON)
    fig = plt.figure(figsize=(_WIDTH, 6.0))
    ax = fig.add_axes((0.1, 0.25, 0.86, 0.68))
    theta = np.linspace(g.entry_theta, g.entry_theta + 1.2, 300)
    spiral = g.b * theta * np.array([np.cos(theta), np.sin(theta)])
    ax.plot(*spiral, color="tab:blue", lw=2.0, label="in-spiral (u > 0)")
    inside = np.linspace(g.entry_theta - 0.6, g.entry_theta, 100)
    ax.plot(
        *(g.b * inside * np.array([np.cos(inside), np.sin(inside)])),
        color="tab:blue",
        lw=0.9,
        ls=":",
        label="in-spiral continued (not travelled)",
    )
    ax.plot(*_arc_points(g.arc1, 400).T, color="tab:red", lw=2.0, label="arc 1 (u < 0)")
    back = Arc(g.arc1.centre, g.arc1.radius, g.arc1.start_angle, 0.35)
    ax.plot(
        *_arc_points(back).T, color="tab:red", lw=0.9, ls=":", label="arc 1's circle continued back"
    )
    P = np.array(g.entry)
    ax.plot(*P, "D", color="black", ms=7, zorder=7, label="entry joint P (u = 0)")
    for k in range(j + 3):  # this bench and the next two, for context
        _bench(ax, corners[k], **({} if k == j else {"alpha": 0.3}))
    ax.plot(s.x[: j + 4], s.y[: j + 4], "o", color="black", ms=4, zorder=6)
    front, rear = np.array([s.x[j], s.y[j]]), np.array([s.x[j + 1], s.y[j + 1]])
    axis = (front - rear) / np.linalg.norm(front - rear)
    ax.plot(
        *np.array([rear - 0.7 * axis, front + 1.1 * axis]).T,
        color="0.3",
        lw=0.9,
        ls="--",
        label="the bench's axis (rear to front)",
    )
    for p, k, angle, name, colour, label_at in (
        (front, j, s.front_angle, f"$a_{j}$", "tab:green", (-1.5, 1.0)),
        (rear, j + 1, s.rear_angle, f"$b_{j}$", "tab:purple", (-2.0, 0.05)),
    ):
        v = np.array([s.motion_x[k], s.motion_y[k]])
        _arrow(ax, p, p + 1.1 * v, color=colour, lw=2.0, shrinkA=0, shrinkB=0, zorder=8)
        lo, hi = _ccw_span(_direction_deg(axis), _direction_deg(v))
        _angle_arc(ax, p, 0.8, lo, hi, colour, lw=1.6)
        mid = math.radians(0.5 * (lo + hi))
        on_arc = p + 0.8 * np.array([math.cos(mid), math.sin(mid)])
        ax.annotate(
            f"{name} = {math.degrees(angle):.2f}\u00b0",
            on_arc,
            xytext=p + label_at,
            color=colour,
            fontsize=10,
            ha="center",
            va="center",
            arrowprops={"arrowstyle": "-", "color": colour, "lw": 0.8},
        )
    ax.annotate(
        f"handle {j}: front of the head bench,\non arc 1, u = {s.u[j]:.3f} m",
        front,
        xytext=(front[0] - 1.9, front[1] + 0.25),
        fontsize=8,
        arrowprops={"arrowstyle": "->", "lw": 0.7},
    )
    ax.annotate(
        f"handle {j + 1}: its rear,\non the in-spiral, u = {s.u[j + 1]:.3f} m",
        rear,
        xytext=(rear[0] - 2.6, rear[1] - 0.6),
        fontsize=8,
        arrowprops={"arrowstyle": "->", "lw": 0.7},
    )
    ax.legend(loc="upper right", fontsize=8)
    centre = 0.5 * (front + rear)
    ax.set_xlim(centre[0] - 3.2, centre[0] + 3.2)
    ax.set_ylim(centre[1] - 1.9, centre[1] + 2.5)
    _finish(ax, f"The head bench straddling the entry joint, t = {s.time:g} s")
    v0, v1 = s.speed[j], s.speed[j + 1]
    d = float(np.hypot(*(front - rear)))
    ratio = math.cos(s.front_angle) / math.cos(s.rear_angle)
    fig.text(
        0.1,
        0.1,
        "coloured arrows: the handles' directions of motion; $a_j$, $b_j$: their angles with\n"
        "bench j (Chapter 5 \u00a72). A bench is rigid: "
        "$|v_{j+1}|\\,\\cos b_j = |v_j|\\,\\cos a_j$.\n"
        f"Here $\\cos a_{j} / \\cos b_{j}$ = {ratio:.6f}; the solver's speeds: "
        f"$|v_{j + 1}| / |v_{j}|$ = {v1:.6f} / {v0:.6f}.\n"
        f"Handles {j} and {j + 1} are {d:.3f} m apart (the head's link).",
        fontsize=9,
        va="center",
    )
    return save_figure(fig, path)


# --------------------------------------------------------------------------- #
# entry point
# --------------------------------------------------------------------------- #
def draw_all(out_dir: Path = DEFAULT_OUT) -> list[Path]:
    """Draw the five concept figures into ``out_dir`` (created if missing); return their paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    drawers = (draw_bench, draw_sag, draw_separating_line, draw_s_curve, draw_straddle)
    return [draw(out_dir / name) for draw, name in zip(drawers, FIGURES, strict=True)]


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``python -m experiments.concept_diagrams [--out DIR]``."""
    parser = argparse.ArgumentParser(
        prog="python -m experiments.concept_diagrams", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="default: docs/figures")
    args = parser.parse_args(argv)
    for written in draw_all(args.out):
        print(written)
    return 0


if __name__ == "__main__":
    sys.exit(main())
