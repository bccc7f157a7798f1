"""Tests of the run report (odin_cosim.report): content, escaping, offline use, rendering in Chromium."""

from __future__ import annotations

import base64
import fcntl
import gzip
import html as html_lib
import json
import os
import queue
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import plotly.graph_objects as go
import pytest

from odin_cosim import __version__
from odin_cosim.cosim.results import METRIC_KEYS, THRUST_COLUMNS, TRAJECTORY_COLUMNS, RunResult
from odin_cosim.model.parameters import HULL_RADIUS
from odin_cosim.report import plots
from odin_cosim.report.html import Figure, environment
from odin_cosim.report.run_report import format_metric, render_run_report, write_run_outputs, write_run_report

__all__ = ["make_result", "find_chromium", "DevToolsPipe", "load_in_chromium"]

HOSTILE = "</script><script>alert(1)</script>"
SECTION_IDS = ("metrics", "view-3d", "top-view", "positions", "clearance", "thrust", "solve-times", "events", "scenario")
FIGURE_IDS = ("fig-scene", "fig-top", "fig-positions", "fig-clearance", "fig-thrust", "fig-solve")


# ---------------------------------------------------------------------------
# a realistic synthetic run


@dataclass
class _Obstacle:
    center: tuple
    radius: float


@dataclass
class _Controller:
    d_safe: float = 0.2
    solver: str = "fast"
    model: str = "paper"


@dataclass
class _Scenario:
    """Stand-in for odin_cosim.scenario.definition.Scenario with what the report uses."""

    name: str
    obstacles: list
    controller: _Controller = field(default_factory=_Controller)
    duration: float = 55.0
    vehicle: str = "paper"

    def to_toml(self) -> str:
        lines = [
            f"name = {json.dumps(self.name)}",
            f"duration = {self.duration}",
            f'vehicle = "{self.vehicle}"',
            "",
            "[path]",
            "waypoints = [[0, 0, 0], [2, 2, 3], [4, 5, 6], [7, 4, 9], [10, 12, 12]]",
            "speed = 0.5",
        ]
        for o in self.obstacles:
            lines += ["", "[[obstacles]]", f"center = {list(o.center)}", f"radius = {o.radius}"]
        lines += ["", "[controller]", f"d_safe = {self.controller.d_safe}", f'solver = "{self.controller.solver}"', ""]
        return "\n".join(lines)


def _reference(t: np.ndarray) -> np.ndarray:
    """A smooth 3D path, about 0.5 m/s."""
    return np.column_stack([0.3 * t, 2.0 * np.sin(0.08 * t), 0.2 * t + 0.5 * np.sin(0.05 * t)])


