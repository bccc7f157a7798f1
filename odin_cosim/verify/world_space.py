"""The world's figures in the verification's search space: a verify config's ``[world]`` table.

With a ``[world]`` table in ``verify --config FILE`` every example also draws (through the same
source of draws as the rest of the scenario: hypothesis, or a coordinate of the optimizers'
vector) the world's noise seed, the ``[perception]``, ``[navigation]`` and ``[disturbance]``
figures given as ranges, and whether one thruster fails, which one and when::

    [world]
    "navigation.preset" = "poor"             # the navigation's preset (fixed): the example gets [navigation]
    "navigation.fix_sigma_m" = [0.1, 1.0]    # any navigation figure: a range or a number
    "disturbance.current_sigma_mps" = [0.0, 0.1]
    "perception.range_m" = [2.0, 8.0]        # a range: drawn uniformly; a number: fixed
    "perception.detection_probability" = 0.9
    fault_probability = 0.5                  # share of the examples with one failed thruster
    fault_window_s = [5.0, 30.0]             # when it fails
    fault_effect = "dead"                    # "dead" | "weak" (with fault_gain) | "stuck" (with fault_value_n)
    fault_known_after_s = 0.5                # absent: the controller is never told

The drawn values are written into the example's scenario (its ``[perception]``,
``[navigation]`` and ``[disturbance]``, each with the drawn ``seed``, its ``[[faults]]``), so a counterexample replays exactly.  Without the table the
search draws nothing more (the same examples as before for the same seed).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from odin_cosim.errors import ScenarioError
from odin_cosim.scenario.disturbance import DISTURBANCE_KEYS
from odin_cosim.scenario.navigation import NAVIGATION_FIGURES, NAVIGATION_PRESETS

__all__ = ["WorldDraws", "WORLD_KEYS", "world_from_table", "WORLD_BLOCK_SIZE", "SEED_MAX"]

_PERCEPTION = ("range_m", "detection_probability", "scan_period_s", "position_sigma_m", "radius_sigma_m",
               "latency_s")
_DISTURBANCE = tuple(k for k in DISTURBANCE_KEYS if k != "seed")
WORLD_KEYS = tuple(f"perception.{k}" for k in _PERCEPTION) + (
    "fault_probability", "fault_window_s", "fault_effect", "fault_gain", "fault_value_n", "fault_known_after_s",
    "navigation.preset") + tuple(f"navigation.{k}" for k in NAVIGATION_FIGURES) + tuple(
    f"disturbance.{k}" for k in _DISTURBANCE)
"""Keys of a verify config's ``[world]`` table."""
WORLD_BLOCK_SIZE = 1 + len(_PERCEPTION) + 3 + len(NAVIGATION_FIGURES) + len(_DISTURBANCE)
"""Draws of the world block: the seed, one per perception figure, fault (whether, thruster, time), one per
navigation figure, one per disturbance figure."""
SEED_MAX = 2**31 - 1
"""The largest noise seed drawn."""


@dataclass(frozen=True)
class WorldDraws:
    """What the search draws of the world (a ``[world]`` table); hashable, defaults in one place."""

    perception: tuple[tuple[str, float, float], ...] = ()
    """``(figure, low, high)`` of each ``[perception]`` figure given (low == high: fixed); empty: no sonar."""
    fault_probability: float = 0.0
    """Share of the examples in which one thruster fails, in [0, 1]."""
    fault_window_s: tuple[float, float] = (0.0, 30.0)
    """When the fault happens (s): drawn uniformly in this window."""
    fault_effect: str = "dead"
    """The effect of a drawn fault."""
    fault_gain: float | None = None
    """``weak``: the gain."""
    fault_value_n: float | None = None
    """``stuck``: the force (N)."""
    fault_known_after_s: float | None = None
    """When, after the fault, the controller is told; None: never."""
    navigation_preset: str | None = None
    """The preset of the examples' ``[navigation]``; None: ``typical`` when a navigation figure is given."""
    navigation: tuple[tuple[str, float, float], ...] = ()
    """``(figure, low, high)`` of each ``[navigation]`` figure given; empty with no preset: no navigation."""
    disturbance: tuple[tuple[str, float, float], ...] = ()
    """``(figure, low, high)`` of each ``[disturbance]`` figure given; empty: a constant current."""

    def tables(self, draws) -> dict:
        """The ``[perception]`` and ``[[faults]]`` tables of one example, drawn from ``draws`` (its "world" block)."""
        out: dict = {}
        seed = draws.integer(0, SEED_MAX)
        given = dict((name, (lo, hi)) for name, lo, hi in self.perception)
        perception = {}
        for name in _PERCEPTION:
            value = draws.uniform(0.0, 1.0)
            if name in given:
                lo, hi = given[name]
                perception[name] = round(lo + value * (hi - lo), 6)
        if perception:
            out["perception"] = {**perception, "seed": seed}
        happens = draws.uniform(0.0, 1.0) < self.fault_probability
        thruster = draws.integer(1, 8)
        at = draws.uniform(*self.fault_window_s)
        if happens:
            fault = {"thruster": thruster, "at_s": round(at, 2), "effect": self.fault_effect}
            if self.fault_effect == "weak":
                fault["gain"] = self.fault_gain
            if self.fault_effect == "stuck":
                fault["value_n"] = self.fault_value_n
            if self.fault_known_after_s is not None:
                fault["known_after_s"] = self.fault_known_after_s
            out["faults"] = [fault]
        for table, names, given in (("navigation", NAVIGATION_FIGURES, self.navigation),
                                    ("disturbance", _DISTURBANCE, self.disturbance)):
            figures = _drawn(draws, names, given)
            if table == "navigation" and (figures or self.navigation_preset is not None):
                out["navigation"] = {"preset": self.navigation_preset or "typical", **figures, "seed": seed}
            elif table == "disturbance" and figures:
                out["disturbance"] = {**figures, "seed": seed}
        return out


