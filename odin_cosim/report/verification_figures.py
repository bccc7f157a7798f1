"""The figures of the verification report: one run's 3D view and the plot that matters for a property.

Safety gets the shared clearance plot (:func:`odin_cosim.report.figures.clearance_figure`,
the same as the run report's, with the required clearance drawn apart from
the controller's d_safe); tracking the position error with the spans where an
obstacle excuses it; actuators the largest thruster force against the limit;
solver health the solve times by solver status.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping

import numpy as np
import pandas as pd
import plotly.graph_objects as go

from odin_cosim.model.parameters import HULL_RADIUS
from odin_cosim.scenario.requirements import Requirements
from odin_cosim.report.figures import (
    clearance_figure,
    column as _column,
    d_safe_of as _d_safe,
    positions as _positions,
    tracking_error as _tracking_error,
    vehicle_pose as _vehicle_pose,
)
from odin_cosim.report.formatting import is_number as _is_number
from odin_cosim.report.run_figures import thrust_limit
from odin_cosim.report.plots import (
    COLORS,
    MAX_POINTS,
    PALETTE,
    add_hline,
    compact,
    downsample,
    envelope_indices,
    finite_or_nan,
    new_figure,
    scene_figure,
    top_view_figure,
)

__all__ = ["property_figures", "DETAIL_CAPTIONS", "DETAIL_EMPTY"]

_MAX_SPANS = 40
"""Shaded near-obstacle spans drawn in a tracking plot at most."""


def _thrust_peaks(df: pd.DataFrame) -> tuple[np.ndarray, np.ndarray] | None:
    """Largest |thrust| at each step and which thruster (1-based) it was."""
    from odin_cosim.cosim.results import THRUST_COLUMNS

    present = [c for c in THRUST_COLUMNS if isinstance(df, pd.DataFrame) and c in df.columns]
    if not present:
        return None
    u = np.abs(df[present].apply(pd.to_numeric, errors="coerce").to_numpy(dtype=float))
    if u.shape[0] == 0:
        return None
    filled = np.where(np.isnan(u), -np.inf, u)
    which = np.argmax(filled, axis=1)
    peak = filled[np.arange(u.shape[0]), which]
    peak[~np.isfinite(peak)] = np.nan
    numbers_ = np.array([int(re.sub(r"\D", "", c) or k + 1) for k, c in enumerate(present)])
    return peak, numbers_[which]


def _spans(mask: np.ndarray) -> list[tuple[int, int]]:
    """``(first, last)`` index of every run of True in ``mask``."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    d = np.diff(m.astype(np.int8))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist()))


def _tracking_figure(df: pd.DataFrame, details: Mapping, requirements, max_points: int, height: int) -> go.Figure | None:
    t, err = _column(df, "time"), _tracking_error(df)
    if t is None or err is None or t.size == 0:
        return None
    fig = new_figure(height=height)
    clearance = _column(df, "clearance_m")
    if clearance is not None:
        near = clearance <= requirements.influence_m
        for a, b in _spans(near)[:_MAX_SPANS]:
            fig.add_vrect(x0=float(t[a]), x1=float(t[b]), fillcolor=COLORS["obstacle"], opacity=0.07, line_width=0,
                          layer="below")
    te, ye = downsample(t, err, max_points)
    fig.add_trace(go.Scatter(
        x=te, y=ye, mode="lines", name="position error |p \u2212 p_ref|", line={"color": COLORS["vehicle"], "width": 2},
        fill="tozeroy", fillcolor="rgba(31,95,168,0.08)", hovertemplate="error %{y:.3f} m<extra></extra>",
    ))
    bound = details.get("required_rmse_m", requirements.tracking_rmse_m)
    rmse = details.get("rmse_free_m")
    has_bound = _is_number(bound) and math.isfinite(float(bound))
    has_rmse = _is_number(rmse) and math.isfinite(float(rmse))
    rmse_on_top = has_rmse and (not has_bound or float(rmse) >= float(bound))  # the upper line's label above it
    if has_bound:
        add_hline(fig, float(bound), label=f"required RMSE {float(bound):g} m", color=COLORS["danger"],
                  label_position="bottom right" if rmse_on_top else "top right")
    if has_rmse:
        add_hline(fig, float(rmse), label=f"RMSE away from obstacles {float(rmse):.3f} m", color=COLORS["text"],
                  dash="dot", label_position="top right" if rmse_on_top else "bottom right")
    final = err[-1]
    if np.isfinite(final):
        tol = details.get("goal_tolerance_m")
        text = f"final error {final:.3f} m" + (f" (tolerance {float(tol):g} m)" if _is_number(tol) else "")
        fig.add_trace(go.Scatter(
            x=[t[-1]], y=[final], mode="markers", name=f"final error {final:.3f} m", text=[text],
            marker={"color": COLORS["goal"], "size": 9, "symbol": "diamond"},
            hovertemplate="%{text}<extra></extra>",
        ))
    fig.update_xaxes(title_text="time (s)")
    fig.update_yaxes(title_text="position error (m)", rangemode="tozero")
    return fig


