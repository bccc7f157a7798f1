"""``campaign.html``: the verdicts of a campaign as one self-contained page.

Sections: the verdict table (rates with exact 95 % intervals per
configuration, the acceptance gate), the STL formulas' violation rates (when
the requirements have ``[requirements.stl]``), figures of the rates with their
intervals, the distribution of each run's minimum vehicle clearance and the
obstacle count against it, the paired table of configurations run on the same
fields, the failing runs with their replay commands, and the run metadata
(versions, seed, git revision, workers).  The figures are drawn from the
store's outcome columns (:mod:`odin_cosim.verify.campaign.columns`); a
configuration with more than :data:`MAX_FIGURE_RUNS` runs to draw is shown
binned (the histogram, every run counted) and subsampled (the box plot, every
k-th field), and the page says so.  At most :data:`MAX_FAILING_ROWS` failing
runs per configuration are listed.  Built on
:func:`odin_cosim.report.html.render_page` like the other reports (jinja2
with autoescape, plotly.js inline once).
"""

from __future__ import annotations

import math

import numpy as np
import plotly.graph_objects as go

from odin_cosim.cosim.identity import describe_identity
from odin_cosim.report.html import Figure, MetaItem, render_page
from odin_cosim.scenario.user_controller import USER_CONTROLLER_KEYS
from odin_cosim.report.plots import PALETTE, new_figure

__all__ = ["render_campaign_report", "MAX_FAILING_ROWS", "MAX_FIGURE_RUNS", "HISTOGRAM_BINS"]

MAX_FAILING_ROWS = 200
"""Failing runs listed per configuration at most (all of them have a scenario file)."""
MAX_FIGURE_RUNS = 20_000
"""Runs of one configuration the clearance figures draw one by one at most (beyond: binned, subsampled)."""
HISTOGRAM_BINS = 40
"""Bins of the clearance histogram."""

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


def _titled_figure(title: str, *, lines: int = 1, **layout) -> go.Figure:
    """A campaign figure whose title (``lines`` lines) sits above its legend, both above the plot, apart."""
    top = 56 + 18 * lines
    fig = new_figure(title=title, **layout)
    fig.update_layout(margin={"t": top}, title={"y": 1.0 - 10 / layout.get("height", 380), "yanchor": "top",
                                                "yref": "container"},
                      legend={"y": 1.0, "yanchor": "bottom", "x": 0.0, "xanchor": "left"})
    return fig


def _rates_figure(configs: dict) -> go.Figure:
    fig = _titled_figure("Rates per configuration with exact 95 % intervals", height=380,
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


def _drawn(runs, configs: list[str]) -> dict:
    """Per configuration, its completed runs with obstacles: ``idx``, minimum clearance, obstacle count."""
    out = {}
    for name in configs:
        c = runs.configs.get(name)
        if c is None:
            out[name] = (np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0, dtype=np.int32))
            continue
        sel = c.ok & ~np.isnan(c.clearance)
        out[name] = (c.idx[sel], c.clearance[sel], c.n_obstacles[sel])
    return out


def _clearance_figure(drawn: dict, min_clearance: float, binned: bool) -> go.Figure:
    fig = _titled_figure("Minimum vehicle clearance (hull and thrusters)<br>of each run", lines=2, height=400,
                         barmode="overlay",
                     xaxis_title="min vehicle clearance (m)", yaxis_title="runs", hovermode="closest")
    values = [v for _, v, _ in drawn.values() if v.size]
    edges = np.histogram_bin_edges(np.concatenate(values), bins=HISTOGRAM_BINS) if binned and values else None
    for j, (name, (_, clearance, _)) in enumerate(drawn.items()):
        color = PALETTE[j % len(PALETTE)]
        if edges is None:
            fig.add_histogram(x=clearance.tolist(), name=name, opacity=0.6, nbinsx=HISTOGRAM_BINS, marker_color=color)
        else:
            counts, _ = np.histogram(clearance, bins=edges)
            fig.add_bar(x=((edges[:-1] + edges[1:]) / 2).tolist(), y=counts.tolist(), width=np.diff(edges).tolist(),
                        name=name, opacity=0.6, marker_color=color)
    fig.add_vline(x=0.0, line_dash="dot", line_color="#b91c1c", annotation_text="contact")
    fig.add_vline(x=min_clearance, line_dash="dash", line_color="#b45309", annotation_text="requirement")
    return fig


