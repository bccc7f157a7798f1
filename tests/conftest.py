"""Fixtures of the library tests (the FMU fixture ``fmu_path`` is in the root conftest.py)."""

from __future__ import annotations

import importlib
import os

import pytest


@pytest.fixture(scope="session")
def ecospy():
    """The ecospy module (Ecos), or a skip where it cannot load.

    ecospy loads its C++ library when imported, and that needs Debian's
    libtbb12: without it the import raises OSError, which
    ``pytest.importorskip`` does not catch.  On CI (``CI=true``, where
    ``.ci/run`` installs libtbb12) a failed load is a test failure.
    """
    try:
        return importlib.import_module("ecospy")
    except ImportError as exc:
        why = f"ecospy is not installed: {exc}"
    except OSError as exc:
        why = f"ecospy's library does not load (install Debian's libtbb12): {exc}"
    if os.environ.get("CI") == "true":
        pytest.fail(f"{why} (on CI, .ci/run installs libtbb12)")
    pytest.skip(why)
