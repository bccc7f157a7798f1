"""Validation helpers of the scenario schema (see :mod:`odin_cosim.scenario.definition`).

Every check raises :class:`~odin_cosim.errors.ScenarioError` with the file
name, the field (``obstacles[2].radius``) and the problem quoting the value
(``= -0.3 must be > 0``).  This module knows the layout of the TOML file and
the rules; it works on plain values and on the scenario objects by attribute,
so it does not import :mod:`odin_cosim.scenario.definition`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence

import numpy as np

from odin_cosim.errors import ScenarioError, did_you_mean
from odin_cosim.files import parse_toml
from odin_cosim.scenario.limits import DIVERGENCE, DivergenceLimits
from odin_cosim.model.parameters import HULL_RADIUS, PARAMETER_NAMES, PRESETS
from odin_cosim.scenario.user_controller import USER_MODES

__all__ = [
    "TOP_KEYS",
    "PATH_KEYS",
    "OBSTACLE_KEYS",
    "CURRENT_KEYS",
    "START_KEYS",
    "MODES",
    "SOLVERS",
    "NAME_PATTERN",
    "MULTIPLE_TOLERANCE",
    "fmt",
    "parse_toml",
    "check_keys",
    "require_table",
    "as_float",
    "as_vector",
    "as_pairs",
    "check_scenario",
    "check_controller",
    "check_parameter_overrides",
    "check_start",
    "check_mass_matrix",
    "inapplicable_reason",
    "check_applicable",
]

TOP_KEYS = (
    "name",
    "duration",
    "vehicle",
    "communication_step",
    "seed",
    "goal_tolerance",
    "path",
    "start",
    "requirements",
    "obstacles",
    "current",
    "controller",
    "vehicle_parameters",
    "model_parameters",
    "plant",
    "navigation",
    "disturbance",
    "perception",
    "faults",
)
"""Keys allowed at the top level of a scenario file."""
PATH_KEYS = ("waypoints", "speed")
"""Keys of the ``[path]`` table."""
OBSTACLE_KEYS = ("center", "radius")
"""Keys of each ``[[obstacles]]`` table."""
CURRENT_KEYS = ("velocity",)
"""Keys of the ``[current]`` table."""
START_KEYS = ("position", "attitude", "velocity")
"""Keys of the ``[start]`` table: inertial position (m), attitude (rad), body velocity (m/s, rad/s)."""
MODES = ("nmpc", "paper")
"""Controller modes a scenario may give: ours, and the published algorithm with its flaws (a user's
controller has the mode of its key, :data:`~odin_cosim.scenario.user_controller.USER_MODES`)."""
SOLVERS = ("fast", "ipopt", "rti")
"""NMPC solvers: the fast real-time one, the fully converged IPOPT, and the fast one's real-time iteration."""
NAME_PATTERN = re.compile(r"[A-Za-z0-9_-]+")
"""What a scenario name may contain."""
MULTIPLE_TOLERANCE = 1e-9
"""Relative tolerance of "sample_time is an integer multiple of communication_step"."""



# ---------------------------------------------------------------- formatting and conversion
def fmt(value) -> str:
    """Render a value for a message: tuples as lists, strings quoted."""
    if isinstance(value, tuple):
        value = _listify(value)
    if isinstance(value, list):
        return repr(_listify(value))
    return repr(value)


def _listify(value):
    if isinstance(value, (list, tuple)):
        return [_listify(v) for v in value]
    return value


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def as_float(value):
    """``int`` to ``float`` (bools and other types unchanged, for the checks to report)."""
    if isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def as_vector(value, *, floats: bool = True):
    """A list or tuple to a tuple (ints to floats if ``floats``); other values unchanged."""
    if isinstance(value, (list, tuple)):
        return tuple(as_float(v) if floats else v for v in value)
    return value


def as_pairs(value, *, floats: bool = True):
    """A mapping (or pairs) of parameter overrides to sorted ``(name, value)`` pairs.

    Known names come in :data:`PARAMETER_NAMES` order, unknown ones after them
    (the checks report them); other values are returned unchanged.
    """
    if isinstance(value, Mapping):
        items = list(value.items())
    elif isinstance(value, (list, tuple)) and all(isinstance(p, (list, tuple)) and len(p) == 2 for p in value):
        items = [tuple(p) for p in value]
    else:
        return value
    order = {n: i for i, n in enumerate(PARAMETER_NAMES)}
    items = sorted(dict(items).items(), key=lambda kv: (order.get(kv[0], len(order)), str(kv[0])))
    return tuple((k, as_float(v) if floats else v) for k, v in items)