def _actuator_figure(df: pd.DataFrame, limit: float | None, max_points: int, height: int) -> go.Figure | None:
    t, peaks = _column(df, "time"), _thrust_peaks(df)
    if t is None or peaks is None:
        return None
    peak, which = peaks
    if not np.isfinite(peak).any():
        return None
    idx = envelope_indices(peak, max_points)
    fig = new_figure(height=height)
    fig.add_trace(go.Scatter(
        x=compact(t[idx]), y=compact(peak[idx]), customdata=which[idx], mode="lines", name="max |thrust| over the 8 thrusters",
        line={"color": COLORS["vehicle"], "width": 1.8}, fill="tozeroy", fillcolor="rgba(31,95,168,0.08)",
        hovertemplate="%{y:.2f} N (T%{customdata})<extra></extra>",
    ))
    i = int(np.nanargmax(peak))
    over = limit is not None and peak[i] > limit
    fig.add_trace(go.Scatter(
        x=[t[i]], y=[peak[i]], mode="markers", name="peak", marker={"color": COLORS["danger"] if over else COLORS["text"], "size": 10, "symbol": "x"},
        hovertemplate="peak %{y:.2f} N at %{x:.2f} s<extra></extra>",
    ))
    fig.add_annotation(x=float(t[i]), y=float(peak[i]), text=f"peak {peak[i]:.2f} N (T{int(which[i])}) at {t[i]:.1f} s",
                       showarrow=True, arrowhead=0, ax=30, ay=-30, arrowcolor=COLORS["muted"], font={"size": 11},
                       bgcolor="rgba(255,255,255,0.85)", xanchor="left")
    if limit is not None:
        add_hline(fig, limit, label=f"limit {limit:g} N", color=COLORS["danger"], label_position="bottom right")
        top = max(float(np.nanmax(peak)), limit) * 1.12
        fig.update_yaxes(range=[0.0, top])
    fig.update_xaxes(title_text="time (s)")
    fig.update_yaxes(title_text="max |thrust| (N)")
    return fig


def _solver_figure(df: pd.DataFrame, max_points: int, height: int) -> go.Figure | None:
    t, s = _column(df, "time"), _column(df, "solve_ms")
    if t is None or s is None:
        return None
    solved = np.isfinite(s)
    if not solved.any():
        return None
    status = (df["solver_status"].astype(str).to_numpy() if "solver_status" in df.columns
              else np.full(len(df), "ok", dtype=object))
    fig = new_figure(height=height, hovermode="closest")
    statuses = sorted(set(status[solved].tolist()), key=lambda v: (v != "ok", v))
    warn_colors = (COLORS["warning"], COLORS["danger"], PALETTE[4], PALETTE[5], PALETTE[6], PALETTE[7])
    for k, name in enumerate(statuses):
        mask = solved & (status == name)
        tt, ss = t[mask], s[mask]
        if tt.size > max_points:
            keep = envelope_indices(ss, max_points)
            tt, ss = tt[keep], ss[keep]
        ok = name == "ok"
        color = COLORS["vehicle"] if ok else warn_colors[(k - (1 if "ok" in statuses else 0)) % len(warn_colors)]
        fig.add_trace(go.Scatter(
            x=compact(tt), y=compact(ss), mode="markers", name=f"{name} ({int(mask.sum()):,})", showlegend=True,
            marker={"color": color, "size": 4 if ok else 9, "symbol": "circle" if ok else "x", "opacity": 0.7 if ok else 1.0},
            hovertemplate=f"{name}: %{{y:.2f}} ms at %{{x:.2f}} s<extra></extra>",
        ))
    p95 = float(np.percentile(s[solved], 95))
    add_hline(fig, p95, label=f"p95 {p95:.2f} ms", color=COLORS["muted"], dash="dot")
    fig.update_xaxes(title_text="time (s)")
    fig.update_yaxes(title_text="solve time (ms)", rangemode="tozero")
    return fig


