r"""Designing the turnaround: the S-curve's geometry as decision variables of one NLP.

The design is d = (theta_E, theta_X, k): the entry's polar angle on the
in-spiral, the exit's on the out-spiral and the arc ratio r1 / r2. The S-curve
constants are CasADi expressions of d (:func:`formulation.biarc.biarc_constants`),
so the path of every handle, the chain, the speeds and the benches' corners
are expressions of d too. A design is **admissible** when over the whole
passage the S-curve stays in the disc, no two non-adjacent benches overlap and
the chain stays regular with every handle at most rho_bar times as fast as the
head (docs/06-designing-the-turnaround.md derives why that is the condition).

The peak speed ratio rho*(d) = max over handles k and moments t of rho_k(t; d)
is a maximum over infinitely many moments. It is handled by **local
reduction**: every active peak gets its own copy of the chain at its own
moment t_j, with the conditions that make t_j a local maximum of handle k_j's
ratio. Writing w = du/dt and a = dw/dt, the chain G(u, t) = 0 gives

    G(u, t) = 0,    J_u w + J_t = 0,    J_u a + (d/du (J_u w)) w = 0,

(J_t is constant, the head's schedule), and rho_k = -w_k at head speed
1 m/s. A smooth peak has a_k = 0 (the ratio is stationary in time); a peak at a
kink, where handle i crosses a joint of the path and the curvature jumps, has
u_i = joint(d) instead. Either way the bound reads -w_k <= z. Non-overlap is a
separating line (angle, offset) for every near pair of benches at its critical
moment, as in Tasks 2-4. The exchange loop that chooses the active peaks and
pairs is ``solvers.tasks.turnaround_design``.

Problems (all share one NLP; the parameter is rho_bar):

* **shortest**: minimise L(d) subject to z <= rho_bar;
* **fastest**: minimise z, i.e. maximise v* = limit / z;
* **Pareto**: the shortest problem for a sweep of rho_bar.

Inside the disc: b theta_E <= R and b theta_X <= R are bounds, |J| <= R a
constraint, and each arc's farthest point from the centre (the point of its
circle in the direction of its centre) must lie outside the arc's swept range,
so that the arc's largest distance from the centre is at one of its ends.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from formulation.benches import bench_corners, separation
from formulation.biarc import biarc_constants, sweep
from formulation.chain import SliceLayout, chain_function, chain_residual
from formulation.dragon import Dragon, prefix_dragon
from formulation.turnaround import MIN_ENTRY_THETA, TurnaroundPath

DESIGN_NAMES = ("entry_theta", "exit_theta", "ratio")
"""The design variables, in the order of the vector d."""
JOINTS = ("entry", "tangent point", "exit")
"""The path's joints, where the curvature jumps."""


def design_path_constants(pitch: float, design: ca.SX) -> ca.SX:
    """The shape constants ``q`` of :class:`TurnaroundPath` (13 rows) as expressions of d."""
    theta_e, theta_x, ratio = design[0], design[1], design[2]
    arcs = biarc_constants(pitch, theta_e, theta_x, ratio)
    return ca.vertcat(pitch, theta_e, arcs[0:10], theta_x)


def design_length(q: ca.SX) -> ca.SX:
    """L = r1 |turn1| + r2 |turn2| from the path constants (turn1 < 0 < turn2)."""
    return -q[4] * q[6] + q[9] * q[11]


def joint_parameter(q: ca.SX, joint: str) -> ca.SX:
    """Path parameter u of a joint: 0 at the entry, -L1 at the tangent point, -L at the exit."""
    if joint == "entry":
        return ca.SX(0)
    if joint == "tangent point":
        return q[4] * q[6]
    return -design_length(q)


ROUNDING_BEYOND_BOUND = 1e-9
"""Largest relative step beyond a bound that :meth:`DesignNLP.design` takes for rounding."""


@dataclass(frozen=True)
class PeakMoment:
    """A local maximum of handle ``handle``'s speed ratio: smooth, or at a joint crossing.

    ``crossing`` is ``(i, joint)`` when the maximum sits where handle i is on
    that joint (a kink of the ratio), else ``None``.
    """

    handle: int
    crossing: tuple[int, str] | None = None


