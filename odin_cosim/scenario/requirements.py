"""What a closed-loop run is judged against: requirements of their own.

A requirement is never a controller setting. The controller's ``d_safe`` is a
design parameter (how much margin the NMPC plans with); ``min_clearance_m`` is
what the user needs (how close the hull may come to an obstacle surface).
Scenario files, campaign files and ``odin-cosim verify --requirements FILE``
carry them in a ``[requirements]`` table; every key is optional and the
defaults below are the one place they are set.

Example
-------
>>> Requirements().min_clearance_m
0.2
>>> Requirements.from_dict({"min_clearance_m": 0.3}).min_clearance_m
0.3
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

__all__ = ["Requirements", "RequirementsError", "REQUIREMENT_KEYS"]


class RequirementsError(ValueError):
    """A ``[requirements]`` table is malformed.

    Parameters
    ----------
    key : str
        The offending key ("" when the table itself is wrong).
    problem : str
        What is wrong, quoting the value, e.g. ``= -1.0 must be > 0``.
    """

    def __init__(self, key: str, problem: str) -> None:
        self.key = key
        self.problem = problem
        super().__init__(f"{key} {problem}" if key else problem)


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

    def __post_init__(self) -> None:
        for f in fields(self):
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
                unknown[0], f"is not a requirement; the requirements are {', '.join(REQUIREMENT_KEYS)}"
            )
        return cls(**data)

    def to_dict(self) -> dict:
        """The table as written back to a scenario or campaign file."""
        return asdict(self)

    def replace(self, **changes) -> "Requirements":
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


_MAY_BE_ZERO = frozenset({"max_failed_solve_fraction", "thrust_tolerance_n", "tau_tolerance"})
REQUIREMENT_KEYS: tuple[str, ...] = tuple(f.name for f in fields(Requirements))
"""The keys a ``[requirements]`` table may hold."""
