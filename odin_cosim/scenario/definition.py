"""Scenarios: what to simulate, loaded from and written to TOML.

The layout (``docs/file-formats.md``, "Scenario file")::

    name = "paper-3d"            # top level: name, duration, vehicle,
    duration = 55.0              #   communication_step, seed, goal_tolerance (alias of
                                 #   requirements.goal_tolerance_m)
    [path]                       # waypoints (required), speed
    [[obstacles]]                # center, radius (any number, also none)
    [current]                    # velocity
    [start]                      # position, attitude, velocity (default: first waypoint, level, at rest)
    [requirements]               # what the run is judged against (Requirements)
    [controller]                 # the fields of ControllerSettings, every key optional
    [vehicle_parameters]         # overrides of the plant preset
    [model_parameters]           # overrides of the prediction-model preset
    [plant]                      # a user's own plant FMU (odin_cosim.scenario.plant)
    [navigation]                 # the sensors the controller's estimate is made of (scenario.navigation)
    [disturbance]                # the current's drift (scenario.disturbance)

Every :class:`Scenario` is validated when it is made (also by
:meth:`Scenario.replace`); a problem raises
:class:`~odin_cosim.errors.ScenarioError` naming the file, the field and the
value.  Loading a file resolves ``controller.model`` (missing means "the
vehicle's preset") and ``start.position`` (missing means the first waypoint),
and :meth:`Scenario.to_toml` writes every value that takes effect, so a
written scenario loads back equal and replays exactly.

Every key takes effect or is refused: a ``[controller]`` key that has no
effect with the chosen settings (``thrust_limit`` with ``mode = "paper"``,
``tau_limit`` with ``mode = "nmpc"``, ... see
:func:`~odin_cosim.scenario.schema.inapplicable_reason`) is a
:class:`~odin_cosim.errors.ScenarioError`; :func:`with_mode` switches a
scenario's mode and resets what the new mode cannot use.

The prediction model is ``PRESETS[controller.model]`` plus
``model_parameters``; ``vehicle_parameters`` change the plant only (a model
mismatch on purpose).
"""

from __future__ import annotations

import dataclasses
import re
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tomli_w

from odin_cosim.errors import ScenarioError
from odin_cosim.files import read_toml
from odin_cosim.model.parameters import PRESETS, VehicleParameters
from odin_cosim.scenario import schema, user_files
from odin_cosim.scenario.controller_settings import CONTROLLER_KEYS, ControllerSettings
from odin_cosim.scenario.disturbance import DisturbanceSettings, disturbance_from_table
from odin_cosim.scenario.navigation import NavigationSettings, check_navigation, navigation_from_table
from odin_cosim.scenario.faults import ThrusterFault, check_faults, faults_from_tables
from odin_cosim.scenario.perception import PerceptionSpec, check_perception, perception_from_table
from odin_cosim.scenario.plant import PlantSpec, plant_spec_from_table
from odin_cosim.scenario.requirements import Requirements, RequirementsError
from odin_cosim.scenario.user_controller import (
    USER_CONTROLLER_KEYS,
    UserControllerSpec,
    base_dir_of,
    fmu_spec_from_table,
    python_spec_from_table,
    split_user_keys,
)

__all__ = [
    "Obstacle",
    "PathSpec",
    "StartState",
    "ControllerSettings",
    "Scenario",
    "load_scenario",
    "scenario_from_dict",
    "apply_controller_overrides",
    "resolve_controller_table",
    "with_mode",
    "builtin_names",
    "builtin_path",
    "CONTROLLER_KEYS",
    "CONTROLLER_TABLE_KEYS",
    "SCENARIO_DIR",
]

SCENARIO_DIR = Path(__file__).resolve().parent / "builtin"
"""Folder of the built-in scenario files (package data)."""
CONTROLLER_TABLE_KEYS = CONTROLLER_KEYS + USER_CONTROLLER_KEYS
"""Every key of a ``[controller]`` table: our controllers' settings and the keys of a user's controller."""

