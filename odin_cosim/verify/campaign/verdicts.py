"""Statistical verdicts of a campaign: rates with exact intervals, clearance quantiles, paired tables.

A run *collides* when some communication step has hull clearance < 0, *violates*
the requirement when some step has clearance < ``requirements.min_clearance_m``
(both counted from the run's own trajectory), and *misses the goal* when it
ends farther than ``requirements.goal_tolerance_m`` from the last waypoint.
Rates are over the completed runs of a configuration; the failed-run rate is
over all its runs.  Every interval is the exact (Clopper-Pearson) 95 %
interval of :func:`scipy.stats.binomtest`.

A campaign with ``[requirements.stl]`` formulas counts, per configuration and
formula, the completed runs that violate it (robustness < 0), with the same
exact interval; a run violating a formula is a failing run (kind
``stl.NAME``) and the paired tables compare the formulas too.  The
``[acceptance]`` key ``max_stl_violation_rate`` bounds every formula's upper
limit.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.stats import binomtest

from odin_cosim.verify.campaign.columns import ConfigColumns, RunColumns, outcome_flags

__all__ = [
    "CONFIDENCE",
    "QUANTILES",
    "OUTCOMES",
    "clopper_pearson",
    "outcome_flags",
    "config_verdict",
    "paired_table",
    "campaign_verdicts", "stl_verdict", "STL_LIMIT", "ACCEPTED", "REJECTED", "NO_GATE",
    "columns_config_verdict", "columns_paired_table", "columns_campaign_verdicts"]

CONFIDENCE = 0.95
"""Confidence level of every interval."""
QUANTILES = (0.0, 0.01, 0.05, 0.25, 0.5)
"""Quantiles of the per-run minimum clearance that the verdict lists."""
OUTCOMES = ("collision", "violation", "goal_missed")
"""The per-run failure kinds of a completed run."""


def clopper_pearson(k: int, n: int, confidence: float = CONFIDENCE) -> list[float] | None:
    """Exact two-sided interval ``[low, high]`` of a binomial rate with ``k`` of ``n`` (None when n = 0)."""
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
        raise ValueError(f"k={k!r} must be an integer >= 0")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < k:
        raise ValueError(f"n={n!r} must be an integer >= k = {k!r}")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence={confidence!r} must be in (0, 1)")
    if n == 0:
        return None
    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=confidence, method="exact")
    return [float(ci.low), float(ci.high)]


def stl_verdict(done: list[dict], name: str) -> dict:
    """How the completed rows ``done`` did on STL formula ``name``: violations with their exact interval, the worst robustness."""
    judged = [r["stl"][name] for r in done if name in (r.get("stl") or {})]
    idx = [r["idx"] for r in done if name in (r.get("stl") or {})]
    k = sum(not e.get("holds") for e in judged)
    finite = [(e["robustness"], i) for e, i in zip(judged, idx) if e.get("robustness") is not None]
    return _stl_entry(len(judged), k, min(finite) if finite else None)


def _stl_entry(evaluated: int, k: int, worst: tuple | None) -> dict:
    """A formula's verdict from its counts and its least robust run ``(robustness, idx)`` (None: none finite)."""
    return {
        "evaluated": evaluated,
        "violations": k,
        "violation_rate": _rate(k, evaluated),
        "violation_rate_ci": clopper_pearson(k, evaluated),
        "min_robustness": worst[0] if worst else None,
        "worst_idx": worst[1] if worst else None,
    }


def _rate(k: int, n: int):
    return k / n if n else None


def config_verdict(rows: list[dict], planned: int, formulas=()) -> dict:
    """The verdict of one configuration from its rows (the keys of campaign.json in docs/file-formats.md, and more).

    Parameters
    ----------
    rows : list of dict
        The configuration's stored rows.
    planned : int
        Runs the campaign asks for per configuration.
    formulas : sequence of str
        Names of the campaign's STL formulas: the verdict then has ``stl``
        (:func:`stl_verdict` by name); without formulas it has no such key.
    """
    done = [r for r in rows if r["status"] == "ok"]
    flags = [outcome_flags(r) for r in done]
    counts = {k: sum(f[k] for f in flags) for k in OUTCOMES}
    clearances = np.array([r["min_clearance_m"] for r in done if r.get("min_clearance_m") is not None], dtype=float)
    stl = {name: stl_verdict(done, name) for name in formulas}
    return _config_entry(planned, len(rows), len(done), counts, clearances, stl)


