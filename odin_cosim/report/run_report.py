"""The HTML report of one closed-loop run (``report.html``).

One self-contained file that works offline: header and metadata, key figures,
the metrics table, an interactive 3D view (reference path, trajectory,
obstacles), positions against the reference, vehicle clearance (hull and pods) against
``d_safe``, thruster forces against their limit, a histogram of solve times,
the run's events (and FMU error) and the resolved scenario TOML.

This module assembles and writes the page; the metrics table is
:mod:`odin_cosim.report.metric_table`, the figures
:mod:`odin_cosim.report.run_figures`.

Example
-------
>>> from odin_cosim.report.run_report import write_run_report
>>> write_run_report(result, "reports/paper-3d/report.html")  # doctest: +SKIP
"""

from __future__ import annotations

import datetime as _dt
import math
import numbers
import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from odin_cosim.cosim.identity import describe_identity
from odin_cosim.files import atomic_write_text
from odin_cosim.model.parameters import HULL_RADIUS
from odin_cosim.report.figures import column as _column
from odin_cosim.report.figures import d_safe_of as _d_safe
from odin_cosim.report.formatting import file_stem
from odin_cosim.report.html import Figure, MetaItem, format_timestamp, render_page
from odin_cosim.report.metric_table import METRIC_FORMATS, MetricRow, format_metric, is_missing, key_figures, metric_rows
from odin_cosim.report.plots import MAX_POINTS
from odin_cosim.report.run_figures import clearance_note, obstacles_of, required_clearance, run_figures, solve_times, thrust_limit

__all__ = [
    "METRIC_FORMATS",
    "MetricRow",
    "format_metric",
    "metric_rows",
    "run_figures",
    "render_run_report",
    "write_run_report",
    "write_run_outputs",
    "stl_rows",
]

MAX_EVENTS_SHOWN = 200
"""Events listed in the report; the rest are counted."""


def _fmt_time(value) -> str:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return "" if value is None else str(value)
    return f"{v:.3f}" if math.isfinite(v) else "\u2014"


def _metadata(result, name: str, generated: str) -> list[MetaItem]:
    from odin_cosim.provenance import VERSION

    scenario, df = result.scenario, result.trajectory
    controller = getattr(scenario, "controller", None)
    items = [MetaItem("Scenario", name), MetaItem("Run date", generated), MetaItem("odin-cosim", VERSION)]
    duration = getattr(scenario, "duration", None)
    if duration is not None:
        items.append(MetaItem("Duration", f"{float(duration):g} s"))
    t = _column(df, "time")
    if t is not None and t.size:
        items.append(MetaItem("Simulated", f"{np.nanmax(t):.2f} s \u00b7 {len(df):,} steps"))
    vehicle = getattr(scenario, "vehicle", None)
    model = getattr(controller, "model", None) or vehicle  # None means the vehicle's preset
    if vehicle is not None:
        items.append(MetaItem("Plant / model", f"{vehicle} / {model}"))
    mode, solver = getattr(controller, "mode", None), getattr(controller, "solver", None)
    if getattr(controller, "user", None) is not None:  # a user's controller: which one, by its file's hash
        items.append(MetaItem("Controller", describe_identity(result.controller)))
    elif mode is not None or solver is not None:
        items.append(MetaItem("Controller", " / ".join(str(v) for v in (mode, solver) if v is not None)))
    items.append(MetaItem("Obstacles", str(len(obstacles_of(scenario)))))
    required = required_clearance(result.metrics)
    if required is not None:
        items.append(MetaItem("Required clearance", f"{required:g} m"))
    d_safe = _d_safe(scenario)
    if d_safe is not None:
        items.append(MetaItem("d_safe (design)", f"{d_safe:g} m"))
    items.append(MetaItem("Hull radius", f"{HULL_RADIUS:g} m"))
    return items


