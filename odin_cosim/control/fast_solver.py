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

(constraint curvature neglected).  The step is globalized by a backtracking
line search on the l1 merit function ``f + rho * ||constraint violation||_1``
(``rho`` above the QP's largest multiplier, Armijo condition): far from the
solution -- a vehicle meters behind its reference, thrusters saturated for
long stretches, a strong current -- full Gauss-Newton steps overshoot and
the iteration cycles between bound-to-bound input sequences, which the line
search prevents.  A fixed point is a KKT point of the NLP, so with enough
iterations the solution is IPOPT's (multipliers included); in closed loop the
solver runs a few iterations per control step, warm-started from the shifted
previous solution, and stops once the first control move changes by less than
``tol`` (``max_iter=1`` is the plain real-time iteration).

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
QPs), called through its C API from the driver ``odin_sqp.c`` (package data,
compiled with the generated code), after HPIPM's partial condensing of the 15 stages into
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
every interval; each stage's blocks (variable selection, input copies, the
substituted clearance rows) are assembled by one straight-line SX function.
The function the iteration evaluates (``odin_qp_data``: the QP gradient, the
constraint Jacobians, residuals and bounds, stage by stage, and the merit
terms at the iterate) and the merit function ``odin_merit`` of the line
search's trial points are generated to C with CasADi's
CodeGenerator, compiled together with the driver by ``$CC -O2`` against the
HPIPM/BLASFEO shipped with CasADi (at run time BLASFEO's Haswell build where the CPU
has AVX2 and FMA, :mod:`odin_cosim.control.blasfeo`) and cached on disk
(:mod:`odin_cosim.control.codegen_cache`) under a key computed from the
problem's fingerprint and the generator's own source, so a cache hit neither
analyses the NLP nor generates code.  The library is loaded once per process
and called through ctypes; every :class:`FastSolver` owns a driver instance
(its HPIPM workspaces, created in C per instance), so solvers never share
state, and a failed solve re-creates its instance's workspaces (a QP that went
to NaN used to leave values behind that made every later solve fail).

Run-time inputs beyond the parameters
-------------------------------------
* The bounds of the controls (``solve(..., bounds=(lbw, ubw))``, the driver's
  ``odin_sqp_set_bounds``): a known thruster fault changes them without new
  code.  A control bounded to one value is an HPIPM equality box (an interior
  point has no interior in a box of width 0); the equality pattern is part of
  HPIPM's dimensions, so its workspaces are re-created when it changes.
* The real-time iteration (:meth:`FastSolver.prepare`, :meth:`FastSolver.feedback`,
  ``odin_sqp_prepare`` / ``odin_sqp_feedback``): the QP data, their loading
  and the condensed matrices before the state is known; the QP with the
  measured initial state, one full step, after.  The initial-state rows are
  ``X_0 - x0 = 0`` as :func:`~odin_cosim.control.ocp.build_tracking_ocp`
  writes them (the structure analysis checks that ``X_0`` is the first stage's
  state; tests/test_fast_solver.py that a feedback equals a one-step solve), so
  the measured state only moves their bounds.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import inspect
import logging
import os
import time
import weakref
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from odin_cosim.control import _hpipm_driver, _ocp_structure, blasfeo
from odin_cosim.control._hpipm_driver import driver_source, problem_tables
from odin_cosim.control._ocp_structure import _analyse, _build_functions
from odin_cosim.control.codegen_cache import CacheResult, load_or_build
from odin_cosim.control.ocp import NLPProblem
from odin_cosim.control.native import controller_library
from odin_cosim.control.solver_base import SolveOutput
from odin_cosim.errors import SolverError

__all__ = [
    "FastSolver",
    "GeneratedCode",
    "DriverVectors",
    "generate_code",
    "driver_vectors",
    "DEFAULT_OPTIONS",
    "FUNCTION_NAMES",
    "STATUS_CONVERGED",
    "STATUS_MAX_ITER",
    "STATUS_QP_FAILED",
    "STATUS_NON_FINITE",
    "STATUS_BAD_INPUT",
    "BLASFEO_ENV",
    "BLASFEO_CPU_FLAGS",
    "cpu_blasfeo",
    "loaded_blasfeo",
]

LOG = logging.getLogger(__name__)

STATUS_CONVERGED = "converged"
"""The step fell below ``tol``: a KKT point of the NLP (success)."""
STATUS_MAX_ITER = "iteration_limit"
"""The iteration budget was used (the real-time mode's normal exit; success)."""
STATUS_QP_FAILED = "qp_failed"
"""HPIPM did not solve a QP (failure; prefix of e.g. ``qp_failed:max_iter``)."""
STATUS_NON_FINITE = "non_finite"
"""A QP result or iterate was not finite (failure)."""
STATUS_BAD_INPUT = "bad_input"
"""The parameters or the initial guess were not finite or beyond :data:`MAX_MAGNITUDE` (failure, nothing solved)."""

MAX_MAGNITUDE = 1.0e8
"""Largest magnitude of a parameter or initial-guess entry the solver accepts (states of a diverged plant are refused)."""

