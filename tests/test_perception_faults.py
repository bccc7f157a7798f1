"""[perception], [[faults]] and [controller] delay_s: validation, the sonar, the actuation, closed-loop runs."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

from odin_cosim.cli import main
from odin_cosim.control.reference import ReferencePath, TimeShiftedReference
from odin_cosim.cosim.master import run_scenario
from odin_cosim.scenario.definition import Obstacle, load_scenario
from odin_cosim.scenario.faults import ThrusterFault
from odin_cosim.scenario.perception import PerceptionSpec, world_seed_sequence
from odin_cosim.world.actuators import Actuation
from odin_cosim.world.perception import Sonar

BASE = """
name = "world-check"
duration = 2.0
[path]
waypoints = [[0, 0, 0], [1, 0, 0], [2, 1, 0]]
speed = 0.5
[[obstacles]]
center = [1.0, 1.0, 0.0]
radius = 0.3
"""

BAD = [
    ("range", "[perception]\nrange_m = 0\n", ["perception.range_m", "> 0"]),
    ("probability", "[perception]\ndetection_probability = 1.5\n", ["perception.detection_probability"]),
    ("unknown", "[perception]\nrange = 5\n", ["perception.range", "range_m"]),
    ("seed", "[perception]\nseed = -1\n", ["perception.seed"]),
    ("thruster", "[[faults]]\nthruster = 9\nat_s = 1.0\neffect = \"dead\"\n", ["faults[0].thruster", "1..8"]),
    ("effect", "[[faults]]\nthruster = 1\nat_s = 1.0\neffect = \"broken\"\n", ["faults[0].effect"]),
    ("stuck-value", "[[faults]]\nthruster = 1\nat_s = 1.0\neffect = \"stuck\"\n", ["faults[0].value_n", "missing"]),
    ("gain", "[[faults]]\nthruster = 2\nat_s = 1.0\neffect = \"weak\"\ngain = 1.5\n", ["faults[0].gain"]),
    ("twice", "[[faults]]\nthruster = 2\nat_s = 1.0\neffect = \"dead\"\n[[faults]]\nthruster = 2\nat_s = 2.0\n"
              "effect = \"dead\"\n", ["faults[1].thruster", "one fault per thruster"]),
    ("delay", "[controller]\ndelay_s = 0.015\n", ["controller.delay_s", "communication steps"]),
    ("delay-negative", "[controller]\ndelay_s = -0.1\n", ["controller.delay_s", ">= 0"]),
]


@pytest.mark.parametrize("label,extra,needles", BAD, ids=[b[0] for b in BAD])
def test_bad_world_table_exits_2_naming_file_and_field(tmp_path, capsys, label, extra, needles):
    path = tmp_path / f"{label}.toml"
    path.write_text(textwrap.dedent(BASE) + extra)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert path.name in err and "Traceback" not in err
    for needle in needles:
        assert needle in err, f"{needle!r} not in {err!r}"
    assert not out.exists()


def _scenario(**tables):
    data = {"name": "w", "duration": 2.0, "path": {"waypoints": [[0, 0, 0], [1, 0, 0], [2, 1, 0]], "speed": 0.5},
            "obstacles": [{"center": [1.0, 1.0, 0.0], "radius": 0.3}]}
    data.update(tables)
    return load_scenario(data)


def test_world_tables_round_trip_through_toml():
    import tomllib

    from odin_cosim.scenario.definition import scenario_from_dict

    s = _scenario(perception={"range_m": 3.0, "seed": 4},
                  faults=[{"thruster": 3, "at_s": 1.0, "effect": "stuck", "value_n": 2.0}],
                  controller={"delay_s": 0.05})
    again = scenario_from_dict(tomllib.loads(s.to_toml()), "again.toml")
    assert again == s and again.perception.seed == 4 and again.faults[0].value_n == 2.0


def test_default_seed_is_stable_and_depends_on_the_content():
    a, b = _scenario(perception={}), _scenario(perception={})
    assert world_seed_sequence(a, "perception").generate_state(4).tolist() == \
        world_seed_sequence(b, "perception").generate_state(4).tolist()
    other = a.replace(seed=1)
    assert world_seed_sequence(a, "perception").generate_state(4).tolist() != \
        world_seed_sequence(other, "perception").generate_state(4).tolist()
    assert world_seed_sequence(a, "perception").generate_state(2).tolist() != \
        world_seed_sequence(a, "navigation").generate_state(2).tolist()


def _walk(sonar, far_x=0.0, steps=60, dt=0.1):
    """Move the vehicle along x; the known sets over time."""
    out = []
    for k in range(steps):
        known = sonar.update(k * dt, np.array([far_x + 0.05 * k, 0, 0] + [0.0] * 9))
        if known is not None:
            out.append((k, [(o.index, o.center, o.radius, o.detections) for o in known]))
    return out


def test_detections_are_deterministic_and_noisy():
    obstacles = [Obstacle((2.0, 0.5, 0.0), 0.4), Obstacle((3.0, -1.0, 0.0), 0.3)]
    spec = PerceptionSpec(range_m=5.0, detection_probability=0.7, position_sigma_m=0.1, radius_sigma_m=0.05)
    first = _walk(Sonar(spec, obstacles, np.random.SeedSequence(11)))
    assert first == _walk(Sonar(spec, obstacles, np.random.SeedSequence(11)))
    assert first != _walk(Sonar(spec, obstacles, np.random.SeedSequence(12)))
    index, center, radius, count = first[0][1][0]
    assert center != obstacles[index].center  # noisy
    assert count == 1


def test_latency_and_first_detection_times():
    spec = PerceptionSpec(range_m=10.0, detection_probability=1.0, scan_period_s=0.5, latency_s=0.3)
    sonar = Sonar(spec, [Obstacle((2.0, 0.0, 0.0), 0.3)], np.random.SeedSequence(0))
    changes = _walk(sonar, steps=12)
    assert sonar.first_detection_s == [0.0]
    assert [k for k, _ in changes] == [3, 8]  # scans at 0.0 and 0.5 s, known 0.3 s later


def test_an_obstacle_beyond_range_stays_unknown():
    spec = PerceptionSpec(range_m=2.0, detection_probability=1.0)
    near, far = Obstacle((1.5, 0.0, 0.0), 0.3), Obstacle((20.0, 0.0, 0.0), 1.0)
    sonar = Sonar(spec, [near, far], np.random.SeedSequence(3))
    changes = _walk(sonar)
    assert changes and all(all(o[0] == 0 for o in known) for _, known in changes)
    assert sonar.first_detection_s[1] is None


class _RecordingPlant:
    def __init__(self):
        self.thrust = np.zeros(8)
        self.per_step = []

    def set_thrust(self, u):
        self.thrust = np.array(u, dtype=float)

    def advance(self, h, states):
        for i in range(len(states)):
            self.per_step.append(self.thrust.copy())
            states[i] = 0.0
        return len(states), None


@pytest.mark.parametrize("delay_steps", [0, 3, 10, 14])
def test_delay_shifts_the_applied_command_by_exactly_delay_s(delay_steps):
    h, ratio, periods = 0.01, 10, 6
    actuation = Actuation((), delay_steps * h, h)
    plant, applied, after = _RecordingPlant(), np.full((ratio * periods + 1, 8), np.nan), np.zeros((ratio, 12))
    commands = np.zeros((ratio * periods, 8))
    for p in range(periods):
        u = np.full(8, float(p + 1))
        commands[p * ratio: (p + 1) * ratio] = u
        actuation.advance(plant, p * ratio, ratio, u, h, after, applied)
    got = np.array(plant.per_step)
    np.testing.assert_array_equal(got[delay_steps:], commands[: len(commands) - delay_steps])
    np.testing.assert_array_equal(got[:delay_steps], 0.0)
    np.testing.assert_array_equal(applied[:-1], got)


def test_faults_act_from_their_step_on():
    h = 0.01
    faults = (ThrusterFault(1, 0.25, "dead"), ThrusterFault(2, 0.0, "stuck", value_n=3.0),
              ThrusterFault(3, 0.1, "weak", gain=0.5, known_after_s=0.2))
    actuation = Actuation(faults, 0.0, h)
    plant, applied, after = _RecordingPlant(), np.full((41, 8), np.nan), np.zeros((10, 12))
    for p in range(4):
        actuation.advance(plant, p * 10, 10, np.full(8, 10.0), h, after, applied)
    got = np.array(plant.per_step)
    assert (got[:25, 0] == 10.0).all() and (got[25:, 0] == 0.0).all()
    assert (got[:, 1] == 3.0).all()
    assert (got[:10, 2] == 10.0).all() and (got[10:, 2] == 5.0).all()
    assert actuation.newly_known(0.29) is None
    assert [f.thruster for f in actuation.newly_known(0.3)] == [3]
    assert actuation.newly_known(0.4) is None


def test_shifted_reference_keeps_the_arc_length():
    s = load_scenario("paper-3d")
    bare = ReferencePath.for_path(s.path, ())
    detoured = ReferencePath.for_path(s.path, s.obstacles)
    shifted = TimeShiftedReference.continuing(bare, detoured, 12.0)
    assert shifted.s_at(12.0) == pytest.approx(bare.s_at(12.0), abs=1e-6)
    assert shifted.end_time > bare.end_time
    np.testing.assert_allclose(shifted.horizon(12.0, 0.1, 3), detoured.horizon(12.0 - shifted.offset, 0.1, 3))


def _short(**changes):
    s = load_scenario("paper-3d")
    return s.replace(duration=3.0, **changes)


def test_a_run_with_delay_applies_each_command_delay_s_later(fmu_path):
    s = _short()
    s = s.replace(controller=s.controller.replace(delay_s=0.05))
    frame = run_scenario(s, fmu_path=fmu_path).trajectory
    thrust, cmd = frame["thrust_1"].to_numpy(), frame["thrust_cmd_1"].to_numpy()
    np.testing.assert_array_equal(thrust[5:-1], np.clip(cmd[:-6], -25.0 * 2, 25.0 * 2)[: len(thrust[5:-1])])
    assert (thrust[:5] == 0.0).all()


def test_a_run_without_world_tables_has_no_world_figures(fmu_path):
    from odin_cosim.report.world_figures import world_figures

    assert world_figures(run_scenario(_short().replace(duration=0.5), fmu_path=fmu_path)) == {}


def test_a_dead_thruster_records_zero_from_at_s(fmu_path):
    s = _short(faults=(ThrusterFault(1, 1.0, "dead"),))
    result = run_scenario(s, fmu_path=fmu_path)
    frame = result.trajectory
    assert (frame.loc[frame.time >= 1.0 - 1e-9, "thrust_1"] == 0.0).all()
    assert (frame.loc[frame.time < 1.0, "thrust_1"] != 0.0).any()
    assert result.metrics["faults"][0]["applied_from_s"] == 1.0 and result.metrics["faults_applied"] == 1
    assert any(e["kind"] == "thruster_fault" for e in result.events)


def test_a_known_dead_thruster_keeps_the_fast_solver(fmu_path):
    """The fast solver takes the fault's bounds at run time: no IPOPT, the dead thruster planned at 0 N."""
    s = _short(faults=(ThrusterFault(1, 1.0, "dead", known_after_s=0.5),))
    frame = run_scenario(s, fmu_path=fmu_path).trajectory
    known = frame.loc[frame.time >= 1.5 - 1e-9]
    assert len(known) > 10 and (known["solver_status"] == "ok").all(), known["solver_status"].unique()
    assert (known["thrust_cmd_1"] == 0.0).all() and (known["thrust_1"] == 0.0).all()


