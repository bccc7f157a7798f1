"""Page machinery shared by the HTML reports: templates, embedded figures, plotly.js.

Every report is one self-contained HTML file that works offline: the CSS is
inlined from ``templates/report.css``, plotly.js is embedded once per page in
``templates/base.html``, and each figure is a ``<div>`` plus a
``<script type="application/json">`` block (see :class:`Figure`) that a short
loader script hands to ``Plotly.newPlot``.  Templates are rendered by jinja2
with autoescaping on, so every user-given string is HTML-escaped.

A new report is a template that extends ``base.html`` (blocks ``title``,
``kind``, ``heading``, ``status``, ``nav`` and ``content``) rendered with
:func:`render_page`.
"""

from __future__ import annotations

import base64
import datetime as _dt
import functools
import gzip
import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

import jinja2
import plotly.graph_objects as go
from markupsafe import Markup

from odin_cosim.provenance import VERSION
from odin_cosim.caches import helper_cache_root
from odin_cosim.files import atomic_write_text
from odin_cosim.report.plots import figure_json

__all__ = ["Figure", "MetaItem", "environment", "plotly_js", "plotly_js_packed", "render_page", "format_timestamp"]

_ID_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_-]*$")


@dataclass(frozen=True)
class MetaItem:
    """One label/value pair of a page's metadata block."""

    label: str
    """What the value is, e.g. ``"Scenario"``."""
    value: str
    """The value, shown as text (escaped)."""


@dataclass(frozen=True)
class Figure:
    """A figure ready for a page: a DOM id, its height and its embedded JSON.

    Attributes
    ----------
    id : str
        DOM id of the figure's ``<div>`` (letters, digits, ``-``, ``_``).
    json : markupsafe.Markup
        Output of :func:`odin_cosim.report.plots.figure_json`, marked safe
        because it contains no ``<``, ``>`` or ``&``.
    height : int
        Height of the placeholder ``<div>`` in pixels, so the page does not
        jump while plotly.js renders.
    deferred : bool
        Drawn only when the ``<details>`` element holding it is first opened
        (a 3D view that costs a WebGL context), not when the page loads.
    """

    id: str
    json: Markup
    height: int
    deferred: bool = False

    @classmethod
    def from_plotly(cls, fig_id: str, fig: go.Figure, config: dict | None = None, *, deferred: bool = False) -> Figure:
        """Serialise a plotly figure for embedding.

        Parameters
        ----------
        fig_id : str
            DOM id (letters, digits, ``-``, ``_``; starts with a letter).
        fig : plotly.graph_objects.Figure
        config : dict, optional
            plotly.js config over the defaults.
        deferred : bool, optional
            Draw it only when its ``<details>`` is opened (see the attribute).

        Returns
        -------
        Figure
        """
        if not isinstance(fig_id, str) or not _ID_RE.match(fig_id):
            raise ValueError(f"figure id must match {_ID_RE.pattern}, got {fig_id!r}")
        text = figure_json(fig, config)
        if "<" in text or ">" in text or "&" in text:  # figure_json escapes them; keep it that way
            raise RuntimeError("figure JSON is not safe to embed in a script block")
        height = fig.layout.height or 450
        return cls(id=fig_id, json=Markup(text), height=int(height), deferred=bool(deferred))


@functools.lru_cache(maxsize=1)
def environment() -> jinja2.Environment:
    """The jinja2 environment of the report templates (autoescape on for every template).

    Returns
    -------
    jinja2.Environment
    """
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("odin_cosim.report", "templates"),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )
    return env


@functools.lru_cache(maxsize=1)
def plotly_js() -> Markup:
    """The plotly.js bundle that ships with the installed plotly, for an inline ``<script>``.

    Returns
    -------
    markupsafe.Markup
        The minified source; any ``</script`` in it is written ``<\\/script``
        (the same JavaScript) so it cannot end the inline block.
    """
    from plotly.offline import get_plotlyjs

    source = get_plotlyjs()
    source = re.sub(r"</(script)", r"<\\/\1", source, flags=re.IGNORECASE)
    return Markup(source)


def _cache_dir() -> Path:
    return helper_cache_root() / "plotly"


@functools.lru_cache(maxsize=1)
def plotly_js_packed() -> str:
    """plotly.js gzip-compressed and base64-encoded, for a page that unpacks it itself.

    2.0 MB instead of 4.8 MB.  Compressing takes most of a second, so the
    result is kept in ``$ODIN_COSIM_CACHE/plotly`` (default
    ``~/.cache/odin-cosim/plotly``) by the hash of the bundle; an unwritable
    cache only costs the time.

    Returns
    -------
    str
        Base64 text (no ``<``, ``>`` or ``&``: safe in a script block).
    """
    from plotly.offline import get_plotlyjs

    source = get_plotlyjs().encode("utf-8")
    key = hashlib.sha256(source).hexdigest()[:20]
    path = _cache_dir() / f"plotly-{key}.gz.b64"
    try:
        text = path.read_text(encoding="ascii")
        if gzip.decompress(base64.b64decode(text, validate=True)) == source:
            return text
    except (OSError, ValueError, EOFError, gzip.BadGzipFile):
        pass
    text = base64.b64encode(gzip.compress(source, compresslevel=9, mtime=0)).decode("ascii")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(path, text, encoding="ascii")
    except OSError:
        pass
    return text


def format_timestamp(when: _dt.datetime) -> str:
    """A timestamp as ``YYYY-MM-DD HH:MM:SS±HH:MM`` (local time when naive).

    Parameters
    ----------
    when : datetime.datetime

    Returns
    -------
    str
    """
    if not isinstance(when, _dt.datetime):
        raise TypeError(f"expected a datetime, got {type(when).__name__}")
    if when.tzinfo is None:
        when = when.astimezone()
    return when.isoformat(sep=" ", timespec="seconds")


def render_page(template_name: str, *, meta: list[MetaItem], generated_at: _dt.datetime | None = None, **context) -> str:
    """Render a page template that extends ``base.html``.

    Parameters
    ----------
    template_name : str
        File name under ``odin_cosim/report/templates``.
    meta : list of MetaItem
        The header's metadata block.
    generated_at : datetime.datetime, optional
        When the page was made (default: now).
    **context
        Further template variables.  ``figures`` (list of :class:`Figure`)
        lists the page's figures: plotly.js is embedded only when it is not
        empty.  ``nav`` (list of ``(anchor, label)``) is the section bar.
        plotly.js is embedded gzip-compressed (see :func:`plotly_js_packed`;
        every report alike, about half the size); the page unpacks it with the
        browser's ``DecompressionStream`` before it draws the figures.
        ``pack_plotly=False`` embeds it as plain text instead.

    Returns
    -------
    str
        The complete HTML document.
    """
    when = generated_at if generated_at is not None else _dt.datetime.now().astimezone()
    template = environment().get_template(template_name)
    context.setdefault("figures", [])
    context.setdefault("nav", [])
    packed = bool(context.pop("pack_plotly", True)) and bool(context["figures"])
    return template.render(
        meta=meta,
        version=VERSION,
        generated=format_timestamp(when),
        plotly_js=plotly_js() if context["figures"] and not packed else Markup(""),
        plotly_packed=Markup(plotly_js_packed()) if packed else Markup(""),
        **context,
    )
