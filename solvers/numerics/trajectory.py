"""Solve the motion: all handles at all times in one Ipopt solve, then their speeds.

``TrajectorySolver`` builds the mapped chain NLP once for a path kind, a dragon
and a number of time slices; ``solve`` can then be called for any times, head
speed, head start and path shape constants (another pitch) without rebuilding.
A solver made with ``threads`` > 1 evaluates the slices on that many threads
(CasADi's threaded ``map``): the slices are independent, so every number is the
serial one, bit for bit. The turnaround's solver does so for large models
(:func:`threads_for`), whose slices are costly; the spiral's slices are cheap
enough that starting threads costs more than it saves.

Speeds come from the implicit-function theorem. The chain equations g(u, t) = 0
hold at every instant, so dg/du du/dt + dg/dt = 0 and

    du/dt = -(dg/du)^-1 dg/dt,

both Jacobians exact from CasADi. The velocity of handle k is p'(u_k) du_k/dt.
The rigid-bench rule (equal velocity components along each bench at its two
handles) is then evaluated on these velocities: a consistency check of the
derivatives (it follows from the same link equations); the independent check
of the speeds is the reference solver (``solvers.numerics.verification``).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from formulation.dragon import Dragon
from formulation.paths import Path
from formulation.trajectory import slice_map, trajectory_nlp
from solvers.numerics.initial_guess import chain_guess_function, head_parameters
from solvers.numerics.ipopt import IpoptProblem, IpoptSettings, SolveError
from solvers.numerics.path_eval import PathEvaluator
from solvers.numerics.roots import check_nearest_roots

RIGID_BENCH_TOL = 1e-9
"""Largest accepted |(v_k - v_{k+1}) . e_k| in m/s (e_k: unit vector along bench k)."""

TRAJECTORY_SETTINGS = IpoptSettings(quasi_newton=True)

THREADED_SLICES = 64
"""From this many time slices on, :func:`threads_for` spreads costly slices over threads."""
THREADS = min(2, os.cpu_count() or 1)
"""Threads that evaluate the slices of a large model (the same numbers, bit for bit)."""


def threads_for(n_times: int) -> int:
    """Threads for a model of ``n_times`` costly slices: :data:`THREADS` from
    :data:`THREADED_SLICES` slices on, else 1.

    Measured on two cores (building a 224-handle solver and solving, medians of
    three): the turnaround's 201 slices take 0.71 s on two threads instead of
    0.94 s on one, the spiral's 301 slices 0.63 s instead of 0.56 s.
    """
    return THREADS if n_times >= THREADED_SLICES else 1


@dataclass(frozen=True)
class Trajectory:
    """Handles' parameters, positions and velocities over time.

    Every array has shape (n_handles, n_times), handle 0 (the head's front
    handle) first; ``times`` has shape (n_times,). ``u`` holds the path
    parameters and ``du_dt`` their rates (implicit-function theorem).
    """

    times: np.ndarray
    u: np.ndarray
    du_dt: np.ndarray
    x: np.ndarray
    y: np.ndarray
    vx: np.ndarray
    vy: np.ndarray
    status: str
    iterations: int
    link_residual: float
    head_residual: float
    rigid_bench_residual: float
    seconds: dict = field(default_factory=dict)

    @property
    def speed(self) -> np.ndarray:
        """Speed of every handle (m/s)."""
        return np.hypot(self.vx, self.vy)


class TrajectorySolver:
    """The chain NLP for ``n_times`` slices on ``path`` for ``dragon``, ready to solve.

    Parameters
    ----------
    path
        The path; its kind and number of shape constants fix the model, its
        ``params`` are the default shape constants.
    dragon
        The dragon.
    n_times
        Number of time slices.
    settings
        Ipopt settings; the default uses the limited-memory Hessian, which is
        exact enough for a square system (see :class:`IpoptSettings`).
    threads
        Threads that evaluate the slices (1: in this thread).
    """

    def __init__(
        self,
        path: Path,
        dragon: Dragon,
        n_times: int,
        settings: IpoptSettings = TRAJECTORY_SETTINGS,
        threads: int = 1,
    ) -> None:
        started = time.perf_counter()
        self.path = path
        self.dragon = dragon
        self.threads = threads
        self.model = trajectory_nlp(path, dragon, n_times, self.threads)
        self.problem = IpoptProblem(
            self.model.nlp, settings, "trajectory", self.model.derivatives()
        )
        self.guess = self.guess_function(path, dragon)
        self._guess_map: ca.Function | None = None
        self._pattern: tuple[np.ndarray, np.ndarray] | None = None
        self.build_seconds = time.perf_counter() - started

    def guess_function(self, path: Path, dragon: Dragon) -> ca.Function:
        """``guess(u_head, q) -> u``, the initial guess of every slice (built once per solver).

        The default is :func:`solvers.numerics.initial_guess.chain_guess_function`;
        a subclass for a path with tighter bends may return a better one.
        """
        return chain_guess_function(path, dragon)

    def solve(
        self,
        times: np.ndarray,
        head_speed: float,
        head_start: float,
        path_params: np.ndarray | None = None,
    ) -> Trajectory:
        """Positions and velocities of all handles at ``times``.

        Parameters
        ----------
        times
            Times in seconds, shape (n_times,).
        head_speed
            Speed of the head's front handle along the path (m/s).
        head_start
            Path parameter of the head's front handle at t = 0.
        path_params
            Shape constants of the path (default: ``path.params``).

        Raises
        ------
        ValueError
            If the times do not match the model or the head would leave the path.
        SolveError
            If Ipopt fails or its answer violates the chain equations.
        WrongRootError
            If a handle is not the nearest root behind the one before.
        """
        times = np.asarray(times, float).ravel()
        if times.size != self.model.n_times:
            raise ValueError(
                f"times must have {self.model.n_times} entries for this solver, got {times.size}"
            )
        q = self.path.params if path_params is None else np.asarray(path_params, float)
        evaluator = PathEvaluator(self.path, q)
        clock = {"build": self.build_seconds}

        started = time.perf_counter()
        start_s = evaluator.arc_length(np.array([head_start]))[0]
        target = start_s - head_speed * times
        floor = self.path.min_parameter
        if np.isfinite(floor):
            floor_s = evaluator.arc_length(np.array([floor]))[0]
            if np.any(target <= floor_s):
                reach = (start_s - floor_s) / head_speed
                raise ValueError(
                    f"times must be < {reach:.6f} s: later the head would pass the start "
                    f"of the path (the spiral's centre); got max time {times.max()} s"
                )
        head = head_parameters(evaluator, target, head_start)
        guess = np.asarray(self._mapped_guess()(head.reshape(1, -1), q), float)
        clock["guess"] = time.perf_counter() - started

        started = time.perf_counter()
        p = self.model.parameters(times, q, head_speed, head_start)
        solution = self.problem.solve(guess.T.ravel(), p)
        u = self.model.unpack(solution.x)
        clock["solve"] = time.perf_counter() - started

        started = time.perf_counter()
        du_dt = self._parameter_rates(u, times, self.model.layout.pack(q, head_speed, head_start))
        sample = evaluator(u)
        vx, vy = sample.dx_du * du_dt, sample.dy_du * du_dt
        clock["speeds"] = time.perf_counter() - started

        started = time.perf_counter()
        check_nearest_roots(evaluator, self.dragon, u, times, points=(sample.x, sample.y))
        link = np.hypot(np.diff(sample.x, axis=0), np.diff(sample.y, axis=0))
        link_residual = float(np.max(np.abs(link - self.dragon.link_lengths[:, None])))
        head_residual = float(np.max(np.abs(sample.s[0] - target)))
        rigid = _rigid_bench_residual(sample.x, sample.y, vx, vy)
        clock["checks"] = time.perf_counter() - started
        if max(link_residual, head_residual) > self.problem.settings.residual_tol:
            raise SolveError(
                f"trajectory: chain residual {max(link_residual, head_residual):.3e} m "
                f"exceeds {self.problem.settings.residual_tol:.1e} m",
                status=solution.status,
                residual=max(link_residual, head_residual),
            )
        if rigid > RIGID_BENCH_TOL:
            raise SolveError(
                f"trajectory: speeds violate the rigid-bench rule by {rigid:.3e} m/s "
                f"(accepted: {RIGID_BENCH_TOL:.0e})",
                status=solution.status,
                residual=rigid,
            )
        return Trajectory(
            times=times,
            u=u,
            du_dt=du_dt,
            x=sample.x,
            y=sample.y,
            vx=vx,
            vy=vy,
            status=solution.status,
            iterations=solution.iterations,
            link_residual=link_residual,
            head_residual=head_residual,
            rigid_bench_residual=rigid,
            seconds=clock,
        )

    def _mapped_guess(self) -> ca.Function:
        """``self.guess`` mapped over the model's time slices, built at the first solve.

        The guess evaluates to the same numbers as
        :func:`solvers.numerics.initial_guess.chain_guess`, which would build the
        map again at every solve. (A subclass chooses its guess with
        :meth:`guess_function`, before the solver is used.)
        """
        if self._guess_map is None:
            self._guess_map = slice_map(self.guess, self.model.n_times, self.threads)
        return self._guess_map

    def _parameter_rates(self, u: np.ndarray, times: np.ndarray, q: np.ndarray) -> np.ndarray:
        """du/dt by the implicit-function theorem, shape (n_handles, n_times)."""
        dg_du, dg_dt = self.model.sensitivity(u, times.reshape(1, -1), q)
        n, blocks = u.shape
        rows, cols = self._sensitivity_pattern()
        values = np.asarray(dg_du.nonzeros())
        rhs = -np.asarray(dg_dt, float)
        local = cols % n
        if np.all((rows == local) | (rows == local + 1)):
            return _forward_substitution(rows, local, cols // n, values, rhs)
        return self.model.unpack(_sparse_solve(rows + n * (cols // n), cols, values, rhs))

    def _sensitivity_pattern(self) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of the nonzeros of dg/du, read once per solver.

        Every output of ``model.sensitivity`` has the function's declared
        sparsity, so the pattern does not change between solves.
        """
        if self._pattern is None:
            sparsity = self.model.sensitivity.sparsity_out(0)
            self._pattern = tuple(np.asarray(index) for index in sparsity.get_triplet())
        return self._pattern