def _config_entry(planned: int, stored: int, n: int, counts: dict, clearances: np.ndarray, stl: dict) -> dict:
    """A configuration's verdict from its counts (:data:`OUTCOMES` over the ``n`` completed of ``stored`` runs),
    the completed runs' minimum clearances and its formulas' entries (none: no ``stl`` key)."""
    failed = stored - n
    quantiles = {f"p{round(q * 100):g}": float(np.quantile(clearances, q)) for q in QUANTILES} if clearances.size else {}
    return {
        "runs": planned,
        "stored": stored,
        "completed": n,
        "failed": failed,
        "failed_rate": _rate(failed, stored),
        "failed_ci": clopper_pearson(failed, stored),
        "collisions": counts["collision"],
        "collision_rate": _rate(counts["collision"], n),
        "collision_rate_ci": clopper_pearson(counts["collision"], n),
        "violations": counts["violation"],
        "violation_rate": _rate(counts["violation"], n),
        "violation_rate_ci": clopper_pearson(counts["violation"], n),
        "goal_missed": counts["goal_missed"],
        "goal_missed_rate": _rate(counts["goal_missed"], n),
        "goal_missed_ci": clopper_pearson(counts["goal_missed"], n),
        "min_clearance_m": float(clearances.min()) if clearances.size else None,
        "clearance_quantiles": quantiles,
        "runs_with_obstacles": int(clearances.size),
        **({"stl": stl} if stl else {}),
    }


def paired_table(rows_a: list[dict], rows_b: list[dict], formulas=()) -> dict:
    """Outcomes of two configurations on the fields both completed.

    Returns, per outcome kind (:data:`OUTCOMES`, then ``stl.NAME`` for each
    name of ``formulas``), the counts ``only_a``, ``only_b``, ``both``,
    ``neither``, the exact two-sided McNemar p-value on the discordant pairs,
    and the indices where only one of them fails.
    """
    kinds = OUTCOMES + tuple(f"stl.{name}" for name in formulas)
    a = {r["idx"]: outcome_flags(r) for r in rows_a if r["status"] == "ok"}
    b = {r["idx"]: outcome_flags(r) for r in rows_b if r["status"] == "ok"}
    common = sorted(i for i in set(a) & set(b) if all(k in a[i] and k in b[i] for k in kinds))
    out = {"fields": len(common), "outcomes": {}}
    for kind in kinds:
        only_a = [i for i in common if a[i][kind] and not b[i][kind]]
        only_b = [i for i in common if b[i][kind] and not a[i][kind]]
        both = sum(1 for i in common if a[i][kind] and b[i][kind])
        out["outcomes"][kind] = _paired_entry(len(common), only_a, only_b, both)
    return out


def _paired_entry(fields: int, only_a: list[int], only_b: list[int], both: int) -> dict:
    """One outcome kind of a paired table: the counts, the exact McNemar p-value, the discordant fields."""
    discordant = len(only_a) + len(only_b)
    p = float(binomtest(len(only_a), discordant, 0.5).pvalue) if discordant else None
    return {
        "only_a": len(only_a),
        "only_b": len(only_b),
        "both": both,
        "neither": fields - both - discordant,
        "mcnemar_p": p,
        "only_a_idx": only_a,
        "only_b_idx": only_b,
    }


STL_LIMIT = "max_stl_violation_rate"
"""The ``[acceptance]`` key that bounds the violation rate of every STL formula."""

_LIMIT_OF = {
    "max_collision_rate": "collision_rate_ci",
    "max_violation_rate": "violation_rate_ci",
    "max_goal_missed_rate": "goal_missed_ci",
    "max_failed_rate": "failed_ci",
}


ACCEPTED = "accepted"
"""The verdict of a campaign whose every gated bound held, with no failed or missing run."""
REJECTED = "rejected"
"""The verdict of a campaign with a failed or missing run or a bound over its limit."""
NO_GATE = "no acceptance gate set"
"""The verdict of a campaign with no failed or missing run and no ``[acceptance]`` bound to judge."""


def _stl_gate(c: str, v: dict, limit: float, reasons: list) -> bool:
    """Whether every STL formula's upper bound of configuration ``c`` is within ``limit`` (reasons added when not)."""
    within = True
    for name, s in v.get("stl", {}).items():
        ci = s["violation_rate_ci"]
        s["gate"] = ci is not None and ci[1] <= limit
        if ci is None:
            reasons.append(f"{c}: no completed run to bound the violation rate of stl.{name}")
        elif ci[1] > limit:
            reasons.append(f"{c}: stl.{name} violation rate upper bound {ci[1]:.4g} > max_stl_violation_rate = {limit:g}")
        within = within and s["gate"]
    return within


def campaign_verdicts(rows: list[dict], configs: list[str], planned: int, limits: dict[str, float], formulas=()) -> dict:
    """Verdicts of every configuration, the paired tables and the acceptance decision.

    ``formulas`` names the campaign's STL formulas (their counts, gate and
    paired rows).  ``verdict`` is ``"rejected"`` (``accepted`` False) when a run failed, a
    configuration lacks planned runs, or a 95 % upper bound named in ``limits``
    exceeds its limit; otherwise ``"accepted"`` (``accepted`` True) when
    ``limits`` names at least one bound, and ``"no acceptance gate set"``
    (``accepted`` None) when it names none: a campaign without a gate accepts
    nothing, whatever its rates.
    """
    by_config = {c: [r for r in rows if r["config"] == c] for c in configs}
    verdicts = {c: config_verdict(by_config[c], planned, formulas) for c in configs}
    paired = [(ca, cb, paired_table(by_config[ca], by_config[cb], formulas)) for ca, cb in itertools.combinations(configs, 2)]
    return _judged(verdicts, paired, planned, limits)


