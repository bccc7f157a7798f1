"""The world of a campaign's runs: top-level world tables for every field, and figures sampled per field.

A campaign file's top-level ``[navigation]``, ``[perception]``, ``[disturbance]``
and ``[[faults]]`` apply to every scenario of the campaign (like its
``[requirements]``; a key given there overrides the scenario's own).  In
``[fields]``, a dotted key samples one figure of such a table per field,
uniformly in ``[low, high]``::

    [fields]
    "navigation.dvl_sigma_mps" = [0.01, 0.05]
    fault_probability = 0.2           # a random thruster fault in a share of the fields ...
    fault_window_s = [5.0, 30.0]      # ... from a time drawn in this window

The figures are drawn from ``SeedSequence([seed, index, WORLD_STREAM])``: field
``i`` is the same on any number of workers, and its obstacles (drawn from
``SeedSequence([seed, index])``) do not change when figures are sampled.  The
tables and keys are generic: each is validated by loading a scenario with it,
so any table the scenario layer knows can be sampled.
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from odin_cosim.errors import ScenarioError
from odin_cosim.scenario import schema

__all__ = ["WORLD_TABLES", "WORLD_FIELD_KEYS", "WORLD_STREAM", "RANDOM_FAULT", "WorldSampling", "world_sampling"]

WORLD_TABLES = ("navigation", "perception", "disturbance", "faults")
"""Top-level tables of a campaign file that apply to every scenario (``faults`` is an array of tables)."""
WORLD_FIELD_KEYS = ("fault_probability", "fault_window_s")
"""Keys of ``[fields]`` that draw a random thruster fault per field."""
WORLD_STREAM = 27
"""The third entry of the sampled figures' SeedSequence (the obstacles' has two)."""
RANDOM_FAULT = {"effect": "dead", "known_after_s": 0.5}
"""The random fault's figures beside its thruster (1-8) and time: a dead thruster, known 0.5 s later."""
_TRIAL = {"name": "trial", "duration": 1.0, "path": {"waypoints": [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]}}
"""A minimal scenario the world tables are tried on."""


@dataclass(frozen=True)
class WorldSampling:
    """What a campaign adds of the world to each of its scenarios."""

    tables: str = "{}"
    """The top-level world tables as JSON text (hashable, picklable): ``{table: {key: value}}``, ``faults`` a list."""
    ranges: tuple[tuple[str, float, float], ...] = ()
    """``(dotted key, low, high)`` of each sampled figure, in file order."""
    fault_probability: float = 0.0
    """Probability that a field gets a random thruster fault."""
    fault_window_s: tuple[float, float] | None = None
    """When the random fault starts (s), uniform; None: no random fault."""

    @property
    def empty(self) -> bool:
        """The campaign adds nothing (its scenarios are as drawn)."""
        return self.tables == "{}" and not self.ranges and self.fault_probability == 0.0

    def to_dict(self) -> dict:
        """For the fingerprint and the summary."""
        return {"tables": json.loads(self.tables), "ranges": [list(r) for r in self.ranges],
                "fault_probability": self.fault_probability,
                "fault_window_s": None if self.fault_window_s is None else list(self.fault_window_s)}

    def apply(self, data: dict, seed: int, index: int, *, force_fault: bool = False) -> dict:
        """``data`` (a scenario table, changed in place and returned) with the world of field ``index``."""
        tables = json.loads(self.tables)
        for name, table in tables.items():
            if name == "faults":
                data["faults"] = list(data.get("faults", [])) + copy.deepcopy(table)
            else:
                data[name] = {**data.get(name, {}), **copy.deepcopy(table)}
        if not self.ranges and self.fault_probability == 0.0 and not force_fault:
            return data
        rng = np.random.default_rng(np.random.SeedSequence([seed, index, WORLD_STREAM]))
        for key, low, high in self.ranges:
            name, figure = key.split(".", 1)
            data.setdefault(name, {})[figure] = float(rng.uniform(low, high))
        if self.fault_window_s is not None and self.fault_probability > 0.0:
            hit = rng.random() < self.fault_probability
            thruster = int(rng.integers(1, 9))
            at_s = float(rng.uniform(*self.fault_window_s))
            if hit or force_fault:
                data["faults"] = list(data.get("faults", [])) + [{"thruster": thruster, "at_s": at_s, **RANDOM_FAULT}]
        return data


