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
import string
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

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
    # primary location: the first one, i.e. the stage of the variable's own block
    # (X_k, U_j, S_k at stages k, j, k); the copies xi come later
    w_primary = np.full(problem.n_w, -1)
    for z in range(len(z_src) - 1, -1, -1):
        w_primary[z_src[z]] = z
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


# --------------------------------------------------------------------------- functions


def _dedupe(fns: list[ca.Function]) -> list[ca.Function]:
    """Replace functions whose serialization is equal by one shared object."""
    seen: dict[str, ca.Function] = {}
    out = []
    for fn in fns:
        key = fn.serialize()
        out.append(seen.setdefault(key, fn))
    return out


def _renamed(fns: list[ca.Function], prefix: str) -> list[ca.Function]:
    """Give every distinct function a unique name ``prefix_i`` (shared objects stay shared)."""
    names: dict[int, ca.Function] = {}
    out = []
    for fn in fns:
        if id(fn) not in names:
            sx_in = fn.sx_in()
            names[id(fn)] = ca.Function(f"{prefix}_{len(names)}", sx_in, fn.call(sx_in), fn.name_in(), fn.name_out())
        out.append(names[id(fn)])
    return out


def _selection(rows: int, cols: int, pairs) -> ca.DM:
    """Constant sparse matrix with ones at ``pairs`` (row, col)."""
    r = [int(a) for a, _ in pairs]
    c = [int(b) for _, b in pairs]
    return ca.DM(ca.Sparsity.triplet(rows, cols, r, c), 1.0)


def _hoisted_core(
    name: str, inputs: list, outputs: list, p: ca.SX, in_names, out_names
) -> tuple[ca.Function, ca.Function | None]:
    """Core function with its parameter-only subexpressions hoisted into a separate function.

    Returns ``(core, pre)``: ``pre(p) -> s`` is evaluated once per QP and
    ``core(*inputs, p, s)`` per stage; ``pre`` is None when nothing is hoisted.
    """
    flat = ca.vertcat(*[ca.vec(o) for o in outputs])
    try:
        flat2, syms, pars = ca.extract_parametric(flat, p)
    except (AttributeError, RuntimeError):  # older CasADi
        syms, pars = [], []
    if not syms:
        return ca.Function(name, [*inputs, p], outputs, [*in_names, "p"], out_names), None
    s = ca.vertcat(*syms)
    outs, start = [], 0
    for o in outputs:
        n = o.numel()
        outs.append(ca.reshape(flat2[start : start + n], o.size1(), o.size2()))
        start += n
    core = ca.Function(name, [*inputs, p, s], outs, [*in_names, "p", "s"], out_names)
    pre = ca.Function(name + "_pre", [p], [ca.vertcat(*pars)], ["p"], ["s"])
    return core, pre


@dataclass
class _Layout:
    """Offsets of the per-stage QP blocks in the flat vector ``qp_data`` returns."""

    A: list
    B: list
    b: list
    C: list
    D: list
    lg: list
    ug: list
    q: int
    lbz: int
    ubz: int
    gx: int
    size: int


@dataclass
class _Functions:
    qp_data: ca.Function  # (w, p) -> flat QP data, see _Layout
    layout: _Layout
    hessian: np.ndarray  # constant QP Hessian in z order (dense)
    core_instructions: int


