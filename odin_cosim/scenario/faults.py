"""The ``[[faults]]`` tables: thrusters that fail during a run, as plain data.

Each entry names a thruster (1..8), the time it fails (``at_s``) and how: ``"dead"`` (no force
from then on), ``"stuck"`` (the force ``value_n`` whatever is commanded) or ``"weak"`` (the
command times ``gain``).  ``known_after_s`` is when, after ``at_s``, the controller is told (it
then plans without that thruster); absent, it is never told.  The fault is applied between the
controller's command and the plant (:mod:`odin_cosim.world.actuators`).

Example
-------
>>> faults = faults_from_tables([{"thruster": 1, "at_s": 10.0, "effect": "dead", "known_after_s": 0.5}], "<doc>")
>>> faults[0].thruster, faults[0].told_at_s
(1, 10.5)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from odin_cosim.errors import ScenarioError

__all__ = ["ThrusterFault", "FAULT_KEYS", "FAULT_EFFECTS", "faults_from_tables", "check_faults"]

FAULT_EFFECTS = ("dead", "stuck", "weak")
"""What a fault does to its thruster."""


@dataclass(frozen=True)
class ThrusterFault:
    """One thruster fault (a ``[[faults]]`` entry)."""

    thruster: int
    """The thruster, 1..8 (the order of ``thrust_1..8``)."""
    at_s: float
    """Time (s) from which the fault acts, >= 0."""
    effect: str
    """``"dead"``, ``"stuck"`` or ``"weak"``."""
    value_n: float | None = None
    """``stuck``: the force (N) the thruster gives from ``at_s`` on (the plant still saturates it)."""
    gain: float | None = None
    """``weak``: the factor (0..1) on the commanded force."""
    known_after_s: float | None = None
    """Time (s) after ``at_s`` when the controller is told, >= 0; None: never."""

    @property
    def told_at_s(self) -> float | None:
        """When the controller learns of the fault (s); None: never."""
        return None if self.known_after_s is None else self.at_s + self.known_after_s

    def applied(self, command: float) -> float:
        """The force the plant gets for ``command`` while the fault acts."""
        if self.effect == "dead":
            return 0.0
        if self.effect == "stuck":
            return float(self.value_n)
        return float(self.gain) * command

    def to_table(self) -> dict:
        """The ``[[faults]]`` entry (None values left out)."""
        table = {"thruster": self.thruster, "at_s": self.at_s, "effect": self.effect}
        for key in ("value_n", "gain", "known_after_s"):
            if getattr(self, key) is not None:
                table[key] = getattr(self, key)
        return table


FAULT_KEYS = tuple(ThrusterFault.__dataclass_fields__)
"""Keys of a ``[[faults]]`` entry."""


def _finite(source: str, field: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(source, field, f"= {value!r} must be a finite number")
    return float(value)


def _checked(fault: ThrusterFault, source: str, field: str) -> ThrusterFault:
    thruster = fault.thruster
    if isinstance(thruster, bool) or not isinstance(thruster, int) or not 1 <= thruster <= 8:
        raise ScenarioError(source, f"{field}.thruster", f"= {thruster!r} must be an integer 1..8")
    at_s = _finite(source, f"{field}.at_s", fault.at_s)
    if at_s < 0:
        raise ScenarioError(source, f"{field}.at_s", f"= {fault.at_s!r} must be >= 0")
    if fault.effect not in FAULT_EFFECTS:
        raise ScenarioError(source, f"{field}.effect",
                            f"= {fault.effect!r} must be one of {', '.join(map(repr, FAULT_EFFECTS))}")
    value_n = gain = None
    needs = {"stuck": "value_n", "weak": "gain"}.get(fault.effect)
    for key in ("value_n", "gain"):
        if getattr(fault, key) is not None and key != needs:
            raise ScenarioError(source, f"{field}.{key}", f"= {getattr(fault, key)!r} has no effect with effect = "
                                f"{fault.effect!r}; remove the key")
    if needs is not None and getattr(fault, needs) is None:
        raise ScenarioError(source, f"{field}.{needs}", f"is missing (required with effect = {fault.effect!r})")
    if fault.effect == "stuck":
        value_n = _finite(source, f"{field}.value_n", fault.value_n)
    if fault.effect == "weak":
        gain = _finite(source, f"{field}.gain", fault.gain)
        if not 0.0 <= gain <= 1.0:
            raise ScenarioError(source, f"{field}.gain", f"= {fault.gain!r} must be in [0, 1]")
    known = fault.known_after_s
    if known is not None:
        known = _finite(source, f"{field}.known_after_s", known)
        if known < 0:
            raise ScenarioError(source, f"{field}.known_after_s", f"= {fault.known_after_s!r} must be >= 0")
    return ThrusterFault(thruster, at_s, fault.effect, value_n, gain, known)


def check_faults(faults, source: str, prefix: str = "faults") -> tuple[ThrusterFault, ...]:
    """The faults validated (numbers as floats), at most one per thruster; a :class:`ScenarioError` otherwise."""
    if not isinstance(faults, (tuple, list)) or not all(isinstance(f, ThrusterFault) for f in faults):
        raise ScenarioError(source, prefix, f"= {faults!r} must be a sequence of ThrusterFault")
    out, seen = [], {}
    for i, fault in enumerate(faults):
        checked = _checked(fault, source, f"{prefix}[{i}]")
        if checked.thruster in seen:
            raise ScenarioError(source, f"{prefix}[{i}].thruster", f"= {checked.thruster} already has a fault "
                                f"({prefix}[{seen[checked.thruster]}]); give one fault per thruster")
        seen[checked.thruster] = i
        out.append(checked)
    return tuple(out)


def faults_from_tables(raw, source: str, prefix: str = "faults") -> tuple[ThrusterFault, ...]:
    """The validated faults of a ``[[faults]]`` array of tables.

    Raises
    ------
    ScenarioError
        Not an array of tables, an unknown or missing key, a wrong type or a value out of range.
    """
    from odin_cosim.scenario.schema import check_keys, require_table

    if not isinstance(raw, list):
        raise ScenarioError(source, prefix, f"= {raw!r} must be an array of tables ([[{prefix}]])")
    faults = []
    for i, table in enumerate(raw):
        field = f"{prefix}[{i}]"
        require_table(source, field, table)
        check_keys(source, f"{field}.", table, FAULT_KEYS)
        for key in ("thruster", "at_s", "effect"):
            if key not in table:
                raise ScenarioError(source, f"{field}.{key}", "is missing (required)")
        faults.append(ThrusterFault(**table))
    return check_faults(faults, source, prefix)
