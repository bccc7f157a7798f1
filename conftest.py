"""Fixtures shared by both test suites (tests/ and verification/)."""

from __future__ import annotations

from pathlib import Path

import pytest

from odin_cosim.fmu.build import ensure_fmu


@pytest.fixture(scope="session")
def fmu_path() -> Path:
    """The ODIN FMU at the default path, built first if stale."""
    return ensure_fmu()