@dataclass(frozen=True)
class NearMoment:
    """Benches ``pair`` (0-based, non-adjacent) at ``time`` (s), their closest approach.

    The NLP is built for the pairs; their moments are its parameters (p), so one
    build serves every moment the exchange loop proposes for them.
    """

    pair: tuple[int, int]
    time: float = 0.0


@dataclass(frozen=True)
class _Block:
    start: int
    n_handles: int
    kind: str  # "peak" or "near"
    smooth: bool = False
    first_row: int = 0  # a peak's: its chain's first row, then its rates and accelerations

    def size(self) -> int:
        n = self.n_handles
        if self.kind == "near":
            return n + 2
        return (3 * n if self.smooth else 2 * n) + 1

    def kinematic_rows(self) -> list[int]:
        """A peak's chain, rate and (smooth) acceleration rows: n_handles rows each."""
        return list(range(self.first_row, self.first_row + (self.size() - 1)))


@dataclass(frozen=True)
class DesignNLP:
    """The design NLP and how to read it.

    ``x = [d (3); z; one block per peak: u, w, (a), t; one block per near pair:
    u, angle, offset]``, ``p = [rho_bar; the near pairs' moments]``. The rows are
    listed in ``row_names`` (equalities have lbg = ubg = 0, inequalities ubg = 0).
    ``pitch``, ``radius`` and ``dragon`` are those it was built for, which
    :meth:`derivatives` needs to find its blocks' cached derivatives.
    """

    nlp: dict
    peaks: tuple[PeakMoment, ...]
    nears: tuple[NearMoment, ...]
    blocks: tuple[_Block, ...]
    n_x: int
    row_names: tuple[str, ...]
    equality: np.ndarray
    theta_max: float
    ratio_bounds: tuple[float, float]
    passage: tuple[float, float]
    functions: dict = field(default_factory=dict)
    pitch: float = 0.0
    radius: float = 0.0
    dragon: Dragon | None = None

    def bounds(self) -> tuple[np.ndarray, ...]:
        """(lbx, ubx, lbg, ubg)."""
        lbx, ubx = np.full(self.n_x, -np.inf), np.full(self.n_x, np.inf)
        lbx[0:2], ubx[0:2] = MIN_ENTRY_THETA, self.theta_max
        lbx[2], ubx[2] = self.ratio_bounds
        lbx[3] = 1.0  # the head's own ratio: rho* >= 1
        for block in self.blocks:
            if block.kind == "peak":
                end = block.start + block.size() - 1
                lbx[end], ubx[end] = self.passage
        lbg = np.where(self.equality, 0.0, -np.inf)
        return lbx, ubx, lbg, np.zeros(len(self.row_names))

    def parameters(self, rho_bar: float, nears: tuple[NearMoment, ...] = ()) -> np.ndarray:
        """p for the bound rho_bar and the near pairs' moments (the pairs of :attr:`nears`)."""
        if tuple(n.pair for n in nears) != tuple(n.pair for n in self.nears):
            raise ValueError(
                f"nears must be moments of the NLP's pairs {[n.pair for n in self.nears]}, "
                f"got {[n.pair for n in nears]}"
            )
        return np.array([rho_bar, *(n.time for n in nears)], float)

    def design(self, x: np.ndarray) -> np.ndarray:
        """d = (theta_E, theta_X, k) from a decision vector, within the design's bounds.

        Ipopt can end a rounding-sized step beyond a bound it is held at (an exit
        angle 3e-11 rad above theta_max, with no bound relaxation and the final
        point honouring the original bounds), and the curve is refused outside the
        disc: such a design is put back on its bound. A larger violation is not
        rounding and raises ``ValueError``.
        """
        lbx, ubx = (b[:3] for b in self.bounds()[:2])
        design = np.asarray(x, float).ravel()[:3]
        beyond = np.maximum(lbx - design, design - ubx) / (1.0 + np.abs(design))
        if not np.all(beyond <= ROUNDING_BEYOND_BOUND):
            raise ValueError(
                f"design {design.tolist()} lies beyond its bounds [{lbx.tolist()}, "
                f"{ubx.tolist()}] by more than rounding ({ROUNDING_BEYOND_BOUND:g} relative)"
            )
        return np.clip(design, lbx, ubx)

    def derivatives(self) -> dict[str, ca.Function]:
        """Ipopt's ``jac_g`` (constraint Jacobian) and ``hess_lag`` (Lagrangian's Hessian).

        Every peak's chain, rate and acceleration rows (nearly all of the NLP's
        derivatives) are differentiated by :func:`_kinematics_derivatives`, once
        per kind of block and process; only the other rows are differentiated
        here. The exchange loop builds some 25 NLPs from the same few kinds of
        block. With 8 benches, five peaks and a near pair, ``nlpsol`` took
        0.58-0.76 s to derive them from the whole NLP; assembled, they and
        ``nlpsol`` take 0.05-0.08 s once the kinds of block are built (0.9 s
        for the first NLP).
        """
        x, p, g = self.nlp["x"], self.nlp["p"], self.nlp["g"]
        n_x, n_g = x.numel(), g.numel()
        peaks = [block for block in self.blocks if block.kind == "peak"]
        kinematic = {row for block in peaks for row in block.kinematic_rows()}
        rest = [row for row in range(n_g) if row not in kinematic]
        lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", n_g)
        lagrangian = lam_f * self.nlp["f"] + ca.dot(lam_g[rest], g[rest])
        rest_jacobian = ca.mtimes(_placement(n_g, rest), ca.jacobian(g[rest], x))
        rest_jacobian = ca.Function("rest_jacobian", [x, p], [g, rest_jacobian])
        rest_hessian = ca.triu(ca.hessian(lagrangian, x)[0])
        rest_hessian = ca.Function("rest_hessian", [x, p, lam_f, lam_g], [rest_hessian])
        xs, ps = ca.MX.sym("x", n_x), ca.MX.sym("p", p.numel())
        lam_fs, lam_gs = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", n_g)
        values, jacobian = rest_jacobian(xs, ps)
        hessian = rest_hessian(xs, ps, lam_fs, lam_gs)
        for block in peaks:
            sub = prefix_dragon(self.dragon, block.n_handles - 1)
            block_roots, block_jacobian, block_hessian = _kinematics_derivatives(
                self.pitch, self.radius, sub, block.smooth
            )
            rows = block.kinematic_rows()
            # d, then the block's variables: increasing in x, so an upper triangle maps to one.
            index = [0, 1, 2, *range(block.start, block.start + block.size())]
            columns = _placement(n_x, index)
            roots = block_roots(xs[index])
            jacobian += ca.mtimes(
                ca.mtimes(_placement(n_g, rows), block_jacobian(xs[index], roots)), columns.T
            )
            local = block_hessian(xs[index], lam_gs[rows], roots)
            hessian += ca.mtimes(ca.mtimes(columns, local), columns.T)
        return {
            "jac_g": ca.Function("design_jac_g", [xs, ps], [values, jacobian]),
            "hess_lag": ca.Function("design_hess_lag", [xs, ps, lam_fs, lam_gs], [hessian]),
        }

    def block_values(self, x: np.ndarray, index: int) -> dict:
        """The named values of block ``index`` (u, w, a, t or u, angle, offset)."""
        x = np.asarray(x, float).ravel()
        block = self.blocks[index]
        n, s = block.n_handles, block.start
        if block.kind == "near":
            return {"u": x[s : s + n], "angle": x[s + n], "offset": x[s + n + 1]}
        values = {"u": x[s : s + n], "w": x[s + n : s + 2 * n]}
        if block.smooth:
            values["a"] = x[s + 2 * n : s + 3 * n]
        values["t"] = x[s + block.size() - 1]
        return values