def _build_functions(problem: NLPProblem, st: _Structure) -> _Functions:
    nlp = problem.nlp
    w, p, g = nlp["x"], nlp["p"], nlp["g"]
    n = st.n
    nx = len(st.next_vars[0])

    # dynamics cores, one per interval, shared when identical
    dyn = []
    for k in range(n):
        v = ca.SX.sym("v", len(st.dyn_vars[k]))
        xn = ca.SX.sym("xn", nx)
        rows = st.dyn_rows[k]
        expr = ca.substitute(
            g[rows.tolist()] - ca.DM(problem.lbg[rows]),
            ca.vertcat(w[st.dyn_vars[k].tolist()], w[st.next_vars[k].tolist()]),
            ca.vertcat(v, xn),
        )
        jn = ca.jacobian(expr, xn)
        if not (jn.is_constant() and np.allclose(np.array(ca.DM(jn)), np.eye(nx))):
            raise _unsupported(f"the dynamics of interval {k} are not explicit in X_{k + 1}")
        jac = ca.jacobian(expr, v, {"allow_forward": False})
        dyn.append(ca.Function("dyn", [v, xn, p], [expr, jac], ["v", "xn", "p"], ["r", "j"]))
    dyn = _dedupe(dyn)
    cores: dict[int, tuple] = {}
    for fn in dyn:
        if id(fn) not in cores:
            sx_in = fn.sx_in()
            cores[id(fn)] = _hoisted_core(
                f"odin_dyn_{len(cores)}", sx_in[:2], fn.call(sx_in), sx_in[2], ["v", "xn"], ["r", "j"]
            )

    path = []
    for k in range(n + 1):
        rows = st.path_rows[k]
        if len(rows) == 0:
            path.append(None)
            continue
        v = ca.SX.sym("v", len(st.path_vars[k]))
        xn = ca.SX.sym("xn", nx if st.path_subst[k] else 0)
        old = [w[st.path_vars[k].tolist()]]
        if st.path_subst[k]:
            old.append(w[st.next_vars[k].tolist()])
        expr = ca.substitute(g[rows.tolist()], ca.vertcat(*old), ca.vertcat(v, xn))
        path.append(
            ca.Function(
                "path",
                [v, xn, p],
                [expr, ca.jacobian(expr, v), ca.jacobian(expr, xn)],
                ["v", "xn", "p"],
                ["h", "gv", "gx"],
            )
        )
    present = _renamed(_dedupe([f for f in path if f is not None]), "odin_path")
    it = iter(present)
    path = [next(it) if f is not None else None for f in path]

    # lifted cost: sum of stage terms with stage-local variables
    z = ca.SX.sym("z", st.n_z)
    f_lift = ca.SX(0)
    for k in range(n + 1):
        if not st.terms[k]:
            continue
        vars_k = sorted(st.loc[k])
        f_lift += ca.substitute(ca.sum1(ca.vertcat(*st.terms[k])), w[vars_k], z[[st.loc[k][v] for v in vars_k]])
    hess, grad = ca.hessian(f_lift, z)
    if not hess.is_constant():
        raise _unsupported("the cost is not quadratic (its Hessian depends on the variables)")
    hess = np.array(ca.densify(ca.DM(hess)))
    cost_grad = ca.Function("odin_cost_grad", [z, p], [grad], ["z", "p"], ["q"])

    order = np.argsort(st.init_vars)
    init_rows, init_vars = st.init_rows[order], st.init_vars[order]
    if not np.array_equal([st.w_primary[v] for v in init_vars], np.arange(nx)):
        raise _unsupported("X_0 is not the first stage state")
    v0 = ca.SX.sym("x0", nx)
    init_fn = ca.Function(
        "odin_init", [v0, p], [ca.substitute(g[init_rows.tolist()], w[init_vars.tolist()], v0)], ["x0", "p"], ["g"]
    )

    # the flat QP data in MX, calling the cores
    W = ca.MX.sym("w", problem.n_w)
    P = ca.MX.sym("p", problem.n_p)
    Z = W[st.z_src.tolist()]
    pre_vals = {key: (pre(P) if pre is not None else None) for key, (_, pre) in cores.items()}
    pieces, size = [], 0
    lay = {name: [None] * (n + 1) for name in ("A", "B", "b", "C", "D", "lg", "ug")}

    def put(name: str | None, k: int, expr) -> int:
        nonlocal size
        vec = ca.vec(ca.densify(expr))
        if name is not None:
            lay[name][k] = size
        pieces.append(vec)
        size += vec.numel()
        return size - vec.numel()

    q_off = put(None, 0, cost_grad(Z, P))
    gx_parts = []
    for k in range(n + 1):
        ncol = st.nxs[k] + st.nus[k]
        c0 = st.x_off[k]
        jac = r = xn = None
        if k < n:
            nxn = st.nxs[k + 1]
            xn = W[st.next_vars[k].tolist()]
            core, _ = cores[id(dyn[k])]
            extra = [] if pre_vals[id(dyn[k])] is None else [pre_vals[id(dyn[k])]]
            r, jv = core(W[st.dyn_vars[k].tolist()], xn, P, *extra)
            sel = _selection(
                len(st.dyn_vars[k]), ncol, [(j, st.loc[k][int(v)] - c0) for j, v in enumerate(st.dyn_vars[k])]
            )
            jac = ca.mtimes(jv, sel)  # d r / d z_k
            n_copy = nxn - nx
            gap = jac
            rhs = -r
            if n_copy:
                copy = -_selection(n_copy, ncol, [(i, zi - c0) for i, zi in enumerate(st.copy_src[k])])
                gap = ca.vertcat(jac, ca.MX(copy))
                rhs = ca.vertcat(-r, ca.MX.zeros(n_copy))
            # gap dz_k + dx_{k+1} = rhs  ->  dx_{k+1} = A dx_k + B du_k + b
            put("A", k, -gap[:, : st.nxs[k]])
            put("B", k, -gap[:, st.nxs[k] :])
            put("b", k, rhs)
        if path[k] is not None:
            rows = st.path_rows[k]
            sel = _selection(
                len(st.path_vars[k]), ncol, [(j, st.loc[k][int(v)] - c0) for j, v in enumerate(st.path_vars[k])]
            )
            h, gv, gx = path[k](W[st.path_vars[k].tolist()], xn if st.path_subst[k] else ca.MX(0, 1), P)
            row = ca.mtimes(gv, sel)
            shift = 0
            if st.path_subst[k]:
                row = row - ca.mtimes(gx, jac)
                shift = ca.mtimes(gx, r)
                gx_parts.append(ca.vec(ca.densify(gx)))
            lo = ca.DM(np.where(np.isfinite(problem.lbg[rows]), problem.lbg[rows], 0.0)) - h + shift
            hi = ca.DM(np.where(np.isfinite(problem.ubg[rows]), problem.ubg[rows], 0.0)) - h + shift
            put("C", k, row[:, : st.nxs[k]])
            put("D", k, row[:, st.nxs[k] :])
            put("lg", k, lo)
            put("ug", k, hi)
    lb_const = np.full(st.n_z, 0.0)
    ub_const = np.full(st.n_z, 0.0)
    for v, zi in enumerate(st.w_primary):
        lb_const[zi] = problem.lbw[v] if np.isfinite(problem.lbw[v]) else 0.0
        ub_const[zi] = problem.ubw[v] if np.isfinite(problem.ubw[v]) else 0.0
    g0 = init_fn(W[init_vars.tolist()], P)
    lbz_off = put(None, 0, ca.vertcat(ca.DM(problem.lbg[init_rows]) - g0, ca.DM(lb_const[nx:]) - Z[nx:]))
    ubz_off = put(None, 0, ca.vertcat(ca.DM(problem.ubg[init_rows]) - g0, ca.DM(ub_const[nx:]) - Z[nx:]))
    gx_off = put(None, 0, ca.vertcat(*gx_parts) if gx_parts else ca.MX(0, 1))
    qp_data = ca.Function("odin_qp_data", [W, P], [ca.vertcat(*pieces)], ["w", "p"], ["qp"])
    layout = _Layout(q=q_off, lbz=lbz_off, ubz=ubz_off, gx=gx_off, size=size, **lay)
    instr = sum(c.n_instructions() for c, _ in cores.values())
    return _Functions(qp_data=qp_data, layout=layout, hessian=hess, core_instructions=instr)