def _drawn(draws, names: tuple[str, ...], given: tuple[tuple[str, float, float], ...]) -> dict:
    """One draw for every figure of ``names`` (a fixed block), kept for those ``given`` as ``(name, low, high)``."""
    bounds = {name: (lo, hi) for name, lo, hi in given}
    figures = {}
    for name in names:
        value = draws.uniform(0.0, 1.0)
        if name in bounds:
            lo, hi = bounds[name]
            figures[name] = round(lo + value * (hi - lo), 6)
    return figures


def _pair(source: str, key: str, value) -> tuple[float, float]:
    numbers = [value, value] if isinstance(value, (int, float)) and not isinstance(value, bool) else value
    if (not isinstance(numbers, list) or len(numbers) != 2
            or any(isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) for v in numbers)):
        raise ScenarioError(source, f"world.{key}", f"= {value!r} must be a number or [low, high]")
    if numbers[1] < numbers[0]:
        raise ScenarioError(source, f"world.{key}", f"= {value!r}: high must be >= low")
    return float(numbers[0]), float(numbers[1])


def _ranges(source: str, table, name: str, figures: tuple[str, ...]) -> tuple[tuple[str, float, float], ...]:
    """``(figure, low, high)`` of each ``name.figure`` key of a ``[world]`` table."""
    return tuple((figure, *_pair(source, f"{name}.{figure}", table[f"{name}.{figure}"]))
                 for figure in figures if f"{name}.{figure}" in table)


def world_from_table(table, source: str) -> WorldDraws:
    """The :class:`WorldDraws` of a ``[world]`` table, validated (every drawn value a valid scenario).

    Raises
    ------
    ScenarioError
        Naming ``source`` and ``world.KEY``.
    """
    from odin_cosim.scenario.disturbance import disturbance_from_table
    from odin_cosim.scenario.faults import faults_from_tables
    from odin_cosim.scenario.navigation import navigation_from_table
    from odin_cosim.scenario.perception import perception_from_table
    from odin_cosim.scenario.schema import check_keys, require_table

    require_table(source, "world", table)
    check_keys(source, "world.", table, WORLD_KEYS)
    perception = tuple((key.split(".", 1)[1], *_pair(source, key, table[key]))
                       for key in WORLD_KEYS[: len(_PERCEPTION)] if key in table)
    for end in (1, 2):  # both ends of every range make a valid [perception]
        probe = {name: bounds[end - 1] for name, *bounds in perception}
        try:
            perception_from_table(probe, source, prefix="world.perception.")
        except ScenarioError as exc:
            raise ScenarioError(source, exc.field, f"{exc.problem} (at the {'low' if end == 1 else 'high'} end)") from None
    probability = table.get("fault_probability", 0.0)
    if isinstance(probability, bool) or not isinstance(probability, (int, float)) or not 0 <= probability <= 1:
        raise ScenarioError(source, "world.fault_probability", f"= {probability!r} must be a number in [0, 1]")
    window = _pair(source, "fault_window_s", table.get("fault_window_s", list(WorldDraws.fault_window_s)))
    preset = table.get("navigation.preset")
    if preset is not None and preset not in NAVIGATION_PRESETS:
        raise ScenarioError(source, "world.navigation.preset",
                            f"= {preset!r} must be one of {', '.join(map(repr, NAVIGATION_PRESETS))}")
    navigation = _ranges(source, table, "navigation", NAVIGATION_FIGURES)
    disturbance = _ranges(source, table, "disturbance", _DISTURBANCE)
    for end in (1, 2):  # both ends of every range make a valid [navigation] and [disturbance]
        for name, given, extra in (("navigation", navigation, {"preset": preset or "typical"}),
                                   ("disturbance", disturbance, {})):
            probe = {**extra, **{figure: bounds[end - 1] for figure, *bounds in given}}
            try:
                (navigation_from_table if name == "navigation" else disturbance_from_table)(
                    probe, source, prefix=f"world.{name}.")
            except ScenarioError as exc:
                raise ScenarioError(source, exc.field,
                                    f"{exc.problem} (at the {'low' if end == 1 else 'high'} end)") from None
    draws = WorldDraws(perception, float(probability), window, table.get("fault_effect", "dead"),
                       table.get("fault_gain"), table.get("fault_value_n"), table.get("fault_known_after_s"),
                       preset, navigation, disturbance)
    fault = {"thruster": 1, "at_s": max(window[0], 0.0), "effect": draws.fault_effect}
    for key, name in (("gain", "fault_gain"), ("value_n", "fault_value_n"), ("known_after_s", "fault_known_after_s")):
        if getattr(draws, name) is not None:
            fault[key] = getattr(draws, name)
    try:
        faults_from_tables([fault], source, prefix="world.fault")
    except ScenarioError as exc:
        field = exc.field.replace("world.fault[0].", "world.fault_")
        raise ScenarioError(source, field, exc.problem) from None
    return draws
