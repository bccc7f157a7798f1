"""Verdicts as JUnit XML, the test report CI systems read (the format of pytest's ``--junitxml``).

One ``<testsuites>`` element holding one ``<testsuite>`` per command run:

* ``odin-cosim verify --junit FILE``: a ``<testcase>`` per property (the four
  built-in ones, then ``stl.NAME`` per STL formula).  A falsified property is
  a ``<failure>`` whose message carries its worst margin and the
  counterexample's replay command; one whose counterexample ends in a fault of
  the run (an FMU error, a controller error, a divergence) is an ``<error>``
  instead; an interrupted search adds an ``<error>`` test case ``search``.
* ``odin-cosim campaign --junit FILE``: per configuration a test case per
  ``[acceptance]`` bound (``gate max_collision_rate`` ...; a ``<failure>`` when
  the exact 95 % upper bound exceeds it), one ``runs`` (an ``<error>`` when runs
  failed, a ``<failure>`` when runs are missing) and one per STL formula
  (gated by ``max_stl_violation_rate``; ``<skipped>`` with its counts when no
  bound is set, as is ``acceptance`` of a campaign without any gate).

The XML is made here and written by the command line
(:func:`odin_cosim.files.atomic_write_text`); it renders verdicts it is given
and computes none.  See ``docs/ci.md``.
"""

from __future__ import annotations

import datetime as _dt
import math
import platform
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass

__all__ = ["JUnitCase", "junit_document", "verification_junit", "campaign_junit", "OUTCOMES"]

OUTCOMES = ("passed", "failure", "error", "skipped")
"""What a test case can be."""

_NOT_XML = re.compile("[^\u0009\u000a\u000d\u0020-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")
"""Characters XML 1.0 cannot hold (a terminal escape in an error message)."""


@dataclass(frozen=True)
class JUnitCase:
    """One ``<testcase>``."""

    classname: str
    """Its group, e.g. ``odin-cosim.verify`` or ``odin-cosim.campaign.NAME.CONFIG``."""
    name: str
    """What it checks, e.g. ``safety`` or ``gate max_collision_rate``."""
    outcome: str = "passed"
    """One of :data:`OUTCOMES`."""
    message: str = ""
    """The one-line message of a failure, error or skip."""
    text: str = ""
    """The body of that element (details)."""
    kind: str = ""
    """Its ``type`` attribute (e.g. ``falsified``)."""
    time_s: float = 0.0
    """Seconds it took."""
    output: str = ""
    """``<system-out>`` text (what was measured, also for a passed case)."""

    def __post_init__(self) -> None:
        if self.outcome not in OUTCOMES:
            raise ValueError(f"outcome={self.outcome!r} must be one of {OUTCOMES}")


def _clean(text) -> str:
    return _NOT_XML.sub("?", str(text))


def _seconds(value) -> str:
    value = float(value or 0.0)
    return f"{value:.3f}" if math.isfinite(value) and value >= 0 else "0.000"


def junit_document(suite: str, cases: list[JUnitCase], *, time_s: float = 0.0,
                   timestamp: _dt.datetime | None = None) -> str:
    """The JUnit XML text of one test suite named ``suite`` holding ``cases``."""
    when = timestamp if timestamp is not None else _dt.datetime.now().astimezone()
    count = {o: sum(c.outcome == o for c in cases) for o in OUTCOMES}
    root = ET.Element("testsuites", {"name": _clean(suite)})
    node = ET.SubElement(root, "testsuite", {
        "name": _clean(suite), "errors": str(count["error"]), "failures": str(count["failure"]),
        "skipped": str(count["skipped"]), "tests": str(len(cases)), "time": _seconds(time_s),
        "timestamp": when.isoformat(timespec="seconds"), "hostname": _clean(platform.node()),
    })
    for case in cases:
        element = ET.SubElement(node, "testcase", {"classname": _clean(case.classname), "name": _clean(case.name),
                                                   "time": _seconds(case.time_s)})
        if case.outcome != "passed":
            attributes = {"message": _clean(case.message)}
            if case.kind:
                attributes["type"] = _clean(case.kind)
            ET.SubElement(element, case.outcome, attributes).text = _clean(case.text) or None
        if case.output:
            ET.SubElement(element, "system-out").text = _clean(case.output)
    ET.indent(root)
    return '<?xml version="1.0" encoding="utf-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


