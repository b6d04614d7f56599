"""Ipopt, set up once and checked after every solve.

Ipopt's own "success" is not trusted alone: after each solve the constraint
residual is evaluated again from the NLP's expressions, and a bad status or a
residual above the tolerance raises :class:`SolveError`. A wrong number never
leaves this module.
"""

from __future__ import annotations

import signal
import threading
from dataclasses import dataclass, field

import casadi as ca
import numpy as np


class SolveError(RuntimeError):
    """Ipopt did not deliver a solution that satisfies the constraints.

    Attributes
    ----------
    status
        Ipopt's return status, e.g. ``"Infeasible_Problem_Detected"``.
    residual
        Largest constraint violation at the point Ipopt returned (m).
    """

    def __init__(self, message: str, status: str, residual: float) -> None:
        super().__init__(message)
        self.status = status
        self.residual = residual

    def __reduce__(self):
        """Pickled with all three arguments, so that it crosses a process pool intact."""
        return type(self), (str(self), self.status, self.residual)


def casadi_interrupted(error: BaseException) -> bool:
    """Whether ``error`` is Ctrl-C inside a CasADi call, which CasADi turns into a RuntimeError.

    CasADi checks for signals while it evaluates a function and raises its own
    error, whose message ends with the name of the Python exception it stopped
    for. Callers that must stop on Ctrl-C (the CLI, a study) treat such an
    error as ``KeyboardInterrupt``, not as a failure. (Ctrl-C while Ipopt
    iterates ends the solve with a status instead; :meth:`IpoptProblem.solve`
    turns that into ``KeyboardInterrupt`` itself.)
    """
    return isinstance(error, RuntimeError) and str(error).rstrip().endswith("KeyboardInterrupt")


_SIGINTS = [0]
"""How many Ctrl-C the counting handler has seen (see :func:`_count_sigints`)."""


def _counting_handler(signum: int, frame) -> None:
    _SIGINTS[0] += 1
    signal.default_int_handler(signum, frame)  # raises KeyboardInterrupt, as always


def _count_sigints() -> int:
    """The Ctrl-C seen so far, counting from now on if Python's own handler is installed.

    Ctrl-C while Ipopt iterates runs Python's handler inside CasADi, which
    swallows the KeyboardInterrupt and ends the solve with the status
    ``NonIpopt_Exception_Thrown``: only a handler that also counts tells that
    apart from a failure. It behaves as Python's own otherwise, and replaces
    it only in the main thread and only if nobody else has set one.
    """
    if (
        threading.current_thread() is threading.main_thread()
        and signal.getsignal(signal.SIGINT) is signal.default_int_handler
    ):
        signal.signal(signal.SIGINT, _counting_handler)
    return _SIGINTS[0]


@dataclass(frozen=True)
class IpoptSettings:
    """Ipopt options the project uses.

    Attributes
    ----------
    tol
        Ipopt's overall convergence tolerance.
    constr_viol_tol
        Ipopt's tolerance on the constraint violation (unscaled, m). It must
        stay above the rounding floor of the residuals: an arc length of
        3000 m is only known to ~1e-12 m in double precision.
    residual_tol
        What this module accepts afterwards: max constraint violation (m).
    max_iter
        Iteration limit; a good initial guess needs a handful.
    quasi_newton
        Use a limited-memory Hessian. For a square system (as many equality
        constraints as unknowns, nothing to optimise) the Newton step is fixed
        by the constraint Jacobian alone, so the Hessian is never needed and
        not building it saves most of the set-up time.
    verbose
        Let Ipopt print its iterations.
    extra
        Further raw Ipopt options (``{"mu_init": 1e-3}``), passed unchanged.
    """

    tol: float = 1e-10
    constr_viol_tol: float = 1e-11
    residual_tol: float = 1e-10
    max_iter: int = 100
    quasi_newton: bool = False
    verbose: bool = False
    extra: dict = field(default_factory=dict)

    def options(self) -> dict:
        """The option dictionary for ``casadi.nlpsol``."""
        opts = {
            "print_time": False,
            # CasADi's default computes the multipliers of the parameters after every solve
            # (a reverse sweep through the whole NLP): nothing here reads them, and at
            # 471 slices of the turnaround it was half the time of a solve (0.65 -> 0.32 s).
            "calc_lam_p": False,
            # With no multipliers of the parameters (above) and calc_f, calc_g and calc_lam_x
            # off (CasADi's default), nothing reads CasADi's "nlp_grad" function, the gradient
            # of the Lagrangian that it builds for them: a quarter of building the 471-slice
            # turnaround model (0.40 -> 0.30 s).
            "no_nlp_grad": True,
            "ipopt.sb": "yes",
            "ipopt.print_level": 5 if self.verbose else 0,
            "ipopt.tol": self.tol,
            "ipopt.constr_viol_tol": self.constr_viol_tol,
            "ipopt.max_iter": self.max_iter,
            "ipopt.nlp_scaling_method": "none",
        }
        if self.quasi_newton:
            opts["ipopt.hessian_approximation"] = "limited-memory"
            opts["ipopt.constr_mult_init_max"] = 0.0
        opts.update({f"ipopt.{k}": v for k, v in self.extra.items()})
        return opts


