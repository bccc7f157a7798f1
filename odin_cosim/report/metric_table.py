"""The run report's metrics table: every ``metrics.json`` value as a labelled, formatted, coloured row.

Labels, units and formats come from the metric definitions
(:mod:`odin_cosim.cosim.metric_definitions`); a key defined nowhere gets them
from its name.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from odin_cosim.cosim.metric_definitions import CONTRACT_KEYS, KPI_KEYS, METRICS, describe

__all__ = ["METRIC_FORMATS", "MetricRow", "is_missing", "format_metric", "metric_rows", "key_figures"]

METRIC_FORMATS: dict[str, tuple[str, str, str]] = {m.key: (m.label, m.unit, m.fmt) for m in METRICS.values() if m.fmt}
"""Label, unit and format of the metrics with a format of their own (from the metric definitions)."""


@dataclass(frozen=True)
class MetricRow:
    """One formatted row of the metrics table.

    Attributes
    ----------
    key : str
        The metrics.json key.
    label : str
        Human-readable name.
    value : str
        Formatted value ("—" when missing or not finite).
    unit : str
        Unit, "" when dimensionless.
    tone : str
        "ok", "warn", "bad" or "" (colours the value).
    """

    key: str
    label: str
    value: str
    unit: str
    tone: str = ""


def is_missing(value) -> bool:
    """True for None and NaN (a value the run did not measure)."""
    if value is None:
        return True
    if isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)):
        return math.isnan(float(value))
    return False


def format_metric(key: str, value) -> tuple[str, str, str]:
    """Label, formatted value and unit of one metric.

    Parameters
    ----------
    key : str
        The metric's key, e.g. ``"min_clearance_m"``.
    value : object
        Its value: bool, number, None, or anything printable.

    Returns
    -------
    label, value, unit : str
    """
    definition = describe(key)
    label, unit, fmt = definition.label, definition.unit, definition.fmt
    if is_missing(value):
        return label, "\u2014", unit
    if isinstance(value, (bool, np.bool_)):
        return label, "yes" if value else "no", unit
    if isinstance(value, numbers.Integral):
        return label, f"{int(value):,}", unit
    if isinstance(value, numbers.Real):
        v = float(value)
        if math.isinf(v):
            return label, "\u221e" if v > 0 else "\u2212\u221e", unit
        if fmt == "d" and v.is_integer():
            return label, f"{int(v):,}", unit
        text = format(v, fmt if fmt and fmt not in ("d", "bool") else ".4g")
        return label, text.replace("-", "\u2212"), unit
    if isinstance(value, (list, tuple)) and any(isinstance(v, Mapping) for v in value):  # records: counted
        return label, f"{len(value)} (see metrics.json)", unit
    if isinstance(value, (list, tuple)):
        return label, ", ".join(str(v) for v in value), unit
    if isinstance(value, Mapping):
        return label, ", ".join(f"{k} {v}" for k, v in value.items()), unit
    return label, str(value), unit


def _metric_tone(key: str, value, d_safe: float | None) -> str:
    if is_missing(value):
        return ""
    try:
        if key == "collisions":
            return "bad" if value > 0 else "ok"
        if key in ("safety_violations", "solver_failures"):
            return "warn" if value > 0 else "ok"
        if key == "goal_reached":
            return "ok" if value else "warn"
        if key == "saturated_steps":
            return "warn" if value > 0 else "ok"
        if key == "min_clearance_m":
            if value < 0:
                return "bad"
            if d_safe is not None and value < d_safe:
                return "warn"
            return "ok"
    except TypeError:
        return ""
    return ""


def metric_rows(metrics: Mapping, *, d_safe: float | None = None) -> list[MetricRow]:
    """Every metric as a formatted table row, the contract keys first (the STL formulas have a section of their own).

    Parameters
    ----------
    metrics : mapping
        ``result.metrics``.
    d_safe : float, optional
        Safety distance, to colour ``min_clearance_m``.

    Returns
    -------
    list of MetricRow
    """
    order = [k for k in CONTRACT_KEYS if k in metrics] + [k for k in metrics if k not in CONTRACT_KEYS and k != "stl"]
    rows = []
    for key in order:
        label, value, unit = format_metric(key, metrics[key])
        rows.append(MetricRow(str(key), label, value, unit, _metric_tone(key, metrics[key], d_safe)))
    return rows


def key_figures(rows: list[MetricRow]) -> list[MetricRow]:
    """The rows of the report's key figures (:data:`~odin_cosim.cosim.metric_definitions.KPI_KEYS`), with their short names."""
    by_key = {r.key: r for r in rows}
    out = []
    for key in KPI_KEYS:
        if key in by_key:
            r = by_key[key]
            unit = "" if r.unit == "steps" else r.unit
            out.append(MetricRow(r.key, METRICS[key].kpi_label, r.value, unit, r.tone))
    return out
