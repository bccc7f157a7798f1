"""Tests of the verification report (odin_cosim.report.verification_report).

Content (verdicts, worst cases, counterexamples, linear analysis, metadata),
escaping, offline use, and rendering in headless Chromium.
"""

from __future__ import annotations

import json
import os
import re
import stat
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import plotly.graph_objects as go
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from odin_cosim import __version__
from odin_cosim.scenario.requirements import Requirements
from odin_cosim.cosim.results import TAU_COLUMNS, THRUST_COLUMNS, RunResult
from odin_cosim.scenario.definition import ControllerSettings, Obstacle, PathSpec, Scenario
from odin_cosim.model.allocation import allocation_matrix
from odin_cosim.model.parameters import HULL_RADIUS
from odin_cosim.report import verification_report as vr
from odin_cosim.report.verification_report import (
    git_revision,
    linear_view,
    package_versions,
    property_figures,
    render_verification_report,
    write_verification_report,
)
from odin_cosim.cosim.properties import evaluate_all
from odin_cosim.verify.search import PropertyOutcome, SearchReport
from test_report import (  # tests/ is on sys.path (rootdir conftest, no package)
    CHROMIUM,
    HOSTILE,
    DevToolsPipe,
    _array,
    _figure_specs,
    _problems,
    make_result,
    needs_chromium,
)

SECTION_IDS = ("verdicts", "requirements", "worst-cases", "counterexamples", "linear", "metadata", "controller-config")
PROPERTY_NAMES = ("safety", "tracking", "actuators", "solver_health")
OUT = Path("/srv/verify/out")


# ---------------------------------------------------------------------------
# synthetic runs and search reports


def make_property_run(name: str, *, squeeze: float = 0.0, n_rows: int = 1200) -> RunResult:
    """The run of tests/test_report.py with a real Scenario, so every property can be evaluated on it.

    ``squeeze`` moves both obstacles toward the path (m): 0 gives a minimum
    clearance of about 0.13 m (inside d_safe = 0.2), 0.15 about 0.002 m.
    Tracking, actuators and solver health hold.
    """
    res = make_result(n_rows, name="synthetic")
    df = res.trajectory
    pos = df[["x", "y", "z"]].to_numpy()
    obstacles = []
    for o in res.scenario.obstacles:
        shift = np.array([0.0, -squeeze if o.center[1] > pos[:, 1].mean() else squeeze, 0.0])
        obstacles.append(Obstacle(center=tuple(float(v) for v in np.array(o.center) + shift), radius=o.radius))
    d = np.stack([np.linalg.norm(pos - np.array(o.center), axis=1) for o in obstacles], axis=1)
    df["centre_distance_m"] = d.min(axis=1)
    df["clearance_m"] = (d - np.array([o.radius for o in obstacles]) - HULL_RADIUS).min(axis=1)
    path = res.path_points
    waypoints = tuple(tuple(float(v) for v in p) for p in path[::80]) + (tuple(float(v) for v in path[-1]),)
    scenario = Scenario(
        name=name, duration=55.0, vehicle="paper", path=PathSpec(waypoints), obstacles=tuple(obstacles),
        controller=ControllerSettings(d_safe=0.2, thrust_limit=10.0),
    )
    df[TAU_COLUMNS] = df[THRUST_COLUMNS].to_numpy() @ allocation_matrix(scenario.plant_parameters()).T
    res.scenario = scenario
    res.metrics["control_updates"] = int(np.isfinite(df["solve_ms"]).sum())
    res.metrics["min_clearance_m"] = float(df["clearance_m"].min())
    return res


