"""Ecos (the PyPI package ``ecospy``) importable from pip alone: :func:`load_ecospy`.

ecospy's C++ library needs Intel TBB's ``libtbb.so.12`` and looks for it only where the
system keeps its libraries (Debian's ``libtbb12``); without it ``import ecospy`` raises
OSError.  The PyPI wheel ``tbb`` ships that library in the environment's ``lib/`` folder,
where the loader does not look: :func:`load_ecospy` loads it first, with its symbols global,
and then imports ecospy, which then finds it loaded.  The exported SSP and FMUs run in Ecos
this way (``docs/controller-fmu.md``).
"""

from __future__ import annotations

import ctypes
import importlib
import importlib.metadata
from pathlib import Path

__all__ = ["TBB_LIBRARY", "tbb_library", "load_ecospy"]

TBB_LIBRARY = "libtbb.so.12"
"""The file name of the TBB library that ecospy's library is linked against."""


def tbb_library() -> Path | None:
    """The ``libtbb.so.12`` of the installed PyPI wheel ``tbb``; None when the wheel is not installed."""
    try:
        files = importlib.metadata.files("tbb") or ()
    except importlib.metadata.PackageNotFoundError:
        return None
    for entry in files:
        if entry.name == TBB_LIBRARY:
            path = Path(entry.locate()).resolve()
            if path.is_file():
                return path
    return None


def load_ecospy():
    """The ``ecospy`` module, with the ``tbb`` wheel's ``libtbb.so.12`` loaded before it where that wheel is installed.

    Returns
    -------
    module
        ``ecospy`` (``ecospy.EcosSimulation``, ``ecospy.lib``, ... import as usual afterwards).

    Raises
    ------
    ImportError
        ecospy is not installed, or its library does not load; the message says what to install
        (``pip install tbb``, or Debian's ``libtbb12``).
    """
    library = tbb_library()
    if library is not None:
        ctypes.CDLL(str(library), mode=ctypes.RTLD_GLOBAL)
    try:
        return importlib.import_module("ecospy")
    except OSError as exc:
        raise ImportError(f"ecospy's library does not load ({exc}): install the PyPI wheel tbb "
                          "(pip install tbb, in odin-cosim's test extra) or Debian's libtbb12") from exc