_HPIPM_STATUS = {0: "success", 1: "max_iter", 2: "min_step", 3: "nan", 4: "inconsistent"}
_MODES = {"speed_abs": 0, "speed": 1, "balance": 2, "robust": 3}
_CONVERGENCE = {"full": 0, "first_move": 1}
_STATUS = {0: STATUS_CONVERGED, 1: STATUS_MAX_ITER, 2: STATUS_QP_FAILED, 3: STATUS_NON_FINITE}
_PI_SIGN = -1.0  # HPIPM's pi is minus CasADi's multiplier of the dynamics rows
_FUNCTIONS = ("odin_qp_data", "odin_merit")
_N_SETUP, _N_RUN, _N_INFO = 7, 9, 12
_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


def _casadi_root() -> Path:
    return Path(ca.__file__).parent


def _hpipm_flags() -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Compiler flags and link arguments against CasADi's bundled HPIPM and BLASFEO.

    No run path: the driver's library finds HPIPM and BLASFEO among the
    libraries already loaded (:func:`_load_hpipm`), so one built in another
    virtual environment with the same CasADi works here too.
    """
    root = _casadi_root()
    flags = ("-O2", "-fPIC", "-shared", *cpu_code_flags(), f"-I{root / 'include'}")
    libs = (f"-L{root}", "-lhpipm", "-lblasfeo")
    return flags, libs


SAME_FLOATS_FLAG = "-ffp-contract=off"
"""Never fuse a multiply and an add into one FMA: the compiled code rounds as written, on every CPU."""
CPU_CODE_FLAGS = ("-mavx2", "-mfma")
"""The instructions the solver's library is compiled for where the CPU has :data:`BLASFEO_CPU_FLAGS`."""


@functools.lru_cache(maxsize=1)
def cpu_code_flags() -> tuple[str, ...]:
    """The compiler flags of the solver's library for this CPU (part of the cache key).

    With AVX2 and FMA (:data:`BLASFEO_CPU_FLAGS` in ``/proc/cpuinfo``) the
    generated QP data and the driver are compiled for them
    (:data:`CPU_CODE_FLAGS`): about a fifth less time evaluating the QP data.
    Everywhere :data:`SAME_FLOATS_FLAG` keeps the arithmetic as written (no
    FMA contraction, and GCC reassociates nothing without ``-ffast-math``),
    so both builds give the same floats and a mixed cluster the same rows.
    """
    wide = set(blasfeo.BLASFEO_CPU_FLAGS) <= blasfeo.cpu_flags()
    return (*CPU_CODE_FLAGS, SAME_FLOATS_FLAG) if wide else (SAME_FLOATS_FLAG,)


BLASFEO_ENV = blasfeo.BLASFEO_ENV
"""Environment variable choosing the BLASFEO (:mod:`odin_cosim.control.blasfeo`): unset/``auto``, ``generic``, a path."""

BLASFEO_CPU_FLAGS = blasfeo.BLASFEO_CPU_FLAGS
"""The CPU flags a Haswell BLASFEO needs (from ``/proc/cpuinfo``)."""

_LOADED_BLASFEO: list = []


def cpu_blasfeo() -> Path | None:
    """The BLASFEO built for this CPU that the fast solver loads, or None (CasADi's generic one).

    :func:`odin_cosim.control.blasfeo.blasfeo_choice` decides: the installed
    Haswell build where the CPU has :data:`BLASFEO_CPU_FLAGS` (a Haswell build
    on a CPU without AVX2 would stop the process with an illegal instruction),
    the library ``$ODIN_COSIM_BLASFEO`` names, or none (``generic``, or nothing fits).
    """
    choice = blasfeo.blasfeo_choice()
    return Path(choice.path) if choice.path is not None else None


def loaded_blasfeo() -> blasfeo.BlasfeoChoice | None:
    """The BLASFEO this process's HPIPM runs on, once a fast solver has loaded it; None before."""
    return _LOADED_BLASFEO[0] if _LOADED_BLASFEO else None


@functools.lru_cache(maxsize=None)
def _load_hpipm() -> None:
    """Load this CasADi's HPIPM (and with it BLASFEO) into the process, once, before a driver library.

    The dynamic loader then resolves the driver's ``libhpipm.so`` and
    ``libblasfeo.so.0`` to these already-loaded libraries (by their soname).
    A BLASFEO built for the CPU (:func:`cpu_blasfeo`) is loaded first, into the
    global scope, so that HPIPM's BLASFEO calls resolve to its kernels (the
    same API; on paper-3d about half the solve time, the trajectories the
    same to rounding, ~1e-13 N).  :func:`loaded_blasfeo` says which one it was.
    """
    choice = blasfeo.blasfeo_choice()
    if choice.path is not None:
        try:
            ctypes.CDLL(choice.path, mode=ctypes.RTLD_GLOBAL)
            LOG.info("fast solver: BLASFEO %s from %s", choice.kernel, choice.path)
        except OSError as exc:
            LOG.warning("BLASFEO %s does not load (%s): CasADi's generic BLASFEO", choice.path, exc)
            choice = blasfeo.BlasfeoChoice(blasfeo.GENERIC, None, None, f"{choice.path} does not load")
    path = _casadi_root() / "libhpipm.so"
    try:
        ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
    except OSError as exc:
        raise SolverError(f"CasADi's HPIPM library {path} does not load: {exc}") from exc
    _LOADED_BLASFEO[:] = [choice]


