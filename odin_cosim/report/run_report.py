"""The HTML report of one closed-loop run (``report.html``).

One self-contained file that works offline: header and metadata, key figures,
the metrics table, an interactive 3D view (reference path, trajectory,
obstacles), positions against the reference, hull clearance against
``d_safe``, thruster forces against their limit, a histogram of solve times,
the run's events (and FMU error) and the resolved scenario TOML.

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
import re
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from odin_cosim.cosim.metric_definitions import CONTRACT_KEYS, KPI_KEYS, METRICS, describe
from odin_cosim.model.parameters import HULL_RADIUS
from odin_cosim.report.figures import clearance_figure as _clearance_figure
from odin_cosim.report.figures import clearance_range as _clearance_range
from odin_cosim.report.figures import column as _column
from odin_cosim.report.figures import d_safe_of as _d_safe
from odin_cosim.report.html import Figure, MetaItem, format_timestamp, render_page
from odin_cosim.report.plots import (
    COLORS,
    MAX_POINTS,
    PALETTE,
    REPORT_TEMPLATE,
    add_hline,
    downsample,
    finite_or_nan,
    new_figure,
    scene_figure,
)

__all__ = [
    "METRIC_FORMATS",
    "MetricRow",
    "format_metric",
    "metric_rows",
    "run_figures",
    "render_run_report",
    "write_run_report",
    "write_run_outputs",
]

MAX_EVENTS_SHOWN = 200
"""Events listed in the report; the rest are counted."""

METRIC_FORMATS: dict[str, tuple[str, str, str]] = {m.key: (m.label, m.unit, m.fmt) for m in METRICS.values() if m.fmt}
"""Label, unit and format of the metrics with a format of their own (from the metric definitions)."""


@dataclass(frozen=True)
class MetricRow:
    """One formatted row of the metrics table.

    Attributes
    ----------
    key : str
        The metrics.json key.
    label : str
        Human-readable name.
    value : str
        Formatted value ("—" when missing or not finite).
    unit : str
        Unit, "" when dimensionless.
    tone : str
        "ok", "warn", "bad" or "" (colours the value).
    """

    key: str
    label: str
    value: str
    unit: str
    tone: str = ""


def _is_missing(value) -> bool:
    if value is None:
        return True
    if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
        return math.isnan(float(value))
    return False


def format_metric(key: str, value) -> tuple[str, str, str]:
    """Label, formatted value and unit of one metric.

    Parameters
    ----------
    key : str
        The metric's key, e.g. ``"min_clearance_m"``.
    value : object
        Its value: bool, number, None, or anything printable.

    Returns
    -------
    label, value, unit : str
    """
    definition = describe(key)
    label, unit, fmt = definition.label, definition.unit, definition.fmt
    if _is_missing(value):
        return label, "\u2014", unit
    if isinstance(value, (bool, np.bool_)):
        return label, "yes" if value else "no", unit
    if isinstance(value, numbers.Integral):
        return label, f"{int(value):,}", unit
    if isinstance(value, numbers.Real):
        v = float(value)
        if math.isinf(v):
            return label, "\u221e" if v > 0 else "\u2212\u221e", unit
        if fmt == "d" and v.is_integer():
            return label, f"{int(v):,}", unit
        text = format(v, fmt if fmt and fmt not in ("d", "bool") else ".4g")
        return label, text.replace("-", "\u2212"), unit
    if isinstance(value, (list, tuple)):
        return label, ", ".join(str(v) for v in value), unit
    return label, str(value), unit


def _metric_tone(key: str, value, d_safe: float | None) -> str:
    if _is_missing(value):
        return ""
    try:
        if key == "collisions":
            return "bad" if value > 0 else "ok"
        if key in ("safety_violations", "solver_failures"):
            return "warn" if value > 0 else "ok"
        if key == "goal_reached":
            return "ok" if value else "warn"
        if key == "saturated_steps":
            return "warn" if value > 0 else "ok"
        if key == "min_clearance_m":
            if value < 0:
                return "bad"
            if d_safe is not None and value < d_safe:
                return "warn"
            return "ok"
    except TypeError:
        return ""
    return ""


def metric_rows(metrics: Mapping, *, d_safe: float | None = None) -> list[MetricRow]:
    """Every metric as a formatted table row, the contract keys first.

    Parameters
    ----------
    metrics : mapping
        ``result.metrics``.
    d_safe : float, optional
        Safety distance, to colour ``min_clearance_m``.

    Returns
    -------
    list of MetricRow
    """
    order = [k for k in CONTRACT_KEYS if k in metrics] + [k for k in metrics if k not in CONTRACT_KEYS]
    rows = []
    for key in order:
        label, value, unit = format_metric(key, metrics[key])
        rows.append(MetricRow(str(key), label, value, unit, _metric_tone(key, metrics[key], d_safe)))
    return rows


# ---------------------------------------------------------------------------
# figures


def _file_stem(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "_", name).strip("_") or "run"


def _positions_figure(df: pd.DataFrame, max_points: int) -> go.Figure | None:
    t = _column(df, "time")
    if t is None or t.size == 0:
        return None
    axes = ("x", "y", "z")
    fig = make_subplots(rows=4, cols=1, shared_xaxes=True, vertical_spacing=0.035)
    for row, axis in enumerate(axes, start=1):
        actual, ref = _column(df, axis), _column(df, f"ref_{axis}")
        if ref is not None:
            tr, yr = downsample(t, ref, max_points)
            fig.add_trace(
                go.Scatter(
                    x=tr, y=yr, mode="lines", name="reference", legendgroup="reference", showlegend=row == 1,
                    line={"color": COLORS["reference"], "dash": "dash", "width": 1.6},
                    hovertemplate=f"ref {axis} %{{y:.3f}} m<extra></extra>",
                ),
                row=row, col=1,
            )
        if actual is not None:
            ta, ya = downsample(t, actual, max_points)
            fig.add_trace(
                go.Scatter(
                    x=ta, y=ya, mode="lines", name="vehicle", legendgroup="vehicle", showlegend=row == 1,
                    line={"color": COLORS["vehicle"], "width": 2},
                    hovertemplate=f"{axis} %{{y:.3f}} m<extra></extra>",
                ),
                row=row, col=1,
            )
        fig.update_yaxes(title_text=f"{axis} (m)", row=row, col=1)
    cols = [_column(df, c) for c in ("x", "y", "z", "ref_x", "ref_y", "ref_z")]
    if all(c is not None for c in cols):
        err = np.sqrt((cols[0] - cols[3]) ** 2 + (cols[1] - cols[4]) ** 2 + (cols[2] - cols[5]) ** 2)
        te, ye = downsample(t, err, max_points)
        fig.add_trace(
            go.Scatter(
                x=te, y=ye, mode="lines", name="tracking error |p \u2212 p_ref|",
                line={"color": PALETTE[1], "width": 1.8}, fill="tozeroy", fillcolor="rgba(224,123,26,0.10)",
                hovertemplate="error %{y:.3f} m<extra></extra>",
            ),
            row=4, col=1,
        )
    fig.update_yaxes(title_text="error (m)", rangemode="tozero", row=4, col=1)
    fig.update_xaxes(title_text="time (s)", row=4, col=1)
    fig.update_layout(template=REPORT_TEMPLATE, height=680, margin={"t": 36})
    return fig


def _clearance_note(df: pd.DataFrame, d_safe: float | None) -> str | None:
    c = finite_or_nan(_column(df, "clearance_m"))
    _, hi = _clearance_range(c, d_safe)
    c_max = float(np.nanmax(c))
    if c_max <= hi:
        return None
    return f"The y axis is zoomed to the band near contact; clearance reaches {c_max:.2f} m. Double-click the plot to see it all."


def _thrust_figure(df: pd.DataFrame, limit: float | None, max_points: int) -> go.Figure | None:
    from odin_cosim.cosim.results import THRUST_COLUMNS

    t = _column(df, "time")
    present = [c for c in THRUST_COLUMNS if c in df.columns]
    if t is None or t.size == 0 or not present:
        return None
    fig = new_figure(height=440)
    for k, col in enumerate(present):
        tx, fx = downsample(t, _column(df, col), max_points)
        label = col.replace("thrust_", "T")
        fig.add_trace(
            go.Scatter(
                x=tx, y=fx, mode="lines", name=label, line={"color": PALETTE[k % len(PALETTE)], "width": 1.4},
                hovertemplate=f"{label} %{{y:.2f}} N<extra></extra>",
            )
        )
    if limit is not None and math.isfinite(limit):
        add_hline(fig, limit, label=f"+{limit:g} N limit", color=COLORS["danger"])
        add_hline(fig, -limit, label=f"\u2212{limit:g} N limit", color=COLORS["danger"])
    fig.update_xaxes(title_text="time (s)")
    fig.update_yaxes(title_text="force (N)")
    return fig


def _solve_figure(solve_ms: np.ndarray) -> go.Figure | None:
    if solve_ms.size == 0:
        return None
    counts, edges = np.histogram(solve_ms, bins=min(60, max(5, int(np.sqrt(solve_ms.size)) + 1)))
    centres = 0.5 * (edges[:-1] + edges[1:])
    fig = new_figure(height=400, hovermode="closest", bargap=0.04)
    fig.add_trace(
        go.Bar(
            x=centres, y=counts, width=np.diff(edges), name="solves", marker={"color": COLORS["vehicle"], "opacity": 0.85},
            customdata=np.column_stack([edges[:-1], edges[1:]]),
            hovertemplate="%{customdata[0]:.2f}\u2013%{customdata[1]:.2f} ms: %{y} solves<extra></extra>",
        )
    )
    median, p95 = float(np.median(solve_ms)), float(np.percentile(solve_ms, 95))
    fig.add_vline(x=median, line={"color": COLORS["text"], "dash": "dash", "width": 1.5},
                  annotation_text=f"median {median:.2f} ms", annotation_position="top right",
                  annotation_font={"size": 11})
    fig.add_vline(x=p95, line={"color": COLORS["warning"], "dash": "dot", "width": 1.5},
                  annotation_text=f"p95 {p95:.2f} ms", annotation_position="top left",
                  annotation_font={"size": 11, "color": COLORS["warning"]})
    fig.update_xaxes(title_text="solve time (ms)")
    fig.update_yaxes(title_text="solves")
    fig.update_layout(showlegend=False)
    return fig


def _solve_times(df: pd.DataFrame) -> np.ndarray:
    s = _column(df, "solve_ms")
    if s is None:
        return np.empty(0)
    return s[np.isfinite(s)]


def _obstacles(scenario) -> list:
    return list(getattr(scenario, "obstacles", None) or [])


def _required_clearance(metrics: Mapping) -> float | None:
    """The requirement's ``min_clearance_required_m`` (not the controller's d_safe), if known."""
    value = (metrics or {}).get("min_clearance_required_m")
    if _is_missing(value) or isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None
    return float(value)


def _thrust_limit(metrics: Mapping, scenario=None) -> float | None:
    """``metrics["thrust_limit_n"]``, else the scenario's ``controller.thrust_limit``."""
    value = metrics.get("thrust_limit_n")
    if _is_missing(value):
        value = getattr(getattr(scenario, "controller", None), "thrust_limit", None)
    if _is_missing(value) or isinstance(value, bool):
        return None
    try:
        return abs(float(value))
    except (TypeError, ValueError):
        return None