def _trial(source: str, field: str, data: dict) -> None:
    """Load ``data`` as a scenario; a problem is a ScenarioError of ``source`` naming ``field``."""
    from odin_cosim.scenario.definition import scenario_from_dict

    try:
        scenario_from_dict(data, "<campaign>")
    except ScenarioError as exc:
        raise ScenarioError(source, field, f"{exc.field} {exc.problem}".strip()) from None


def _pair(source: str, field: str, value) -> tuple[float, float]:
    if (not isinstance(value, list) or len(value) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)):
        raise ScenarioError(source, field, f"= {schema.fmt(value)} must be [low, high], two finite numbers")
    if value[0] > value[1]:
        raise ScenarioError(source, field, f"= {schema.fmt(value)} must have low <= high")
    return float(value[0]), float(value[1])


def world_sampling(data, fields_table, source: str) -> tuple[WorldSampling, dict | None]:
    """The campaign's :class:`WorldSampling`, and its ``[fields]`` table without the keys it took.

    Raises
    ------
    ScenarioError
        A world table or a sampled key that a scenario does not accept, naming the campaign file and the key.
    """
    tables = {}
    for name in WORLD_TABLES:
        if name in data:
            value = data[name]
            if name == "faults":
                if not isinstance(value, list):
                    raise ScenarioError(source, name, f"= {schema.fmt(value)} must be an array of tables ([[faults]])")
            else:
                schema.require_table(source, name, value)
            _trial(source, name, {**_TRIAL, name: value})
            tables[name] = value
    if not isinstance(fields_table, Mapping):  # none, or not a table ([fields] then says so)
        return WorldSampling(json.dumps(tables, sort_keys=True)), fields_table
    rest = dict(fields_table)
    ranges, probability, window = [], 0.0, None
    for key in [k for k in rest if "." in str(k)]:
        low, high = _pair(source, f"fields.{key}", rest.pop(key))
        name, figure = str(key).split(".", 1)
        if name not in WORLD_TABLES or name == "faults":
            raise ScenarioError(source, f"fields.{key}", f"does not name a figure of a world table (tables: "
                                f"{', '.join(t for t in WORLD_TABLES if t != 'faults')})")
        for value in (low, high):
            _trial(source, f"fields.{key}", {**_TRIAL, name: {**tables.get(name, {}), figure: value}})
        ranges.append((str(key), low, high))
    if "fault_probability" in rest:
        probability = rest.pop("fault_probability")
        if isinstance(probability, bool) or not isinstance(probability, (int, float)) or not 0 <= probability <= 1:
            raise ScenarioError(source, "fields.fault_probability", f"= {schema.fmt(probability)} must be a "
                                "probability between 0 and 1")
        probability = float(probability)
    if "fault_window_s" in rest:
        window = _pair(source, "fields.fault_window_s", rest.pop("fault_window_s"))
        if window[0] < 0:
            raise ScenarioError(source, "fields.fault_window_s", f"= {schema.fmt(list(window))} must start at >= 0")
    if probability > 0 and window is None:
        raise ScenarioError(source, "fields.fault_probability", "needs fault_window_s = [from, to] (s)")
    if probability > 0:
        fault = [{"thruster": 1, "at_s": window[0], **RANDOM_FAULT}]
        _trial(source, "fields.fault_probability", {**_TRIAL, "faults": fault})
    sampling = WorldSampling(json.dumps(tables, sort_keys=True), tuple(ranges), probability, window)
    return sampling, rest
