"""The tail of the time per control update over the bench suite's 20 random fields, and what makes it.

A benchmark, not a test (pytest does not collect it).  Every field of
:func:`odin_cosim.cosim.bench.suite_scenarios` runs closed loop once per solver (``fast``: the full SQP,
``rti``: the real-time iteration), in one process; for every update it keeps the decision's ``solve_ms``
(the wall time the issue's p99 <= 2 ms and max <= 4 ms are about) and the thread CPU time of the same
solver calls (``time.thread_time``: the solver's own work, without the time the thread waited for a core on
a shared machine), the SQP and QP iterations and the obstacle rows.  It prints, per solver, median / p99 /
max of both, how many of the updates at or above the wall-time p99 spent less than 2 ms on the CPU
(waiting for a core, not solving), the updates of largest CPU time with their iterations, the
full collections of Python's cyclic GC and whether they fell inside an update, and the load average before
and after.

    .venv/bin/python tests/bench_update_tail.py                    # both solvers, 20 fields
    .venv/bin/python tests/bench_update_tail.py --solvers rti --fields 5 --json tail.json
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from odin_cosim.control import fast_solver  # noqa: E402
from odin_cosim.control.controller import NMPCController  # noqa: E402
from odin_cosim.cosim.bench import suite_scenarios  # noqa: E402
from odin_cosim.cosim.master import run_scenario  # noqa: E402

PREEMPTED_CPU_MS = 2.0
"""An update at or above the wall-time p99 with less CPU time than this waited for a core."""


class Recorder:
    """Wraps NMPCController.update and FastSolver.solve / feedback to time each update's solver calls."""

    def __init__(self) -> None:
        self.updates: list[dict] = []
        self.collections: list[dict] = []
        self.where = {"field": None, "solver": None}
        self._calls: list[dict] | None = None
        self._depth = 0
        self._gc_start = 0.0

    def install(self) -> None:
        update, solve, feedback = NMPCController.update, fast_solver.FastSolver.solve, fast_solver.FastSolver.feedback
        rec = self

        def timed_update(controller, t, x):
            rec._calls = []
            decision = update(controller, t, x)
            calls, rec._calls = rec._calls, None
            rec.updates.append({**rec.where, "t": float(t), "solve_ms": decision.solve_ms, "prep_ms": decision.prep_ms,
                                "status": decision.status, "solver_status": decision.solver_status, "calls": calls})
            return decision

        def timed_solve(solver, p, w0, lam_x0=None, lam_g0=None, **kw):
            rec._depth += 1  # the robust retry is a nested solve: counted in its caller's call
            tick = time.thread_time()
            try:
                out = solve(solver, p, w0, lam_x0, lam_g0, **kw)
            finally:
                rec._depth -= 1
            if rec._depth == 0 and rec._calls is not None:
                info = solver.last_info
                rec._calls.append({"kind": "cold" if lam_g0 is None else "warm", "cpu_ms": (time.thread_time() - tick) * 1e3,
                                   "sqp": out.iterations, "qp": info.get("qp_iterations"), "retry": "retry" in info,
                                   "backtracks": info.get("backtracks"), "rows": kw.get("path_rows")})
            return out

        def timed_feedback(solver, x0):
            tick = time.thread_time()
            out = feedback(solver, x0)
            if rec._calls is not None:
                rec._calls.append({"kind": "feedback", "cpu_ms": (time.thread_time() - tick) * 1e3, "sqp": 1,
                                   "qp": solver.last_info.get("qp_iterations"), "retry": False})
            return out

        NMPCController.update = timed_update
        fast_solver.FastSolver.solve = timed_solve
        fast_solver.FastSolver.feedback = timed_feedback
        gc.callbacks.append(self._on_gc)

    def _on_gc(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._gc_start = time.perf_counter()
        elif info["generation"] == 2:
            self.collections.append({**self.where, "ms": (time.perf_counter() - self._gc_start) * 1e3,
                                     "in_update": self._calls is not None})


def _stats(values) -> str:
    v = np.asarray(values, dtype=float)
    return f"{np.median(v):7.3f} {np.percentile(v, 99):7.3f} {v.max():7.3f}"


def report(rec: Recorder, solvers, load) -> str:
    lines = [f"load average (1, 5, 15 min) before {load[0]}, after {load[1]}"]
    for solver in solvers:
        rows = [u for u in rec.updates if u["solver"] == solver]
        wall = np.array([u["solve_ms"] for u in rows])
        cpu = np.array([sum(c["cpu_ms"] for c in u["calls"]) for u in rows])
        p99 = np.percentile(wall, 99)
        slow = wall >= p99
        lines += [f"{solver}: {len(rows)} updates   (ms)  median     p99     max",
                  f"  solve_ms (wall)                {_stats(wall)}",
                  f"  solver thread CPU time         {_stats(cpu)}",
                  f"  updates at or above the wall p99 ({p99:.2f} ms): {int(slow.sum())}, of them "
                  f"{int((cpu[slow] < PREEMPTED_CPU_MS).sum())} with under {PREEMPTED_CPU_MS} ms of CPU (waiting for a core)"]
        for i in np.argsort(-cpu)[:5]:
            u = rows[i]
            calls = ", ".join(f"{c['kind']} {c['sqp']} SQP / {c['qp']} QP it" + (" retried" if c["retry"] else "")
                              + (f", {c['rows']} rows" if c.get("rows") is not None else "") for c in u["calls"])
            lines.append(f"    {u['field']} t = {u['t']:6.2f} s: CPU {cpu[i]:.2f} ms, wall {wall[i]:.2f} ms ({calls})")
    for c in rec.collections:
        lines.append(f"full GC collection {c['ms']:.1f} ms during {c['field'] or 'the set-up'} "
                     f"{c['solver'] or ''} ({'inside an update' if c['in_update'] else 'outside the updates'})")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--solvers", default="fast,rti", help="comma-separated solvers (default fast,rti)")
    parser.add_argument("--fields", type=int, default=20, help="the first N fields of the suite (default 20)")
    parser.add_argument("--json", type=Path, default=None, help="also write every update's numbers here")
    args = parser.parse_args(argv)
    solvers = [s.strip() for s in args.solvers.split(",") if s.strip()]
    rec = Recorder()
    rec.install()
    load = [os.getloadavg()]
    for scenario in suite_scenarios()[: args.fields]:
        for solver in solvers:
            rec.where = {"field": scenario.name, "solver": solver}
            result = run_scenario(scenario.replace(controller=scenario.controller.replace(solver=solver)))
            if result.error is not None:
                print(f"{scenario.name} {solver}: {result.error}", file=sys.stderr)
    load.append(os.getloadavg())
    print(report(rec, solvers, [tuple(round(v, 2) for v in la) for la in load]))
    if args.json is not None:
        args.json.write_text(json.dumps({"load": load, "updates": rec.updates, "collections": rec.collections}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
