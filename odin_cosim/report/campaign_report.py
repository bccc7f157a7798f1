"""``campaign.html``: the verdicts of a campaign as one self-contained page.

Sections: the verdict table (rates with exact 95 % intervals per
configuration, the acceptance gate), the STL formulas' violation rates (when
the requirements have ``[requirements.stl]``), figures of the rates with their
intervals, the distribution of each run's minimum vehicle clearance and the
obstacle count against it, the paired table of configurations run on the same
fields, the failing runs with their replay commands, and the run metadata
(versions, seed, git revision, workers).  Built on
:func:`odin_cosim.report.html.render_page` like the other reports (jinja2
with autoescape, plotly.js inline once).
"""

from __future__ import annotations

import plotly.graph_objects as go

from odin_cosim.cosim.identity import describe_identity
from odin_cosim.report.html import Figure, MetaItem, render_page
from odin_cosim.scenario.user_controller import USER_CONTROLLER_KEYS
from odin_cosim.report.plots import PALETTE, new_figure

__all__ = ["render_campaign_report", "MAX_FAILING_ROWS"]

MAX_FAILING_ROWS = 200
"""Failing runs listed per configuration at most (all of them have a scenario file)."""

_RATES = (
    ("collision_rate", "collision_rate_ci", "collisions", "collision"),
    ("violation_rate", "violation_rate_ci", "violations", "requirement violation"),
    ("goal_missed_rate", "goal_missed_ci", "goal_missed", "goal missed"),
    ("failed_rate", "failed_ci", "failed", "failed run"),
)