# --------------------------------------------------------------------------- C driver

_DRIVER = r"""
/* ------------------------------------------------------------------------
 * odin-cosim fast NMPC driver: Gauss-Newton SQP iterations, each solving the
 * stage-wise QP with HPIPM (optionally partially condensed).  CasADi external
 * calling convention:  odin_sqp(w0, p, opts) -> (w, lam_x, lam_g, info).
 * The QP data come from the generated odin_qp_data above.  Not reentrant:
 * one solve at a time per loaded copy of this library.
 * ---------------------------------------------------------------------- */
#include <stdlib.h>
#include <string.h>
#include <math.h>
#include "hpipm_d_ocp_qp_dim.h"
#include "hpipm_d_ocp_qp.h"
#include "hpipm_d_ocp_qp_sol.h"
#include "hpipm_d_ocp_qp_ipm.h"
#include "hpipm_d_part_cond.h"
#include <time.h>

static double odin_now(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

#define ODIN_N $N
#define ODIN_NW $NW
#define ODIN_NP $NP
#define ODIN_NG $NG
#define ODIN_NZ $NZ
#define ODIN_NQP $NQP
#define ODIN_NXP $NXP
#define ODIN_OFF_Q $OFF_Q
#define ODIN_OFF_LBZ $OFF_LBZ
#define ODIN_OFF_UBZ $OFF_UBZ
#define ODIN_OFF_GX $OFF_GX
#define ODIN_N_OPTS 12
#define ODIN_N_INFO 10

$ARRAYS

static int odin_ready = 0, odin_n2 = 0;
static struct d_ocp_qp_dim odin_dim, odin_dim2;
static struct d_ocp_qp odin_qp, odin_qp2;
static struct d_ocp_qp_sol odin_sol, odin_sol2;
static struct d_ocp_qp_ipm_arg odin_arg;
static struct d_ocp_qp_ipm_ws odin_ws;
static struct d_part_cond_qp_arg odin_pc_arg;
static struct d_part_cond_qp_ws odin_pc_ws;
static int odin_block[ODIN_N + 1];
static double odin_opt_cache[ODIN_N_OPTS];
static double *odin_data = 0, *odin_dz = 0, *odin_tmp = 0;
static casadi_real *odin_wk = 0;
static casadi_int *odin_iwk = 0;
static const casadi_real **odin_argv = 0;
static casadi_real **odin_resv = 0;

static void *odin_alloc(hpipm_size_t size) {
  void *ptr = 0;
  if (posix_memalign(&ptr, 64, size ? size : 64) != 0) return 0;
  memset(ptr, 0, size ? size : 64);
  return ptr;
}

static int odin_setup(const double *opts) {
  int k, n2 = (int) opts[5];
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  static int nx[ODIN_N + 1], nu[ODIN_N + 1], nbx[ODIN_N + 1], nbu[ODIN_N + 1], ng[ODIN_N + 1], ns[ODIN_N + 1];
  for (k = 0; k <= ODIN_N; ++k) {
    nx[k] = odin_nx[k]; nu[k] = odin_nu[k]; nbx[k] = odin_nbx[k]; nbu[k] = odin_nbu[k];
    ng[k] = odin_ng[k]; ns[k] = 0;
  }
  odin_qp_data_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  odin_argv = (const casadi_real **) odin_alloc(sizeof(casadi_real *) * (sz_arg > 2 ? sz_arg : 2));
  odin_resv = (casadi_real **) odin_alloc(sizeof(casadi_real *) * (sz_res > 1 ? sz_res : 1));
  odin_iwk = (casadi_int *) odin_alloc(sizeof(casadi_int) * (sz_iw + 1));
  odin_wk = (casadi_real *) odin_alloc(sizeof(casadi_real) * (sz_w + 1));
  odin_data = (double *) odin_alloc(sizeof(double) * ODIN_NQP);
  odin_dz = (double *) odin_alloc(sizeof(double) * ODIN_NZ);
  odin_tmp = (double *) odin_alloc(sizeof(double) * (4 * ODIN_NZ + 64));
  if (!odin_argv || !odin_resv || !odin_iwk || !odin_wk || !odin_data || !odin_dz || !odin_tmp) return 1;

  d_ocp_qp_dim_create(ODIN_N, &odin_dim, odin_alloc(d_ocp_qp_dim_memsize(ODIN_N)));
  d_ocp_qp_dim_set_all(nx, nu, nbx, nbu, ng, ns, &odin_dim);
  d_ocp_qp_dim_set_nbxe(0, odin_nbx[0], &odin_dim);
  d_ocp_qp_create(&odin_dim, &odin_qp, odin_alloc(d_ocp_qp_memsize(&odin_dim)));
  d_ocp_qp_sol_create(&odin_dim, &odin_sol, odin_alloc(d_ocp_qp_sol_memsize(&odin_dim)));

  /* constant parts: Hessian, bound indices, masks */
  for (k = 0; k <= ODIN_N; ++k) {
    d_ocp_qp_set_Q(k, (double *) (odin_hess + odin_off_Q[k]), &odin_qp);
    if (odin_nu[k]) {
      d_ocp_qp_set_S(k, (double *) (odin_hess + odin_off_S[k]), &odin_qp);
      d_ocp_qp_set_R(k, (double *) (odin_hess + odin_off_R[k]), &odin_qp);
    }
    if (odin_nbx[k]) {
      d_ocp_qp_set_idxbx(k, (int *) (odin_idxbx + odin_off_bx[k]), &odin_qp);
    }
    if (odin_nbu[k]) {
      d_ocp_qp_set_idxbu(k, (int *) (odin_idxbu + odin_off_bu[k]), &odin_qp);
    }
  }
  d_ocp_qp_set_idxbxe(0, (int *) odin_idxbx, &odin_qp);

  {
    struct d_ocp_qp_dim *sdim = &odin_dim;
    int mode = (int) opts[6];
    int iter_max = (int) opts[2], ric = (int) opts[7], one = 1, zero = 0;
    double tol = opts[3], tol_comp = opts[4];
    if (n2 >= 1 && n2 < ODIN_N) {
      odin_n2 = n2;
      d_part_cond_qp_compute_block_size(ODIN_N, n2, odin_block);
      d_ocp_qp_dim_create(n2, &odin_dim2, odin_alloc(d_ocp_qp_dim_memsize(n2)));
      d_part_cond_qp_compute_dim(&odin_dim, odin_block, &odin_dim2);
      d_part_cond_qp_arg_create(n2, &odin_pc_arg, odin_alloc(d_part_cond_qp_arg_memsize(n2)));
      d_part_cond_qp_arg_set_default(&odin_pc_arg);
      d_part_cond_qp_arg_set_ric_alg(ric, &odin_pc_arg);
      d_part_cond_qp_arg_set_comp_dual_sol_eq(1, &odin_pc_arg);
      d_part_cond_qp_arg_set_comp_dual_sol_ineq(1, &odin_pc_arg);
      d_part_cond_qp_ws_create(&odin_dim, odin_block, &odin_dim2, &odin_pc_arg, &odin_pc_ws,
        odin_alloc(d_part_cond_qp_ws_memsize(&odin_dim, odin_block, &odin_dim2, &odin_pc_arg)));
      d_ocp_qp_create(&odin_dim2, &odin_qp2, odin_alloc(d_ocp_qp_memsize(&odin_dim2)));
      d_ocp_qp_sol_create(&odin_dim2, &odin_sol2, odin_alloc(d_ocp_qp_sol_memsize(&odin_dim2)));
      sdim = &odin_dim2;
    } else {
      odin_n2 = 0;
    }
    d_ocp_qp_ipm_arg_create(sdim, &odin_arg, odin_alloc(d_ocp_qp_ipm_arg_memsize(sdim)));
    d_ocp_qp_ipm_arg_set_default((enum hpipm_mode) mode, &odin_arg);
    d_ocp_qp_ipm_arg_set_iter_max(&iter_max, &odin_arg);
    d_ocp_qp_ipm_arg_set_tol_stat(&tol, &odin_arg);
    d_ocp_qp_ipm_arg_set_tol_eq(&tol, &odin_arg);
    d_ocp_qp_ipm_arg_set_tol_ineq(&tol, &odin_arg);
    d_ocp_qp_ipm_arg_set_tol_comp(&tol_comp, &odin_arg);
    if (opts[9] > 0) {
      double mu0 = opts[9];
      d_ocp_qp_ipm_arg_set_mu0(&mu0, &odin_arg);
    }
    d_ocp_qp_ipm_arg_set_ric_alg(&ric, &odin_arg);
    d_ocp_qp_ipm_arg_set_comp_dual_sol_eq(&one, &odin_arg);
    d_ocp_qp_ipm_arg_set_comp_res_exit(&one, &odin_arg);
    d_ocp_qp_ipm_arg_set_warm_start(&zero, &odin_arg);
    d_ocp_qp_ipm_ws_create(sdim, &odin_arg, &odin_ws, odin_alloc(d_ocp_qp_ipm_ws_memsize(sdim, &odin_arg)));
  }
  memcpy(odin_opt_cache, opts, sizeof(odin_opt_cache));
  odin_ready = 1;
  return 0;
}

/* load the QP data of the current iterate into odin_qp */
static void odin_set_qp(void) {
  int k;
  const double *d = odin_data;
  for (k = 0; k <= ODIN_N; ++k) {
    d_ocp_qp_set_q(k, (double *) (d + ODIN_OFF_Q + odin_xoff[k]), &odin_qp);
    if (odin_nu[k]) d_ocp_qp_set_r(k, (double *) (d + ODIN_OFF_Q + odin_uoff[k]), &odin_qp);
    if (k < ODIN_N) {
      d_ocp_qp_set_A(k, (double *) (d + odin_off_A[k]), &odin_qp);
      if (odin_nu[k]) d_ocp_qp_set_B(k, (double *) (d + odin_off_B[k]), &odin_qp);
      d_ocp_qp_set_b(k, (double *) (d + odin_off_b[k]), &odin_qp);
    }
    if (odin_ng[k]) {
      d_ocp_qp_set_C(k, (double *) (d + odin_off_C[k]), &odin_qp);
      if (odin_nu[k]) d_ocp_qp_set_D(k, (double *) (d + odin_off_D[k]), &odin_qp);
      d_ocp_qp_set_lg(k, (double *) (d + odin_off_lg[k]), &odin_qp);
      d_ocp_qp_set_ug(k, (double *) (d + odin_off_ug[k]), &odin_qp);
      d_ocp_qp_set_lg_mask(k, (double *) (odin_lg_mask + odin_off_gm[k]), &odin_qp);
      d_ocp_qp_set_ug_mask(k, (double *) (odin_ug_mask + odin_off_gm[k]), &odin_qp);
    }
    if (odin_nbx[k]) {
      int i;
      double *lo = odin_tmp, *hi = odin_tmp + ODIN_NZ;
      for (i = 0; i < odin_nbx[k]; ++i) {
        int z = odin_xoff[k] + odin_idxbx[odin_off_bx[k] + i];
        lo[i] = d[ODIN_OFF_LBZ + z];
        hi[i] = d[ODIN_OFF_UBZ + z];
      }
      d_ocp_qp_set_lbx(k, lo, &odin_qp);
      d_ocp_qp_set_ubx(k, hi, &odin_qp);
    }
    if (odin_nbu[k]) {
      int i;
      double *lo = odin_tmp, *hi = odin_tmp + ODIN_NZ;
      for (i = 0; i < odin_nbu[k]; ++i) {
        int z = odin_uoff[k] + odin_idxbu[odin_off_bu[k] + i];
        lo[i] = d[ODIN_OFF_LBZ + z];
        hi[i] = d[ODIN_OFF_UBZ + z];
      }
      d_ocp_qp_set_lbu(k, lo, &odin_qp);
      d_ocp_qp_set_ubu(k, hi, &odin_qp);
      d_ocp_qp_set_lbu_mask(k, (double *) (odin_lbu_mask + odin_off_bu[k]), &odin_qp);
      d_ocp_qp_set_ubu_mask(k, (double *) (odin_ubu_mask + odin_off_bu[k]), &odin_qp);
    }
  }
}

static int odin_solve_qp(int *iters) {
  int status = 0;
  if (odin_n2) {
    d_part_cond_qp_cond(&odin_qp, &odin_qp2, &odin_pc_arg, &odin_pc_ws);
    d_ocp_qp_ipm_solve(&odin_qp2, &odin_sol2, &odin_arg, &odin_ws);
    d_part_cond_qp_expand_sol(&odin_qp, &odin_sol2, &odin_sol, &odin_pc_arg, &odin_pc_ws);
  } else {
    d_ocp_qp_ipm_solve(&odin_qp, &odin_sol, &odin_arg, &odin_ws);
  }
  d_ocp_qp_ipm_get_status(&odin_ws, &status);
  d_ocp_qp_ipm_get_iter(&odin_ws, iters);
  return status;
}

/* multipliers of the NLP from the last QP (CasADi sign convention) */
static void odin_multipliers(double *lam_x, double *lam_g) {
  static double lbu[ODIN_NZ], ubu[ODIN_NZ], lbx[ODIN_NZ], ubx[ODIN_NZ], lg[ODIN_NZ], ug[ODIN_NZ], pi[ODIN_NZ];
  static double mu[ODIN_NZ];
  int k, i, r;
  if (lam_x) for (i = 0; i < ODIN_NW; ++i) lam_x[i] = 0;
  for (k = 0; k <= ODIN_N; ++k) {
    if (odin_nbu[k]) {
      d_ocp_qp_sol_get_lam_lbu(k, &odin_sol, lbu);
      d_ocp_qp_sol_get_lam_ubu(k, &odin_sol, ubu);
      for (i = 0; i < odin_nbu[k]; ++i) {
        int v = odin_bu_var[odin_off_bu[k] + i];
        if (lam_x) lam_x[v] = ubu[i] - lbu[i];
      }
    }
  }
  if (!lam_g) return;
  d_ocp_qp_sol_get_lam_lbx(0, &odin_sol, lbx);
  d_ocp_qp_sol_get_lam_ubx(0, &odin_sol, ubx);
  for (r = 0; r < ODIN_NG; ++r) lam_g[r] = 0;
  for (i = 0; i < odin_nbx[0]; ++i) lam_g[odin_init_row[i]] = ubx[i] - lbx[i];
  {
    int goff = 0;
    for (k = 0; k <= ODIN_N; ++k) {
      int j, ngk = odin_ng[k];
      if (ngk) {
        d_ocp_qp_sol_get_lam_lg(k, &odin_sol, lg);
        d_ocp_qp_sol_get_lam_ug(k, &odin_sol, ug);
        for (j = 0; j < ngk; ++j) {
          mu[j] = ug[j] - lg[j];
          lam_g[odin_path_row[odin_off_gm[k] + j]] = mu[j];
        }
      }
      if (k < ODIN_N) {
        d_ocp_qp_sol_get_pi(k, &odin_sol, pi);
        for (i = 0; i < ODIN_NXP; ++i) {
          double val = ODIN_PI_SIGN * pi[i];
          if (ngk && odin_subst[k]) {
            for (j = 0; j < ngk; ++j) val -= odin_data[ODIN_OFF_GX + goff + i * ngk + j] * mu[j];
          }
          lam_g[odin_dyn_row[k * ODIN_NXP + i]] = val;
        }
      }
      if (ngk && odin_subst[k]) goff += ngk * ODIN_NXP;
    }
  }
}

static const casadi_int odin_sp_w[] = {ODIN_NW, 1, 0, ODIN_NW, $RANGE_NW};
static const casadi_int odin_sp_p[] = {ODIN_NP, 1, 0, ODIN_NP, $RANGE_NP};
static const casadi_int odin_sp_g[] = {ODIN_NG, 1, 0, ODIN_NG, $RANGE_NG};
static const casadi_int odin_sp_opts[] = {ODIN_N_OPTS, 1, 0, ODIN_N_OPTS, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11};
static const casadi_int odin_sp_info[] = {ODIN_N_INFO, 1, 0, ODIN_N_INFO, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9};

CASADI_SYMBOL_EXPORT casadi_int odin_sqp_n_in(void) { return 3; }
CASADI_SYMBOL_EXPORT casadi_int odin_sqp_n_out(void) { return 4; }
CASADI_SYMBOL_EXPORT const casadi_int *odin_sqp_sparsity_in(casadi_int i) {
  return i == 0 ? odin_sp_w : i == 1 ? odin_sp_p : i == 2 ? odin_sp_opts : 0;
}
CASADI_SYMBOL_EXPORT const casadi_int *odin_sqp_sparsity_out(casadi_int i) {
  return i == 0 ? odin_sp_w : i == 1 ? odin_sp_w : i == 2 ? odin_sp_g : i == 3 ? odin_sp_info : 0;
}
CASADI_SYMBOL_EXPORT int odin_sqp_work(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw, casadi_int *sz_w) {
  if (sz_arg) *sz_arg = 3;
  if (sz_res) *sz_res = 4;
  if (sz_iw) *sz_iw = 0;
  if (sz_w) *sz_w = 0;
  return 0;
}

/* opts: [max_iter, tol, qp_iter_max, qp_tol, qp_tol_comp, n2, mode, ric_alg, min_iter, mu0,
 *        convergence (0 whole step, 1 first move), unused]
 * info: [status (0 converged, 1 iteration limit, 2 QP failed, 3 non-finite), sqp iterations,
 *        QP iterations (total), last QP status, last step inf-norm, largest QP iterations,
 *        ms in odin_qp_data, ms in HPIPM (incl. setting the QP), ms in total] */
CASADI_SYMBOL_EXPORT int odin_sqp(const casadi_real **arg, casadi_real **res, casadi_int *iw, casadi_real *w, int mem) {
  const double *opts = arg[2];
  double *x = res[0], step = 0.0;
  int it, k, i, max_iter, status = 1, qp_status = 0, qp_iters = 0, qp_total = 0, qp_worst = 0, min_iter;
  double tol, t0, t_data = 0.0, t_qp = 0.0, t_total = odin_now();
  (void) iw; (void) w; (void) mem;
  if (!x || !arg[0] || !arg[1] || !opts) return 1;
  if (!odin_ready || memcmp(opts + 2, odin_opt_cache + 2, 8 * sizeof(double)) != 0) {
    if (odin_ready) return 2; /* structural options are fixed at the first call */
    if (odin_setup(opts)) return 3;
  }
  max_iter = (int) opts[0];
  tol = opts[1];
  min_iter = (int) opts[8];
  memcpy(x, arg[0], sizeof(double) * ODIN_NW);
  for (it = 0; it < max_iter; ++it) {
    odin_argv[0] = x;
    odin_argv[1] = arg[1];
    odin_resv[0] = odin_data;
    t0 = odin_now();
    if (odin_qp_data(odin_argv, odin_resv, odin_iwk, odin_wk, 0)) { status = 3; break; }
    t_data += odin_now() - t0;
    for (i = 0; i < ODIN_NQP; ++i) if (!isfinite(odin_data[i])) break;
    if (i < ODIN_NQP) { status = 3; break; }
    t0 = odin_now();
    odin_set_qp();
    qp_status = odin_solve_qp(&qp_iters);
    t_qp += odin_now() - t0;
    qp_total += qp_iters;
    if (qp_iters > qp_worst) qp_worst = qp_iters;
    if (qp_status != 0) { status = 2; break; }
    for (k = 0; k <= ODIN_N; ++k) {
      d_ocp_qp_sol_get_x(k, &odin_sol, odin_dz + odin_xoff[k]);
      if (odin_nu[k]) d_ocp_qp_sol_get_u(k, &odin_sol, odin_dz + odin_uoff[k]);
    }
    step = 0.0;
    for (i = 0; i < ODIN_NW; ++i) {
      double dw = odin_dz[odin_w_primary[i]];
      if (!isfinite(dw)) break;
      if (fabs(dw) > step) step = fabs(dw);
    }
    if (i < ODIN_NW) { status = 3; break; }
    if (opts[10] > 0) { /* convergence judged on the first control move only */
      step = 0.0;
      for (i = 0; i < ODIN_NU0; ++i) {
        double dw = fabs(odin_dz[odin_w_primary[odin_u0_var[i]]]);
        if (dw > step) step = dw;
      }
    }
    for (i = 0; i < ODIN_NW; ++i) x[i] += odin_dz[odin_w_primary[i]];
    if (it + 1 >= min_iter && step <= tol) { status = 0; ++it; break; }
  }
  if (status == 0 || status == 1) odin_multipliers(res[1], res[2]);
  else {
    if (res[1]) for (i = 0; i < ODIN_NW; ++i) res[1][i] = 0;
    if (res[2]) for (i = 0; i < ODIN_NG; ++i) res[2][i] = 0;
  }
  if (res[3]) {
    double *info = res[3];
    for (i = 0; i < ODIN_N_INFO; ++i) info[i] = 0;
    info[0] = status;
    info[1] = (status <= 1) ? (it < max_iter ? it : max_iter) : it + 1;
    info[2] = qp_total;
    info[3] = qp_status;
    info[4] = step;
    info[5] = qp_worst;
    info[6] = t_data;
    info[7] = t_qp;
    info[8] = odin_now() - t_total;
  }
  return 0;
}
"""