_FLOAT_FIELDS_CONTROLLER = (
    "sample_time", "d_safe", "thrust_limit", "tau_limit", "k_rep", "apf_influence",
    "sensor_range", "position_weight", "angle_weight", "input_weight", "delay_s",
)  # fmt: skip


def _tuples(obj, names: tuple[str, ...]) -> None:
    """Lists to tuples (hashable); numbers are left as given until validated."""
    for name in names:
        object.__setattr__(obj, name, schema.as_vector(getattr(obj, name), floats=False))


def _floats(obj, names: tuple[str, ...] = (), vectors: tuple[str, ...] = ()) -> dict:
    """The float-normalized values of some fields (ints to floats)."""
    out = {n: schema.as_float(getattr(obj, n)) for n in names}
    out.update({n: schema.as_vector(getattr(obj, n)) for n in vectors})
    return out


@dataclass(frozen=True)
class Obstacle:
    """A spherical obstacle."""

    center: tuple[float, float, float]
    """Centre (m, inertial frame)."""
    radius: float
    """Radius (m), > 0."""

    def __post_init__(self) -> None:
        _tuples(self, ("center",))


@dataclass(frozen=True)
class PathSpec:
    """The path: waypoints joined by a centripetal cubic spline."""

    waypoints: tuple[tuple[float, float, float], ...]
    """At least 2 points (m, inertial); the first is the start, the last the goal."""
    speed: float = 0.5
    """Nominal speed along the path (m/s), > 0."""

    def __post_init__(self) -> None:
        if isinstance(self.waypoints, (list, tuple)):
            object.__setattr__(self, "waypoints", tuple(schema.as_vector(w, floats=False) for w in self.waypoints))


