"""Scenario loading, validation and the TOML round trip."""

from __future__ import annotations

import copy
import math
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from odin_cosim.scenario.definition import (
    CONTROLLER_KEYS,
    ControllerSettings,
    Obstacle,
    PathSpec,
    Scenario,
    apply_controller_overrides,
    builtin_names,
    builtin_path,
    load_scenario,
    scenario_from_dict,
    with_mode,
)
from odin_cosim.scenario.schema import inapplicable_reason
from odin_cosim.errors import InputError, ScenarioError
from odin_cosim.model.parameters import HULL_RADIUS, PRESETS

BASE = {
    "name": "base",
    "duration": 10.0,
    "vehicle": "paper",
    "path": {"waypoints": [[0, 0, 0], [1, 1, 1], [2, 0, 2]], "speed": 0.5},
    "obstacles": [
        {"center": [5.0, 5.0, 5.0], "radius": 0.3},
        {"center": [6.0, 5.0, 5.0], "radius": 0.3},
        {"center": [7.0, 5.0, 5.0], "radius": 0.3},
    ],
    "current": {"velocity": [-0.1, 0.0, 0.0]},
    "controller": {"horizon": 15, "control_horizon": 10},
}


def _set(data: dict, dotted: str, value) -> dict:
    """Copy of ``data`` with ``a.b[2].c`` set (value ``...`` deletes it)."""
    out = copy.deepcopy(data)
    node = out
    parts = dotted.replace("]", "").replace("[", ".").split(".")
    for part in parts[:-1]:
        node = node[int(part)] if part.isdigit() else node.setdefault(part, {})
    last = parts[-1]
    key = int(last) if last.isdigit() else last
    if value is ...:
        del node[key]
    else:
        node[key] = value
    return out


def _write(tmp_path, text: str, name: str = "scn.toml"):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _load_dict(tmp_path, data: dict):
    return load_scenario(_write(tmp_path, tomli_w.dumps(data)))