def test_perceived_run_counts_known_obstacles(fmu_path):
    s = _short(perception=PerceptionSpec(range_m=2.0, detection_probability=1.0))
    result = run_scenario(s, fmu_path=fmu_path)
    known = result.trajectory["known_obstacles"].to_numpy()
    assert known[0] == 0 and known.max() == 1  # only the first obstacle comes within 2 m in 3 s
    assert known[-1] == known[-2] == 1  # the last row (the state after the final step) keeps the count
    assert result.metrics["first_detection_s"]["1"] is None and result.metrics["first_detection_s"]["0"] is not None
    from odin_cosim.report.run_report import render_run_report
    from odin_cosim.report.world_figures import world_figures

    figures = world_figures(result)
    assert set(figures) == {"world_scene", "world_timeline"}
    names = {trace.name for trace in figures["world_scene"].data}
    assert "perceived obstacles (the controller's tracks)" in names and "true obstacles" in names
    assert 'id="world"' in render_run_report(result)


@pytest.mark.slow
def test_acceptance_thruster_1_dead_from_10_s_known_after_half_a_second(fmu_path):
    s = load_scenario("paper-3d").replace(faults=(ThrusterFault(1, 10.0, "dead", known_after_s=0.5),))
    result = run_scenario(s, fmu_path=fmu_path)
    frame, m = result.trajectory, result.metrics
    assert m["goal_reached"] and m["min_clearance_m"] >= 0.2
    assert (frame.loc[frame.time >= 10.0 - 1e-9, "thrust_1"] == 0.0).all()