def _generator_digest() -> str:
    """SHA-256 of the code that turns an NLP into C (part of every cache key)."""
    h = hashlib.sha256()
    for module in (_ocp_structure, _hpipm_driver):
        h.update(Path(module.__file__).read_bytes())
    h.update(driver_source().encode())
    h.update(repr((_PI_SIGN, _FUNCTIONS)).encode())
    return h.hexdigest()


_GENERATOR_DIGEST = None


def _positive_int(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name}={value!r} must be an integer >= 1")
    return int(value)


def _positive_float(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) or not value > 0:
        raise ValueError(f"{name}={value!r} must be a number > 0")
    return float(value)


def _bind(library: ctypes.CDLL) -> ctypes.CDLL:
    library.odin_sqp_dims.argtypes = [ctypes.POINTER(ctypes.c_int)]
    library.odin_sqp_dims.restype = ctypes.c_int
    library.odin_sqp_create.argtypes = [_DOUBLE_P]
    library.odin_sqp_create.restype = ctypes.c_void_p
    library.odin_sqp_free.argtypes = [ctypes.c_void_p]
    library.odin_sqp_free.restype = None
    library.odin_sqp_solve.argtypes = [ctypes.c_void_p] + [_DOUBLE_P] * 7
    library.odin_sqp_solve.restype = ctypes.c_int
    library.odin_sqp_set_bounds.argtypes = [ctypes.c_void_p, _DOUBLE_P, _DOUBLE_P]
    library.odin_sqp_set_bounds.restype = ctypes.c_int
    library.odin_sqp_prepare.argtypes = [ctypes.c_void_p] + [_DOUBLE_P] * 4
    library.odin_sqp_prepare.restype = ctypes.c_int
    library.odin_sqp_feedback.argtypes = [ctypes.c_void_p] + [_DOUBLE_P] * 5
    library.odin_sqp_feedback.restype = ctypes.c_int
    return library


@dataclass(frozen=True)
class _Compiled:
    """The compiled driver of one problem: shared by every solver of that problem (no mutable state)."""

    library: ctypes.CDLL
    cache: CacheResult
    dims: tuple[int, ...]


@dataclass(frozen=True)
class GeneratedCode:
    """What the compiled driver of one problem is made from (see :func:`generate_code`)."""

    functions: tuple[ca.Function, ...]
    """The CasADi functions ``odin_qp_data`` and ``odin_merit``, to generate to C (:data:`FUNCTION_NAMES` order)."""
    tables: str
    """The problem tables (macros ``ODIN_*`` and constant arrays ``odin_*``) the driver is compiled with."""
    core_instructions: int
    """Instructions of one interval's hoisted dynamics (a size measure)."""


FUNCTION_NAMES = _FUNCTIONS
"""Names of the generated functions the driver ``odin_sqp.c`` calls."""


def generate_code(problem: NLPProblem) -> GeneratedCode:
    """Analyse ``problem`` and build what its driver is compiled from: the functions and the tables.

    The one generator of the fast solver's code: :class:`FastSolver` compiles
    it with the driver (cached), and the controller FMU
    (:mod:`odin_cosim.exchange.controller_export`) writes the same functions and
    tables into its sources.  The driver text is :func:`driver_source`.
    """
    structure = _analyse(problem)
    functions = _build_functions(problem, structure)
    tables = problem_tables(problem, structure, functions, _PI_SIGN)
    return GeneratedCode((functions.qp_data, functions.merit), tables, functions.core_instructions)


def _compile(problem: NLPProblem, cache_dir) -> _Compiled:
    global _GENERATOR_DIGEST
    if _GENERATOR_DIGEST is None:
        _GENERATOR_DIGEST = _generator_digest()

    def generate():
        code = generate_code(problem)
        LOG.info("fast solver: %d instructions per interval", code.core_instructions)
        return list(code.functions), "\n" + code.tables + driver_source()

    flags, libs = _hpipm_flags()
    _load_hpipm()
    compiled = load_or_build(
        generate,
        name="odin_nmpc",
        cache_dir=cache_dir,
        flags=flags,
        libraries=libs,
        extra_unit=True,
        key_material=f"odin_nmpc fast solver\0{problem.fingerprint()}\0{_GENERATOR_DIGEST}",
        function_names=_FUNCTIONS,
        key_aliases=((str(_casadi_root()), "casadi"),),
    )
    library = _bind(compiled.library)
    dims = (ctypes.c_int * 6)()
    library.odin_sqp_dims(dims)
    dims = tuple(dims)
    expected = (problem.n_w, problem.n_p, problem.lbg.size, _N_SETUP, _N_RUN, _N_INFO)
    if dims != expected:
        raise SolverError(f"the compiled NMPC driver has dimensions {dims}, the problem needs {expected}")
    return _Compiled(library, compiled.cache, dims)


def _pointer(a: np.ndarray):
    return a.ctypes.data_as(_DOUBLE_P)


