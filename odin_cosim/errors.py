"""Exception types of odin-cosim.

:class:`InputError` and its subclasses are the user's mistakes (a bad scenario
file, a bad option): the CLI prints their message and exits with code 2.
:class:`FMUError` is a fault reported by the FMU; :class:`SolverError` a
failed optimal-control solve; :class:`ControllerError` a fault of a user's
controller (the master records it and ends the run).
"""

from __future__ import annotations

import ast
import difflib
import math
import re

__all__ = ["OdinCosimError", "InputError", "ScenarioError", "FMUError", "SolverError", "ControllerError", "NO_VALUE",
           "did_you_mean", "with_article"]


class OdinCosimError(Exception):
    """Base class of every error this package raises on purpose."""


class InputError(OdinCosimError, ValueError):
    """Invalid user input; the CLI exits with code 2.

    Attributes
    ----------
    file : str or None
        The file (or option) the input came from, when one is known.
    field : str or None
        The offending field or option, when one is known.
    problem : str
        What is wrong (the whole message when nothing more is known).
    """

    file: str | None = None
    field: str | None = None

    @property
    def problem(self) -> str:
        return str(self)


NO_VALUE = object()
"""The ``value`` of a :class:`ScenarioError` that names no value."""


def _split_value(problem: str):
    """``("= -0.3 must be > 0")`` -> ``(-0.3, "must be > 0")``: the quoted value and the rest; ``(NO_VALUE, problem)``
    when ``problem`` does not start with ``= VALUE `` (a Python literal, or inf/nan)."""
    if not problem.startswith("= "):
        return NO_VALUE, problem
    body = problem[2:]
    specials = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}
    for end in [i for i, c in enumerate(body) if c == " "] + [len(body)]:
        head = body[:end]
        try:
            value = specials[head] if head in specials else ast.literal_eval(head)
        except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
            continue
        return value, body[end:].strip()
    return NO_VALUE, problem


class ScenarioError(InputError):
    """A scenario file or table is invalid.

    Parameters
    ----------
    source : str
        The file name (or ``<built-in NAME>``, ``<config>``).
    field : str
        The offending field, e.g. ``obstacles[2].radius``.
    problem : str
        What is wrong, e.g. ``must be > 0``; it may quote the value first
        (``= -0.3 must be > 0``), as the message does.
    value : object, optional
        The value at fault, quoted in the message before ``problem``.

    Attributes
    ----------
    value : object
        The value at fault (:data:`NO_VALUE` when none is named); ``problem``
        is then what is wrong without it (``"must be > 0"``).
    """

    def __init__(self, source: str, field: str, problem: str, *, value=NO_VALUE) -> None:
        if value is not NO_VALUE:
            problem = f"= {value!r} {problem}"
        self.source = source
        self.field = field
        self.value, self._problem = _split_value(problem)
        super().__init__(f"{source}: {field} {problem}" if field else f"{source}: {problem}")

    @property
    def file(self) -> str:
        """The file the error is in (the same as ``source``: a path, ``<built-in NAME>`` or ``<dict>``)."""
        return self.source

    @property
    def problem(self) -> str:
        """What is wrong, without the value the message quotes (see ``value``)."""
        return self._problem


class FMUError(OdinCosimError, RuntimeError):
    """The FMU returned an error status; the message carries the FMU's log."""


class SolverError(OdinCosimError, RuntimeError):
    """An optimal-control solve failed."""


class ControllerError(OdinCosimError, RuntimeError):
    """A user's controller failed: it raised, returned a wrong or non-finite command, or its FMU reported an error.

    The message names the controller, the time and what happened; the master
    records it as the run's ``controller_error`` fault.
    """


def _words(name: str) -> str:
    """A key's words in sorted order (``linear_damping_x`` -> ``damping_linear_x``)."""
    return "_".join(sorted(w for w in re.split(r"[_\W]+", str(name).lower()) if w))


def did_you_mean(key, known) -> str:
    """``"; did you mean 'damping_linear_x'?"`` for a misspelt ``key`` among ``known``, else "".

    The one place a suggestion for an unknown key is made: the closest known
    key by :func:`difflib.get_close_matches`, as written or with its words in
    any order (``linear_damping_x`` for ``damping_linear_x``).
    """
    known = [str(k) for k in known]
    close = difflib.get_close_matches(str(key), known, n=1)
    if not close:
        by_words = {_words(k): k for k in known}
        match = difflib.get_close_matches(_words(key), list(by_words), n=1)
        close = [by_words[match[0]]] if match else []
    return f"; did you mean {close[0]!r}?" if close else ""


def with_article(noun: str) -> str:
    """``noun`` after "a" or "an": ``"an int"``, ``"an object"``, ``"a float"``, ``"a unicode"``.

    "an" before a, e, i and o; "a" otherwise (type names starting with u are
    mostly read "you": ``a UserDict``).
    """
    text = str(noun)
    return f"{'an' if text[:1].lower() in ('a', 'e', 'i', 'o') else 'a'} {text}"
