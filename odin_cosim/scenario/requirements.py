"""What a closed-loop run is judged against: requirements of their own.

A requirement is never a controller setting. The controller's ``d_safe`` is a
design parameter (how much margin the NMPC plans with); ``min_clearance_m`` is
what the user needs (how close the hull may come to an obstacle surface).
Scenario files, campaign files and ``odin-cosim verify --requirements FILE``
carry them in a ``[requirements]`` table; every key is optional and the
defaults below are the one place they are set.  Its ``[requirements.stl]``
table adds requirements of the user's own, formulas in signal temporal logic
(:mod:`odin_cosim.scenario.stl`, ``docs/stl.md``), each checked when the
requirements are made.

Example
-------
>>> Requirements().min_clearance_m
0.2
>>> Requirements.from_dict({"min_clearance_m": 0.3}).min_clearance_m
0.3
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields, replace

from odin_cosim.errors import NO_VALUE, InputError, did_you_mean

__all__ = ["Requirements", "RequirementsError", "REQUIREMENT_KEYS", "STL_KEY"]

STL_KEY = "stl"
"""The key of the table of STL formulas in ``[requirements]``."""
_STL_NAME = re.compile(r"[A-Za-z0-9_-]+")


class RequirementsError(InputError):
    """A ``[requirements]`` table is malformed.

    Parameters
    ----------
    key : str
        The offending key ("" when the table itself is wrong).
    problem : str
        What is wrong, e.g. ``must be > 0`` (older callers quote the value in it: ``= -1.0 must be > 0``).
    value : object, optional
        The value at fault, quoted in the message before ``problem`` (``key = value problem``).
    """

    def __init__(self, key: str, problem: str, *, value=NO_VALUE) -> None:
        self.key = key
        self.value = value
        self._problem = problem
        quoted = f"{problem}" if value is NO_VALUE else f"= {value!r} {problem}"
        self.quoted = quoted
        """The problem as the message says it: the value quoted, then the problem."""
        super().__init__(f"{key} {quoted}" if key else quoted)

    @property
    def field(self) -> str:
        """The offending key."""
        return self.key

    @property
    def problem(self) -> str:
        """What is wrong (without the value, when the value was given apart)."""
        return self._problem


@dataclass(frozen=True)
class Requirements:
    """The pass marks of a run.

    Every field has a unit in its name; all must be finite and > 0 (the
    tolerances may be 0 where stated).
    """

    min_clearance_m: float = 0.2
    """Least hull-to-obstacle-surface distance allowed at any communication step (m)."""
    tracking_rmse_m: float = 0.5
    """RMS position error allowed where no obstacle is within ``influence_m`` (m)."""
    goal_tolerance_m: float = 0.3
    """Distance from the last waypoint within which the goal counts as reached (m)."""
    influence_m: float = 1.0
    """Hull clearance within which an obstacle excuses tracking error (m)."""
    max_failed_solve_fraction: float = 0.05
    """Fraction of control updates allowed to fall back (failed solves); 0 allowed."""
    thrust_tolerance_n: float = 1e-9
    """Numerical slack on the thruster limit (N); 0 allowed."""
    tau_tolerance: float = 1e-6
    """Allowed mismatch between the recorded tau and E u (N, N m); 0 allowed."""
    stl: tuple[tuple[str, str], ...] = ()
    """STL formulas by name (``[requirements.stl]``), as ``(name, formula)`` pairs in the table's order
    (a dict is accepted), each formula on one line; each is a property of its own, robustness >= 0 to hold."""

    def __post_init__(self) -> None:
        object.__setattr__(self, STL_KEY, _checked_formulas(self.stl))
        for f in fields(self):
            if f.name == STL_KEY:
                continue
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise RequirementsError(f.name, f"= {value!r} must be a number")
            if not math.isfinite(value):
                raise RequirementsError(f.name, f"= {value!r} must be finite")
            if f.name in _MAY_BE_ZERO:
                if value < 0:
                    raise RequirementsError(f.name, f"= {value!r} must be >= 0")
            elif value <= 0:
                raise RequirementsError(f.name, f"= {value!r} must be > 0")
            object.__setattr__(self, f.name, float(value))
        if self.max_failed_solve_fraction > 1:
            raise RequirementsError(
                "max_failed_solve_fraction", f"= {self.max_failed_solve_fraction!r} must be <= 1"
            )

    @classmethod
    def from_dict(cls, data: dict | None) -> "Requirements":
        """Requirements from a ``[requirements]`` table; unknown keys are refused."""
        if data is None:
            return cls()
        if not isinstance(data, dict):
            raise RequirementsError("", f"must be a table, not {type(data).__name__}")
        unknown = sorted(set(data) - set(REQUIREMENT_KEYS))
        if unknown:
            raise RequirementsError(
                unknown[0],
                f"is not a requirement{did_you_mean(unknown[0], REQUIREMENT_KEYS)} (the requirements are "
                f"{', '.join(REQUIREMENT_KEYS)})",
            )
        return cls(**data)

    def to_dict(self) -> dict:
        """The table as written back to a scenario or campaign file (``stl`` only when there are formulas)."""
        out = {k: v for k, v in asdict(self).items() if k != STL_KEY}
        if self.stl:
            out[STL_KEY] = dict(self.stl)
        return out

    def formulas(self) -> dict[str, str]:
        """The STL formulas by name, in the table's order."""
        return dict(self.stl)

    def check_period(self, period: float, duration: float | None = None) -> None:
        """Check that every STL formula can be evaluated every ``period`` seconds (its time bounds are multiples)
        and, with ``duration`` (s), that none of its windows starts after the end of a run that long.

        Raises
        ------
        RequirementsError
            Naming the formula (``stl.NAME``) and the problem.
        """
        from odin_cosim.scenario.stl import StlFormulaError, check_duration, check_period

        for name, text in self.stl:
            try:
                check_period(text, float(period))
                if duration is not None:
                    check_duration(text, float(duration))
            except StlFormulaError as exc:
                raise RequirementsError(f"{STL_KEY}.{name}", exc.problem, value=text) from None

    def replace(self, **changes) -> "Requirements":
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