def _obstacles_figure(drawn: dict, min_clearance: float, step: int) -> go.Figure:
    fig = _titled_figure("Minimum vehicle clearance (hull and thrusters)<br>by obstacle count", lines=2, height=400,
                         boxmode="group",
                     xaxis_title="obstacles in the field", yaxis_title="min vehicle clearance (m)", hovermode="closest")
    for j, (name, (idx, clearance, n_obstacles)) in enumerate(drawn.items()):
        keep = idx % step == 0
        x = [None if n < 0 else int(n) for n in n_obstacles[keep].tolist()]
        fig.add_box(x=x, y=clearance[keep].tolist(), name=name, boxpoints="outliers", marker_color=PALETTE[j % len(PALETTE)])
    fig.add_hline(y=min_clearance, line_dash="dash", line_color="#b45309")
    fig.add_hline(y=0.0, line_dash="dot", line_color="#b91c1c")
    return fig


def _figures(runs, configs: list[str], min_clearance: float) -> tuple[list, str]:
    """The clearance figures and what the page says of a campaign too large to draw run by run ("" otherwise)."""
    drawn = _drawn(runs, configs)
    largest = max((v.size for _, v, _ in drawn.values()), default=0)
    binned = largest > MAX_FIGURE_RUNS
    step = math.ceil(largest / MAX_FIGURE_RUNS) if binned else 1
    note = ""
    if binned:
        shown = sum(int(np.count_nonzero(idx % step == 0)) for idx, _, _ in drawn.values())
        total = sum(v.size for _, v, _ in drawn.values())
        note = (f"Drawn from {total:,} completed runs with obstacles, more than {MAX_FIGURE_RUNS:,} in a configuration: "
                f"the clearance histogram counts every run in {HISTOGRAM_BINS} bins of equal width; the box plot "
                f"draws the fields whose index is a multiple of {step} ({shown:,} runs). The verdict table's "
                "quantiles are exact, over every run.")
    return [_clearance_figure(drawn, min_clearance, binned), _obstacles_figure(drawn, min_clearance, step)], note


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


def _failing_rows(failing, configs: list[str]) -> tuple[list[dict], int]:
    """The listed failing runs (at most :data:`MAX_FAILING_ROWS` per configuration) and how many are not listed.

    ``failing`` is a list, or a store's :class:`~odin_cosim.verify.campaign.rows.FailingRuns` (which reads
    just the listed ones).
    """
    out, hidden = [], 0
    for name in configs:
        if hasattr(failing, "head"):
            count, mine = failing.count(name), failing.head(name, MAX_FAILING_ROWS)
        else:
            mine = [r for r in failing if r["config"] == name]
            count = len(mine)
        hidden += max(count - MAX_FAILING_ROWS, 0)
        for r in mine[:MAX_FAILING_ROWS]:
            out.append({
                "config": name, "idx": r["idx"], "why": ", ".join(r["why"]).replace("_", " "),
                "clearance": _g(r.get("min_clearance_m")), "final_error": _g(r.get("final_error_m")),
                "error": r.get("error") or "", "replay": f"odin-cosim run {r.get('file', '')}",
            })
    return out, hidden


def render_campaign_report(doc: dict, runs, failing) -> str:
    """The campaign page.

    Parameters
    ----------
    doc : dict
        The campaign.json document.
    runs : RunColumns
        The stored runs' outcome columns (:func:`~odin_cosim.verify.campaign.columns.read_columns`, what
        ``odin-cosim campaign`` passes; :func:`~odin_cosim.verify.campaign.columns.columns_from_rows` makes
        them from rows held in memory).
    failing : sequence of dict
        The failing rows, each with ``why`` (list of kinds) and ``file`` (its scenario file): a list, or
        the campaign's :class:`~odin_cosim.verify.campaign.rows.FailingRuns`.

    Returns
    -------
    str
        The HTML document.
    """
    if not isinstance(doc, dict) or "configs" not in doc:
        raise TypeError("doc must be a campaign.json document (a dict with 'configs')")
    configs = list(doc["configs"])
    req = doc["campaign"]["requirements"]
    (clearance, obstacles), figure_note = _figures(runs, configs, req["min_clearance_m"])
    figures = [
        Figure.from_plotly("rates", _rates_figure(doc["configs"])),
        Figure.from_plotly("clearance", clearance),
        Figure.from_plotly("obstacles", obstacles),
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
        figure_note=figure_note,
        requirements=req,
        acceptance=doc["campaign"]["acceptance"],
        versions=sorted(versions.items()),
        fig=dict((f.id, f) for f in figures),
        wall=_g(doc.get("wall_s")),
        rpm=_g(doc.get("runs_per_min")),
        overhead=_g(doc.get("overhead_ms_median")),
    )
