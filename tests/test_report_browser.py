"""Every report page draws every figure in headless Chromium with its default flags.

The page's loader marks each figure whose ``Plotly.newPlot`` resolved
(``data-drawn="1"`` on its ``<div>``) and, once every figure drawn at load has
settled, ``<html data-figures="drawn/failed/total" data-figures-ms="...">``.
Each test opens a page, waits for that mark (a generous limit only against a
hang; the time is printed, never asserted: the machine's load decides it), and
checks that every figure drew: a 2D figure has plotly's ``.main-svg`` layers,
a 3D view its WebGL canvas.  The verification report's 3D views are drawn when
their ``<details>`` is opened: the test opens them and waits for those too.
Pages: the run report of our controller, of a Python controller and of an FMU
controller; the verification report (our controller, and a user's with a
long identity); the campaign report.  Chromium's flags are the plain
``--headless --no-sandbox --disable-gpu`` of ``make screenshots`` (no
``--enable-unsafe-swiftshader``).
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import pytest
import tomli_w

import test_report
from controller_fmu_helpers import build_test_controller
from odin_cosim.cosim.master import run_scenario
from odin_cosim.report.run_report import write_run_report
from odin_cosim.report.verification_report import render_verification_report
from odin_cosim.scenario import load_scenario
from test_report import CHROMIUM, DevToolsPipe, _problems

pytestmark = [
    pytest.mark.slow,  # a headless browser, several pages
    pytest.mark.skipif(CHROMIUM is None, reason="Chromium is not installed: apt-get install chromium"),
]

DEFAULT_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--window-size=1400,2400")
"""What ``make screenshots`` passes (the window size makes the layout that of a 1400 px screen)."""
HANG_LIMIT_S = 180.0
"""Waiting longer than this for a page is a hang, whatever the machine's load."""
EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "controllers"

_PROBE = """JSON.stringify((function () {
  var root = document.documentElement;
  var figs = Array.prototype.map.call(document.querySelectorAll('script[type="application/json"][data-figure]'),
    function (block) {
      var id = block.getAttribute("data-figure"), el = document.getElementById(id);
      return {id: id, deferred: block.hasAttribute("data-deferred"),
              drawn: !!el && el.getAttribute("data-drawn") === "1",
              svg: el ? el.querySelectorAll(".main-svg").length : 0,
              gl: el ? el.querySelectorAll(".gl-container canvas").length : 0,
              text: el ? el.innerText.slice(0, 200) : ""};
    });
  var wide = Array.prototype.filter.call(document.querySelectorAll(".table-wrap"), function (w) {
    return w.scrollWidth > w.clientWidth + 1;
  }).map(function (w) { return (w.closest("section") || {id: "?"}).id; });
  return {figures: root.getAttribute("data-figures"), ms: root.getAttribute("data-figures-ms"), figs: figs,
          wide: wide};
})())"""

_OPEN_3D = "document.querySelectorAll('details').forEach(function (d) { d.open = true; }); true"


@pytest.fixture(scope="module")
def browser():
    """One headless Chromium (default flags) for the module's pages."""
    with tempfile.TemporaryDirectory(prefix="odin-chromium-") as profile:
        flags = test_report.CHROMIUM_FLAGS
        test_report.CHROMIUM_FLAGS = DEFAULT_FLAGS
        try:
            pipe = DevToolsPipe(CHROMIUM, profile, timeout=HANG_LIMIT_S)
        finally:
            test_report.CHROMIUM_FLAGS = flags
        try:
            yield pipe
        finally:
            pipe.close()


def _probe(browser, session) -> dict:
    reply = browser.send("Runtime.evaluate", {"expression": _PROBE, "returnByValue": True}, session=session)
    if "exceptionDetails" in reply:
        raise AssertionError(f"the probe failed in the page: {reply['exceptionDetails']}")
    return json.loads(reply["result"]["value"])


def _wait(browser, session, done) -> dict:
    deadline = time.monotonic() + HANG_LIMIT_S
    while True:
        probe = _probe(browser, session)
        if done(probe):
            return probe
        assert time.monotonic() < deadline, f"the page did not finish drawing in {HANG_LIMIT_S:.0f} s: {probe}"
        time.sleep(0.25)


def open_page(browser, page: Path, *, open_3d: bool = False) -> dict:
    """Load ``page``; wait until its figures settled (and, with ``open_3d``, its deferred 3D views); return the probe.

    The probe has ``seconds`` (wall time from navigation until the page marked its figures settled),
    ``problems`` (console errors, exceptions, requests off the file system) besides the DOM facts.
    """
    target = browser.send("Target.createTarget", {"url": "about:blank"})["targetId"]
    session = browser.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
    try:
        for domain in ("Runtime", "Log", "Page", "Network"):
            browser.send(f"{domain}.enable", session=session)
        browser.events.clear()
        start = time.monotonic()
        browser.send("Page.navigate", {"url": page.resolve().as_uri()}, session=session)
        browser.wait_event("Page.loadEventFired", HANG_LIMIT_S)
        probe = _wait(browser, session, lambda p: p["figures"] is not None)
        probe["seconds"] = time.monotonic() - start
        if open_3d:
            browser.send("Runtime.evaluate", {"expression": _OPEN_3D}, session=session)
            probe = {**_wait(browser, session, lambda p: all(f["drawn"] or f["text"] for f in p["figs"])),
                     "seconds": probe["seconds"], "seconds_3d": time.monotonic() - start}
        browser.pump(0.3)
        probe["problems"] = _problems(browser.events)
        print(f"{page.name}: figures {probe['figures']} drawn {probe['seconds']:.1f} s after navigation "
              f"(in-page {probe['ms']} ms)" + (f", 3D views opened: {probe['seconds_3d']:.1f} s" if open_3d else ""))
        return probe
    finally:
        browser.send("Target.closeTarget", {"targetId": target})