def _checked_formulas(value) -> tuple[tuple[str, str], ...]:
    """The ``stl`` table as ``(name, formula)`` pairs, each name and formula checked."""
    from odin_cosim.scenario.stl import StlFormulaError, normalized, signals_of

    if isinstance(value, Mapping):
        pairs = tuple(value.items())
    elif isinstance(value, (tuple, list)) and all(isinstance(p, (tuple, list)) and len(p) == 2 for p in value):
        pairs = tuple((p[0], p[1]) for p in value)
    else:
        raise RequirementsError(STL_KEY, f"= {value!r} must be a table of name = \"formula\"")
    seen = set()
    for name, text in pairs:
        if not isinstance(name, str) or not _STL_NAME.fullmatch(name):
            raise RequirementsError(f"{STL_KEY}.{name}", "is not a name: use ASCII letters, digits, '-' and '_'")
        if name in seen:
            raise RequirementsError(f"{STL_KEY}.{name}", "is given twice")
        seen.add(name)
        if not isinstance(text, str):
            raise RequirementsError(f"{STL_KEY}.{name}", f"= {text!r} must be a formula in a string")
        try:
            signals_of(text)
        except StlFormulaError as exc:
            raise RequirementsError(f"{STL_KEY}.{name}", exc.problem, value=text) from None
    return tuple((str(n), normalized(t)) for n, t in pairs)


_MAY_BE_ZERO = frozenset({"max_failed_solve_fraction", "thrust_tolerance_n", "tau_tolerance"})
REQUIREMENT_KEYS: tuple[str, ...] = tuple(f.name for f in fields(Requirements))
"""The keys a ``[requirements]`` table may hold."""