# (dotted key, value, expected field, words the message must contain)
BAD_VALUES = [
    ("name", "bad name!", "name", ["'bad name!'"]),
    ("name", "", "name", ["''"]),
    ("name", 3, "name", ["= 3"]),
    ("name", ..., "name", ["missing"]),
    ("duration", -1.5, "duration", ["= -1.5", "> 0"]),
    ("duration", 0.0, "duration", ["= 0.0", "> 0"]),
    ("duration", "55", "duration", ["'55'", "number"]),
    ("duration", True, "duration", ["True", "number"]),
    ("duration", math.nan, "duration", ["nan", "finite"]),
    ("duration", math.inf, "duration", ["inf", "finite"]),
    ("duration", ..., "duration", ["missing"]),
    ("vehicle", "boat", "vehicle", ["'boat'", "'paper'"]),
    ("communication_step", 0.0, "communication_step", ["= 0.0", "> 0"]),
    ("seed", -1, "seed", ["= -1", ">= 0"]),
    ("seed", 1.5, "seed", ["= 1.5", "integer"]),
    ("goal_tolerance", -0.1, "goal_tolerance", ["= -0.1", "> 0"]),
    ("durations", 3.0, "durations", ["not a known key", "'duration'"]),
    ("path", 3, "path", ["= 3", "table"]),
    ("path", ..., "path", ["missing"]),
    ("path.waypoints", ..., "path.waypoints", ["missing"]),
    ("path.waypoints", [[0, 0, 0]], "path.waypoints", ["[[0, 0, 0]]", "at least 2"]),
    ("path.waypoints", "abc", "path.waypoints", ["'abc'"]),
    ("path.waypoints", [[0, 0, 0], [1, 2]], "path.waypoints[1]", ["= [1, 2]", "3 numbers"]),
    ("path.waypoints", [[0, 0, 0], [1, "a", 2]], "path.waypoints[1]", ["'a'", "3 numbers"]),
    ("path.waypoints", [[0, 0, 0], [1, 1, math.inf]], "path.waypoints[1]", ["inf", "finite"]),
    ("path.waypoints", [[0, 0, 0], [1, 1, 1], [1, 1, 1]], "path.waypoints[2]", ["= [1, 1, 1]", "equals"]),
    ("path.speed", 0.0, "path.speed", ["= 0.0", "> 0"]),
    ("path.speed", -0.5, "path.speed", ["= -0.5", "> 0"]),
    ("path.sped", 1.0, "path.sped", ["not a known key", "'speed'"]),
    ("obstacles[2].radius", -0.3, "obstacles[2].radius", ["= -0.3 must be > 0"]),
    ("obstacles[1].radius", 0.0, "obstacles[1].radius", ["= 0.0", "> 0"]),
    ("obstacles[0].radius", "big", "obstacles[0].radius", ["'big'", "number"]),
    ("obstacles[0].center", [1.0, 2.0], "obstacles[0].center", ["[1.0, 2.0]", "3 numbers"]),
    ("obstacles[0].center", [1.0, 2.0, math.nan], "obstacles[0].center", ["nan", "finite"]),
    ("obstacles[1].radius", ..., "obstacles[1].radius", ["missing"]),
    ("obstacles[0].centre", [1.0, 2.0, 3.0], "obstacles[0].centre", ["not a known key", "'center'"]),
    ("obstacles", 3, "obstacles", ["= 3", "array of tables"]),
    ("obstacles", [1, 2], "obstacles[0]", ["= 1", "table"]),
    ("current.velocity", [0.1, 0.0], "current.velocity", ["[0.1, 0.0]", "3 numbers"]),
    ("current.velocity", "fast", "current.velocity", ["'fast'"]),
    ("current.speed", 1.0, "current.speed", ["not a known key", "velocity"]),
    ("current", 2.0, "current", ["= 2.0", "table"]),
    ("controller", 3, "controller", ["= 3", "table"]),
    ("controller.mode", "mpc", "controller.mode", ["'mpc'", "'nmpc'", "'paper'"]),
    ("controller.solver", "osqp", "controller.solver", ["'osqp'", "'fast'", "'ipopt'"]),
    ("controller.model", "boat", "controller.model", ["'boat'", "'hydro'"]),
    ("controller.sample_time", 0.0, "controller.sample_time", ["= 0.0", "> 0"]),
    ("controller.sample_time", 0.105, "controller.sample_time", ["= 0.105", "integer multiple", "0.01"]),
    ("controller.sample_time", 0.005, "controller.sample_time", ["= 0.005", "integer multiple"]),
    ("controller.horizon", 5, "controller.horizon", ["= 5", ">= control_horizon = 10"]),
    ("controller.horizon", 15.0, "controller.horizon", ["= 15.0", "integer"]),
    ("controller.control_horizon", 0, "controller.control_horizon", ["= 0", ">= 1"]),
    ("controller.d_safe", -0.1, "controller.d_safe", ["= -0.1", ">= 0"]),
    ("controller.apf", "yes", "controller.apf", ["'yes'", "true or false"]),
    ("controller.obstacle_constraints", 1, "controller.obstacle_constraints", ["= 1", "true or false"]),
    ("controller.thrust_limit", 0.0, "controller.thrust_limit", ["= 0.0", "> 0"]),
    ("controller.tau_limit", -10.0, "controller.tau_limit", ["= -10.0", "> 0"]),
    ("controller.k_rep", 0.0, "controller.k_rep", ["= 0.0", "> 0"]),
    ("controller.apf_influence", -1.0, "controller.apf_influence", ["= -1.0", "> 0"]),
    ("controller.sensor_range", 0.0, "controller.sensor_range", ["= 0.0", "> 0"]),
    ("controller.position_weight", -5.0, "controller.position_weight", ["= -5.0", ">= 0"]),
    ("controller.input_weight", math.inf, "controller.input_weight", ["inf", "finite"]),
    ("controller.horizn", 12, "controller.horizn", ["not a known key", "'horizon'"]),
    ("vehicle_parameters", 3, "vehicle_parameters", ["= 3", "table"]),
    ("vehicle_parameters.mas", 30.0, "vehicle_parameters.mas", ["not a vehicle parameter", "'mass'"]),
    ("vehicle_parameters.mass", -1.0, "vehicle_parameters.mass", ["= -1.0", "> 0"]),
    ("vehicle_parameters.mass", "heavy", "vehicle_parameters.mass", ["'heavy'", "number"]),
    ("vehicle_parameters.damping_linear_x", -2.0, "vehicle_parameters.damping_linear_x", ["= -2.0", ">= 0"]),
    ("model_parameters.thrust_max", 0.0, "model_parameters.thrust_max", ["= 0.0", "> 0"]),
    ("model_parameters.inertia_x", math.nan, "model_parameters.inertia_x", ["nan", "finite"]),
]