def _stl_figure(result, details: Mapping, requirements, max_points: int, height: int) -> go.Figure | None:
    """The signals an STL formula reads over time, the sample where its robustness is decided marked."""
    from odin_cosim.cosim.stl import signal_values
    from odin_cosim.scenario.stl import STL_SIGNALS, signals_of

    df, scenario = result.trajectory, result.scenario
    formula = details.get("formula")
    if not isinstance(formula, str) or df.empty:
        return None
    names = [n for n in signals_of(formula) if n != "t"]
    if not names:
        return None
    values = signal_values(df, scenario, requirements, names)
    t = _column(df, "time")
    fig = new_figure(height=height)
    for k, name in enumerate(names):
        unit = STL_SIGNALS[name].unit
        te, ye = downsample(t, np.where(np.isfinite(values[name]), values[name], np.nan), max_points)
        fig.add_trace(go.Scatter(x=te, y=ye, mode="lines", name=f"{name} ({unit})" if unit else name,
                                 line={"color": PALETTE[k % len(PALETTE)], "width": 1.8},
                                 hovertemplate=f"{name} %{{y:.4g}}<extra></extra>"))
    decided = details.get("decided_at_s")
    if _is_number(decided) and math.isfinite(float(decided)):
        fig.add_vline(x=float(decided), line_dash="dash", line_color=COLORS["danger"],
                      annotation_text=f"decided at t = {float(decided):.2f} s", annotation_position="top left")
    fig.update_xaxes(title_text="time (s)")
    return fig


def _judged_against(scenario, requirements) -> Requirements:
    """The requirements given, else the scenario's own, else the defaults."""
    own = getattr(scenario, "requirements", None)
    chosen = requirements if requirements is not None else own if isinstance(own, Requirements) else Requirements()
    if not isinstance(chosen, Requirements):
        raise TypeError(f"requirements={requirements!r} must be a Requirements")
    return chosen


def _highlight(name: str, df: pd.DataFrame, positions: np.ndarray) -> tuple[str, int] | None:
    """The labelled step of the run that matters for property ``name``: ``(what it is, its row)``."""
    if positions.shape[0] == 0:
        return None
    if name == "safety" or name.startswith("stl."):
        c = _column(df, "clearance_m")
        if c is not None and np.isfinite(finite_or_nan(c)).any():
            return "minimum clearance", int(np.nanargmin(finite_or_nan(c)))
    elif name == "tracking":
        err = _tracking_error(df)
        if err is not None and np.isfinite(err).any():
            return "largest position error", int(np.nanargmax(err))
    elif name == "actuators":
        peaks = _thrust_peaks(df)
        if peaks is not None and np.isfinite(peaks[0]).any():
            return "peak thrust", int(np.nanargmax(peaks[0]))
    elif name == "solver_health" and "solver_status" in df.columns:
        bad = np.flatnonzero(df["solver_status"].astype(str).to_numpy() != "ok")
        if bad.size:
            return "first failed solve", int(bad[0])
    c = _column(df, "clearance_m")  # otherwise: where the vehicle came closest to an obstacle
    if c is not None and np.isfinite(finite_or_nan(c)).any():
        return "minimum clearance", int(np.nanargmin(finite_or_nan(c)))
    return None