def _forward_substitution(rows, cols, blocks, values, rhs) -> np.ndarray:
    """Solve the lower-bidiagonal chain systems of all time slices at once.

    Row k of a slice's Jacobian holds d g_k / d u_k on the diagonal and
    d g_k / d u_{k-1} below it (handle k follows handle k-1), so the rates come
    handle by handle, vectorised over the time slices.
    """
    n, n_times = rhs.shape
    diagonal = np.zeros((n, n_times))
    below = np.zeros((n, n_times))
    on_diagonal = rows == cols
    diagonal[rows[on_diagonal], blocks[on_diagonal]] = values[on_diagonal]
    below[rows[~on_diagonal], blocks[~on_diagonal]] = values[~on_diagonal]
    if np.any(diagonal == 0.0):
        raise np.linalg.LinAlgError("the chain Jacobian is singular: a link is tangent to the path")
    rates = np.empty((n, n_times))
    rates[0] = rhs[0] / diagonal[0]
    for k in range(1, n):
        rates[k] = (rhs[k] - below[k] * rates[k - 1]) / diagonal[k]
    return rates


def _sparse_solve(rows, cols, values, rhs) -> np.ndarray:
    """Solve the stacked chain systems dg/du du/dt = rhs by a sparse LU (any pattern).

    The fallback for a model whose Jacobian is not the chain's bidiagonal one.
    scipy.sparse is imported here, not with the module: it costs about 0.2 s at
    start-up, and every chain model so far takes the forward substitution.
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    size = rhs.size
    jacobian = sp.csc_matrix((values, (rows, cols)), shape=(size, size))
    return spla.spsolve(jacobian, rhs.T.ravel())


def _rigid_bench_residual(x, y, vx, vy) -> float:
    """Largest |(v_k - v_{k+1}) . e_k| over all benches and times (m/s)."""
    ex, ey = np.diff(x, axis=0), np.diff(y, axis=0)
    norm = np.hypot(ex, ey)
    along = (np.diff(vx, axis=0) * ex + np.diff(vy, axis=0) * ey) / norm
    return float(np.max(np.abs(along)))
