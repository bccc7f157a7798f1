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
KKT point of the NLP, so with enough iterations the solution is IPOPT's; in
closed loop the solver runs a fixed small number of iterations per control
step warm-started from the shifted previous solution (real-time iteration when
``max_iter=1``).

Structure
---------
The QP is handed to HPIPM (Riccati-based interior point for OCP-structured
QPs) in its stage-wise form.  The NLP is block-ordered ``[X, U, S]`` and the
held inputs and the input-rate penalty couple stages, so the solver works on a
*lifted* stage-wise vector ``z``:

* stage ``k`` state ``[X_k, xi_k]`` where ``xi_k`` (k = 1..N-1) is a copy of the
  input used before (``U_{k-1}``) or held (``U_{n_c-1}``), with copy dynamics
  ``xi_{k+1} = U_k`` or ``xi_k``; stage 0 and N have just ``X_k``;
* stage ``k`` control ``[U_k (k < n_c), S_k]``;
* a clearance row on ``X_{k+1}`` with slack ``S_k`` is moved to stage ``k`` by
  substituting the linearized dynamics (``C = G_z - G_x J``), so each row
  touches one stage only;
* the initial-state rows ``X_0 = x0`` become equal bounds on ``X_0``.

Everything is derived from the NLP's own expressions: rows are classified by
their Jacobian sparsity, the cost is split into its additive terms and each
term assigned to the earliest stage holding all its variables, and the
per-stage dynamics are checked to be the same function so that one compiled
copy serves every stage.  The functions the iteration evaluates (the QP
gradient, constraint Jacobians, residuals and bounds) are generated to C,
compiled with ``gcc -O2`` and cached (:mod:`odin_cosim.control.codegen_cache`).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from odin_cosim.control.codegen_cache import CacheResult, load_or_build
from odin_cosim.control.ocp import NLPProblem
from odin_cosim.control.solvers import SOLVERS, SolveOutput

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
_HPIPM_DEFAULTS = {"mode": "speed", "iter_max": 40, "tol_stat": 1e-7, "tol_eq": 1e-8, "tol_ineq": 1e-8, "tol_comp": 1e-8}


# --------------------------------------------------------------------------- structure


@dataclass
class _Structure:
    """The stage-wise lifted layout of the NLP."""

    n: int  # horizon N
    nxs: list  # lifted state size per stage, N+1
    nus: list  # lifted control size per stage, N+1 (last 0)
    ngs: list  # path rows per stage, N+1
    x_off: list  # z offset of stage k's state
    u_off: list  # z offset of stage k's control
    n_z: int
    z_src: np.ndarray  # w index held by each z entry
    w_primary: np.ndarray  # z index of each w entry's primary location
    loc: list  # per stage: dict w index -> z index
    init_rows: np.ndarray  # g rows X_0[i] - x0[i]
    init_vars: np.ndarray  # their w variables
    dyn_rows: list  # per stage k: g rows of X_{k+1} in state order (nx_plant)
    dyn_vars: list  # per stage k: sorted w deps except X_{k+1}
    next_vars: list  # per stage k: w indices of X_{k+1}
    copy_src: list  # per stage k: z indices (stage k) copied into xi_{k+1}, or []
    path_rows: list  # per stage k: g rows placed at stage k
    path_vars: list  # per stage k: sorted w deps at stage k
    path_subst: list  # per stage k: bool, rows also depend on X_{k+1}
    terms: list  # per stage: list of SX cost terms


def _dependencies(expr: ca.SX, w: ca.SX) -> list[np.ndarray]:
    sp = ca.jacobian_sparsity(expr, w)
    spt = sp.T
    colind, row = np.array(spt.colind()), np.array(spt.row())
    return [row[colind[i] : colind[i + 1]] for i in range(expr.numel())]


