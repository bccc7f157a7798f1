"""The figures of the run report: the 3D scene, positions, clearance, thrusters, solve times.

Each figure function takes the trajectory table (and what it is drawn
against) and returns a plotly figure, or None where there is nothing to plot.
The clearance figure is shared with the verification report
(:mod:`odin_cosim.report.figures`).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping

import numpy as np
import pandas as pd
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from odin_cosim.model.parameters import HULL_RADIUS
from odin_cosim.report.figures import clearance_figure as _clearance_figure
from odin_cosim.report.figures import clearance_range as _clearance_range
from odin_cosim.report.figures import closest_approach as _closest_approach
from odin_cosim.report.figures import column as _column
from odin_cosim.report.figures import d_safe_of as _d_safe
from odin_cosim.report.figures import positions as _positions
from odin_cosim.report.figures import vehicle_pose as _vehicle_pose
from odin_cosim.report.metric_table import is_missing
from odin_cosim.report.plots import COLORS, MAX_POINTS, PALETTE, REPORT_TEMPLATE
from odin_cosim.report.plots import add_hline, downsample, finite_or_nan, new_figure, scene_figure, top_view_figure

__all__ = ["run_figures", "clearance_note", "solve_times", "obstacles_of", "required_clearance", "thrust_limit"]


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


def clearance_note(df: pd.DataFrame, d_safe: float | None) -> str | None:
    """The caption of a clearance figure whose y axis is zoomed to the band near contact, else None."""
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
    # the labels point away from each other (median to the left of its line, p95 to the right) on two
    # heights above the bars, so they never overlap however close the two lines are
    for x, label, color, dash, anchor, y in ((median, f"median {median:.2f} ms", COLORS["text"], "dash", "right", 1.0),
                                             (p95, f"p95 {p95:.2f} ms", COLORS["warning"], "dot", "left", 0.9)):
        fig.add_vline(x=x, line={"color": color, "dash": dash, "width": 1.5})
        fig.add_annotation(x=x, xref="x", y=y, yref="paper", text=label, showarrow=False, xanchor=anchor,
                           yanchor="top", xshift=-4 if anchor == "right" else 4,
                           font={"size": 11, "color": color}, bgcolor="rgba(255,255,255,0.85)")
    fig.update_yaxes(range=[0, float(counts.max()) * 1.25])
    fig.update_xaxes(title_text="solve time (ms)")
    fig.update_yaxes(title_text="solves")
    fig.update_layout(showlegend=False)
    return fig


def solve_times(df: pd.DataFrame) -> np.ndarray:
    """The finite ``solve_ms`` of a trajectory: one per controller solve (ms)."""
    s = _column(df, "solve_ms")
    if s is None:
        return np.empty(0)
    return s[np.isfinite(s)]


def obstacles_of(scenario) -> list:
    """The scenario's obstacles (empty when it has none)."""
    return list(getattr(scenario, "obstacles", None) or [])


def required_clearance(metrics: Mapping) -> float | None:
    """The requirement's ``min_clearance_required_m`` (not the controller's d_safe), if known."""
    value = (metrics or {}).get("min_clearance_required_m")
    if is_missing(value) or isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None
    return float(value)


def thrust_limit(metrics: Mapping | None, scenario=None) -> float | None:
    """``metrics["thrust_limit_n"]``, else the limit the scenario's controller respects.

    The fallback is the one thrust-limit rule,
    :meth:`~odin_cosim.scenario.Scenario.controller_thrust_limit`; None when
    neither is known or the value is not a finite number.
    """
    value = (metrics or {}).get("thrust_limit_n")
    if (is_missing(value) or isinstance(value, bool)) and hasattr(scenario, "controller_thrust_limit"):
        value = scenario.controller_thrust_limit()
    if is_missing(value) or isinstance(value, bool):
        return None
    try:
        v = abs(float(value))
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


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
        Keys ``"scene"``, ``"top"`` (the x-y top view), ``"positions"``, ``"clearance"``, ``"thrust"``,
        ``"solve"``; the scene and the top view draw the vehicle (hull and pods) at its closest approach.
    """
    df = result.trajectory
    scenario = result.scenario
    d_safe = _d_safe(scenario)
    positions = _positions(df)
    closest = _closest_approach(df)
    pose = _vehicle_pose(df, scenario, closest)
    highlight = {"minimum clearance": positions[closest]} if pose is not None else {}
    path_points = np.asarray(result.path_points if result.path_points is not None else np.empty((0, 3)), dtype=float)
    obstacles = obstacles_of(scenario)
    scene = scene_figure(
        path_points,
        positions,
        obstacles,
        hull_radius=HULL_RADIUS,
        d_safe=d_safe,
        highlight=highlight,
        vehicle=pose,
        max_points=max_points,
        height=620,
    )
    top = top_view_figure(path_points, positions, obstacles, vehicle=pose, max_points=max_points)
    return {
        "scene": scene,
        "top": top,
        "positions": _positions_figure(df, max_points),
        "clearance": _clearance_figure(df, d_safe, max_points, required=required_clearance(result.metrics)),
        "thrust": _thrust_figure(df, thrust_limit(result.metrics, scenario), max_points),
        "solve": _solve_figure(solve_times(df)),
    }
