"""The HTML report of a verification (``verification.html``).

One self-contained page that works offline (plotly.js inline once, CSS
inline, every user-given string escaped):

* the **verdict table**: each property held or falsified, the examples run
  and the worst margin with its unit;
* for each property **the worst case** the search saw: a 3D view of that run
  and the plot that matters for the property (clearance against ``d_safe``
  for safety, position error for tracking, the largest thruster force
  against the limit for actuators, solve times by solver status for solver
  health), with the verdict's details;
* the **counterexamples**: file name, a copyable replay command, the verdict
  details and the property's plot of the minimal falsifying run;
* the **linear analysis**: every table and figure a
  :class:`~odin_cosim.verify.linear.LinearAnalysis` gives, rendered
  generically from ``to_dict()`` and ``figures()``;
* the **run metadata**: versions, seed, profile, controller configuration,
  git revision, wall time.

The page renders what it is given and computes no verdict: every
:class:`~odin_cosim.verify.search.PropertyOutcome` carries the verdicts it
shows (``worst_verdict``, ``counterexample_verdict``), and the report's
``requirements`` are what the runs were judged against.

The page is assembled here from :mod:`~odin_cosim.report.verification_figures`
(the property plots, the clearance plot shared with the run report through
:mod:`~odin_cosim.report.figures`), :mod:`~odin_cosim.report.verification_linear`
(the linear-analysis section), :mod:`~odin_cosim.report.formatting` and
:mod:`~odin_cosim.provenance`.

Example
-------
>>> from odin_cosim.report.verification_report import write_verification_report
>>> write_verification_report(report, linear, "reports/verify/verification.html")  # doctest: +SKIP
"""

from __future__ import annotations

import datetime as _dt
import math
import os
import platform
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
import plotly.graph_objects as go

from odin_cosim.files import atomic_write_text
from odin_cosim.report.formatting import (
    file_stem as _file_stem,
    fmt_config as _fmt_config,
    fmt_duration as _fmt_duration,
    fmt_number as _fmt_number,
    is_number as _is_number,
    label as _label,
)
from odin_cosim.report.html import Figure, MetaItem, format_timestamp, render_page
from odin_cosim.report.plots import MAX_POINTS
from odin_cosim.provenance import VERSION_PACKAGES, git_revision, package_versions
from odin_cosim.report.run_report import format_metric
from odin_cosim.report.verification_figures import DETAIL_CAPTIONS as _DETAIL_CAPTIONS
from odin_cosim.report.verification_figures import DETAIL_EMPTY as _DETAIL_EMPTY
from odin_cosim.report.verification_figures import property_figures
from odin_cosim.cosim.identity import describe_identity
from odin_cosim.report.verification_linear import Cell, LinearView, Table, linear_view
from odin_cosim.report.verification_linear import Fact as _Fact
from odin_cosim.report.verification_linear import check_linear as _check_linear

__all__ = [
    "PROPERTY_INFO",
    "VERSION_PACKAGES",
    "Cell",
    "Table",
    "LinearView",
    "git_revision",
    "package_versions",
    "property_figures",
    "linear_view",
    "render_verification_report",
    "write_verification_report",
]

PROPERTY_INFO: dict[str, tuple[str, str]] = {
    "safety": (
        "Safety",
        "The clearance of the whole vehicle (hull sphere and its eight thruster pods) stays at or above the required clearance (min_clearance_m) at every communication step. "
        "Margin: minimum clearance \u2212 required clearance. The controller's d_safe is a design parameter, "
        "shown beside the requirement, never the pass mark.",
    ),
    "tracking": (
        "Tracking",
        "RMS position error away from obstacles stays within its bound and the goal is reached. "
        "Margin: the smaller of bound \u2212 RMSE and goal tolerance \u2212 final error.",
    ),
    "actuators": (
        "Actuators",
        "No thruster force beyond its limit, and the recorded \u03c4 equals E u. Margin: limit \u2212 max |u|.",
    ),
    "solver_health": (
        "Solver health",
        "No NaN and no FMU error, and the failed solves stay below the allowed fraction of control updates. "
        "Margin: allowed \u2212 actual failure fraction.",
    ),
}
"""Display name and one-line description of each known property."""