def make_search_report(*, out: Path = OUT, controller: dict | None = None) -> SearchReport:
    """safety falsified (worst: a squeezed run; counterexample: a milder, shrunk one), the others held."""
    worst = make_property_run("gen-0042", squeeze=0.15)
    counterexample = make_property_run("safety-1")
    nominal = make_property_run("gen-0007")
    outcomes = {}
    for name in PROPERTY_NAMES:
        run = worst if name == "safety" else nominal
        v = evaluate_all(run)[name]
        outcome = PropertyOutcome(name, held=v.held, worst_margin=v.margin, unit=v.unit, worst=run, worst_verdict=v)
        if name == "safety":
            outcome.counterexample = counterexample
            outcome.counterexample_verdict = evaluate_all(counterexample)[name]
            outcome.counterexample_path = out / "counterexamples" / "safety-1.toml"
            outcome.replay_command = f"odin-cosim run {outcome.counterexample_path} --out {out / 'replays' / 'safety-1'}"
        outcomes[name] = outcome
    return SearchReport(
        outcomes=outcomes, examples_run=6, runs=19, seed=1234, profile="quick", wall_s=212.4,
        controller={"mode": "nmpc", "solver": "fast", "d_safe": 0.2, "apf": True} if controller is None else controller,
    )


class StubLinear:
    """Stand-in for LinearAnalysis: ``to_dict()`` and ``figures()`` with keys the report cannot know."""

    def __init__(self, data: dict | None = None, figures: dict | None = None, fail: str | None = None) -> None:
        self.data = data if data is not None else {
            "vehicle": "hydro",
            "sample_time": 0.1,
            "passed": False,
            "checks": [
                {"check": "controllable", "passed": True, "detail": "rank 12 of 12"},
                {"check": "zeta_stable", "passed": False, "detail": "spectral radius 1.02"},
            ],
            "gizmo_rows": [{"alpha_col": 1.5, "beta_col": "b-text", "vec": [1.0, 2.0, 1e-17]}, {"alpha_col": 2, "gamma_col": None}],
            "gain_check": {"max_rel_error": 3.2e-7, "agrees": True},
            "matrices": {"a": [[1.0, 0.0], [0.0, 1.0]], "k": [[0.5, -0.25]]},
            "bode": {"surge/open": {"omega": [1.0, 2.0], "magnitude_db": [0.0, -6.0]}},
            "empty_rows": [],
        }
        self._figures = figures
        self.fail = fail

    def to_dict(self) -> dict:
        if self.fail == "to_dict":
            raise ValueError("to_dict exploded")
        return json.loads(json.dumps(self.data))

    def figures(self) -> dict:
        if self.fail == "figures":
            raise ValueError("figures exploded")
        if self._figures is not None:
            return self._figures
        poles = go.Figure(go.Scatter(x=[0.9, 0.5], y=[0.1, -0.1], mode="markers", name="poles"))
        poles.update_layout(title="Poles of the stub", height=420)
        bode = go.Figure(go.Scatter(x=[1, 10, 100], y=[20, 0, -20], name="magnitude"))
        bode.update_layout(title="Bode of the stub", height=380)
        return {"stub_poles": poles, "stub_bode": bode, "absent": None}


@pytest.fixture(scope="module")
def search_report() -> SearchReport:
    return make_search_report()


@pytest.fixture(scope="module")
def page(search_report) -> str:
    return render_verification_report(search_report, StubLinear())


def _markup(page: str) -> str:
    """The page without the script bodies."""
    return re.sub(r"(<script\b[^>]*>).*?(</script>)", r"\1\2", page, flags=re.S | re.I)


def _section(page: str, section_id: str) -> str:
    start = page.index(f'id="{section_id}"')
    end = page.find('<section class="section"', start + 1)
    return page[start:end if end > 0 else None]


# ---------------------------------------------------------------------------
# content


def test_report_has_every_section(page, search_report):
    assert page.startswith("<!DOCTYPE html>")
    for section in SECTION_IDS:
        assert f'id="{section}"' in page, section
    for i in range(len(PROPERTY_NAMES)):
        assert f'id="worst-{i}"' in page
    assert 'id="cx-0"' in page and 'id="cx-1"' not in page
    specs = _figure_specs(page)
    expected = {f"fig-worst-{i}-{kind}" for i in range(4) for kind in ("scene", "top", "detail")} | {"fig-cx-0", "fig-linear-0", "fig-linear-1"}
    assert set(specs) == expected
    for fig_id in expected:
        assert f'<div id="{fig_id}"' in page
    assert "1 of 4 properties falsified" in page
    assert "<h1>Property verification</h1>" in page