def _kinematics(template: TurnaroundPath, dragon: Dragon, q: ca.SX, roots: ca.SX | None = None):
    """Symbols u, w, a, t and rows chain, J_u w + J_t, J_u a + (dJ_u w / du) w for ``dragon``.

    ``roots``: the handles' spiral angles as symbols of their own, for the rows'
    derivatives (:meth:`TurnaroundPath.point`).
    """
    n = dragon.n_handles
    u, w, a, t = ca.SX.sym("u", n), ca.SX.sym("w", n), ca.SX.sym("a", n), ca.SX.sym("t")
    layout = SliceLayout(n_path_params=len(template.params))
    points = template.point(u, q, roots)
    g = chain_residual(template, dragon, u, t, ca.vertcat(q, 1.0, 0.0), layout, points)
    rate = ca.jtimes(g, u, w) + ca.jacobian(g, t)
    accel = ca.jtimes(g, u, a) + ca.jtimes(ca.jtimes(g, u, w), u, w)
    return u, w, a, t, g, rate, accel


def _placement(size: int, index) -> ca.DM:
    """The 0/1 matrix (size x len(index)) that puts entry k of a block at ``index[k]``."""
    index = list(index)
    return ca.DM(ca.Sparsity.triplet(size, len(index), index, list(range(len(index)))), 1.0)