def make_result(n_rows: int = 600, *, name: str = "paper-3d", message: str = "IPOPT: maximum iterations exceeded",
                fmu_error: str | None = None, obstacles: bool = True) -> RunResult:
    """A realistic RunResult: a tracked smooth path past two obstacles, 10 Hz solves, saturating thrusters."""
    h = 0.01 * 5500 / n_rows
    t = np.arange(n_rows) * h
    ref = _reference(t)
    lag = 0.15 * np.exp(-t / 8.0)[:, None] * np.array([1.0, -0.6, 0.4])
    wobble = 0.03 * np.column_stack([np.sin(0.9 * t), np.cos(0.7 * t), np.sin(0.5 * t)])
    pos = ref + lag + wobble
    obs = []
    if obstacles:
        for ti, offset, r in ((18.0, (0.0, 0.72, 0.0), 0.3), (38.0, (0.0, -0.8, 0.2), 0.35)):
            c = _reference(np.array([ti]))[0] + np.array(offset)
            obs.append(_Obstacle(tuple(float(v) for v in c), r))
    df = pd.DataFrame(0.0, index=np.arange(n_rows), columns=list(TRAJECTORY_COLUMNS))
    df["time"] = t
    df[["x", "y", "z"]] = pos
    df[["ref_x", "ref_y", "ref_z"]] = ref
    df["psi"] = 0.05 * np.sin(0.2 * t)
    df[["u", "v", "w"]] = np.gradient(pos, h, axis=0)
    rng = np.random.default_rng(7)
    for k, col in enumerate(THRUST_COLUMNS):
        raw = 14.0 * np.sin(0.3 * t + k) * np.exp(-t / 30.0) + 0.5 * rng.standard_normal(n_rows)
        df[col] = np.clip(raw, -10.0, 10.0)
    df["tau_x"] = df[list(THRUST_COLUMNS)].sum(axis=1)
    if obs:
        d = np.stack([np.linalg.norm(pos - np.array(o.center), axis=1) for o in obs], axis=1)
        df["centre_distance_m"] = d.min(axis=1)
        df["clearance_m"] = (d - np.array([o.radius for o in obs]) - HULL_RADIUS).min(axis=1)
    else:
        df["centre_distance_m"] = np.inf
        df["clearance_m"] = np.inf
    step = max(1, n_rows // 550)
    solve = np.full(n_rows, np.nan)
    solve[::step] = 8.0 + rng.gamma(2.0, 2.5, size=solve[::step].size)
    df["solve_ms"] = solve
    df["solver_status"] = "ok"
    df.loc[df.index[::step][40:43], "solver_status"] = "fallback_shifted"
    clearance = df["clearance_m"].to_numpy()
    metrics = {
        "min_clearance_m": float(np.min(clearance)),
        "collisions": int(np.sum(clearance < 0)),
        "safety_violations": int(np.sum(clearance < 0.2)),
        "tracking_rmse_m": float(np.sqrt(np.mean(np.sum((pos - ref) ** 2, axis=1)))),
        "final_error_m": float(np.linalg.norm(pos[-1] - ref[-1])),
        "goal_reached": True,
        "time_to_goal_s": float(t[-1]),
        "max_thrust_n": float(np.abs(df[list(THRUST_COLUMNS)].to_numpy()).max()),
        "solver_failures": 3,
        "solve_ms_median": float(np.nanmedian(solve)),
        "solve_ms_p95": float(np.nanpercentile(solve, 95)),
        "solve_ms_max": float(np.nanmax(solve)),
        "wall_s": 12.5,
        "real_time_factor": float(t[-1] / 12.5),
        "thrust_limit_n": 10.0,
        "min_centre_distance_m": float(df["centre_distance_m"].min()),
    }
    events = [
        {"time": 12.3, "kind": "solver_failure", "message": message},
        {"time": 12.4, "kind": "solver_failure", "message": "fallback: shifted previous plan"},
    ]
    path = _reference(np.linspace(0.0, t[-1], 400))
    return RunResult(
        scenario=_Scenario(name=name, obstacles=obs),
        trajectory=df,
        metrics=metrics,
        path_points=path,
        events=events,
        fmu_error=fmu_error,
    )


@pytest.fixture
def result() -> RunResult:
    return make_result(600)


@pytest.fixture
def report_html(result) -> str:
    return render_run_report(result)


def _figure_specs(page: str) -> dict[str, dict]:
    blocks = re.findall(r'<script type="application/json" data-figure="([^"]+)"(?: data-deferred="1")?>(.*?)</script>',
                        page, flags=re.S)
    return {fig_id: json.loads(text) for fig_id, text in blocks}


def _array_len(value) -> int:
    if isinstance(value, dict) and "bdata" in value:
        itemsize = int(re.sub(r"\D", "", value["dtype"]) or 8)
        return len(base64.b64decode(value["bdata"])) // itemsize
    return len(value)


def _array(value) -> np.ndarray:
    if isinstance(value, dict) and "bdata" in value:
        return np.frombuffer(base64.b64decode(value["bdata"]), dtype=np.dtype(value["dtype"]))
    return np.asarray(value, dtype=float)


# ---------------------------------------------------------------------------
# content


def test_report_has_every_section(result, report_html):
    page = report_html
    assert page.startswith("<!DOCTYPE html>")
    for section in SECTION_IDS:
        assert f'id="{section}"' in page, section
    specs = _figure_specs(page)
    assert set(specs) == set(FIGURE_IDS)
    for fig_id in FIGURE_IDS:
        assert f'<div id="{fig_id}"' in page
    # header
    assert "<h1>paper-3d</h1>" in page
    assert f"<dd>{__version__}</dd>" in page
    assert "Run date" in page
    # every metric key (the contract keys and the extras), formatted with units
    assert set(METRIC_KEYS) <= set(result.metrics)
    for key in result.metrics:
        assert f'<span class="key">{key}</span>' in page, key
    assert re.search(r'<td class="num">0\.\d{3}</td>\s*<td class="unit">m</td>', page)
    assert '<td class="unit">ms</td>' in page and '<td class="unit">N</td>' in page
    # events and scenario TOML
    assert "IPOPT: maximum iterations exceeded" in page
    assert "12.300" in page
    assert "[[obstacles]]" in page and "d_safe = 0.2" in page


def test_figures_carry_the_data(result, report_html):
    specs = _figure_specs(report_html)
    scene = specs["fig-scene"]["data"]
    names = [t.get("name") for t in scene]
    assert {"obstacles", "reference path", "vehicle path", "start", "goal", "minimum clearance"} <= set(names)
    mesh = next(t for t in scene if t["name"] == "obstacles")
    assert mesh["type"] == "mesh3d" and 0 < mesh["opacity"] < 1
    # both obstacle spheres are in the mesh, at their radius
    vx, vy, vz = (_array(mesh[a]) for a in "xyz")
    verts = np.column_stack([vx, vy, vz])
    for o in result.scenario.obstacles:
        r = np.linalg.norm(verts - np.array(o.center), axis=1)
        assert np.isclose(r, o.radius).sum() > 50
    # the vehicle at its closest approach: the hull sphere around the minimum-clearance position, and pods
    i = int(np.nanargmin(result.trajectory["clearance_m"].to_numpy()))
    at = result.trajectory[["x", "y", "z"]].to_numpy()[i]
    body = next(t for t in scene if str(t.get("name", "")).startswith("vehicle at closest approach"))
    assert body["type"] == "mesh3d" and body["opacity"] == 1.0
    r = np.linalg.norm(np.column_stack([_array(body[a]) for a in "xyz"]) - at, axis=1)
    assert np.isclose(r, HULL_RADIUS, atol=1e-5).sum() > 50  # the hull
    assert r.max() == pytest.approx(0.356 + 0.052, abs=1e-3)  # the horizontal pods' outer edge
    # the axes hold the whole path and goal, at one scale for all three (true proportions)
    layout = specs["fig-scene"]["layout"]["scene"]
    assert layout["aspectmode"] == "manual"
    spans = np.array([np.ptp(layout[a]["range"]) for a in ("xaxis", "yaxis", "zaxis")])
    ratios = np.array([layout["aspectratio"][a] for a in "xyz"])
    np.testing.assert_allclose(ratios / spans, ratios[0] / spans[0], rtol=1e-6)
    for k, axis in enumerate(("xaxis", "yaxis", "zaxis")):
        lo, hi = layout[axis]["range"]
        assert lo < result.path_points[:, k].min() and result.path_points[:, k].max() < hi
    # the top view draws the same vehicle: the hull and 8 pods as circles, at equal scales, and again in a close-up
    top = specs["fig-top"]["layout"]
    for xref in ("x", "x2"):
        circles = [s for s in top["shapes"] if s["type"] == "circle" and s["xref"] == xref]
        assert len(circles) == len(result.scenario.obstacles) + 9
        hull = circles[len(result.scenario.obstacles)]
        assert ((hull["x0"] + hull["x1"]) / 2, (hull["y0"] + hull["y1"]) / 2) == pytest.approx(tuple(at[:2]))
    assert top["yaxis"]["scaleanchor"] == "x" and top["yaxis2"]["scaleanchor"] == "x2"
    close = top["xaxis2"]["range"]
    assert close[0] < at[0] - 0.408 and at[0] + 0.408 < close[1] and np.ptp(close) <= 6.0  # the vehicle, close

    clearance = specs["fig-clearance"]
    shapes_y = sorted(s["y0"] for s in clearance["layout"]["shapes"] if s["type"] == "line")
    assert shapes_y == pytest.approx([0.0, 0.2])
    thrust = specs["fig-thrust"]
    assert len(thrust["data"]) == 8
    assert sorted(s["y0"] for s in thrust["layout"]["shapes"]) == pytest.approx([-10.0, 10.0])
    bars = specs["fig-solve"]["data"][0]
    assert bars["type"] == "bar"
    n_solves = int(np.isfinite(result.trajectory["solve_ms"]).sum())
    assert _array(bars["y"]).sum() == n_solves
    positions = specs["fig-positions"]["data"]
    assert {t["name"] for t in positions} >= {"vehicle", "reference"}


def test_plotly_js_is_inline_once_and_page_is_offline(report_html):
    page = report_html
    scripts = re.findall(r"<script\b[^>]*>", page, flags=re.I)
    assert not [s for s in scripts if "src" in s.lower()], "no external script"
    # the markup without the script bodies (plotly.js mentions URLs in its strings, loads none)
    markup = re.sub(r"(<script\b[^>]*>).*?(</script>)", r"\1\2", page, flags=re.S | re.I)
    assert len(markup) < 100_000
    assert not re.search(r"<link\b", markup, flags=re.I), "no external stylesheet"
    assert not re.search(r"@import|url\(\s*['\"]?(https?:)?//", markup, flags=re.I), "no remote CSS resource"
    assert not re.search(r"""\b(src|href)\s*=\s*["']?(https?:)?//""", markup, flags=re.I)
    assert not re.search(r"https?://", markup), "no URL outside the scripts"
    from plotly.offline import get_plotlyjs

    # plotly.js is embedded once, gzip-compressed (the page unpacks it), so the page stays small
    packed = re.findall(r"<script type=\"application/gzip\+base64\" data-plotly-packed>(.*?)</script>", page, flags=re.S)
    assert len(packed) == 1
    assert gzip.decompress(base64.b64decode(packed[0])).decode("utf-8") == get_plotlyjs()
    assert get_plotlyjs()[:200] not in page
    assert len(page) < 0.6 * len(get_plotlyjs())
    assert page.count("Plotly.newPlot(") == 1  # one loader for every figure


def test_user_strings_are_escaped():
    res = make_result(300, name=HOSTILE, message=f"solver said {HOSTILE} & <b>bold</b>", fmu_error=f"fmi2Error: {HOSTILE}")
    res.events.append({"time": 1.0, "kind": HOSTILE, "message": "x"})
    res.metrics["note"] = HOSTILE
    page = render_run_report(res)
    benign = render_run_report(make_result(300, fmu_error="fmi2Error: boom"))
    assert "<script>alert" not in page
    assert "alert(1)</script>" not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert "&amp; &lt;b&gt;bold&lt;/b&gt;" in page
    assert len(re.findall(r"<script\b", page)) == len(re.findall(r"<script\b", benign))
    assert "<b>bold" not in page
    # the TOML too
    assert f"name = {html_lib.escape(json.dumps(HOSTILE), quote=True)}".replace("&quot;", "&#34;") in page
    # the page's figure blocks still parse and carry no raw angle bracket
    specs = _figure_specs(page)
    assert set(specs) == set(FIGURE_IDS)


def test_figure_json_cannot_break_out_of_its_script():
    fig = plots.new_figure(title=HOSTILE)
    fig.add_trace(go.Scatter(x=[0, 1], y=[1, 2], name=HOSTILE, text=["<!--", "-->"]))
    text = plots.figure_json(fig, {"toImageButtonOptions": {"filename": HOSTILE}})
    assert not set("<>&") & set(text)
    spec = json.loads(text)
    assert spec["layout"]["title"]["text"] == HOSTILE
    assert spec["data"][0]["name"] == HOSTILE
    assert spec["config"]["toImageButtonOptions"]["filename"] == HOSTILE
    assert spec["config"]["displaylogo"] is False
    block = Figure.from_plotly("fig-hostile", fig)
    rendered = environment().from_string('{% import "macros.html" as m %}{{ m.figure(f, caption=c) }}').render(f=block, c=HOSTILE)
    assert rendered.count("</script>") == 1
    assert "&lt;/script&gt;&lt;script&gt;alert(1)" in rendered  # the caption
    with pytest.raises(ValueError):
        Figure.from_plotly('x" onload="alert(1)', fig)


def test_run_result_write_writes_all_four_files(tmp_path, result):
    written = write_run_outputs(result, tmp_path / "run")
    assert set(written) == {"trajectory.csv", "metrics.json", "report.html", "scenario.toml"}
    for name, path in written.items():
        assert path == tmp_path / "run" / name and path.stat().st_size > 0
    assert not list((tmp_path / "run").glob(".*.tmp"))
    page = (tmp_path / "run" / "report.html").read_text(encoding="utf-8")
    assert "<h1>paper-3d</h1>" in page
    assert (tmp_path / "run" / "scenario.toml").read_text() == result.scenario.to_toml()
    csv = pd.read_csv(tmp_path / "run" / "trajectory.csv")
    assert list(csv.columns) == list(TRAJECTORY_COLUMNS)


def test_write_run_report(tmp_path, result):
    target = write_run_report(result, tmp_path / "deep" / "report.html")
    assert target.read_text(encoding="utf-8").startswith("<!DOCTYPE html>")
    assert [p.name for p in target.parent.iterdir()] == ["report.html"]


def test_typical_run_is_downsampled_and_keeps_the_minimum():
    res = make_result(5500)
    page = render_run_report(res)
    assert len(page.encode()) < 6_500_000
    specs = _figure_specs(page)
    for fig_id, spec in specs.items():
        for trace in spec["data"]:
            if trace["type"] in ("scatter", "scatter3d"):
                assert _array_len(trace["x"]) <= plots.MAX_POINTS, (fig_id, trace.get("name"))
    line = next(t for t in specs["fig-clearance"]["data"] if t["name"] == "vehicle clearance")
    assert _array(line["y"]).min() == pytest.approx(res.trajectory["clearance_m"].min())
    for trace in specs["fig-thrust"]["data"]:  # saturation is kept
        assert np.abs(_array(trace["y"])).max() == pytest.approx(10.0)


def test_run_without_obstacles_events_or_rows():
    res = make_result(200, obstacles=False)
    res.events = []
    page = render_run_report(res)
    assert "no obstacles" in page.lower() and "fig-clearance" not in page
    assert "No solver failure or FMU error." in page
    empty = make_result(50)
    empty.trajectory = empty.trajectory.iloc[:0]
    empty.path_points = np.empty((0, 3))
    page = render_run_report(empty)
    assert "No trajectory was recorded." in page
    assert 'id="fig-scene"' in page


def test_fmu_error_is_shown():
    page = render_run_report(make_result(100, fmu_error="fmi2Error: mass = -1 must be > 0"))
    assert 'id="fmu-error"' in page and "mass = -1 must be &gt; 0" in page
    assert "FMU error" in page


def test_render_rejects_what_is_not_a_result(result):
    with pytest.raises(TypeError):
        render_run_report(object())
    result.trajectory = result.trajectory.drop(columns=["z"])
    with pytest.raises(ValueError, match="z"):
        render_run_report(result)


@pytest.mark.parametrize(
    ("key", "value", "expected"),
    [
        ("min_clearance_m", 0.123456, ("Minimum vehicle clearance (hull and pods)", "0.123", "m")),
        ("min_clearance_m", -0.05, ("Minimum vehicle clearance (hull and pods)", "\u22120.050", "m")),
        ("collisions", 0, ("Collision steps (clearance < 0)", "0", "steps")),
        ("goal_reached", False, ("Goal reached", "no", "")),
        ("time_to_goal_s", None, ("Time to goal", "\u2014", "s")),
        ("solve_ms_p95", float("nan"), ("Solve time, 95th percentile", "\u2014", "ms")),
        ("real_time_factor", 4.4, ("Real-time factor", "4.40", "\u00d7")),
        ("max_current_mps", 0.25, ("Max current", "0.25", "m/s")),
        ("some_count", np.int64(12345), ("Some count", "12,345", "")),
        ("peak_torque_nm", float("inf"), ("Peak torque", "\u221e", "N m")),
    ],
)
def test_format_metric(key, value, expected):
    assert format_metric(key, value) == expected


def test_envelope_downsampling_keeps_extremes_and_gaps():
    y = np.sin(np.linspace(0, 20, 10_000))
    y[5000] = -7.0
    y[7000:7100] = np.nan
    idx = plots.envelope_indices(y, 500)
    assert idx.size <= 500 and idx[0] == 0 and idx[-1] == y.size - 1
    assert 5000 in idx
    assert np.isnan(y[idx]).any()
    x, yd = plots.downsample(np.arange(10), np.arange(10.0), 2000)
    assert x.size == 10
    assert plots.stride_indices(10_000, 2000).size <= 2000
    with pytest.raises(ValueError):
        plots.envelope_indices(y, 3)
    with pytest.raises(TypeError):
        plots.stride_indices(10, 2.5)


def test_sphere_mesh_is_closed():
    verts, faces = plots.sphere_mesh((1.0, 2.0, 3.0), 0.5)
    assert np.allclose(np.linalg.norm(verts - [1, 2, 3], axis=1), 0.5)
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert (counts == 2).all()  # every edge shared by two triangles: watertight
    with pytest.raises(ValueError):
        plots.sphere_mesh((0, 0, 0), -1.0)


# ---------------------------------------------------------------------------
# headless Chromium over the DevTools protocol (--remote-debugging-pipe: no port, no package)

CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
    "--enable-unsafe-swiftshader",  # software WebGL for the 3D view with the GPU disabled
    "--mute-audio",
)


