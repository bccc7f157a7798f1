"""Cut CasADi's generated C into translation units that are compiled once, in parallel, and shared.

GCC's time on the fast solver's generated code is spent on a few long
straight-line functions (the dynamics core of one interval with its
Jacobian: about 20,000 statements, 6-11 s at ``-O2``; the hoisted parameter
terms, the residual-only core, the cost and its gradient, the stage blocks:
1,000-2,500 each).  Most of them do not depend on the problem's shape: the
dynamics cores depend on the model and the step only, the cost on the
horizon and the weights, not on the number of obstacles.

:func:`split_source` moves every straight-line function of CasADi's scalar
form (``aNNNN=...;`` statements, reads of ``arg``, writes of ``res``, calls
of CasADi's scalar helpers and ``<math.h>`` only) into a translation unit of
its own, whose function is named by the SHA-256 of the unit's text.  The
original function keeps its name and signature and calls it.  The
statements are the same text, compiled with the same flags, so the results
are the same doubles.  The cache (:mod:`odin_cosim.control.codegen_cache`)
compiles each unit to an object file stored under its content address, in
parallel with the rest of the text, and links them: a new problem shape
compiles only the units it does not share with one built before.

A function in any other form (loops, calls, constant arrays) stays where it
is, in the first unit, with everything else of the text.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass

__all__ = ["MIN_STATEMENTS", "ObjectUnit", "split_source"]

MIN_STATEMENTS = 200
"""Straight-line functions with fewer statements stay in the first unit (not worth an object of their own:
the library's key tag, the clearance rows of a few obstacles)."""


@dataclass(frozen=True)
class ObjectUnit:
    """A translation unit with one function, named by its content."""

    symbol: str
    """The name of its function (``odin_fn_`` and 24 hex digits of the SHA-256 of the text)."""
    text: str
    """The C text."""


_HEADER = re.compile(
    r"^static int (casadi_f\d+)\(const casadi_real\*\* arg, casadi_real\*\* res, casadi_int\* iw, "
    r"casadi_real\* w, int mem\) \{$"
)
_DECLARATION = re.compile(r"  casadi_real a\d+(?:, a\d+)*;")
_STATEMENT = re.compile(
    r"  (?:a\d+=(?:[\w .+\-*/(),<>=!?:&|]|arg\[\d+\]\? arg\[\d+\]\[\d+\] : 0)*"
    r"|if \(res\[\d+\]!=0\) res\[\d+\]\[\d+\]=a\d+);"
)
_BODY = re.compile(f"(?:{_STATEMENT.pattern}\n)*{_STATEMENT.pattern}")
_CALLED = re.compile(r"([A-Za-z_]\w*)\(")  # leftmost matches are whole identifiers (a word boundary: 3x slower)
_HELPER = re.compile(r"^(casadi_real|void|casadi_int) (casadi_\w+)\(")
_MATH = frozenset({
    "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "asinh", "acosh", "atanh",
    "exp", "log", "log10", "log1p", "expm1", "sqrt", "pow", "fabs", "fmin", "fmax", "floor", "ceil", "fmod",
    "erf", "hypot", "copysign", "remainder",
})


@dataclass
class _Straight:
    """One straight-line function of the text: where it is, its length and the helpers it calls."""

    name: str
    start: int  # line index of the header
    stop: int  # line index after the closing brace
    statements: int
    helpers: set[str]


def _straight(lines: list[str], start: int) -> _Straight | None:
    """The function whose header is ``lines[start]``, if it is straight-line code of the scalar form.

    Its body: declarations of scalars ``aNNNN``, then statements that assign
    one of them from the others, from constants, from an input entry
    (``arg[i]? arg[i][j] : 0``) through arithmetic, comparisons and calls of
    ``<math.h>`` or CasADi's scalar helpers, or that write one to an output
    entry, then ``return 0;``.
    """
    match = _HEADER.match(lines[start])
    if match is None:
        return None
    i = start + 1
    while i < len(lines) and _DECLARATION.fullmatch(lines[i]):
        i += 1
    first = i
    try:
        i = lines.index("  return 0;", first)
    except ValueError:
        return None
    if i + 1 >= len(lines) or lines[i + 1] != "}":
        return None
    body = "\n".join(lines[first:i])
    if i > first and not _BODY.fullmatch(body):
        return None
    helpers = set()
    for called in set(_CALLED.findall(body)):
        if called.startswith("casadi_"):
            helpers.add(called)
        elif called not in _MATH:
            return None
    return _Straight(match.group(1), start, i + 2, i - first, helpers)


def _helper_definitions(lines: list[str]) -> dict[str, str]:
    """CasADi's helper functions defined at the top level of the text (``casadi_sq`` ...), by name.

    A definition starts with its return type at the start of a line and ends
    on that line (``{ ... }``) or at the next line that is a lone ``}``.
    """
    found, i = {}, 0
    while i < len(lines):
        match = _HELPER.match(lines[i])
        if match is None or "{" not in lines[i]:
            i += 1
            continue
        j = i
        if not lines[i].rstrip().endswith("}"):
            j = i + 1
            while j < len(lines) and lines[j] != "}":
                j += 1
        found[match.group(2)] = "\n".join(lines[i : j + 1])
        i = j + 1
    return found



_VISIBILITY = (
    "#if defined(__GNUC__)\n#define ODIN_UNIT __attribute__((visibility(\"hidden\")))\n#else\n#define ODIN_UNIT\n#endif"
)
_SIGNATURE = "(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem)"
_NAME = "ODIN_UNIT_FUNCTION"


def _unit_text(lines: list[str], fn: _Straight, helpers: dict[str, str]) -> str:
    head = ["/* a straight-line function of CasADi's generated code (odin_cosim.control.codegen_split) */",
            "#include <math.h>", "#ifndef casadi_real", "#define casadi_real double", "#endif",
            "#ifndef casadi_int", "#define casadi_int long long int", "#endif", _VISIBILITY]
    head += ["static " + helpers[h] for h in sorted(fn.helpers)]
    body = lines[fn.start + 1 : fn.stop]
    return "\n".join([*head, f"ODIN_UNIT int {_NAME}{_SIGNATURE} {{", *body]) + "\n"


def split_source(source: str) -> tuple[str, list[ObjectUnit]]:
    """``source`` as its first unit and the units of its straight-line functions.

    Parameters
    ----------
    source : str
        C text from :class:`casadi.CodeGenerator` (plus any hand-written C).

    Returns
    -------
    first : str
        ``source`` with the body of every moved function replaced by a call
        of its unit's function (the same text when nothing is moved).
    units : list of ObjectUnit
        One per moved function, in the order of the text (equal functions
        share one unit).  Linked with the first, they define the same
        functions with the same results as ``source``.
    """
    lines = source.split("\n")
    functions = []
    i = 0
    while i < len(lines):
        fn = _straight(lines, i) if lines[i].startswith("static int casadi_f") else None
        if fn is not None and fn.statements >= MIN_STATEMENTS:
            functions.append(fn)
            i = fn.stop
        else:
            i += 1
    if not functions:
        return source, []
    helpers = _helper_definitions(lines[: functions[0].start])
    units: dict[str, ObjectUnit] = {}
    replaced: dict[int, tuple[int, str]] = {}
    for fn in functions:
        if not fn.helpers <= set(helpers):
            continue
        text = _unit_text(lines, fn, helpers)
        symbol = "odin_fn_" + hashlib.sha256(text.encode()).hexdigest()[:24]
        units.setdefault(symbol, ObjectUnit(symbol, text.replace(_NAME, symbol)))
        call = [f"ODIN_UNIT int {symbol}{_SIGNATURE};", lines[fn.start],
                f"  return {symbol}(arg, res, iw, w, mem);", "}"]
        replaced[fn.start] = (fn.stop, "\n".join(call))
    if not replaced:
        return source, []
    first, i = [], 0
    while i < len(lines):
        if i in replaced:
            if i == min(replaced):
                first.append(_VISIBILITY)
            stop, text = replaced[i]
            first.append(text)
            i = stop
        else:
            first.append(lines[i])
            i += 1
    return "\n".join(first), list(units.values())