def test_requirement_and_controller_d_safe_are_shown_apart():
    # a zero-margin controller (d_safe 0) judged against a 0.25 m requirement
    run = make_property_run("zero-margin")
    run.scenario = run.scenario.replace(controller=run.scenario.controller.replace(d_safe=0.0))
    req = Requirements(min_clearance_m=0.25)
    outcomes = {}
    for name, v in evaluate_all(run, req).items():
        outcomes[name] = PropertyOutcome(name, held=v.held, worst_margin=v.margin, unit=v.unit, worst=run,
                                         worst_verdict=v)
    report = SearchReport(outcomes=outcomes, examples_run=1, runs=1, seed=0, profile="quick", wall_s=1.0,
                          controller={"d_safe": 0.0}, requirements=req, controller_d_safe_m=0.0)
    assert not outcomes["safety"].held
    assert outcomes["safety"].worst_margin == pytest.approx(run.trajectory["clearance_m"].min() - 0.25)
    page = render_verification_report(report)
    section = page[page.index('id="requirements"'):page.index('id="worst-cases"')]
    assert re.search(r"min_clearance_m</span></th><td class=\"num\">0.25</td>", section), section
    assert 'id="controller-d-safe"' in section and "<code>d_safe</code> = 0 m" in section
    clearance = _figure_specs(page)["fig-worst-0-detail"]
    lines = sorted(s["y0"] for s in clearance["layout"]["shapes"] if s["type"] == "line")
    assert lines == pytest.approx([0.0, 0.0, 0.25])  # contact, d_safe = 0, the requirement
    labels = " ".join(a.get("text", "") for a in clearance["layout"].get("annotations", []))
    labels += " ".join(str(s.get("label", {}).get("text", "")) for s in clearance["layout"]["shapes"])
    assert "required 0.25 m" in labels and "d_safe = 0 m" in labels


def test_counterexample_shows_its_fresh_process_replay():
    from odin_cosim.verify.replay import ReplayOutcome

    report = make_search_report()
    report.outcomes["safety"].replay = ReplayOutcome(False, 0.03, "NOT reproduced in a fresh process (margin 0.03 m)")
    page = render_verification_report(report)
    card = page[page.index('id="cx-0"'):]
    assert 'id="replay-check-0"' in card and "notice--warn" in card[: card.index("NOT reproduced")]
    assert "NOT reproduced in a fresh process (margin 0.03 m)" in card
    assert 'id="replay-check-0"' not in render_verification_report(make_search_report())


def test_verdict_table(page, search_report):
    table = page[page.index('<table class="verdicts">'):]
    table = table[:table.index("</table>")]
    rows = re.findall(r"<tr class=\"verdict--(\w+)\">(.*?)</tr>", table, flags=re.S)
    assert [kind for kind, _ in rows] == ["falsified", "held", "held", "held"]
    for (_, row), name in zip(rows, PROPERTY_NAMES):
        assert f'<span class="key">{name}</span>' in row
        assert re.search(r'<td class="num">6</td>', row), row  # examples run
    safety, tracking, actuators, solver = (r for _, r in rows)
    margin = search_report.outcomes["safety"].worst_margin
    assert margin < 0
    shown = format(margin, ".4g").replace("-", "\u2212")
    assert f">{shown}</td>" in safety
    assert 'tone--bad' in safety and '<td class="unit">m</td>' in safety
    assert "pill--bad\">falsified" in safety and "safety-1.toml" in safety
    assert "pill--ok\">held" in tracking and '<td class="unit">m</td>' in tracking
    assert '<td class="unit">N</td>' in actuators and ">0</td>" in actuators  # limit - max|u| = tolerance: shown as 0
    assert '<td class="unit">fraction</td>' in solver and ">0.045</td>" in solver


