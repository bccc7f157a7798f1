"""What a report needs to be reproduced: the git revision and the package versions."""

from __future__ import annotations

import importlib.metadata
import os
import platform
import re
import subprocess
from collections.abc import Sequence
from pathlib import Path

__all__ = ["VERSION", "VERSION_PACKAGES", "git_revision", "package_versions"]

VERSION = "0.1.0"
"""The version of odin-cosim (``odin_cosim.__version__``; the same as ``pyproject.toml``'s)."""

VERSION_PACKAGES = ("casadi", "fmpy", "hypothesis", "control", "numpy", "scipy", "pandas", "plotly", "jinja2")
"""Distributions whose versions the metadata section lists (after odin-cosim and Python)."""


def git_revision(repo: str | os.PathLike | None = None) -> str:
    """Short git revision of the source tree, or ``"unknown"``.

    Parameters
    ----------
    repo : str or os.PathLike, optional
        Folder to run ``git rev-parse --short HEAD`` in (default: the folder
        holding the ``odin_cosim`` package).

    Returns
    -------
    str
        The abbreviated commit hash; ``"unknown"`` when git is not
        installed, the folder is not a git checkout or git fails.
    """
    folder = Path(repo) if repo is not None else Path(__file__).resolve().parents[1]
    try:
        proc = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=folder,
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    rev = proc.stdout.strip()
    if proc.returncode != 0 or not re.fullmatch(r"[0-9a-fA-F]{4,40}", rev):
        return "unknown"
    return rev


def package_versions(packages: Sequence[str] = VERSION_PACKAGES) -> list[tuple[str, str]]:
    """Versions of odin-cosim, Python and ``packages`` (via :mod:`importlib.metadata`).

    Parameters
    ----------
    packages : sequence of str, optional
        Distribution names.

    Returns
    -------
    list of (str, str)
        ``(name, version)``; ``"not installed"`` for a missing distribution.
    """
    rows = [("odin-cosim", VERSION), ("Python", f"{platform.python_version()} ({platform.python_implementation()})")]
    for name in packages:
        try:
            rows.append((str(name), importlib.metadata.version(name)))
        except importlib.metadata.PackageNotFoundError:
            rows.append((str(name), "not installed"))
    return rows
