"""HTML reports of odin-cosim.

Modules
-------
plots
    Plotting helpers every report shares: layout template, downsampling,
    obstacle sphere meshes, the 3D scene, script-safe figure JSON.
html
    Page machinery: the jinja2 environment (autoescape on), plotly.js
    embedded once per page, :class:`~odin_cosim.report.html.Figure` blocks.
run_report
    ``report.html`` of one closed-loop run: the page, with
    ``metric_table`` (the metrics as rows and key figures) and
    ``run_figures`` (its plots).

Templates live in ``templates/``: ``base.html`` (page chrome: CSS, header,
metadata block, figure loader) that every page extends, ``macros.html``,
``report.css`` and one template per page.
"""

__all__ = ["plots", "html", "run_report"]