def test_worst_case_figures_carry_the_data(page, search_report):
    specs = _figure_specs(page)
    worst = search_report.outcomes["safety"].worst
    scene = specs["fig-worst-0-scene"]["data"]
    names = {t.get("name") for t in scene}
    assert {"obstacles", "vehicle path", "reference path", "minimum clearance"} <= names
    # the vehicle (hull and pods) is drawn at the step of the minimum clearance, in 3D and from above
    i = int(np.nanargmin(worst.trajectory["clearance_m"].to_numpy()))
    at_time = f"vehicle at minimum clearance (t = {worst.trajectory['time'].to_numpy()[i]:.2f} s)"
    assert at_time in names
    top = specs["fig-worst-0-top"]
    assert at_time in {t.get("name") for t in top["data"]}
    hull = [s for s in top["layout"]["shapes"] if s["type"] == "circle"][len(worst.scenario.obstacles)]
    assert (hull["x0"] + hull["x1"]) / 2 == pytest.approx(worst.trajectory["x"].to_numpy()[i])
    assert (hull["x1"] - hull["x0"]) / 2 == pytest.approx(HULL_RADIUS)
    assert 'data-figure="fig-worst-0-scene" data-deferred="1"' in page  # 3D views drawn when opened
    clearance = specs["fig-worst-0-detail"]
    line = next(t for t in clearance["data"] if t["name"] == "vehicle clearance")
    assert _array(line["y"]).min() == pytest.approx(worst.trajectory["clearance_m"].min(), abs=1e-6)
    assert any(t["name"] == "below the requirement" for t in clearance["data"])
    # contact, the required clearance and the controller's d_safe (both 0.2 m here)
    assert sorted(s["y0"] for s in clearance["layout"]["shapes"] if s["type"] == "line") == pytest.approx([0.0, 0.2, 0.2])

    tracking = specs["fig-worst-1-detail"]
    err = next(t for t in tracking["data"] if t["name"].startswith("position error"))
    df = search_report.outcomes["tracking"].worst.trajectory
    true_err = np.linalg.norm(df[["x", "y", "z"]].to_numpy() - df[["ref_x", "ref_y", "ref_z"]].to_numpy(), axis=1)
    assert _array(err["y"]).max() == pytest.approx(true_err.max(), rel=1e-5)
    lines = [s["y0"] for s in tracking["layout"]["shapes"] if s["type"] == "line"]
    assert 0.5 in lines  # the RMSE bound
    assert any(s["type"] == "rect" for s in tracking["layout"]["shapes"])  # spans near obstacles
    assert "largest position error" in {t.get("name") for t in specs["fig-worst-1-scene"]["data"]}

    actuators = specs["fig-worst-2-detail"]
    peak = next(t for t in actuators["data"] if t["name"].startswith("max |thrust|"))
    assert _array(peak["y"]).max() == pytest.approx(10.0)
    assert [s["y0"] for s in actuators["layout"]["shapes"]] == pytest.approx([10.0])

    solver = specs["fig-worst-3-detail"]
    names = [t["name"] for t in solver["data"]]
    assert "fallback_shifted (3)" in names and any(n.startswith("ok (") for n in names)
    assert sum(_array(t["y"]).size for t in solver["data"]) == int(np.isfinite(df["solve_ms"]).sum())


def test_counterexample_file_replay_command_and_details(page, search_report):
    cx = _section(page, "counterexamples")
    outcome = search_report.outcomes["safety"]
    assert '<code class="file__name">safety-1.toml</code>' in cx
    assert str(outcome.counterexample_path) in cx
    replay = re.search(r'<pre class="code"><code id="replay-0">(.*?)</code></pre>', cx, flags=re.S)
    assert replay is not None and replay.group(1) == outcome.replay_command
    assert 'data-copy="replay-0"' in cx
    # the verdict details of the counterexample run, with their keys and units
    details = evaluate_all(outcome.counterexample)["safety"].details
    for key in details:
        assert f'<span class="key">{key}</span>' in cx, key
    assert f"{details['min_clearance_m']:.3f}" in cx
    assert f">{details['violating_steps']}</td>" in cx
    assert "[[obstacles]]" in cx and "safety-1" in cx  # its scenario TOML
    assert 'id="fig-cx-0"' in cx
    # the page also names it in the verdict table and links to it
    assert 'href="#cx-0"' in page