def find_chromium() -> str | None:
    """Path of a Chromium binary: /usr/bin/chromium, else chromium or chromium-browser on PATH."""
    if os.access("/usr/bin/chromium", os.X_OK):
        return "/usr/bin/chromium"
    return shutil.which("chromium") or shutil.which("chromium-browser")


_TRAMPOLINE = (
    "import os, sys; r, w = int(sys.argv[1]), int(sys.argv[2]); "
    "os.dup2(r, 3); os.dup2(w, 4); os.close(r); os.close(w); os.execv(sys.argv[3], sys.argv[3:])"
)
"""Moves the pipe ends to fds 3 and 4, then execs Chromium (instead of an unsafe ``preexec_fn``)."""


class DevToolsPipe:
    """Minimal Chrome DevTools protocol client over ``--remote-debugging-pipe``.

    Chromium reads NUL-terminated JSON commands from fd 3 and writes responses
    and events to fd 4; this starts it (through :data:`_TRAMPOLINE`, no
    ``preexec_fn``) with two OS pipes there.  No port is opened and no
    package is needed.
    """

    def __init__(self, binary: str, user_data_dir: str, timeout: float = 60.0) -> None:
        self.timeout = timeout
        cmd_r, cmd_w = os.pipe()
        evt_r, evt_w = os.pipe()
        # the child's ends go above 9 so that moving them to 3 and 4 cannot clobber one with the other
        child_r = fcntl.fcntl(cmd_r, fcntl.F_DUPFD_CLOEXEC, 10)
        child_w = fcntl.fcntl(evt_w, fcntl.F_DUPFD_CLOEXEC, 10)
        os.close(cmd_r)
        os.close(evt_w)
        args = [binary, *CHROMIUM_FLAGS, f"--user-data-dir={user_data_dir}", "--remote-debugging-pipe", "about:blank"]
        self.proc = subprocess.Popen(
            [sys.executable, "-c", _TRAMPOLINE, str(child_r), str(child_w), *args],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            pass_fds=(child_r, child_w),
        )
        os.close(child_r)
        os.close(child_w)
        self._out = cmd_w
        self._in = evt_r
        self._messages: queue.Queue = queue.Queue()
        self._stderr: list[bytes] = []
        self.events: list[dict] = []
        self._next_id = 0
        threading.Thread(target=self._read, daemon=True).start()
        threading.Thread(target=self._drain_stderr, daemon=True).start()

    def _read(self) -> None:
        buf = b""
        while True:
            try:
                chunk = os.read(self._in, 1 << 16)
            except OSError:
                chunk = b""
            if not chunk:
                self._messages.put(None)
                return
            buf += chunk
            while b"\0" in buf:
                raw, buf = buf.split(b"\0", 1)
                self._messages.put(json.loads(raw))

    def _drain_stderr(self) -> None:
        for line in self.proc.stderr:
            self._stderr.append(line)

    @property
    def stderr(self) -> str:
        return b"".join(self._stderr).decode(errors="replace")

    def _next(self, deadline: float) -> dict:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise TimeoutError(f"no answer from Chromium; its stderr:\n{self.stderr[-3000:]}")
        try:
            msg = self._messages.get(timeout=remaining)
        except queue.Empty:
            raise TimeoutError(f"no answer from Chromium; its stderr:\n{self.stderr[-3000:]}") from None
        if msg is None:
            raise ConnectionError(f"Chromium closed the pipe; its stderr:\n{self.stderr[-3000:]}")
        return msg

    def send(self, method: str, params: dict | None = None, session: str | None = None) -> dict:
        """Send a command and return its result; events that arrive meanwhile go to :attr:`events`."""
        self._next_id += 1
        msg = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        os.write(self._out, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + self.timeout
        while True:
            reply = self._next(deadline)
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            if "method" in reply:
                self._on_event(reply, session)

    def _on_event(self, event: dict, session: str | None) -> None:
        self.events.append(event)
        if event["method"] == "Page.javascriptDialogOpening":  # never leave a dialog blocking the page
            self._next_id += 1
            msg = {"id": self._next_id, "method": "Page.handleJavaScriptDialog", "params": {"accept": False}}
            if event.get("sessionId"):
                msg["sessionId"] = event["sessionId"]
            os.write(self._out, json.dumps(msg).encode() + b"\0")

    def wait_event(self, method: str, timeout: float) -> dict:
        """Wait for the first (already received or new) event ``method``."""
        for event in self.events:
            if event["method"] == method:
                return event
        deadline = time.monotonic() + timeout
        while True:
            msg = self._next(deadline)
            if "method" in msg:
                self._on_event(msg, None)
                if msg["method"] == method:
                    return msg

    def pump(self, seconds: float) -> None:
        """Collect events for ``seconds``."""
        deadline = time.monotonic() + seconds
        while True:
            try:
                msg = self._next(deadline)
            except TimeoutError:
                return
            if "method" in msg:
                self._on_event(msg, None)

    def close(self) -> None:
        try:
            self.send("Browser.close")
        except (OSError, RuntimeError, TimeoutError, ConnectionError):
            pass
        try:
            self.proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=15)
        for fd in (self._out, self._in):
            try:
                os.close(fd)
            except OSError:
                pass


