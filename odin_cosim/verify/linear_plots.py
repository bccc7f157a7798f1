"""Plotly figures of the linear analysis (:mod:`odin_cosim.verify.linear`).

* :func:`pole_figure`: eigenvalues of the discrete open loop, the terminal LQR
  closed loop and the unconstrained-MPC closed loop in the complex plane,
  with the unit circle (Schur stability boundary).
* :func:`bode_figure`: magnitude and phase of the surge and heave LQR loops
  broken at the input, with the 0 dB and -180 deg lines.
"""

from __future__ import annotations

import numpy as np
import plotly.graph_objects as go
from plotly.subplots import make_subplots

__all__ = ["pole_figure", "bode_figure", "POLE_STYLES"]

POLE_STYLES: dict[str, dict] = {
    "open_loop": {"name": "open loop", "symbol": "x", "color": "#6b7280"},
    "lqr": {"name": "terminal LQR closed loop", "symbol": "circle-open", "color": "#2563eb"},
    "mpc": {"name": "unconstrained MPC closed loop", "symbol": "diamond-open", "color": "#dc2626"},
}
"""Legend name, marker symbol and colour of each pole set."""

_LOOP_DASH = {"others_open": "dash", "others_closed": "solid"}
_LOOP_LABEL = {"others_open": "channel alone", "others_closed": "loop-at-a-time"}
_CHANNEL_COLOR = {"surge": "#2563eb", "heave": "#059669"}


def pole_figure(poles: dict, *, title: str | None = None, height: int = 520) -> go.Figure:
    """Eigenvalues in the complex plane with the unit circle.

    Parameters
    ----------
    poles : dict of str to array of complex
        ``"open_loop"``, ``"lqr"``, ``"mpc"`` (others are drawn in a default style).
    title : str, optional
    height : int
        Figure height in pixels, > 0.
    """
    if not isinstance(height, int) or height <= 0:
        raise ValueError(f"height={height!r} must be a positive integer")
    fig = go.Figure()
    t = np.linspace(0.0, 2.0 * np.pi, 361)
    fig.add_trace(
        go.Scatter(
            x=np.cos(t), y=np.sin(t), mode="lines", name="unit circle",
            line={"color": "#9ca3af", "width": 1, "dash": "dot"}, hoverinfo="skip",
        )
    )
    for key, values in poles.items():
        z = np.asarray(values, dtype=complex).ravel()
        style = POLE_STYLES.get(key, {"name": key, "symbol": "square-open", "color": "#7c3aed"})
        radius = np.abs(z)
        fig.add_trace(
            go.Scatter(
                x=z.real, y=z.imag, mode="markers", name=f"{style['name']} (max |z| = {radius.max():.4f})",
                marker={"symbol": style["symbol"], "color": style["color"], "size": 9},
                customdata=radius,
                hovertemplate="Re %{x:.5f}<br>Im %{y:.5f}<br>|z| %{customdata:.5f}<extra></extra>",
            )
        )
    fig.update_layout(
        title=title, height=height, xaxis_title="Re z", yaxis_title="Im z",
        legend={"orientation": "h", "y": -0.15}, template="plotly_white",
    )
    fig.update_yaxes(scaleanchor="x", scaleratio=1)
    return fig


def bode_figure(bode: dict, *, title: str | None = None, height: int = 620) -> go.Figure:
    """Bode magnitude (dB) and phase (deg) of the loops in ``bode``.

    Parameters
    ----------
    bode : dict
        ``"CHANNEL/LOOP"`` to ``{"omega", "magnitude_db", "phase_deg"}``
        (see :func:`odin_cosim.verify.linear.bode_data`).
    title : str, optional
    height : int
        Figure height in pixels, > 0.
    """
    if not isinstance(height, int) or height <= 0:
        raise ValueError(f"height={height!r} must be a positive integer")
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.06)
    for key, data in bode.items():
        channel, _, loop = key.partition("/")
        label = f"{channel}, {_LOOP_LABEL.get(loop, loop)}"
        line = {"color": _CHANNEL_COLOR.get(channel, "#7c3aed"), "dash": _LOOP_DASH.get(loop, "solid")}
        omega = np.asarray(data["omega"], dtype=float)
        fig.add_trace(
            go.Scatter(x=omega, y=np.asarray(data["magnitude_db"], dtype=float), name=label, line=line,
                       legendgroup=key),
            row=1, col=1,
        )
        fig.add_trace(
            go.Scatter(x=omega, y=np.asarray(data["phase_deg"], dtype=float), name=label, line=line,
                       legendgroup=key, showlegend=False),
            row=2, col=1,
        )
    fig.add_hline(y=0.0, line={"color": "#6b7280", "dash": "dot", "width": 1}, row=1, col=1)
    fig.add_hline(y=-180.0, line={"color": "#6b7280", "dash": "dot", "width": 1}, row=2, col=1)
    fig.update_xaxes(type="log", row=1, col=1)
    fig.update_xaxes(type="log", title_text="frequency (rad/s)", row=2, col=1)
    fig.update_yaxes(title_text="|L| (dB)", row=1, col=1)
    fig.update_yaxes(title_text="phase (deg)", row=2, col=1)
    fig.update_layout(title=title, height=height, template="plotly_white", legend={"orientation": "h", "y": -0.12})
    return fig