def test_linear_section_renders_any_tables_and_figures(page):
    lin = _section(page, "linear")
    assert "checks failed" in lin
    # scalars
    assert "<dt>Vehicle</dt><dd>hydro</dd>" in lin and "<dt>Sample time</dt><dd>0.1</dd>" in lin
    # every list of dicts is a table with the union of its keys as columns
    for title, cols in (("Checks", ("Check", "Passed", "Detail")), ("Gizmo rows", ("Alpha col", "Beta col", "Vec", "Gamma col"))):
        assert f'<span class="fold__title">{title}</span>' in lin
        for c in cols:
            assert f"<th>{c}</th>" in lin, c
    assert "zeta_stable" in lin and "\u2717 no" in lin and "\u2713 yes" in lin
    assert "b-text" in lin and "[1, 2, 0]" in lin  # round-off in a list reads as 0
    # a dict of scalars, a dict of matrices, nested data named only
    assert "Gain check" in lin and "3.2e\u221207" in lin
    assert "matrices \u00b7 k" in lin and "\u22120.25" in lin
    assert "<code>bode</code> (nested data)" in lin and "<code>empty_rows</code> (empty)" in lin
    # the figures, their titles in the card head, restyled
    assert "Poles of the stub" in lin and "Bode of the stub" in lin
    specs = _figure_specs(page)
    assert specs["fig-linear-0"]["data"][0]["name"] == "poles"
    assert "title" not in specs["fig-linear-0"]["layout"] or not specs["fig-linear-0"]["layout"]["title"].get("text")
    assert specs["fig-linear-0"]["layout"]["height"] == 420
    # the KPI strip counts the checks
    assert "Linear checks" in page and "1 / 2" in page


def test_metadata_section(page):
    meta = _section(page, "metadata")
    for name in ("odin-cosim", "Python", "casadi", "fmpy", "hypothesis", "control"):
        assert f'<th scope="row">{name}</th>' in meta, name
    assert f"<code>{__version__}</code>" in meta
    assert "<th scope=\"row\">Seed</th><td>1234</td>" in meta
    assert "<th scope=\"row\">Profile</th><td>quick</td>" in meta
    assert "3 min 32 s" in meta
    assert f'<th scope="row">Git revision</th><td>{git_revision()}</td>' in meta
    assert '<th scope="row"><code>solver</code></th><td>fast</td>' in meta
    assert '<th scope="row"><code>apf</code></th><td>true</td>' in meta
    assert "<dt>Seed</dt><dd>1234</dd>" in page  # header too


def test_all_held_without_linear_or_examples():
    nominal = make_property_run("gen-0001", n_rows=300)
    outcomes = {}
    for name in ("safety", "tracking"):
        v = evaluate_all(nominal)[name]
        outcomes[name] = PropertyOutcome(name, held=True, worst_margin=abs(v.margin), unit=v.unit, worst=nominal,
                                         worst_verdict=v)
    outcomes["solver_health"] = PropertyOutcome("solver_health")  # never evaluated: worst None, margin inf
    report = SearchReport(outcomes=outcomes, examples_run=0, runs=0, seed=0, profile="quick", wall_s=0.5)
    page = render_verification_report(report, None)
    assert "all 3 properties held" in page
    assert "No property was falsified: there is no counterexample." in page
    assert "The linear analysis was not run." in page
    assert "not evaluated" in page and "No example was evaluated for this property." in page
    assert "No [controller] overrides" in page
    assert "properties were falsified" not in page
    assert set(_figure_specs(page)) == {f"fig-worst-{i}-{kind}" for i in (0, 1) for kind in ("scene", "top", "detail")}