@dataclass(frozen=True)
class DriverVectors:
    """The numbers a :class:`FastSolver` passes to the compiled driver (``odin_sqp.c``), from its options."""

    setup: np.ndarray
    """``odin_sqp_create``'s setup: qp_iter_max, qp_tol, qp_tol (complementarity), partial-condensing blocks
    (0: none), HPIPM mode, Riccati variant, mu0."""
    run: np.ndarray
    """``odin_sqp_solve``'s run vector: max_iter (replaced per solve), tol, min_iter, convergence, line search,
    max_backtracks, Armijo factor, penalty factor, path rows (replaced per solve; -1 all)."""
    max_iter: int
    """SQP iterations of a warm-started solve (``run[0]`` when multipliers are passed)."""
    cold_max_iter: int
    """SQP iterations of a cold solve (``run[0]`` without multipliers)."""
    tol: float
    """Convergence threshold on the step (``run[1]``)."""
    retry_options: dict | None
    """The options of the retry instance after a failed QP (None: no retry); its vectors are
    ``driver_vectors(problem, **retry_options)``."""


def driver_vectors(
    problem: NLPProblem,
    *,
    max_iter,
    cold_max_iter,
    tol,
    convergence,
    line_search,
    max_backtracks,
    qp_blocks,
    qp_iter_max,
    qp_tol,
    qp_mode,
    qp_mu0,
    retry_mode,
) -> DriverVectors:
    """Check :class:`FastSolver`'s options and turn them into the driver's vectors (see its parameters).

    The controller FMU passes the same vectors to the same driver
    (:mod:`odin_cosim.exchange.controller_export`; :data:`DEFAULT_OPTIONS` are
    :class:`FastSolver`'s defaults).

    Raises
    ------
    ValueError
        An option out of range, naming it.
    """
    if retry_mode is not None and retry_mode not in _MODES:
        raise ValueError(f"retry_mode={retry_mode!r} must be None or one of {sorted(_MODES)}")
    max_iter_checked = _positive_int("max_iter", max_iter)
    cold_max_iter = _positive_int("cold_max_iter", cold_max_iter)
    tol = _positive_float("tol", tol)
    max_backtracks = _positive_int("max_backtracks", max_backtracks)
    qp_blocks = _positive_int("qp_blocks", qp_blocks)
    qp_iter_max = _positive_int("qp_iter_max", qp_iter_max)
    qp_tol = _positive_float("qp_tol", qp_tol)
    qp_mu0 = _positive_float("qp_mu0", qp_mu0)
    if qp_mode not in _MODES:
        raise ValueError(f"qp_mode={qp_mode!r} must be one of {sorted(_MODES)}")
    if convergence not in _CONVERGENCE:
        raise ValueError(f"convergence={convergence!r} must be one of {sorted(_CONVERGENCE)}")
    n2 = qp_blocks if qp_blocks < problem.n_intervals else 0
    setup = np.array([qp_iter_max, qp_tol, qp_tol, n2, _MODES[qp_mode], 1, qp_mu0], dtype=float)
    run = np.array(
        [max_iter, tol, 1, _CONVERGENCE[convergence], float(bool(line_search)), max_backtracks, 1e-4, 1.2, -1]
    )
    retry = None
    if retry_mode is not None and (retry_mode != qp_mode or n2):
        retry = dict(
            max_iter=max_iter, cold_max_iter=cold_max_iter, tol=tol, convergence=convergence,
            line_search=line_search, max_backtracks=max_backtracks, qp_blocks=problem.n_intervals,
            qp_iter_max=2 * qp_iter_max, qp_tol=qp_tol, qp_mode=retry_mode, qp_mu0=qp_mu0, retry_mode=None,
        )
    return DriverVectors(setup, run, max_iter_checked, cold_max_iter, tol, retry)


