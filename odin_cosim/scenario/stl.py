"""STL requirements as data: the signals a formula may read, and the check of a formula's text.

A ``[requirements.stl]`` table maps names to formulas in RTAMT's discrete-time
STL syntax (``always (clearance >= 0.2)``, ``eventually[0:60] (always
(goal_distance <= 0.3))``), over the run's signals :data:`STL_SIGNALS`.  Time
bounds are in seconds and must be whole multiples of the communication step:
a formula is evaluated on every communication step of the trajectory, the
rows of ``trajectory.csv`` (:mod:`odin_cosim.cosim.stl`).

This module checks a formula completely when the requirements are loaded,
before any work: its syntax and its signals (RTAMT's own parser,
``StlDiscreteTimeSpecification``, each signal it reads declared ``float``),
then a walk of RTAMT's syntax tree (:func:`check_tree`): the formula is a
condition (a comparison or a temporal/Boolean operator over comparisons, not
a bare value such as ``clearance``), every time window ``[a:b]`` has
``0 <= a <= b``, and no arithmetic on numbers alone fails (``clearance / 0``,
``sqrt(-1)``); then its time bounds against a sampling period
(:func:`check_period`) and, where the run's duration is known, that no
window starts after the end of the run (:func:`check_duration`).  A division
by a signal that is 0 at some step cannot be seen before the run: it is
defined, the formula does not hold on that run (robustness -inf, with a
note; :mod:`odin_cosim.cosim.stl`).  A problem raises
:class:`StlFormulaError` (an :class:`~odin_cosim.errors.InputError`) with a
sentence naming it; the requirements turn it into a
:class:`~odin_cosim.scenario.requirements.RequirementsError` naming the
formula (exit code 2 from the CLI).  RTAMT is imported only when a formula
is checked.  See ``docs/stl.md``.

Example
-------
>>> signals_of("always (clearance >= 0.2)")  # doctest: +SKIP
('clearance',)
"""

from __future__ import annotations

import contextlib
import functools
import logging
import math
import re
import warnings
from dataclasses import dataclass
from fractions import Fraction

from odin_cosim.errors import InputError

__all__ = [
    "StlSignal",
    "STL_SIGNALS",
    "DEFAULT_PERIOD_S",
    "StlFormulaError",
    "normalized",
    "signals_of",
    "compiled",
    "check_tree",
    "check_period",
    "check_duration",
]


@dataclass(frozen=True)
class StlSignal:
    """One signal a formula may read."""

    unit: str
    """Its unit ("" dimensionless)."""
    meaning: str
    """What it is at each communication step."""


STL_SIGNALS: dict[str, StlSignal] = {
    "t": StlSignal("s", "time since the start of the run"),
    "clearance": StlSignal("m", "clearance of the whole vehicle (hull sphere and its eight thruster pods, attitude "
                                "applied) to the nearest obstacle surface; +inf in a field without obstacles"),
    "hull_clearance": StlSignal("m", "clearance of the hull sphere alone to the nearest obstacle surface; +inf "
                                     "without obstacles"),
    "goal_distance": StlSignal("m", "distance of the vehicle centre from the goal (the path's last waypoint)"),
    "tracking_error": StlSignal("m", "distance of the vehicle centre from the reference position"),
    "speed": StlSignal("m/s", "inertial speed |R1(phi, theta, psi) (u, v, w) + current|"),
    "max_thrust": StlSignal("N", "largest |thrust_i| of the eight forces the plant applied"),
    "tracking_rmse": StlSignal("m", "RMS of tracking_error over the steps so far with no obstacle within "
                                    "requirements.influence_m (0 before the first such step)"),
    "failed_solve_fraction": StlSignal("", "share of the control updates so far whose solve failed (IPOPT "
                                           "rescues are not failures)"),
    "tau_mismatch": StlSignal("N, N m", "largest |tau_j - (E u)_j| of the recorded generalized forces"),
    "nav_error": StlSignal("m", "distance of the position the controller got at its latest update from the true "
                                "one (0 without [navigation])"),
    "known_obstacles": StlSignal("", "how many obstacles the controller knows ([perception]: as the sonar sees "
                                 "them; without it every obstacle from t = 0)"),
    "x": StlSignal("m", "inertial position, north"),
    "y": StlSignal("m", "inertial position, east"),
    "z": StlSignal("m", "inertial position, down"),
    "phi": StlSignal("rad", "roll"),
    "theta": StlSignal("rad", "pitch"),
    "psi": StlSignal("rad", "yaw"),
    "u": StlSignal("m/s", "body velocity relative to the water, surge"),
    "v": StlSignal("m/s", "body velocity relative to the water, sway"),
    "w": StlSignal("m/s", "body velocity relative to the water, heave"),
    "p": StlSignal("rad/s", "body roll rate"),
    "q": StlSignal("rad/s", "body pitch rate"),
    "r": StlSignal("rad/s", "body yaw rate"),
    "ref_x": StlSignal("m", "reference position, north"),
    "ref_y": StlSignal("m", "reference position, east"),
    "ref_z": StlSignal("m", "reference position, down"),
    "ref_phi": StlSignal("rad", "reference roll"),
    "ref_theta": StlSignal("rad", "reference pitch"),
    "ref_psi": StlSignal("rad", "reference yaw"),
}
"""The signals of a run a formula may read, by name, in the order docs/stl.md lists them."""

