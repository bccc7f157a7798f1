"""Hypothesis strategies for waypoint paths, obstacle fields and whole scenarios.

The strategies draw from the one random-field generator,
:mod:`odin_cosim.scenario.fields` (the space is described there), through
hypothesis (:class:`~odin_cosim.scenario.fields.HypothesisDraws`), so a search
seed fixes every example and failing examples shrink.  What the verification
adds to that space (see ``docs/verification.md``): both plant presets with
the prediction model of the same preset; paths of 2-4 waypoints in a 12 m
cube with legs of 3 m or more; where scenario files have a ``[start]`` table
the first waypoint is away from the origin and the vehicle may start off its
path, otherwise the path starts at the origin, where the plant starts; 0-10
obstacles, the k-th of n in the k-th n-th of the path.  Defaults are in
:class:`FieldSettings`.

Every example becomes an ordinary :class:`~odin_cosim.scenario.definition.Scenario`
through the same validation as a scenario file.  The strategies are thin: the
plain builders (:func:`build_scenario`, :func:`build_path`,
:func:`build_obstacle_field`) do the work, on hypothesis' draws here and on a
vector's in :mod:`odin_cosim.verify.parameterization` (the optimizers' fixed
parameterization of the same space).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from hypothesis import strategies as st

from odin_cosim.control.reference import ReferencePath
from odin_cosim.scenario.requirements import Requirements
from odin_cosim.cosim.loading import scenario_from_dict
from odin_cosim.errors import ScenarioError
from odin_cosim.model.parameters import HULL_RADIUS, PRESETS, preset
from odin_cosim.scenario import fields as random_fields
from odin_cosim.scenario.fields import HypothesisDraws, unit_or_x
from odin_cosim.verify.currents import current_bound
from odin_cosim.verify.world_space import WORLD_BLOCK_SIZE, WorldDraws

__all__ = [
    "FieldSettings",
    "BLOCK_SIZES",
    "PATH_SPEEDS",
    "build_path",
    "build_obstacle_field",
    "build_scenario",
    "timed",
    "waypoint_paths",
    "obstacle_fields",
    "scenarios",
    "SCENARIO_HAS_REQUIREMENTS",
    "SCENARIO_HAS_START",
]


@dataclass(frozen=True)
class FieldSettings:
    """Shape of the generated scenarios (defaults in one place)."""

    vehicles: tuple[str, ...] = ("paper", "hydro")
    """Plant presets drawn from (the prediction model uses the same preset)."""
    min_waypoints: int = 2
    """Fewest waypoints of a path."""
    max_waypoints: int = 4
    """Most waypoints of a path."""
    box_m: float = 6.0
    """Half-width of the cube waypoints, the first one included, are drawn from (m)."""
    min_leg_m: float = 3.0
    """Shortest distance between consecutive waypoints (m): room for obstacles between start and goal."""
    max_start_offset_m: float = 1.0
    """Largest distance of the start from the first waypoint (m), where scenarios have ``[start]``."""
    max_obstacles: int = 10
    """Most obstacles in a field."""
    min_radius_m: float = 0.2
    """Smallest obstacle radius (m)."""
    max_radius_m: float = 0.8
    """Largest obstacle radius (m)."""
    endpoint_clearance_m: float = 0.8
    """Hull clearance from the start and the goal to every obstacle (m).

    A property of the field, not of the controller under test."""
    passage_m: float = 1.0
    """Smallest gap between two obstacle surfaces (m): the hull with a margin fits through."""
    current_force_fraction: float = 0.8
    """Share of the thrust (weakest horizontal direction) the strongest drawn current may take
    while the vehicle makes its path speed against it; the rest is left for manoeuvring."""
    max_current_mps: float | None = None
    """A fixed cap on the current speed (m/s); None: computed per plant and thrust limit."""
    mismatch: float = 0.2
    """Relative plant/model mismatch of mass, added mass and damping (+-)."""
    slack_time_s: float = 12.0
    """Time beyond the reference's arrival at the goal (s)."""
    world: WorldDraws | None = None
    """What each example draws of the world (a verify config's ``[world]``, :mod:`odin_cosim.verify.world_space`);
    None: nothing (every obstacle known, every thruster working)."""

    def __post_init__(self) -> None:
        unknown = [v for v in self.vehicles if v not in PRESETS]
        if not self.vehicles or unknown:
            raise ValueError(f"vehicles={self.vehicles!r} must name presets from {sorted(PRESETS)}")
        if not 2 <= self.min_waypoints <= self.max_waypoints:
            raise ValueError(
                f"min_waypoints={self.min_waypoints!r}, max_waypoints={self.max_waypoints!r}: need 2 <= min <= max"
            )
        if not 0 <= self.max_obstacles:
            raise ValueError(f"max_obstacles={self.max_obstacles!r} must be >= 0")
        if not 0 < self.min_radius_m <= self.max_radius_m:
            raise ValueError(f"min_radius_m={self.min_radius_m!r}, max_radius_m={self.max_radius_m!r}: need 0 < min <= max")
        for name in ("box_m", "min_leg_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}={getattr(self, name)!r} must be > 0")
        if not 0 < self.current_force_fraction <= 1:
            raise ValueError(f"current_force_fraction={self.current_force_fraction!r} must be in (0, 1]")
        if self.max_current_mps is not None and not self.max_current_mps >= 0:
            raise ValueError(f"max_current_mps={self.max_current_mps!r} must be >= 0")