def assert_every_figure_drew(probe: dict, *, deferred_drawn: bool = False) -> None:
    """Every figure drawn at load (and the deferred ones when opened) has its SVG layers or its WebGL canvas."""
    assert probe["problems"] == [], probe["problems"]
    figs = probe["figs"]
    at_load = [f for f in figs if not f["deferred"]]
    assert probe["figures"] == f"{len(at_load)}/0/{len(at_load)}", probe
    for f in figs:
        if f["deferred"] and not deferred_drawn:
            assert not f["drawn"], f  # not drawn before it is opened
            continue
        assert f["drawn"], f
        assert f["svg"] >= 1, f  # plotly's SVG layers: axes, or the 3D view's legend and modebar
        if "scene" in f["id"]:
            assert f["gl"] >= 1, f  # the WebGL canvas of a 3D view
            assert "webgl" not in f["text"].lower(), f  # not plotly's "WebGL is not supported" notice
    assert probe["wide"] == [], f"tables wider than their box at 1400 px: {probe['wide']}"


def _run_report(tmp_path: Path, scenario, name: str) -> Path:
    result = run_scenario(scenario)
    return write_run_report(result, tmp_path / f"{name}.html")


def test_the_run_report_of_our_controller_draws_every_figure(browser, tmp_path):
    page = _run_report(tmp_path, load_scenario("paper-3d").replace(duration=6.0), "ours")
    probe = open_page(browser, page)
    assert_every_figure_drew(probe)
    assert {f["id"] for f in probe["figs"]} == {"fig-scene", "fig-top", "fig-positions", "fig-clearance",
                                                 "fig-thrust", "fig-solve"}


def test_the_run_report_of_a_python_controller_draws_every_figure_and_every_value(browser, tmp_path):
    scenario = load_scenario(EXAMPLES / "blind-on-path.toml").replace(duration=6.0)
    page = _run_report(tmp_path, scenario, "python")
    text = page.read_text(encoding="utf-8")
    assert "sha256 " in text  # the controller row with its 64-character hash, which must wrap
    assert_every_figure_drew(open_page(browser, page))


def test_the_run_report_of_an_fmu_controller_draws_every_figure(browser, tmp_path):
    fmu = build_test_controller(tmp_path)
    data = {"name": "fmu-controller", "duration": 3.0, "path": {"waypoints": [[0, 0, 0], [4, 0, 0]], "speed": 0.4},
            "obstacles": [{"center": [2.0, 0.5, 0.0], "radius": 0.3}], "controller": {"fmu": str(fmu)}}
    (tmp_path / "fmu.toml").write_text(tomli_w.dumps(data))
    page = _run_report(tmp_path, load_scenario(tmp_path / "fmu.toml"), "fmu")
    assert "sha256 " in page.read_text(encoding="utf-8")
    assert_every_figure_drew(open_page(browser, page))


@pytest.mark.parametrize("controller", ["ours", "python"])
def test_the_verification_report_draws_every_figure_and_its_3d_views_when_opened(browser, tmp_path, controller):
    from test_verification_report import StubLinear, make_search_report

    user = {"python": "blind:factory", "python_file": str(EXAMPLES / "blind.py"),
            "sha256": "afcdfdbe19c42e4f9e79e4598be0608ad30da84ad2fd9bf6bbdc1c11823aee1d"}
    report = make_search_report(controller=user if controller == "python" else None)
    page = tmp_path / f"verification-{controller}.html"
    page.write_text(render_verification_report(report, StubLinear()), encoding="utf-8")
    probe = open_page(browser, page, open_3d=True)
    assert_every_figure_drew(probe, deferred_drawn=True)
    assert sum(f["deferred"] for f in probe["figs"]) == 4  # one 3D view per property, drawn when opened


def test_the_campaign_report_draws_every_figure(browser, tmp_path):
    from test_campaign_end import _report_doc, _synthetic_store

    from odin_cosim.report.campaign_report import render_campaign_report
    from odin_cosim.verify.campaign.columns import read_columns
    from odin_cosim.verify.campaign.rows import FailingRuns
    from odin_cosim.verify.campaign.store import RunStore
    from odin_cosim.verify.campaign.verdicts import columns_campaign_verdicts

    db = tmp_path / "c.db"
    _synthetic_store(db, 4, ["ours", "paper"], 30, ["keep_clear"])
    with RunStore(db) as store:
        columns = read_columns(store.connection, ["ours", "paper"], 30, ["keep_clear"])
    verdicts = columns_campaign_verdicts(columns, ["ours", "paper"], 30, {}, ["keep_clear"])
    summary = {"requirements": {"min_clearance_m": 0.2, "goal_tolerance_m": 0.3, "stl": {}}, "acceptance": {},
               "source": {"kind": "fields"}, "configs": {}, "file": "c.toml"}
    page = tmp_path / "campaign.html"
    page.write_text(render_campaign_report(_report_doc("small", 30, verdicts, summary), columns,
                                           FailingRuns.of(db, columns, tmp_path / "failing")), encoding="utf-8")
    probe = open_page(browser, page)
    assert_every_figure_drew(probe)
    assert len(probe["figs"]) >= 3
