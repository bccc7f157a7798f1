"""Seeded random obstacle fields: scenario ``i`` of a campaign is a pure function of ``(seed, i)``.

:func:`random_field` draws one scenario table from the one random-field
generator, :mod:`odin_cosim.scenario.fields` (the space is described there),
with numpy's :class:`~numpy.random.Generator` seeded from
``SeedSequence([seed, i])``, so the same campaign gives the same scenarios on
any number of workers and in any order.  It is the space of the hypothesis
strategies (:mod:`odin_cosim.verify.strategies`), widened as issue 8 asks: both
plant presets, starts away from the origin and 0-10 obstacles drawn from one
budget of candidates for the whole field.  Shared defaults come from
:class:`~odin_cosim.verify.strategies.FieldSettings` where the two agree.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from odin_cosim.model.parameters import HULL_RADIUS, PRESETS
from odin_cosim.scenario.fields import (
    LATERAL_MARGIN_M,
    NumpyDraws,
    admissible,
    beside_path,
    current_velocity,
    draw_path,
    mismatch_parameters,
    polyline,
)
from odin_cosim.verify.currents import current_bound
from odin_cosim.verify.strategies import FieldSettings

__all__ = ["RandomFieldSettings", "FIELD_KEYS", "random_field", "draw_rng"]

_BASE = FieldSettings()
_ATTEMPTS_PER_OBSTACLE = 6
"""Candidates drawn per wanted obstacle before a crowded field settles for fewer."""


@dataclass(frozen=True)
class RandomFieldSettings:
    """Shape of the random fields (the ``[fields]`` table of a campaign file; defaults in one place)."""

    vehicles: tuple[str, ...] = ("paper", "hydro")
    """Plant presets drawn from (uniformly); the prediction model is the same preset."""
    min_waypoints: int = _BASE.min_waypoints
    """Fewest waypoints of a path."""
    max_waypoints: int = _BASE.max_waypoints
    """Most waypoints of a path."""
    box_m: float = _BASE.box_m
    """Half-width of the cube the waypoints after the first are drawn from, around the start (m)."""
    start_box_m: float = _BASE.box_m
    """Half-width of the cube around the origin the start is drawn from (m); 0 starts at the origin."""
    min_leg_m: float = _BASE.min_leg_m
    """Shortest distance between consecutive waypoints (m)."""
    min_obstacles: int = 0
    """Fewest obstacles of a field (a target: candidates that crowd the others or an endpoint are redrawn a few times)."""
    max_obstacles: int = 10
    """Most obstacles in a field."""
    min_radius_m: float = _BASE.min_radius_m
    """Smallest obstacle radius (m)."""
    max_radius_m: float = _BASE.max_radius_m
    """Largest obstacle radius (m)."""
    endpoint_clearance_m: float = _BASE.endpoint_clearance_m
    """Hull clearance from the start and the goal to every obstacle (m)."""
    passage_m: float = _BASE.passage_m
    """Smallest gap between two obstacle surfaces (m)."""
    current_probability: float = 0.5
    """Probability that a field has an ocean current."""
    current_force_fraction: float = _BASE.current_force_fraction
    """Share of the plant's thrust (weakest horizontal direction) the strongest drawn current may take
    while the vehicle makes its path speed against it (:func:`~odin_cosim.verify.currents.current_bound`)."""
    max_current_mps: float | None = None
    """A fixed cap on the current speed (m/s); None: only the bound from ``current_force_fraction``."""
    mismatch_probability: float = 0.5
    """Probability that the plant's mass, added mass and damping differ from the model's."""
    mismatch: float = _BASE.mismatch
    """Relative plant/model mismatch of mass, added mass and damping (+-)."""
    speeds: tuple[float, ...] = (0.3, 0.4, 0.5)
    """Path speeds drawn from (m/s)."""
    slack_time_s: float = _BASE.slack_time_s
    """Time beyond the reference's arrival at the goal (s)."""
    duration_s: float | None = None
    """A fixed duration of every run (s), e.g. for short test campaigns; None: the reference's end time plus the slack."""

    def __post_init__(self) -> None:
        _check_settings(self)

    def to_dict(self) -> dict:
        """The settings as a JSON/TOML table (None values left out)."""
        out = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is not None:
                out[f.name] = list(value) if isinstance(value, tuple) else value
        return out