# ---------------------------------------------------------------- the TOML text and its tables
def check_keys(source: str, prefix: str, table: Mapping, allowed: Sequence[str]) -> None:
    """Reject keys of ``table`` not in ``allowed``, naming the first unknown one."""
    for key in table:
        if key not in allowed:
            hint = did_you_mean(key, allowed)
            raise ScenarioError(
                source, f"{prefix}{key}", f"is not a known key{hint} (known keys: {', '.join(allowed)})"
            )


def require_table(source: str, field: str, value) -> Mapping:
    """``value`` must be a TOML table."""
    if not isinstance(value, Mapping):
        raise ScenarioError(source, field, f"= {fmt(value)} must be a table")
    return value


# ---------------------------------------------------------------- single values
def _number(source, field, value, *, gt=None, ge=None) -> float:
    if not _is_number(value):
        raise ScenarioError(source, field, f"= {fmt(value)} must be a number")
    if not math.isfinite(value):
        raise ScenarioError(source, field, f"= {fmt(value)} must be a finite number")
    if gt is not None and not value > gt:
        raise ScenarioError(source, field, f"= {fmt(value)} must be > {gt:g}")
    if ge is not None and not value >= ge:
        raise ScenarioError(source, field, f"= {fmt(value)} must be >= {ge:g}")
    return float(value)