def test_known_obstacles_is_an_stl_signal():
    import pandas as pd

    from odin_cosim.cosim.stl import signal_values

    s = _scenario(perception={})
    frame = pd.DataFrame({"time": [0.0, 0.1, 0.2], "known_obstacles": [0.0, 0.0, 1.0]})
    values = signal_values(frame, s, s.requirements, ["known_obstacles"])["known_obstacles"]
    np.testing.assert_array_equal(values, [0.0, 0.0, 1.0])


def test_the_search_space_draws_the_world_when_asked():
    from odin_cosim.verify.parameterization import ScenarioSpace
    from odin_cosim.verify.strategies import FieldSettings
    from odin_cosim.verify.world_space import WORLD_BLOCK_SIZE, world_from_table

    world = world_from_table({"perception.range_m": [1.0, 6.0], "fault_probability": 1.0,
                              "fault_window_s": [2.0, 10.0], "fault_known_after_s": 0.5}, "w.toml")
    plain = ScenarioSpace(vehicle="paper")
    space = ScenarioSpace(vehicle="paper", settings=FieldSettings(world=world))
    assert space.dimension == plain.dimension + WORLD_BLOCK_SIZE
    u = np.full(space.dimension, 0.3)
    a, b = space.scenario(u), space.scenario(u)
    assert a == b and a.perception is not None and a.perception.seed is not None
    assert 1.0 <= a.perception.range_m <= 6.0 and len(a.faults) == 1 and 2.0 <= a.faults[0].at_s <= 10.0
    assert plain.scenario(np.full(plain.dimension, 0.3)).perception is None