def _additive_terms(expr: ca.SX) -> list[ca.SX]:
    terms, stack = [], [(expr, 1.0)]
    while stack:
        e, sign = stack.pop()
        if e.is_op(ca.OP_ADD):
            stack += [(e.dep(0), sign), (e.dep(1), sign)]
        elif e.is_op(ca.OP_SUB):
            stack += [(e.dep(0), sign), (e.dep(1), -sign)]
        elif e.is_op(ca.OP_NEG):
            stack.append((e.dep(0), -sign))
        else:
            terms.append(e if sign > 0 else -e)
    return terms


def _unsupported(what: str) -> ValueError:
    return ValueError(f"FastSolver supports the tracking OCP's structure only: {what}")


def _analyse(problem: NLPProblem) -> _Structure:
    """Stage-wise lifted layout of ``problem``; ValueError if it does not fit."""
    lay = problem.layout["w"]
    if set(lay) != {"X", "U", "S"}:
        raise _unsupported(f"variable blocks {sorted(lay)!r} are not ['S', 'U', 'X']")
    n, n_c, n_in = problem.n_intervals, problem.n_controls, problem.n_input
    x_sl, u_sl, s_sl = lay["X"], lay["U"], lay["S"]
    nx = (x_sl.stop - x_sl.start) // (n + 1)
    if (x_sl.stop - x_sl.start) != nx * (n + 1) or (u_sl.stop - u_sl.start) != n_c * n_in:
        raise _unsupported("block sizes do not match the horizon")
    if (s_sl.stop - s_sl.start) != n:
        raise _unsupported(f"{s_sl.stop - s_sl.start} slacks for {n} intervals")
    X = lambda k: np.arange(x_sl.start + k * nx, x_sl.start + (k + 1) * nx)  # noqa: E731
    U = lambda j: np.arange(u_sl.start + j * n_in, u_sl.start + (j + 1) * n_in)  # noqa: E731
    S = lambda k: np.array([s_sl.start + k])  # noqa: E731
    held = lambda k: min(k, n_c - 1)  # noqa: E731  (input used on interval k)

    # lifted layout
    nxs, nus, x_off, u_off, loc, z_src = [], [], [], [], [], []
    off = 0
    for k in range(n + 1):
        stage = {}
        x_off.append(off)
        for v in X(k):
            stage[int(v)] = off
            z_src.append(int(v))
            off += 1
        if 1 <= k <= n - 1:
            for v in U(held(k - 1)):
                stage[int(v)] = off
                z_src.append(int(v))
                off += 1
        nxs.append(off - x_off[-1])
        u_off.append(off)
        if k < n:
            if k < n_c:
                for v in U(k):
                    stage[int(v)] = off
                    z_src.append(int(v))
                    off += 1
            for v in S(k):
                stage[int(v)] = off
                z_src.append(int(v))
                off += 1
        nus.append(off - u_off[-1])
        loc.append(stage)
    z_src = np.array(z_src)
    w_primary = np.full(problem.n_w, -1)
    for z in range(len(z_src) - 1, -1, -1):  # the first (primary) location wins
        w_primary[z_src[z]] = z
    # primary = location at the stage of its own block: X_k, U_j, S_k at stages k, j, k
    for j in range(n_c):
        for i, v in enumerate(U(j)):
            w_primary[v] = u_off[j] + i
    if np.any(w_primary < 0):
        raise _unsupported("a variable has no stage")

    # copy dynamics: xi_{k+1} copies U_k (primary at k) or xi_k
    copy_src = []
    for k in range(n):
        if 1 <= k + 1 <= n - 1:
            copy_src.append([loc[k][int(v)] for v in U(held(k))])
        else:
            copy_src.append([])

    # rows of g
    nlp = problem.nlp
    w, g = nlp["x"], nlp["g"]
    deps = _dependencies(g, w)
    eq = problem.lbg == problem.ubg
    jac = ca.jacobian(g, w)
    x_of = {int(v): (k, i) for k in range(n + 1) for i, v in enumerate(X(k))}

    def unit(row: int, var: int) -> bool:
        entry = jac[row, var]
        return entry.is_constant() and float(ca.DM(entry)) == 1.0

    init_rows, init_vars = [], []
    dyn = [dict() for _ in range(n)]
    others = []
    for r, d in enumerate(deps):
        d = [int(v) for v in d]
        xs = [x_of[v] for v in d if v in x_of]
        top = max((k for k, _ in xs), default=-1)
        if eq[r] and len(d) == 1 and top == 0 and unit(r, d[0]):
            init_rows.append(r)
            init_vars.append(d[0])
            continue
        if eq[r] and top >= 1:
            nxt = [v for v in d if v in x_of and x_of[v][0] == top]
            rest = [v for v in d if v not in nxt]
            if len(nxt) == 1 and unit(r, nxt[0]) and all(v in loc[top - 1] for v in rest):
                i = x_of[nxt[0]][1]
                if i in dyn[top - 1]:
                    raise _unsupported(f"two dynamics rows for state {i} of stage {top}")
                dyn[top - 1][i] = r
                continue
        others.append((r, d))
    if sorted(init_vars) != sorted(int(v) for v in X(0)):
        raise _unsupported("the initial-state rows X_0 = x0 were not found")
    if np.any(np.isfinite(problem.lbw[init_vars])) or np.any(np.isfinite(problem.ubw[init_vars])):
        raise _unsupported("X_0 has variable bounds besides the initial-state rows")
    dyn_rows, dyn_vars, next_vars = [], [], []
    for k in range(n):
        if sorted(dyn[k]) != list(range(nx)):
            raise _unsupported(f"the dynamics rows of interval {k} were not found")
        rows = [dyn[k][i] for i in range(nx)]
        dv = sorted({int(v) for r in rows for v in deps[r]} - set(int(v) for v in X(k + 1)))
        dyn_rows.append(np.array(rows))
        dyn_vars.append(np.array(dv, dtype=int))
        next_vars.append(X(k + 1))

    path_rows = [[] for _ in range(n + 1)]
    path_subst = [False] * (n + 1)
    for r, d in others:
        placed = False
        for k in range(n + 1):
            if all(v in loc[k] for v in d):
                if path_subst[k]:
                    raise _unsupported(f"row {r} mixes direct and substituted rows at stage {k}")
                path_rows[k].append(r)
                placed = True
                break
        if not placed:
            for k in range(n):
                nxt = set(int(v) for v in X(k + 1))
                if all(v in loc[k] or v in nxt for v in d):
                    if path_rows[k] and not path_subst[k]:
                        raise _unsupported(f"row {r} mixes direct and substituted rows at stage {k}")
                    path_rows[k].append(r)
                    path_subst[k] = True
                    placed = True
                    break
        if not placed:
            raise _unsupported(f"constraint row {r} couples more than two stages")
    path_vars = []
    for k in range(n + 1):
        nxt = set(int(v) for v in X(k + 1)) if k < n else set()
        pv = sorted({int(v) for r in path_rows[k] for v in deps[r]} - nxt)
        path_vars.append(np.array(pv, dtype=int))

    # cost terms by stage
    terms = _additive_terms(nlp["f"])
    term_deps = _dependencies(ca.vertcat(*terms), w) if terms else []
    stage_terms = [[] for _ in range(n + 1)]
    for t, d in zip(terms, term_deps):
        if len(d) == 0:
            continue
        for k in range(n + 1):
            if all(int(v) in loc[k] for v in d):
                stage_terms[k].append(t)
                break
        else:
            raise _unsupported("a cost term couples variables of non-adjacent stages")

    ngs = [len(r) for r in path_rows]
    return _Structure(
        n=n,
        nxs=nxs,
        nus=nus,
        ngs=ngs,
        x_off=x_off,
        u_off=u_off,
        n_z=len(z_src),
        z_src=z_src,
        w_primary=w_primary,
        loc=loc,
        init_rows=np.array(init_rows),
        init_vars=np.array(init_vars),
        dyn_rows=dyn_rows,
        dyn_vars=dyn_vars,
        next_vars=next_vars,
        copy_src=copy_src,
        path_rows=[np.array(r, dtype=int) for r in path_rows],
        path_vars=path_vars,
        path_subst=path_subst,
        terms=stage_terms,
    )