def run_figures(result, *, max_points: int = MAX_POINTS) -> dict[str, go.Figure | None]:
    """The plotly figures of a run report; None where there is nothing to plot.

    Parameters
    ----------
    result : odin_cosim.cosim.results.RunResult
    max_points : int, optional
        Upper bound on the points per trace.

    Returns
    -------
    dict
        Keys ``"scene"``, ``"positions"``, ``"clearance"``, ``"thrust"``, ``"solve"``.
    """
    df = result.trajectory
    scenario = result.scenario
    d_safe = _d_safe(scenario)
    xyz = [_column(df, c) for c in ("x", "y", "z")]
    positions = np.column_stack(xyz) if all(c is not None for c in xyz) else np.empty((0, 3))
    highlight = {}
    clearance = _column(df, "clearance_m")
    if clearance is not None and positions.shape[0] and np.isfinite(finite_or_nan(clearance)).any():
        i = int(np.nanargmin(finite_or_nan(clearance)))
        highlight["minimum clearance"] = positions[i]
    path_points = np.asarray(result.path_points if result.path_points is not None else np.empty((0, 3)), dtype=float)
    scene = scene_figure(
        path_points,
        positions,
        _obstacles(scenario),
        hull_radius=HULL_RADIUS,
        d_safe=d_safe,
        highlight=highlight,
        max_points=max_points,
        height=620,
    )
    return {
        "scene": scene,
        "positions": _positions_figure(df, max_points),
        "clearance": _clearance_figure(df, d_safe, max_points, required=_required_clearance(result.metrics)),
        "thrust": _thrust_figure(df, _thrust_limit(result.metrics, scenario), max_points),
        "solve": _solve_figure(_solve_times(df)),
    }


