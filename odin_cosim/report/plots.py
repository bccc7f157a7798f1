"""Plotting helpers shared by the HTML reports.

Layout defaults (one light template, a system font stack, a colour palette),
downsampling that keeps the envelope of a signal, sphere meshes for
obstacles, reference lines, and :func:`figure_json`, which serialises a
figure so it can be embedded in a ``<script type="application/json">`` block
without any way for a string inside it to end the block.

Every function here works on plain arrays and attributes, so the run report
and the verification report can both use them.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import plotly.graph_objects as go
import plotly.io as pio
from plotly.io.json import to_json_plotly

__all__ = [
    "mark_clearance_minimum",
    "FONT_FAMILY",
    "MONO_FAMILY",
    "PALETTE",
    "COLORS",
    "MAX_POINTS",
    "REPORT_TEMPLATE",
    "PLOTLY_CONFIG",
    "new_figure",
    "finite_or_nan",
    "stride_indices",
    "envelope_indices",
    "downsample",
    "compact",
    "sphere_mesh",
    "spheres_trace",
    "add_hline",
    "VehiclePose",
    "vehicle_trace",
    "scene_box",
    "scene_figure",
    "top_view_figure",
    "figure_json",
]

FONT_FAMILY = (
    'system-ui, -apple-system, "Segoe UI", Roboto, "Helvetica Neue", '
    '"Noto Sans", "Liberation Sans", Arial, sans-serif'
)
"""System font stack (no web fonts: the reports work offline)."""
MONO_FAMILY = 'ui-monospace, "SFMono-Regular", "DejaVu Sans Mono", Menlo, Consolas, monospace'
"""Monospace font stack."""

PALETTE = (
    "#1f5fa8",  # blue
    "#e07b1a",  # orange
    "#2a9d5c",  # green
    "#c23b3b",  # red
    "#7b4fb0",  # purple
    "#8c6d46",  # brown
    "#d4589f",  # pink
    "#5f6b7a",  # slate
)
"""Qualitative colour cycle (eight colours: one per thruster)."""

COLORS = {
    "vehicle": "#1f5fa8",
    "reference": "#6b7280",
    "obstacle": "#c23b3b",
    "envelope": "#e07b1a",
    "start": "#2a9d5c",
    "goal": "#7b4fb0",
    "danger": "#c23b3b",
    "warning": "#d98a00",
    "grid": "#e5e7eb",
    "text": "#1f2937",
    "muted": "#6b7280",
}
"""Semantic colours used across the reports."""

MAX_POINTS = 2000
"""Default upper bound on the number of points in one plotted trace."""


def _build_template() -> go.layout.Template:
    base = pio.templates["plotly_white"].layout
    template = go.layout.Template(layout=base)
    template.layout.update(
        font={"family": FONT_FAMILY, "size": 12, "color": COLORS["text"]},
        colorway=list(PALETTE),
        margin={"l": 64, "r": 24, "t": 48, "b": 48},
        hovermode="x unified",
        hoverlabel={"font": {"family": FONT_FAMILY}},
        legend={
            "orientation": "h",
            "yanchor": "bottom",
            "y": 1.02,
            "xanchor": "left",
            "x": 0.0,
            "bgcolor": "rgba(255,255,255,0)",
        },
        title={"font": {"size": 14}, "x": 0.0, "xanchor": "left", "pad": {"l": 4}},
        paper_bgcolor="#ffffff",
        plot_bgcolor="#ffffff",
    )
    template.layout.xaxis.update(gridcolor=COLORS["grid"], zeroline=False, showline=True, linecolor="#9ca3af", ticks="outside")
    template.layout.yaxis.update(gridcolor=COLORS["grid"], zeroline=False, showline=True, linecolor="#9ca3af", ticks="outside")
    return template


REPORT_TEMPLATE = _build_template()
"""The plotly template of every report figure (``plotly_white`` layout, no trace defaults)."""

PLOTLY_CONFIG = {
    "responsive": True,
    "displaylogo": False,
    "scrollZoom": False,
    "modeBarButtonsToRemove": ["select2d", "lasso2d", "sendDataToCloud"],
    "showSendToCloud": False,
    "toImageButtonOptions": {"format": "png", "scale": 2},
}
"""Default plotly.js config of report figures (no plotly server, no logo)."""


def new_figure(*, title: str | None = None, height: int = 420, **layout) -> go.Figure:
    """An empty figure with the report layout defaults.

    Parameters
    ----------
    title : str, optional
        Figure title; plotly renders it as text, never as HTML.
    height : int, optional
        Height in pixels.
    **layout
        Further layout properties, applied last.

    Returns
    -------
    plotly.graph_objects.Figure
    """
    fig = go.Figure()
    fig.update_layout(template=REPORT_TEMPLATE, height=height)
    if title is not None:
        fig.update_layout(title={"text": title})
    if layout:
        fig.update_layout(**layout)
    return fig


def finite_or_nan(values) -> np.ndarray:
    """Values as a float array with every non-finite entry (inf, None) replaced by NaN.

    Parameters
    ----------
    values : array_like

    Returns
    -------
    numpy.ndarray
        1-D float array; plotly draws NaN as a gap.
    """
    arr = np.asarray(values, dtype=float).ravel().copy()
    arr[~np.isfinite(arr)] = np.nan
    return arr


def _check_max_points(max_points: int, minimum: int) -> int:
    if isinstance(max_points, bool) or not isinstance(max_points, (int, np.integer)):
        raise TypeError(f"max_points must be an integer, got {type(max_points).__name__}")
    if max_points < minimum:
        raise ValueError(f"max_points must be >= {minimum}, got {max_points}")
    return int(max_points)


def stride_indices(n: int, max_points: int = MAX_POINTS) -> np.ndarray:
    """Evenly spaced indices into ``n`` samples: at most ``max_points``, first and last included.

    Parameters
    ----------
    n : int
        Number of samples.
    max_points : int, optional
        Upper bound on the number of indices (>= 2).

    Returns
    -------
    numpy.ndarray
        Sorted unique integer indices.
    """
    max_points = _check_max_points(max_points, 2)
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    if n <= max_points:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, max_points).round().astype(np.int64))


def envelope_indices(values, max_points: int = MAX_POINTS) -> np.ndarray:
    """Indices that keep the envelope of a signal: the min and max of each bucket.

    Unlike plain striding this never loses a peak, which matters for a
    minimum clearance or a saturated thruster.

    Parameters
    ----------
    values : array_like
        1-D signal; NaN entries are allowed (an all-NaN bucket keeps one NaN
        sample so a gap stays a gap).
    max_points : int, optional
        Upper bound on the number of indices (>= 4).

    Returns
    -------
    numpy.ndarray
        Sorted unique integer indices, first and last sample included.
    """
    max_points = _check_max_points(max_points, 4)
    y = finite_or_nan(values)
    n = y.size
    if n <= max_points:
        return np.arange(n)
    n_buckets = (max_points - 2) // 2
    edges = np.linspace(0, n, n_buckets + 1).round().astype(np.int64)
    starts = edges[:-1][edges[1:] > edges[:-1]]  # non-empty buckets
    bucket = np.repeat(np.arange(starts.size), np.diff(np.append(starts, n)))
    finite = ~np.isnan(y)
    masked_lo = np.where(finite, y, np.inf)
    masked_hi = np.where(finite, y, -np.inf)
    # per bucket: the first minimum, the first maximum (an all-NaN bucket: its first sample)
    # and the first gap sample, so plotly still breaks the line there
    keep = [np.array([0, n - 1], dtype=np.int64)]
    for hit in (
        masked_lo == np.minimum.reduceat(masked_lo, starts)[bucket],
        masked_hi == np.maximum.reduceat(masked_hi, starts)[bucket],
        ~finite,
    ):
        where = np.flatnonzero(hit)
        _, first = np.unique(bucket[where], return_index=True)
        keep.append(where[first])
    idx = np.unique(np.concatenate(keep))
    if idx.size > max_points:  # only when a bucket held gaps: fall back to a stride
        idx = idx[stride_indices(idx.size, max_points)]
    return idx


def compact(values) -> np.ndarray:
    """``values`` (array_like) as a float32 array, non-finite entries as NaN: the precision plots
    need, in half the bytes of float64 in the page."""
    return finite_or_nan(values).astype(np.float32)


def downsample(x, y, max_points: int = MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """``(x, y)`` reduced to at most ``max_points`` samples, keeping the envelope of ``y``.

    Parameters
    ----------
    x, y : array_like
        1-D arrays of the same length.
    max_points : int, optional
        Upper bound on the number of samples.

    Returns
    -------
    tuple of numpy.ndarray
        The kept ``x`` and ``y`` as float32 (see :func:`compact`; non-finite
        ``y`` as NaN).
    """
    x = np.asarray(x, dtype=float).ravel()
    y = finite_or_nan(y)
    if x.shape != y.shape:
        raise ValueError(f"x and y must have the same length, got {x.size} and {y.size}")
    idx = envelope_indices(y, max_points)
    return compact(x[idx]), compact(y[idx])


def sphere_mesh(center: Sequence[float], radius: float, *, n_lat: int = 14, n_lon: int = 24):
    """Vertices and triangles of a UV sphere.

    Parameters
    ----------
    center : sequence of 3 floats
        Sphere centre.
    radius : float
        Sphere radius (> 0).
    n_lat : int, optional
        Number of latitude bands (>= 2).
    n_lon : int, optional
        Number of longitude segments (>= 3).

    Returns
    -------
    vertices : numpy.ndarray
        (V, 3) vertex coordinates.
    faces : numpy.ndarray
        (F, 3) vertex indices of each triangle.
    """
    c = np.asarray(center, dtype=float).ravel()
    if c.shape != (3,):
        raise ValueError(f"center must have 3 coordinates, got {c.size}")
    radius = float(radius)
    if not np.isfinite(radius) or radius <= 0.0:
        raise ValueError(f"radius must be a positive finite number, got {radius}")
    if n_lat < 2 or n_lon < 3:
        raise ValueError(f"need n_lat >= 2 and n_lon >= 3, got {n_lat} and {n_lon}")
    theta = np.linspace(0.0, np.pi, n_lat + 1)[1:-1]  # ring polar angles
    phi = np.linspace(0.0, 2.0 * np.pi, n_lon, endpoint=False)
    tt, pp = np.meshgrid(theta, phi, indexing="ij")
    ring = np.column_stack([(np.sin(tt) * np.cos(pp)).ravel(), (np.sin(tt) * np.sin(pp)).ravel(), np.cos(tt).ravel()])
    unit = np.vstack([[0.0, 0.0, 1.0], ring, [0.0, 0.0, -1.0]])
    vertices = c + radius * unit
    north, south = 0, unit.shape[0] - 1
    n_rings = theta.size

    def vid(r, k):
        return 1 + r * n_lon + (k % n_lon)

    faces = []
    for k in range(n_lon):
        faces.append((north, vid(0, k), vid(0, k + 1)))
        faces.append((south, vid(n_rings - 1, k + 1), vid(n_rings - 1, k)))
    for r in range(n_rings - 1):
        for k in range(n_lon):
            a, b = vid(r, k), vid(r, k + 1)
            c2, d = vid(r + 1, k), vid(r + 1, k + 1)
            faces.append((a, c2, b))
            faces.append((b, c2, d))
    return vertices, np.asarray(faces, dtype=np.int64)


def spheres_trace(
    centers: Iterable[Sequence[float]],
    radii: Iterable[float],
    *,
    name: str,
    color: str,
    opacity: float = 0.35,
    labels: Sequence[str] | None = None,
    **kwargs,
) -> go.Mesh3d | None:
    """One translucent ``Mesh3d`` trace holding several spheres.

    Parameters
    ----------
    centers : iterable of 3-sequences
        Sphere centres.
    radii : iterable of float
        Sphere radii, one per centre.
    name : str
        Legend name.
    color : str
        Mesh colour.
    opacity : float, optional
        Mesh opacity in [0, 1].
    labels : sequence of str, optional
        Hover text of each sphere.
    **kwargs
        Further ``Mesh3d`` properties.

    Returns
    -------
    plotly.graph_objects.Mesh3d or None
        None when there is no sphere.
    """
    centers = [tuple(float(v) for v in c) for c in centers]
    radii = [float(r) for r in radii]
    if len(centers) != len(radii):
        raise ValueError(f"got {len(centers)} centres but {len(radii)} radii")
    if labels is not None and len(labels) != len(centers):
        raise ValueError(f"got {len(centers)} centres but {len(labels)} labels")
    if not centers:
        return None
    verts, faces, text = [], [], []
    offset = 0
    for i, (c, r) in enumerate(zip(centers, radii)):
        v, f = sphere_mesh(c, r)
        verts.append(v)
        faces.append(f + offset)
        offset += v.shape[0]
        if labels is not None:
            text.extend([labels[i]] * v.shape[0])
    v = np.vstack(verts)
    f = np.vstack(faces)
    f = f.astype(np.int32)
    props = {
        "x": compact(v[:, 0]),
        "y": compact(v[:, 1]),
        "z": compact(v[:, 2]),
        "i": f[:, 0],
        "j": f[:, 1],
        "k": f[:, 2],
        "name": name,
        "color": color,
        "opacity": opacity,
        "flatshading": False,
        "showlegend": True,
        "lighting": {"ambient": 0.55, "diffuse": 0.7, "specular": 0.2, "roughness": 0.6},
        "lightposition": {"x": 100, "y": 200, "z": 300},
    }
    if labels is not None:
        props["text"] = text
        props["hovertemplate"] = "%{text}<extra></extra>"
    else:
        props["hoverinfo"] = "name"
    props.update(kwargs)
    return go.Mesh3d(**props)


def add_hline(
    fig: go.Figure,
    y: float,
    *,
    label: str | None = None,
    color: str = "#6b7280",
    dash: str = "dash",
    label_position: str = "top right",
    row=None,
    col=None,
) -> None:
    """Add a horizontal reference line across the plot, with an optional label at its right end.

    Parameters
    ----------
    fig : plotly.graph_objects.Figure
    y : float
        Height of the line.
    label : str, optional
        Text written above the line's right end.
    color : str, optional
    dash : str, optional
        Plotly dash style.
    label_position : str, optional
        Where the label sits: "top right", "bottom left", ...
    row, col : int, optional
        Subplot cell, for figures made with ``make_subplots``.
    """
    kwargs = {}
    if row is not None:
        kwargs.update(row=row, col=col if col is not None else 1)
    fig.add_hline(
        y=float(y),
        line={"color": color, "dash": dash, "width": 1.5},
        annotation_text=label,
        annotation_position=label_position,
        annotation_font={"color": color, "size": 11},
        **kwargs,
    )


@dataclass(frozen=True)
class VehiclePose:
    """The vehicle's spheres at one pose, for a figure to draw.

    Made by :func:`odin_cosim.report.figures.vehicle_pose` from a run (the
    pose at its closest approach) and
    :meth:`odin_cosim.model.geometry.VehicleShape.spheres`.
    """

    centres: np.ndarray
    """(9, 3) centres (m): the hull, then the pods of thrusters 1-8, attitude applied."""
    radii: np.ndarray
    """(9,) radii (m): the hull's, then each pod's."""
    label: str
    """Legend and hover text, e.g. ``"vehicle at closest approach (t = 8.1 s)"``."""


def vehicle_trace(pose: VehiclePose) -> go.Mesh3d:
    """The hull sphere and its eight thruster pods as one solid ``Mesh3d`` trace.

    Parameters
    ----------
    pose : VehiclePose

    Returns
    -------
    plotly.graph_objects.Mesh3d
    """
    verts, faces, offset = [], [], 0
    for centre, radius in zip(pose.centres, pose.radii):
        coarse = radius < 0.5 * float(pose.radii.max())
        v, f = sphere_mesh(centre, float(radius), n_lat=6 if coarse else 12, n_lon=10 if coarse else 20)
        verts.append(v)
        faces.append(f + offset)
        offset += v.shape[0]
    v, f = np.vstack(verts), np.vstack(faces).astype(np.int32)
    return go.Mesh3d(
        x=compact(v[:, 0]), y=compact(v[:, 1]), z=compact(v[:, 2]), i=f[:, 0], j=f[:, 1], k=f[:, 2],
        name=pose.label, color=COLORS["vehicle"], opacity=1.0, flatshading=False, showlegend=True,
        hovertemplate=f"{pose.label}<extra></extra>",
        lighting={"ambient": 0.5, "diffuse": 0.8, "specular": 0.3, "roughness": 0.5},
        lightposition={"x": 100, "y": 200, "z": 300},
    )


def scene_box(path, positions, obstacles: Iterable = (), vehicle: VehiclePose | None = None, *,
              min_fraction: float = 0.2, pad: float = 0.06) -> tuple[np.ndarray, np.ndarray]:
    """Axis ranges ``(lo, hi)`` that hold the path, trajectory, obstacles and vehicle, with a margin.

    An axis spanning less than ``min_fraction`` of the largest span is
    widened to it around its centre, so a flat or straight run keeps some
    depth; every axis gets ``pad`` of the largest span on each side.

    Parameters
    ----------
    path, positions : array_like
        (N, 3) points (may be empty).
    obstacles : iterable
        Objects with ``.center`` and ``.radius``.
    vehicle : VehiclePose, optional
    min_fraction, pad : float, optional

    Returns
    -------
    lo, hi : numpy.ndarray
        3 floats each (m); a 2 m cube around the origin when there is nothing.
    """
    boxes = [np.asarray(path, dtype=float).reshape(-1, 3), np.asarray(positions, dtype=float).reshape(-1, 3)]
    for o in obstacles:
        c, r = np.asarray(o.center, dtype=float), float(o.radius)
        boxes.append(np.vstack([c - r, c + r]))
    if vehicle is not None:
        boxes.append(np.vstack([vehicle.centres - vehicle.radii[:, None], vehicle.centres + vehicle.radii[:, None]]))
    pts = np.vstack(boxes)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if pts.shape[0] == 0:
        return np.full(3, -1.0), np.full(3, 1.0)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    largest = max(float((hi - lo).max()), 1.0)
    span = np.maximum(hi - lo, min_fraction * largest) + 2.0 * pad * largest
    centre = 0.5 * (lo + hi)
    return centre - span / 2, centre + span / 2


def scene_figure(
    path_points,
    positions,
    obstacles: Iterable = (),
    *,
    hull_radius: float | None = None,
    d_safe: float | None = None,
    highlight: Mapping[str, Sequence[float]] | None = None,
    vehicle: VehiclePose | None = None,
    max_points: int = MAX_POINTS,
    height: int = 600,
    title: str | None = None,
) -> go.Figure:
    """Interactive 3D view: reference path, vehicle trajectory, obstacles, start and goal, the vehicle at a pose.

    The axis ranges hold the whole path, trajectory, goal, obstacles and
    vehicle whatever their aspect (see :func:`scene_box`), and the camera
    stands far enough back to see all of it.

    Parameters
    ----------
    path_points : array_like
        (N, 3) points of the reference path (may be empty).
    positions : array_like
        (M, 3) vehicle positions (may be empty).
    obstacles : iterable
        Objects with ``.center`` (3 floats) and ``.radius``.
    hull_radius : float, optional
        Vehicle hull radius; with ``d_safe`` it adds the (hidden by default)
        safety envelope ``radius + hull_radius + d_safe`` of each obstacle:
        the vehicle centre must stay outside it.
    d_safe : float, optional
        Safety distance, hull to obstacle surface.
    highlight : mapping of str to 3 floats, optional
        Extra labelled markers, e.g. ``{"minimum clearance": (x, y, z)}``.
    vehicle : VehiclePose, optional
        The vehicle (hull and thruster pods, attitude applied) drawn where it is.
    max_points : int, optional
        Upper bound on the points per line.
    height : int, optional
        Height in pixels.
    title : str, optional
        Figure title.

    Returns
    -------
    plotly.graph_objects.Figure
    """
    path = np.asarray(path_points, dtype=float).reshape(-1, 3)
    pos = np.asarray(positions, dtype=float).reshape(-1, 3)
    obstacles = list(obstacles)
    fig = new_figure(title=title, height=height, hovermode="closest")

    spheres = spheres_trace(
        [o.center for o in obstacles],
        [o.radius for o in obstacles],
        name="obstacles",
        color=COLORS["obstacle"],
        opacity=0.38,
        labels=[f"obstacle {i + 1}: r = {float(o.radius):.3g} m" for i, o in enumerate(obstacles)],
    )
    if spheres is not None:
        fig.add_trace(spheres)
        if hull_radius is not None and d_safe is not None:
            fig.add_trace(
                spheres_trace(
                    [o.center for o in obstacles],
                    [float(o.radius) + float(hull_radius) + float(d_safe) for o in obstacles],
                    name="safety envelope",
                    color=COLORS["envelope"],
                    opacity=0.12,
                    labels=[f"obstacle {i + 1}: keep-out for the centre" for i in range(len(obstacles))],
                    visible="legendonly",
                )
            )
    for points, name, hover, line in (
        (path, "reference path", "reference", {"color": COLORS["reference"], "width": 4, "dash": "dash"}),
        (pos, "vehicle path", "vehicle", {"color": COLORS["vehicle"], "width": 6}),
    ):
        if points.shape[0]:
            kept = points[stride_indices(points.shape[0], max_points)]
            fig.add_trace(
                go.Scatter3d(
                    x=compact(kept[:, 0]), y=compact(kept[:, 1]), z=compact(kept[:, 2]), mode="lines", name=name,
                    line=line, hovertemplate=f"{hover}<br>x %{{x:.2f}} m<br>y %{{y:.2f}} m<br>z %{{z:.2f}} m<extra></extra>",
                )
            )
    if vehicle is not None:
        fig.add_trace(vehicle_trace(vehicle))
    markers = []
    start = path[0] if path.shape[0] else (pos[0] if pos.shape[0] else None)
    goal = path[-1] if path.shape[0] else None
    if start is not None:
        markers.append(("start", start, COLORS["start"], "circle"))
    if goal is not None:
        markers.append(("goal", goal, COLORS["goal"], "diamond"))
    for i, (label, point) in enumerate((highlight or {}).items()):
        markers.append((label, np.asarray(point, dtype=float), PALETTE[(i + 1) % len(PALETTE)], "x"))
    for label, point, color, symbol in markers:
        fig.add_trace(
            go.Scatter3d(
                x=[point[0]], y=[point[1]], z=[point[2]], mode="markers", name=label, text=[label],
                marker={"size": 6, "color": color, "symbol": symbol, "line": {"color": "#ffffff", "width": 1}},
                hovertemplate="%{text}<br>x %{x:.2f} m<br>y %{y:.2f} m<br>z %{z:.2f} m<extra></extra>",
            )
        )
    axis = {"backgroundcolor": "#f8fafc", "gridcolor": "#dfe3ea", "showbackground": True, "zerolinecolor": "#c7ccd4"}
    lo, hi = scene_box(path, pos, obstacles, vehicle)
    span = hi - lo
    ratio = span / span.max()
    # the camera looks at the box centre from a fixed direction; a long box needs it farther back to fit
    eye = np.array([1.4, -1.45, 0.85])
    eye = eye / np.linalg.norm(eye) * 1.35 * float(np.linalg.norm(ratio))
    fig.update_layout(
        scene={
            "aspectmode": "manual",
            "aspectratio": {"x": float(ratio[0]), "y": float(ratio[1]), "z": float(ratio[2])},
            "xaxis": {"title": {"text": "x (m)"}, "range": [float(lo[0]), float(hi[0])], **axis},
            "yaxis": {"title": {"text": "y (m)"}, "range": [float(lo[1]), float(hi[1])], **axis},
            "zaxis": {"title": {"text": "z (m)"}, "range": [float(lo[2]), float(hi[2])], **axis},
            "camera": {"eye": {"x": float(eye[0]), "y": float(eye[1]), "z": float(eye[2])}},
        },
        legend={
            "orientation": "h",
            "x": 0.5,
            "y": 0.0,
            "xanchor": "center",
            "yanchor": "top",
            "font": {"size": 11},
        },
        margin={"l": 0, "r": 0, "t": 40 if title else 24, "b": 56},
        uirevision="scene",
    )
    return fig


def _circle(cx: float, cy: float, r: float, *, fill: str, line: str, opacity: float = 1.0, width: float = 1.0) -> dict:
    return {"type": "circle", "xref": "x", "yref": "y", "x0": cx - r, "y0": cy - r, "x1": cx + r, "y1": cy + r,
            "fillcolor": fill, "opacity": opacity, "line": {"color": line, "width": width}, "layer": "above"}


def top_view_figure(
    path_points,
    positions,
    obstacles: Iterable = (),
    *,
    vehicle: VehiclePose | None = None,
    highlight: Mapping[str, Sequence[float]] | None = None,
    max_points: int = MAX_POINTS,
    height: int | None = None,
    title: str | None = None,
    closeup: bool = True,
) -> go.Figure:
    """Top view (x-y, equal scales): path, trajectory, obstacle outlines and the vehicle at a pose.

    Each sphere is drawn as its outline seen from above (a circle of its
    radius around its centre): obstacles, and the hull and thruster pods of
    ``vehicle``.  A 2D figure (SVG, no WebGL): cheap to draw in any browser.

    Parameters
    ----------
    path_points, positions : array_like
        (N, 3) points of the reference path and the vehicle (may be empty).
    obstacles : iterable
        Objects with ``.center`` and ``.radius``.
    vehicle : VehiclePose, optional
        The vehicle drawn where it is.
    highlight : mapping of str to 3 floats, optional
        Extra labelled markers, drawn when there is no ``vehicle`` (which marks its own step).
    max_points : int, optional
        Upper bound on the points per line.
    height : int, optional
        Height in pixels (default: what a plot about 640 px wide needs at equal scales, 300 to 640).
    title : str, optional
    closeup : bool, optional
        With ``vehicle``: a second panel on the right, the same seen close
        around the vehicle (its hull, its pods and the obstacle surfaces near
        it, at equal scales), where the judged clearance can be read.

    Returns
    -------
    plotly.graph_objects.Figure
    """
    path = np.asarray(path_points, dtype=float).reshape(-1, 3)
    pos = np.asarray(positions, dtype=float).reshape(-1, 3)
    obstacles = list(obstacles)
    lo, hi = scene_box(path, pos, obstacles, vehicle, min_fraction=0.0)
    closeup = bool(closeup) and vehicle is not None
    main_width = 0.6 if closeup else 1.0
    if height is None:
        height = int(np.clip(200 + 640 * main_width * (hi[1] - lo[1]) / (hi[0] - lo[0]), 320, 640))
    fig = new_figure(title=title, height=height, hovermode="closest")
    shapes = []
    if obstacles:
        for o in obstacles:
            shapes.append(_circle(float(o.center[0]), float(o.center[1]), float(o.radius), fill=COLORS["obstacle"],
                                  line=COLORS["obstacle"], opacity=0.38))
        fig.add_trace(go.Scatter(
            x=[float(o.center[0]) for o in obstacles], y=[float(o.center[1]) for o in obstacles], mode="markers",
            name="obstacles", showlegend=False, marker={"color": COLORS["obstacle"], "size": 5, "symbol": "circle"},
            text=[f"obstacle {i + 1}: r = {float(o.radius):.3g} m, z = {float(o.center[2]):.3g} m"
                  for i, o in enumerate(obstacles)],
            hovertemplate="%{text}<extra></extra>",
        ))
    for points, name, line in (
        (path, "reference path", {"color": COLORS["reference"], "width": 2, "dash": "dash"}),
        (pos, "vehicle path", {"color": COLORS["vehicle"], "width": 2}),
    ):
        if points.shape[0]:
            kept = points[stride_indices(points.shape[0], max_points)]
            fig.add_trace(go.Scatter(
                x=compact(kept[:, 0]), y=compact(kept[:, 1]), mode="lines", name=name, line=line,
                hovertemplate=f"{name}<br>x %{{x:.2f}} m<br>y %{{y:.2f}} m<extra></extra>",
            ))
    if vehicle is not None:
        for k, (centre, radius) in enumerate(zip(vehicle.centres, vehicle.radii)):
            hull = k == 0
            shapes.append(_circle(float(centre[0]), float(centre[1]), float(radius),
                                  fill=COLORS["vehicle"] if hull else "#ffffff", line=COLORS["vehicle"],
                                  opacity=0.55 if hull else 1.0, width=1.0 if hull else 1.5))
        fig.add_trace(go.Scatter(
            x=compact(vehicle.centres[:, 0]), y=compact(vehicle.centres[:, 1]), mode="markers", name=vehicle.label,
            marker={"color": COLORS["vehicle"], "size": 3},
            text=["hull"] + [f"thruster {k} pod" for k in range(1, len(vehicle.centres))],
            hovertemplate=f"{vehicle.label}<br>%{{text}}<extra></extra>",
        ))
    markers = []
    if path.shape[0]:
        markers += [("start", path[0], COLORS["start"], "circle"), ("goal", path[-1], COLORS["goal"], "diamond")]
    elif pos.shape[0]:
        markers.append(("start", pos[0], COLORS["start"], "circle"))
    for i, (label, point) in enumerate((highlight or {}).items() if vehicle is None else ()):  # else: the vehicle marks it
        markers.append((label, np.asarray(point, dtype=float), PALETTE[(i + 1) % len(PALETTE)], "x"))
    for label, point, color, symbol in markers:
        fig.add_trace(go.Scatter(
            x=[float(point[0])], y=[float(point[1])], mode="markers", name=label, text=[label],
            marker={"size": 9, "color": color, "symbol": symbol, "line": {"color": "#ffffff", "width": 1}},
            hovertemplate="%{text}<br>x %{x:.2f} m<br>y %{y:.2f} m<extra></extra>",
        ))
    layout = {
        "xaxis": {"title": {"text": "x (m)"}, "range": [float(lo[0]), float(hi[0])], "constrain": "domain",
                  "domain": [0.0, main_width]},
        "yaxis": {"title": {"text": "y (m)"}, "range": [float(lo[1]), float(hi[1])], "scaleanchor": "x",
                  "scaleratio": 1, "constrain": "domain"},
    }
    if closeup:
        shapes += _closeup(fig, vehicle, obstacles, path, pos, max_points, layout)
    fig.update_layout(shapes=shapes, legend={"font": {"size": 11}}, **layout)
    return fig


def _closeup(fig: go.Figure, vehicle: VehiclePose, obstacles: list, path, pos, max_points: int, layout: dict) -> list:
    """The close-up panel of :func:`top_view_figure` (axes x2, y2): its traces go into ``fig``, its axes into
    ``layout``; returns its shapes."""
    centre = vehicle.centres[0]
    reach = float(np.max(np.linalg.norm(vehicle.centres - centre, axis=1) + vehicle.radii))
    gaps = [float(np.linalg.norm(np.asarray(o.center, dtype=float) - centre)) - float(o.radius) - reach
            for o in obstacles]
    # wide enough for the vehicle, the gap to the nearest obstacle surface and some of that obstacle
    half = float(np.clip(reach + max(min(gaps, default=0.5), 0.0) + 0.35, 2.0 * reach, 3.0))
    shapes = []
    for o in obstacles:
        shapes.append({**_circle(float(o.center[0]), float(o.center[1]), float(o.radius), fill=COLORS["obstacle"],
                                 line=COLORS["obstacle"], opacity=0.38), "xref": "x2", "yref": "y2"})
    for k, (c, radius) in enumerate(zip(vehicle.centres, vehicle.radii)):
        hull = k == 0
        shapes.append({**_circle(float(c[0]), float(c[1]), float(radius), fill=COLORS["vehicle"] if hull else "#ffffff",
                                 line=COLORS["vehicle"], opacity=0.55 if hull else 1.0, width=1.0 if hull else 1.5),
                       "xref": "x2", "yref": "y2"})
    for points, line in ((path, {"color": COLORS["reference"], "width": 1.5, "dash": "dash"}),
                         (pos, {"color": COLORS["vehicle"], "width": 1.5})):
        if points.shape[0]:
            kept = points[stride_indices(points.shape[0], max_points)]
            fig.add_trace(go.Scatter(x=compact(kept[:, 0]), y=compact(kept[:, 1]), mode="lines", line=line,
                                     xaxis="x2", yaxis="y2", showlegend=False, hoverinfo="skip"))
    labels = ["hull"] + [f"thruster {k} pod" for k in range(1, len(vehicle.centres))]
    fig.add_trace(go.Scatter(
        x=compact(vehicle.centres[:, 0]), y=compact(vehicle.centres[:, 1]), mode="markers", xaxis="x2", yaxis="y2",
        marker={"color": COLORS["vehicle"], "size": 3}, showlegend=False, text=labels,
        hovertemplate=f"{vehicle.label}<br>%{{text}}<extra></extra>",
    ))
    layout["xaxis2"] = {"title": {"text": "x (m), close-up"}, "range": [float(centre[0] - half), float(centre[0] + half)],
                        "domain": [layout["xaxis"]["domain"][1] + 0.08, 1.0], "constrain": "domain", "anchor": "y2"}
    layout["yaxis2"] = {"range": [float(centre[1] - half), float(centre[1] + half)], "scaleanchor": "x2",
                        "scaleratio": 1, "constrain": "domain", "anchor": "x2"}
    return shapes


_JSON_ESCAPES = {"<": "\\u003c", ">": "\\u003e", "&": "\\u0026", "\u2028": "\\u2028", "\u2029": "\\u2029"}


def figure_json(fig: go.Figure, config: Mapping | None = None) -> str:
    """The figure (and its plotly.js config) as JSON that is safe inside an HTML ``<script>``.

    The JSON comes from plotly's own encoder; on top of that every ``<``,
    ``>``, ``&`` and U+2028/U+2029 is written as a ``\\uXXXX`` escape (valid
    JSON, the same value), so no string in the figure, e.g. a title of
    ``</script><script>...``, can end the script block or open a comment.

    Parameters
    ----------
    fig : plotly.graph_objects.Figure
    config : mapping, optional
        plotly.js config merged over :data:`PLOTLY_CONFIG`.

    Returns
    -------
    str
        JSON of ``{"data": [...], "layout": {...}, "config": {...}}``.
    """
    merged = json.loads(json.dumps(PLOTLY_CONFIG))
    for key, value in (config or {}).items():
        if isinstance(value, Mapping) and isinstance(merged.get(key), dict):
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = value
    spec = fig.to_plotly_json()
    text = to_json_plotly({"data": spec.get("data", []), "layout": spec.get("layout", {}), "config": merged})
    for raw, escaped in _JSON_ESCAPES.items():
        text = text.replace(raw, escaped)
    return text


def mark_clearance_minimum(fig, t, c, d_safe=None, *, alarm_below: float = 0.0, size: int = 9, ay: int = -46):
    """Mark the minimum of a clearance trace and draw the d_safe and contact lines.

    Parameters
    ----------
    fig : plotly.graph_objects.Figure
    t, c : array_like
        Time (s) and vehicle clearance (m); ``c`` must have a finite entry.
    d_safe : float, optional
        Safety distance (m); a dashed line when given.
    alarm_below : float
        The minimum marker turns red below this clearance (m).
    size : int
        Marker size.
    ay : int
        Vertical offset of the annotation (px).
    """
    i = int(np.nanargmin(c))
    fig.add_trace(
        go.Scatter(
            x=[t[i]], y=[c[i]], mode="markers", name="minimum",
            marker={"color": COLORS["danger"] if c[i] < alarm_below else COLORS["text"], "size": size, "symbol": "x"},
            hovertemplate="minimum %{y:.3f} m at %{x:.2f} s<extra></extra>",
        )
    )
    fig.add_annotation(
        x=float(t[i]), y=float(c[i]), text=f"min {c[i]:.3f} m at {t[i]:.1f} s", showarrow=True, arrowhead=0,
        arrowcolor=COLORS["muted"], ax=0, ay=ay, font={"size": 11}, bgcolor="rgba(255,255,255,0.85)",
    )
    if d_safe is not None:
        add_hline(fig, d_safe, label=f"d_safe = {d_safe:g} m", color=COLORS["warning"], label_position="top left")
    add_hline(fig, 0.0, label="contact", color=COLORS["danger"], dash="solid", label_position="bottom left")
    return i