def _c_array(name: str, values, ctype: str) -> str:
    vals = list(values)
    if not vals:
        vals = [0]
    if ctype == "double":
        body = ", ".join(repr(float(v)) for v in vals)
    else:
        body = ", ".join(str(int(v)) for v in vals)
    return f"static const {ctype} {name}[] = {{{body}}};"


def _driver_source(problem: NLPProblem, st: _Structure, fns: _Functions, pi_sign: float) -> str:
    """The C driver with the problem's tables filled in."""
    n = st.n
    nx_plant = len(st.next_vars[0])
    lay = fns.layout
    hess = fns.hessian
    # cross-stage Hessian entries would be lost: make sure there are none
    stage_of = np.empty(st.n_z, dtype=int)
    for k in range(n + 1):
        stage_of[st.x_off[k] : st.x_off[k] + st.nxs[k] + st.nus[k]] = k
    rows, cols = np.nonzero(hess)
    if np.any(stage_of[rows] != stage_of[cols]):
        raise _unsupported("the cost couples variables of different stages")
    hvals, off_q, off_s, off_r = [], [], [], []
    for k in range(n + 1):
        xs = np.arange(st.x_off[k], st.x_off[k] + st.nxs[k])
        us = np.arange(st.u_off[k], st.u_off[k] + st.nus[k])
        off_q.append(len(hvals))
        hvals += list(hess[np.ix_(xs, xs)].ravel(order="F"))
        off_s.append(len(hvals))
        hvals += list(hess[np.ix_(us, xs)].ravel(order="F"))
        off_r.append(len(hvals))
        hvals += list(hess[np.ix_(us, us)].ravel(order="F"))
    # box constraints: X_0 (equalities from the initial-state rows) and bounded controls
    idxbx, off_bx, nbx = [], [], []
    idxbu, off_bu, nbu, lbu_mask, ubu_mask, bu_var = [], [], [], [], [], []
    for k in range(n + 1):
        off_bx.append(len(idxbx))
        if k == 0:
            idxbx += list(range(st.nxs[0]))
        nbx.append(len(idxbx) - off_bx[-1])
        off_bu.append(len(idxbu))
        for i in range(st.nus[k]):
            v = int(st.z_src[st.u_off[k] + i])
            lo, hi = np.isfinite(problem.lbw[v]), np.isfinite(problem.ubw[v])
            if (lo or hi) and st.w_primary[v] == st.u_off[k] + i:
                idxbu.append(i)
                lbu_mask.append(1.0 if lo else 0.0)
                ubu_mask.append(1.0 if hi else 0.0)
                bu_var.append(v)
        nbu.append(len(idxbu) - off_bu[-1])
    # bounded variables that are not controls are not supported
    bounded = np.isfinite(problem.lbw) | np.isfinite(problem.ubw)
    if set(np.nonzero(bounded)[0].tolist()) != set(bu_var):
        raise _unsupported("only the controls of a stage may have variable bounds")
    lg_mask, ug_mask, off_gm, path_row = [], [], [], []
    for k in range(n + 1):
        off_gm.append(len(lg_mask))
        rows_k = st.path_rows[k]
        lg_mask += [1.0 if np.isfinite(v) else 0.0 for v in problem.lbg[rows_k]]
        ug_mask += [1.0 if np.isfinite(v) else 0.0 for v in problem.ubg[rows_k]]
        path_row += [int(r) for r in rows_k]
    order = np.argsort(st.init_vars)
    init_row = st.init_rows[order]
    dyn_row = np.concatenate(st.dyn_rows)
    u_start = problem.layout["w"]["U"].start
    first_move = np.arange(u_start, u_start + problem.n_input)

    def offs(name, values):
        return _c_array(name, [-1 if v is None else v for v in values], "int")

    arrays = "\n".join(
        [
            _c_array("odin_nx", st.nxs, "int"),
            _c_array("odin_nu", st.nus, "int"),
            _c_array("odin_ng", st.ngs, "int"),
            _c_array("odin_nbx", nbx, "int"),
            _c_array("odin_nbu", nbu, "int"),
            _c_array("odin_xoff", st.x_off, "int"),
            _c_array("odin_uoff", st.u_off, "int"),
            offs("odin_off_A", lay.A),
            offs("odin_off_B", lay.B),
            offs("odin_off_b", lay.b),
            offs("odin_off_C", lay.C),
            offs("odin_off_D", lay.D),
            offs("odin_off_lg", lay.lg),
            offs("odin_off_ug", lay.ug),
            _c_array("odin_hess", hvals, "double"),
            _c_array("odin_off_Q", off_q, "int"),
            _c_array("odin_off_S", off_s, "int"),
            _c_array("odin_off_R", off_r, "int"),
            _c_array("odin_idxbx", idxbx, "int"),
            _c_array("odin_off_bx", off_bx, "int"),
            _c_array("odin_idxbu", idxbu, "int"),
            _c_array("odin_off_bu", off_bu, "int"),
            _c_array("odin_lbu_mask", lbu_mask, "double"),
            _c_array("odin_ubu_mask", ubu_mask, "double"),
            _c_array("odin_bu_var", bu_var, "int"),
            _c_array("odin_lg_mask", lg_mask, "double"),
            _c_array("odin_ug_mask", ug_mask, "double"),
            _c_array("odin_off_gm", off_gm, "int"),
            _c_array("odin_path_row", path_row, "int"),
            _c_array("odin_subst", [1 if s else 0 for s in st.path_subst], "int"),
            _c_array("odin_init_row", init_row, "int"),
            _c_array("odin_dyn_row", dyn_row, "int"),
            _c_array("odin_w_primary", st.w_primary, "int"),
            _c_array("odin_u0_var", first_move, "int"),
            f"#define ODIN_NU0 {problem.n_input}",
            f"#define ODIN_PI_SIGN ({pi_sign:+.1f})",
        ]
    )
    n_g = len(problem.lbg)
    return string.Template(_DRIVER).substitute(
        N=n,
        NW=problem.n_w,
        NP=problem.n_p,
        NG=n_g,
        NZ=st.n_z,
        NQP=lay.size,
        NXP=nx_plant,
        OFF_Q=lay.q,
        OFF_LBZ=lay.lbz,
        OFF_UBZ=lay.ubz,
        OFF_GX=lay.gx,
        ARRAYS=arrays,
        RANGE_NW=", ".join(str(i) for i in range(problem.n_w)),
        RANGE_NP=", ".join(str(i) for i in range(problem.n_p)),
        RANGE_NG=", ".join(str(i) for i in range(n_g)),
    )


# --------------------------------------------------------------------------- solver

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
