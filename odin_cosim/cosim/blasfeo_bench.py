"""Both BLASFEO builds in one bench run: ``odin-cosim bench --blasfeo``.

A process loads one BLASFEO (:mod:`odin_cosim.control.blasfeo`), so each build
runs in a child process of its own (``$ODIN_COSIM_BLASFEO=generic``, then the
automatic choice, which is the Haswell build where the machine has it), one
after the other: ``paper-3d`` and the bench's 20 seeded fields
(:func:`~odin_cosim.cosim.bench.suite_scenarios`) closed loop with the fast SQP,
and ``paper-3d`` with ``solver = "rti"``.  Each child writes its solve times and
trajectories; :func:`blasfeo_bench` puts the builds side by side (median, p99,
max per scenario, and pooled over the fields) and says how far the trajectories
of the two builds are apart: the largest position and thrust difference, and
the difference of each run's minimum clearance and tracking RMSE.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["blasfeo_bench", "format_blasfeo_table", "BUILDS", "POSITION_COLUMNS"]

BUILDS = ("generic", "auto")
"""The ``$ODIN_COSIM_BLASFEO`` values of the two children, in their order."""
POSITION_COLUMNS = ("x", "y", "z")
"""Trajectory columns compared for the position difference (m)."""


def _cases(short: bool) -> list:
    from odin_cosim.cosim.bench import SUITE_SIZE, suite_scenarios
    from odin_cosim.scenario.definition import load_scenario

    duration = 3.0 if short else None
    base = load_scenario("paper-3d")
    if duration is not None:
        base = base.replace(duration=duration)
    cases = [("paper-3d", base), ("paper-3d rti", base.replace(controller=base.controller.replace(solver="rti")))]
    cases += [(f.name, f) for f in suite_scenarios(size=3 if short else SUITE_SIZE, duration=duration)]
    return cases


def _child(out: Path, short: bool) -> None:
    """Run every case with this process's BLASFEO; write ``out/<case>.npz`` and ``out/summary.json``."""
    from odin_cosim.control.fast_solver import loaded_blasfeo
    from odin_cosim.cosim.columns import THRUST_COLUMNS
    from odin_cosim.cosim.master import run_scenario

    summary = {"cases": {}}
    for i, (name, scenario) in enumerate(_cases(short)):
        result = run_scenario(scenario)
        frame = result.trajectory
        solve = frame["solve_ms"].to_numpy(dtype=float)
        np.savez(out / f"case-{i:02d}.npz", solve_ms=solve[np.isfinite(solve)],
                 position=frame[list(POSITION_COLUMNS)].to_numpy(dtype=float),
                 thrust=frame[THRUST_COLUMNS].to_numpy(dtype=float))
        summary["cases"][name] = {
            "file": f"case-{i:02d}.npz",
            "min_clearance_m": result.metrics.get("min_clearance_m"),
            "tracking_rmse_m": result.metrics.get("tracking_rmse_m"),
            "solver_failures": result.metrics.get("solver_failures"),
        }
    loaded = loaded_blasfeo()
    summary["blasfeo"] = loaded.as_dict() if loaded is not None else None
    (out / "summary.json").write_text(json.dumps(summary))


def _times(solve_ms: np.ndarray) -> dict:
    if not solve_ms.size:
        return {"median": None, "p99": None, "max": None}
    return {"median": float(np.median(solve_ms)), "p99": float(np.percentile(solve_ms, 99)),
            "max": float(np.max(solve_ms))}


def _difference(a, b) -> float | None:
    if a is None or b is None:
        return None if a is None and b is None else float("inf")
    return abs(float(a) - float(b))