def _integer(source, field, value, *, ge=None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(source, field, f"= {fmt(value)} must be an integer")
    if ge is not None and value < ge:
        raise ScenarioError(source, field, f"= {fmt(value)} must be >= {ge}")
    return value


def _boolean(source, field, value) -> bool:
    if not isinstance(value, bool):
        raise ScenarioError(source, field, f"= {fmt(value)} must be true or false")
    return value


def _choice(source, field, value, choices) -> str:
    if not isinstance(value, str):
        raise ScenarioError(source, field, f"= {fmt(value)} must be a string, one of {', '.join(map(repr, choices))}")
    if value not in choices:
        raise ScenarioError(source, field, f"= {fmt(value)} must be one of {', '.join(map(repr, choices))}")
    return value


def _vector(source, field, value, n: int) -> tuple[float, ...]:
    if not isinstance(value, (list, tuple)) or len(value) != n or not all(_is_number(v) for v in value):
        raise ScenarioError(source, field, f"= {fmt(value)} must be an array of {n} numbers")
    if not all(math.isfinite(v) for v in value):
        raise ScenarioError(source, field, f"= {fmt(value)} must be {n} finite numbers")
    return tuple(float(v) for v in value)


def _vec3(source, field, value) -> tuple[float, float, float]:
    return _vector(source, field, value, 3)


# ---------------------------------------------------------------- keys that depend on the mode
_NMPC_ONLY = "only the nmpc controller uses it"


def inapplicable_reason(ctrl, key: str) -> str | None:
    """Why ``[controller] key`` has no effect with these settings (None: it takes effect).

    Read off the controllers: the paper controller (``mode = "paper"``) always
    solves with IPOPT, has no obstacle constraints and no thruster limit (tau
    reaches the plant unsaturated), weighs no inputs and uses the nearest
    obstacle only; our NMPC has no tau bound.  ``d_safe`` is used by the
    obstacle constraints only, the APF keys only with ``apf = true``.
    """
    mode = getattr(ctrl, "mode", "nmpc")
    if mode in USER_MODES:
        if key in ("sample_time", "delay_s"):
            return None
        return (f"{mode} = ... names your own controller, which the master calls every sample_time; "
                "the other keys configure ours")
    if key == "tau_limit":
        return None if mode == "paper" else "only mode = 'paper' bounds tau; the nmpc controller bounds each thruster (thrust_limit)"
    if mode == "paper":
        reasons = {
            "solver": "mode = 'paper' always solves with IPOPT",
            "thrust_limit": "mode = 'paper' does not saturate the thrusters (the plant's thrust_max does); bound tau with tau_limit",
            "obstacle_constraints": "mode = 'paper' has no obstacle constraints",
            "d_safe": "mode = 'paper' has no obstacle constraints, which d_safe parametrizes",
            "sensor_range": "mode = 'paper' uses the nearest obstacle whatever its distance",
            "input_weight": "mode = 'paper' weighs input rates, not inputs",
            "offset_free": "mode = 'paper' is the published algorithm, which estimates no disturbance",
        }
        if key in reasons:
            return reasons[key]
    elif key == "d_safe" and getattr(ctrl, "obstacle_constraints", True) is False:
        return "obstacle_constraints = false, and d_safe parametrizes the obstacle constraints only"
    if key in ("k_rep", "apf_influence", "sensor_range") and getattr(ctrl, "apf", True) is False:
        return "apf = false"
    return None


def check_applicable(ctrl, keys, source: str, prefix: str = "controller.") -> None:
    """Refuse any of ``keys`` that has no effect with the settings ``ctrl``.

    Also refuses the optional settings that are set (not None) and have no
    effect, whether given or inherited.
    """
    given = set(keys)
    for name in ("thrust_limit", "tau_limit", "k_rep", "apf_influence", "offset_free"):
        if getattr(ctrl, name, None) is not None:
            given.add(name)
    for key in sorted(given):
        reason = inapplicable_reason(ctrl, key)
        if reason is not None:
            value = getattr(ctrl, key, None)
            raise ScenarioError(
                source, f"{prefix}{key}", f"= {fmt(value)} has no effect here: {reason}; remove the key"
            )


def check_start(source: str, start, limits: DivergenceLimits = DIVERGENCE) -> None:
    """The ``[start]`` table: position (3, or None for the first waypoint), attitude (3), velocity (6).

    A start velocity beyond the limits at which the master ends a run as
    diverged (:data:`~odin_cosim.scenario.limits.DIVERGENCE`) is refused: such a
    run could only end at its first step.
    """
    if start.position is not None:
        _vector(source, "start.position", start.position, 3)
    _vector(source, "start.attitude", start.attitude, 3)
    velocity = _vector(source, "start.velocity", start.velocity, 6)
    for i, (name, bound, unit, what) in enumerate(
        [(n, limits.speed_mps, "m/s", "body speed") for n in ("u", "v", "w")]
        + [(n, limits.angular_rate_rad_s, "rad/s", "angular rate") for n in ("p", "q", "r")]
    ):
        if abs(velocity[i]) > bound:
            raise ScenarioError(
                source,
                "start.velocity",
                f"= {fmt(list(velocity))} has |{name}| = {abs(velocity[i]):.4g} {unit}, beyond the {what} "
                f"{bound:g} {unit} at which a run counts as diverged",
            )


# ---------------------------------------------------------------- the scenario
def check_parameter_overrides(source: str, field: str, pairs, preset_name: str) -> None:
    """Override names must be parameters and ``PRESETS[preset_name]`` + overrides valid."""
    if not isinstance(pairs, tuple):
        raise ScenarioError(source, field, f"= {fmt(pairs)} must be a table of parameter values")
    base = PRESETS[preset_name]
    for name, value in pairs:
        if name not in PARAMETER_NAMES:
            raise ScenarioError(source, f"{field}.{name}", f"is not a vehicle parameter{did_you_mean(name, PARAMETER_NAMES)}")
        _number(source, f"{field}.{name}", value)
        try:
            base.replace(**{name: value})
        except ValueError as exc:
            rest = str(exc).split(" ", 1)[1] if " " in str(exc) else str(exc)
            raise ScenarioError(source, f"{field}.{name}", f"= {fmt(value)} {rest}") from None
    try:
        params = base.replace(**dict(pairs))
    except ValueError as exc:
        raise ScenarioError(source, field, f"is invalid on the {preset_name!r} preset: {exc}") from None
    if pairs:
        check_mass_matrix(source, field, params, preset_name)


def check_mass_matrix(source: str, field: str, params, preset_name: str) -> None:
    """The mass matrix M = M_RB + M_A must be positive definite, or the plant cannot be integrated.

    M_RB couples translation and rotation through the centre of gravity r_G: it
    is positive definite only when each inertia exceeds about the mass times the
    squared offset of r_G across that axis.
    """
    from odin_cosim.model.dynamics import mass_matrix_value

    m = mass_matrix_value(params)
    smallest = float(np.linalg.eigvalsh(0.5 * (m + m.T)).min())
    if not smallest > 0:
        raise ScenarioError(
            source,
            field,
            f"give a mass matrix M = M_RB + M_A that is not positive definite on the {preset_name!r} preset "
            f"(smallest eigenvalue {smallest:.3g}): the equations of motion cannot be solved for the "
            f"accelerations; each inertia must exceed the mass times the squared distance of the centre of "
            f"gravity (cg_x, cg_y, cg_z) from that axis",
        )


def check_controller(ctrl, communication_step: float, source: str, prefix: str = "controller.") -> None:
    """Check a ``ControllerSettings`` (by attribute) against a communication step."""
    f = lambda name: f"{prefix}{name}"  # noqa: E731
    user = getattr(ctrl, "user", None)
    if user is None:
        _choice(source, f("mode"), ctrl.mode, MODES)
    elif ctrl.mode != user.kind:
        raise ScenarioError(source, f("mode"), f"= {fmt(ctrl.mode)} with a {user.kind} controller "
                            f"({user.name}): the {user.kind} key sets the mode; remove mode")
    st = _number(source, f("sample_time"), ctrl.sample_time, gt=0)
    n = round(st / communication_step)
    if n < 1 or abs(st - n * communication_step) > MULTIPLE_TOLERANCE * st:
        raise ScenarioError(
            source,
            f("sample_time"),
            f"= {fmt(ctrl.sample_time)} must be an integer multiple of communication_step = {communication_step!r}",
        )
    _integer(source, f("control_horizon"), ctrl.control_horizon, ge=1)
    _integer(source, f("horizon"), ctrl.horizon, ge=1)
    if ctrl.horizon < ctrl.control_horizon:
        raise ScenarioError(
            source, f("horizon"), f"= {ctrl.horizon!r} must be >= control_horizon = {ctrl.control_horizon!r}"
        )
    _number(source, f("d_safe"), ctrl.d_safe, ge=0)
    _boolean(source, f("apf"), ctrl.apf)
    _boolean(source, f("obstacle_constraints"), ctrl.obstacle_constraints)
    if getattr(ctrl, "offset_free", None) is not None:
        _boolean(source, f("offset_free"), ctrl.offset_free)
    _choice(source, f("solver"), ctrl.solver, SOLVERS)
    if ctrl.model is not None:
        _choice(source, f("model"), ctrl.model, tuple(PRESETS))
    for name in ("thrust_limit", "tau_limit", "k_rep", "apf_influence"):
        if getattr(ctrl, name) is not None:
            _number(source, f(name), getattr(ctrl, name), gt=0)
    _number(source, f("sensor_range"), ctrl.sensor_range, gt=0)
    _check_delay(source, f("delay_s"), ctrl.delay_s, communication_step)
    for name in ("position_weight", "angle_weight", "input_weight"):
        _number(source, f(name), getattr(ctrl, name), ge=0)


def _check_delay(source: str, field: str, delay, communication_step: float) -> None:
    """``delay_s``: >= 0 and a whole number of communication steps (the master delays by steps)."""
    _number(source, field, delay, ge=0)
    n = round(delay / communication_step)
    if abs(delay - n * communication_step) > MULTIPLE_TOLERANCE * max(delay, communication_step):
        raise ScenarioError(source, field, f"= {fmt(delay)} must be a whole number of communication steps "
                            f"(communication_step = {communication_step!r}): the command is delayed by steps")


def _check_path(source: str, path) -> list[tuple[float, float, float]]:
    wps = path.waypoints
    if not isinstance(wps, (list, tuple)):
        raise ScenarioError(source, "path.waypoints", f"= {fmt(wps)} must be an array of [x, y, z] points")
    if len(wps) < 2:
        raise ScenarioError(source, "path.waypoints", f"= {fmt(wps)} must have at least 2 points")
    points = [_vec3(source, f"path.waypoints[{i}]", w) for i, w in enumerate(wps)]
    for i in range(1, len(points)):
        if points[i] == points[i - 1]:
            raise ScenarioError(
                source, f"path.waypoints[{i}]", f"= {fmt(wps[i])} equals path.waypoints[{i - 1}] (consecutive)"
            )
    _number(source, "path.speed", path.speed, gt=0)
    return points


def check_scenario(s) -> None:
    """Check every rule of a ``Scenario`` (by attribute); the source is ``s.source``."""
    src = s.source
    if not isinstance(s.name, str) or not NAME_PATTERN.fullmatch(s.name):
        raise ScenarioError(src, "name", f"= {fmt(s.name)} must be ASCII letters, digits, '-' and '_' (at least one)")
    _number(src, "duration", s.duration, gt=0)
    _choice(src, "vehicle", s.vehicle, tuple(PRESETS))
    h = _number(src, "communication_step", s.communication_step, gt=0)
    _integer(src, "seed", s.seed, ge=0)
    _number(src, "goal_tolerance", s.goal_tolerance, gt=0)
    points = _check_path(src, s.path)
    written = s.path.waypoints
    if not isinstance(s.obstacles, tuple):
        raise ScenarioError(src, "obstacles", f"= {fmt(s.obstacles)} must be an array of tables")
    obstacles = []
    for i, ob in enumerate(s.obstacles):
        c = _vec3(src, f"obstacles[{i}].center", ob.center)
        r = _number(src, f"obstacles[{i}].radius", ob.radius, gt=0)
        obstacles.append((c, r))
    _vec3(src, "current.velocity", s.current)
    check_controller(s.controller, h, src)
    check_parameter_overrides(src, "vehicle_parameters", s.vehicle_parameters, s.vehicle)
    check_parameter_overrides(src, "model_parameters", s.model_parameters, s.controller.model or s.vehicle)
    if s.controller.mode in USER_MODES and s.model_parameters:
        raise ScenarioError(src, "model_parameters", f"= {fmt(dict(s.model_parameters))} has no effect here: they "
                            f"change our controller's prediction model, and {s.controller.mode} = ... names your "
                            "own controller; remove the table")
    check_start(src, s.start)
    ctrl = s.controller
    check_applicable(ctrl, (), src)  # the optional settings that are set must take effect
    if ctrl.mode == "nmpc" and ctrl.thrust_limit is not None:
        plant_max = PRESETS[s.vehicle].replace(**dict(s.vehicle_parameters)).thrust_max
        if ctrl.thrust_limit > plant_max:
            raise ScenarioError(
                src,
                "controller.thrust_limit",
                f"= {fmt(ctrl.thrust_limit)} is above the plant's thrust_max = {plant_max:g} N "
                f"(vehicle {s.vehicle!r}): the plant saturates there and cannot honour this limit",
            )
    # the start: inside an obstacle, or within the d_safe the controller keeps (where it keeps one)
    d_safe = ctrl.d_safe if inapplicable_reason(ctrl, "d_safe") is None else 0.0
    if s.start.position is None:
        start_field, start_value, start_point = "path.waypoints[0]", written[0], points[0]
    else:
        start_field, start_value, start_point = "start.position", s.start.position, tuple(s.start.position)
    checks = [(start_field, start_value, start_point, "the start", d_safe)]
    checks.append((f"path.waypoints[{len(points) - 1}]", written[-1], points[-1], "the goal", 0.0))
    for field, value, p, role, margin in checks:
        for i, (c, r) in enumerate(obstacles):
            dist = math.dist(p, c)
            if dist <= r + HULL_RADIUS:
                raise ScenarioError(
                    src,
                    field,
                    f"= {fmt(value)} ({role}) is inside obstacles[{i}] "
                    f"(center {fmt(s.obstacles[i].center)}, radius {r:g}): "
                    f"distance {dist:.4g} <= radius + hull radius = {r + HULL_RADIUS:.4g}",
                )
            if dist - r - HULL_RADIUS < margin:
                raise ScenarioError(
                    src,
                    field,
                    f"= {fmt(value)} ({role}) is within controller.d_safe = {margin:g} of obstacles[{i}] "
                    f"(center {fmt(s.obstacles[i].center)}, radius {r:g}): hull clearance "
                    f"{dist - r - HULL_RADIUS:.4g} m < {margin:g} m",
                )
