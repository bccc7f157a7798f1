"""The documentation site builds in strict mode (no broken link, no docstring mkdocstrings cannot read), with the API pages."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow  # mkdocs reads every module's docstrings: 10-30 s
def test_the_site_builds_strictly_with_the_api_reference(tmp_path):
    pytest.importorskip("mkdocstrings", reason="the docs extra is not installed: pip install -e '.[docs]'")
    site = tmp_path / "site"
    proc = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--config-file", str(ROOT / "mkdocs.yml"),
                           "--site-dir", str(site)], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert (site / "index.html").is_file() and (site / "campaigns" / "index.html").is_file()
    reference = {page: (site / "api" / page / "index.html").read_text(encoding="utf-8")
                 for page in ("scenario", "cosim", "exchange", "verify")}
    assert "load_scenario" in reference["scenario"] and "CheckNotRegistered" in reference["scenario"]
    assert "run_scenario" in reference["cosim"] and "RunResult" in reference["cosim"]
    assert "load_ecospy" in reference["exchange"] and "write_closed_loop" in reference["exchange"]
    assert "run_campaign" in reference["verify"]