_STL_CAPTION = ("The signals the formula reads over the run; the dashed line is the sample where its robustness is "
                "decided (the earliest sample whose comparison attains it).")


def _info(name: str, requirements=None) -> tuple[str, str]:
    """Display name and description of a property: a built-in one, or an STL formula ``stl.NAME``."""
    if name.startswith("stl."):
        formulas = requirements.formulas() if hasattr(requirements, "formulas") else {}
        formula = formulas.get(name.removeprefix("stl."), "")
        return name, (f"STL requirement {formula}: its robustness at t = 0 over every communication step is "
                      "at least 0. Margin: the robustness, in the unit of the signals it reads.")
    return PROPERTY_INFO.get(name, (_label(name), ""))


def _caption(name: str) -> str | None:
    return _STL_CAPTION if name.startswith("stl.") else _DETAIL_CAPTIONS.get(name)


# ---------------------------------------------------------------------------
# verdicts


@dataclass(frozen=True)
class _Verdict:
    held: bool
    margin: float
    unit: str
    facts: list
    raw: dict = field(default_factory=dict)


def _verdict_view(verdict) -> _Verdict | None:
    """The page's view of a property's :class:`~odin_cosim.cosim.properties.Verdict` (None: no verdict given)."""
    if verdict is None:
        return None
    raw = dict(verdict.details or {})
    facts = []
    for key, value in raw.items():
        label, text, unit = format_metric(key, value)
        tone = ""
        if isinstance(value, (bool, np.bool_)):
            tone = "bad" if value and key.startswith(("nan", "fmu")) else ""
        facts.append(_Fact(label, text, unit, str(key), tone))
    margin = math.inf if verdict.margin is None else float(verdict.margin)
    return _Verdict(bool(verdict.held), margin, str(verdict.unit), facts, raw)


def _margin_text(value, note: str | None = None) -> tuple[str, str]:
    """Formatted margin and its tone; ``note`` says why there is none (e.g. "no obstacles")."""
    if value is None or not _is_number(value):
        return (note or "\u2014"), ""
    v = float(value)
    if math.isinf(v) and v > 0:
        return (note or "not evaluated"), ""
    if math.isnan(v):
        return "\u2014", ""
    if 0.0 <= v < 1e-6:  # at the bound, within the numerical tolerance
        v = 0.0
    return _fmt_number(v), "ok" if v >= 0 else "bad"


def _scenario_name(result) -> str:
    return str(getattr(getattr(result, "scenario", None), "name", None) or "unnamed scenario")


def _scenario_facts(result) -> list[_Fact]:
    scenario = getattr(result, "scenario", None)
    facts = [_Fact("Scenario", _scenario_name(result))]
    duration = getattr(scenario, "duration", None)
    if _is_number(duration):
        facts.append(_Fact("Duration", f"{float(duration):g}", "s"))
    vehicle = getattr(scenario, "vehicle", None)
    if vehicle is not None:
        facts.append(_Fact("Vehicle", str(vehicle)))
    obstacles = getattr(scenario, "obstacles", None)
    if obstacles is not None:
        facts.append(_Fact("Obstacles", str(len(list(obstacles)))))
    current = getattr(scenario, "current", None)
    if current is not None:
        try:
            speed = float(np.linalg.norm(np.asarray(current, dtype=float)))
            facts.append(_Fact("Current", f"{speed:.3g}", "m/s"))
        except (TypeError, ValueError):
            pass
    return facts


def _check_report(report) -> None:
    for attr in ("outcomes", "examples_run", "runs", "seed", "profile", "wall_s"):
        if not hasattr(report, attr):
            raise TypeError(f"expected a SearchReport, got {type(report).__name__} without .{attr}")
    if not isinstance(report.outcomes, Mapping):
        raise TypeError(f"report.outcomes must be a mapping of name to PropertyOutcome, got {type(report.outcomes).__name__}")
    for key, outcome in report.outcomes.items():
        for attr in ("held", "worst_margin", "unit"):
            if not hasattr(outcome, attr):
                raise TypeError(f"report.outcomes[{key!r}] is a {type(outcome).__name__} without .{attr}")
    controller = getattr(report, "controller", None)
    if controller is not None and not isinstance(controller, Mapping):
        raise TypeError(f"report.controller must be a mapping, got {type(controller).__name__}")