def _pills(result) -> list[dict]:
    m = result.metrics
    pills = []
    if result.fmu_error:
        pills.append({"text": "FMU error", "tone": "bad"})
    error = getattr(result, "error", None)
    if error and error.get("kind") != "fmu_error":
        pills.append({"text": str(error.get("kind", "error")).replace("_", " "), "tone": "bad"})
    goal = m.get("goal_reached")
    if goal is not None and not is_missing(goal):
        pills.append({"text": "goal reached" if goal else "goal not reached", "tone": "ok" if goal else "warn"})
    collisions = m.get("collisions")
    if isinstance(collisions, numbers.Real) and not is_missing(collisions):
        if collisions > 0:
            pills.append({"text": f"{int(collisions):,} collision steps", "tone": "bad"})
        else:
            pills.append({"text": "no collision", "tone": "ok"})
    stl = m.get("stl") or {}
    if stl:
        violated = sum(not entry.get("holds") for entry in stl.values())
        text = f"{violated} of {len(stl)} STL formulas violated" if violated else f"all {len(stl)} STL formulas hold"
        pills.append({"text": text, "tone": "bad" if violated else "ok"})
    violations = m.get("safety_violations")
    if isinstance(violations, numbers.Real) and not is_missing(violations) and violations > 0:
        pills.append({"text": f"{int(violations):,} steps below the required clearance", "tone": "warn"})
    return pills


def _events(events) -> list[dict]:
    rows = []
    for event in events or []:
        if isinstance(event, Mapping):
            rows.append({
                "time": _fmt_time(event.get("time")),
                "kind": str(event.get("kind", "")),
                "message": str(event.get("message", "")),
            })
        else:
            rows.append({"time": "", "kind": "", "message": str(event)})
    return rows


def _status_counts(df: pd.DataFrame) -> list[tuple[str, int]]:
    if "solver_status" not in df.columns or df.empty:
        return []
    status = df["solver_status"]
    s = _column(df, "solve_ms")
    if s is not None and np.isfinite(s).any():
        status = status[np.isfinite(s)]
    counts = status.astype(str).value_counts()
    return [(str(k), int(v)) for k, v in counts.items()]


def stl_rows(metrics: Mapping, scenario) -> list[dict]:
    """The rows of the report's STL section: each formula with its verdict, robustness and deciding time."""
    stl = metrics.get("stl") or {}
    requirements = getattr(scenario, "requirements", None)
    formulas = requirements.formulas() if hasattr(requirements, "formulas") else {}
    rows = []
    for name, entry in stl.items():
        robustness, decided = entry.get("robustness"), entry.get("decided_at_s")
        holds = bool(entry.get("holds"))
        if robustness is None:
            shown = "\u221e" if holds else "\u2212\u221e"
        else:
            shown = f"{robustness:.4g}".replace("-", "\u2212")
        rows.append({
            "name": str(name), "formula": formulas.get(name, ""), "holds": holds, "tone": "ok" if holds else "bad",
            "robustness": shown, "decided": "\u2014" if decided is None else f"{decided:.2f}",
        })
    return rows