@pytest.mark.parametrize(("key", "value", "field", "words"), BAD_VALUES, ids=[f"{c[0]}={c[1]!r}" for c in BAD_VALUES])
def test_bad_value_is_reported(tmp_path, key, value, field, words):
    with pytest.raises(ScenarioError) as info:
        _load_dict(tmp_path, _set(BASE, key, value))
    err = info.value
    assert err.field == field
    assert err.source.endswith("scn.toml")
    msg = str(err)
    assert msg.startswith(err.source + ": " + field)
    for word in words:
        assert word in msg, msg


def test_base_is_valid(tmp_path):
    s = _load_dict(tmp_path, BASE)
    assert s.name == "base" and len(s.obstacles) == 3 and s.current == (-0.1, 0.0, 0.0)


@pytest.mark.parametrize("index", [0, -1])
def test_start_or_goal_inside_obstacle(tmp_path, index):
    wps = BASE["path"]["waypoints"]
    point = wps[index]
    # exactly radius + hull away along x: on the boundary counts as inside
    center = [point[0] + 0.3 + HULL_RADIUS, point[1], point[2]]
    data = _set(BASE, "obstacles[1].center", center)
    with pytest.raises(ScenarioError) as info:
        _load_dict(tmp_path, data)
    k = index % len(wps)
    assert info.value.field == f"path.waypoints[{k}]"
    assert "obstacles[1]" in str(info.value)
    assert ("the start" if k == 0 else "the goal") in str(info.value)
    # the start may not be within the controller's d_safe either; the goal just outside is fine
    d_safe = ControllerSettings().d_safe
    outside = _set(BASE, "obstacles[1].center", [center[0] + 1e-6, center[1], center[2]])
    if k == 0:
        with pytest.raises(ScenarioError, match="within controller.d_safe = 0.2") as info:
            _load_dict(tmp_path, outside)
        assert info.value.field == "path.waypoints[0]"
        _load_dict(tmp_path, _set(BASE, "obstacles[1].center", [center[0] + d_safe + 1e-6, center[1], center[2]]))
    else:
        _load_dict(tmp_path, outside)
    # an obstacle on a middle waypoint is allowed
    _load_dict(tmp_path, _set(BASE, "obstacles[1].center", wps[1]))


def test_sample_time_multiple_tolerance(tmp_path):
    data = _set(_set(BASE, "communication_step", 0.1), "controller.sample_time", 0.3)  # 0.3/0.1 = 2.9999999999999996
    assert _load_dict(tmp_path, data).controller.sample_time == 0.3


@pytest.mark.parametrize(
    "text",
    [
        "name = \n",
        'name = "a"\nname = "b"\n',
        'name = "a"\n[path\nwaypoints = []\n',
        'name = "a"\nduration = 1.0.0\n',
    ],
)
def test_malformed_toml(tmp_path, text):
    with pytest.raises(ScenarioError) as info:
        load_scenario(_write(tmp_path, text))
    msg = str(info.value)
    assert "not valid TOML" in msg and "scn.toml" in msg
    assert "line" in msg or "end of document" in msg


def test_malformed_toml_line_and_column(tmp_path):
    with pytest.raises(ScenarioError, match=r"line 2, column \d+"):
        load_scenario(_write(tmp_path, 'name = "a"\nduration = = 3\n'))