# ---------------------------------------------------------------- verify
def _margin(value, unit: str) -> str:
    if value is None or (isinstance(value, float) and math.isinf(value) and value > 0):
        return "no margin"
    if isinstance(value, float) and math.isinf(value):
        return "no margin (the run faulted)"
    return f"margin {value:.6g} {unit}".rstrip()


def _verify_case(name: str, outcome, margin) -> JUnitCase:
    classname = "odin-cosim.verify"
    unit = str(outcome.unit or "")
    replay = outcome.replay_command
    measured = f"worst {_margin(margin, unit)} over {outcome.examples_run} examples"
    if margin is None and getattr(outcome, "fault", None) is not None:
        measured = f"worst: a run that faulted, over {outcome.examples_run} examples"
    if outcome.not_applicable:
        measured += f"; not applicable on {outcome.not_applicable} runs ({outcome.note})"
    time_s = getattr(outcome, "wall_s", 0.0)
    if outcome.held:
        return JUnitCase(classname, name, output=measured, time_s=time_s)
    verdict = outcome.counterexample_verdict or outcome.worst_verdict
    which = "counterexample (shrunk)" if outcome.counterexample_verdict is not None else "worst run"
    shown = verdict.margin if verdict is not None else margin
    worst = f"; worst {_margin(margin, unit)} seen" if margin is not None and margin != shown else ""
    message = f"{name} falsified: {which} {_margin(shown, unit)}{worst}" + (f"; replay: {replay}" if replay else "")
    lines = [verdict.missed()] if verdict is not None else []
    if outcome.replay is not None:
        lines.append(outcome.replay.message)
    if outcome.counterexample_path is not None:
        lines.append(f"counterexample: {outcome.counterexample_path}")
    fault = getattr(outcome.counterexample, "error", None)
    if fault:
        kind = str(fault.get("kind", "error"))
        lead = f"{name} falsified by fault" if verdict is not None and verdict.by_fault else \
            f"{name} falsified, then the run faulted"
        message = f"{lead}: the counterexample's run ended in {kind.replace('_', ' ')} ({fault.get('message')}); " + message
        return JUnitCase(classname, name, "error", message, "\n".join(lines), kind, time_s, measured)
    return JUnitCase(classname, name, "failure", message, "\n".join(lines), "falsified", time_s, measured)


def verification_junit(result, *, timestamp: _dt.datetime | None = None) -> str:
    """The JUnit XML of a :class:`~odin_cosim.verify.verification.VerificationResult`: a test case per property."""
    report = result.search
    cases = [_verify_case(name, o, o.margin) for name, o in report.outcomes.items()]
    if report.interrupted:
        cases.append(JUnitCase("odin-cosim.verify", "search", "error",
                               f"interrupted (Ctrl-C): the verdicts are those of the {report.runs} runs made until then",
                               kind="interrupted"))
    suite = f"odin-cosim verify (profile {report.profile}, seed {report.seed})"
    return junit_document(suite, cases, time_s=report.wall_s, timestamp=timestamp)


# ---------------------------------------------------------------- campaign
_GATES = {
    "max_collision_rate": ("collision_rate_ci", "collisions", "completed", "collision"),
    "max_violation_rate": ("violation_rate_ci", "violations", "completed", "violation"),
    "max_goal_missed_rate": ("goal_missed_ci", "goal_missed", "completed", "goal_missed"),
    "max_failed_rate": ("failed_ci", "failed", "stored", "failed"),
}
"""Per ``[acceptance]`` key: the verdict's interval, count and total keys, and the failing runs' kind."""


def _replay_of(failing: list[dict], config: str, kind: str, idx: int | None = None) -> str:
    """The replay command of run ``idx`` of ``config`` if it fails by ``kind``, else of its first such run."""
    mine = [r for r in failing if r["config"] == config and kind in r["why"]]
    row = next((r for r in mine if r["idx"] == idx), mine[0] if mine else None)
    return f"; replay: odin-cosim run {row['file']}" if row is not None else ""


