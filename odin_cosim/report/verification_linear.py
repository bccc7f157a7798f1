"""The linear-analysis section of the verification report, rendered generically.

Every top-level key of ``LinearAnalysis.to_dict()`` holding a list of dicts
becomes a table, a dict of scalars a record, a numeric 2-D list a matrix;
the analysis's figures are restyled with the report template.  Keys this
module does not know are shown too, so the section follows the analysis.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import plotly.graph_objects as go

from odin_cosim.report.formatting import (
    fmt_number as _fmt_number,
    fmt_value as _fmt_value,
    is_number as _is_number,
    label as _label,
    tone_of_bool as _tone_of_bool,
)
from odin_cosim.report.plots import REPORT_TEMPLATE

__all__ = ["Cell", "Table", "Fact", "LinearView", "linear_view", "check_linear"]

_FOLD_ROWS = 12
"""Linear-analysis tables with more rows start folded."""
_MAX_MATRIX = 24
"""Matrices larger than this in either dimension are not tabulated."""


@dataclass(frozen=True)
class Cell:
    """One table cell.

    Attributes
    ----------
    text : str
        Shown as text (escaped).
    tone : str
        ``"ok"``, ``"warn"``, ``"bad"`` or ``""``.
    kind : str
        ``"num"`` (right-aligned), ``"bool"``, ``"list"`` or ``"text"``;
        the cell's CSS class.
    """

    text: str
    tone: str = ""
    kind: str = "text"


@dataclass(frozen=True)
class Table:
    """One table of the linear-analysis section.

    Attributes
    ----------
    key : str
        Its key in ``to_dict()``.
    title : str
    columns : list of str
    rows : list of list of Cell
    folded : bool
        Start collapsed (long tables).
    """

    key: str
    title: str
    columns: list
    rows: list
    folded: bool = False


@dataclass(frozen=True)
class Fact:
    label: str
    value: str
    unit: str = ""
    key: str = ""
    tone: str = ""


def check_linear(linear) -> None:
    """Refuse anything but None or an object with ``to_dict()`` (a LinearAnalysis)."""
    if linear is not None and not callable(getattr(linear, "to_dict", None)):
        raise TypeError(f"linear must be None or a LinearAnalysis with to_dict(), got {type(linear).__name__}")


@dataclass
class LinearView:
    """What the linear-analysis section shows (see :func:`linear_view`).

    Attributes
    ----------
    scalars : list
        Top-level scalars (and lists of scalars) as label/value facts.
    tables : list of Table
        Top-level lists of dicts.
    records : list of (title, key, [(label, Cell), ...])
        Top-level dicts of scalars.
    matrices : list of (title, key, rows, shape)
        Numeric matrices of top-level dicts of matrices.
    figures : list of (label, subtitle, plotly Figure, key)
        ``figures()``, restyled; the figure's own title becomes the subtitle.
    omitted : list of (key, reason)
        Keys not tabulated (nested data, empty).
    errors : list of str
        Why part of the analysis could not be shown.
    passed : bool or None
        ``to_dict()["passed"]``, else whether every check passed.
    n_checks, n_passed : int
        Checks in ``to_dict()["checks"]`` and how many passed.
    """

    scalars: list[Fact] = field(default_factory=list)
    tables: list[Table] = field(default_factory=list)
    records: list[tuple] = field(default_factory=list)
    matrices: list[tuple] = field(default_factory=list)
    figures: list[tuple] = field(default_factory=list)
    omitted: list[tuple[str, str]] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    passed: bool | None = None
    n_checks: int = 0
    n_passed: int = 0


def _is_scalar(value) -> bool:
    return value is None or isinstance(value, (str, bool, np.bool_, numbers.Number))


def _cell(value) -> Cell:
    if isinstance(value, (bool, np.bool_)):
        return Cell("\u2713 yes" if value else "\u2717 no", _tone_of_bool(value), "bool")
    if _is_number(value):
        return Cell(_fmt_value(value), "", "num")
    if isinstance(value, (list, tuple, np.ndarray)):
        return Cell(_fmt_value(value), "", "list")
    return Cell(_fmt_value(value))


def _as_matrix(value) -> np.ndarray | None:
    if not isinstance(value, (list, tuple)) or not value or not all(isinstance(r, (list, tuple)) for r in value):
        return None
    widths = {len(r) for r in value}
    if len(widths) != 1 or 0 in widths:
        return None
    if not all(v is None or _is_number(v) for r in value for v in r):
        return None
    arr = np.array([[np.nan if v is None else float(v) for v in r] for r in value], dtype=float)
    if arr.shape[0] > _MAX_MATRIX or arr.shape[1] > _MAX_MATRIX:
        return None
    return arr


def _records_table(key: str, rows: list) -> Table:
    columns: list[str] = []
    for row in rows:
        for k in row:
            if k not in columns:
                columns.append(k)
    body = [[_cell(row.get(c)) for c in columns] for row in rows]
    return Table(str(key), _label(key), [_label(c) for c in columns], body, folded=len(rows) > _FOLD_ROWS)


def _mapping_from(view: LinearView, method, name: str) -> Mapping:
    """``method()``'s dict; an empty one (and the reason in ``view.errors``) when it fails or gives another type."""
    try:
        value = method()
    except (ValueError, TypeError, KeyError, AttributeError, ArithmeticError, ImportError) as exc:
        view.errors.append(f"{name}() failed: {type(exc).__name__}: {exc}")
        return {}
    if not isinstance(value, Mapping):
        view.errors.append(f"{name}() returned a {type(value).__name__}, not a dict")
        return {}
    return value