def property_figures(
    name: str,
    result,
    details: Mapping | None = None,
    *,
    scene: bool = True,
    max_points: int = MAX_POINTS,
    height: int = 460,
    requirements=None,
) -> dict[str, go.Figure | None]:
    """The figures of one run for property ``name``: its 3D view and the property's plot.

    Parameters
    ----------
    name : str
        Property name: ``"safety"`` (clearance against the requirement),
        ``"tracking"`` (position error), ``"actuators"`` (largest |thrust|
        against the limit), ``"solver_health"`` (solve times by status),
        ``"stl.NAME"`` (the signals its formula reads, the deciding sample
        marked); any other name gets the 3D view only.
    result : odin_cosim.cosim.results.RunResult
    details : mapping, optional
        The verdict's details (bounds drawn in the tracking plot).
    scene : bool, optional
        Whether to make the 3D view and the top view (both draw the vehicle, hull and
        pods with its attitude, at the step that matters for the property).
    max_points : int, optional
        Upper bound on the points per trace.
    height : int, optional
        Height of each figure in pixels.
    requirements : Requirements, optional
        What the run was judged against (default: the scenario's own
        ``[requirements]``); the clearance plot draws ``min_clearance_m`` and
        the controller's ``d_safe`` as separate lines.

    Returns
    -------
    dict
        ``"scene"``, ``"top"`` (x-y top view) and ``"detail"``, None where there is nothing to plot.
    """
    if not isinstance(name, str):
        raise TypeError(f"property name must be a str, got {type(name).__name__}")
    df = getattr(result, "trajectory", None)
    if not isinstance(df, pd.DataFrame):
        raise TypeError(f"expected a RunResult with a DataFrame trajectory, got {type(result).__name__}")
    scenario = getattr(result, "scenario", None)
    details = dict(details or {})
    d_safe = _d_safe(scenario)
    req = _judged_against(scenario, requirements)
    out: dict[str, go.Figure | None] = {"scene": None, "top": None, "detail": None}
    if scene:
        positions = _positions(df)
        path = np.asarray(getattr(result, "path_points", None) if getattr(result, "path_points", None) is not None
                          else np.empty((0, 3)), dtype=float).reshape(-1, 3)
        obstacles = list(getattr(scenario, "obstacles", None) or [])
        point = _highlight(name, df, positions)
        pose = _vehicle_pose(df, scenario, point[1], point[0]) if point is not None else None
        highlight = {point[0]: positions[point[1]]} if point is not None else {}
        out["scene"] = scene_figure(
            path,
            positions,
            obstacles,
            hull_radius=HULL_RADIUS,
            d_safe=d_safe,
            highlight=highlight,
            vehicle=pose,
            max_points=max_points,
            height=height,
        )
        out["top"] = top_view_figure(path, positions, obstacles, vehicle=pose, highlight=highlight,
                                     max_points=max_points)
    if name == "safety":
        out["detail"] = clearance_figure(df, d_safe, max_points, height, required=req.min_clearance_m)
    elif name == "tracking":
        out["detail"] = _tracking_figure(df, details, req, max_points, height)
    elif name == "actuators":
        out["detail"] = _actuator_figure(df, thrust_limit(getattr(result, "metrics", None), getattr(result, "scenario", None)), max_points, height)
    elif name == "solver_health":
        out["detail"] = _solver_figure(df, max_points, height)
    elif name.startswith("stl."):
        out["detail"] = _stl_figure(result, details, req, max_points, height)
    return out


DETAIL_CAPTIONS = {
    "safety": "Vehicle clearance (hull sphere and thruster pods) to the nearest obstacle surface; the shaded band is below the required clearance, red where "
              "the run is in it; the controller's d_safe (its design margin) is the separate dashed line.",
    "tracking": "Distance from the vehicle to its reference; shaded spans are near an obstacle (within the influence "
                "distance), where tracking error is excused.",
    "actuators": "Largest thruster force magnitude at each step (hover names the thruster) against the thruster limit.",
    "solver_health": "Wall time of every controller solve, by the solver's status; fallbacks are marked with a cross.",
}
DETAIL_EMPTY = {
    "safety": "The run has no obstacles: clearance is not defined.",
    "tracking": "The run recorded no reference to compare with.",
    "actuators": "The run recorded no thruster forces.",
    "solver_health": "The run timed no controller solve.",
}
