"""Structure analysis of the tracking NLP for the fast solver.

Classifies the NLP's rows and cost terms by stage, lifts the coupled inputs
into stage states, and builds the CasADi functions of the QP data that the
compiled driver evaluates (see :mod:`odin_cosim.control.fast_solver`).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from odin_cosim.control.ocp import NLPProblem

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


@dataclass(frozen=True)
class _Blocks:
    """The variable blocks of the tracking NLP: ``X_0..X_N``, ``U_0..U_{Nc-1}``, ``S_0..S_{N-1}``."""

    n: int  # horizon N
    n_c: int  # control horizon
    n_in: int  # inputs per interval
    nx: int  # states per stage
    x_start: int
    u_start: int
    s_start: int

    @classmethod
    def of(cls, problem: NLPProblem) -> "_Blocks":
        """The blocks of ``problem``; ValueError if they do not fit the tracking OCP."""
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
        return cls(n, n_c, n_in, nx, x_sl.start, u_sl.start, s_sl.start)

    def X(self, k: int) -> np.ndarray:  # noqa: N802 (the block's name)
        """w indices of the state of stage ``k``."""
        return np.arange(self.x_start + k * self.nx, self.x_start + (k + 1) * self.nx)

    def U(self, j: int) -> np.ndarray:  # noqa: N802
        """w indices of the free input ``j``."""
        return np.arange(self.u_start + j * self.n_in, self.u_start + (j + 1) * self.n_in)

    def S(self, k: int) -> np.ndarray:  # noqa: N802
        """w index of the slack of interval ``k``."""
        return np.array([self.s_start + k])

    def held(self, k: int) -> int:
        """The free input used on interval ``k``."""
        return min(k, self.n_c - 1)


def _lifted_layout(b: _Blocks, n_w: int) -> dict:
    """Stage sizes, offsets, the z entry of every w variable per stage, and the copy dynamics."""
    n = b.n
    nxs, nus, x_off, u_off, loc, z_src = [], [], [], [], [], []
    off = 0
    for k in range(n + 1):
        stage = {}
        x_off.append(off)
        held_input = b.U(b.held(k - 1)) if 1 <= k <= n - 1 else []
        for v in [*b.X(k), *held_input]:
            stage[int(v)] = off
            z_src.append(int(v))
            off += 1
        nxs.append(off - x_off[-1])
        u_off.append(off)
        if k < n:
            for v in [*(b.U(k) if k < b.n_c else []), *b.S(k)]:
                stage[int(v)] = off
                z_src.append(int(v))
                off += 1
        nus.append(off - u_off[-1])
        loc.append(stage)
    z_src = np.array(z_src)
    # primary location: the first one, i.e. the stage of the variable's own block
    # (X_k, U_j, S_k at stages k, j, k); the copies xi come later
    w_primary = np.full(n_w, -1)
    for z in range(len(z_src) - 1, -1, -1):
        w_primary[z_src[z]] = z
    if np.any(w_primary < 0):
        raise _unsupported("a variable has no stage")
    # copy dynamics: xi_{k+1} copies U_k (primary at k) or xi_k
    copy_src = [[loc[k][int(v)] for v in b.U(b.held(k))] if 1 <= k + 1 <= n - 1 else [] for k in range(n)]
    return dict(nxs=nxs, nus=nus, x_off=x_off, u_off=u_off, n_z=len(z_src), z_src=z_src, w_primary=w_primary,
                loc=loc, copy_src=copy_src)


def _classify_rows(problem: NLPProblem, b: _Blocks, loc: list, deps: list) -> tuple[list, list, list, list]:
    """(initial-state rows, their variables, dynamics rows per interval by state, the other rows with their deps)."""
    nlp = problem.nlp
    w, g = nlp["x"], nlp["g"]
    eq = problem.lbg == problem.ubg
    x_of = {int(v): (k, i) for k in range(b.n + 1) for i, v in enumerate(b.X(k))}

    deps = [[int(v) for v in d] for d in deps]
    tops = [max((x_of[v][0] for v in d if v in x_of), default=-1) for d in deps]
    blocks: dict[int, tuple[dict, ca.SX]] = {}

    def unit(row: int, var: int) -> bool:
        """Whether d g[row] / d w[var] is the constant 1, for ``var`` in the state of the row's last stage.

        The Jacobian of the rows of one last stage in that stage's state, once
        per stage (the whole Jacobian would differentiate every interval's dynamics).
        """
        top = tops[row]
        if top not in blocks:
            rows = [r for r, t in enumerate(tops) if t == top]
            blocks[top] = ({r: i for i, r in enumerate(rows)}, ca.jacobian(g[rows], w[b.X(top).tolist()]))
        position, jac = blocks[top]
        entry = jac[position[row], var - int(b.X(top)[0])]
        return entry.is_constant() and float(ca.DM(entry)) == 1.0

    init_rows, init_vars = [], []
    dyn = [dict() for _ in range(b.n)]
    others = []
    for r, d in enumerate(deps):
        top = tops[r]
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
    if sorted(init_vars) != sorted(int(v) for v in b.X(0)):
        raise _unsupported("the initial-state rows X_0 = x0 were not found")
    if np.any(np.isfinite(problem.lbw[init_vars])) or np.any(np.isfinite(problem.ubw[init_vars])):
        raise _unsupported("X_0 has variable bounds besides the initial-state rows")
    return init_rows, init_vars, dyn, others


def _dynamics_rows(b: _Blocks, dyn: list, deps: list) -> dict:
    """Per interval: the dynamics rows in state order, their variables but ``X_{k+1}``, and ``X_{k+1}``."""
    dyn_rows, dyn_vars, next_vars = [], [], []
    for k in range(b.n):
        if sorted(dyn[k]) != list(range(b.nx)):
            raise _unsupported(f"the dynamics rows of interval {k} were not found")
        rows = [dyn[k][i] for i in range(b.nx)]
        dv = sorted({int(v) for r in rows for v in deps[r]} - set(int(v) for v in b.X(k + 1)))
        dyn_rows.append(np.array(rows))
        dyn_vars.append(np.array(dv, dtype=int))
        next_vars.append(b.X(k + 1))
    return dict(dyn_rows=dyn_rows, dyn_vars=dyn_vars, next_vars=next_vars)


def _path_rows(b: _Blocks, loc: list, deps: list, others: list) -> dict:
    """The other rows placed at the stage whose variables they use (substituting ``X_{k+1}`` where needed)."""
    n = b.n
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
                nxt = set(int(v) for v in b.X(k + 1))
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
        nxt = set(int(v) for v in b.X(k + 1)) if k < n else set()
        pv = sorted({int(v) for r in path_rows[k] for v in deps[r]} - nxt)
        path_vars.append(np.array(pv, dtype=int))
    return dict(path_rows=[np.array(r, dtype=int) for r in path_rows], path_vars=path_vars, path_subst=path_subst)


def _stage_terms(problem: NLPProblem, n: int, loc: list) -> list:
    """The cost's additive terms, by the stage whose variables they use."""
    nlp = problem.nlp
    w = nlp["x"]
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
    return stage_terms


def _analyse(problem: NLPProblem) -> _Structure:
    """Stage-wise lifted layout of ``problem``; ValueError if it does not fit."""
    b = _Blocks.of(problem)
    layout = _lifted_layout(b, problem.n_w)
    loc = layout["loc"]
    deps = _dependencies(problem.nlp["g"], problem.nlp["x"])
    init_rows, init_vars, dyn, others = _classify_rows(problem, b, loc, deps)
    dynamics = _dynamics_rows(b, dyn, deps)
    path = _path_rows(b, loc, deps, others)
    terms = _stage_terms(problem, b.n, loc)
    ngs = [len(r) for r in path["path_rows"]]
    return _Structure(n=b.n, ngs=ngs, init_rows=np.array(init_rows), init_vars=np.array(init_vars), terms=terms,
                      **layout, **dynamics, **path)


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
    merit: ca.Function  # (w, p) -> (cost, l1 constraint violation)
    layout: _Layout
    hessian: np.ndarray  # constant QP Hessian in z order (dense)
    core_instructions: int


_STAGE_PARTS = {"dynamics": ("A", "B", "b"), "path": ("C", "D", "lg", "ug", "gx")}
"""The outputs of each part of a stage's blocks (see :func:`_stage_function`)."""


def _stage_function(problem: NLPProblem, st: _Structure, k: int, nx: int, sparsities: list,
                    part: str) -> ca.Function | None:
    """One part of the dense QP blocks of stage ``k`` from its core outputs, as straight-line SX code.

    Inputs: the dynamics residual and Jacobian (``k < N``), then the path
    functions' values and Jacobians (where stage ``k`` has path rows), with the
    sparsities given.  Outputs, dense and column-major: ``A, B, b`` of
    ``dx_{k+1} = A dx_k + B du_k + b`` (the lifted input copies included),
    then ``C, D, lg, ug`` of the path rows (moved to stage ``k`` by
    substituting the linearized dynamics) and, when substituted, their
    Jacobian ``gx`` in ``X_{k+1}`` (for the multipliers).  Selecting the
    variables, negating and densifying here, instead of in the MX graph,
    leaves no sparse products or copies between the core calls.

    ``part`` ``"dynamics"`` gives ``A, B, b`` (inputs: the dynamics residual
    and Jacobian only), ``"path"`` the path rows' blocks (every input); None
    where the stage has no such blocks.  The dynamics part does not depend on
    the obstacle count, so its code is shared between problem shapes
    (:mod:`~odin_cosim.control.codegen_split`); the blocks are the same
    expressions as those of one function of both parts.
    """
    ins = [ca.SX.sym(f"in{i}", sp) for i, sp in enumerate(sparsities)]
    ncol = st.nxs[k] + st.nus[k]
    c0 = st.x_off[k]
    outs, names, it = [], [], iter(ins)
    jac = r = None
    if k < st.n:
        r, jv = next(it), next(it)
        sel = _selection(len(st.dyn_vars[k]), ncol, [(j, st.loc[k][int(v)] - c0) for j, v in enumerate(st.dyn_vars[k])])
        jac = ca.mtimes(jv, sel)  # d r / d z_k
        n_copy = st.nxs[k + 1] - nx
        gap, rhs = jac, -r
        if n_copy:
            copy = -_selection(n_copy, ncol, [(i, zi - c0) for i, zi in enumerate(st.copy_src[k])])
            gap = ca.vertcat(jac, ca.SX(copy))
            rhs = ca.vertcat(-r, ca.SX.zeros(n_copy))
        # gap dz_k + dx_{k+1} = rhs  ->  dx_{k+1} = A dx_k + B du_k + b
        outs += [-gap[:, : st.nxs[k]], -gap[:, st.nxs[k] :], rhs]
        names += ["A", "B", "b"]
    if len(st.path_rows[k]):
        rows = st.path_rows[k]
        h, gv, gx = next(it), next(it), next(it)
        sel = _selection(len(st.path_vars[k]), ncol, [(j, st.loc[k][int(v)] - c0) for j, v in enumerate(st.path_vars[k])])
        row = ca.mtimes(gv, sel)
        shift = 0
        if st.path_subst[k]:
            row = row - ca.mtimes(gx, jac)
            shift = ca.mtimes(gx, r)
        lo = ca.DM(np.where(np.isfinite(problem.lbg[rows]), problem.lbg[rows], 0.0)) - h + shift
        hi = ca.DM(np.where(np.isfinite(problem.ubg[rows]), problem.ubg[rows], 0.0)) - h + shift
        outs += [row[:, : st.nxs[k]], row[:, st.nxs[k] :], lo, hi]
        names += ["C", "D", "lg", "ug"]
        if st.path_subst[k]:
            outs.append(gx)
            names.append("gx")
    kept = [(ca.vec(ca.densify(o)), name) for o, name in zip(outs, names) if name in _STAGE_PARTS[part]]
    if not kept:
        return None
    inputs = ins[:2] if part == "dynamics" else ins
    return ca.Function(f"stage_{part}", inputs, [o for o, _ in kept], [f"in{i}" for i in range(len(inputs))],
                       [name for _, name in kept])


def _dynamics_cores(problem: NLPProblem, st: _Structure, nx: int) -> tuple[list, dict, dict, dict]:
    """(the dynamics function of every interval, shared when identical; their residual-only and full cores;
    the parameters each core reads).

    A core is ``(core, pre)`` of :func:`_hoisted_core`, keyed by the id of the
    shared dynamics function.  Its parameter input holds only the entries of
    ``p`` the dynamics read (``p[params[id]]``: the current and the model's
    parameters), so that its code does not depend on where the other blocks
    (the obstacles) sit in ``p``: another obstacle count compiles to the same
    core (:mod:`~odin_cosim.control.codegen_split`).  The intervals are
    compared before their Jacobians are formed, so the Jacobian is built once
    per distinct dynamics.
    """
    nlp = problem.nlp
    w, p, g = nlp["x"], nlp["p"], nlp["g"]
    dyn = []
    for k in range(st.n):
        v = ca.SX.sym("v", len(st.dyn_vars[k]))
        xn = ca.SX.sym("xn", nx)
        rows = st.dyn_rows[k]
        expr = ca.substitute(
            g[rows.tolist()] - ca.DM(problem.lbg[rows]),
            ca.vertcat(w[st.dyn_vars[k].tolist()], w[st.next_vars[k].tolist()]),
            ca.vertcat(v, xn),
        )
        dyn.append(ca.Function("dyn", [v, xn, p], [expr], ["v", "xn", "p"], ["r"]))
    dyn = _dedupe(dyn)
    residuals: dict[int, tuple] = {}
    cores: dict[int, tuple] = {}
    params: dict[int, np.ndarray] = {}
    for k, fn in enumerate(dyn):
        if id(fn) in cores:
            continue
        v, xn, _ = fn.sx_in()
        expr = fn.call(fn.sx_in())[0]
        jn = ca.jacobian(expr, xn)
        if not (jn.is_constant() and np.allclose(np.array(ca.DM(jn)), np.eye(nx))):
            raise _unsupported(f"the dynamics of interval {k} are not explicit in X_{k + 1}")
        used = np.unique(np.concatenate([np.zeros(0, dtype=int), *_dependencies(expr, p)])).astype(int)
        pd = ca.SX.sym("pd", len(used))
        expr = ca.substitute(expr, p[used.tolist()], pd)
        jac = ca.jacobian(expr, v, {"allow_forward": False})
        index = len(cores)
        params[id(fn)] = used
        residuals[id(fn)] = _hoisted_core(f"odin_res_{index}", [v, xn], [expr], pd, ["v", "xn"], ["r"])
        cores[id(fn)] = _hoisted_core(f"odin_dyn_{index}", [v, xn], [expr, jac], pd, ["v", "xn"], ["r", "j"])
    return dyn, residuals, cores, params


def _path_functions(problem: NLPProblem, st: _Structure, nx: int) -> tuple[list, dict]:
    """(the path function of every stage, None where it has no path rows; their value-only variants by id)."""
    nlp = problem.nlp
    w, p, g = nlp["x"], nlp["p"], nlp["g"]
    path = []
    for k in range(st.n + 1):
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
        outputs = [expr, ca.jacobian(expr, v), ca.jacobian(expr, xn)]
        path.append(ca.Function("path", [v, xn, p], outputs, ["v", "xn", "p"], ["h", "gv", "gx"]))
    present = _renamed(_dedupe([f for f in path if f is not None]), "odin_path")
    it = iter(present)
    path = [next(it) if f is not None else None for f in path]
    path_h_fns: dict[int, ca.Function] = {}
    for fn in present:
        sx_in = fn.sx_in()
        path_h_fns[id(fn)] = ca.Function(fn.name() + "_h", sx_in, [fn.call(sx_in)[0]], ["v", "xn", "p"], ["h"])
    return path, path_h_fns


def _lifted_cost(problem: NLPProblem, st: _Structure) -> tuple[np.ndarray, ca.Function, ca.Function]:
    """(the constant Hessian in z order, ``odin_cost_grad(z, p)``, ``odin_cost(z, p)``) of the lifted cost."""
    nlp = problem.nlp
    w, p = nlp["x"], nlp["p"]
    # lifted cost: sum of stage terms with stage-local variables
    z = ca.SX.sym("z", st.n_z)
    f_lift = ca.SX(0)
    for k in range(st.n + 1):
        if not st.terms[k]:
            continue
        vars_k = sorted(st.loc[k])
        f_lift += ca.substitute(ca.sum1(ca.vertcat(*st.terms[k])), w[vars_k], z[[st.loc[k][v] for v in vars_k]])
    hess, grad = ca.hessian(f_lift, z)
    if not hess.is_constant():
        raise _unsupported("the cost is not quadratic (its Hessian depends on the variables)")
    hess = np.array(ca.densify(ca.DM(hess)))
    cost_grad = ca.Function("odin_cost_grad", [z, p], [grad], ["z", "p"], ["q"])
    cost_value = ca.Function("odin_cost", [z, p], [f_lift], ["z", "p"], ["f"])
    return hess, cost_grad, cost_value


def _init_function(problem: NLPProblem, st: _Structure, nx: int) -> tuple[np.ndarray, np.ndarray, ca.Function]:
    """(the initial-state rows and variables in state order, ``odin_init(x0, p)``: their g values)."""
    nlp = problem.nlp
    w, p, g = nlp["x"], nlp["p"], nlp["g"]
    order = np.argsort(st.init_vars)
    init_rows, init_vars = st.init_rows[order], st.init_vars[order]
    if not np.array_equal([st.w_primary[v] for v in init_vars], np.arange(nx)):
        raise _unsupported("X_0 is not the first stage state")
    v0 = ca.SX.sym("x0", nx)
    init_fn = ca.Function(
        "odin_init", [v0, p], [ca.substitute(g[init_rows.tolist()], w[init_vars.tolist()], v0)], ["x0", "p"], ["g"]
    )
    return init_rows, init_vars, init_fn


def _build_functions(problem: NLPProblem, st: _Structure) -> _Functions:
    """The CasADi functions of the QP data and the merit, for the compiled driver, from the structure ``st``."""
    n = st.n
    nx = len(st.next_vars[0])
    dyn, residuals, cores, core_params = _dynamics_cores(problem, st, nx)
    path, path_h_fns = _path_functions(problem, st, nx)
    hess, cost_grad, cost_value = _lifted_cost(problem, st)
    init_rows, init_vars, init_fn = _init_function(problem, st, nx)

    # the flat QP data in MX, calling the cores
    W = ca.MX.sym("w", problem.n_w)
    P = ca.MX.sym("p", problem.n_p)
    Z = W[st.z_src.tolist()]
    core_p = {key: P[used.tolist()] for key, used in core_params.items()}
    pre_vals = {key: (pre(core_p[key]) if pre is not None else None) for key, (_, pre) in cores.items()}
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
    dyn_res, path_h = [None] * n, [None] * (n + 1)
    stage_fns, stage_args = [], []
    for k in range(n + 1):
        args, xn = [], None
        if k < n:
            xn = W[st.next_vars[k].tolist()]
            core, _ = cores[id(dyn[k])]
            extra = [] if pre_vals[id(dyn[k])] is None else [pre_vals[id(dyn[k])]]
            r, jv = core(W[st.dyn_vars[k].tolist()], xn, core_p[id(dyn[k])], *extra)
            dyn_res[k] = r
            args += [(r, core.sparsity_out(0)), (jv, core.sparsity_out(1))]
        if path[k] is not None:
            outs = path[k](W[st.path_vars[k].tolist()], xn if st.path_subst[k] else ca.MX(0, 1), P)
            path_h[k] = outs[0]
            args += [(o, path[k].sparsity_out(i)) for i, o in enumerate(outs)]
        stage_fns.append([_stage_function(problem, st, k, nx, [sp for _, sp in args], part) for part in _STAGE_PARTS])
        stage_args.append([a for a, _ in args])
    for i, part in enumerate(_STAGE_PARTS):  # each part's distinct functions, named odin_stage_<part>_<j>
        present = iter(_renamed(_dedupe([f[i] for f in stage_fns if f[i] is not None]), f"odin_stage_{part}"))
        for fns in stage_fns:
            fns[i] = next(present) if fns[i] is not None else None
    for k in range(n + 1):
        for fn in stage_fns[k]:
            if fn is None:
                continue
            blocks = fn(*stage_args[k][: fn.n_in()])
            for name, block in zip(fn.name_out(), blocks):
                if name == "gx":
                    gx_parts.append(block)
                else:
                    put(name, k, block)
    lb_const = np.full(st.n_z, 0.0)
    ub_const = np.full(st.n_z, 0.0)
    for v, zi in enumerate(st.w_primary):
        lb_const[zi] = problem.lbw[v] if np.isfinite(problem.lbw[v]) else 0.0
        ub_const[zi] = problem.ubw[v] if np.isfinite(problem.ubw[v]) else 0.0
    g0 = init_fn(W[init_vars.tolist()], P)
    lbz_off = put(None, 0, ca.vertcat(ca.DM(problem.lbg[init_rows]) - g0, ca.DM(lb_const[nx:]) - Z[nx:]))
    ubz_off = put(None, 0, ca.vertcat(ca.DM(problem.ubg[init_rows]) - g0, ca.DM(ub_const[nx:]) - Z[nx:]))
    gx_off = put(None, 0, ca.vertcat(*gx_parts) if gx_parts else ca.MX(0, 1))
    # the merit function's value at w comes with the QP data, from the residuals computed above
    merit_at_w = ca.vertcat(cost_value(Z, P), _violation(problem, st, g0, init_rows, dyn_res, path_h))
    qp_data = ca.Function("odin_qp_data", [W, P], [ca.vertcat(*pieces), merit_at_w], ["w", "p"], ["qp", "merit"])
    merit = _merit_function(problem, st, W, P, Z, cost_value, residuals, core_params, dyn, path, path_h_fns, g0,
                            init_rows)
    layout = _Layout(q=q_off, lbz=lbz_off, ubz=ubz_off, gx=gx_off, size=size, **lay)
    instr = sum(c.n_instructions() for c, _ in cores.values())
    return _Functions(qp_data=qp_data, merit=merit, layout=layout, hessian=hess, core_instructions=instr)


def _violation(problem, st, g0, init_rows, dyn_res, path_h):
    """l1 norm of the NLP's constraint violation from its residuals.

    ``dyn_res[k]`` are the dynamics residuals of interval k, ``path_h[k]`` the
    path-constraint values placed at stage k (None where there are none).
    """
    viol = ca.sum1(ca.fabs(g0 - ca.DM(problem.lbg[init_rows])))
    for r in dyn_res:
        viol += ca.sum1(ca.fabs(r))
    for k, h in enumerate(path_h):
        if h is None:
            continue
        rows = st.path_rows[k]
        lo, hi = problem.lbg[rows], problem.ubg[rows]
        for i in range(len(rows)):
            if np.isfinite(lo[i]) and lo[i] == hi[i]:
                viol += ca.fabs(h[i] - lo[i])
                continue
            if np.isfinite(lo[i]):
                viol += ca.fmax(lo[i] - h[i], 0.0)
            if np.isfinite(hi[i]):
                viol += ca.fmax(h[i] - hi[i], 0.0)
    return viol


def _merit_function(problem, st, W, P, Z, cost_value, residuals, core_params, dyn, path, path_h_fns, g0,
                    init_rows) -> ca.Function:
    """``odin_merit(w, p) -> (f, v)``: the NLP's cost and the l1 norm of its constraint violation.

    Built from residual-only variants of the per-stage functions (their
    parameter-only subexpressions hoisted and evaluated once per call), so its
    code stays small; the same formula as the ``merit`` output of the QP data.
    """
    n = st.n
    core_p = {key: P[used.tolist()] for key, used in core_params.items()}
    pre_vals = {key: (pre(core_p[key]) if pre is not None else None) for key, (_, pre) in residuals.items()}
    dyn_res = []
    for k in range(n):
        core, _ = residuals[id(dyn[k])]
        extra = [] if pre_vals[id(dyn[k])] is None else [pre_vals[id(dyn[k])]]
        dyn_res.append(core(W[st.dyn_vars[k].tolist()], W[st.next_vars[k].tolist()], core_p[id(dyn[k])], *extra))
    path_h = [None] * (n + 1)
    for k in range(n + 1):
        if path[k] is None:
            continue
        xn = W[st.next_vars[k].tolist()] if st.path_subst[k] else ca.MX(0, 1)
        path_h[k] = path_h_fns[id(path[k])](W[st.path_vars[k].tolist()], xn, P)
    viol = _violation(problem, st, g0, init_rows, dyn_res, path_h)
    return ca.Function("odin_merit", [W, P], [cost_value(Z, P), viol], ["w", "p"], ["f", "v"])


# --------------------------------------------------------------------------- C driver