def test_the_search_space_draws_navigation_and_drift_with_the_same_seed():
    from odin_cosim.verify.parameterization import ScenarioSpace
    from odin_cosim.verify.strategies import FieldSettings
    from odin_cosim.verify.world_space import world_from_table

    world = world_from_table({"navigation.preset": "poor", "navigation.fix_sigma_m": [0.2, 1.0],
                              "disturbance.current_sigma_mps": [0.0, 0.1]}, "w.toml")
    space = ScenarioSpace(vehicle="paper", settings=FieldSettings(world=world))
    a = space.scenario(np.linspace(0.2, 0.8, space.dimension))
    b = space.scenario(np.linspace(0.7, 0.3, space.dimension))
    assert a.navigation.preset == "poor" and 0.2 <= a.navigation.fix_sigma_m <= 1.0
    assert a.navigation.seed is not None and a.navigation.seed == a.disturbance.seed
    assert 0.0 <= a.disturbance.current_sigma_mps <= 0.1 and a.perception is None and not a.faults
    assert (a.navigation.fix_sigma_m, a.navigation.seed) != (b.navigation.fix_sigma_m, b.navigation.seed)
    # a fixed preset alone gives every example that preset's figures, with a drawn seed
    only = world_from_table({"navigation.preset": "typical"}, "w.toml")
    c = ScenarioSpace(vehicle="paper", settings=FieldSettings(world=only))
    assert c.scenario(np.full(c.dimension, 0.5)).navigation.preset == "typical"


@pytest.mark.parametrize("table,needle", [({"perception.range_m": [-1.0, 2.0]}, "world.perception.range_m"),
                                          ({"navigation.preset": "great"}, "world.navigation.preset"),
                                          ({"navigation.fix_sigma_m": [-1.0, 1.0]}, "world.navigation.fix_sigma_m"),
                                          ({"disturbance.current_sigma_mps": [0.1, 0.0]},
                                           "world.disturbance.current_sigma_mps"),
                                          ({"fault_probability": 2.0}, "world.fault_probability"),
                                          ({"fault_effect": "weak"}, "world.fault_gain"),
                                          ({"sonar": 1}, "world.sonar")])