def test_user_strings_are_escaped(tmp_path):
    hostile_dir = tmp_path / HOSTILE.replace("/", "_")
    report = make_search_report(out=hostile_dir, controller={"solver": HOSTILE, HOSTILE: "x", "nested": {"k": HOSTILE}})
    report.outcomes["safety"].replay_command = f"odin-cosim run {HOSTILE}"
    # a property the report does not know, with a stand-in run whose scenario name is hostile
    stand_in = make_result(200, name=HOSTILE, fmu_error=HOSTILE)
    report.outcomes[HOSTILE] = PropertyOutcome(HOSTILE, held=False, worst_margin=-1.0, unit=HOSTILE, worst=stand_in,
                                               counterexample=stand_in, replay_command=HOSTILE)
    linear = StubLinear(
        data={HOSTILE: HOSTILE, "rows": [{HOSTILE: HOSTILE}], "kv": {HOSTILE: HOSTILE}},
        figures={HOSTILE: new_titled_figure(HOSTILE)},
    )
    page = render_verification_report(report, linear)
    benign = render_verification_report(make_search_report(), StubLinear(data={"a": 1}, figures={"f": new_titled_figure("t")}))
    assert "<script>alert" not in page
    assert "alert(1)</script>" not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    packed = '<script type="application/gzip+base64" data-plotly-packed>'  # plotly.js, compressed
    tags = [t for t in re.findall(r"<script\b[^>]*>", page) if t != packed]
    assert all(t == "<script>" or re.fullmatch(r'<script type="application/json" data-figure="fig-[a-z0-9-]+"( data-deferred="1")?>', t) for t in tags), tags
    assert tags.count("<script>") == re.findall(r"<script\b[^>]*>", benign).count("<script>")
    assert len(tags) - tags.count("<script>") == len(_figure_specs(page))
    assert _markup(page).count("</script>") == _markup(page).count("<script")
    specs = _figure_specs(page)  # every figure block still parses
    assert "fig-linear-0" in specs and "fig-worst-4-scene" in specs


def new_titled_figure(title: str) -> go.Figure:
    fig = go.Figure(go.Scatter(x=[0, 1], y=[0, 1], name=title))
    fig.update_layout(title=title)
    return fig


def test_page_is_offline_and_plotly_is_inline_once_compressed(page):
    scripts = re.findall(r"<script\b[^>]*>", page, flags=re.I)
    assert not [s for s in scripts if "src" in s.lower()], "no external script"
    markup = _markup(page)
    assert not re.search(r"<link\b", markup, flags=re.I)
    assert not re.search(r"@import|url\(\s*['\"]?(https?:)?//", markup, flags=re.I)
    assert not re.search(r"""\b(src|href)\s*=\s*["']?(https?:)?//""", markup, flags=re.I)
    assert not re.search(r"https?://", markup)
    import base64
    import gzip

    from plotly.offline import get_plotlyjs

    # plotly.js is embedded once, gzip-compressed as in the run report (the page unpacks it)
    packed = re.findall(r"<script type=\"application/gzip\+base64\" data-plotly-packed>(.*?)</script>", page, flags=re.S)
    assert len(packed) == 1
    assert gzip.decompress(base64.b64decode(packed[0])).decode("utf-8") == get_plotlyjs()
    assert get_plotlyjs()[:200] not in page
    assert page.count("Plotly.newPlot(") == 1


def test_write_verification_report(tmp_path, search_report):
    target = write_verification_report(search_report, None, tmp_path / "deep" / "verification.html")
    assert target == tmp_path / "deep" / "verification.html"
    assert target.read_text(encoding="utf-8").startswith("<!DOCTYPE html>")
    assert [p.name for p in target.parent.iterdir()] == ["verification.html"]
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~umask  # not mkstemp's 0600
    # a failing render leaves neither the target nor a temporary file
    with pytest.raises(TypeError):
        write_verification_report(object(), None, tmp_path / "other" / "verification.html")
    assert not (tmp_path / "other").exists() or not list((tmp_path / "other").iterdir())


def test_render_rejects_what_is_not_a_report(search_report):
    with pytest.raises(TypeError, match="SearchReport"):
        render_verification_report(object(), None)
    with pytest.raises(TypeError, match="to_dict"):
        render_verification_report(search_report, object())
    bad = SearchReport(outcomes={"safety": object()}, examples_run=1, runs=1, seed=0, profile="quick", wall_s=1.0)
    with pytest.raises(TypeError, match="safety"):
        render_verification_report(bad, None)