# ---------------------------------------------------------------------------
# page


def _controller_rows(controller: Mapping, prefix: str = "") -> list[tuple[str, str]]:
    rows = []
    for key, value in controller.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            rows.extend(_controller_rows(value, prefix=f"{name}."))
        else:
            rows.append((name, _fmt_config(value)))
    return rows


class _Shown(NamedTuple):
    """How the requirements table names a requirement."""

    label: str
    unit: str


_REQUIREMENT_LABELS = {
    "min_clearance_m": _Shown("Vehicle clearance (hull and thrusters) at least", "m"),
    "tracking_rmse_m": _Shown("Tracking RMSE away from obstacles at most", "m"),
    "goal_tolerance_m": _Shown("Goal reached within", "m"),
    "influence_m": _Shown("Obstacle excuses tracking error within", "m"),
    "max_failed_solve_fraction": _Shown("Failed solves at most", "of updates"),
    "thrust_tolerance_n": _Shown("Slack on the thruster limit", "N"),
    "tau_tolerance": _Shown("Allowed tau \u2212 E u mismatch", "N, N m"),
}


def _requirement_rows(requirements) -> list[tuple[str, str, str, str]]:
    """``(label, key, value, unit)`` of each requirement, in the dataclass's order."""
    if requirements is None:
        return []
    rows = []
    for key, value in requirements.to_dict().items():
        if key == "stl":
            continue
        label, unit = _REQUIREMENT_LABELS.get(key, _Shown(_label(key), ""))
        rows.append((label, key, _fmt_number(value), unit))
    for name, formula in getattr(requirements, "stl", ()):
        rows.append(("STL formula, robustness at least 0", f"stl.{name}", formula, ""))
    return rows


def _controller_summary(controller: Mapping) -> str:
    parts = [str(controller[k]) for k in ("mode", "solver") if k in controller and not isinstance(controller[k], Mapping)]
    if parts:
        return " / ".join(parts) + (f" + {len(controller) - len(parts)} more" if len(controller) > len(parts) else "")
    if controller:
        return f"{len(controller)} override{'s' if len(controller) != 1 else ''}"
    return "defaults"


def _controller_text(controller: Mapping, identity: dict | None) -> str:
    """The controller in the page's header: a user's by its identity, ours by its mode and overrides."""
    if identity and identity.get("kind") in ("python", "fmu"):
        return describe_identity(identity)
    return _controller_summary(controller)


def _linear_note(identity: dict | None) -> str:
    """Why the linear analysis is missing (shown when it is)."""
    if identity and identity.get("kind") in ("python", "fmu"):
        return ("The linear analysis is of our NMPC (its terminal LQR, its unconstrained gain, its loop margins); "
                f"the controller verified here is yours ({describe_identity(identity)}), so it was not run.")
    return "The linear analysis was not run."


class _Blocks:
    """Collects the page's figures (in page order) as :class:`~odin_cosim.report.html.Figure` blocks."""

    def __init__(self) -> None:
        self.figures: list[Figure] = []

    def add(self, fig_id: str, fig: go.Figure, stem: str, *, deferred: bool = False) -> Figure:
        block = Figure.from_plotly(fig_id, fig, {"toImageButtonOptions": {"filename": stem}}, deferred=deferred)
        self.figures.append(block)
        return block


def _evaluated(margin) -> bool:
    return not (_is_number(margin) and math.isinf(margin) and margin > 0)


def _outcome_note(outcome) -> str | None:
    return getattr(outcome, "note", None) if getattr(outcome, "worst", None) is None else None


def _simulations_text(index) -> str:
    """The 1-based index of the first falsifying run, or a dash (held)."""
    return "\u2014" if index is None else f"{int(index):,}"


