"""The run report's figures of the world (issue 27): what the controller knew against what was there.

:func:`world_figures` gives two plotly figures, or none for a run without ``[perception]``,
``[navigation]``, ``[[faults]]`` and ``delay_s``:

``world_scene``
    The true path and, where the trajectory has ``est_x``, ``est_y``, ``est_z``, the
    estimated one (what the controller was given); the true obstacles and the perceived ones
    (the tracks of the metric ``perceived_obstacles``, where the controller thought they were).
``world_timeline``
    How many obstacles the controller knew over time (``known_obstacles``), when each obstacle
    was first detected (``first_detection_s``), and the fault and delay events of the run.

It formats what the result holds and judges nothing.
"""

from __future__ import annotations

import plotly.graph_objects as go

from odin_cosim.report.figures import column as _column
from odin_cosim.report.plots import MAX_POINTS, new_figure, spheres_trace, stride_indices

__all__ = ["world_figures", "has_world", "WORLD_EVENT_KINDS"]

WORLD_EVENT_KINDS = ("thruster_fault", "fault_known", "command_delay", "obstacle_known")
"""The events the timeline marks."""
_TRUE, _ESTIMATED, _PERCEIVED = "#1f4e79", "#d97706", "#dc2626"


def has_world(result) -> bool:
    """Whether the run had any world table (perception, navigation, faults, a command delay)."""
    s = result.scenario
    controller = getattr(s, "controller", None)
    return bool(getattr(s, "perception", None) is not None or getattr(s, "faults", ())
                or getattr(s, "navigation", None) is not None or getattr(controller, "delay_s", 0.0))


def _scene(result, max_points: int) -> go.Figure:
    df = result.trajectory
    fig = new_figure(height=560, scene={"aspectmode": "data", "xaxis_title": "x (m)", "yaxis_title": "y (m)",
                                        "zaxis_title": "z (m)"}, legend={"orientation": "h"})
    keep = stride_indices(len(df), max_points)
    true = [_column(df, c) for c in ("x", "y", "z")]
    fig.add_trace(go.Scatter3d(x=true[0][keep], y=true[1][keep], z=true[2][keep], mode="lines", name="true path",
                               line={"color": _TRUE, "width": 5}))
    est = [_column(df, c) for c in ("est_x", "est_y", "est_z")]
    if all(c is not None for c in est):
        fig.add_trace(go.Scatter3d(x=est[0][keep], y=est[1][keep], z=est[2][keep], mode="lines",
                                   name="estimated path (given to the controller)",
                                   line={"color": _ESTIMATED, "width": 3, "dash": "dash"}))
    obstacles = list(getattr(result.scenario, "obstacles", ()))
    trace = spheres_trace([o.center for o in obstacles], [o.radius for o in obstacles], name="true obstacles",
                          color="#6b7280", opacity=0.25, labels=[f"obstacle {i}" for i in range(len(obstacles))])
    if trace is not None:
        fig.add_trace(trace)
    perceived = (result.metrics or {}).get("perceived_obstacles") or []
    trace = spheres_trace([p["center"] for p in perceived], [p["radius"] for p in perceived],
                          name="perceived obstacles (the controller's tracks)", color=_PERCEIVED, opacity=0.45,
                          labels=[f"obstacle {p['index']}: {p['detections']} detections, known from "
                                  f"{p['known_since_s']:.2f} s" for p in perceived])
    if trace is not None:
        fig.add_trace(trace)
    return fig


def _timeline(result, max_points: int) -> go.Figure:
    df = result.trajectory
    fig = new_figure(height=360, xaxis_title="time (s)", yaxis_title="obstacles known", legend={"orientation": "h"})
    t, known = _column(df, "time"), _column(df, "known_obstacles")
    if t is not None and known is not None:
        keep = stride_indices(len(t), max_points)
        fig.add_trace(go.Scatter(x=t[keep], y=known[keep], mode="lines", line={"shape": "hv", "color": _TRUE},
                                 name="obstacles the controller knows"))
    first = (result.metrics or {}).get("first_detection_s") or {}
    seen = [(k, v) for k, v in first.items() if v is not None]
    if seen and getattr(result.scenario, "perception", None) is not None:
        fig.add_trace(go.Scatter(x=[v for _, v in seen], y=[0.0] * len(seen), mode="markers+text",
                                 text=[f"#{k}" for k, _ in seen], textposition="top center",
                                 marker={"symbol": "diamond", "size": 11, "color": _PERCEIVED},
                                 name="first detection of obstacle #"))
    events = [e for e in (getattr(result, "events", None) or []) if e.get("kind") in WORLD_EVENT_KINDS[:3]]
    for e in events:
        colour = "#b91c1c" if e["kind"] == "thruster_fault" else "#15803d" if e["kind"] == "fault_known" else "#6b7280"
        fig.add_vline(x=float(e["time"]), line={"color": colour, "dash": "dot"})
    if events:
        fig.add_trace(go.Scatter(x=[float(e["time"]) for e in events], y=[len(first) + 0.3] * len(events),
                                 mode="markers", marker={"symbol": "triangle-down", "size": 12,
                                                         "color": ["#b91c1c" if e["kind"] == "thruster_fault" else
                                                                   "#15803d" if e["kind"] == "fault_known" else
                                                                   "#6b7280" for e in events]},
                                 text=[f"{e['kind']}: {e['message']}" for e in events], hoverinfo="text+x",
                                 name="fault and delay events"))
    fig.update_yaxes(rangemode="tozero")
    return fig


def world_figures(result, *, max_points: int = MAX_POINTS) -> dict[str, go.Figure]:
    """``{"world_scene": ..., "world_timeline": ...}`` of a run with a world table; ``{}`` without one."""
    if not has_world(result) or _column(result.trajectory, "x") is None:
        return {}
    return {"world_scene": _scene(result, max_points), "world_timeline": _timeline(result, max_points)}