FIELD_KEYS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(RandomFieldSettings))
"""Keys a ``[fields]`` table may hold."""


def _check_settings(s: RandomFieldSettings) -> None:
    """Raise ValueError naming the key and quoting the value (the spec turns it into a file message)."""

    def number(name, *, gt=None, ge=None, le=None, optional=False):
        value = getattr(s, name)
        if value is None and optional:
            return
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f"{name} = {value!r} must be a finite number")
        if gt is not None and not value > gt:
            raise ValueError(f"{name} = {value!r} must be > {gt:g}")
        if ge is not None and not value >= ge:
            raise ValueError(f"{name} = {value!r} must be >= {ge:g}")
        if le is not None and not value <= le:
            raise ValueError(f"{name} = {value!r} must be <= {le:g}")

    def integer(name, ge):
        value = getattr(s, name)
        if isinstance(value, bool) or not isinstance(value, int) or value < ge:
            raise ValueError(f"{name} = {value!r} must be an integer >= {ge}")

    if not isinstance(s.vehicles, tuple) or not s.vehicles or any(v not in PRESETS for v in s.vehicles):
        raise ValueError(f"vehicles = {list(s.vehicles) if isinstance(s.vehicles, tuple) else s.vehicles!r} "
                         f"must be a non-empty array of presets ({', '.join(map(repr, PRESETS))})")
    def ordered(low, high):
        if getattr(s, high) < getattr(s, low):
            raise ValueError(f"{high} = {getattr(s, high)!r} must be >= {low} = {getattr(s, low)!r}")

    integer("min_waypoints", 2)
    integer("max_waypoints", 2)
    ordered("min_waypoints", "max_waypoints")
    number("box_m", gt=0)
    number("start_box_m", ge=0)
    number("min_leg_m", gt=0)
    integer("min_obstacles", 0)
    integer("max_obstacles", 0)
    ordered("min_obstacles", "max_obstacles")
    number("min_radius_m", gt=0)
    number("max_radius_m", gt=0)
    ordered("min_radius_m", "max_radius_m")
    number("endpoint_clearance_m", ge=0)
    number("passage_m", ge=0)
    number("current_probability", ge=0, le=1)
    number("current_force_fraction", gt=0, le=1)
    number("max_current_mps", ge=0, optional=True)
    number("mismatch_probability", ge=0, le=1)
    number("mismatch", ge=0, le=0.9)
    if not isinstance(s.speeds, tuple) or not s.speeds or any(
        isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0) for v in s.speeds
    ):
        raise ValueError(f"speeds = {s.speeds!r} must be a non-empty array of numbers > 0")
    number("slack_time_s", ge=0)
    number("duration_s", gt=0, optional=True)


def draw_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of scenario ``index`` of a campaign with ``seed`` (independent streams)."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed={seed!r} must be an integer >= 0")
    if isinstance(index, bool) or not isinstance(index, int) or index < 0:
        raise ValueError(f"index={index!r} must be an integer >= 0")
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, index])))


def _path(draws: NumpyDraws, cfg: RandomFieldSettings) -> np.ndarray:
    n = draws.integer(cfg.min_waypoints, cfg.max_waypoints)
    start = np.round(draws.uniforms(-cfg.start_box_m, cfg.start_box_m, 3), 3) if cfg.start_box_m > 0 else np.zeros(3)
    return draw_path(draws, n, start, cfg.box_m, cfg.min_leg_m, centre=start, keep_legs_after_rounding=True)