def test_file_problems(tmp_path):
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario(tmp_path / "missing.toml")
    with pytest.raises(ScenarioError, match="directory"):
        load_scenario(tmp_path)
    bad = tmp_path / "latin.toml"
    bad.write_bytes(b'name = "\xe9"\n')
    with pytest.raises(ScenarioError, match="UTF-8"):
        load_scenario(bad)
    with pytest.raises(ScenarioError, match="neither a built-in scenario") as info:
        load_scenario("paper-4d")
    assert "paper-3d" in str(info.value)
    assert isinstance(info.value, InputError)
    with pytest.raises(ScenarioError):
        builtin_path("paper-4d")


def test_builtins_load():
    assert builtin_names() == ["paper-3d", "paper-climb", "paper-xy"]
    s3d, climb, xy = (load_scenario(n) for n in builtin_names())
    for s, duration in ((s3d, 55.0), (xy, 45.0), (climb, 45.0)):
        assert s.vehicle == "paper" and s.controller.model == "paper" and s.controller.mode == "nmpc"
        assert s.current == (-0.1, 0.0, 0.0)
        assert s.duration == duration
        assert s.source == f"<built-in {s.name}>"
    assert s3d.path.waypoints == ((0, 0, 0), (2, 2, 3), (4, 5, 6), (7, 4, 9), (10, 12, 12))
    assert [w[:2] for w in xy.path.waypoints] == [w[:2] for w in s3d.path.waypoints]
    assert all(w[2] == 0 for w in xy.path.waypoints)
    assert climb.path.waypoints == tuple((0.0, 0.0, z) for z in (0.0, 3.0, 6.0, 9.0, 12.0))
    assert [(o.center, o.radius) for o in s3d.obstacles] == [
        ((1.5, 1.5, 1.5), 0.3), ((4.0, 4.5, 5.0), 0.5), ((6.0, 4.0, 6.3), 0.5)
    ]  # fmt: skip
    assert len(xy.obstacles) == 2 and len(climb.obstacles) == 2
    assert s3d.controller.tau_limit is None
    assert xy.controller.tau_limit is None and climb.controller.tau_limit is None  # refused with mode = "nmpc"
    assert load_scenario(builtin_path("paper-xy")) == xy


@pytest.mark.parametrize("name", ["paper-3d", "paper-xy", "paper-climb"])
def test_builtin_round_trip(tmp_path, name):
    s = load_scenario(name)
    text = s.to_toml()
    again = load_scenario(_write(tmp_path, text, "again.toml"))
    assert again == s and hash(again) == hash(s)
    assert again.to_toml() == text
    assert 'model = "paper"' in text and "source" not in tomllib.loads(text)


def test_to_toml_writes_every_default_and_resolves_model(tmp_path):
    s = Scenario(name="mem", duration=3.0, vehicle="hydro", path=PathSpec(((0, 0, 0), (1, 0, 0))))
    assert s.controller.model is None and s.model_name == "hydro"
    data = tomllib.loads(s.to_toml())
    assert data["controller"]["model"] == "hydro"
    assert set(data["controller"]) == {
        "mode", "sample_time", "horizon", "control_horizon", "d_safe", "apf", "obstacle_constraints",
        "solver", "model", "sensor_range", "position_weight", "angle_weight", "input_weight", "delay_s",
    }  # fmt: skip
    assert {"communication_step", "seed", "vehicle", "current", "start", "requirements"} <= set(data)
    assert "goal_tolerance" not in data and data["requirements"]["goal_tolerance_m"] == s.goal_tolerance
    assert data["start"] == {"position": [0.0, 0.0, 0.0], "attitude": [0.0] * 3, "velocity": [0.0] * 6}
    again = load_scenario(_write(tmp_path, s.to_toml()))
    assert again == s.resolved() and again.controller.model == "hydro"


def test_loading_resolves_model(tmp_path):
    s = _load_dict(tmp_path, _set(BASE, "vehicle", "hydro"))
    assert s.controller.model == "hydro"
    s = _load_dict(tmp_path, _set(_set(BASE, "vehicle", "hydro"), "controller.model", "paper"))
    assert s.controller.model == "paper" and s.vehicle == "hydro"