def render_run_report(result, *, generated_at: _dt.datetime | None = None, max_points: int = MAX_POINTS) -> str:
    """The run report of ``result`` as one self-contained HTML document.

    Parameters
    ----------
    result : odin_cosim.cosim.results.RunResult
        The run; its scenario needs ``name``, ``obstacles`` (each with
        ``.center`` and ``.radius``), ``controller.d_safe`` and ``to_toml()``.
    generated_at : datetime.datetime, optional
        Date shown as the run date (default: now).
    max_points : int, optional
        The most points a plotted trace keeps (envelope-preserving downsampling).

    Returns
    -------
    str
        One self-contained HTML document, user-given strings escaped.
    """
    for attr in ("scenario", "trajectory", "metrics", "path_points"):
        if not hasattr(result, attr):
            raise TypeError(f"expected a RunResult, got {type(result).__name__} without .{attr}")
    if not isinstance(result.trajectory, pd.DataFrame):
        raise TypeError(f"result.trajectory must be a pandas DataFrame, got {type(result.trajectory).__name__}")
    missing = [c for c in ("time", "x", "y", "z") if c not in result.trajectory.columns]
    if missing:
        raise ValueError(f"result.trajectory lacks the columns {', '.join(missing)}")

    when = generated_at if generated_at is not None else _dt.datetime.now().astimezone()
    scenario = result.scenario
    name = str(getattr(scenario, "name", None) or "unnamed scenario")
    stem = file_stem(name, default="run")
    d_safe = _d_safe(scenario)
    metrics = dict(result.metrics or {})
    requirement = metrics.get("min_clearance_required_m")
    rows = metric_rows(metrics, d_safe=requirement if isinstance(requirement, numbers.Real) else d_safe)
    failures = result.faults() if hasattr(result, "faults") else []
    from odin_cosim.cosim.metrics import summary_notes

    notes = summary_notes(metrics)

    figs = run_figures(result, max_points=max_points)
    from odin_cosim.report.world_figures import world_figures

    figs.update(world_figures(result, max_points=max_points))  # empty without a world table
    blocks = {
        key: Figure.from_plotly(f"fig-{key}", fig, {"toImageButtonOptions": {"filename": f"{stem}-{key}"}})
        for key, fig in figs.items()
        if fig is not None
    }
    solve_ms = solve_times(result.trajectory)
    zoom_note = clearance_note(result.trajectory, d_safe) if figs.get("clearance") is not None else None
    events = _events(getattr(result, "events", None))
    toml_text = scenario.to_toml() if hasattr(scenario, "to_toml") else ""

    stl = stl_rows(metrics, scenario)
    nav = [("metrics", "Metrics"), ("view-3d", "3D view"), ("top-view", "Top view"), ("positions", "Positions"),
           ("clearance", "Clearance"),
           ("thrust", "Thrusters"), ("solve-times", "Solve times"), ("events", "Events"), ("scenario", "Scenario")]
    if stl:
        nav.insert(0, ("stl", "STL"))
    if "world_scene" in figs:
        nav.insert(nav.index(("positions", "Positions")), ("world", "World"))
    return render_page(
        "run_report.html",
        meta=_metadata(result, name, format_timestamp(when)),
        generated_at=when,
        nav=nav,
        name=name,
        pills=_pills(result),
        kpis=key_figures(rows),
        metrics=rows,
        fig=blocks,
        figures=list(blocks.values()),
        d_safe=d_safe,
        clearance_note=zoom_note,
        thrust_limit=thrust_limit(metrics, scenario),
        n_obstacles=len(obstacles_of(scenario)),
        n_solves=int(solve_ms.size),
        status_counts=_status_counts(result.trajectory),
        events=events[:MAX_EVENTS_SHOWN],
        events_total=len(events),
        fmu_error=getattr(result, "fmu_error", None),
        failures=failures,
        notes=notes,
        stl_rows=stl,
        stl_period=getattr(scenario, "communication_step", None),
        toml=toml_text,
        max_points=max_points,
        n_samples=len(result.trajectory),
        pack_plotly=True,
    )


def write_run_report(result, path: str | os.PathLike, **kwargs) -> Path:
    """Render the run report of ``result`` (:func:`render_run_report`, with ``kwargs``) into ``path``.

    The folder is created; the file is written atomically
    (:func:`odin_cosim.files.atomic_write_text`).  Returns the written path.
    """
    target = Path(path)
    html = render_run_report(result, **kwargs)
    target.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(target, html)


def write_run_outputs(result, out_dir: str | os.PathLike, **kwargs) -> dict[str, Path]:
    """Write all four files of a run into ``out_dir``: the result's data files and ``report.html``.

    Parameters
    ----------
    result : odin_cosim.cosim.results.RunResult
    out_dir : str or os.PathLike
        Created when missing.
    **kwargs
        Passed to :func:`render_run_report`.

    Returns
    -------
    dict
        File name to written path (``trajectory.csv``, ``metrics.json``,
        ``scenario.toml``, ``report.html``), all written atomically together.
    """
    return result.write(Path(out_dir), extra={"report.html": render_run_report(result, **kwargs)})