def _g(x, digits: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        if x == 0:
            return "0"
        return f"{x:.{digits}g}" if abs(x) >= 1e-3 else f"{x:.2e}"
    return str(x)


def _rate_cell(rate, ci) -> dict:
    if rate is None or ci is None:
        return {"rate": "-", "ci": ""}
    return {"rate": _g(rate), "ci": f"[{_g(ci[0])}, {_g(ci[1])}]"}


def _rates_figure(configs: dict) -> go.Figure:
    fig = new_figure(title="Rates per configuration with exact 95 % intervals", height=380,
                     yaxis_title="rate", barmode="group", hovermode="closest")
    for j, (name, v) in enumerate(configs.items()):
        labels, rates, lo, hi = [], [], [], []
        for key, ci_key, _, label in _RATES:
            rate, ci = v.get(key), v.get(ci_key)
            labels.append(label)
            rates.append(rate if rate is not None else 0.0)
            lo.append((rate - ci[0]) if ci and rate is not None else 0.0)
            hi.append((ci[1] - rate) if ci and rate is not None else 0.0)
        fig.add_bar(x=labels, y=rates, name=name, marker_color=PALETTE[j % len(PALETTE)],
                    error_y={"type": "data", "symmetric": False, "array": hi, "arrayminus": lo, "visible": True})
    fig.update_yaxes(rangemode="tozero")
    return fig


def _clearance_figure(rows: list[dict], configs: list[str], min_clearance: float) -> go.Figure:
    fig = new_figure(title="Minimum vehicle clearance (hull and pods) of each run", height=380, barmode="overlay",
                     xaxis_title="min vehicle clearance (m)", yaxis_title="runs", hovermode="closest")
    for j, name in enumerate(configs):
        values = [r["min_clearance_m"] for r in rows if r["config"] == name and r["status"] == "ok" and r["min_clearance_m"] is not None]
        fig.add_histogram(x=values, name=name, opacity=0.6, nbinsx=40, marker_color=PALETTE[j % len(PALETTE)])
    fig.add_vline(x=0.0, line_dash="dot", line_color="#b91c1c", annotation_text="contact")
    fig.add_vline(x=min_clearance, line_dash="dash", line_color="#b45309", annotation_text="requirement")
    return fig


def _obstacles_figure(rows: list[dict], configs: list[str], min_clearance: float) -> go.Figure:
    fig = new_figure(title="Obstacle count against minimum clearance", height=380, boxmode="group",
                     xaxis_title="obstacles in the field", yaxis_title="min vehicle clearance (m)", hovermode="closest")
    for j, name in enumerate(configs):
        sel = [r for r in rows if r["config"] == name and r["status"] == "ok" and r["min_clearance_m"] is not None]
        fig.add_box(x=[r["n_obstacles"] for r in sel], y=[r["min_clearance_m"] for r in sel], name=name,
                    boxpoints="outliers", marker_color=PALETTE[j % len(PALETTE)])
    fig.add_hline(y=min_clearance, line_dash="dash", line_color="#b45309")
    fig.add_hline(y=0.0, line_dash="dot", line_color="#b91c1c")
    return fig


def _controller_cell(campaign: dict, name: str) -> str:
    """A configuration's controller: a user's by its identity record, ours by its overrides."""
    identity = campaign.get("controllers", {}).get(name) or {}
    table = campaign["configs"].get(name, {})
    if identity.get("kind") in ("python", "fmu"):
        rest = ", ".join(f"{k} = {v!r}" for k, v in table.items() if k not in USER_CONTROLLER_KEYS)
        return describe_identity(identity) + (f"; {rest}" if rest else "")
    return ", ".join(f"{k} = {val!r}" for k, val in table.items()) or "defaults"


def _verdict_rows(doc: dict) -> list[dict]:
    out = []
    for name, v in doc["configs"].items():
        gate = v.get("gate", {})
        out.append({
            "name": name,
            "controller": _controller_cell(doc["campaign"], name),
            "completed": v["completed"],
            "failed": v["failed"],
            "runs": v["runs"],
            "collision": {**_rate_cell(v["collision_rate"], v["collision_rate_ci"]), "count": v["collisions"]},
            "violation": {**_rate_cell(v["violation_rate"], v["violation_rate_ci"]), "count": v["violations"]},
            "goal": {**_rate_cell(v["goal_missed_rate"], v["goal_missed_ci"]), "count": v["goal_missed"]},
            "failed_cell": {**_rate_cell(v["failed_rate"], v["failed_ci"]), "count": v["failed"]},
            "min_clearance": _g(v["min_clearance_m"]),
            "quantiles": ", ".join(f"{k} {_g(q)}" for k, q in v["clearance_quantiles"].items()) or "-",
            "gate": all(gate.values()) if gate else None,
        })
    return out


def _stl_rows(doc: dict) -> list[dict]:
    """One row per configuration and STL formula of the campaign."""
    formulas = doc["campaign"]["requirements"].get("stl", {})
    out = []
    for name, v in doc["configs"].items():
        for formula, s in (v.get("stl") or {}).items():
            out.append({
                "config": name, "name": f"stl.{formula}", "formula": formulas.get(formula, ""),
                "cell": {**_rate_cell(s["violation_rate"], s["violation_rate_ci"]), "count": s["violations"]},
                "evaluated": s["evaluated"], "worst": _g(s["min_robustness"]),
                "worst_idx": "-" if s["worst_idx"] is None else str(s["worst_idx"]), "gate": s.get("gate"),
            })
    return out


def _paired_rows(doc: dict) -> list[dict]:
    out = []
    for p in doc["paired"]:
        for kind, o in p["outcomes"].items():
            out.append({
                "a": p["a"], "b": p["b"], "fields": p["fields"], "kind": kind.replace("_", " "),
                "only_a": o["only_a"], "only_b": o["only_b"], "both": o["both"], "neither": o["neither"],
                "p": _g(o["mcnemar_p"]) if o["mcnemar_p"] is not None else "-",
                "only_a_idx": ", ".join(map(str, o["only_a_idx"][:30])) + (" ..." if len(o["only_a_idx"]) > 30 else ""),
                "only_b_idx": ", ".join(map(str, o["only_b_idx"][:30])) + (" ..." if len(o["only_b_idx"]) > 30 else ""),
            })
    return out


def _failing_rows(failing: list[dict], configs: list[str]) -> tuple[list[dict], int]:
    out, hidden = [], 0
    for name in configs:
        mine = [r for r in failing if r["config"] == name]
        hidden += max(len(mine) - MAX_FAILING_ROWS, 0)
        for r in mine[:MAX_FAILING_ROWS]:
            out.append({
                "config": name, "idx": r["idx"], "why": ", ".join(r["why"]).replace("_", " "),
                "clearance": _g(r.get("min_clearance_m")), "final_error": _g(r.get("final_error_m")),
                "error": r.get("error") or "", "replay": f"odin-cosim run {r.get('file', '')}",
            })
    return out, hidden


def render_campaign_report(doc: dict, rows: list[dict], failing: list[dict]) -> str:
    """The campaign page.

    Parameters
    ----------
    doc : dict
        The campaign.json document.
    rows : list of dict
        The stored rows (the ``runs`` table).
    failing : list of dict
        The failing rows, each with ``why`` (list of kinds) and ``file`` (its scenario file).

    Returns
    -------
    str
        The HTML document.
    """
    if not isinstance(doc, dict) or "configs" not in doc:
        raise TypeError("doc must be a campaign.json document (a dict with 'configs')")
    configs = list(doc["configs"])
    req = doc["campaign"]["requirements"]
    figures = [
        Figure.from_plotly("rates", _rates_figure(doc["configs"])),
        Figure.from_plotly("clearance", _clearance_figure(rows, configs, req["min_clearance_m"])),
        Figure.from_plotly("obstacles", _obstacles_figure(rows, configs, req["min_clearance_m"])),
    ]
    failing_rows, hidden = _failing_rows(failing, configs)
    versions = doc.get("versions", {})
    meta = [
        MetaItem("campaign", f"{doc['name']} ({doc['campaign']['source']['kind']})"),
        MetaItem("seed", str(doc["seed"])),
        MetaItem("runs per configuration", str(doc["runs"])),
        MetaItem("workers", str(doc.get("workers") if doc.get("workers") is not None else "-")
                 + (f" on {doc['scheduler']}" if doc.get("scheduler") else "")),
        MetaItem("git revision", str(doc.get("git_revision", "unknown"))),
        MetaItem("started", str(doc.get("started", "-"))),
    ]
    return render_page(
        "campaign_report.html",
        meta=meta,
        figures=figures,
        nav=[("verdicts", "Verdicts")] + ([("stl", "STL")] if _stl_rows(doc) else [])
        + [("figures", "Figures"), ("paired", "Paired"), ("failing", "Failing runs"), ("metadata", "Metadata")],
        doc=doc,
        verdicts=_verdict_rows(doc),
        stl=_stl_rows(doc),
        paired=_paired_rows(doc),
        failing=failing_rows,
        failing_hidden=hidden,
        failing_total=len(failing),
        requirements=req,
        acceptance=doc["campaign"]["acceptance"],
        versions=sorted(versions.items()),
        fig=dict((f.id, f) for f in figures),
        wall=_g(doc.get("wall_s")),
        rpm=_g(doc.get("runs_per_min")),
        overhead=_g(doc.get("overhead_ms_median")),
    )