def blasfeo_bench(*, short: bool = False) -> dict:
    """Run both builds (each in a child process, one after the other) and compare them.

    Returns a JSON-ready dict: per build, which BLASFEO it loaded and the solve
    times per case and pooled over the fields; ``difference``: per case, the
    largest position (m) and thrust (N) difference between the builds'
    trajectories and the differences of minimum clearance and tracking RMSE.
    """
    builds: dict = {}
    with tempfile.TemporaryDirectory(prefix="odin-blasfeo-bench-") as tmp:
        folders = {}
        for build in BUILDS:
            folder = Path(tmp) / build
            folder.mkdir()
            env = dict(os.environ, ODIN_COSIM_BLASFEO=build)
            cmd = [sys.executable, "-m", "odin_cosim.cosim.blasfeo_bench", str(folder)] + (["--short"] if short else [])
            proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
            if proc.returncode != 0:
                raise RuntimeError(f"the bench's child with ODIN_COSIM_BLASFEO={build} failed:\n{proc.stderr[-2000:]}")
            folders[build] = folder
        summaries = {b: json.loads((folders[b] / "summary.json").read_text()) for b in BUILDS}
        data = {b: {name: dict(np.load(folders[b] / case["file"])) for name, case in summaries[b]["cases"].items()}
                for b in BUILDS}
    names = list(summaries[BUILDS[0]]["cases"])
    fields = [n for n in names if n.startswith("field-")]
    for build in BUILDS:
        kernel = (summaries[build]["blasfeo"] or {}).get("kernel")
        label = "generic" if build == "generic" else kernel if kernel != "generic" else "auto (generic)"
        builds[label] = {
            "environment": f"ODIN_COSIM_BLASFEO={build}",
            "blasfeo": summaries[build]["blasfeo"],
            "cases": {n: {**_times(data[build][n]["solve_ms"]), "solver_failures": summaries[build]["cases"][n]["solver_failures"]}
                      for n in names},
            "fields_pooled": _times(np.concatenate([data[build][n]["solve_ms"] for n in fields]) if fields else np.zeros(0)),
        }
    first, second = BUILDS
    difference = {}
    for n in names:
        a, b = data[first][n], data[second][n]
        same_length = a["position"].shape == b["position"].shape
        sa, sb = summaries[first]["cases"][n], summaries[second]["cases"][n]
        difference[n] = {
            "steps_equal": same_length,
            "bit_identical": bool(same_length and np.array_equal(a["position"], b["position"])
                                  and np.array_equal(a["thrust"], b["thrust"])),
            "position_max_m": float(np.max(np.abs(a["position"] - b["position"]))) if same_length else None,
            "thrust_max_n": float(np.max(np.abs(a["thrust"] - b["thrust"]))) if same_length else None,
            "min_clearance_m": _difference(sa["min_clearance_m"], sb["min_clearance_m"]),
            "tracking_rmse_m": _difference(sa["tracking_rmse_m"], sb["tracking_rmse_m"]),
        }
    return {"short": short, "builds": builds, "difference": difference, "load_average": list(os.getloadavg()),
            "cpu_count": os.cpu_count()}


def format_blasfeo_table(document: dict) -> str:
    """The document as a text table: each build's median / p99 / max ms per case, then the differences."""
    builds = list(document["builds"])
    lines = [f"BLASFEO builds, fast solver solve ms (median / p99 / max); load average {document['load_average']}"]
    lines.append(f"{'case':<14}" + "".join(f"{b:>28}" for b in builds) + f"{'max |dpos| m':>14}{'max |dthrust| N':>17}")

    def cell(t):
        return "-" if t["median"] is None else f"{t['median']:.3f} / {t['p99']:.3f} / {t['max']:.3f}"

    names = list(document["difference"])
    for n in names:
        d = document["difference"][n]
        pos = "-" if d["position_max_m"] is None else f"{d['position_max_m']:.1e}"
        thr = "-" if d["thrust_max_n"] is None else f"{d['thrust_max_n']:.1e}"
        lines.append(f"{n:<14}" + "".join(f"{cell(document['builds'][b]['cases'][n]):>28}" for b in builds)
                     + f"{pos:>14}{thr:>17}")
    lines.append(f"{'fields pooled':<14}" + "".join(f"{cell(document['builds'][b]['fields_pooled']):>28}" for b in builds))
    for b in builds:
        info = document["builds"][b]["blasfeo"] or {}
        lines.append(f"{b}: {info.get('path') or 'CasADi bundled'} ({info.get('reason')})")
    return "\n".join(lines)


if __name__ == "__main__":
    _child(Path(sys.argv[1]), "--short" in sys.argv[2:])