def test_in_memory_scenarios_are_validated_and_hashable():
    s = Scenario(name="m", duration=1, path=PathSpec([[0, 0, 0], [1, 0, 0]]), obstacles=[Obstacle([3, 0, 0], 1)])
    assert isinstance(s.duration, float) and s.obstacles[0].center == (3.0, 0.0, 0.0)
    assert {s: 1}[s] == 1
    with pytest.raises(ScenarioError) as info:
        s.replace(duration=-2.0)
    assert info.value.field == "duration" and info.value.source == "<memory>"
    with pytest.raises(ScenarioError, match="obstacles\\[0\\].radius = -1.0 must be > 0"):
        s.replace(obstacles=(Obstacle((3, 0, 0), -1.0),))
    assert s.replace(source="elsewhere") == s  # the source is not compared


def test_parameter_overrides():
    s = Scenario(
        name="p",
        duration=1.0,
        vehicle="paper",
        path=PathSpec(((0, 0, 0), (1, 0, 0))),
        controller=ControllerSettings(model="hydro"),
        vehicle_parameters={"mass": 40.0, "inertia_x": 6},
        model_parameters={"thrust_max": 25.0},
    )
    assert s.vehicle_parameters == (("mass", 40.0), ("inertia_x", 6.0))
    plant = s.plant_parameters()
    assert plant.mass == 40.0 and plant.inertia_x == 6.0 and plant.thrust_max == PRESETS["paper"].thrust_max
    model = s.model_parameters_resolved()
    assert model.thrust_max == 25.0 and model.mass == PRESETS["hydro"].mass  # plant overrides do not leak
    assert model.added_mass_x == PRESETS["hydro"].added_mass_x
    assert s.controller_thrust_limit() == 25.0
    assert s.replace(controller=ControllerSettings(model="hydro", thrust_limit=12.0)).controller_thrust_limit() == 12.0
    same = Scenario(
        name="p", duration=1.0, path=PathSpec(((0, 0, 0), (1, 0, 0))), controller=ControllerSettings(model="hydro"),
        vehicle_parameters={"inertia_x": 6.0, "mass": 40}, model_parameters={"thrust_max": 25.0},
    )  # fmt: skip
    assert same == s and hash(same) == hash(s)


def test_controller_defaults_resolve():
    nmpc = ControllerSettings()
    paper = ControllerSettings(mode="paper")
    assert paper.resolved_k_rep() == 1.0 and paper.resolved_apf_influence() == 1.0
    assert nmpc.resolved_apf_influence() == 1.0
    assert nmpc.resolved_k_rep() == pytest.approx(5.0 / 6000.0)
    assert ControllerSettings(k_rep=2.0).resolved_k_rep() == 2.0


def test_the_thrust_limit_rule_is_the_given_limit_else_the_models_thrust_max():
    hydro = PRESETS["hydro"]
    assert ControllerSettings().thrust_limit_for(hydro) == hydro.thrust_max
    assert ControllerSettings(thrust_limit=12.0).thrust_limit_for(hydro) == 12.0
    s = load_scenario("paper-3d")
    assert s.controller_thrust_limit() == s.controller.thrust_limit_for(s.model_parameters_resolved())