@pytest.mark.parametrize("fail", ["to_dict", "figures"])
def test_a_failing_linear_analysis_is_reported_not_fatal(search_report, fail):
    page = render_verification_report(search_report, StubLinear(fail=fail))
    assert "Part of the linear analysis could not be shown" in page
    assert f"{fail}() failed: ValueError: {fail} exploded" in page
    assert 'id="metadata"' in page


def test_git_revision(tmp_path, monkeypatch):
    repo = Path(vr.__file__).resolve().parents[2]
    try:
        expected = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=repo, capture_output=True, text=True,
                                  check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        expected = "unknown"
    assert git_revision() == expected
    assert git_revision(tmp_path) == "unknown"  # not a checkout
    monkeypatch.setenv("PATH", str(tmp_path))  # no git at all
    assert git_revision(repo) == "unknown"


def test_package_versions():
    versions = dict(package_versions())
    assert versions["odin-cosim"] == __version__
    assert versions["Python"].split()[0].count(".") == 2
    for name in ("casadi", "fmpy", "hypothesis", "control"):
        assert re.match(r"\d+\.\d+", versions[name]), (name, versions[name])
    assert dict(package_versions(["no-such-distribution-odin"]))["no-such-distribution-odin"] == "not installed"


def test_a_straight_run_gets_a_scene_with_depth():
    run = make_property_run("straight", n_rows=300)
    run.trajectory[["y", "z"]] = 0.0
    run.path_points = run.path_points * np.array([1.0, 0.0, 0.0])
    run.scenario = run.scenario.replace(obstacles=())
    scene = property_figures("tracking", run)["scene"].to_plotly_json()["layout"]["scene"]
    assert scene["aspectmode"] == "manual"
    x_span = np.ptp(scene["xaxis"]["range"])
    for axis in ("yaxis", "zaxis"):  # widened to a fifth of the run's length, plus the margin
        assert 0.2 * x_span < np.ptp(scene[axis]["range"]) < 0.35 * x_span
    assert scene["aspectratio"]["x"] == 1.0
    # every scene keeps the true proportions: one scale (aspect ratio per metre) on all three axes
    for fig in (scene, property_figures("tracking", make_property_run("curved", n_rows=300))["scene"].layout.scene.to_plotly_json()):
        per_metre = [fig["aspectratio"][a] / np.ptp(fig[f"{a}axis"]["range"]) for a in "xyz"]
        np.testing.assert_allclose(per_metre, per_metre[0], rtol=1e-9)


def test_property_figures_arguments():
    run = make_property_run("x", n_rows=200)
    figs = property_figures("unknown_property", run)
    assert figs["scene"] is not None and figs["detail"] is None
    assert property_figures("safety", run, scene=False)["scene"] is None
    with pytest.raises(TypeError):
        property_figures("safety", object())
    with pytest.raises(TypeError):
        property_figures(3, run)


_json = st.recursive(
    st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.floats(allow_nan=False) | st.text(max_size=8),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4),
    max_leaves=20,
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.dictionaries(st.text(max_size=8), _json, max_size=6))
def test_linear_view_takes_any_json(data):
    view = linear_view(StubLinear(data=data, figures={}))
    placed = ([f.key for f in view.scalars] + [t.key for t in view.tables] + [k for _, k, _ in view.records]
              + [k for k, _ in view.omitted] + sorted({m[1] for m in view.matrices}))
    assert sorted(placed) == sorted(str(k) for k in data)
    assert view.errors == []


# ---------------------------------------------------------------------------
# headless Chromium

_PROBE = """JSON.stringify({
  figures: document.documentElement.getAttribute('data-figures'),
  blocks: document.querySelectorAll('script[type="application/json"][data-figure]').length,
  plots: document.querySelectorAll('.js-plotly-plot').length,
  svgs: document.querySelectorAll('.main-svg').length,
  pending: document.querySelectorAll('.figure--pending').length,
  scenes: Array.prototype.map.call(document.querySelectorAll('[id$="-scene"]'), function (el) { return el.querySelectorAll('canvas').length; }),
  failed: Array.prototype.filter.call(document.querySelectorAll('.figure__plot'), function (el) { return /could not be drawn/.test(el.textContent); }).length,
  h1: (document.querySelector('h1') || {textContent: ''}).textContent,
  copy: (document.querySelector('button.copy') || {textContent: ''}).textContent
})"""


