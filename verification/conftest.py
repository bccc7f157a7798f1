"""Shared fixtures of the verification suites."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def fmu_ready():
    """Build the plant FMU once (the suites run closed loops through it)."""
    from odin_cosim.fmu.build import ensure_fmu

    return ensure_fmu()