def test_a_bad_world_table_names_its_key(table, needle):
    from odin_cosim.errors import ScenarioError
    from odin_cosim.verify.world_space import world_from_table

    with pytest.raises(ScenarioError, match=needle.replace(".", r"\.")):
        world_from_table(table, "w.toml")


@pytest.mark.parametrize("extra,needle", [('[boundary]\nparameter = "perception.range"\nlow = 1\nhigh = 2\n',
                                           "boundary.parameter"),
                                          ('[boundary]\nparameter = "perception.range_m"\nlow = 3\nhigh = 2\n',
                                           "boundary.high"),
                                          ('[boundary]\nparameter = "perception.range_m"\nlow = -1\nhigh = 2\n',
                                           "range_m")])
def test_a_bad_boundary_config_exits_2(tmp_path, capsys, extra, needle):
    path = tmp_path / "b.toml"
    path.write_text('scenario = "paper-3d"\n' + extra)
    assert main(["verify", "--config", str(path), "--method", "bisection", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "b.toml" in err and needle in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_bisection_brackets_a_boundary(monkeypatch):
    from odin_cosim.verify import boundary

    settings = boundary.BoundarySettings(load_scenario("paper-3d"), "perception.range_m", 0.1, 4.0, 0.1)

    def fake(settings_, value, seed, requirements):
        scenario = boundary.with_parameter(settings_.scenario, settings_.parameter, value, seed)
        assert scenario.perception.range_m == value and scenario.perception.seed == seed
        held = value >= 1.234
        return {"value": value, "held": held, "margins": {}, "min_clearance_m": 0.0, "goal_reached": True}, None

    monkeypatch.setattr(boundary, "_probe", fake)
    result = boundary.find_boundary(settings, None, seed=3)
    assert result.failing < 1.234 <= result.boundary and result.boundary - result.failing <= 0.1


def test_a_renamed_copy_has_the_same_default_noise():
    a = _scenario(perception={})
    assert world_seed_sequence(a, "perception").generate_state(4).tolist() == \
        world_seed_sequence(a.replace(name="renamed"), "perception").generate_state(4).tolist()


OBSERVER = '''
import json, os
import numpy as np

class Observer:
    def __init__(self, scenario):
        self.log = {"obstacles_at_start": len(scenario.obstacles), "seen": [], "faults": []}
    def update(self, t, state):
        return np.zeros(8)
    def observe_obstacles(self, obstacles):
        self.log["seen"].append([o.index for o in obstacles])
        self._write()
    def observe_thrusters(self, faults):
        self.log["faults"].append([f.thruster for f in faults])
        self._write()
    def _write(self):
        with open(os.environ["OBSERVER_LOG"], "w") as f:
            json.dump(self.log, f)

def factory(scenario):
    return Observer(scenario)
'''


def test_a_python_controller_is_told_what_the_sonar_sees_and_the_faults(tmp_path, monkeypatch, fmu_path):
    import json

    (tmp_path / "observer.py").write_text(OBSERVER)
    log = tmp_path / "log.json"
    monkeypatch.setenv("OBSERVER_LOG", str(log))
    scenario_file = tmp_path / "s.toml"
    scenario_file.write_text(textwrap.dedent(BASE) + '[controller]\npython = "observer:factory"\n'
                             "[perception]\nrange_m = 10.0\ndetection_probability = 1.0\nlatency_s = 0.0\n"
                             '[[faults]]\nthruster = 2\nat_s = 0.5\neffect = "dead"\nknown_after_s = 0.2\n')
    s = load_scenario(scenario_file).replace(duration=1.0)
    run_scenario(s, fmu_path=fmu_path)
    got = json.loads(log.read_text())
    assert got["obstacles_at_start"] == 0 and got["seen"][0] == [0] and got["faults"] == [[2]]


def test_bisection_needs_a_boundary_config_and_a_boundary_config_needs_bisection(tmp_path, capsys):
    assert main(["verify", "--method", "bisection", "--out", str(tmp_path / "o")]) == 2
    assert "[boundary]" in capsys.readouterr().err
    path = tmp_path / "b.toml"
    path.write_text('scenario = "paper-3d"\n[boundary]\nparameter = "perception.range_m"\nlow = 1\nhigh = 2\n')
    assert main(["verify", "--config", str(path), "--method", "random", "--out", str(tmp_path / "o")]) == 2
    assert "bisection" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