# ---------------------------------------------------------------------------
# page


def _fmt_time(value) -> str:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return "" if value is None else str(value)
    return f"{v:.3f}" if math.isfinite(v) else "\u2014"


def _metadata(result, name: str, generated: str) -> list[MetaItem]:
    from odin_cosim import __version__

    scenario, df = result.scenario, result.trajectory
    controller = getattr(scenario, "controller", None)
    items = [MetaItem("Scenario", name), MetaItem("Run date", generated), MetaItem("odin-cosim", __version__)]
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
    if mode is not None or solver is not None:
        items.append(MetaItem("Controller", " / ".join(str(v) for v in (mode, solver) if v is not None)))
    items.append(MetaItem("Obstacles", str(len(_obstacles(scenario)))))
    required = _required_clearance(result.metrics)
    if required is not None:
        items.append(MetaItem("Required clearance", f"{required:g} m"))
    d_safe = _d_safe(scenario)
    if d_safe is not None:
        items.append(MetaItem("d_safe (design)", f"{d_safe:g} m"))
    items.append(MetaItem("Hull radius", f"{HULL_RADIUS:g} m"))
    return items


def _kpis(rows: list[MetricRow]) -> list[MetricRow]:
    by_key = {r.key: r for r in rows}
    out = []
    for key in KPI_KEYS:
        if key in by_key:
            r = by_key[key]
            unit = "" if r.unit == "steps" else r.unit
            out.append(MetricRow(r.key, METRICS[key].kpi_label, r.value, unit, r.tone))
    return out