def _verdict_row(i: int, name: str, outcome, examples_run) -> dict:
    label, _ = _info(name)
    margin, tone = _margin_text(outcome.worst_margin, _outcome_note(outcome))
    cx_path = getattr(outcome, "counterexample_path", None)
    cx_result = getattr(outcome, "counterexample", None)
    has_cx = cx_path is not None or cx_result is not None
    return {
        "name": name,
        "label": label,
        "held": bool(outcome.held),
        "anchor": f"worst-{i}",
        "examples": f"{int(examples_run):,}",
        "simulations": _simulations_text(getattr(outcome, "simulations_to_falsify", None)),
        "margin": margin,
        "margin_tone": tone,
        "unit": str(outcome.unit or ""),
        "evaluated": _evaluated(outcome.worst_margin),
        "counterexample": Path(cx_path).name if cx_path is not None else ("in memory" if has_cx else None),
        "cx_anchor": f"cx-{i}" if has_cx else None,
    }


def _worst_case(i: int, name: str, outcome, blocks: _Blocks, max_points: int, requirements=None,
                defer_scenes: bool = True) -> dict:
    """The worst-case card of one property: its verdict on the worst run the search saw, and that run's figures."""
    label, description = _info(name, requirements)
    margin, tone = _margin_text(outcome.worst_margin, _outcome_note(outcome))
    worst = getattr(outcome, "worst", None)
    case = {
        "index": i, "name": name, "label": label, "description": description, "held": bool(outcome.held),
        "margin": margin, "margin_tone": tone, "unit": str(outcome.unit or ""),
        "scenario": _scenario_name(worst) if worst is not None else None,
        "scene": None, "top": None, "detail": None, "detail_caption": _caption(name),
        "detail_empty": _DETAIL_EMPTY.get(name, "The run recorded no signal the formula reads."), "facts": [],
        "error": None, "known": name in PROPERTY_INFO or name.startswith("stl."),
    }
    if worst is None:
        return case
    verdict = _verdict_view(getattr(outcome, "worst_verdict", None))
    if verdict is not None:
        case["facts"] = verdict.facts
    figs = property_figures(name, worst, verdict.raw if verdict is not None else {}, max_points=max_points,
                            requirements=requirements)
    stem = f"verification-{_file_stem(name)}-worst"
    if figs["top"] is not None:
        case["top"] = blocks.add(f"fig-worst-{i}-top", figs["top"], f"{stem}-top")
    if figs["scene"] is not None:
        case["scene"] = blocks.add(f"fig-worst-{i}-scene", figs["scene"], f"{stem}-3d", deferred=defer_scenes)
    if figs["detail"] is not None:
        case["detail"] = blocks.add(f"fig-worst-{i}-detail", figs["detail"], stem)
    return case


def _counterexample(i: int, name: str, outcome, blocks: _Blocks, max_points: int, requirements=None) -> dict | None:
    path = getattr(outcome, "counterexample_path", None)
    result = getattr(outcome, "counterexample", None)
    if path is None and result is None:
        return None
    label, _ = _info(name)
    replay = getattr(outcome, "replay_command", None)
    cx = {
        "index": i, "name": name, "label": label,
        "file": Path(path).name if path is not None else None,
        "path": str(path) if path is not None else None,
        "replay": str(replay) if replay else None,
        "facts": [], "scenario": [], "error": None, "margin": None, "margin_tone": "", "unit": "",
        "figure": None, "same_as_worst": result is not None and result is getattr(outcome, "worst", None),
        "toml": None, "detail_caption": _caption(name), "replay_check": None,
    }
    checked = getattr(outcome, "replay", None)
    if checked is not None:
        cx["replay_check"] = {"text": str(checked.message), "tone": "ok" if checked.reproduced else "bad"}
    if result is None:
        return cx
    verdict = _verdict_view(getattr(outcome, "counterexample_verdict", None))
    if verdict is not None:
        cx["facts"], cx["unit"] = verdict.facts, verdict.unit
        cx["margin"], cx["margin_tone"] = _margin_text(verdict.margin)
    cx["scenario"] = _scenario_facts(result)
    to_toml = getattr(getattr(result, "scenario", None), "to_toml", None)
    if callable(to_toml):
        cx["toml"] = to_toml()
    if not cx["same_as_worst"]:
        details = verdict.raw if verdict is not None else {}
        fig = property_figures(name, result, details, scene=False, max_points=max_points, height=400,
                               requirements=requirements)["detail"]
        if fig is not None:
            cx["figure"] = blocks.add(f"fig-cx-{i}", fig, f"verification-{_file_stem(name)}-counterexample")
    return cx