def _accepts(table: str, value) -> bool:
    """Whether scenario files take the ``[table]`` (tables other helpers add while this one runs)."""
    try:
        scenario_from_dict(
            {"name": "probe", "duration": 1.0, "path": {"waypoints": [[0, 0, 0], [1, 0, 0]]}, table: value}
        )
    except (ScenarioError, TypeError):
        return False
    return True


SCENARIO_HAS_REQUIREMENTS = _accepts("requirements", {"min_clearance_m": 0.2})
"""Whether scenario files carry a ``[requirements]`` table (then examples carry theirs)."""
SCENARIO_HAS_START = _accepts("start", {"position": [0.0, 0.0, 0.0]})
"""Whether scenario files carry a ``[start]`` table (then examples may start off the path)."""


_PLACEMENT_TRIES = 3
"""Candidates drawn for one obstacle before it is left out (crowding, an endpoint too near)."""

# ---------------------------------------------------------------------------
# the builders: plain functions of a source of draws (hypothesis, or a vector in [0, 1]^D)


def build_path(draws, settings: FieldSettings | None = None, *, from_origin: bool | None = None) -> np.ndarray:
    """A path of ``min_waypoints..max_waypoints`` waypoints in a cube, legs at least ``min_leg_m`` long.

    Parameters
    ----------
    draws : HypothesisDraws or VectorDraws
        The source of every value (see :mod:`odin_cosim.scenario.fields`).
    settings : FieldSettings, optional
    from_origin : bool, optional
        The first waypoint is the origin instead of drawn in the cube; the
        default (None) is ``not SCENARIO_HAS_START``.
    """
    cfg = settings or FieldSettings()
    if from_origin is None:
        from_origin = not SCENARIO_HAS_START
    draws.begin("path")
    n = draws.integer(cfg.min_waypoints, cfg.max_waypoints)
    first = np.zeros(3) if from_origin else draws.uniforms(-cfg.box_m, cfg.box_m, 3)
    return random_fields.draw_path(draws, n, first, cfg.box_m, cfg.min_leg_m)


def build_obstacle_field(draws, waypoints: np.ndarray, settings: FieldSettings | None = None, start=None) -> list:
    """``0..max_obstacles`` non-overlapping spheres near the path, start, first waypoint and goal free.

    Returns a list of ``(center, radius)``; see :func:`obstacle_fields`.
    """
    cfg = settings or FieldSettings()
    _, cum = random_fields.polyline(waypoints)
    length = float(cum[-1])
    draws.begin("obstacle_count")
    n = draws.integer(0, cfg.max_obstacles)
    placed: list[tuple[np.ndarray, float]] = []
    keep_free = [waypoints[0], waypoints[-1]] + ([np.asarray(start, dtype=float)] if start is not None else [])
    for k in range(n):
        draws.begin("obstacle", k)
        for _ in range(_PLACEMENT_TRIES):
            radius = draws.uniform(cfg.min_radius_m, cfg.max_radius_m)
            # the k-th obstacle in the k-th n-th of the path, so that a crowded field spreads along it
            s = (k + draws.uniform(0.0, 1.0)) / n * length
            lateral = draws.uniform(0.0, radius + HULL_RADIUS + random_fields.LATERAL_MARGIN_M)
            center = random_fields.beside_path(waypoints, s, lateral, draws.uniform(0.0, 2.0 * np.pi))
            if random_fields.admissible(center, radius, keep_free, placed, cfg.endpoint_clearance_m, cfg.passage_m):
                placed.append((center, round(radius, 3)))
                break
    return placed