def _gate_case(classname: str, config: str, key: str, limit: float, v: dict, failing: list[dict]) -> JUnitCase:
    ci_key, count_key, total_key, kind = _GATES[key]
    ci = v.get(ci_key)
    counts = f"{v[count_key]} of {v[total_key]} runs"
    if ci is None:
        return JUnitCase(classname, f"gate {key}", "failure", f"{key}: no completed run to bound the rate ({counts})",
                         kind="gate")
    measured = f"{counts}, exact 95 % interval [{ci[0]:.4g}, {ci[1]:.4g}], limit {limit:g}"
    if ci[1] <= limit:
        return JUnitCase(classname, f"gate {key}", output=measured)
    message = f"{key.removeprefix('max_')} upper bound {ci[1]:.4g} > {key} = {limit:g} ({counts})"
    return JUnitCase(classname, f"gate {key}", "failure", message + _replay_of(failing, config, kind), measured,
                     "gate", output=measured)


def _runs_case(classname: str, config: str, v: dict, failing: list[dict]) -> JUnitCase:
    if v["failed"]:
        first = next((r for r in failing if r["config"] == config and "failed" in r["why"]), None)
        error = f": {first['error']}" if first is not None and first.get("error") else ""
        replay = f"; replay: odin-cosim run {first['file']}" if first is not None else ""
        return JUnitCase(classname, "runs", "error", f"{v['failed']} of {v['stored']} runs failed{error}{replay}",
                         kind="failed_run")
    if v["stored"] < v["runs"]:
        return JUnitCase(classname, "runs", "failure", f"{v['runs'] - v['stored']} of {v['runs']} runs missing",
                         kind="missing_runs")
    return JUnitCase(classname, "runs", output=f"{v['completed']} of {v['runs']} runs completed")


def _stl_case(classname: str, config: str, name: str, s: dict, limit, failing: list[dict]) -> JUnitCase:
    ci = s["violation_rate_ci"]
    interval = "" if ci is None else f", exact 95 % interval [{ci[0]:.4g}, {ci[1]:.4g}]"
    worst = "" if s["min_robustness"] is None else f", least robustness {s['min_robustness']:.6g} (run {s['worst_idx']})"
    measured = f"{s['violations']} of {s['evaluated']} runs violate it{interval}{worst}"
    case = f"stl.{name}"
    if limit is None:
        return JUnitCase(classname, case, "skipped", f"not gated (no max_stl_violation_rate): {measured}",
                         kind="not_gated", output=measured)
    if ci is not None and ci[1] <= limit:
        return JUnitCase(classname, case, output=measured)
    message = (f"stl.{name} violation rate upper bound {'-' if ci is None else f'{ci[1]:.4g}'} > "
               f"max_stl_violation_rate = {limit:g}: {measured}")
    return JUnitCase(classname, case, "failure", message + _replay_of(failing, config, case, s["worst_idx"]), measured, "gate",
                     output=measured)


def campaign_junit(doc: dict, failing: list[dict], *, timestamp: _dt.datetime | None = None) -> str:
    """The JUnit XML of a campaign from its ``campaign.json`` document and failing runs (each with ``why`` and ``file``)."""
    limits = dict(doc["campaign"]["acceptance"])
    stl_limit = limits.pop("max_stl_violation_rate", None)
    cases = []
    for config, v in doc["configs"].items():
        classname = f"odin-cosim.campaign.{doc['name']}.{config}"
        for key, limit in limits.items():
            cases.append(_gate_case(classname, config, key, limit, v, failing))
        if not limits and stl_limit is None:
            cases.append(JUnitCase(classname, "acceptance", "skipped", "no acceptance gate set: add an [acceptance] "
                                   "table for a verdict", kind="no_gate"))
        cases.append(_runs_case(classname, config, v, failing))
        for name, s in (v.get("stl") or {}).items():
            cases.append(_stl_case(classname, config, name, s, stl_limit, failing))
    suite = f"odin-cosim campaign {doc['name']} (seed {doc['seed']})"
    return junit_document(suite, cases, time_s=doc.get("wall_s") or 0.0, timestamp=timestamp)
