"""The acados side of ``odin-cosim bench --peer acados``: run by the peer environment's Python, not imported.

Reads one JSON document on standard input (written by
:func:`odin_cosim.cosim.peer_bench.peer_problem`): the tracking OCP's settings
and every update of a closed loop of ours (initial state, reference, obstacles
in the slots, the move before).  Builds the same OCP with acados
(``acados_template``: discrete RK4 dynamics from this package's own model,
Gauss-Newton nonlinear least squares, the clearance rows soft, HPIPM on the
partially condensed QP) once as SQP and once as SQP-RTI, replays the updates
(each solver warm from its own previous solution) and writes the wall time of
every ``solve()`` as JSON on standard output.  Imports only numpy, casadi,
acados_template and :mod:`odin_cosim.model.dynamics` (found through the
``package_root`` of the document), so it runs beside the peer's own CasADi.
"""

from __future__ import annotations

import json
import os
import sys
import time

__all__: list[str] = []


def _model(doc, ca, np, dynamics):
    from acados.acados_template import AcadosModel

    nx, nu, m = 12, 8, int(doc["slots"])
    x = ca.SX.sym("x", nx + nu)  # plant state and the move before (the rate penalty's and the hold's xi)
    u = ca.SX.sym("u", nu)
    p = ca.SX.sym("p", nu + 3 * m + m + 3)  # u_ref, centres, radii, current
    u_ref, centers, radii, v_c = p[:nu], ca.reshape(p[nu:nu + 3 * m], 3, m), p[nu + 3 * m:nu + 4 * m], p[nu + 4 * m:]
    params = ca.DM(doc["params"])
    step = dynamics.rk4_function(dynamics.ode_function(saturate=False), nu)
    h = doc["sample_time"] / doc["rk4_substeps"]
    xn = x[:nx]
    for _ in range(doc["rk4_substeps"]):
        xn = step(xn, u, v_c, params, h)
    model = AcadosModel()
    model.name = "odin_peer"
    model.x, model.u, model.p = x, u, p
    model.disc_dyn_expr = ca.vertcat(xn, u)
    model.cost_y_expr = ca.vertcat(x[0:6], u - u_ref, u - x[nx:])
    model.cost_y_expr_e = ca.vertcat(x[0:6], x[:nx])
    pos = x[0:3]
    rows = [ca.sqrt(ca.sumsqr(pos - centers[:, j]) + 1e-9) - radii[j] for j in range(m)]
    model.con_h_expr = ca.vertcat(*rows, u - x[nx:]) if doc["hold"] else ca.vertcat(*rows)
    model.con_h_expr_e = ca.vertcat(*rows)
    return model


def _solver(doc, ca, np, dynamics, kind: str, directory: str):
    from acados.acados_template import AcadosOcp, AcadosOcpSolver

    nx, nu, m, n = 12, 8, int(doc["slots"]), int(doc["horizon"])
    ocp = AcadosOcp()
    ocp.model = _model(doc, ca, np, dynamics)
    ocp.dims.N = n
    ocp.solver_options.tf = n * doc["sample_time"]
    ocp.cost.cost_type = ocp.cost.cost_type_e = "NONLINEAR_LS"
    q = np.diag([doc["position_weight"]] * 3 + [doc["angle_weight"]] * 3)
    ocp.cost.W = 2.0 * np.diag(np.r_[np.diag(q), [doc["input_weight"]] * nu, [doc["rate_weight"]] * nu])
    w_e = np.zeros((18, 18))
    w_e[:6, :6], w_e[6:, 6:] = q, np.asarray(doc["terminal_weight"])
    ocp.cost.W_e = 2.0 * w_e
    ocp.cost.yref, ocp.cost.yref_e = np.zeros(6 + 2 * nu), np.zeros(18)
    ocp.constraints.idxbu = np.arange(nu)
    ocp.constraints.lbu, ocp.constraints.ubu = -np.full(nu, doc["thrust_limit"]), np.full(nu, doc["thrust_limit"])
    ocp.constraints.x0 = np.zeros(nx + nu)
    big = 1e9
    clear = doc["vehicle_radius"] + doc["required"]
    nh = nu if doc["hold"] else 0
    ocp.constraints.lh = np.r_[np.full(m, clear), np.full(nh, -big)]
    ocp.constraints.uh = np.r_[np.full(m, big), np.full(nh, big)]
    ocp.constraints.lh_e, ocp.constraints.uh_e = np.full(m, clear), np.full(m, big)
    ocp.constraints.idxsh, ocp.constraints.idxsh_e = np.arange(m), np.arange(m)
    for side in ("", "_e"):
        setattr(ocp.cost, "zl" + side, np.full(m, doc["slack_l1"]))
        setattr(ocp.cost, "zu" + side, np.zeros(m))
        setattr(ocp.cost, "Zl" + side, np.full(m, 2.0 * doc["slack_l2"]))
        setattr(ocp.cost, "Zu" + side, np.zeros(m))
    ocp.parameter_values = np.zeros(nu + 4 * m + 3)
    opts = ocp.solver_options
    opts.integrator_type = "DISCRETE"
    opts.hessian_approx = "GAUSS_NEWTON"
    opts.qp_solver = "PARTIAL_CONDENSING_HPIPM"
    opts.qp_solver_cond_N = int(doc["cond_n"])
    opts.nlp_solver_type = kind
    # HPIPM as ours runs it: mode "speed", tolerance 1e-3 on every residual (odin_cosim.control.fast_solver)
    opts.hpipm_mode = "SPEED"
    opts.qp_tol = float(doc["qp_tol"])
    if kind == "SQP":
        opts.nlp_solver_max_iter = int(doc["sqp_max_iter"])
    ocp.code_export_directory = os.path.join(directory, kind.lower())
    solver = AcadosOcpSolver(ocp, json_file=os.path.join(directory, kind.lower() + ".json"), verbose=False)
    return solver