def _judged(verdicts: dict, paired: list, planned: int, limits: dict[str, float]) -> dict:
    """The campaign's verdict from its configurations' verdicts and ``(a, b, table)`` paired tables."""
    reasons = []
    for c, v in verdicts.items():
        if v["failed"]:
            reasons.append(f"{c}: {v['failed']} run(s) failed")
        if v["stored"] < planned:
            reasons.append(f"{c}: {planned - v['stored']} of {planned} runs missing")
        rate_limits = {key: limit for key, limit in limits.items() if key in _LIMIT_OF}
        for key, limit in rate_limits.items():
            ci = v[_LIMIT_OF[key]]
            if ci is None:
                reasons.append(f"{c}: no completed run to bound {key.removeprefix('max_')}")
            elif ci[1] > limit:
                reasons.append(f"{c}: {key.removeprefix('max_')} upper bound {ci[1]:.4g} > {key} = {limit:g}")
        v["gate"] = {key: (v[_LIMIT_OF[key]] is not None and v[_LIMIT_OF[key]][1] <= limit) for key, limit in rate_limits.items()}
        if STL_LIMIT in limits:
            v["gate"][STL_LIMIT] = _stl_gate(c, v, limits[STL_LIMIT], reasons)
    paired = [{"a": ca, "b": cb, **table} for ca, cb, table in paired if table["fields"]]
    if reasons:
        verdict, accepted = REJECTED, False
    elif limits:
        verdict, accepted = ACCEPTED, True
    else:
        verdict, accepted = NO_GATE, None
    return {"configs": verdicts, "paired": paired, "accepted": accepted, "verdict": verdict, "reasons": reasons}


# ---------------------------------------------------------------- from the store's columns
def columns_config_verdict(c: ConfigColumns, planned: int, formulas=()) -> dict:
    """:func:`config_verdict` of one configuration's :class:`~odin_cosim.verify.campaign.columns.ConfigColumns`
    (the same numbers as from its rows)."""
    ok = c.ok
    counts = {"collision": int(np.count_nonzero(ok & c.collision)), "violation": int(np.count_nonzero(ok & c.violation)),
              "goal_missed": int(np.count_nonzero(ok & c.goal_missed))}
    clearances = c.clearance[ok & ~np.isnan(c.clearance)]
    stl = {name: _columns_stl_verdict(c, name) for name in formulas}
    return _config_entry(planned, c.stored, int(np.count_nonzero(ok)), counts, clearances, stl)


def _columns_stl_verdict(c: ConfigColumns, name: str) -> dict:
    s = c.stl[name]
    judged = c.ok & s.judged
    k = int(np.count_nonzero(judged & ~s.holds))
    finite = judged & ~np.isnan(s.robustness)
    worst = None
    if finite.any():
        robustness, idx = s.robustness[finite], c.idx[finite]
        first = int(np.flatnonzero(robustness == robustness.min())[0])  # the least index of the least robustness
        worst = (float(robustness[first]), int(idx[first]))
    return _stl_entry(int(np.count_nonzero(judged)), k, worst)


def columns_paired_table(a: ConfigColumns, b: ConfigColumns, formulas=()) -> dict:
    """:func:`paired_table` of two configurations' columns (the same table as from their rows)."""
    at, bt = np.flatnonzero(a.ok), np.flatnonzero(b.ok)
    common, pa, pb = np.intersect1d(a.idx[at], b.idx[bt], assume_unique=True, return_indices=True)
    pa, pb = at[pa], bt[pb]
    keep = np.ones(common.size, dtype=bool)
    for name in formulas:
        keep &= a.stl[name].judged[pa] & b.stl[name].judged[pb]
    common, pa, pb = common[keep], pa[keep], pb[keep]
    flags = {"collision": (a.collision, b.collision), "violation": (a.violation, b.violation),
             "goal_missed": (a.goal_missed, b.goal_missed)}
    flags.update({f"stl.{name}": (~a.stl[name].holds, ~b.stl[name].holds) for name in formulas})
    out = {"fields": int(common.size), "outcomes": {}}
    for kind, (fa, fb) in flags.items():
        fa, fb = fa[pa], fb[pb]
        out["outcomes"][kind] = _paired_entry(int(common.size), common[fa & ~fb].tolist(), common[fb & ~fa].tolist(),
                                              int(np.count_nonzero(fa & fb)))
    return out


def columns_campaign_verdicts(columns: RunColumns, configs: list[str], planned: int, limits: dict[str, float],
                              formulas=()) -> dict:
    """:func:`campaign_verdicts` from the store's columns (:func:`~odin_cosim.verify.campaign.columns.read_columns`):
    the same document, without holding the rows."""
    of = {c: columns.configs.get(c) or ConfigColumns.empty(formulas) for c in configs}
    verdicts = {c: columns_config_verdict(of[c], planned, formulas) for c in configs}
    paired = [(ca, cb, columns_paired_table(of[ca], of[cb], formulas)) for ca, cb in itertools.combinations(configs, 2)]
    return _judged(verdicts, paired, planned, limits)