@dataclass(frozen=True)
class Solution:
    """What a checked solve returns."""

    x: np.ndarray
    lam_g: np.ndarray
    objective: float
    status: str
    iterations: int
    residual: float
    seconds: float
    lam_x: np.ndarray | None = None


class IpoptProblem:
    """An NLP with its Ipopt solver and an independent residual evaluator.

    Parameters
    ----------
    nlp
        CasADi NLP dictionary with keys ``x``, ``p``, ``f``, ``g``.
    settings
        Ipopt settings.
    name
        Name used in error messages ("trajectory", "termination", ...).
    derivatives
        Ipopt's derivative Functions by CasADi's option names (``"jac_g"``:
        ``(x, p) -> (g, dg/dx)``; ``"hess_lag"``: ``(x, p, lam_f, lam_g) -> upper
        triangle``), where the model assembles them faster than CasADi derives
        them from ``nlp``. Default: CasADi's.
    """

    def __init__(
        self,
        nlp: dict,
        settings: IpoptSettings,
        name: str,
        derivatives: dict[str, ca.Function] | None = None,
    ) -> None:
        self.name = name
        self.settings = settings
        self.solver = ca.nlpsol(name, "ipopt", nlp, settings.options() | (derivatives or {}))
        self._g = ca.Function(f"{name}_g", [nlp["x"], nlp["p"]], [nlp["g"]])

    def solve(
        self,
        x0: np.ndarray,
        p: np.ndarray,
        lbg: np.ndarray | float = 0.0,
        ubg: np.ndarray | float = 0.0,
        lbx: np.ndarray | float = -np.inf,
        ubx: np.ndarray | float = np.inf,
    ) -> Solution:
        """Solve from ``x0`` and check the result; raise :class:`SolveError` if bad.

        Ctrl-C during the solve raises ``KeyboardInterrupt`` (not a failure).
        """
        seen = _count_sigints()
        try:
            out = self.solver(x0=x0, p=p, lbg=lbg, ubg=ubg, lbx=lbx, ubx=ubx)
        except RuntimeError as error:
            if casadi_interrupted(error) or _SIGINTS[0] > seen:
                raise KeyboardInterrupt(f"{self.name}: interrupted") from error
            raise
        if _SIGINTS[0] > seen:
            raise KeyboardInterrupt(f"{self.name}: interrupted while Ipopt iterated")
        stats = self.solver.stats()
        status = str(stats["return_status"])
        x = np.asarray(out["x"], float).ravel()
        g = np.asarray(self._g(x, p), float).ravel()
        lower = np.broadcast_to(np.asarray(lbg, float), g.shape)
        upper = np.broadcast_to(np.asarray(ubg, float), g.shape)
        violation = np.maximum(lower - g, g - upper)
        residual = float(np.max(violation, initial=0.0)) if np.all(np.isfinite(g)) else np.inf
        lo = np.broadcast_to(np.asarray(lbx, float), x.shape)
        hi = np.broadcast_to(np.asarray(ubx, float), x.shape)
        residual = max(residual, float(np.max(np.maximum(lo - x, x - hi), initial=0.0)))
        if status != "Solve_Succeeded" or not residual <= self.settings.residual_tol:
            raise SolveError(
                f"{self.name}: Ipopt returned {status!r} after {stats['iter_count']} "
                f"iterations with constraint residual {residual:.3e} "
                f"(accepted: status 'Solve_Succeeded' and residual <= "
                f"{self.settings.residual_tol:.1e})",
                status=status,
                residual=residual,
            )
        return Solution(
            x=x,
            lam_g=np.asarray(out["lam_g"], float).ravel(),
            objective=float(out["f"]),
            status=status,
            iterations=int(stats["iter_count"]),
            residual=residual,
            seconds=float(stats.get("t_wall_total", np.nan)),
            lam_x=np.asarray(out["lam_x"], float).ravel(),
        )