@dataclass(frozen=True)
class StartState:
    """Where the vehicle starts (the ``[start]`` table)."""

    position: tuple[float, float, float] | None = None
    """Inertial position (m); None: the first waypoint (resolved on load)."""
    attitude: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Roll, pitch, yaw phi, theta, psi (rad); default level."""
    velocity: tuple[float, float, float, float, float, float] = (0.0,) * 6
    """Body velocity u, v, w (m/s), p, q, r (rad/s); default at rest."""

    def __post_init__(self) -> None:
        _tuples(self, ("attitude", "velocity"))
        if self.position is not None:
            _tuples(self, ("position",))


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """One closed-loop simulation: vehicle, path, obstacles, current, controller."""

    name: str
    """Name: letters, digits, ``-`` and ``_``."""
    duration: float
    """Simulated time (s), > 0."""
    vehicle: str = "paper"
    """Preset of the plant: ``"paper"`` or ``"hydro"``."""
    path: PathSpec
    """The reference path."""
    obstacles: tuple[Obstacle, ...] = ()
    """Spherical obstacles."""
    current: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Constant ocean current velocity (m/s, inertial frame)."""
    controller: ControllerSettings = field(default_factory=ControllerSettings)
    """Controller settings."""
    communication_step: float = 0.01
    """Communication step h of the master (s), > 0."""
    seed: int = 0
    """Seed of any randomness of the run, >= 0."""
    goal_tolerance: float | None = None
    """Alias of ``requirements.goal_tolerance_m`` (m), > 0; None: the requirement's (set on creation)."""
    start: StartState = field(default_factory=StartState)
    """The initial state (``[start]``); its position None means the first waypoint."""
    requirements: Requirements = field(default_factory=Requirements)
    """What the run is judged against (``[requirements]``), never a controller setting."""
    vehicle_parameters: tuple[tuple[str, float], ...] = ()
    """Overrides of the plant preset, sorted ``(name, value)`` pairs (a dict is accepted)."""
    model_parameters: tuple[tuple[str, float], ...] = ()
    """Overrides of the prediction-model preset, sorted pairs (a dict is accepted)."""
    plant: PlantSpec | None = None
    """A user's own plant FMU (the ``[plant]`` table); None: the ODIN FMU."""
    navigation: NavigationSettings | None = None
    """The navigation sensors (``[navigation]``); None: the controller gets the plant's true state."""
    disturbance: DisturbanceSettings | None = None
    """The current's drift (``[disturbance]``); None: the current is the constant ``current``."""
    perception: PerceptionSpec | None = None
    """The sonar (``[perception]``, :mod:`odin_cosim.scenario.perception`); None: every obstacle known from t = 0."""
    faults: tuple[ThrusterFault, ...] = ()
    """Thruster faults (``[[faults]]``, :mod:`odin_cosim.scenario.faults`)."""
    source: str = field(default="<memory>", compare=False)
    """Where the scenario came from, for messages; not written to TOML, not compared."""

    def __post_init__(self) -> None:
        # 1. structure (hashable containers), 2. validation on the values as
        # given (messages quote them as written), 3. ints to floats.
        _tuples(self, ("current",))
        self._sync_goal_tolerance()
        if not isinstance(self.start, StartState):
            raise ScenarioError(self.source, "start", f"= {self.start!r} must be a StartState")
        if isinstance(self.obstacles, list):
            object.__setattr__(self, "obstacles", tuple(self.obstacles))
        for name in ("vehicle_parameters", "model_parameters"):
            object.__setattr__(self, name, schema.as_pairs(getattr(self, name), floats=False))
        schema.check_scenario(self)
        self._check_world()
        for name, value in _floats(self, ("duration", "communication_step", "goal_tolerance"), ("current",)).items():
            object.__setattr__(self, name, value)
        if self.requirements.stl:  # the formulas' time bounds against this scenario's sampling
            try:
                self.requirements.check_period(self.communication_step)
            except RequirementsError as exc:
                raise requirements_error(self.source, exc) from None
        for name in ("vehicle_parameters", "model_parameters"):
            object.__setattr__(self, name, schema.as_pairs(getattr(self, name)))
        path = self.path
        waypoints = tuple(schema.as_vector(w) for w in path.waypoints)
        object.__setattr__(self, "path", PathSpec(waypoints, schema.as_float(path.speed)))
        obstacles = tuple(Obstacle(**_floats(o, ("radius",), ("center",))) for o in self.obstacles)
        object.__setattr__(self, "obstacles", obstacles)
        ctrl = self.controller
        object.__setattr__(self, "controller", dataclasses.replace(ctrl, **_floats(ctrl, _FLOAT_FIELDS_CONTROLLER)))
        if self.perception is not None:
            object.__setattr__(self, "perception", check_perception(self.perception, self.source))
        object.__setattr__(self, "faults", check_faults(tuple(self.faults) if isinstance(self.faults, list)
                                                        else self.faults, self.source))
        st = self.start
        position = None if st.position is None else schema.as_vector(st.position)
        object.__setattr__(
            self, "start", StartState(position, schema.as_vector(st.attitude), schema.as_vector(st.velocity))
        )

    def _check_world(self) -> None:
        """``[navigation]`` and ``[disturbance]``: their types and figures."""
        if self.navigation is not None:
            if not isinstance(self.navigation, NavigationSettings):
                raise ScenarioError(self.source, "navigation", f"= {self.navigation!r} must be a NavigationSettings")
            check_navigation(self.navigation, self.source)
        if self.disturbance is not None and not isinstance(self.disturbance, DisturbanceSettings):
            raise ScenarioError(self.source, "disturbance", f"= {self.disturbance!r} must be a DisturbanceSettings")

    def _sync_goal_tolerance(self) -> None:
        """``goal_tolerance`` and ``requirements.goal_tolerance_m`` are one value."""
        req = self.requirements
        if not isinstance(req, Requirements):
            raise ScenarioError(self.source, "requirements", f"= {req!r} must be a Requirements")
        gt = self.goal_tolerance
        if gt is None:
            object.__setattr__(self, "goal_tolerance", req.goal_tolerance_m)
            return
        schema._number(self.source, "goal_tolerance", gt, gt=0)
        if float(gt) != req.goal_tolerance_m:
            if req.goal_tolerance_m != Requirements().goal_tolerance_m:
                raise ScenarioError(
                    self.source,
                    "goal_tolerance",
                    f"= {schema.fmt(gt)} and requirements.goal_tolerance_m = {req.goal_tolerance_m!r} are both "
                    "given; goal_tolerance is an alias, give one of them",
                )
            object.__setattr__(self, "requirements", req.replace(goal_tolerance_m=float(gt)))
        object.__setattr__(self, "goal_tolerance", float(gt))

    # ------------------------------------------------------------ derived values
    @property
    def model_name(self) -> str:
        """Preset of the prediction model (``controller.model`` or the vehicle's)."""
        return self.controller.model or self.vehicle

    def plant_parameters(self) -> VehicleParameters:
        """The plant's parameters: ``PRESETS[vehicle]`` plus ``vehicle_parameters``."""
        return PRESETS[self.vehicle].replace(**dict(self.vehicle_parameters))

    def model_parameters_resolved(self) -> VehicleParameters:
        """The prediction model's parameters: ``PRESETS[model_name]`` plus ``model_parameters``."""
        return PRESETS[self.model_name].replace(**dict(self.model_parameters))

    def controller_thrust_limit(self) -> float:
        """Thruster limit (N) the controller respects (:meth:`ControllerSettings.thrust_limit_for` of the model).

        A user's controller has the plant's: its ``thrust_max``, where the plant saturates.
        """
        if self.controller.user is not None:
            return float(self.plant_parameters().thrust_max)
        return self.controller.thrust_limit_for(self.model_parameters_resolved())

    @property
    def start_position(self) -> tuple[float, float, float]:
        """Where the vehicle starts: ``start.position`` or the first waypoint."""
        return self.start.position if self.start.position is not None else self.path.waypoints[0]

    @property
    def start_state(self) -> np.ndarray:
        """The 12 initial states ``x, y, z, phi, theta, psi, u, v, w, p, q, r`` (a fresh array)."""
        return np.array([*self.start_position, *self.start.attitude, *self.start.velocity], dtype=float)

    @property
    def goal(self) -> tuple[float, float, float]:
        """The last waypoint."""
        return self.path.waypoints[-1]

    # ------------------------------------------------------------ copies and TOML
    def replace(self, **changes) -> "Scenario":
        """A copy with some fields changed, validated again.

        ``goal_tolerance`` and ``requirements`` follow each other: changing
        one changes ``requirements.goal_tolerance_m``.
        """
        if "requirements" in changes and "goal_tolerance" not in changes:
            changes["goal_tolerance"] = None
        elif "goal_tolerance" in changes and "requirements" not in changes and changes["goal_tolerance"] is not None:
            value = changes["goal_tolerance"]
            if isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0:
                changes["requirements"] = self.requirements.replace(goal_tolerance_m=float(value))
        return dataclasses.replace(self, **changes)

    def resolved(self) -> "Scenario":
        """This scenario with ``controller.model`` and ``start.position`` named (the form a loaded scenario has)."""
        changes = {}
        if self.controller.model is None:
            changes["controller"] = dataclasses.replace(self.controller, model=self.vehicle)
        if self.start.position is None:
            changes["start"] = dataclasses.replace(self.start, position=self.start_position)
        return self.replace(**changes) if changes else self

    def to_dict(self) -> dict:
        """The resolved scenario as the TOML table layout (None values left out)."""
        s = self.resolved()
        data: dict = {
            "name": s.name,
            "duration": s.duration,
            "vehicle": s.vehicle,
            "communication_step": s.communication_step,
            "seed": s.seed,
            "path": {"waypoints": [list(w) for w in s.path.waypoints], "speed": s.path.speed},
        }
        if s.obstacles:
            data["obstacles"] = [{"center": list(o.center), "radius": o.radius} for o in s.obstacles]
        data["current"] = {"velocity": list(s.current)}
        data["start"] = {
            "position": list(s.start.position),
            "attitude": list(s.start.attitude),
            "velocity": list(s.start.velocity),
        }
        data["controller"] = {
            k: getattr(s.controller, k)
            for k in CONTROLLER_KEYS
            if getattr(s.controller, k) is not None and schema.inapplicable_reason(s.controller, k) is None
        }
        if s.controller.user is not None:
            if s.controller.delay_s == 0:  # a user's table keeps sample_time and its own keys unless delayed
                data["controller"].pop("delay_s", None)
            data["controller"].update(s.controller.user.to_table())
        data["requirements"] = s.requirements.to_dict()
        if s.vehicle_parameters:
            data["vehicle_parameters"] = dict(s.vehicle_parameters)
        if s.model_parameters:
            data["model_parameters"] = dict(s.model_parameters)
        if s.plant is not None:
            data["plant"] = s.plant.to_table()
        if s.navigation is not None:
            data["navigation"] = s.navigation.to_table()
        if s.disturbance is not None:
            data["disturbance"] = s.disturbance.to_table()
        if s.perception is not None:
            data["perception"] = s.perception.to_table()
        if s.faults:
            data["faults"] = [f.to_table() for f in s.faults]
        return data

    def to_toml(self) -> str:
        """The resolved scenario as TOML text: every value written, ``model`` named.

        ``scenario_from_dict(tomllib.loads(s.to_toml()), ...) == s.resolved()``.
        """
        data = self.to_dict()
        raw = tomli_w.dumps(data)
        compact = _compact_arrays(raw)
        text = compact if _loads_equal(compact, data) else raw
        header = f"# Scenario {self.name!r}, resolved by odin-cosim (every default written out).\n"
        return header + f"# Replay it with: odin-cosim run FILE\n\n{text}"