def _pills(result) -> list[dict]:
    m = result.metrics
    pills = []
    if result.fmu_error:
        pills.append({"text": "FMU error", "tone": "bad"})
    error = getattr(result, "error", None)
    if error and error.get("kind") != "fmu_error":
        pills.append({"text": str(error.get("kind", "error")).replace("_", " "), "tone": "bad"})
    goal = m.get("goal_reached")
    if goal is not None and not _is_missing(goal):
        pills.append({"text": "goal reached" if goal else "goal not reached", "tone": "ok" if goal else "warn"})
    collisions = m.get("collisions")
    if isinstance(collisions, numbers.Real) and not _is_missing(collisions):
        if collisions > 0:
            pills.append({"text": f"{int(collisions):,} collision steps", "tone": "bad"})
        else:
            pills.append({"text": "no collision", "tone": "ok"})
    violations = m.get("safety_violations")
    if isinstance(violations, numbers.Real) and not _is_missing(violations) and violations > 0:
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
        Upper bound on the points per plotted trace.

    Returns
    -------
    str
        The HTML page; every user-given string in it is escaped.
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
    stem = _file_stem(name)
    d_safe = _d_safe(scenario)
    metrics = dict(result.metrics or {})
    required = metrics.get("min_clearance_required_m")
    rows = metric_rows(metrics, d_safe=required if isinstance(required, numbers.Real) else d_safe)
    failures = result.failures() if hasattr(result, "failures") else []
    from odin_cosim.cosim.metrics import summary_notes

    notes = summary_notes(metrics)

    figs = run_figures(result, max_points=max_points)
    blocks = {
        key: Figure.from_plotly(f"fig-{key}", fig, {"toImageButtonOptions": {"filename": f"{stem}-{key}"}})
        for key, fig in figs.items()
        if fig is not None
    }
    solve_ms = _solve_times(result.trajectory)
    clearance_note = _clearance_note(result.trajectory, d_safe) if figs.get("clearance") is not None else None
    events = _events(getattr(result, "events", None))
    toml_text = scenario.to_toml() if hasattr(scenario, "to_toml") else ""

    nav = [("metrics", "Metrics"), ("view-3d", "3D view"), ("positions", "Positions"), ("clearance", "Clearance"),
           ("thrust", "Thrusters"), ("solve-times", "Solve times"), ("events", "Events"), ("scenario", "Scenario")]
    return render_page(
        "run_report.html",
        meta=_metadata(result, name, format_timestamp(when)),
        generated_at=when,
        nav=nav,
        name=name,
        pills=_pills(result),
        kpis=_kpis(rows),
        metrics=rows,
        fig=blocks,
        figures=list(blocks.values()),
        d_safe=d_safe,
        clearance_note=clearance_note,
        thrust_limit=_thrust_limit(metrics, scenario),
        n_obstacles=len(_obstacles(scenario)),
        n_solves=int(solve_ms.size),
        status_counts=_status_counts(result.trajectory),
        events=events[:MAX_EVENTS_SHOWN],
        events_total=len(events),
        fmu_error=getattr(result, "fmu_error", None),
        failures=failures,
        notes=notes,
        toml=toml_text,
        max_points=max_points,
        pack_plotly=True,
    )


def write_run_report(result, path: str | os.PathLike, **kwargs) -> Path:
    """Render the run report and write it to ``path`` (atomically: temporary file, then rename).

    Parameters
    ----------
    result : odin_cosim.cosim.results.RunResult
    path : str or os.PathLike
        Target file, e.g. ``reports/paper-3d/report.html``; its folder is created.
    **kwargs
        Passed to :func:`render_run_report`.

    Returns
    -------
    pathlib.Path
        The written file.
    """
    target = Path(path)
    html = render_run_report(result, **kwargs)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(html)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return target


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