DEFAULT_PERIOD_S = 0.01
"""The communication step a formula's time bounds are checked against where no scenario gives one
(a ``--requirements`` file, a campaign file): the scenario default.  Each scenario checks them again
against its own ``communication_step``."""


class StlFormulaError(InputError):
    """A formula cannot be evaluated; ``problem`` says why, quoting the formula's part at fault."""

    def __init__(self, problem: str) -> None:
        self._problem = problem
        super().__init__(problem)

    @property
    def problem(self) -> str:
        """What is wrong with the formula, as the end of a sentence whose subject is the formula."""
        return self._problem


def normalized(text: str) -> str:
    """The formula on one line (RTAMT reads a line break as the end of a statement)."""
    return " ".join(str(text).split())


@contextlib.contextmanager
def _quiet_rtamt():
    """Keep RTAMT's ``logging.warning`` calls (an undeclared variable) from configuring the root logger.

    ``logging.warning`` calls ``logging.basicConfig()`` when the root logger has
    no handler, which would make every later warning of the process print; a
    handler of our own is in place meanwhile and the warnings are disabled.
    """
    root = logging.getLogger()
    handler = logging.NullHandler()
    root.addHandler(handler)
    previous = root.manager.disable
    logging.disable(logging.WARNING)
    try:
        yield
    finally:
        logging.disable(previous)
        root.removeHandler(handler)


def _import_rtamt():
    try:
        with warnings.catch_warnings():  # its ANTLR parsers import typing.io (deprecated)
            warnings.simplefilter("ignore", DeprecationWarning)
            import rtamt
    except ImportError as exc:  # rtamt supports Python < 3.13
        raise StlFormulaError(f"needs the rtamt package (pip install 'rtamt>=0.4.10', Python < 3.13): {exc}") from None
    return rtamt


_SYNTAX = re.compile(r"(?:RTAMT Exception: )?(\d+):(\d+): Syntax ERROR, (.*?)(?: expecting .*)?$", re.S)


def _problem_of(exc: Exception) -> str:
    """RTAMT's message as one sentence (a syntax error names the character where it is)."""
    text = str(exc).strip()
    match = _SYNTAX.match(text)
    if match:
        return f"has a syntax error at character {int(match.group(2)) + 1}: {match.group(3).strip()}"
    return text.removeprefix("RTAMT Exception: ").strip() or type(exc).__name__


def _variables(node, out: set) -> set:
    from rtamt.syntax.node.ltl.variable import Variable

    if isinstance(node, Variable):
        out.add(node.var)
    for child in getattr(node, "children", ()) or ():
        _variables(child, out)
    return out


def _new_spec(text: str, period: float):
    """A parsed RTAMT specification of ``text`` with every known signal declared ``float``."""
    rtamt = _import_rtamt()
    spec = rtamt.StlDiscreteTimeSpecification()
    for name in STL_SIGNALS:
        spec.declare_var(name, "float")
    spec.spec = text
    spec.set_sampling_period(period, "s", 0.1)
    with _quiet_rtamt():
        try:
            spec.parse()
        except KeyError as exc:  # RTAMT's parser on an undeclared name
            unknown = str(exc.args[0]) if exc.args else "?"
            raise StlFormulaError(
                f"reads the unknown signal {unknown!r}; the signals are {', '.join(STL_SIGNALS)}"
            ) from None
        except Exception as exc:  # noqa: BLE001 - RTAMT raises RTAMTException and ANTLR errors alike
            raise StlFormulaError(_problem_of(exc)) from None
    return spec


