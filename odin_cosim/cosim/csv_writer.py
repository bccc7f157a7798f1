"""``trajectory.csv`` fast: pandas' CSV text of a frame, with the rows formatted in C.

``DataFrame.to_csv(index=False, float_format="%.10g")`` formats every number
in Python; for a long run (300,000 rows of 46 columns, a 3,000 s run) that is
about 30 s, more than half of the closed loop's time.  :func:`frame_to_csv`
gives the same text, byte for byte, from ``csv_format.c`` (the number
``printf`` formats with ``"%.10g"`` is the correctly rounded one Python's
``%`` formats), compiled once with the system C compiler
(:mod:`odin_cosim.compiler`) into the cache (``$ODIN_COSIM_CACHE/csv``, default
``~/.cache/odin-cosim/csv``).  A frame the C rows cannot write as pandas would
(a text that needs quoting, a column neither float nor text) and a machine
where the compiler fails are written by pandas itself.
"""

from __future__ import annotations

import ctypes
import functools
import logging
from pathlib import Path

import numpy as np
import pandas as pd

from odin_cosim.caches import helper_cache_root
from odin_cosim.compiler import CompilerError, cached_library

__all__ = ["FLOAT_FORMAT", "frame_to_csv", "pandas_csv"]

LOG = logging.getLogger(__name__)

FLOAT_FORMAT = "%.10g"
"""How each number of ``trajectory.csv`` is written (10 significant digits)."""

_SOURCE = Path(__file__).with_name("csv_format.c")
_FLAGS = ("-O2", "-fPIC", "-shared", "-std=c99")
_NEEDS_QUOTING = (",", '"', "\n", "\r")
_NUMBER_MAX = 32  # bytes the C code reserves for one number (ODIN_CSV_NUMBER_MAX)


def pandas_csv(frame: pd.DataFrame) -> str:
    """The CSV text of ``frame`` as pandas writes it (the contract :func:`frame_to_csv` keeps)."""
    return frame.to_csv(index=False, float_format=FLOAT_FORMAT)


def _cache_dir() -> Path:
    return helper_cache_root() / "csv"


def _build() -> ctypes.CDLL:
    library = cached_library(_SOURCE, _cache_dir(), "odin_csv", _FLAGS, what="building the CSV writer")
    lib = ctypes.CDLL(str(library))
    fn = lib.odin_csv_rows
    fn.argtypes = [ctypes.POINTER(ctypes.c_double), ctypes.c_long, ctypes.c_int, ctypes.POINTER(ctypes.c_int),
                   ctypes.POINTER(ctypes.c_char_p), ctypes.c_int, ctypes.c_char_p, ctypes.c_long]
    fn.restype = ctypes.c_long
    return lib


@functools.lru_cache(maxsize=None)
def _library() -> ctypes.CDLL | None:
    try:
        return _build()
    except (CompilerError, OSError) as exc:
        LOG.warning("the fast CSV writer is not available (%s); pandas writes trajectory.csv", exc)
        return None


def _columns(frame: pd.DataFrame) -> tuple[np.ndarray, np.ndarray, list[str]] | None:
    """(values, text-column flags, texts) for the C rows, or None when pandas must write the frame."""
    n_rows, n_cols = frame.shape
    values = np.empty((n_rows, n_cols))
    is_text = np.zeros(n_cols, dtype=np.intc)
    texts: list[str] = []
    for j, name in enumerate(frame.columns):
        column = frame[name]
        if pd.api.types.is_float_dtype(column.dtype):
            values[:, j] = column.to_numpy(dtype=float)
        elif pd.api.types.is_string_dtype(column.dtype) or column.dtype == object:
            codes, uniques = pd.factorize(column.to_numpy(dtype=object), use_na_sentinel=False)
            if not all(isinstance(c, str) and not any(q in c for q in _NEEDS_QUOTING) for c in uniques):
                return None
            values[:, j] = codes + len(texts)
            texts.extend(uniques.tolist())
            is_text[j] = 1
        else:
            return None
    return values, is_text, texts


def _header(frame: pd.DataFrame) -> str | None:
    names = [str(c) for c in frame.columns]
    if any(q in n for n in names for q in _NEEDS_QUOTING):
        return None
    return ",".join(names) + "\n"


def frame_to_csv(frame: pd.DataFrame) -> str:
    """``frame.to_csv(index=False, float_format="%.10g")``, the same text, with the rows formatted in C.

    Parameters
    ----------
    frame : pandas.DataFrame
        Float and text columns (another kind is written by pandas).

    Returns
    -------
    str
        The header line and one line per row.
    """
    lib = _library()
    header = _header(frame)
    columns = None if lib is None or header is None or frame.shape[1] == 0 else _columns(frame)
    if columns is None:
        return pandas_csv(frame)
    values, is_text, texts = columns
    values = np.ascontiguousarray(values)
    encoded = [t.encode("utf-8") for t in texts]
    text_array = (ctypes.c_char_p * max(len(encoded), 1))(*encoded)
    widest = max((len(t) for t in encoded), default=0)
    n_text = int(is_text.sum())
    row_bytes = (values.shape[1] - n_text) * (_NUMBER_MAX + 1) + n_text * (widest + 1) + 1
    capacity = values.shape[0] * row_bytes + 1
    out = np.empty(capacity, dtype=np.uint8)  # not zero-filled: only the written bytes are read
    written = lib.odin_csv_rows(values.ctypes.data_as(ctypes.POINTER(ctypes.c_double)), values.shape[0],
                                values.shape[1], is_text.ctypes.data_as(ctypes.POINTER(ctypes.c_int)),
                                text_array, len(encoded), out.ctypes.data_as(ctypes.c_char_p), capacity)
    if written < 0:  # cannot happen with the capacity above; pandas is the contract
        LOG.warning("the fast CSV writer returned %d; pandas writes trajectory.csv", written)
        return pandas_csv(frame)
    return header + out[:written].tobytes().decode("utf-8")
