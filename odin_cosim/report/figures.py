"""Figures of one run that both reports draw: the one home of the clearance plot and its data helpers.

The run report (:mod:`odin_cosim.report.run_report`) and the verification
report (:mod:`odin_cosim.report.verification_report`) draw the vehicle
clearance (hull and thruster pods) of a run the same way: the contact line, the controller's
``d_safe`` (a design parameter) and, where the run is judged against one,
the required clearance (``Requirements.min_clearance_m``) as its own line
with the part of the run below it in red.  Lower-level helpers (template,
downsampling, reference lines) are in :mod:`odin_cosim.report.plots`.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import plotly.graph_objects as go

from odin_cosim.model.geometry import VehicleShape
from odin_cosim.report.plots import (
    COLORS,
    MAX_POINTS,
    add_hline,
    compact,
    downsample,
    finite_or_nan,
    mark_clearance_minimum,
    new_figure,
    VehiclePose,
)

__all__ = ["column", "positions", "tracking_error", "d_safe_of", "clearance_range", "clearance_figure",
           "closest_approach", "vehicle_pose", "vehicle_shape_of"]


def column(df: pd.DataFrame, name: str) -> np.ndarray | None:
    """Column ``name`` of a trajectory as floats (non-numbers become NaN); None when absent."""
    if not isinstance(df, pd.DataFrame) or name not in df.columns:
        return None
    return pd.to_numeric(df[name], errors="coerce").to_numpy(dtype=float)


def positions(df: pd.DataFrame) -> np.ndarray:
    """The ``(n, 3)`` vehicle positions, empty when a coordinate column is missing."""
    xyz = [column(df, c) for c in ("x", "y", "z")]
    return np.column_stack(xyz) if all(c is not None for c in xyz) else np.empty((0, 3))


def tracking_error(df: pd.DataFrame) -> np.ndarray | None:
    """``|p - p_ref|`` at every step (m); None without the reference columns."""
    cols = [column(df, c) for c in ("x", "y", "z", "ref_x", "ref_y", "ref_z")]
    if any(c is None for c in cols):
        return None
    return np.sqrt((cols[0] - cols[3]) ** 2 + (cols[1] - cols[4]) ** 2 + (cols[2] - cols[5]) ** 2)


def closest_approach(df: pd.DataFrame) -> int | None:
    """The row of the smallest vehicle clearance (``clearance_m``), None when the run has none (no obstacles)."""
    c = column(df, "clearance_m")
    if c is None:
        return None
    c = finite_or_nan(c)
    return int(np.nanargmin(c)) if np.isfinite(c).any() else None


def vehicle_shape_of(scenario) -> VehicleShape:
    """The vehicle's shape from the scenario's plant parameters (the paper's when they are unknown)."""
    params = getattr(scenario, "plant_parameters", None)
    try:
        return VehicleShape.of(params() if callable(params) else None)
    except (TypeError, ValueError):
        return VehicleShape.of()


def vehicle_pose(df: pd.DataFrame, scenario, index: int | None, what: str = "closest approach") -> VehiclePose | None:
    """The vehicle (hull and pods, its attitude applied) at row ``index`` of the trajectory, for the figures.

    Parameters
    ----------
    df : pandas.DataFrame
        The trajectory (``time``, ``x y z``, ``phi theta psi``; a missing attitude is level).
    scenario : Scenario or None
        Whose plant parameters place the pods.
    index : int or None
        The row; None gives None.
    what : str, optional
        What the pose is, for its label: ``"vehicle at WHAT (t = ... s)"``.

    Returns
    -------
    VehiclePose or None
        None without a finite position at that row.
    """
    if index is None:
        return None
    pos = positions(df)
    if not 0 <= index < pos.shape[0] or not np.isfinite(pos[index]).all():
        return None
    attitude = [column(df, name) for name in ("phi", "theta", "psi")]
    eta = np.array([0.0 if a is None or not math.isfinite(a[index]) else float(a[index]) for a in attitude])
    centres, radii = vehicle_shape_of(scenario).spheres(pos[index], eta)
    t = column(df, "time")
    when = f" (t = {t[index]:.2f} s)" if t is not None and math.isfinite(t[index]) else ""
    return VehiclePose(centres, radii, f"vehicle at {what}{when}")


def d_safe_of(scenario) -> float | None:
    """The controller's ``d_safe`` of a scenario (m), None when it has none (a user's controller has none)."""
    controller = getattr(scenario, "controller", None)
    if getattr(controller, "user", None) is not None:
        return None
    value = getattr(controller, "d_safe", None)
    return None if value is None else float(value)


def clearance_range(c: np.ndarray, band: float | None) -> tuple[float, float]:
    """A y range that shows the band near contact well, not the far-away part of the run.

    ``band`` is the largest line drawn near contact (d_safe or the required
    clearance), in m.
    """
    c_min, c_max = float(np.nanmin(c)), float(np.nanmax(c))
    band = band or 0.0
    span = max(1.0, 6.0 * band, 3.0 * abs(c_min) + 4.0 * band)
    hi = min(c_max, max(c_min, 0.0) + span)
    lo = min(c_min, 0.0)
    pad = 0.06 * (hi - lo or 1.0)
    return lo - pad, hi + pad


def clearance_figure(
    df: pd.DataFrame,
    d_safe: float | None = None,
    max_points: int = MAX_POINTS,
    height: int = 400,
    *,
    required: float | None = None,
) -> go.Figure | None:
    """Vehicle clearance (hull and thruster pods) over time, with contact, d_safe and (optionally) the required clearance.

    Parameters
    ----------
    df : pandas.DataFrame
        The trajectory (``time`` and ``clearance_m`` columns).
    d_safe : float, optional
        The controller's safety distance (m): a dashed line, labelled as such.
    max_points : int, optional
        Upper bound on the points per trace.
    height : int, optional
        Figure height (px).
    required : float, optional
        The required clearance (m): the shaded band below it, its own line,
        and the stretches of the run below it drawn in red.  Without it the
        band is drawn below ``d_safe``.

    Returns
    -------
    plotly.graph_objects.Figure or None
        None when the run has no finite clearance (no obstacles).
    """
    if not isinstance(height, int) or height < 100:
        raise ValueError(f"height={height!r} must be an integer >= 100 (px)")
    for name, value in (("d_safe", d_safe), ("required", required)):
        if value is not None and not (math.isfinite(value) and value >= 0):
            raise ValueError(f"{name}={value!r} must be a finite number >= 0")
    t, c = column(df, "time"), column(df, "clearance_m")
    if t is None or c is None:
        return None
    c = finite_or_nan(c)
    if not np.isfinite(c).any():
        return None
    fig = new_figure(height=height)
    band_top = required if required is not None else d_safe
    if band_top is not None and band_top > 0:
        fig.add_hrect(y0=0.0, y1=float(band_top), fillcolor=COLORS["warning"], opacity=0.08, line_width=0, layer="below")
    tc, yc = downsample(t, c, max_points)
    fig.add_trace(
        go.Scatter(
            x=tc, y=yc, mode="lines", name="vehicle clearance", line={"color": COLORS["vehicle"], "width": 2},
            hovertemplate="clearance %{y:.3f} m<extra></extra>",
        )
    )
    if required is not None:
        below = np.where(yc < required, yc, np.nan)
        if np.isfinite(below).any():
            fig.add_trace(
                go.Scatter(
                    x=tc, y=compact(below), mode="lines", name="below the requirement",
                    line={"color": COLORS["danger"], "width": 3},
                    hovertemplate="below the requirement %{y:.3f} m<extra></extra>",
                )
            )
        add_hline(fig, required, label=f"required {required:g} m", color=COLORS["danger"], dash="dash",
                  label_position="top right")
    mark_clearance_minimum(fig, t, c, d_safe, alarm_below=required if required is not None else 0.0, size=10, ay=-44)
    band = max(required or 0.0, d_safe or 0.0)
    fig.update_yaxes(title_text="clearance (m)", range=list(clearance_range(c, band)))
    fig.update_xaxes(title_text="time (s)")
    return fig
