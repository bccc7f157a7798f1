"""The ``[perception]`` table: what the vehicle's sonar sees of the obstacles, as plain data.

Without the table the controller knows every obstacle exactly from t = 0 (today's runs).  With
it an obstacle becomes known once its surface is within ``range_m`` of the vehicle at a scan,
detected with ``detection_probability`` per scan, its centre and radius perceived with noise,
and available to the controller ``latency_s`` after the scan (the world that does it is
:mod:`odin_cosim.world.perception`).  Every requirement is still judged on the true obstacles.

The noise is seeded: ``seed`` when given, else a seed derived from the scenario's content
(:func:`content_seed`), so that the same scenario gives the same detections on any number of
workers.

Example
-------
>>> spec = perception_from_table({"range_m": 5.0}, "<doc>")
>>> spec.range_m, spec.detection_probability
(5.0, 0.95)
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass


from odin_cosim.errors import ScenarioError
from odin_cosim.scenario.seeds import WORLD_STREAMS, content_seed, world_seed_sequence

__all__ = ["PerceptionSpec", "PERCEPTION_KEYS", "perception_from_table", "check_perception", "world_seed_sequence",
           "content_seed", "WORLD_STREAMS"]


@dataclass(frozen=True)
class PerceptionSpec:
    """The sonar's figures (the ``[perception]`` table); every field has a default."""

    range_m: float = 5.0
    """An obstacle whose surface is within this distance (m) of the vehicle centre at a scan can be seen, > 0."""
    detection_probability: float = 0.95
    """Probability that an obstacle within range is detected at one scan, in (0, 1]."""
    scan_period_s: float = 0.5
    """Time between two scans (s), > 0; a scan is made at the first control update at or after its time."""
    position_sigma_m: float = 0.05
    """Standard deviation (m) of the perceived centre, per axis, per detection, >= 0."""
    radius_sigma_m: float = 0.02
    """Standard deviation (m) of the perceived radius, per detection, >= 0."""
    latency_s: float = 0.2
    """Time (s) from a scan to the controller knowing what it saw, >= 0."""
    seed: int | None = None
    """Seed of the detections and their noise, >= 0; None: derived from the scenario (:func:`world_seed_sequence`)."""

    def to_table(self) -> dict:
        """The ``[perception]`` table (``seed`` left out when None)."""
        return {k: v for k, v in asdict(self).items() if v is not None}


PERCEPTION_KEYS = tuple(PerceptionSpec.__dataclass_fields__)
"""Keys of the ``[perception]`` table."""


def _number(source: str, field: str, value, *, low: float, low_open: bool, high: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(source, field, f"= {value!r} must be a finite number")
    if (value <= low) if low_open else (value < low):
        raise ScenarioError(source, field, f"= {value!r} must be {'>' if low_open else '>='} {low:g}")
    if high is not None and value > high:
        raise ScenarioError(source, field, f"= {value!r} must be <= {high:g}")
    return float(value)


def check_perception(spec: PerceptionSpec, source: str, prefix: str = "perception.") -> PerceptionSpec:
    """``spec`` with its numbers as floats, or a :class:`ScenarioError` naming the file, the field and the problem."""
    if not isinstance(spec, PerceptionSpec):
        raise ScenarioError(source, prefix.rstrip("."), f"= {spec!r} must be a PerceptionSpec")
    values = {
        "range_m": _number(source, f"{prefix}range_m", spec.range_m, low=0.0, low_open=True),
        "detection_probability": _number(source, f"{prefix}detection_probability", spec.detection_probability,
                                         low=0.0, low_open=True, high=1.0),
        "scan_period_s": _number(source, f"{prefix}scan_period_s", spec.scan_period_s, low=0.0, low_open=True),
        "position_sigma_m": _number(source, f"{prefix}position_sigma_m", spec.position_sigma_m, low=0.0, low_open=False),
        "radius_sigma_m": _number(source, f"{prefix}radius_sigma_m", spec.radius_sigma_m, low=0.0, low_open=False),
        "latency_s": _number(source, f"{prefix}latency_s", spec.latency_s, low=0.0, low_open=False),
    }
    seed = spec.seed
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise ScenarioError(source, f"{prefix}seed", f"= {seed!r} must be an integer >= 0")
    return PerceptionSpec(**values, seed=seed)


def perception_from_table(table, source: str, prefix: str = "perception.") -> PerceptionSpec:
    """The validated :class:`PerceptionSpec` of a ``[perception]`` table.

    Raises
    ------
    ScenarioError
        An unknown key, a wrong type or a value out of range, naming ``source`` and the key.
    """
    from odin_cosim.scenario.schema import check_keys, require_table

    require_table(source, prefix.rstrip("."), table)
    check_keys(source, prefix, table, PERCEPTION_KEYS)
    return check_perception(PerceptionSpec(**table), source, prefix)


