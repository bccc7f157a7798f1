"""Real-time solver of the tracking NMPC: Gauss-Newton SQP with HPIPM, compiled to C.

Method
------
The tracking OCP (:func:`odin_cosim.control.ocp.build_tracking_ocp`) has a cost
that is a sum of squares plus the linear L1 slack term, i.e. quadratic in the
variables ``w``: its Hessian is constant and equals the Gauss-Newton Hessian.
Each SQP iteration therefore solves the QP

.. math::  \\min_d \\tfrac12 d^T \\nabla^2 f\\, d + \\nabla f(w)^T d
           \\;\\text{s.t.}\\; \\mathrm{lbg} \\le g(w) + J(w) d \\le \\mathrm{ubg},\\;
           \\mathrm{lbw} \\le w + d \\le \\mathrm{ubw}

(constraint curvature neglected), and takes the full step.  A fixed point is a
KKT point of the NLP, so with enough iterations the solution is IPOPT's
(multipliers included); in closed loop the solver runs a few iterations per
control step, warm-started from the shifted previous solution, and stops once
the first control move changes by less than ``tol`` (``max_iter=1`` is the
plain real-time iteration).

Neglecting the curvature of the clearance constraint is what limits the
convergence rate: with the clearance row active its multiplier reaches ~150,
whose curvature ``mu / d`` (~200) dwarfs the cost's (~10) along the obstacle
surface, so Gauss-Newton contracts by only ~0.65 per iteration there (~0.03
elsewhere).  Adding that curvature makes the QP non-convex (HPIPM fails), and
a stage-wise convexified share of it does not help; hence several iterations
near obstacles.

Structure
---------
Each QP is solved by HPIPM (Riccati-based interior point for OCP-structured
QPs), called through its C API from a small driver compiled with the
generated code, after HPIPM's partial condensing of the 15 stages into
``qp_blocks`` blocks.  ``casadi.conic(..., "hpipm")`` was measured first: it
boxes every variable (infinite bounds become +-1e8), does not expose the
Riccati variant, and costs ~0.3 ms more per QP; FATROP as a conic did not
converge on this QP, and the general-purpose QP solvers CasADi offers (qpOASES,
OSQP, HiGHS, PIQP, ProxQP, DAQP, qrqp) were 5-400x slower or failed.

The NLP is block-ordered ``[X, U, S]`` and the held inputs and the input-rate
penalty couple stages, so the solver works on a *lifted* stage-wise vector
``z``:

* stage ``k`` state ``[X_k, xi_k]`` where ``xi_k`` (k = 1..N-1) is a copy of the
  input used before (``U_{k-1}``) or held (``U_{n_c-1}``), with copy dynamics
  ``xi_{k+1} = U_k`` or ``xi_k``; stage 0 and N have just ``X_k``;
* stage ``k`` control ``[U_k (k < n_c), S_k]``;
* a clearance row on ``X_{k+1}`` with slack ``S_k`` is moved to stage ``k`` by
  substituting the linearized dynamics (``C = G_z - G_x J``), so each row
  touches one stage only (its multiplier is unchanged; the dynamics rows'
  multipliers are recovered as ``pi - G_x^T mu``);
* the initial-state rows ``X_0 = x0`` become equality bounds on ``X_0``.

Everything is derived from the NLP's own expressions: rows are classified by
their Jacobian sparsity, the cost is split into its additive terms and each
term assigned to the earliest stage holding all its variables, and the
per-interval dynamics are checked to be the same function so that one compiled
copy (parameter-only subexpressions hoisted, reverse-mode Jacobian) serves
every interval.  The function the iteration evaluates (``odin_qp_data``: the
QP gradient, the constraint Jacobians, residuals and bounds, stage by stage)
is generated to C with CasADi's CodeGenerator, compiled together with the
driver by ``gcc -O2`` against the HPIPM/BLASFEO shipped with CasADi, loaded
with :func:`casadi.external` and cached on disk
(:mod:`odin_cosim.control.codegen_cache`).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import casadi as ca
import numpy as np

from odin_cosim.control._hpipm_driver import _driver_source
from odin_cosim.control._ocp_structure import _analyse, _build_functions
from odin_cosim.control.codegen_cache import CacheResult, load_or_build
from odin_cosim.control.ocp import NLPProblem
from odin_cosim.control.solvers import SOLVERS, SolveOutput
from odin_cosim.errors import SolverError

__all__ = ["FastSolver", "STATUS_CONVERGED", "STATUS_MAX_ITER", "STATUS_QP_FAILED", "STATUS_NON_FINITE"]

LOG = logging.getLogger(__name__)

STATUS_CONVERGED = "converged"
"""The step fell below ``tol``: a KKT point of the NLP (success)."""
STATUS_MAX_ITER = "iteration_limit"
"""The iteration budget was used (the real-time mode's normal exit; success)."""
STATUS_QP_FAILED = "qp_failed"
"""HPIPM did not solve a QP (failure; prefix of e.g. ``qp_failed:max_iter``)."""
STATUS_NON_FINITE = "non_finite"
"""A QP result or iterate was not finite (failure)."""

_HPIPM_STATUS = {0: "success", 1: "max_iter", 2: "min_step", 3: "nan", 4: "inconsistent"}


_MODES = {"speed_abs": 0, "speed": 1, "balance": 2, "robust": 3}
_CONVERGENCE = {"full": 0, "first_move": 1}
_STATUS = {0: STATUS_CONVERGED, 1: STATUS_MAX_ITER, 2: STATUS_QP_FAILED, 3: STATUS_NON_FINITE}
_PI_SIGN = -1.0  # HPIPM's pi is minus CasADi's multiplier of the dynamics rows


def _hpipm_flags() -> tuple[tuple[str, ...], tuple[str, ...]]:
    root = Path(ca.__file__).parent
    flags = ("-O2", "-fPIC", "-shared", f"-I{root / 'include'}")
    libs = (f"-L{root}", "-lhpipm", "-lblasfeo", f"-Wl,-rpath,{root}")
    return flags, libs


def _positive_int(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name}={value!r} must be an integer >= 1")
    return int(value)


def _positive_float(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) or not value > 0:
        raise ValueError(f"{name}={value!r} must be a number > 0")
    return float(value)


class FastSolver:
    """Real-time SQP solver of the tracking OCP (Gauss-Newton, HPIPM, compiled C).

    Parameters
    ----------
    problem : NLPProblem
        The tracking OCP from :func:`odin_cosim.control.ocp.build_tracking_ocp`
        (any horizon, control horizon, with or without obstacle rows).
    cache_dir : path-like, optional
        Root of the compiled-code cache; default ``$ODIN_COSIM_CACHE`` or
        ``~/.cache/odin-cosim/nmpc``.
    max_iter : int
        SQP iterations per warm-started solve (``lam_g0`` given); the solve
        stops earlier once the step is below ``tol``.  1 is the plain
        real-time iteration.
    cold_max_iter : int
        SQP iterations when no multipliers are passed (first solve, or after
        the caller reset its warm start).
    tol : float
        Convergence threshold on the infinity norm of the SQP step: of the
        first control move (N) with ``convergence="first_move"``, of the whole
        step (units of ``w``: m, rad, m/s, rad/s, N, m) with ``"full"``.
    convergence : str
        ``"first_move"`` (default, real time: the move that is applied) or
        ``"full"`` (every variable, for fully converged solves).
    qp_blocks : int
        Stages of the partially condensed QP HPIPM factorizes (``>= horizon``:
        no condensing).
    qp_iter_max : int
        Iteration cap of one HPIPM solve.
    qp_tol : float
        HPIPM's tolerance on the stationarity, equality and inequality
        residuals (the complementarity tolerance is the same).
    qp_mode : str
        HPIPM mode: ``"speed_abs"``, ``"speed"``, ``"balance"`` (default) or
        ``"robust"``.  ``"speed"`` stalled at its iteration cap on one QP of
        ``paper-3d`` (t = 5.2 s, an obstacle row becoming active); ``"balance"``
        solves every QP of the built-in scenarios at the same speed.
    qp_mu0 : float
        HPIPM's initial barrier parameter.
    retry_mode : str or None
        When a QP fails, the solve is attempted once more, cold, by a second
        instance in this HPIPM mode (same compiled code) with twice the QP
        iteration cap; its status is prefixed ``retried_<mode>:``.

    Notes
    -----
    ``solve`` returns ``success=True`` for the statuses ``"converged"`` and
    ``"iteration_limit"`` (the real-time mode's normal exit: the iterate is a
    feasible-QP step from the warm start), ``False`` for ``"qp_failed:..."``
    and ``"non_finite"``; numerical failures never raise.  The multipliers
    passed in only select the warm iteration budget: an interior-point QP
    solver gains nothing from a dual guess and the Gauss-Newton Hessian does
    not use them.  The returned multipliers follow CasADi's sign convention
    (those of the last QP, i.e. of the NLP at convergence).

    ``status`` is one of :data:`STATUS_CONVERGED`, :data:`STATUS_MAX_ITER`,
    ``STATUS_QP_FAILED + ":" + HPIPM status`` (``max_iter``, ``min_step``,
    ``nan``, ``inconsistent``) and :data:`STATUS_NON_FINITE`; ``iterations``
    counts SQP iterations, and :attr:`last_info` holds the HPIPM iteration
    counts and a timing split (QP data evaluation, HPIPM, whole C call).

    The defaults are the real-time setting: up to 4 Gauss-Newton iterations
    per control step, stopping when the first move changes by less than
    0.05 N (closed loop near an obstacle: tracking cost within ~3 % of IPOPT's,
    ~30x faster; ``max_iter=1`` is ~60x faster but ~17-20 % costlier).

    Construction analyses the NLP and generates the C code (~1 s), then loads
    the library from the cache or compiles it (~6 s with gcc -O2).  One
    private library copy is loaded per instance, so instances do not share
    state; an instance is not thread-safe.
    """

    name = "fast"

    def __init__(
        self,
        problem: NLPProblem,
        *,
        cache_dir=None,
        max_iter: int = 4,
        cold_max_iter: int = 30,
        tol: float = 0.05,
        convergence: str = "first_move",
        qp_blocks: int = 5,
        qp_iter_max: int = 100,
        qp_tol: float = 1e-6,
        qp_mode: str = "balance",
        qp_mu0: float = 100.0,
        retry_mode: str | None = "robust",
    ) -> None:
        if not isinstance(problem, NLPProblem):
            raise TypeError(f"problem={type(problem).__name__!r} must be an NLPProblem")
        if retry_mode is not None and retry_mode not in _MODES:
            raise ValueError(f"retry_mode={retry_mode!r} must be None or one of {sorted(_MODES)}")
        retry_options = dict(
            cache_dir=cache_dir,
            max_iter=max_iter,
            cold_max_iter=cold_max_iter,
            tol=tol,
            convergence=convergence,
            qp_blocks=qp_blocks,
            qp_iter_max=2 * qp_iter_max,
            qp_tol=qp_tol,
            qp_mu0=qp_mu0,
        )
        self.max_iter = _positive_int("max_iter", max_iter)
        self.cold_max_iter = _positive_int("cold_max_iter", cold_max_iter)
        self.tol = _positive_float("tol", tol)
        qp_blocks = _positive_int("qp_blocks", qp_blocks)
        qp_iter_max = _positive_int("qp_iter_max", qp_iter_max)
        qp_tol = _positive_float("qp_tol", qp_tol)
        qp_mu0 = _positive_float("qp_mu0", qp_mu0)
        if qp_mode not in _MODES:
            raise ValueError(f"qp_mode={qp_mode!r} must be one of {sorted(_MODES)}")
        if convergence not in _CONVERGENCE:
            raise ValueError(f"convergence={convergence!r} must be one of {sorted(_CONVERGENCE)}")
        self.convergence = convergence
        self.problem = problem
        start = time.perf_counter()
        self._structure = _analyse(problem)
        self._functions = _build_functions(problem, self._structure)
        source = _driver_source(problem, self._structure, self._functions, _PI_SIGN)
        flags, libs = _hpipm_flags()
        compiled = load_or_build(
            [self._functions.qp_data],
            name="odin_nmpc",
            cache_dir=cache_dir,
            flags=flags,
            libraries=libs,
            extra_source=source,
            extra_functions=("odin_sqp",),
        )
        self.cache: CacheResult = compiled.cache
        """How the compiled library was obtained (hit or built, and why)."""
        self.setup_s = time.perf_counter() - start
        """Wall time of the construction (s), compilation included."""
        self._sqp = compiled.functions["odin_sqp"]
        n2 = qp_blocks if qp_blocks < problem.n_intervals else 0
        # zero-copy calls: numpy arrays bound once to the function's buffers
        self._in = [np.zeros(problem.n_w), np.zeros(problem.n_p), np.zeros(12)]
        self._out = [np.zeros(problem.n_w), np.zeros(problem.n_w), np.zeros(problem.lbg.size), np.zeros(10)]
        self._buffer, self._eval = self._sqp.buffer()
        for i, a in enumerate(self._in):
            self._buffer.set_arg(i, memoryview(a))
        for i, a in enumerate(self._out):
            self._buffer.set_res(i, memoryview(a))
        # driver options, see odin_sqp in _DRIVER: entries 2-9 are fixed at the first call
        self._in[2][:] = [
            0,
            self.tol,
            qp_iter_max,
            qp_tol,
            qp_tol,
            n2,
            _MODES[qp_mode],
            1,  # square-root Riccati
            1,  # minimum SQP iterations
            qp_mu0,
            _CONVERGENCE[convergence],
            0,
        ]
        self.retry_mode = retry_mode
        """HPIPM mode of the second attempt when a QP fails (None: no retry)."""
        self._retry = None
        if retry_mode is not None and retry_mode != qp_mode:
            # built now, not at the first failure, so no solve pays for a construction
            self._retry = FastSolver(problem, qp_mode=retry_mode, retry_mode=None, **retry_options)
        self.last_info: dict = {}
        """Details of the last solve: QP iterations (total and largest), QP status, final step."""
        LOG.info(
            "FastSolver ready in %.2f s (cache %s), QP %s stages -> %s blocks, %d instructions per interval",
            self.setup_s,
            self.cache.reason,
            problem.n_intervals,
            n2 or problem.n_intervals,
            self._functions.core_instructions,
        )

    def solve(self, p, w0, lam_x0=None, lam_g0=None) -> SolveOutput:
        """Solve for parameters ``p`` from the initial guess ``w0`` (see the class notes)."""
        pr = self.problem
        p = np.asarray(p, dtype=float).ravel()
        w0 = np.asarray(w0, dtype=float).ravel()
        if p.size != pr.n_p:
            raise ValueError(f"p has {p.size} entries, the problem has {pr.n_p} parameters")
        if w0.size != pr.n_w:
            raise ValueError(f"w0 has {w0.size} entries, the problem has {pr.n_w} variables")
        if lam_x0 is not None and np.size(lam_x0) != pr.n_w:
            raise ValueError(f"lam_x0 has {np.size(lam_x0)} entries, expected {pr.n_w}")
        if lam_g0 is not None and np.size(lam_g0) != pr.lbg.size:
            raise ValueError(f"lam_g0 has {np.size(lam_g0)} entries, expected {pr.lbg.size}")
        start = time.perf_counter()
        if not (np.all(np.isfinite(w0)) and np.all(np.isfinite(p))):
            w, lam_x, lam_g = w0.copy(), np.zeros(pr.n_w), np.zeros(pr.lbg.size)
            info = np.array([3, 0, 0, 0, np.nan, 0, 0, 0, 0, 0])
        else:
            self._in[0][:] = w0
            self._in[1][:] = p
            self._in[2][0] = self.max_iter if lam_g0 is not None else self.cold_max_iter
            self._eval()
            code = self._buffer.ret()
            if code != 0:
                raise SolverError(f"the compiled NMPC driver returned {code} (setup or memory error)")
            w, lam_x, lam_g, info = (a.copy() for a in self._out)
        solve_ms = (time.perf_counter() - start) * 1e3
        code = int(info[0])
        status = _STATUS[code]
        if code == 2:
            status = f"{STATUS_QP_FAILED}:{_HPIPM_STATUS.get(int(info[3]), int(info[3]))}"
        success = code in (0, 1) and bool(np.all(np.isfinite(w)))
        if code in (0, 1) and not success:
            status = STATUS_NON_FINITE
        self.last_info = {
            "qp_iterations": int(info[2]),
            "qp_iterations_max": int(info[5]),
            "qp_status": int(info[3]),
            "step_inf": float(info[4]),
            "data_ms": float(info[6]),
            "qp_ms": float(info[7]),
            "c_ms": float(info[8]),
        }
        if code == 2 and self._retry is not None:
            # a QP the fast mode could not solve: one cold attempt in the robust mode
            again = self._retry.solve(p, w0)
            again.status = f"retried_{self.retry_mode}:{again.status}"
            again.solve_ms += solve_ms
            again.iterations += int(info[1])
            self.last_info["retry"] = self._retry.last_info
            return again
        return SolveOutput(
            w=w,
            lam_x=lam_x,
            lam_g=lam_g,
            success=success,
            status=status,
            solve_ms=solve_ms,
            iterations=int(info[1]),
        )


SOLVERS["fast"] = FastSolver