_PROBE = """JSON.stringify({
  ready: document.readyState,
  blocks: document.querySelectorAll('script[type="application/json"][data-figure]').length,
  plots: document.querySelectorAll('.js-plotly-plot').length,
  svgs: document.querySelectorAll('.main-svg').length,
  pending: document.querySelectorAll('.figure--pending').length,
  sceneCanvas: document.querySelectorAll('#fig-scene canvas').length,
  sceneText: (document.getElementById('fig-scene') || {innerText: ''}).innerText.slice(0, 300),
  title: document.title,
  h1: (document.querySelector('h1') || {textContent: ''}).textContent
})"""


def _problems(events: list[dict]) -> list[str]:
    out = []
    for e in events:
        method, p = e["method"], e.get("params", {})
        if method == "Runtime.exceptionThrown":
            d = p.get("exceptionDetails", {})
            out.append("exception: " + str(d.get("exception", {}).get("description") or d.get("text")))
        elif method == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
            out.append("console." + p["type"] + ": " + " ".join(str(a.get("value", a.get("description", ""))) for a in p.get("args", [])))
        elif method == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
            out.append("log: " + p["entry"].get("text", ""))
        elif method == "Page.javascriptDialogOpening":
            out.append("dialog: " + p.get("message", ""))
        elif method == "Network.requestWillBeSent":
            url = p.get("request", {}).get("url", "")
            if not url.startswith(("file:", "data:", "blob:", "about:")):
                out.append("network request: " + url)
    return out