_NUMBER_ARRAY = re.compile(r"\[\n(?:[ \t]*[-+0-9.eEinfa_]+,\n)+[ \t]*\]")


def _compact_arrays(text: str) -> str:
    """Put tomli_w's one-number-per-line arrays on one line."""

    def one_line(m: re.Match) -> str:
        items = [line.strip().rstrip(",") for line in m.group(0).splitlines()[1:-1]]
        return "[" + ", ".join(items) + "]"

    return _NUMBER_ARRAY.sub(one_line, text)


def _loads_equal(text: str, data: dict) -> bool:
    try:
        return tomllib.loads(text) == data
    except tomllib.TOMLDecodeError:
        return False


def scenario_from_dict(data, source: str = "<memory>") -> Scenario:
    """Build and validate a :class:`Scenario` from the TOML table layout.

    Parameters
    ----------
    data : Mapping
        The parsed TOML document.
    source : str
        File name for messages.

    Raises
    ------
    ScenarioError
        On any unknown key, missing key, wrong type or invalid value.
    """
    if not isinstance(source, str):
        raise TypeError(f"source={source!r} must be a string")
    schema.require_table(source, "<document>", data)
    schema.check_keys(source, "", data, schema.TOP_KEYS)
    for key in ("name", "duration", "path"):
        if key not in data:
            raise ScenarioError(source, key, "is missing (required)")

    path = schema.require_table(source, "path", data["path"])
    schema.check_keys(source, "path.", path, schema.PATH_KEYS)
    if "waypoints" not in path:
        raise ScenarioError(source, "path.waypoints", "is missing (required)")

    raw_obstacles = data.get("obstacles", [])
    if not isinstance(raw_obstacles, list):
        raise ScenarioError(
            source, "obstacles", f"= {schema.fmt(raw_obstacles)} must be an array of tables ([[obstacles]])"
        )
    obstacles = []
    for i, ob in enumerate(raw_obstacles):
        schema.require_table(source, f"obstacles[{i}]", ob)
        schema.check_keys(source, f"obstacles[{i}].", ob, schema.OBSTACLE_KEYS)
        for key in schema.OBSTACLE_KEYS:
            if key not in ob:
                raise ScenarioError(source, f"obstacles[{i}].{key}", "is missing (required)")
        obstacles.append(Obstacle(center=ob["center"], radius=ob["radius"]))

    current = schema.require_table(source, "current", data.get("current", {}))
    schema.check_keys(source, "current.", current, schema.CURRENT_KEYS)

    table = schema.require_table(source, "controller", data.get("controller", {}))
    schema.check_keys(source, "controller.", table, CONTROLLER_TABLE_KEYS)
    table, user = split_user_keys(dict(table), source)
    spec = user_controller_from_keys(user, source)
    if spec is not None:
        _refuse_model_key(table, spec, source)
        table.update(mode=spec.kind, user=spec)
    table.setdefault("model", data.get("vehicle", "paper"))

    params = {}
    for key in ("vehicle_parameters", "model_parameters"):
        params[key] = schema.require_table(source, key, data.get(key, {}))

    start = schema.require_table(source, "start", data.get("start", {}))
    schema.check_keys(source, "start.", start, schema.START_KEYS)
    requirements = _requirements_from_table(data, source)

    kwargs = {k: data[k] for k in ("vehicle", "communication_step", "seed", "goal_tolerance") if k in data}
    if "plant" in data:
        kwargs["plant"] = _checked_plant(data["plant"], source, dict(params["vehicle_parameters"]).items())
    if "navigation" in data:
        kwargs["navigation"] = navigation_from_table(data["navigation"], source)
    if "disturbance" in data:
        kwargs["disturbance"] = disturbance_from_table(data["disturbance"], source)
    if "perception" in data:
        kwargs["perception"] = perception_from_table(data["perception"], source)
    if "faults" in data:
        kwargs["faults"] = faults_from_tables(data["faults"], source)
    scenario = Scenario(
        name=data["name"],
        duration=data["duration"],
        path=PathSpec(**path),
        obstacles=tuple(obstacles),
        current=current.get("velocity", (0.0, 0.0, 0.0)),
        controller=ControllerSettings(**table),
        start=StartState(**start),
        requirements=requirements,
        source=source,
        **kwargs,
        **params,
    )
    schema.check_applicable(scenario.controller, [k for k in table if k not in ("model", "mode", "user")], source)
    return scenario.resolved()


