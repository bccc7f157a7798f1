"""Fixtures of the library tests (the FMU fixture ``fmu_path`` is in the root conftest.py)."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(scope="session")
def ecospy():
    """The ecospy module (Ecos), loaded by :func:`odin_cosim.exchange.ecos.load_ecospy`, or a skip where it cannot load.

    ecospy's C++ library needs ``libtbb.so.12``, which the PyPI wheel ``tbb`` of the test
    extra ships and ``load_ecospy`` loads first: pip alone suffices.  On CI (``CI=true``)
    a failed load is a test failure.
    """
    from odin_cosim.exchange.ecos import load_ecospy

    try:
        return load_ecospy()
    except ImportError as exc:
        why = f"Ecos cannot load: {exc} (pip install -e '.[test]' installs ecospy and tbb)"
    if os.environ.get("CI") == "true":
        pytest.fail(why)
    pytest.skip(why)