def linear_view(linear) -> LinearView:
    """Classify everything a linear analysis gives into what the page shows.

    Each top-level key of ``linear.to_dict()`` holding a list of dicts
    becomes a table, scalars a key/value list, a dict of scalars a small
    key/value table, a dict of numeric matrices folded matrix blocks; other
    nested data is only named (``figures()`` plots it).  Each figure of
    ``linear.figures()`` is restyled with the report template.

    Parameters
    ----------
    linear : LinearAnalysis or None

    Returns
    -------
    LinearView
    """
    check_linear(linear)
    view = LinearView()
    if linear is None:
        return view
    data = _mapping_from(view, linear.to_dict, "to_dict")
    for key, value in data.items():
        key = str(key)
        if _is_scalar(value):
            view.scalars.append(Fact(_label(key), _fmt_value(value), key=key,
                                      tone=_tone_of_bool(value) if isinstance(value, (bool, np.bool_)) else ""))
        elif isinstance(value, (list, tuple)) and value and all(isinstance(r, Mapping) for r in value):
            view.tables.append(_records_table(key, list(value)))
        elif isinstance(value, (list, tuple)) and not value:
            view.omitted.append((key, "empty"))
        elif isinstance(value, (list, tuple)) and all(_is_scalar(v) for v in value):
            view.scalars.append(Fact(_label(key), _fmt_value(value), key=key))
        elif isinstance(value, Mapping) and value and all(_is_scalar(v) for v in value.values()):
            view.records.append((_label(key), key, [(_label(k), _cell(v)) for k, v in value.items()]))
        elif isinstance(value, Mapping) and value and all(_as_matrix(v) is not None for v in value.values()):
            for k, v in value.items():
                arr = _as_matrix(v)
                view.matrices.append((f"{key} \u00b7 {k}", key, [[_fmt_number(x) for x in r] for r in arr], arr.shape))
        else:
            view.omitted.append((key, "nested data" if value else "empty"))
    checks = data.get("checks")
    if isinstance(checks, list) and checks and all(isinstance(c, Mapping) and "passed" in c for c in checks):
        view.n_checks = len(checks)
        view.n_passed = sum(bool(c["passed"]) for c in checks)
    passed = data.get("passed")
    if isinstance(passed, (bool, np.bool_)):
        view.passed = bool(passed)
    elif view.n_checks:
        view.passed = view.n_passed == view.n_checks
    figures_fn = getattr(linear, "figures", None)
    if callable(figures_fn):
        figs = _mapping_from(view, figures_fn, "figures")
        for name, fig in figs.items():
            if fig is None:
                continue
            try:
                copy = go.Figure(fig)
            except (ValueError, TypeError) as exc:
                view.errors.append(f"figure {name!s} is not a plotly figure: {exc}")
                continue
            title = copy.layout.title.text
            # the report's look: its template, the legend above the plot, the title in the card head
            copy.update_layout(
                template=REPORT_TEMPLATE,
                title_text=None,
                legend={"orientation": "h", "yanchor": "bottom", "y": 1.02, "xanchor": "left", "x": 0.0},
                margin={"t": 24},
            )
            if copy.layout.hovermode is None:
                copy.update_layout(hovermode="closest")
            view.figures.append((_label(name), str(title) if title else "", copy, str(name)))
    return view