def user_controller_from_keys(user: dict, source: str, prefix: str = "controller.") -> UserControllerSpec | None:
    """The user's controller the keys name (None: none), found and checked; a bad one is refused at load (exit 2).

    A module is found and imported, an FMU checked, by the checks that the layers above register
    (:mod:`odin_cosim.scenario.user_files`), called only for a table that names a user's controller.
    """
    if not user:
        return None
    if "python" in user:
        module, factory, given = python_spec_from_table(user, source, prefix)
        resolve = user_files.checker(user_files.PYTHON_CONTROLLER)
        return resolve(module, factory, given, base_dir_of(source), source, prefix)
    spec = fmu_spec_from_table(user, source, prefix)
    user_files.checker(user_files.CONTROLLER_FMU)(spec, source, prefix)
    return spec


def resolve_controller_table(table, source: str, prefix: str = "controller.") -> dict:
    """A ``[controller]`` table with its user's controller found and named absolutely (ours unchanged).

    ``python = "m:f"`` gains ``python_file`` (the module's file, found next to
    ``source`` or on ``sys.path``), ``fmu`` becomes absolute (from ``source``'s
    folder): the table then means the same from any folder, as the search's
    examples and a campaign's tasks need.  Only the keys are checked here (the
    settings of ours are checked where the table is applied).

    Raises
    ------
    ScenarioError
        Naming ``source`` and the key (a module that cannot be found or
        imported, an FMU that does not fit its names, ...).
    """
    schema.require_table(source, prefix.rstrip("."), table)
    ours, user = split_user_keys(dict(table), source, prefix)
    spec = user_controller_from_keys(user, source, prefix)
    return ours if spec is None else {**ours, **spec.to_table()}


