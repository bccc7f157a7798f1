"""STL requirements as data: the signals a formula may read, and the check of a formula's text.

A ``[requirements.stl]`` table maps names to formulas in RTAMT's discrete-time
STL syntax (``always (clearance >= 0.2)``, ``eventually[0:60] (always
(goal_distance <= 0.3))``), over the run's signals :data:`STL_SIGNALS`.  Time
bounds are in seconds and must be whole multiples of the communication step:
a formula is evaluated on every communication step of the trajectory, the
rows of ``trajectory.csv`` (:mod:`odin_cosim.cosim.stl`).

This module checks a formula when the requirements are loaded: its syntax and
its signals (RTAMT ``StlDiscreteTimeSpecification``, each signal it reads
declared ``float``), and its time bounds against a sampling period.  A problem
raises :class:`StlFormulaError` with a sentence naming it; the requirements
turn it into a :class:`~odin_cosim.scenario.requirements.RequirementsError`
naming the formula (exit code 2 from the CLI).  RTAMT is imported only when a
formula is checked.  See ``docs/stl.md``.

Example
-------
>>> signals_of("always (clearance >= 0.2)")  # doctest: +SKIP
('clearance',)
"""

from __future__ import annotations

import contextlib
import functools
import logging
import re
import warnings
from dataclasses import dataclass

__all__ = [
    "StlSignal",
    "STL_SIGNALS",
    "DEFAULT_PERIOD_S",
    "StlFormulaError",
    "normalized",
    "signals_of",
    "compiled",
    "check_period",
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


class StlFormulaError(ValueError):
    """A formula cannot be evaluated; ``problem`` says why, quoting the formula's part at fault."""

    def __init__(self, problem: str) -> None:
        self.problem = problem
        super().__init__(problem)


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


@functools.lru_cache(maxsize=512)
def signals_of(text: str) -> tuple[str, ...]:
    """The signals formula ``text`` reads, in :data:`STL_SIGNALS` order; checks its syntax.

    Raises
    ------
    StlFormulaError
        For a formula that is empty, does not parse, or reads a name that is no signal.
    """
    if not isinstance(text, str) or not text.strip():
        raise StlFormulaError('must be a formula (a non-empty string), e.g. "always (clearance >= 0.2)"')
    spec = _new_spec(normalized(text), DEFAULT_PERIOD_S)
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
    trial = {"time": [0.0, period], **{name: [0.0, 0.0] for name in used}}
    with _quiet_rtamt():
        try:
            spec.evaluate(trial)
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