def test_the_scenario_layer_loads_without_the_layers_above():
    """Loading a scenario (no [plant] table) imports nothing of control, fmu, cosim, verify, report or the CLI."""
    code = (
        "import sys; from odin_cosim.scenario import load_scenario; load_scenario('paper-3d').to_toml(); "
        "above = sorted(m for m in sys.modules if m.split('.')[1:2] and m.split('.')[0] == 'odin_cosim' "
        "and m.split('.')[1] in ('control', 'fmu', 'cosim', 'verify', 'report', 'cli')); print(above)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])})
    assert out.stdout.strip() == "[]"


def test_apply_controller_overrides():
    s = load_scenario("paper-xy").replace(controller=ControllerSettings(model="paper"))
    out = apply_controller_overrides(s, {"mode": "paper", "horizon": 20, "tau_limit": 10.0}, "cfg.toml")
    assert out.controller.mode == "paper" and out.controller.horizon == 20 and out.controller.tau_limit == 10.0
    assert out.source == s.source
    # a key the paper controller does not use is refused, also one inherited from the scenario
    with pytest.raises(ScenarioError, match="controller.solver = 'ipopt' has no effect"):
        apply_controller_overrides(s, {"mode": "paper", "solver": "ipopt"}, "cfg.toml")
    # switching the mode drops the scenario's settings the new mode cannot use; keeping the mode refuses them
    switched = apply_controller_overrides(load_scenario("paper-xy"), {"mode": "paper"}, "cfg.toml")
    assert switched.controller.thrust_limit is None and switched.controller.mode == "paper"
    with pytest.raises(ScenarioError, match="controller.thrust_limit = 25.0 has no effect") as info:
        apply_controller_overrides(switched.replace(controller=switched.controller), {"tau_limit": 3.0, "thrust_limit": 25.0}, "cfg.toml")
    assert info.value.source == "cfg.toml"
    with pytest.raises(ScenarioError) as info:
        apply_controller_overrides(s, {"horizon": 3}, "cfg.toml")
    assert info.value.source == "cfg.toml" and info.value.field == "controller.horizon"
    assert "= 3" in str(info.value)
    with pytest.raises(ScenarioError) as info:
        apply_controller_overrides(s, {"horizn": 3}, "cfg.toml")
    assert info.value.field == "controller.horizn" and "'horizon'" in str(info.value)
    with pytest.raises(ScenarioError, match="cfg.toml: controller.sample_time = 0.015"):
        apply_controller_overrides(s, {"sample_time": 0.015}, "cfg.toml")
    with pytest.raises(ScenarioError, match="cfg.toml: controller = 'x' must be a table"):
        apply_controller_overrides(s, "x", "cfg.toml")


# ---------------------------------------------------------------- hypothesis round trip
_coord = st.floats(-20, 20, allow_nan=False, allow_infinity=False, width=64)
_pos = st.floats(1e-3, 100, allow_nan=False, allow_infinity=False)
_point = st.tuples(_coord, _coord, _coord)


@st.composite
def scenarios(draw):
    wps = draw(st.lists(_point, min_size=2, max_size=6).filter(lambda w: all(a != b for a, b in zip(w, w[1:]))))
    ends = (wps[0], wps[-1])
    obstacles = draw(
        st.lists(st.builds(Obstacle, _point, st.floats(0.05, 3.0)), max_size=4).filter(
            # the goal outside every obstacle, the start also outside the largest d_safe drawn (2 m)
            lambda obs: all(math.dist(o.center, e) > o.radius + HULL_RADIUS + m for o in obs for e, m in zip(ends, (2, 0)))
        )
    )
    h = draw(st.sampled_from([0.001, 0.005, 0.01, 0.02, 0.025]))
    vehicle = draw(st.sampled_from(sorted(PRESETS)))
    horizon = draw(st.integers(1, 40))
    ctrl = ControllerSettings(
        mode=draw(st.sampled_from(["nmpc", "paper"])),
        sample_time=h * draw(st.integers(1, 50)),
        horizon=horizon,
        control_horizon=draw(st.integers(1, horizon)),
        d_safe=draw(st.floats(0, 2)),
        apf=draw(st.booleans()),
        obstacle_constraints=draw(st.booleans()),
        solver=draw(st.sampled_from(["fast", "ipopt"])),
        model=draw(st.none() | st.sampled_from(sorted(PRESETS))),
        thrust_limit=draw(st.none() | _pos),
        tau_limit=draw(st.none() | _pos),
        k_rep=draw(st.none() | _pos),
        apf_influence=draw(st.none() | _pos),
        sensor_range=draw(_pos),
        position_weight=draw(st.floats(0, 100)),
        angle_weight=draw(st.floats(0, 100)),
        input_weight=draw(st.floats(0, 1)),
    )
    # the keys with no effect in the drawn mode are refused on load (and not written): keep them default
    defaults = ControllerSettings()
    ctrl = ctrl.replace(**{
        k: getattr(defaults, k) for k in CONTROLLER_KEYS if inapplicable_reason(ctrl, k) is not None
    })  # fmt: skip
    names = st.sampled_from(["mass", "inertia_z", "thrust_max", "damping_linear_x"])
    overrides = st.dictionaries(names, _pos, max_size=3)
    plant_overrides = draw(overrides)
    plant_max = PRESETS[vehicle].replace(**plant_overrides).thrust_max
    if ctrl.thrust_limit is not None and ctrl.thrust_limit > plant_max:
        ctrl = ctrl.replace(thrust_limit=plant_max)
    return Scenario(
        name=draw(st.from_regex(r"[A-Za-z0-9_-]{1,20}", fullmatch=True)),
        duration=draw(_pos),
        vehicle=vehicle,
        path=PathSpec(tuple(wps), draw(_pos)),
        obstacles=tuple(obstacles),
        current=draw(st.tuples(*[st.floats(-1, 1)] * 3)),
        controller=ctrl,
        communication_step=h,
        seed=draw(st.integers(0, 2**31)),
        goal_tolerance=draw(_pos),
        vehicle_parameters=plant_overrides,
        model_parameters=draw(overrides),
    )


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
@given(scenarios())
def test_round_trip_property(s):
    text = s.to_toml()
    again = scenario_from_dict(tomllib.loads(text), "<round-trip>")
    assert again == s.resolved()
    assert again.to_toml() == text
    assert again.plant_parameters() == s.plant_parameters()
    assert again.model_parameters_resolved() == s.model_parameters_resolved()


# ---------------------------------------------------------------- [start], [requirements], keys with no effect
@pytest.mark.parametrize(
    "table,field,needle",
    [
        ({"position": [1.0, 2.0]}, "start.position", "3 numbers"),
        ({"attitude": [0.0, math.nan, 0.0]}, "start.attitude", "finite"),
        ({"velocity": [0.0] * 5}, "start.velocity", "6 numbers"),
        ({"pos": [0.0, 0.0, 0.0]}, "start.pos", "not a known key"),
    ],
)
def test_bad_start_table(table, field, needle):
    with pytest.raises(ScenarioError) as info:
        scenario_from_dict({**BASE, "start": table}, "s.toml")
    assert info.value.field == field and needle in str(info.value)


def test_start_state_and_its_round_trip():
    s = scenario_from_dict({**BASE, "start": {"position": [0.5, 0, 0], "velocity": [0.1, 0, 0, 0, 0, 0.2]}})
    assert s.start_state.tolist() == [0.5, 0, 0, 0, 0, 0, 0.1, 0, 0, 0, 0, 0.2]
    assert scenario_from_dict(tomllib.loads(s.to_toml())) == s
    default = scenario_from_dict(BASE)
    assert default.start_state.tolist() == [0.0] * 12 and default.start.position == (0.0, 0.0, 0.0)


def test_requirements_table_and_the_goal_tolerance_alias():
    s = scenario_from_dict({**BASE, "requirements": {"min_clearance_m": 0.35, "goal_tolerance_m": 0.4}})
    assert s.requirements.min_clearance_m == 0.35 and s.goal_tolerance == 0.4
    alias = scenario_from_dict({**BASE, "goal_tolerance": 0.45})
    assert alias.requirements.goal_tolerance_m == 0.45
    again = scenario_from_dict(tomllib.loads(alias.to_toml()))
    assert again == alias and "goal_tolerance =" not in alias.to_toml()
    assert alias.replace(goal_tolerance=0.6).requirements.goal_tolerance_m == 0.6
    with pytest.raises(ScenarioError, match="requirements.tracking_rmse_m = 0 must be > 0"):
        scenario_from_dict({**BASE, "requirements": {"tracking_rmse_m": 0}}, "r.toml")


def test_with_mode_resets_what_the_new_mode_cannot_use():
    s = load_scenario("paper-xy")
    paper = with_mode(s, "paper", tau_limit=10.0)
    assert paper.controller.mode == "paper" and paper.controller.thrust_limit is None
    assert paper.controller.tau_limit == 10.0
    assert "thrust_limit" not in paper.to_toml() and "solver" not in tomllib.loads(paper.to_toml())["controller"]
    assert with_mode(paper, "nmpc").controller.tau_limit is None