@functools.lru_cache(maxsize=64)
def _kinematics_derivatives(
    pitch: float, radius: float, dragon: Dragon, smooth: bool
) -> tuple[ca.Function, ca.Function, ca.Function]:
    """``y -> roots``, ``(y, roots) -> d rows / dy`` and
    ``(y, lam, roots) -> triu(d2 (lam . rows) / dy2)`` of one peak block.

    y = [d; u; w; (a); t], and the rows are the block's chain, rate and
    (``smooth``) acceleration rows, as :func:`turnaround_design_nlp` writes them
    for the sub-dragon ``dragon``. ``roots`` are the spiral angles at the handles
    (:meth:`TurnaroundPath.spiral_angles`): given them, the derivatives go through
    the spiral inversion's series about them, not its Newton steps (the acceleration
    rows' Hessian is a fourth derivative of the path:
    ``formulation.turnaround.SPIRAL_SERIES_ORDER``). With 8 benches the Hessian
    then has 77,000 instructions instead of 199,000, the Jacobian 24,000 instead of
    56,000.
    """
    from formulation.turnaround import s_curve

    d = ca.SX.sym("d", 3)
    template = TurnaroundPath(s_curve(pitch, radius, 1.0))
    q = design_path_constants(pitch, d)
    roots = ca.SX.sym("roots", dragon.n_handles)
    u, w, a, t, g, rate, accel = _kinematics(template, dragon, q, roots)
    rows = ca.vertcat(g, rate, accel) if smooth else ca.vertcat(g, rate)
    y = ca.vertcat(d, u, w, a, t) if smooth else ca.vertcat(d, u, w, t)
    lam = ca.SX.sym("lam", rows.numel())
    hessian = ca.triu(ca.hessian(ca.dot(lam, rows), y)[0])
    return (
        ca.Function("kinematics_roots", [y], [template.spiral_angles(u, q)]),
        ca.Function("kinematics_jacobian", [y, roots], [ca.jacobian(rows, y)]),
        ca.Function("kinematics_hessian", [y, lam, roots], [hessian]),
    )


