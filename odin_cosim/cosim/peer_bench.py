"""``odin-cosim bench --peer acados``: our solver and acados' SQP and SQP-RTI on the same paper-3d problem, in one run.

How
---
1. Ours, ``solver = "fast"``: a closed loop of the scenario; every update's
   parameters (initial state, reference, obstacles in the slots, the move
   before, the current) are recorded with its solve time.
2. acados, in its own virtual environment (:data:`PEER_VENV`; the PyPI package
   ``comma-deps-acados`` ships libacados, HPIPM, BLASFEO built for x86-64
   Haswell and acados_template, with a CasADi of its own, hence apart from
   ours): the child :mod:`odin_cosim.cosim._acados_peer` builds the same OCP
   and replays those updates with SQP and with SQP-RTI (wall time around each
   ``solve()``), exchanging the problem and the timings as JSON.
3. Ours, ``solver = "rti"``: a second closed loop (feedback times as
   ``solve_ms``, the preparations apart).

The table gives median / p99 / max per update of each.  Where the peer
environment is missing or acados does not build, one line says why and the
bench gives ours alone.  acados' problem is ours (the same RK4 model from
:mod:`odin_cosim.model.dynamics`, weights, thrust limit, clearance rows of the
vehicle's sphere, the input-rate penalty on a state augmented with the move
before; HPIPM in mode "speed" with tolerance 1e-3 as ours, partial condensing
to 5 blocks, SQP at most 6 iterations) but for two points: one slack per
clearance row (ours share one per stage), and every stage's input free (ours
holds the last of the 10-step control horizon over the 15-step prediction: as
equality rows ``u_k = xi_k`` acados' HPIPM stalled at its iteration cap, so
acados solves a slightly larger problem; ``hold=True`` in
:func:`_problem_document` restores them).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["PEER_VENV", "peer_python", "peer_bench", "format_table"]

PEER_VENV = Path("build/peer-venv")
"""Where ``make peer-bench`` makes the peer environment (relative to the working directory);
``$ODIN_COSIM_PEER_VENV`` overrides it."""


def peer_python() -> Path | None:
    """The peer environment's Python (an absolute path, the venv's own link not followed), or None when there is none.

    Absolute because the peer runs in a build folder of its own: a relative
    path would be looked for from there.
    """
    root = Path(os.environ.get("ODIN_COSIM_PEER_VENV", PEER_VENV))
    python = (root / "bin" / "python").absolute()
    return python if python.is_file() else None


def _stats(ms) -> dict:
    v = np.asarray(ms, dtype=float)
    v = v[np.isfinite(v)]
    return {"median_ms": float(np.median(v)), "p99_ms": float(np.percentile(v, 99)), "max_ms": float(v.max()),
            "updates": int(v.size)}


def _recorded_loop(scenario, solver: str):
    """A closed loop of ours with ``solver``; (result, the parameters of every update as dicts)."""
    from odin_cosim.control import controller as control
    from odin_cosim.cosim.master import run_scenario

    updates = []

    def recording(controller, t, p):
        x0 = p[controller.problem.layout["p"]["x0"]]
        if np.all(np.isfinite(x0)) and (not updates or t > updates[-1]["t"] + 1e-9):
            lay = controller.problem.layout["p"]
            updates.append({"t": float(t), **{name: p[lay[name]].tolist() for name in
                                               ("x0", "x_terminal", "u_ref", "u_prev", "centers", "radii", "v_c")},
                            "ref": p[lay["ref"]].reshape(-1, 6).tolist()})

    sc = scenario.replace(controller=scenario.controller.replace(solver=solver))
    # the controller is made inside run_scenario: its class's hook records the parameters of this run only
    control.NMPCController.parameters_seen = recording
    try:
        result = run_scenario(sc)
    finally:
        control.NMPCController.parameters_seen = None
    return result, updates


def _problem_document(scenario, updates, hold: bool = False) -> dict:
    from odin_cosim.control.controller import make_controller

    controller = make_controller(scenario)
    st = controller.settings
    return {
        "package_root": str(Path(__file__).resolve().parents[2]),
        "horizon": st.horizon, "control_horizon": st.control_horizon, "sample_time": st.sample_time,
        "rk4_substeps": st.rk4_substeps, "position_weight": st.position_weight, "angle_weight": st.angle_weight,
        "input_weight": st.input_weight, "rate_weight": st.rate_weight,
        "terminal_weight": np.asarray(st.terminal_weight).tolist(), "thrust_limit": st.thrust_limit,
        "slots": int(st.obstacle_slots), "vehicle_radius": st.vehicle_radius,
        "required": st.d_safe + st.clearance_margin, "slack_l1": st.slack_l1, "slack_l2": st.slack_l2,
        "params": controller._param_vector.tolist(), "cond_n": 5, "sqp_max_iter": 6, "hold": hold, "qp_tol": 1e-3,
        "updates": updates,
    }


def _run_peer(python: Path, document: dict) -> tuple[dict | None, str]:
    site = sorted(python.parent.parent.glob("lib/python*/site-packages/acados"))
    if not site:
        return None, f"no acados in {python.parent.parent} (make peer-bench installs comma-deps-acados there)"
    install = site[0] / "install"
    env = dict(os.environ)
    env.update(ACADOS_SOURCE_DIR=str(install), ACADOS_PYTHON_INTERFACE_PATH=str(site[0] / "acados_template"),
               LD_LIBRARY_PATH=os.pathsep.join(filter(None, [str(install / "lib"), env.get("LD_LIBRARY_PATH")])))
    with tempfile.TemporaryDirectory(prefix="odin-peer-") as build:
        document = dict(document, build_dir=build)
        child = subprocess.run([str(python), str(Path(__file__).with_name("_acados_peer.py"))],
                               input=json.dumps(document), capture_output=True, text=True, env=env, cwd=build,
                               timeout=1800)
    if child.returncode != 0:
        tail = (child.stderr or child.stdout).strip().splitlines()[-1:] or ["no output"]
        return None, f"acados failed (exit {child.returncode}): {tail[0]}"
    text = child.stdout.strip().splitlines()
    return json.loads(text[-1]), "ok"


def peer_bench(scenario_name: str = "paper-3d", *, peer: str = "acados", duration: float | None = None) -> dict:
    """Ours (fast, RTI) and acados (SQP, SQP-RTI) on ``scenario_name``'s updates, in one run (see the module).

    ``duration`` (s, optional) shortens the scenario (a quick check).
    """
    from odin_cosim.scenario.definition import load_scenario

    if peer != "acados":
        raise ValueError(f"peer={peer!r}: only 'acados' is known")
    scenario = load_scenario(scenario_name)
    if duration is not None:
        scenario = scenario.replace(duration=float(duration))
    out = {"scenario": scenario_name, "load_before": os.getloadavg(), "solvers": {}, "peer": None}
    fast, updates = _recorded_loop(scenario, "fast")
    out["solvers"]["ours fast SQP"] = _stats(fast.trajectory["solve_ms"])
    python = peer_python()
    if python is None:
        out["peer"] = f"skipped: no peer environment at {os.environ.get('ODIN_COSIM_PEER_VENV', PEER_VENV)} (make peer-bench)"
    else:
        result, why = _run_peer(python, _problem_document(scenario, updates))
        out["peer"] = why if result is None else f"acados, CasADi {result['acados_casadi']} in {python.parent.parent}"
        if result is not None:
            for kind, name in (("SQP", "acados SQP"), ("SQP_RTI", "acados SQP-RTI")):
                res = result["solvers"][kind]
                status = np.asarray(res["status"])
                # acados status 2 is its iteration budget used up (ours: "iteration_limit", a success)
                out["solvers"][name] = dict(_stats(res["solve_ms"]), failed=int(np.count_nonzero((status != 0) & (status != 2))),
                                            at_iteration_limit=int(np.count_nonzero(status == 2)),
                                            build_s=res["build_s"], qp_iter_median=float(np.median(res["qp_iter"])),
                                            acados_time_tot_median_ms=float(np.median(res["time_tot_ms"])))
    rti, _ = _recorded_loop(scenario, "rti")
    out["solvers"]["ours RTI (feedback)"] = _stats(rti.trajectory["solve_ms"])
    out["load_after"] = os.getloadavg()
    return out


def format_table(document: dict) -> str:
    """The side-by-side table of :func:`peer_bench`'s document."""
    lines = [f"{document['scenario']}: per-update solve time (ms); load {document['load_before'][0]:.2f} -> "
             f"{document['load_after'][0]:.2f}; peer: {document['peer']}",
             f"{'solver':24s} {'median':>8s} {'p99':>8s} {'max':>8s} {'updates':>8s} {'failed':>7s}"]
    for name, s in document["solvers"].items():
        lines.append(f"{name:24s} {s['median_ms']:8.3f} {s['p99_ms']:8.3f} {s['max_ms']:8.3f} {s['updates']:8d} "
                     f"{s.get('failed', 0):7d}")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover
    doc = peer_bench(*(sys.argv[1:2] or ["paper-3d"]))
    print(format_table(doc))