def load_in_chromium(binary: str, page: Path, *, settle: float = 1.0, timeout: float = 60.0) -> tuple[dict, list[str]]:
    """Open ``page`` in headless Chromium; return the DOM probe and every console error, exception, dialog or non-file request."""
    with tempfile.TemporaryDirectory(prefix="odin-chromium-") as profile:
        browser = DevToolsPipe(binary, profile, timeout=timeout)
        try:
            target = browser.send("Target.createTarget", {"url": "about:blank"})["targetId"]
            session = browser.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
            for domain in ("Runtime", "Log", "Page", "Network"):
                browser.send(f"{domain}.enable", session=session)
            browser.events.clear()
            browser.send("Page.navigate", {"url": page.resolve().as_uri()}, session=session)
            browser.wait_event("Page.loadEventFired", timeout)
            deadline = time.monotonic() + timeout
            while True:
                probe = json.loads(browser.send("Runtime.evaluate", {"expression": _PROBE, "returnByValue": True}, session=session)["result"]["value"])
                if probe["plots"] >= probe["blocks"] or _problems(browser.events) or time.monotonic() > deadline:
                    break
                time.sleep(0.2)
            browser.pump(settle)  # late errors (deferred plotly work, WebGL)
            return probe, _problems(browser.events)
        finally:
            browser.close()


