"""The boundary of one world figure: the smallest (or largest) value that keeps a scenario's properties.

``odin-cosim verify --config FILE --method bisection`` with a ``[boundary]`` table in FILE
runs one scenario at values of one figure (``perception.range_m``, ``controller.delay_s``,
``faults[0].at_s``, ...) and bisects between ``low`` and ``high`` for the value where the
chosen properties start to hold::

    scenario = "paper-3d"              # a built-in name or a scenario file (relative to FILE)
    [boundary]
    parameter = "perception.range_m"   # perception.FIELD, controller.delay_s or faults[i].FIELD
    low = 0.5
    high = 6.0
    tolerance = 0.05                   # stop when the bracket is this narrow
    properties = ["safety"]            # the properties that must hold (default: safety)
    holds_at = "high"                  # the end expected to hold: "high" (a longer range) or "low"

Bisection assumes one crossing in [low, high]: every probe is listed in the result, so a
non-monotone figure (a detection drawn at one range and missed at another) shows.  The
noise is pinned: a scenario without its own ``[perception] seed`` gets ``--seed``, so every
probe sees the same draws and the files written (the boundary's two sides) replay exactly.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from pathlib import Path

from odin_cosim.errors import ScenarioError

__all__ = ["BOUNDARY_KEYS", "BoundarySettings", "BoundaryResult", "load_boundary_config", "with_parameter",
           "find_boundary"]

BOUNDARY_KEYS = ("parameter", "low", "high", "tolerance", "properties", "holds_at")
"""Keys of the ``[boundary]`` table."""
_FAULT_PARAMETER = re.compile(r"faults\[(\d+)\]\.(at_s|known_after_s|gain|value_n)")
_PERCEPTION_FIELDS = ("range_m", "detection_probability", "scan_period_s", "position_sigma_m", "radius_sigma_m",
                      "latency_s")


@dataclass(frozen=True)
class BoundarySettings:
    """A boundary search (the ``[boundary]`` table and the config's ``scenario``)."""

    scenario: object
    """The scenario under test (loaded)."""
    parameter: str
    """The figure searched: ``perception.FIELD``, ``controller.delay_s`` or ``faults[i].FIELD``."""
    low: float
    """Lower end of the bracket."""
    high: float
    """Upper end of the bracket, > low."""
    tolerance: float = 0.05
    """The search ends when the bracket is narrower than this, > 0."""
    properties: tuple[str, ...] = ("safety",)
    """The properties that must hold."""
    holds_at: str = "high"
    """The end of the bracket expected to hold: ``"high"`` or ``"low"``."""


@dataclass
class BoundaryResult:
    """What the bisection found."""

    settings: BoundarySettings
    """The search."""
    boundary: float | None
    """The value nearest the failing side at which the properties held (None: they held nowhere probed)."""
    failing: float | None
    """The value nearest the boundary at which a property failed (None: they held everywhere probed)."""
    probes: list[dict] = field(default_factory=list)
    """Every run: ``{value, held, margins, min_clearance_m, goal_reached}`` in the order made."""
    files: dict[str, str] = field(default_factory=dict)
    """The scenario files written: ``holds`` and ``fails`` (the two sides of the boundary)."""

    def to_dict(self) -> dict:
        """The ``boundary.json`` document."""
        s = self.settings
        return {"scenario": s.scenario.name, "parameter": s.parameter, "low": s.low, "high": s.high,
                "tolerance": s.tolerance, "properties": list(s.properties), "holds_at": s.holds_at,
                "boundary": self.boundary, "failing": self.failing, "probes": self.probes, "files": self.files}


def _number(source: str, field_name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value or abs(value) == float("inf"):
        raise ScenarioError(source, f"boundary.{field_name}", f"= {value!r} must be a finite number")
    return float(value)


def with_parameter(scenario, parameter: str, value: float, seed: int, source: str = "<boundary>"):
    """``scenario`` with the figure ``parameter`` set to ``value`` (its perception seed pinned to ``seed`` if unset)."""
    perception = scenario.perception
    if perception is not None and perception.seed is None:
        perception = dataclasses.replace(perception, seed=int(seed))
    if parameter.startswith("perception."):
        name = parameter.split(".", 1)[1]
        if name not in _PERCEPTION_FIELDS:
            raise ScenarioError(source, "boundary.parameter", f"= {parameter!r}: perception has no figure {name!r} "
                                f"(figures: {', '.join(_PERCEPTION_FIELDS)})")
        from odin_cosim.scenario.perception import PerceptionSpec

        base = perception if perception is not None else PerceptionSpec(seed=int(seed))
        return scenario.replace(perception=dataclasses.replace(base, **{name: float(value)}))
    scenario = scenario.replace(perception=perception)
    if parameter == "controller.delay_s":
        step = scenario.communication_step
        return scenario.replace(controller=scenario.controller.replace(delay_s=round(float(value) / step) * step))
    match = _FAULT_PARAMETER.fullmatch(parameter)
    if match is None:
        raise ScenarioError(source, "boundary.parameter", f"= {parameter!r} must be perception.FIELD, "
                            "controller.delay_s or faults[i].FIELD (at_s, known_after_s, gain, value_n)")
    index, name = int(match.group(1)), match.group(2)
    if index >= len(scenario.faults):
        raise ScenarioError(source, "boundary.parameter", f"= {parameter!r}: the scenario has "
                            f"{len(scenario.faults)} [[faults]] entries")
    faults = list(scenario.faults)
    faults[index] = dataclasses.replace(faults[index], **{name: float(value)})
    return scenario.replace(faults=tuple(faults))


def load_boundary_config(path: Path, data: dict) -> BoundarySettings:
    """The :class:`BoundarySettings` of a verify config file's ``scenario`` and ``[boundary]`` (validated).

    Raises
    ------
    ScenarioError
        Naming the file and the key (exit 2 from the CLI), before any run.
    """
    from odin_cosim.cosim.properties import PROPERTIES
    from odin_cosim.scenario.definition import load_scenario
    from odin_cosim.scenario.schema import check_keys, require_table

    source = str(path)
    unknown = sorted(set(data) - {"scenario", "boundary"})
    if unknown:
        raise ScenarioError(source, unknown[0], "is not a key of a boundary config (keys: scenario, [boundary])")
    if "scenario" not in data:
        raise ScenarioError(source, "scenario", "is missing (required with [boundary]): a built-in name or a file")
    name = data["scenario"]
    if not isinstance(name, str):
        raise ScenarioError(source, "scenario", f"= {name!r} must be a built-in name or a scenario file")
    candidate = Path(path).parent / name
    scenario = load_scenario(candidate if name.endswith(".toml") and candidate.exists() else name)
    table = require_table(source, "boundary", data["boundary"])
    check_keys(source, "boundary.", table, BOUNDARY_KEYS)
    for key in ("parameter", "low", "high"):
        if key not in table:
            raise ScenarioError(source, f"boundary.{key}", "is missing (required)")
    parameter = table["parameter"]
    if not isinstance(parameter, str):
        raise ScenarioError(source, "boundary.parameter", f"= {parameter!r} must be a string")
    low, high = _number(source, "low", table["low"]), _number(source, "high", table["high"])
    if not high > low:
        raise ScenarioError(source, "boundary.high", f"= {high:g} must be > low = {low:g}")
    tolerance = _number(source, "tolerance", table.get("tolerance", BoundarySettings.tolerance))
    if not tolerance > 0:
        raise ScenarioError(source, "boundary.tolerance", f"= {tolerance:g} must be > 0")
    properties = table.get("properties", list(BoundarySettings.properties))
    if not isinstance(properties, list) or not properties or any(p not in PROPERTIES for p in properties):
        raise ScenarioError(source, "boundary.properties", f"= {properties!r} must be a non-empty list of "
                            f"{', '.join(PROPERTIES)}")
    holds_at = table.get("holds_at", BoundarySettings.holds_at)
    if holds_at not in ("high", "low"):
        raise ScenarioError(source, "boundary.holds_at", f"= {holds_at!r} must be 'high' or 'low'")
    for value in (low, high):  # every probe is a valid scenario: checked at both ends before any run
        try:
            with_parameter(scenario, parameter, value, 0, source)
        except ScenarioError as exc:
            if exc.source == source:
                raise
            raise ScenarioError(source, "boundary", f"{parameter} = {value:g} makes an invalid scenario: "
                                f"{exc.field} {exc.problem}") from None
    return BoundarySettings(scenario, parameter, low, high, tolerance, tuple(properties), holds_at)


def _probe(settings: BoundarySettings, value: float, seed: int, requirements):
    from odin_cosim.cosim.master import run_scenario
    from odin_cosim.cosim.properties import evaluate_all

    scenario = with_parameter(settings.scenario, settings.parameter, value, seed)
    result = run_scenario(scenario)
    verdicts = evaluate_all(result, requirements)
    held = result.error is None and all(verdicts[p].held for p in settings.properties)
    m = result.metrics
    record = {"value": value, "held": held, "margins": {p: verdicts[p].margin for p in settings.properties},
              "min_clearance_m": m.get("min_clearance_m"), "goal_reached": m.get("goal_reached"),
              "error": None if result.error is None else result.error.get("message")}
    return record, result


def find_boundary(settings: BoundarySettings, requirements, *, seed: int = 0, out_dir: Path | None = None,
                  progress=None) -> BoundaryResult:
    """Bisect ``settings.parameter`` between ``low`` and ``high`` for where ``settings.properties`` start to hold.

    Parameters
    ----------
    settings : BoundarySettings
        The search.
    requirements : Requirements
        What the runs are judged against.
    seed : int
        The perception seed of a scenario without its own.
    out_dir : Path, optional
        Where to write ``boundary-holds.toml`` and ``boundary-fails.toml`` (the two sides).
    progress : callable, optional
        Called with each probe's record.
    """
    result = BoundaryResult(settings, None, None)
    runs = {}

    def probe(value):
        record, run = _probe(settings, value, seed, requirements)
        result.probes.append(record)
        runs[value] = run
        if progress is not None:
            progress(record)
        return record["held"]

    good, bad = (settings.high, settings.low) if settings.holds_at == "high" else (settings.low, settings.high)
    if not probe(good):
        result.failing = good  # nothing to bisect: the end expected to hold fails
    elif probe(bad):
        result.boundary = bad  # it holds over the whole bracket
    else:
        while abs(good - bad) > settings.tolerance:
            mid = 0.5 * (good + bad)
            if probe(mid):
                good = mid
            else:
                bad = mid
        result.boundary, result.failing = good, bad
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        for side, value in (("holds", result.boundary), ("fails", result.failing)):
            if value is None:
                continue
            scenario = runs[value].scenario.replace(name=f"{settings.scenario.name}-boundary-{side}")
            path = out_dir / f"boundary-{side}.toml"
            header = (f"# {settings.parameter} = {value:.6g}: the properties {', '.join(settings.properties)} "
                      f"{'hold' if side == 'holds' else 'fail'} (odin-cosim verify --method bisection, seed {seed}).\n"
                      f"# Replay it with: odin-cosim run {path}\n")
            from odin_cosim.files import atomic_write_text

            atomic_write_text(path, header + scenario.to_toml())
            result.files[side] = str(path)
    return result
