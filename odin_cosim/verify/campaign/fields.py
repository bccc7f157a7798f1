"""Seeded random obstacle fields: scenario ``i`` of a campaign is a pure function of ``(seed, i)``.

:func:`random_field` draws one scenario table with numpy's
:class:`~numpy.random.Generator` seeded from ``SeedSequence([seed, i])``, so
the same campaign gives the same scenarios on any number of workers and in
any order.  The space is the one of the hypothesis strategies in
:mod:`odin_cosim.verify.strategies` (paths of 2-4 waypoints in a cube,
non-overlapping spheres on or beside the path, start and goal kept free,
an optional current, an optional plant/model mismatch), widened as issue 8
asks: both plant presets, currents up to what the thrusters can hold while
the vehicle makes its path speed against them (the strategies' bound,
:func:`odin_cosim.verify.currents.current_bound`), starts away from the
origin and 0-10 obstacles.  Shared defaults come from
:class:`~odin_cosim.verify.strategies.FieldSettings` where the two agree.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from odin_cosim.model.parameters import HULL_RADIUS, PRESETS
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
    integer("min_waypoints", 2)
    integer("max_waypoints", 2)
    if s.max_waypoints < s.min_waypoints:
        raise ValueError(f"max_waypoints = {s.max_waypoints!r} must be >= min_waypoints = {s.min_waypoints!r}")
    number("box_m", gt=0)
    number("start_box_m", ge=0)
    number("min_leg_m", gt=0)
    integer("min_obstacles", 0)
    integer("max_obstacles", 0)
    if s.max_obstacles < s.min_obstacles:
        raise ValueError(f"max_obstacles = {s.max_obstacles!r} must be >= min_obstacles = {s.min_obstacles!r}")
    number("min_radius_m", gt=0)
    number("max_radius_m", gt=0)
    if s.max_radius_m < s.min_radius_m:
        raise ValueError(f"max_radius_m = {s.max_radius_m!r} must be >= min_radius_m = {s.min_radius_m!r}")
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


def _polyline(waypoints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    legs = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
    return legs, np.concatenate([[0.0], np.cumsum(legs)])


def _point_on(waypoints: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray]:
    legs, cum = _polyline(waypoints)
    i = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(legs) - 1))
    direction = (waypoints[i + 1] - waypoints[i]) / legs[i]
    return waypoints[i] + direction * (s - cum[i]), direction


def _path(rng: np.random.Generator, cfg: RandomFieldSettings) -> np.ndarray:
    n = int(rng.integers(cfg.min_waypoints, cfg.max_waypoints + 1))
    start = np.round(rng.uniform(-cfg.start_box_m, cfg.start_box_m, 3), 3) if cfg.start_box_m > 0 else np.zeros(3)
    points = [start]
    for _ in range(n - 1):
        nxt = start + rng.uniform(-cfg.box_m, cfg.box_m, 3)
        d = nxt - points[-1]
        norm = float(np.linalg.norm(d))
        if norm < cfg.min_leg_m:  # push it out along the drawn direction (or +x) to the minimum leg
            d = d / norm if norm > 1e-9 else np.array([1.0, 0.0, 0.0])
            nxt = points[-1] + d * cfg.min_leg_m
        nxt = np.round(nxt, 3)
        if np.linalg.norm(nxt - points[-1]) < cfg.min_leg_m - 1e-3:  # rounding: stay a proper leg
            nxt = np.round(points[-1] + (nxt - points[-1]) * 1.01, 3)
        points.append(nxt)
    return np.array(points)


def _obstacles(rng: np.random.Generator, waypoints: np.ndarray, cfg: RandomFieldSettings) -> list[tuple]:
    _, cum = _polyline(waypoints)
    length = float(cum[-1])
    start, goal = waypoints[0], waypoints[-1]
    placed: list[tuple[np.ndarray, float]] = []
    n = int(rng.integers(cfg.min_obstacles, cfg.max_obstacles + 1))
    for _ in range(_ATTEMPTS_PER_OBSTACLE * n):
        if len(placed) == n:
            break
        radius = float(rng.uniform(cfg.min_radius_m, cfg.max_radius_m))
        s = float(rng.uniform(0.0, 1.0)) * length
        lateral = float(rng.uniform(0.0, radius + HULL_RADIUS + 0.3))
        angle = float(rng.uniform(0.0, 2.0 * np.pi))
        point, direction = _point_on(waypoints, s)
        helper = np.array([0.0, 0.0, 1.0]) if abs(direction[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        e1 = np.cross(direction, helper)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(direction, e1)
        center = np.round(point + lateral * (np.cos(angle) * e1 + np.sin(angle) * e2), 3)
        radius = round(radius, 3)
        need = radius + HULL_RADIUS + cfg.endpoint_clearance_m
        if np.linalg.norm(center - start) < need or np.linalg.norm(center - goal) < need:
            continue
        if any(np.linalg.norm(center - c) - radius - r < cfg.passage_m for c, r in placed):
            continue
        placed.append((center, radius))
    return placed


def _mismatch(rng: np.random.Generator, vehicle: str, spread: float) -> dict[str, float]:
    base = PRESETS[vehicle]
    mass, added, damping = rng.uniform(1.0 - spread, 1.0 + spread, 3)
    out = {"mass": base.mass * mass, "buoyancy": base.buoyancy * mass}  # stays neutrally buoyant
    for axis in ("x", "y", "z"):
        out[f"added_mass_{axis}"] = getattr(base, f"added_mass_{axis}") * added
    for axis in ("x", "y", "z", "roll", "pitch", "yaw"):
        out[f"damping_linear_{axis}"] = getattr(base, f"damping_linear_{axis}") * damping
        out[f"damping_quadratic_{axis}"] = getattr(base, f"damping_quadratic_{axis}") * damping
    return {k: round(float(v), 6) for k, v in out.items() if getattr(base, k) != 0}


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
    from odin_cosim.scenario.definition import scenario_from_dict

    cfg = settings if settings is not None else RandomFieldSettings()
    if not isinstance(cfg, RandomFieldSettings):
        raise TypeError(f"settings={settings!r} must be RandomFieldSettings")
    rng = draw_rng(seed, index)
    vehicle = cfg.vehicles[int(rng.integers(len(cfg.vehicles)))]
    waypoints = _path(rng, cfg)
    field = _obstacles(rng, waypoints, cfg)
    speed = float(cfg.speeds[int(rng.integers(len(cfg.speeds)))])
    has_current = bool(rng.uniform() < cfg.current_probability)
    heading, magnitude_u = rng.uniform(0.0, 1.0, 2)
    has_mismatch = bool(rng.uniform() < cfg.mismatch_probability)
    mismatch_rng = rng.spawn(1)[0]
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
        magnitude = float(magnitude_u) * top
        angle = float(heading) * 2.0 * np.pi
        data["current"] = {"velocity": [round(magnitude * math.cos(angle), 4), round(magnitude * math.sin(angle), 4), 0.0]}
    if has_mismatch and cfg.mismatch > 0:
        data["vehicle_parameters"] = _mismatch(mismatch_rng, vehicle, cfg.mismatch)
    if cfg.duration_s is not None:
        data["duration"] = float(cfg.duration_s)
    else:
        scenario = scenario_from_dict(data, source=f"<random field {seed}/{index}>")
        end_time = ReferencePath.from_scenario(scenario).end_time
        data["duration"] = float(np.ceil(end_time + cfg.slack_time_s))
    return data