class FastSolver:
    """Real-time SQP solver of the tracking OCP (Gauss-Newton, line search, HPIPM, compiled C).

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
    line_search : bool
        Globalize the steps by backtracking on the l1 merit function (default);
        False takes full Gauss-Newton steps.
    max_backtracks : int
        Halvings of the step per iteration at most (the smallest step is
        ``2**-max_backtracks``).
    qp_blocks : int
        Stages of the partially condensed QP HPIPM factorizes (``>= horizon``:
        no condensing).  8 (pairs of stages) costs the same per QP as 5 (and
        as none, within 5 %) on the bench fields; with 5, two QPs of the
        bench suite (field-00, field-09) and one of dense-8 stalled at the
        iteration cap that 8 and 15 solve in 4-5 iterations.
    qp_iter_max : int
        Iteration cap of one HPIPM solve.
    qp_tol : float
        HPIPM's tolerance on the stationarity, equality and inequality
        residuals (the complementarity tolerance is the same).  1e-3 (the
        default) against 1e-4 over the 22 bench scenarios in closed loop:
        4 % fewer interior-point iterations in all, the median update of most
        hydro fields 3 instead of 4, tracking cost within 0.01 %, the same
        clearance (to 0.05 mm) in all 22 (1e-4 against 1e-6 had taken 4-13 % fewer).  A
        real-time update's step is judged at ``tol`` (N), far above what such
        a QP leaves; fully converged solves (``convergence="full"``) should
        pass a tighter one.
    qp_mode : str
        HPIPM mode: ``"speed_abs"``, ``"speed"`` (default), ``"balance"`` or
        ``"robust"``.  ``"speed"`` takes fewer and cheaper interior-point
        iterations than ``"balance"`` (about a third less time per QP on
        paper-3d and the hard cases, same closed loop); the rare QP it
        cannot solve (one of paper-3d at t = 5.2 s once stalled at the
        iteration cap) goes to the ``retry_mode`` instance.
    qp_mu0 : float
        HPIPM's initial barrier parameter.
    retry_mode : str or None
        When a QP fails, the solve is attempted once more, cold, by a second
        instance in this HPIPM mode (same compiled code) with twice the QP
        iteration cap and without partial condensing (HPIPM factorizes the
        stage-wise QP); its status is prefixed ``retried_<mode>:``.  The QPs
        the fast mode failed on in the bench suite (field-00 at t = 12 s,
        field-09 at t = 0.1 s: 8 obstacles, the condensed QP stalling at the
        iteration cap in every HPIPM mode) take 4-5 interior-point iterations
        uncondensed, where the condensed retry failed too and IPOPT had to
        rescue the update (~100 ms).

    Notes
    -----
    ``solve`` returns ``success=True`` for the statuses ``"converged"`` and
    ``"iteration_limit"`` (the real-time mode's normal exit: the iterate is
    reached by merit-decreasing steps from the warm start), ``False`` for
    ``"qp_failed:..."``, ``"non_finite"`` and ``"bad_input"``; numerical
    failures never raise.  The multipliers passed in only select the warm
    iteration budget: an interior-point QP solver gains nothing from a dual
    guess and the Gauss-Newton Hessian does not use them.  The returned
    multipliers follow CasADi's sign convention (those of the last QP, i.e. of
    the NLP at convergence).

    ``status`` is one of :data:`STATUS_CONVERGED`, :data:`STATUS_MAX_ITER`,
    ``STATUS_QP_FAILED + ":" + HPIPM status`` (``max_iter``, ``min_step``,
    ``nan``, ``inconsistent``), :data:`STATUS_NON_FINITE` and
    :data:`STATUS_BAD_INPUT`; ``iterations`` counts SQP iterations, and
    :attr:`last_info` holds the HPIPM iteration counts, the line search's
    backtracks and a timing split (QP data evaluation, HPIPM, whole C call).

    The defaults are the real-time setting: up to 6 iterations per control
    step, stopping when the first move changes by less than 1 N (of a 30 N
    limit; most steps take one QP; near an active clearance constraint
    Gauss-Newton contracts slowly and takes a second or third).  The
    threshold bounds the step just taken, and Gauss-Newton contracts by
    ~0.03 per iteration away from obstacles, so the returned first move is
    within ~30 mN of the fixed point there.  Against 0.1 N, on the 22 bench
    scenarios in closed loop (``qp_tol`` 1e-3 in both): the 99th percentile
    of the QP iterations per update fell from 12 to 7 and the largest from
    21 to 11 (the stretches along an obstacle where every update took two
    SQP iterations of 6-9 QP iterations now take one), the tracking cost
    moved by -0.29 to +0.04 % and the smallest clearance by less than 1 mm
    in every scenario.  0.02 N (tried earlier) made most hydro updates take
    a second QP only to confirm the first.

    Construction compiles the problem's code once (cached on disk; the units
    it shares with a shape built before are linked, not compiled:
    docs/solver-cache.md), otherwise it loads it from the cache (the first time in a
    process) or reuses the loaded library, and creates this instance's
    workspaces (well under a millisecond).  Instances share no state; an
    instance is not thread-safe.
    """

    name = "fast"

    def __init__(
        self,
        problem: NLPProblem,
        *,
        cache_dir=None,
        max_iter: int = 6,
        cold_max_iter: int = 30,
        tol: float = 1.0,
        convergence: str = "first_move",
        line_search: bool = True,
        max_backtracks: int = 6,
        qp_blocks: int = 8,
        qp_iter_max: int = 100,
        qp_tol: float = 1e-3,
        qp_mode: str = "speed",
        qp_mu0: float = 100.0,
        retry_mode: str | None = "robust",
    ) -> None:
        if not isinstance(problem, NLPProblem):
            raise TypeError(f"problem={type(problem).__name__!r} must be an NLPProblem")
        vectors = driver_vectors(
            problem, max_iter=max_iter, cold_max_iter=cold_max_iter, tol=tol, convergence=convergence,
            line_search=line_search, max_backtracks=max_backtracks, qp_blocks=qp_blocks, qp_iter_max=qp_iter_max,
            qp_tol=qp_tol, qp_mode=qp_mode, qp_mu0=qp_mu0, retry_mode=retry_mode,
        )
        self.max_iter = vectors.max_iter
        self.cold_max_iter = vectors.cold_max_iter
        self.tol = vectors.tol
        self.convergence = convergence
        self.problem = problem
        start = time.perf_counter()
        compiled = _compile(problem, cache_dir)
        self.cache: CacheResult = compiled.cache
        """How the compiled library was obtained (hit or built, and why)."""
        self._lib = compiled.library
        handle = self._lib.odin_sqp_create(_pointer(vectors.setup))
        if not handle:
            raise SolverError("the compiled NMPC driver could not allocate its workspaces")
        self._handle = ctypes.c_void_p(handle)
        self._finalizer = weakref.finalize(self, self._lib.odin_sqp_free, self._handle)
        # buffers bound once: the C call reads and writes them in place
        self._w0 = np.zeros(problem.n_w)
        self._p = np.zeros(problem.n_p)
        self._run = vectors.run.copy()
        self._w = np.zeros(problem.n_w)
        self._lam_x = np.zeros(problem.n_w)
        self._lam_g = np.zeros(problem.lbg.size)
        self._info = np.zeros(_N_INFO)
        self._args = [self._handle] + [_pointer(a) for a in (self._w0, self._p, self._run, self._w, self._lam_x, self._lam_g, self._info)]
        library = controller_library()  # the vector checks in C (planning.c), the controller FMU's own; else numpy
        self._within = None if library is None else library.nmpc_within_magnitude
        self._finite = None if library is None else library.nmpc_all_finite
        self._w_pointer = _pointer(self._w)
        self._bounds: tuple[np.ndarray, np.ndarray] | None = None  # the runtime bounds the driver holds (None: compiled)
        # real-time iteration: the predicted initial state of the prepared QP (None: nothing prepared)
        self._x0_block = problem.layout["p"].get("x0")
        self._x0_pred: np.ndarray | None = None
        self._dx0 = np.zeros(0 if self._x0_block is None else self._x0_block.stop - self._x0_block.start)
        self.prep_ms = 0.0
        """Wall time of the last :meth:`prepare` (ms)."""
        self.retry_mode = retry_mode
        """HPIPM mode of the second attempt when a QP fails (None: no retry)."""
        self._retry = None
        if vectors.retry_options is not None:
            # the same SQP, a more robust QP: every stage its own block, twice the iterations
            self._retry = FastSolver(problem, cache_dir=cache_dir, **vectors.retry_options)
        self.setup_s = time.perf_counter() - start
        """Wall time of the construction (s), compilation included."""
        self._last_info: dict = {}
        self._last_info_array: np.ndarray | None = None  # the driver's info of the last solve, read on demand
        LOG.debug("FastSolver ready in %.3f s (cache %s)", self.setup_s, self.cache.reason)

    @property
    def last_info(self) -> dict:
        """Details of the last solve: QP iterations (total and largest), QP status, final step, backtracks."""
        info = self._last_info_array
        if info is not None:  # made from the driver's numbers when asked, not at every solve
            retry = self._last_info.get("retry")
            self._last_info = {
                "qp_iterations": int(info[2]),
                "qp_iterations_max": int(info[5]),
                "qp_status": int(info[3]),
                "step_inf": float(info[4]),
                "data_ms": float(info[6]),
                "qp_ms": float(info[7]),
                "c_ms": float(info[8]),
                "backtracks": int(info[9]),
                "min_step_length": float(info[10]),
                "workspace_reset": bool(info[11]),
            }
            if retry is not None:
                self._last_info["retry"] = retry
            self._last_info_array = None
        return self._last_info

    @last_info.setter
    def last_info(self, value: dict) -> None:
        self._last_info = value
        self._last_info_array = None

    def _set_bounds(self, bounds) -> None:
        """Hand the driver ``bounds`` (``(lbw, ubw)`` or None: the compiled ones) where they differ from what it holds."""
        if bounds is None:
            if self._bounds is not None:
                self._lib.odin_sqp_set_bounds(self._handle, None, None)
                self._bounds = None
            return
        if self._bounds is not None and (bounds[0] is self._bounds[0] or np.array_equal(bounds[0], self._bounds[0])) \
                and (bounds[1] is self._bounds[1] or np.array_equal(bounds[1], self._bounds[1])):
            return
        pr = self.problem
        try:
            lbw, ubw = (np.array(b, dtype=float).ravel() for b in bounds)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"bounds must be a pair (lbw, ubw) of {pr.n_w} numbers each: {exc}") from exc
        if lbw.size != pr.n_w or ubw.size != pr.n_w:
            raise ValueError(f"bounds have {lbw.size} and {ubw.size} entries, the problem has {pr.n_w} variables")
        for given, own, side in ((lbw, pr.lbw, "lower"), (ubw, pr.ubw, "upper")):
            free = ~np.isfinite(own)
            if not np.array_equal(given[free], own[free]):
                raise ValueError(f"{side} bounds may change only where the problem has finite ones (the controls)")
            if not np.all(np.isfinite(given[~free])):
                raise ValueError(f"{side} bounds must stay finite where the problem's are")
        if np.any(lbw > ubw):
            raise ValueError(f"bounds have a lower bound above the upper one at variable {int(np.argmax(lbw > ubw))}")
        code = self._lib.odin_sqp_set_bounds(self._handle, _pointer(lbw), _pointer(ubw))
        if code != 0:
            raise SolverError(f"the compiled NMPC driver refused the bounds ({code})")
        self._bounds = (lbw, ubw)

    def driver_entry(self) -> tuple:
        """(address of ``odin_sqp_solve``, the instance's handle, and its buffers ``run``, ``w``, ``lam_x``,
        ``lam_g``, ``info``): what a caller needs that makes the driver's call from C
        (:class:`~odin_cosim.control.native.UpdateStep`); the buffers are this instance's own."""
        address = ctypes.cast(self._lib.odin_sqp_solve, ctypes.c_void_p).value
        return address, self._handle.value, self._run, self._w, self._lam_x, self._lam_g, self._info

    def start_solve(self, warm: bool) -> None:
        """What :meth:`solve` sets before its driver call, for a caller that makes the call itself: the iteration
        budget (warm: multipliers given), no runtime bounds, no prepared QP."""
        self._set_bounds(None)
        self._x0_pred = None
        self._run[0] = self.max_iter if warm else self.cold_max_iter

    @property
    def prepared(self) -> bool:
        """Whether a QP prepared by :meth:`prepare` waits for its :meth:`feedback`."""
        return self._x0_pred is not None

    def prepare(self, p, w, *, path_rows: int | None = None, bounds=None) -> bool:
        """Real-time iteration, preparation phase: linearize at ``w`` for the parameters ``p`` before the state is known.

        ``p`` holds the predicted initial state in its ``x0`` block and
        everything else of the coming update; ``w`` is the linearization point
        (the shifted previous solution, its ``X_0`` that predicted state).  The
        QP data (the costly evaluation of the model and its sensitivities),
        its loading into HPIPM and the partially condensed matrices are done
        here; :meth:`feedback` then solves the QP with the measured state.
        Returns False (nothing prepared) when the data are not finite or the
        inputs are beyond :data:`MAX_MAGNITUDE`.  A :meth:`solve` in between
        discards the prepared QP.  Its time is :attr:`prep_ms`.
        """
        pr = self.problem
        if self._x0_block is None:
            raise SolverError("the real-time iteration needs a problem with an 'x0' parameter block")
        if path_rows is not None and (isinstance(path_rows, bool) or not isinstance(path_rows, (int, np.integer)) or path_rows < 0):
            raise ValueError(f"path_rows={path_rows!r} must be None or an integer >= 0")
        p = np.asarray(p, dtype=float).ravel()
        w = np.asarray(w, dtype=float).ravel()
        if p.size != pr.n_p or w.size != pr.n_w:
            raise ValueError(f"p has {p.size} entries and w {w.size}, the problem has {pr.n_p} and {pr.n_w}")
        self._set_bounds(bounds)
        start = time.perf_counter()
        self._x0_pred = None
        if not (np.abs(w).max() <= MAX_MAGNITUDE and np.abs(p).max() <= MAX_MAGNITUDE):
            self.prep_ms = (time.perf_counter() - start) * 1e3
            return False
        np.copyto(self._w0, w)
        np.copyto(self._p, p)
        self._run[8] = -1 if path_rows is None else int(path_rows)
        code = self._lib.odin_sqp_prepare(self._handle, _pointer(self._w0), _pointer(self._p), _pointer(self._run),
                                          _pointer(self._info))
        if code != 0:
            raise SolverError(f"the compiled NMPC driver returned {code} in its preparation (out of memory)")
        if int(self._info[0]) == 0:
            self._x0_pred = p[self._x0_block].copy()
        self.prep_ms = (time.perf_counter() - start) * 1e3
        return self._x0_pred is not None

    def feedback(self, x0) -> SolveOutput:
        """Real-time iteration, feedback phase: the prepared QP with the measured initial state ``x0``, one full step.

        The result is the one Gauss-Newton step (no line search) of a
        :meth:`solve` with ``max_iter=1`` from the linearization point with
        ``x0`` in the parameters.  ``solve_ms`` is this phase's wall time only
        (the preparation's is :attr:`prep_ms`).  Status ``"iteration_limit"``
        (one step taken; success), ``"qp_failed:..."`` or ``"non_finite"``.
        The prepared QP is used once.

        Raises
        ------
        SolverError
            Nothing is prepared.
        """
        pr = self.problem
        if self._x0_pred is None:
            raise SolverError("feedback without a prepared QP (call prepare first)")
        x0 = np.asarray(x0, dtype=float).ravel()
        if x0.size != self._dx0.size:
            raise ValueError(f"x0 has {x0.size} entries, the problem's initial state {self._dx0.size}")
        start = time.perf_counter()
        np.subtract(x0, self._x0_pred, out=self._dx0)
        self._x0_pred = None
        if not np.all(np.isfinite(self._dx0)):
            self.last_info = {"qp_iterations": 0, "qp_status": -1, "reason": "non-finite"}
            return SolveOutput(self._w0.copy(), np.zeros(pr.n_w), np.zeros(pr.lbg.size), False, STATUS_BAD_INPUT, 0.0, 0)
        code = self._lib.odin_sqp_feedback(self._handle, _pointer(self._dx0), _pointer(self._w), _pointer(self._lam_x),
                                           _pointer(self._lam_g), _pointer(self._info))
        if code != 0:
            raise SolverError(f"the compiled NMPC driver returned {code} in its feedback")
        solve_ms = (time.perf_counter() - start) * 1e3
        info = self._info
        status_code = int(info[0])
        w = self._w.copy()
        if status_code == 0:
            success = bool(np.isfinite(w).all())
            status = STATUS_MAX_ITER if success else STATUS_NON_FINITE
        elif status_code == 2:
            success, status = False, f"{STATUS_QP_FAILED}:{_HPIPM_STATUS.get(int(info[3]), int(info[3]))}"
        else:
            success, status = False, STATUS_NON_FINITE
        self._last_info = {}
        self._last_info_array = info.copy()
        return SolveOutput(w=w, lam_x=self._lam_x.copy(), lam_g=self._lam_g.copy(), success=success, status=status,
                           solve_ms=solve_ms, iterations=1)

    def solve(self, p, w0, lam_x0=None, lam_g0=None, *, path_rows: int | None = None, bounds=None) -> SolveOutput:
        """Solve for parameters ``p`` from the initial guess ``w0`` (see the class notes).

        ``bounds`` (optional): ``(lbw, ubw)`` of this solve instead of the
        problem's, e.g. a thruster bounded to 0 N after a known fault.  They may
        differ from the problem's only at its bounded variables (the controls),
        where they must be finite.  The compiled code is the same: the driver
        takes them at run time (and keeps them, unchanged, for the next solve
        that passes the same; a solve without ``bounds`` has the compiled ones).

        ``path_rows`` (optional) gives HPIPM only the first ``path_rows`` path
        constraints of every stage (for the tracking OCP: the clearance rows of
        the nearest obstacles, which come first); the others get no
        multiplier and are not linearized, but still count in the merit
        function.  For rows that cannot bind (an obstacle out of reach over the
        horizon) the solution is the same, for less work per QP.  None: every
        row.  A retry after a failed QP uses every row.
        """
        pr = self.problem
        if path_rows is not None and (isinstance(path_rows, bool) or not isinstance(path_rows, (int, np.integer)) or path_rows < 0):
            raise ValueError(f"path_rows={path_rows!r} must be None or an integer >= 0")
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
        self._set_bounds(bounds)
        start = time.perf_counter()
        # one pass per vector: NaN fails the comparison too
        within = self._within
        if not (within(w0.ctypes.data, w0.size, MAX_MAGNITUDE) and within(p.ctypes.data, p.size, MAX_MAGNITUDE)
                if within is not None else np.abs(w0).max() <= MAX_MAGNITUDE and np.abs(p).max() <= MAX_MAGNITUDE):
            return self.bad_input(p, w0)
        self._x0_pred = None  # the driver discards a prepared QP
        np.copyto(self._w0, w0)
        np.copyto(self._p, p)
        self._run[0] = self.max_iter if lam_g0 is not None else self.cold_max_iter
        self._run[8] = -1 if path_rows is None else int(path_rows)
        code = self._lib.odin_sqp_solve(*self._args)
        if code != 0:
            raise SolverError(f"the compiled NMPC driver returned {code} (bad argument or out of memory)")
        return self.outcome(p, w0, bounds, start)

    def accepted(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(w, lam_x, lam_g), copies of the buffers of the driver's last solve, for a caller that made its calls
        itself (:meth:`start_solve`, :meth:`driver_entry`) and accepted their results: :meth:`outcome`'s arrays,
        without its status (the caller checked it)."""
        self._last_info = {}
        self._last_info_array = self._info.copy()
        self._x0_pred = None
        return self._w.copy(), self._lam_x.copy(), self._lam_g.copy()

    def bad_input(self, p, w0) -> SolveOutput:
        """The failed :class:`SolveOutput` of inputs beyond :data:`MAX_MAGNITUDE` or not finite (nothing solved)."""
        pr = self.problem
        finite = bool(np.all(np.isfinite(w0)) and np.all(np.isfinite(p)))
        self.last_info = {"qp_iterations": 0, "qp_status": -1, "reason": "non-finite" if not finite else "too large"}
        return SolveOutput(np.array(w0, dtype=float), np.zeros(pr.n_w), np.zeros(pr.lbg.size), False,
                           STATUS_BAD_INPUT, 0.0, 0)

    def outcome(self, p, w0, bounds, start: float) -> SolveOutput:
        """The :class:`SolveOutput` of the driver's solve just made from ``p`` and ``w0`` (its buffers read as
        :meth:`solve` leaves them; ``start`` its :func:`time.perf_counter`): the status, and after a failed QP
        the robust retry.  :meth:`solve` ends with it, and so does a caller that made the driver's call itself
        (:class:`~odin_cosim.control.native.UpdateStep`)."""
        info = self._info
        solve_ms = (time.perf_counter() - start) * 1e3
        status_code = int(info[0])
        status = _STATUS[status_code]
        if status_code == 2:
            status = f"{STATUS_QP_FAILED}:{_HPIPM_STATUS.get(int(info[3]), int(info[3]))}"
        w = self._w.copy()
        success = status_code in (0, 1) and bool(self._finite(self._w_pointer, w.size) if self._finite is not None
                                                 else np.isfinite(w).all())
        if status_code in (0, 1) and not success:
            status = STATUS_NON_FINITE
        self._last_info = {}
        self._last_info_array = info.copy()
        iterations = int(info[1])
        if status_code == 2 and self._retry is not None:
            # a QP the fast mode could not solve: one cold attempt in the robust mode
            again = self._retry.solve(p, w0, bounds=bounds)
            again.status = f"retried_{self.retry_mode}:{again.status}"
            again.solve_ms += solve_ms
            again.iterations += iterations
            self._last_info = {"retry": self._retry.last_info}
            return again
        return SolveOutput(
            w=w,
            lam_x=self._lam_x.copy(),
            lam_g=self._lam_g.copy(),
            success=success,
            status=status,
            solve_ms=solve_ms,
            iterations=iterations,
        )


DEFAULT_OPTIONS: dict = {
    name: parameter.default
    for name, parameter in inspect.signature(FastSolver.__init__).parameters.items()
    if parameter.kind is inspect.Parameter.KEYWORD_ONLY and name != "cache_dir"
}
"""The options of :class:`FastSolver` and their defaults (from its signature, their one home)."""