_VALUE_NODES = frozenset({"Variable", "Constant", "Abs", "Addition", "Subtraction", "Multiplication", "Division",
                          "Sqrt", "Exp", "Pow"})
"""RTAMT node classes that are values (signals, numbers and arithmetic on them), not conditions."""
_FUTURE_WINDOWS = frozenset({"TimedAlways", "TimedEventually", "TimedUntil"})
"""RTAMT node classes whose window ``[a:b]`` looks ahead: their operands are judged from ``a`` s later on."""
_UNIT_S = {"": 1, "s": 1, "ms": Fraction(1, 1000), "us": Fraction(1, 10**6), "ns": Fraction(1, 10**9)}
"""Seconds per unit of a window bound, as RTAMT writes them ("" is seconds)."""


def _children(node) -> list:
    """A node's operands in order (RTAMT lists some of them twice)."""
    seen, out = set(), []
    for child in getattr(node, "children", ()) or ():
        if id(child) not in seen:
            seen.add(id(child))
            out.append(child)
    return out


def _kind(node) -> str:
    return type(node).__name__


def _bound_s(value, unit) -> Fraction:
    return Fraction(value) * _UNIT_S.get(unit or "", 1)


def _window_s(node) -> tuple[Fraction, Fraction]:
    """A window's bounds in seconds: a start without a unit takes the end's (RTAMT's rule: ``[1:500ms]`` is 1 ms)."""
    end_unit = node.end_unit or ""
    begin_unit = node.begin_unit or end_unit
    return _bound_s(node.begin, begin_unit), _bound_s(node.end, end_unit)


def _window_text(node) -> str:
    return f"[{node.begin}{node.begin_unit or ''}:{node.end}{node.end_unit or ''}]"


def _constant(node):
    """The value of an expression of numbers alone; None when it reads a signal.

    Raises
    ------
    StlFormulaError
        When that arithmetic fails (a division by 0, the square root of a negative number, an overflow).
    """
    kind = _kind(node)
    if kind == "Constant":
        return float(node.val)
    if kind == "Variable" or kind not in _VALUE_NODES:
        return None
    args = [_constant(c) for c in _children(node)]
    if any(a is None for a in args):
        return None
    operations = {
        "Abs": lambda a: abs(a), "Sqrt": math.sqrt, "Exp": math.exp, "Pow": math.pow,
        "Addition": lambda a, b: a + b, "Subtraction": lambda a, b: a - b,
        "Multiplication": lambda a, b: a * b, "Division": lambda a, b: a / b,
    }
    try:
        return operations[kind](*args)
    except (ArithmeticError, ValueError) as exc:
        raise StlFormulaError(f"has arithmetic that cannot be computed: {_node_text(node)} ({exc})") from None


def _node_text(node) -> str:
    """A node as RTAMT writes it back (``(clearance)/(0.0)``)."""
    return str(getattr(node, "name", "") or _kind(node))


def check_tree(spec) -> None:
    """Check the syntax tree of a parsed RTAMT specification beyond what its parser checks.

    The formula must be a condition (not a value such as ``clearance``),
    every operand of a Boolean or temporal operator a condition and every
    side of a comparison a value; every window ``[a:b]`` ordered and not
    negative; no arithmetic on numbers alone failing; every division by
    numbers alone by a number other than 0.

    Raises
    ------
    StlFormulaError
        Naming the first problem found.
    """
    for top in spec.ast.specs:
        if _kind(top) in _VALUE_NODES:
            raise StlFormulaError(
                f"is not a condition: {_node_text(top)} is a value; compare it with something, "
                f"e.g. \"always ({_node_text(top)} >= 0.2)\"")
        _check_condition(top)


def _check_condition(node) -> None:
    kind = _kind(node)
    if hasattr(node, "begin") and hasattr(node, "end"):
        begin, end = _window_s(node)
        if begin < 0 or end < 0:
            raise StlFormulaError(f"has the time window {_window_text(node)} with a negative bound: "
                                  "windows are [a:b] with 0 <= a <= b (seconds from the time it is judged at)")
        if begin > end:
            raise StlFormulaError(f"has the reversed time window {_window_text(node)}: its start is after its end; "
                                  f"write [{node.end}{node.end_unit or ''}:{node.begin}{node.begin_unit or ''}]")
    for child in _children(node):
        if kind == "Predicate":
            _check_value(child)
        elif _kind(child) in _VALUE_NODES:
            raise StlFormulaError(f"is not a condition where {kind.lower()} needs one: {_node_text(child)} is a value; "
                                  "compare it with something (>=, <=, ...)")
        else:
            _check_condition(child)