def _open(page: Path, *, timeout: float = 90.0) -> tuple[dict, dict, list[str]]:
    """Load ``page``; return the probe, the probe after clicking Copy, and every problem Chromium reported."""
    with tempfile.TemporaryDirectory(prefix="odin-chromium-") as profile:
        browser = DevToolsPipe(CHROMIUM, profile, timeout=timeout)
        try:
            target = browser.send("Target.createTarget", {"url": "about:blank"})["targetId"]
            session = browser.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
            for domain in ("Runtime", "Log", "Page", "Network"):
                browser.send(f"{domain}.enable", session=session)
            browser.send("Emulation.setDeviceMetricsOverride",
                         {"width": 1400, "height": 2400, "deviceScaleFactor": 1, "mobile": False}, session=session)
            browser.events.clear()
            browser.send("Page.navigate", {"url": page.resolve().as_uri()}, session=session)
            browser.wait_event("Page.loadEventFired", timeout)

            def probe() -> dict:
                reply = browser.send("Runtime.evaluate", {"expression": _PROBE, "returnByValue": True}, session=session)
                return json.loads(reply["result"]["value"])

            deadline = time.monotonic() + timeout
            state = probe()
            while state["figures"] is None and not _problems(browser.events) and time.monotonic() < deadline:
                time.sleep(0.2)
                state = probe()
            browser.pump(1.0)
            state = probe()
            # the 3D views are drawn when their fold is opened
            browser.send("Runtime.evaluate", {"expression": "document.querySelectorAll('details.fold--3d').forEach("
                                                           "function (d) { d.open = true; })"}, session=session)
            opened = probe()
            while not all(opened["scenes"]) and not _problems(browser.events) and time.monotonic() < deadline:
                time.sleep(0.2)
                opened = probe()
            state["scenes_at_load"], state["scenes"] = state["scenes"], opened["scenes"]
            state["plots_opened"] = opened["plots"]
            browser.send("Runtime.evaluate", {"expression": "document.querySelector('button.copy').click()"}, session=session)
            browser.pump(0.5)
            return state, probe(), _problems(browser.events)
        finally:
            browser.close()


@pytest.mark.slow  # a headless browser
@needs_chromium
def test_report_renders_in_headless_chromium(tmp_path):
    report = make_search_report(out=tmp_path, controller={"solver": HOSTILE})
    path = write_verification_report(report, StubLinear(), tmp_path / "verification.html")
    state, after_click, problems = _open(path)
    assert problems == [], problems
    n_figures = len(_figure_specs(path.read_text(encoding="utf-8")))
    assert state["blocks"] == n_figures == 15
    assert state["figures"] == "11/0/11", state  # every figure but the four 3D views, drawn at load
    assert state["plots"] == 11, state
    assert state["svgs"] > 11
    assert state["pending"] == 4 and state["failed"] == 0  # the 3D views wait for their fold
    assert state["scenes_at_load"] == [0, 0, 0, 0], state
    assert state["plots_opened"] == n_figures, state
    assert len(state["scenes"]) == 4 and all(n > 0 for n in state["scenes"]), state  # each WebGL 3D view drew once opened
    assert state["h1"] == "Property verification"
    assert state["copy"] == "Copy" and after_click["copy"] in ("Copied", "Selected"), after_click


@pytest.mark.slow
@needs_chromium
def test_chromium_sees_a_broken_figure(tmp_path, page):
    broken = tmp_path / "broken.html"
    broken.write_text(page.replace('data-figure="fig-cx-0">', 'data-figure="fig-cx-0">{', 1), encoding="utf-8")
    state, _, problems = _open(broken, timeout=30.0)
    assert any("fig-cx-0" in p for p in problems), problems
    assert state["failed"] == 1