CHROMIUM = find_chromium()
needs_chromium = pytest.mark.skipif(CHROMIUM is None, reason="needs Chromium, not found (/usr/bin/chromium, chromium or "
                                    "chromium-browser on PATH): sudo apt-get install chromium (.ci/run installs it)")


@pytest.mark.slow  # a headless browser
@needs_chromium
def test_report_renders_in_headless_chromium(tmp_path):
    res = make_result(5500, name=HOSTILE, message=f"bad {HOSTILE}")
    written = write_run_outputs(res, tmp_path)
    probe, problems = load_in_chromium(CHROMIUM, written["report.html"])
    assert problems == [], problems
    assert probe["blocks"] == len(FIGURE_IDS)
    assert probe["plots"] == len(FIGURE_IDS), probe
    assert probe["svgs"] > len(FIGURE_IDS)
    assert probe["pending"] == 0
    assert probe["sceneCanvas"] > 0, probe  # the WebGL 3D view drew
    assert "webgl" not in probe["sceneText"].lower(), probe["sceneText"]
    assert probe["h1"] == HOSTILE  # shown as text, not run
    assert probe["title"].startswith(HOSTILE)


@needs_chromium
def test_chromium_harness_reports_errors(tmp_path):
    """The harness itself can fail: a page with errors, a dialog and a remote request is caught."""
    bad = tmp_path / "bad.html"
    bad.write_text(
        "<!DOCTYPE html><html><body><p>x</p>"
        "<script>console.error('boom-console');</script>"
        "<script>alert('boom-dialog');</script>"
        "<img src='http://192.0.2.1/x.png'>"
        "<script>undefinedFunction();</script>"
        "</body></html>",
        encoding="utf-8",
    )
    probe, problems = load_in_chromium(CHROMIUM, bad, settle=0.5, timeout=20.0)
    text = "\n".join(problems)
    assert "boom-console" in text
    assert "boom-dialog" in text
    assert "undefinedFunction" in text
    assert "http://192.0.2.1/x.png" in text
    assert probe["plots"] == 0


@pytest.mark.slow
@needs_chromium
def test_chromium_catches_a_report_whose_figures_fail(tmp_path, result):
    """Without plotly.js (or with a broken figure) the page logs a console error the test sees."""
    page = render_run_report(result)
    start = page.index("<script>window.PlotlyConfig")
    bundle_end = page.index("</script>", page.index("data-plotly-packed>", start)) + len("</script>")
    no_plotly = tmp_path / "no-plotly.html"
    no_plotly.write_text(page[:start] + page[bundle_end:], encoding="utf-8")
    probe, problems = load_in_chromium(CHROMIUM, no_plotly, settle=0.3, timeout=20.0)
    assert probe["plots"] == 0
    assert len([p for p in problems if "plotly.js did not load" in p]) == len(FIGURE_IDS), problems
    broken = tmp_path / "broken-figure.html"
    broken.write_text(page.replace('<script type="application/json" data-figure="fig-thrust">', '<script type="application/json" data-figure="fig-thrust">{', 1), encoding="utf-8")
    probe, problems = load_in_chromium(CHROMIUM, broken, settle=0.3, timeout=20.0)
    assert any("fig-thrust" in p for p in problems), problems