def _refuse_model_key(table: dict, spec: UserControllerSpec, source: str, prefix: str = "controller.") -> None:
    """``model`` (our prediction model's preset) has no effect with a user's controller."""
    if "model" in table:
        raise ScenarioError(source, f"{prefix}model", f"= {schema.fmt(table['model'])} has no effect here: it is "
                            f"the preset of our controller's prediction model, and {spec.kind} = ... names your "
                            "own controller; remove the key")


def _checked_plant(table, source: str, vehicle_parameters) -> PlantSpec:
    """The ``[plant]`` table read, and its FMU checked against it (a bad FMU is refused at load, exit 2).

    Opening the FMU is the FMU layer's, through the check it registers (:mod:`odin_cosim.scenario.user_files`),
    called only for a scenario with a ``[plant]`` table.
    """
    spec = plant_spec_from_table(table, source)
    user_files.checker(user_files.PLANT_FMU)(spec, source, vehicle_parameters)
    return spec


def _requirements_from_table(data, source: str) -> Requirements:
    table = schema.require_table(source, "requirements", data.get("requirements", {}))
    if "goal_tolerance" in data and "goal_tolerance_m" in table:
        raise ScenarioError(
            source,
            "goal_tolerance",
            f"= {schema.fmt(data['goal_tolerance'])} and requirements.goal_tolerance_m = "
            f"{schema.fmt(table['goal_tolerance_m'])} are both given; goal_tolerance is an alias, give one of them",
        )
    try:
        return Requirements.from_dict(dict(table))
    except RequirementsError as exc:
        raise requirements_error(source, exc) from None