def _headline(report, lin: LinearView, linear_present: bool, n_counterexamples: int) -> tuple[list, list, int]:
    """The page's pills and KPI strip, and how many properties were falsified."""
    requirements = getattr(report, "requirements", None)
    d_safe = getattr(report, "controller_d_safe_m", None)
    n_props = len(report.outcomes)
    n_falsified = sum(not o.held for o in report.outcomes.values())
    pills = []
    if getattr(report, "interrupted", False):
        pills.append({"text": "interrupted (Ctrl-C): the verdicts of the runs made until then", "tone": "warn"})
    if n_props:
        if n_falsified:
            pills.append({"text": f"{n_falsified} of {n_props} properties falsified", "tone": "bad"})
        else:
            pills.append({"text": f"all {n_props} properties held", "tone": "ok"})
    if linear_present and lin.passed is not None:
        pills.append({"text": "linear checks passed" if lin.passed else "linear checks failed", "tone": "ok" if lin.passed else "bad"})
    elif not linear_present:
        pills.append({"text": "no linear analysis", "tone": "neutral"})

    kpis = [
        {"label": "Properties held", "value": f"{n_props - n_falsified} / {n_props}", "unit": "", "tone": "bad" if n_falsified else "ok"},
        {"label": "Examples run", "value": f"{int(report.examples_run):,}", "unit": "", "tone": ""},
        {"label": "Closed-loop runs", "value": f"{int(report.runs):,}", "unit": "", "tone": ""},
        {"label": "Counterexamples", "value": str(n_counterexamples), "unit": "", "tone": "bad" if n_counterexamples else "ok"},
        {"label": "Search wall time", "value": _fmt_duration(report.wall_s), "unit": "", "tone": ""},
    ]
    if requirements is not None:
        kpis.insert(1, {"label": "Required clearance", "value": _fmt_number(requirements.min_clearance_m),
                        "unit": "m", "tone": ""})
    if d_safe is not None:
        kpis.insert(2 if requirements is not None else 1,
                    {"label": "Controller d_safe", "value": _fmt_number(d_safe), "unit": "m", "tone": ""})
    if lin.n_checks:
        kpis.append({"label": "Linear checks", "value": f"{lin.n_passed} / {lin.n_checks}", "unit": "",
                     "tone": "ok" if lin.n_passed == lin.n_checks else "bad"})
    return pills, kpis, n_falsified