def turnaround_design_nlp(
    pitch: float,
    radius: float,
    dragon: Dragon,
    peaks: tuple[PeakMoment, ...],
    nears: tuple[NearMoment, ...],
    objective: str,
    ratio_bounds: tuple[float, float] = (0.1, 10.0),
    passage: tuple[float, float] | None = None,
) -> DesignNLP:
    """Build the design NLP for the given active peaks and near pairs (module docstring).

    Parameters
    ----------
    objective
        ``"length"`` (the shortest problem; z <= rho_bar is a row) or
        ``"peak"`` (the fastest problem; minimise z).
    passage
        Bounds (s) of the peaks' moments; default the whole passage of the
        contest-length S-curve and the dragon, [0, 20 + total link length].
    """
    if objective not in ("length", "peak"):
        raise ValueError(f"objective must be 'length' or 'peak', got {objective!r}")
    b = pitch / (2 * math.pi)
    theta_max = radius / b
    d = ca.SX.sym("d", 3)
    z = ca.SX.sym("z")
    rho_bar = ca.SX.sym("rho_bar")
    near_times = ca.SX.sym("t_near", len(nears))
    q = design_path_constants(pitch, d)
    from formulation.turnaround import s_curve

    template = TurnaroundPath(s_curve(pitch, radius, 1.0))
    xs, rows, names, equality, blocks = [d, z], [], [], [], []
    start = 4

    def add(expr: ca.SX, name: str, is_equality: bool) -> None:
        rows.append(expr)
        names.extend([name] * expr.numel())
        equality.extend([is_equality] * expr.numel())

    for j, peak in enumerate(peaks):
        n_benches = peak.handle if peak.crossing is None else max(peak.handle, peak.crossing[0])
        sub = prefix_dragon(dragon, max(n_benches, 2))
        u, w, a, t, g, rate, accel = _kinematics(template, sub, q)
        smooth = peak.crossing is None
        block = _Block(start, sub.n_handles, "peak", smooth, first_row=len(names))
        xs += [u, w] + ([a] if smooth else []) + [t]
        start += block.size()
        blocks.append(block)
        add(g, f"peak {j} chain", True)
        add(rate, f"peak {j} rates", True)
        if smooth:
            add(accel, f"peak {j} accelerations", True)
            add(a[peak.handle], f"peak {j} stationary", True)
        else:
            i, joint = peak.crossing
            add(u[i] - joint_parameter(q, joint), f"peak {j} on the {joint}", True)
        add(-w[peak.handle] - z, f"peak {j} ratio of handle {peak.handle}", False)
    for j, near in enumerate(nears):
        i, k = near.pair
        sub = prefix_dragon(dragon, max(i, k) + 1)
        chain, _ = chain_function(template, sub)
        u = ca.SX.sym("u", sub.n_handles)
        angle, offset = ca.SX.sym("angle"), ca.SX.sym("offset")
        block = _Block(start, sub.n_handles, "near")
        xs += [u, angle, offset]
        start += block.size()
        blocks.append(block)
        add(chain(u, near_times[j], ca.vertcat(q, 1.0, 0.0)), f"near {j} chain", True)
        x, y = template.point(u, q)
        corners_a = bench_corners((x[i], y[i]), (x[i + 1], y[i + 1]), sub)
        corners_b = bench_corners((x[k], y[k]), (x[k + 1], y[k + 1]), sub)
        add(separation(corners_a, corners_b, angle, offset), f"near {j} benches {i}-{k}", False)
    jx_jy = biarc_constants(pitch, d[0], d[1], d[2])[10:12]
    add(ca.sumsqr(jx_jy) - radius**2, "tangent point in the disc", False)
    for arc, turn in ((1, -q[6]), (2, q[11])):
        base = 2 if arc == 1 else 7
        start_x, start_y = ca.cos(q[base + 3]), ca.sin(q[base + 3])
        reach = sweep(start_x, start_y, q[base], q[base + 1], clockwise=arc == 1)
        add(turn - reach, f"arc {arc}'s farthest point off the arc", False)
    length = design_length(q)
    if objective == "length":
        add(z - rho_bar, "peak ratio <= rho_bar", False)
        f = length
    else:
        f = z
    if passage is None:
        passage = (0.0, 20.0 + dragon.total_link_length)
    nlp = {"x": ca.vertcat(*xs), "p": ca.vertcat(rho_bar, near_times), "f": f,
           "g": ca.vertcat(*rows)}  # fmt: skip
    functions = {
        "length": ca.Function("length", [d], [length]),
        "constants": ca.Function("constants", [d], [q]),
    }
    return DesignNLP(
        nlp=nlp,
        peaks=tuple(peaks),
        nears=tuple(nears),
        blocks=tuple(blocks),
        n_x=start,
        row_names=tuple(names),
        equality=np.array(equality, bool),
        theta_max=theta_max,
        ratio_bounds=tuple(ratio_bounds),
        passage=tuple(passage),
        functions=functions,
        pitch=pitch,
        radius=radius,
        dragon=dragon,
    )
