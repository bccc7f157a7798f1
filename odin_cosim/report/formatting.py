"""Value formatting shared by the report pages: numbers, lists, config values, durations, labels."""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Mapping

import numpy as np

__all__ = [
    "is_number",
    "fmt_number",
    "fmt_value",
    "fmt_config",
    "fmt_duration",
    "label",
    "tone_of_bool",
    "file_stem",
    "MAX_LIST_ITEMS",
]

MAX_LIST_ITEMS = 12
"""Items of a list shown in one table cell."""


def is_number(value) -> bool:
    """True for a real number that is not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def fmt_number(value, fmt: str = ".4g") -> str:
    """A number as text: 4 significant digits, a true minus sign, dashes for NaN, the infinity sign."""
    v = float(value)
    if math.isnan(v):
        return "\u2014"
    if math.isinf(v):
        return "\u221e" if v > 0 else "\u2212\u221e"
    if isinstance(value, numbers.Integral):
        return f"{int(value):,}".replace("-", "\u2212")
    return format(v, fmt).replace("-", "\u2212")


def fmt_value(value) -> str:
    """Any table value as short text (numbers with 4 significant digits, lists compacted)."""
    if value is None:
        return "\u2014"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if is_number(value):
        return fmt_number(value)
    if isinstance(value, (list, tuple, np.ndarray)):
        items = list(value)
        scale = max([abs(float(v)) for v in items if is_number(v) and math.isfinite(float(v))] + [1.0])
        # round-off next to the list's other entries (1e-16 thrust at a trim point) reads as 0
        items = [0 if is_number(v) and abs(float(v)) < 1e-12 * scale else v for v in items]
        shown = ", ".join(fmt_value(v) for v in items[:MAX_LIST_ITEMS])
        more = f", \u2026 ({len(items)} items)" if len(items) > MAX_LIST_ITEMS else ""
        return f"[{shown}{more}]"
    if isinstance(value, Mapping):
        return ", ".join(f"{k}: {fmt_value(v)}" for k, v in value.items())
    return str(value)


def fmt_config(value) -> str:
    """A controller-config value as written in TOML (strings as themselves)."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if value is None:
        return "\u2014"
    if is_number(value):
        return f"{value:g}" if isinstance(value, float) else str(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(fmt_config(v) for v in value) + "]"
    return str(value)


def fmt_duration(seconds) -> str:
    """A duration as ``12.3 s``, ``4 min 05 s`` or ``2 h 03 min``."""
    try:
        s = float(seconds)
    except (TypeError, ValueError):
        return "\u2014"
    if not math.isfinite(s):
        return "\u2014"
    if s < 120:
        return f"{s:.1f} s"
    minutes, rest = divmod(int(round(s)), 60)
    if minutes < 120:
        return f"{minutes} min {rest:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


def label(key) -> str:
    """A key as a label: ``min_clearance_m`` -> ``Min clearance m``."""
    text = str(key).replace("_", " ").strip()
    return text[:1].upper() + text[1:] if text else str(key)


def tone_of_bool(value) -> str:
    """``"ok"`` for a true value, ``"bad"`` for a false one."""
    return "ok" if value else "bad"


def file_stem(name: str, default: str = "property") -> str:
    """``name`` as a safe file-name stem (letters, digits, ``-`` and ``_``); ``default`` when none is left."""
    return re.sub(r"[^A-Za-z0-9_-]+", "_", str(name)).strip("_") or default