def requirements_error(source: str, exc: RequirementsError) -> ScenarioError:
    """The ScenarioError of a bad ``[requirements]`` table: ``SOURCE: requirements.KEY PROBLEM``."""
    return ScenarioError(source, f"requirements.{exc.key}" if exc.key else "requirements", exc.problem, value=exc.value)


def with_mode(scenario: Scenario, mode: str, **changes) -> Scenario:
    """``scenario`` with ``[controller] mode`` switched, the settings the new mode cannot use reset.

    The keys that would have no effect in ``mode`` (see
    :func:`~odin_cosim.scenario.schema.inapplicable_reason`) go back to
    their defaults; ``changes`` are further controller settings.
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario={scenario!r} must be a Scenario")
    schema._choice(scenario.source, "controller.mode", mode, schema.MODES)
    ctrl = dataclasses.replace(scenario.controller, mode=mode, user=None, **changes)  # ours: no user controller
    return scenario.replace(controller=_reset_inapplicable(ctrl, keep=changes))


def _reset_inapplicable(ctrl: ControllerSettings, keep) -> ControllerSettings:
    """``ctrl`` with the settings that have no effect in it back at their defaults, but those in ``keep``."""
    defaults = ControllerSettings()
    reset = {
        k: getattr(defaults, k)
        for k in CONTROLLER_KEYS
        if k not in keep and k != "mode" and schema.inapplicable_reason(ctrl, k) is not None
    }
    return dataclasses.replace(ctrl, **reset) if reset else ctrl


def apply_controller_overrides(scenario: Scenario, table, source: str) -> Scenario:
    """``scenario`` with the keys of a ``[controller]`` table (e.g. from ``--config``) applied.

    The table is validated like a scenario file's, with ``source`` in messages:
    a key of the table that has no effect is refused.  A table that sets
    ``mode`` resets the scenario's own settings that the mode cannot use (as
    :func:`with_mode` does); otherwise an inherited one is refused too.  A
    table that names a user's controller (``python`` or ``fmu``) replaces the
    scenario's controller with it (a relative module or FMU is taken from
    ``source``'s folder) and resets every setting of ours but ``sample_time``;
    one that sets ``mode`` drops the scenario's user controller.
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario={scenario!r} must be a Scenario")
    schema.require_table(source, "controller", table)
    schema.check_keys(source, "controller.", table, CONTROLLER_TABLE_KEYS)
    ours, user = split_user_keys(dict(table), source)
    spec = user_controller_from_keys(user, source)
    changes = dict(ours)
    if spec is not None:
        _refuse_model_key(ours, spec, source)
        changes.update(mode=spec.kind, user=spec)
    elif "mode" in ours:
        changes["user"] = None
    ctrl = dataclasses.replace(scenario.controller, **changes)
    schema.check_controller(ctrl, scenario.communication_step, source)
    if "mode" in changes:  # switching the controller drops the scenario's settings the new one cannot use
        ctrl = _reset_inapplicable(ctrl, keep=ours)
        if spec is not None:
            ctrl = dataclasses.replace(ctrl, model=scenario.vehicle)  # resolved as a loaded scenario's: unused
    schema.check_applicable(ctrl, [k for k in ours if k != "model"], source)
    try:
        return scenario.replace(controller=ctrl)
    except ScenarioError as exc:  # e.g. model_parameters invalid on the new model preset
        raise ScenarioError(source, exc.field, f"{exc.problem} (after applying the [controller] overrides)") from None