BLOCK_SIZES = {
    "vehicle": lambda cfg: 1,
    "path": lambda cfg: 1 + 3 * cfg.max_waypoints,
    "start": lambda cfg: 5,
    "obstacle_count": lambda cfg: 1,
    "obstacle": lambda cfg: 4 * _PLACEMENT_TRIES,
    "speed": lambda cfg: 1,
    "current": lambda cfg: 3,
    "mismatch": lambda cfg: 4,
    "world": lambda cfg: 0 if cfg.world is None else WORLD_BLOCK_SIZE,
}
"""Most draws of each part of a scenario (of one item: ``"obstacle"`` is repeated ``max_obstacles`` times),
in the order :func:`build_scenario` draws them."""

PATH_SPEEDS = (0.3, 0.4, 0.5)
"""The path speeds drawn from (m/s)."""


def _thrust_limit(controller: dict) -> float | None:
    value = controller.get("thrust_limit")
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0 else None


def timed(scenario, settings: FieldSettings | None = None):
    """``scenario`` with its duration set to the reference's end time plus ``settings.slack_time_s``, rounded up."""
    cfg = settings or FieldSettings()
    # the spline is longer than the polyline and slows near obstacles: time it exactly
    end_time = ReferencePath.from_scenario(scenario).end_time
    return scenario.replace(duration=float(np.ceil(end_time + cfg.slack_time_s)))


def build_scenario(
    draws,
    controller: dict | None = None,
    *,
    vehicle: str | None = None,
    with_current: bool = True,
    with_mismatch: bool = True,
    settings: FieldSettings | None = None,
    requirements: Requirements | None = None,
    path=None,
    field=None,
    source: str = "<hypothesis example>",
):
    """A whole scenario from ``draws``: plant preset, path, start, obstacle field, current, plant/model mismatch.

    The one builder of the verification's scenario space: :func:`scenarios`
    calls it with hypothesis' draws, the optimizers
    (:mod:`odin_cosim.verify.parameterization`) with a vector's.

    Parameters
    ----------
    draws : HypothesisDraws or VectorDraws
    controller, vehicle, with_current, with_mismatch, settings, requirements
        As for :func:`scenarios`.
    path : callable, optional
        ``path() -> waypoints``; default :func:`build_path` on ``draws`` (the
        strategy passes its nested :func:`waypoint_paths`).
    field : callable, optional
        ``field(waypoints, start) -> [(center, radius), ...]``; default
        :func:`build_obstacle_field` on ``draws``.
    source : str
        Named in the message should the drawn table be rejected.
    """
    cfg = settings or FieldSettings()
    controller = dict(controller or {})
    draws.begin("vehicle")
    if vehicle is None:
        vehicle = draws.choice(cfg.vehicles)
    elif vehicle not in PRESETS:
        raise ValueError(f"vehicle={vehicle!r} is unknown; choose one of {sorted(PRESETS)}")
    waypoints = path() if path is not None else build_path(draws, cfg)
    start = None
    draws.begin("start")
    if SCENARIO_HAS_START and cfg.max_start_offset_m > 0 and draws.boolean():
        direction = unit_or_x(np.array([draws.uniform(-1.0, 1.0) for _ in range(3)]))
        start = np.round(waypoints[0] + direction * draws.uniform(0.0, cfg.max_start_offset_m), 3)
    obstacles = field(waypoints, start) if field is not None else build_obstacle_field(draws, waypoints, cfg, start)
    # a start within the controller's d_safe of an obstacle is bad input: drop such obstacles
    d_safe = controller.get("d_safe")
    if isinstance(d_safe, (int, float)) and not isinstance(d_safe, bool):
        origin = waypoints[0] if start is None else start
        obstacles = [
            (c, r) for c, r in obstacles if np.linalg.norm(c - origin) - r - random_fields.KEEP_CLEAR_RADIUS > d_safe
        ]
    draws.begin("speed")
    speed = draws.choice(list(PATH_SPEEDS))
    data = {
        "name": "verify-example",
        "duration": 1.0,  # replaced below: the reference's end time plus the slack
        "vehicle": vehicle,
        "path": {"waypoints": waypoints.tolist(), "speed": speed},
        "obstacles": [{"center": c.tolist(), "radius": r} for c, r in obstacles],
        "controller": controller,
    }
    if start is not None:
        data["start"] = {"position": start.tolist()}
    draws.begin("current")
    if with_current and draws.boolean():
        bound = current_bound(
            preset(vehicle), _thrust_limit(controller), path_speed=speed, force_fraction=cfg.current_force_fraction
        )
        if cfg.max_current_mps is not None:
            bound = min(bound, cfg.max_current_mps)
        heading = draws.uniform(0.0, 2.0 * np.pi)
        data["current"] = {"velocity": random_fields.current_velocity(heading, draws.uniform(0.0, 1.0) * bound)}
    draws.begin("mismatch")
    if with_mismatch and draws.boolean():
        factors = [draws.uniform(1.0 - cfg.mismatch, 1.0 + cfg.mismatch) for _ in range(3)]
        data["vehicle_parameters"] = random_fields.mismatch_parameters(vehicle, *factors)
    if cfg.world is not None:  # the sonar's seed and figures, a thruster fault: written into the example
        draws.begin("world")
        data.update(cfg.world.tables(draws))
    if requirements is not None and SCENARIO_HAS_REQUIREMENTS:
        data["requirements"] = requirements.to_dict()
    return timed(scenario_from_dict(data, source=source), cfg)