def render_verification_report(
    report,
    linear=None,
    *,
    generated_at: _dt.datetime | None = None,
    max_points: int = MAX_POINTS,
    defer_scenes: bool = True,
) -> str:
    """The verification report as one self-contained HTML document.

    Parameters
    ----------
    report : odin_cosim.verify.search.SearchReport
        The property search's outcome.
    linear : odin_cosim.verify.linear.LinearAnalysis or None
        The linear analysis (anything with ``to_dict()`` and ``figures()``),
        or None when it was not run.
    generated_at : datetime.datetime, optional
        Date shown on the page (default: now).
    max_points : int, optional
        At most this many points in each plotted trace.
    defer_scenes : bool, optional
        Draw each worst case's 3D view only when the reader opens it (the
        default): a 3D view costs a WebGL context, which a browser without a
        GPU (headless Chromium) renders in software, seconds each; the top
        views and the property plots are drawn at once.  False draws them all
        when the page loads, shown open.

    Returns
    -------
    str
        The self-contained HTML page, user-given strings escaped.

    Raises
    ------
    TypeError
        When ``report`` is not a SearchReport or ``linear`` has no ``to_dict()``.
    """
    _check_report(report)
    _check_linear(linear)
    when = generated_at if generated_at is not None else _dt.datetime.now().astimezone()
    generated = format_timestamp(when)
    controller = dict(getattr(report, "controller", None) or {})
    identity = getattr(report, "controller_identity", None) or None
    requirements = getattr(report, "requirements", None)
    d_safe = getattr(report, "controller_d_safe_m", None)
    outcomes = list(report.outcomes.items())
    blocks = _Blocks()

    verdicts, worst_cases, counterexamples = [], [], []
    for i, (key, outcome) in enumerate(outcomes):
        name = str(getattr(outcome, "name", None) or key)
        verdicts.append(_verdict_row(i, name, outcome, report.examples_run))
        worst_cases.append(_worst_case(i, name, outcome, blocks, max_points, requirements, defer_scenes))
        cx = _counterexample(i, name, outcome, blocks, max_points, requirements)
        if cx is not None:
            counterexamples.append(cx)

    lin = linear_view(linear)
    linear_figures = [
        (label, subtitle, blocks.add(f"fig-linear-{j}", fig, f"linear-{_file_stem(key)}"))
        for j, (label, subtitle, fig, key) in enumerate(lin.figures)
    ]

    pills, kpis, n_falsified = _headline(report, lin, linear is not None, len(counterexamples))
    revision = git_revision()
    versions = package_versions()
    search_rows = [
        ("Profile", str(report.profile)),
        ("Method", str(getattr(report, "method", "hypothesis"))),
        ("Seed", str(report.seed)),
        ("Examples run", f"{int(report.examples_run):,}"),
        ("Closed-loop runs (with shrinking)", f"{int(report.runs):,}"),
        ("Search wall time", _fmt_duration(report.wall_s)),
        ("Controller verified", describe_identity(identity) if identity else _controller_summary(controller)),
        ("Git revision", revision),
        ("Platform", f"{platform.system()} {platform.release()} ({platform.machine()})"),
        ("Generated", generated),
    ]
    meta = [
        MetaItem("Generated", generated),
        MetaItem("Profile", str(report.profile)),
        MetaItem("Seed", str(report.seed)),
        MetaItem("Examples / runs", f"{int(report.examples_run):,} / {int(report.runs):,}"),
        MetaItem("Wall time", _fmt_duration(report.wall_s)),
        MetaItem("Controller", _controller_text(controller, identity)),
        MetaItem("odin-cosim", versions[0][1]),
        MetaItem("Git revision", revision),
    ]
    nav = [("verdicts", "Verdicts"), ("requirements", "Requirements"), ("worst-cases", "Worst cases"), ("counterexamples", "Counterexamples"),
           ("linear", "Linear analysis"), ("metadata", "Run metadata")]
    return render_page(
        "verification_report.html",
        meta=meta,
        generated_at=when,
        nav=nav,
        pills=pills,
        kpis=kpis,
        all_held=n_falsified == 0,
        verdicts=verdicts,
        worst_cases=worst_cases,
        counterexamples=counterexamples,
        linear_present=linear is not None,
        linear_note=_linear_note(identity),
        lin=lin,
        linear_figures=linear_figures,
        versions=versions,
        search_rows=search_rows,
        controller_rows=_controller_rows(controller),
        requirement_rows=_requirement_rows(requirements),
        d_safe=None if d_safe is None else _fmt_number(d_safe),
        vehicles=", ".join(getattr(report, "vehicles", ()) or ()),
        figures=blocks.figures,
        scenes_open=not defer_scenes,
    )


def write_verification_report(report, linear, path: str | os.PathLike, **kwargs) -> Path:
    """Render the verification report and write it to ``path`` atomically (its folder is created).

    ``report`` is a :class:`~odin_cosim.verify.search.SearchReport`, ``linear``
    a :class:`~odin_cosim.verify.linear.LinearAnalysis` or None, ``kwargs`` go
    to :func:`render_verification_report`.  A render that fails writes
    nothing.  Returns the path of the written file.
    """
    html = render_verification_report(report, linear, **kwargs)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(path, html)