def builtin_names() -> list[str]:
    """Names of the built-in scenarios, sorted."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def builtin_path(name: str) -> Path:
    """Path of the built-in scenario ``name``."""
    names = builtin_names()
    if name not in names:
        raise ScenarioError(str(name), "", f"is not a built-in scenario (built-in: {', '.join(names)})")
    return SCENARIO_DIR / f"{name}.toml"


def _read_file(path: Path, source: str) -> dict:
    return read_toml(path, source, what="scenario file")


def _windows_checked(scenario: Scenario) -> Scenario:
    """``scenario``, once no STL window of its requirements starts after the end of its run (a ScenarioError if one does).

    Checked where a whole scenario is loaded, not in ``Scenario`` itself: the
    search and the campaigns build scenarios with a placeholder duration and
    set the real one after.
    """
    if scenario.requirements.stl:
        try:
            scenario.requirements.check_period(scenario.communication_step, scenario.duration)
        except RequirementsError as exc:
            raise requirements_error(scenario.source, exc) from None
    return scenario


def load_scenario(spec) -> Scenario:
    """Load a scenario: a built-in name (see :func:`builtin_names`), a ``.toml`` path, or a table.

    Parameters
    ----------
    spec : str, pathlib.Path or Mapping
        A built-in name, a scenario file, or the TOML table layout as a dict
        (e.g. ``{"name": "a", "duration": 5, "path": {"waypoints": [...]}}``).

    Raises
    ------
    ScenarioError
        When the file is missing, unreadable, not TOML, or invalid; also when
        an STL formula's window starts after the end of the scenario's run
        (its ``duration``).
    """
    if isinstance(spec, Mapping):
        return _windows_checked(scenario_from_dict(spec, "<dict>"))
    if not isinstance(spec, (str, Path)):
        raise TypeError(f"spec={spec!r} must be a scenario name, a path or a dict")
    text = str(spec)
    if isinstance(spec, str) and spec in builtin_names() and not Path(spec).exists():
        source = f"<built-in {spec}>"
        return _windows_checked(scenario_from_dict(_read_file(builtin_path(spec), source), source))
    path = Path(spec)
    if path.suffix != ".toml" and not path.exists():
        raise ScenarioError(
            text, "", f"is neither a built-in scenario ({', '.join(builtin_names())}) nor a .toml file"
        )
    return _windows_checked(scenario_from_dict(_read_file(path, text), text))
