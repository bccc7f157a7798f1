"""Solvers for the NMPC's NLPs.

:class:`IpoptSolver` is the fully converged reference (interior point, exact
Hessian).  Every solver has the same interface: ``solve(p, w0, lam_x0, lam_g0)``
returning a :class:`~odin_cosim.control.solver_base.SolveOutput`.  The fast
real-time solver lives in :mod:`odin_cosim.control.fast_solver`; both are
listed in :data:`SOLVERS`.  (Imports go one way: this module imports the fast
solver, which imports only :mod:`~odin_cosim.control.solver_base`.)
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from odin_cosim.control.fast_solver import FastSolver
from odin_cosim.control.ocp import NLPProblem
from odin_cosim.control.solver_base import SolveOutput

__all__ = ["SolveOutput", "IpoptSolver", "SOLVERS", "make_solver"]


class IpoptSolver:
    """IPOPT on the full NLP, warm-started from the previous solution.

    Parameters
    ----------
    problem : NLPProblem
    max_iter : int
        Iteration cap of one solve.
    tol : float
        IPOPT's convergence tolerance.
    """

    name = "ipopt"

    def __init__(self, problem: NLPProblem, *, max_iter: int = 200, tol: float = 1e-8) -> None:
        if max_iter < 1:
            raise ValueError(f"max_iter={max_iter!r} must be >= 1")
        self.problem = problem
        opts = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.max_iter": int(max_iter),
            "ipopt.tol": float(tol),
            "ipopt.acceptable_tol": 1e-6,
            "ipopt.mu_strategy": "adaptive",
            "ipopt.linear_solver": "mumps",
        }
        self._solver = ca.nlpsol("odin_nmpc_ipopt", "ipopt", problem.nlp, opts)

    def solve(self, p, w0, lam_x0=None, lam_g0=None, *, bounds=None) -> SolveOutput:
        """Solve for parameters ``p`` from the initial guess ``w0``.

        ``bounds`` (optional): ``(lbw, ubw)`` of this solve instead of the problem's (a controller that
        plans without a failed thruster); the instance is shared, so they are never kept.
        """
        pr = self.problem
        lbw, ubw = (pr.lbw, pr.ubw) if bounds is None else bounds
        args = dict(x0=w0, p=p, lbx=lbw, ubx=ubw, lbg=pr.lbg, ubg=pr.ubg)
        if lam_x0 is not None:
            args["lam_x0"] = lam_x0
        if lam_g0 is not None:
            args["lam_g0"] = lam_g0
        start = time.perf_counter()
        sol = self._solver(**args)
        solve_ms = (time.perf_counter() - start) * 1e3
        stats = self._solver.stats()
        w = np.array(sol["x"]).ravel()
        success = bool(stats.get("success", False)) and bool(np.all(np.isfinite(w)))
        return SolveOutput(
            w=w,
            lam_x=np.array(sol["lam_x"]).ravel(),
            lam_g=np.array(sol["lam_g"]).ravel(),
            success=success,
            status=str(stats.get("return_status", "unknown")),
            solve_ms=solve_ms,
            iterations=int(stats.get("iter_count", 0)),
        )


SOLVERS = {"ipopt": IpoptSolver, "fast": FastSolver, "rti": FastSolver}
"""Solver classes by the scenario's ``solver`` name."""


def make_solver(name: str, problem: NLPProblem):
    """Instantiate the solver called ``name`` for ``problem``."""
    if name not in SOLVERS:
        raise ValueError(f"solver={name!r} is unknown; choose one of {sorted(SOLVERS)}")
    return SOLVERS[name](problem)