def _replay(doc, solver, np, n: int, m: int, n_c: int):
    nu, big = 8, 1e9
    clear = doc["vehicle_radius"] + doc["required"]
    times, statuses, qp_iters, inner = [], [], [], []
    # the hold: u_k = u_{n_c - 1} from n_c on (xi_k is u_{k-1}); no clearance row on the fixed X_0
    nh = nu if doc["hold"] else 0
    for k in range(n):
        hold = np.zeros(nh) if k >= n_c else np.full(nh, -big)
        first = np.full(m, -big) if k == 0 else np.full(m, clear)
        solver.constraints_set(k, "lh", np.r_[first, hold])
        solver.constraints_set(k, "uh", np.r_[np.full(m, big), np.zeros(nh) if k >= n_c else np.full(nh, big)])
    for upd in doc["updates"]:
        x0 = np.r_[upd["x0"], upd["u_prev"]]
        solver.set(0, "lbx", x0)
        solver.set(0, "ubx", x0)
        p = np.r_[upd["u_ref"], np.ravel(upd["centers"]), upd["radii"], upd["v_c"]]
        ref = np.asarray(upd["ref"])
        for k in range(n):
            solver.set(k, "p", p)
            solver.set(k, "yref", np.r_[ref[k], np.zeros(2 * nu)])
        solver.set(n, "p", p)
        solver.set(n, "yref", np.r_[ref[n], upd["x_terminal"]])
        start = time.perf_counter()
        status = solver.solve()
        times.append((time.perf_counter() - start) * 1e3)
        statuses.append(int(status))
        qp_iters.append(int(np.sum(solver.get_stats("qp_iter"))))
        inner.append(float(np.ravel(solver.get_stats("time_tot"))[0]) * 1e3)
    return times, statuses, qp_iters, inner


def main() -> int:
    doc = json.load(sys.stdin)
    sys.path.insert(0, doc["package_root"])
    import casadi as ca
    import numpy as np

    from odin_cosim.model import dynamics

    n, m, n_c = int(doc["horizon"]), int(doc["slots"]), int(doc["control_horizon"])
    out = {"acados_casadi": ca.__version__, "solvers": {}}
    for kind in ("SQP", "SQP_RTI"):
        start = time.perf_counter()
        solver = _solver(doc, ca, np, dynamics, kind, doc["build_dir"])
        build_s = time.perf_counter() - start
        times, statuses, qp_iters, inner = _replay(doc, solver, np, n, m, n_c)
        out["solvers"][kind] = {"solve_ms": times, "status": statuses, "build_s": build_s, "qp_iter": qp_iters,
                                "time_tot_ms": inner,
                                "first_move": solver.get(0, "u").tolist()}
    json.dump(out, sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