# ---------------------------------------------------------------------------
# the hypothesis strategies: the builders on hypothesis' draws, nested as before (the same seed, the same examples)


@st.composite
def waypoint_paths(draw, settings: FieldSettings | None = None, *, from_origin: bool | None = None) -> np.ndarray:
    """A path of 2..max_waypoints waypoints in a cube, legs at least ``min_leg_m`` long.

    The first waypoint is drawn in the cube too (it shrinks toward the
    origin), unless ``from_origin``: then it is the origin.  The default
    (None) is ``not SCENARIO_HAS_START``: without a ``[start]`` table the
    plant starts at the origin, and a path elsewhere would begin with an
    error of several metres that no controller can track away.
    """
    return build_path(HypothesisDraws(draw), settings, from_origin=from_origin)


@st.composite
def obstacle_fields(draw, waypoints: np.ndarray, settings: FieldSettings | None = None, start=None):
    """0..max_obstacles non-overlapping spheres near the path; start, first waypoint and goal free.

    Returns a list of ``(center, radius)``.  The k-th of n obstacles lies in
    the k-th n-th of the path.  A candidate that would overlap another
    obstacle or crowd an endpoint is drawn again (up to three times), then
    left out; shrinking removes obstacles and moves them toward the path.  ``start`` is the vehicle's
    start position when it differs from the first waypoint.
    """
    return build_obstacle_field(HypothesisDraws(draw), waypoints, settings, start)


@st.composite
def scenarios(
    draw,
    controller: dict | None = None,
    *,
    vehicle: str | None = None,
    with_current: bool = True,
    with_mismatch: bool = True,
    settings: FieldSettings | None = None,
    requirements: Requirements | None = None,
):
    """A whole scenario: plant preset, path, start, obstacle field, current, plant/model mismatch.

    Parameters
    ----------
    controller : dict, optional
        A ``[controller]`` table applied to every example (e.g. from ``--config``).
    vehicle : str, optional
        Plant and model preset of every example; None draws from ``settings.vehicles``.
    with_current, with_mismatch : bool
        Draw the optional dimensions.
    settings : FieldSettings, optional
    requirements : Requirements, optional
        Written into the scenario's ``[requirements]`` table (where the
        scenario format has one), so that the scenario file says what it is
        judged against.
    """
    cfg = settings or FieldSettings()
    return build_scenario(
        HypothesisDraws(draw), controller, vehicle=vehicle, with_current=with_current, with_mismatch=with_mismatch,
        settings=cfg, requirements=requirements,
        path=lambda: draw(waypoint_paths(cfg)),
        field=lambda waypoints, start: draw(obstacle_fields(waypoints, cfg, start=start)),
    )
