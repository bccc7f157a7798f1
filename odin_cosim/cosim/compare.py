"""The README's comparison table: published figures vs paper mode vs our controller.

``python -m odin_cosim.cli.compare [--out FILE]`` runs each built-in scenario
twice (``mode = "paper"`` and our ``nmpc``) and prints a Markdown table.  The
paper-mode rows also give the RMS distance to the published curves
(``tests/data/paper_curves.csv``, read off the published figures; ``--curves``
names another copy): the centre distance to the nearest obstacle over the whole
run for XY and climb, the barrier ``rho`` of each obstacle for 3D.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from odin_cosim.scenario.definition import builtin_names, load_scenario, with_mode

__all__ = [
    "PUBLISHED",
    "PAPER_TAU_LIMIT",
    "DEFAULT_CURVES",
    "load_curves",
    "curve_rms",
    "comparison_rows",
    "markdown_table",
    "table_rows",
]

PAPER_TAU_LIMIT = {"paper-xy": 10.0, "paper-climb": 10.0}
"""The published bound on each tau component (N, N m) of the scenarios that had one (paper mode only)."""

DEFAULT_CURVES = Path(__file__).resolve().parents[2] / "tests" / "data" / "paper_curves.csv"
"""The published curves read off the figures (in a source checkout)."""
_CURVE_OF = {"paper-xy": "xy_centre_distance_m", "paper-climb": "climb_centre_distance_m"}

PUBLISHED = {
    "paper-xy": {"min_centre_distance_m": 0.78, "min_hull_clearance_m": 0.08},
    "paper-climb": {"min_centre_distance_m": 0.77, "min_hull_clearance_m": 0.27},
    "paper-3d": {"time_to_goal_s": 42.0, "max_thrust_n": 28.0},
}
"""What the published figures show (``docs/published-method.md``, "Published results"; nothing else was published)."""

class _Column(NamedTuple):
    """One column of the table: the metric, its heading and its format."""

    key: str
    label: str
    fmt: str


_COLUMNS = (
    _Column("min_clearance_m", "min vehicle clearance, hull and pods (m)", "{:.3f}"),
    _Column("min_hull_clearance_m", "min hull clearance (m)", "{:.3f}"),
    _Column("min_centre_distance_m", "min centre distance (m)", "{:.3f}"),
    _Column("tracking_rmse_m", "tracking RMSE (m)", "{:.3f}"),
    _Column("time_to_goal_s", "time to goal (s)", "{:.1f}"),
    _Column("max_thrust_n", "max thrust (N)", "{:.1f}"),
    _Column("solve_ms_median", "solve ms median", "{:.2f}"),
    _Column("safety_violations", "steps below required clearance", "{}"),
    _Column("curve_rms", "RMS vs published curve", "{}"),
)


def load_curves(path=DEFAULT_CURVES) -> dict | None:
    """The published curves as ``{curve: (times, values)}``; None if the file is absent."""
    import pandas as pd

    path = Path(path)
    if not path.is_file():
        return None
    table = pd.read_csv(path, comment="#")
    return {name: (g["time_s"].to_numpy(), g["value"].to_numpy()) for name, g in table.groupby("curve")}


def curve_rms(name: str, trajectory, curves: dict | None, obstacles=()) -> str | None:
    """RMS of a run against the published curve of scenario ``name``, as a cell ("0.129 m"), or None.

    XY and climb: centre distance to the nearest obstacle (m).  3D: the barrier
    ``rho = |p - c_i|^2 / 2`` of each obstacle (m^2), the worst of the three.
    """
    if not curves:
        return None
    t = trajectory["time"].to_numpy()
    if name in _CURVE_OF and _CURVE_OF[name] in curves:
        pub_t, pub_v = curves[_CURVE_OF[name]]
        rms = np.sqrt(np.mean((np.interp(pub_t, t, trajectory["centre_distance_m"].to_numpy()) - pub_v) ** 2))
        return f"{rms:.3f} m"
    keys = [f"3d_rho_obstacle_{i}_m2" for i in range(1, len(obstacles) + 1)]
    if name == "paper-3d" and obstacles and all(k in curves for k in keys):
        p = trajectory[["x", "y", "z"]].to_numpy()
        worst = 0.0
        for key, obstacle in zip(keys, obstacles):
            rho = 0.5 * np.sum((p - np.asarray(obstacle.center)) ** 2, axis=1)
            pub_t, pub_v = curves[key]
            worst = max(worst, float(np.sqrt(np.mean((np.interp(pub_t, t, rho) - pub_v) ** 2))))
        return f"{worst:.2f} m² (rho)"
    return None


def comparison_rows(names=None, *, solver: str | None = None, curves=DEFAULT_CURVES) -> list[dict]:
    """Run every scenario in paper mode and with our controller; one row per (scenario, source)."""
    from odin_cosim.cosim.master import run_scenario

    published = load_curves(curves) if curves is not None else None
    rows = []
    for name in names or builtin_names():
        base = load_scenario(name)
        rows.append({"scenario": name, "source": "published", **PUBLISHED.get(name, {})})
        paper = with_mode(base, "paper", tau_limit=PAPER_TAU_LIMIT.get(name))
        run = run_scenario(paper)
        rms = curve_rms(name, run.trajectory, published, base.obstacles)
        rows.append({"scenario": name, "source": "paper mode", **run.metrics, "curve_rms": rms})
        ours = base if solver is None else base.replace(controller=base.controller.replace(solver=solver))
        rows.append({"scenario": name, "source": f"ours ({ours.controller.solver})", **run_scenario(ours).metrics})
    return rows


def markdown_table(rows: list[dict]) -> str:
    """The rows as a Markdown table ("-" where a value is absent)."""
    head = "| scenario | source | " + " | ".join(label for _, label, _ in _COLUMNS) + " |"
    rule = "|" + "---|" * (len(_COLUMNS) + 2)
    lines = [head, rule]
    for row in rows:
        cells = []
        for key, _, fmt in _COLUMNS:
            value = row.get(key)
            cells.append("-" if value is None else fmt.format(value))
        lines.append(f"| {row['scenario']} | {row['source']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def table_rows(rows: list[dict]) -> list[dict]:
    """The rows with only the table's keys (``scenario``, ``source`` and the columns): what ``--out`` holds."""
    keep = {"scenario", "source"} | {k for k, _, _ in _COLUMNS}
    return [{k: v for k, v in r.items() if k in keep} for r in rows]