def _check_value(node) -> None:
    if _kind(node) not in _VALUE_NODES:
        raise StlFormulaError(f"compares a condition as a number: {_node_text(node)}")
    _constant(node)  # arithmetic on numbers alone that fails
    if _kind(node) == "Division":
        divisor = _constant(_children(node)[1])
        if divisor == 0:
            raise StlFormulaError(f"divides by zero: {_node_text(node)}")
    for child in _children(node):
        _check_value(child)


def _latest_start_s(node, offset: Fraction = Fraction(0)) -> Fraction:
    """The latest time (s, from t = 0) at which a window of the formula begins, nested windows added up."""
    if _kind(node) in _FUTURE_WINDOWS:
        offset = offset + _window_s(node)[0]
    latest = offset
    for child in _children(node):
        if _kind(child) not in _VALUE_NODES:
            latest = max(latest, _latest_start_s(child, offset))
    return latest


@functools.lru_cache(maxsize=512)
def signals_of(text: str) -> tuple[str, ...]:
    """The signals formula ``text`` reads, in :data:`STL_SIGNALS` order; checks its syntax and tree.

    Raises
    ------
    StlFormulaError
        For a formula that is empty, does not parse, reads a name that is no
        signal, or fails :func:`check_tree` (not a condition, a reversed or
        negative window, arithmetic that cannot be computed).
    """
    if not isinstance(text, str) or not text.strip():
        raise StlFormulaError('must be a formula (a non-empty string), e.g. "always (clearance >= 0.2)"')
    spec = _new_spec(normalized(text), DEFAULT_PERIOD_S)
    check_tree(spec)
    used = set()
    for node in spec.ast.specs:
        _variables(node, used)
    return tuple(name for name in STL_SIGNALS if name in used)


@functools.lru_cache(maxsize=256)
def compiled(text: str, period: float):
    """The RTAMT specification of ``text`` sampled every ``period`` seconds, checked on two samples.

    One object per (formula, period) and process, reused by every evaluation
    (RTAMT's offline evaluation keeps no state between calls but the last
    result of each node).

    Raises
    ------
    StlFormulaError
        For a bad formula, or a time bound that is not a whole multiple of ``period``.
    """
    used = signals_of(text)
    if not (isinstance(period, float) and period > 0):
        raise StlFormulaError(f"cannot be sampled every {period!r} s: the period must be a float > 0")
    spec = _new_spec(normalized(text), period)
    trial = {"time": [0.0, period], **{name: [1.0, 1.0] for name in used}}
    with _quiet_rtamt():
        try:
            spec.evaluate(trial)
        except (ArithmeticError, ValueError):  # arithmetic on these made-up samples: judged on each run's own
            pass
        except Exception as exc:  # noqa: BLE001 - RTAMT raises RTAMTException for a bound between samples
            problem = _problem_of(exc)
            if "multiple of the sampling period" in problem:
                problem = (f"has a time bound that is not a whole multiple of the communication step {period:g} s "
                           "(bounds are in seconds, evaluated on every communication step)")
            raise StlFormulaError(problem) from None
    return spec


def check_period(text: str, period: float) -> None:
    """Raise :class:`StlFormulaError` unless ``text`` can be evaluated every ``period`` seconds."""
    compiled(text, float(period))


def check_duration(text: str, duration: float) -> None:
    """Raise :class:`StlFormulaError` when a window of ``text`` starts after the end of a run of ``duration`` s.

    Such a window would hold no sample (``eventually`` then never holds,
    ``always`` holds vacuously): refused wherever the duration is known (a
    scenario, a campaign with ``duration_s``).  A window that starts within
    the run and ends after it covers the samples there are.  The starts of
    nested windows add up: the inner window of ``always[10:20] (eventually[50:60] (...))``
    starts at t = 60 s at the earliest.
    """
    spec = _new_spec(normalized(text), DEFAULT_PERIOD_S)
    latest = max(_latest_start_s(top) for top in spec.ast.specs)
    if latest > Fraction(str(float(duration))):
        raise StlFormulaError(
            f"has a time window that starts at t = {float(latest):g} s, after the end of the run (duration "
            f"{float(duration):g} s): nothing would be judged there; shorten the window or lengthen the run")