def _obstacles(draws: NumpyDraws, waypoints: np.ndarray, cfg: RandomFieldSettings) -> list[tuple]:
    """Up to the drawn count of obstacles, from a budget of candidates shared by the whole field."""
    _, cum = polyline(waypoints)
    length = float(cum[-1])
    keep_free = (waypoints[0], waypoints[-1])
    placed: list[tuple[np.ndarray, float]] = []
    n = draws.integer(cfg.min_obstacles, cfg.max_obstacles)
    for _ in range(_ATTEMPTS_PER_OBSTACLE * n):
        if len(placed) == n:
            break
        radius = draws.uniform(cfg.min_radius_m, cfg.max_radius_m)
        s = draws.uniform(0.0, 1.0) * length
        lateral = draws.uniform(0.0, radius + HULL_RADIUS + LATERAL_MARGIN_M)
        angle = draws.uniform(0.0, 2.0 * np.pi)
        center = beside_path(waypoints, s, lateral, angle)
        radius = round(radius, 3)
        if admissible(center, radius, keep_free, placed, cfg.endpoint_clearance_m, cfg.passage_m):
            placed.append((center, radius))
    return placed


def random_field(seed: int, index: int, settings: RandomFieldSettings | None = None, *, name: str = "field") -> dict:
    """Scenario ``index`` of a random-field campaign, as a scenario-file table (no ``[controller]``).

    Parameters
    ----------
    seed : int
        The campaign seed, >= 0.
    index : int
        The scenario's index, >= 0.
    settings : RandomFieldSettings, optional
        The space drawn from (default: :class:`RandomFieldSettings`).
    name : str
        The scenario's name.

    Returns
    -------
    dict
        A table :func:`~odin_cosim.scenario.definition.scenario_from_dict` accepts;
        the same ``(seed, index, settings)`` always gives the same table.
    """
    from odin_cosim.control.reference import ReferencePath
    from odin_cosim.cosim.loading import scenario_from_dict

    cfg = settings if settings is not None else RandomFieldSettings()
    if not isinstance(cfg, RandomFieldSettings):
        raise TypeError(f"settings={settings!r} must be RandomFieldSettings")
    rng = draw_rng(seed, index)
    draws = NumpyDraws(rng)
    vehicle = draws.choice(cfg.vehicles)
    waypoints = _path(draws, cfg)
    field = _obstacles(draws, waypoints, cfg)
    speed = float(draws.choice(cfg.speeds))
    has_current = bool(rng.uniform() < cfg.current_probability)
    heading, magnitude_u = draws.uniforms(0.0, 1.0, 2)
    has_mismatch = bool(rng.uniform() < cfg.mismatch_probability)
    mismatch_draws = NumpyDraws(rng.spawn(1)[0])
    data = {
        "name": name,
        "duration": 1.0,
        "vehicle": vehicle,
        "seed": int(seed),
        "path": {"waypoints": waypoints.tolist(), "speed": speed},
        "obstacles": [{"center": c.tolist(), "radius": r} for c, r in field],
        "current": {"velocity": [0.0, 0.0, 0.0]},
    }
    if has_current:
        top = current_bound(PRESETS[vehicle], path_speed=speed, force_fraction=cfg.current_force_fraction)
        if cfg.max_current_mps is not None:
            top = min(top, cfg.max_current_mps)
        data["current"] = {"velocity": current_velocity(float(heading) * 2.0 * np.pi, float(magnitude_u) * top)}
    if has_mismatch and cfg.mismatch > 0:
        factors = mismatch_draws.uniforms(1.0 - cfg.mismatch, 1.0 + cfg.mismatch, 3)
        data["vehicle_parameters"] = mismatch_parameters(vehicle, *factors, drop_zero=True)
    if cfg.duration_s is not None:
        data["duration"] = float(cfg.duration_s)
    else:
        scenario = scenario_from_dict(data, source=f"<random field {seed}/{index}>")
        end_time = ReferencePath.from_scenario(scenario).end_time
        data["duration"] = float(np.ceil(end_time + cfg.slack_time_s))
    return data
