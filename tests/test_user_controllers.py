"""A user's own controller in the master, verify and campaigns: ``[controller] python = ...`` and ``fmu = ...``.

The obstacle-blind example (examples/controllers/blind.py) runs, collides, is
falsified by verify (its counterexample replays) and collides in a campaign
where ours does not; bad inputs are refused at load (exit 2, file and key
named); faults of a user's controller end the run like ours (exit 1, outputs
kept); the identity record names the controller everywhere.  The FMU driving
is checked with a small test FMU (tests/controller_fmu_helpers.py) whose law a
Python module mirrors exactly.
"""

from __future__ import annotations

import json
import sys
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tomli_w

from controller_fmu_helpers import build_test_controller, write_mirror_module
from odin_cosim.cli import main
from odin_cosim.cosim.master import run_scenario
from odin_cosim.errors import ScenarioError
from odin_cosim.files import file_sha256
from odin_cosim.scenario.definition import apply_controller_overrides, load_scenario, scenario_from_dict, with_mode

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "controllers"
BLIND = EXAMPLES / "blind.py"
STATE_COLUMNS = ["x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r"]
CMD_COLUMNS = [f"thrust_cmd_{i}" for i in range(1, 9)]
FOUR_FILES = {"trajectory.csv", "metrics.json", "scenario.toml", "report.html"}

CONTROLLER_MODULE = '''
import numpy as np

class Hover:
    """Zero thrust, and whatever the test asks for at a given update."""

    def __init__(self, scenario, mode):
        self.mode, self.k = mode, 0

    def update(self, t, state):
        self.k += 1
        if self.mode == "raise" and self.k == 4:
            raise ZeroDivisionError("injected in the user's update")
        if self.mode == "nan" and self.k == 3:
            return [0.0, 0.0, float("nan"), 0.0, 0.0, 0.0, 0.0, 0.0]
        if self.mode == "shape" and self.k == 2:
            return np.zeros(7)
        if self.mode == "none":
            return None
        return np.zeros(8)

def factory(scenario):
    return Hover(scenario, "ok")

def raising(scenario):
    return Hover(scenario, "raise")

def nan(scenario):
    return Hover(scenario, "nan")

def shape(scenario):
    return Hover(scenario, "shape")

def none(scenario):
    return Hover(scenario, "none")

def broken(scenario):
    raise RuntimeError("the factory cannot make it")

def no_update(scenario):
    return 42

NOT_CALLABLE = 3
'''


def _scenario(folder: Path, controller: dict, *, name: str = "user", duration: float = 1.0, **extra) -> Path:
    data = {"name": name, "duration": duration, "path": {"waypoints": [[0, 0, 0], [4, 0, 0]], "speed": 0.4},
            "obstacles": [{"center": [2.0, 0.0, 0.0], "radius": 0.4}], "controller": controller, **extra}
    path = Path(folder) / f"{name}.toml"
    path.write_text(tomli_w.dumps(data))
    return path


@pytest.fixture()
def hover(tmp_path) -> Path:
    """A folder with the module ``hover.py`` (factories that misbehave on purpose)."""
    (tmp_path / "hover.py").write_text(CONTROLLER_MODULE)
    return tmp_path


def _cli(*args) -> int:
    return main([*map(str, args), "--no-progress"])


# ---------------------------------------------------------------- the blind controller runs, and collides
def test_the_blind_controller_runs_collides_and_names_itself(tmp_path, capsys):
    out = tmp_path / "out"
    assert _cli("run", EXAMPLES / "blind-on-path.toml", "--out", out) == 0  # it ran: missing a requirement is not a fault
    assert {p.name for p in out.iterdir()} == FOUR_FILES
    assert "python controller blind:factory" in capsys.readouterr().out
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["collisions"] > 0 and metrics["min_clearance_m"] < 0 and metrics["goal_reached"]
    assert metrics["controller_mode"] == "python" and metrics["solver"] is None and metrics["d_safe_m"] is None
    assert metrics["controller"] == {"kind": "python", "name": "blind:factory", "module": "blind", "factory": "factory",
                                     "file": str(BLIND), "sha256": file_sha256(BLIND)}
    written = tomllib.loads((out / "scenario.toml").read_text())["controller"]
    assert written == {"sample_time": 0.1, "python": "blind:factory", "python_file": str(BLIND)}
    # the written scenario loads back equal from anywhere and replays exactly
    again = load_scenario(out / "scenario.toml")
    assert again == load_scenario(EXAMPLES / "blind-on-path.toml")
    replay = run_scenario(again)
    frame = pd.read_csv(out / "trajectory.csv")
    np.testing.assert_allclose(replay.trajectory[STATE_COLUMNS].to_numpy(), frame[STATE_COLUMNS].to_numpy(), atol=1e-8)
    assert "python blind:factory" in (out / "report.html").read_text()


def test_the_reference_of_a_user_controller_is_the_path_without_detour(tmp_path, test_fmus):
    from odin_cosim.control.reference import ReferencePath

    scenario = load_scenario(EXAMPLES / "blind-on-path.toml")
    result = run_scenario(scenario.replace(duration=5.0))
    frame = result.trajectory
    updates = frame["time"].to_numpy()[:-1:10]  # the controller's updates, every sample_time
    plain = ReferencePath(scenario.path.waypoints, scenario.path.speed).pose_at(updates)
    recorded = frame[["ref_x", "ref_y", "ref_z", "ref_phi", "ref_theta", "ref_psi"]].to_numpy()[:-1:10]
    np.testing.assert_allclose(recorded, plain, atol=1e-12)
    assert np.allclose(recorded[:, 1:], 0.0)  # straight through the obstacle at [4, 0, 0]: no detour
    assert set(frame["solver_status"]) == {"ok"} and result.metrics["solver_failures"] == 0
    assert result.metrics["thrust_limit_n"] == scenario.plant_parameters().thrust_max
    assert result.controller["kind"] == "python"
    # an FMU not of odin-cosim's making is judged against the bare path too
    from odin_cosim.fmu.controller_fmu import exported_by_odin_cosim

    theirs = apply_controller_overrides(scenario, {"fmu": str(test_fmus[2])}, "<test>")
    assert not exported_by_odin_cosim(theirs.controller.user)


# ---------------------------------------------------------------- module lookup and import
def test_the_module_is_found_next_to_the_file_first_then_on_sys_path(tmp_path, monkeypatch):
    here, elsewhere = tmp_path / "here", tmp_path / "elsewhere"
    here.mkdir(), elsewhere.mkdir()
    (elsewhere / "same.py").write_text(CONTROLLER_MODULE)
    (elsewhere / "only_there.py").write_text(CONTROLLER_MODULE)
    (here / "same.py").write_text(CONTROLLER_MODULE)
    monkeypatch.syspath_prepend(str(elsewhere))
    near = load_scenario(_scenario(here, {"python": "same:factory"}, name="near"))
    assert near.controller.user.file == (here / "same.py").resolve()
    far = load_scenario(_scenario(here, {"python": "only_there:factory"}, name="far"))
    assert far.controller.user.file == (elsewhere / "only_there.py").resolve()
    # a package module, with a relative import of its neighbour
    pkg = here / "mypkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "gains.py").write_text("ZERO = 0.0\n")
    (pkg / "ctrl.py").write_text("import numpy as np\nfrom .gains import ZERO\n\nclass C:\n    def update(self, t, x):\n"
                                 "        return np.full(8, ZERO)\n\ndef make(scenario):\n    return C()\n")
    packaged = load_scenario(_scenario(here, {"python": "mypkg.ctrl:make"}, name="packaged"))
    assert packaged.controller.user.file == (pkg / "ctrl.py").resolve()
    assert run_scenario(packaged).error is None


def test_two_modules_of_one_name_do_not_collide_and_a_changed_file_is_read_again(tmp_path):
    def module(folder: Path, value: float) -> Path:
        folder.mkdir(exist_ok=True)
        (folder / "const.py").write_text(f"import numpy as np\nclass C:\n    def update(self, t, x):\n"
                                         f"        return np.full(8, {value})\ndef factory(s):\n    return C()\n")
        return _scenario(folder, {"python": "const:factory"}, name="const", duration=0.3)

    a, b = module(tmp_path / "a", 0.5), module(tmp_path / "b", -0.5)
    first, second = run_scenario(load_scenario(a)), run_scenario(load_scenario(b))
    assert first.trajectory["thrust_cmd_1"].iloc[0] == 0.5 and second.trajectory["thrust_cmd_1"].iloc[0] == -0.5
    module(tmp_path / "a", 0.25)  # edited: the next run imports it again
    again = run_scenario(load_scenario(a))
    assert again.trajectory["thrust_cmd_1"].iloc[0] == 0.25
    assert again.controller["sha256"] != first.controller["sha256"]
    names = [n for n in sys.modules if n.startswith("_odin_user_const_")]
    assert len(names) >= 3 and len(set(names)) == len(names)


# ---------------------------------------------------------------- refused at load: exit 2, file and key named
@pytest.mark.parametrize("controller, field, text", [
    ({"python": "nowhere:factory"}, "controller.python", "no module 'nowhere' next to"),
    ({"python": "hover:missing"}, "controller.python", "has no attribute 'missing'"),
    ({"python": "hover:NOT_CALLABLE"}, "controller.python", "'NOT_CALLABLE' of module 'hover' .* is not callable"),
    ({"python": "hover"}, "controller.python", 'must be "module:factory"'),
    ({"python": "hover:factory", "fmu": "x.fmu"}, "controller.fmu", "are both given"),
    ({"python": "hover:factory", "mode": "paper"}, "controller.mode", "'paper' and controller.python are both given"),
    ({"python": "hover:factory", "mode": "nmpc"}, "controller.mode", "mode picks one of our controllers"),
    ({"python": "hover:factory", "horizon": 20}, "controller.horizon", "has no effect here: python = ... names your own"),
    ({"python": "hover:factory", "d_safe": 0.3}, "controller.d_safe", "has no effect here"),
    ({"python": "hover:factory", "model": "hydro"}, "controller.model", "has no effect here"),
    ({"python": "hover:factory", "state": ["a"] * 12}, "controller.state", "names a variable of a controller FMU"),
    ({"python_file": "hover.py"}, "controller.python_file", "has no effect without python"),
    ({"thrust": ["a"] * 8}, "controller.thrust", "has no effect without fmu"),
    ({"python": "hover:factory", "python_file": "gone.py"}, "controller.python_file", "does not exist"),
])
def test_bad_user_controllers_are_refused_at_load(hover, capsys, controller, field, text):
    file = _scenario(hover, controller)
    with pytest.raises(ScenarioError, match=text) as info:
        load_scenario(file)
    assert info.value.field == field and info.value.source == str(file)
    out = hover / "out"
    assert _cli("run", file, "--out", out) == 2
    err = capsys.readouterr().err
    assert str(file) in err and field in err and "Traceback" not in err
    assert not out.exists()


def test_a_module_whose_import_raises_is_refused_with_where(tmp_path):
    (tmp_path / "bad.py").write_text("import numpy\n\nx = 1\ny = x / 0\n")
    with pytest.raises(ScenarioError, match=r"importing .*bad\.py raised ZeroDivisionError: division by zero \(bad\.py:4\)"):
        load_scenario(_scenario(tmp_path, {"python": "bad:factory"}))
    (tmp_path / "syntax.py").write_text("def factory(s)\n    return 1\n")
    with pytest.raises(ScenarioError, match=r"SyntaxError.*\(syntax\.py:1\)"):
        load_scenario(_scenario(tmp_path, {"python": "syntax:factory"}, name="syntax"))


def test_model_parameters_have_no_effect_on_a_user_controller(hover):
    with pytest.raises(ScenarioError, match="model_parameters .* has no effect here") as info:
        load_scenario(_scenario(hover, {"python": "hover:factory"}, model_parameters={"mass": 30.0}))
    assert info.value.field == "model_parameters"


# ---------------------------------------------------------------- faults: exit 1, recorded, outputs kept
@pytest.mark.parametrize("factory, step, text", [
    ("raising", 30, r"python controller 'hover:raising': update\(t=0\.30 s\) raised ZeroDivisionError: "
                    r"injected in the user's update \(hover\.py:\d+\)"),
    ("nan", 20, r"returned a non-finite thrust: thrust_3 = nan"),
    ("shape", 10, r"returned shape \(7,\), not the 8 thrusts"),
    ("none", 0, r"returned None, not the 8 thrusts"),
    ("broken", 0, r"controller set-up failed: python controller 'hover:broken': broken\(scenario\) raised "
                  r"RuntimeError: the factory cannot make it \(hover\.py:\d+\)"),
    ("no_update", 0, r"no_update\(scenario\) returned an int without an update\(t, state\) method"),
])
def test_a_fault_of_a_user_controller_ends_the_run_and_keeps_the_outputs(hover, capsys, factory, step, text):
    out = hover / "out"
    assert _cli("run", _scenario(hover, {"python": f"hover:{factory}"}), "--out", out) == 1
    assert {p.name for p in out.iterdir()} == FOUR_FILES
    error = json.loads((out / "metrics.json").read_text())["error"]
    assert error["kind"] == "controller_error" and error["step"] == step
    assert pytest.approx(error["time"]) == step * 0.01
    import re

    assert re.search(text, error["message"]), error["message"]
    frame = pd.read_csv(out / "trajectory.csv")
    set_up = "set-up" in error["message"]
    assert len(frame) == (0 if set_up else step + 1)  # up to the fault (none when the set-up failed)
    err = capsys.readouterr().err
    assert "run failed: controller error" in err and "Traceback" not in err


def _campaign_tasks(scenario, folder: Path, copies: int = 1) -> list:
    """The tasks of a folder campaign over ``copies`` of ``scenario`` (resolved: it names the user's file by its path)."""
    from odin_cosim.verify.campaign.runner import iter_tasks
    from odin_cosim.verify.campaign.spec import load_campaign

    scenarios = folder / "campaign-scenarios"
    scenarios.mkdir()
    for k in range(copies):
        (scenarios / f"s{k}.toml").write_text(scenario.to_toml())
    campaign = folder / "campaign.toml"
    campaign.write_text('name = "users"\nscenarios = "campaign-scenarios/"\n[[configs]]\nname = "user"\n')
    return list(iter_tasks(load_campaign(campaign)))


def _campaign_task(scenario, folder: Path):
    """The one task of a folder campaign over ``scenario``."""
    (task,) = _campaign_tasks(scenario, folder)
    return task


def test_a_campaign_row_of_a_faulty_user_controller_is_failed(hover):
    from odin_cosim.verify.campaign.executor import execute_task

    scenario = load_scenario(_scenario(hover, {"python": "hover:raising"}))
    row = execute_task(_campaign_task(scenario, hover))
    assert row["status"] == "failed" and "controller error" in row["error"] and "ZeroDivisionError" in row["error"]


# ---------------------------------------------------------------- switching controllers keeps every key's effect
def test_overrides_switch_between_ours_and_a_users(hover):
    ours = load_scenario("paper-3d")
    (hover / "config.toml").write_text("")  # the file whose folder the module is taken from
    theirs = apply_controller_overrides(ours, {"python": "hover:factory"}, str(hover / "config.toml"))
    assert theirs.controller.mode == "python" and theirs.controller.user.file == (hover / "hover.py").resolve()
    assert theirs.controller.thrust_limit is None  # paper-3d's thrust_limit configures ours: reset
    assert "thrust_limit" not in tomllib.loads(theirs.to_toml())["controller"]
    assert scenario_from_dict(tomllib.loads(theirs.to_toml()), "<again>") == theirs.resolved()
    back = apply_controller_overrides(theirs, {"mode": "nmpc"}, "<config>")
    assert back.controller.user is None and back.controller.mode == "nmpc"
    assert with_mode(theirs, "paper").controller.user is None
    with pytest.raises(ScenarioError, match="horizon"):
        apply_controller_overrides(ours, {"python": "hover:factory", "horizon": 3}, str(hover / "config.toml"))


# ---------------------------------------------------------------- a remote worker gets the module as bytes
def test_shipped_module_files_are_used_where_the_client_path_does_not_exist(tmp_path):
    from odin_cosim.verify.campaign.executor import UserFilesPlugin, execute_task

    client = tmp_path / "client"
    client.mkdir()
    write_mirror_module(client, name="shipped")
    scenario = load_scenario(_scenario(client, {"python": "shipped:factory"}, duration=0.3))
    task = _campaign_task(scenario, client)
    plugin = UserFilesPlugin({str(client / "shipped.py"): (client / "shipped.py").read_bytes()})
    (client / "shipped.py").unlink()  # the worker has no such file: only the shipped bytes
    worker = type("Worker", (), {"local_directory": str(tmp_path / "worker")})()
    plugin.setup(worker)
    row = execute_task(task)
    assert row["status"] == "ok", row["error"]


# ---------------------------------------------------------------- controller FMUs
@pytest.fixture(scope="module")
def test_fmus(tmp_path_factory):
    folder = tmp_path_factory.mktemp("controller-fmus")
    return {v: build_test_controller(folder, fmi_version=v) for v in (2, 3)}


def _fmu_scenario(folder: Path, controller: dict, name: str = "fmu") -> Path:
    return _scenario(folder, controller, name=name, duration=3.0, start={"position": [0.3, -0.2, 0.1],
                     "velocity": [0.1, 0.05, 0.0, 0.0, 0.0, 0.02]}, current={"velocity": [0.05, 0.0, 0.0]})


@pytest.mark.parametrize("version", [2, 3])
def test_an_fmu_controller_drives_the_plant_exactly_like_its_python_mirror(tmp_path, test_fmus, version):
    write_mirror_module(tmp_path)
    mirror = run_scenario(load_scenario(_fmu_scenario(tmp_path, {"python": "mirror:factory"}, "mirror")))
    result = run_scenario(load_scenario(_fmu_scenario(tmp_path, {"fmu": str(test_fmus[version])})))
    assert result.error is None and mirror.error is None
    columns = STATE_COLUMNS + CMD_COLUMNS
    np.testing.assert_array_equal(result.trajectory[columns].to_numpy(), mirror.trajectory[columns].to_numpy())
    assert np.ptp(result.trajectory["x"].to_numpy()) > 0.05  # it moved
    assert result.trajectory["solve_ms"].dropna().unique().tolist() == [2.0]  # the FMU's solve_time (s) in ms
    token = "guid" if version == 2 else "instantiation_token"
    assert result.controller["kind"] == "fmu" and result.controller["name"] == "TestController"
    assert result.controller["fmi_version"] == f"{version}.0" and result.controller[token].startswith("{")
    assert result.controller["sha256"] == file_sha256(test_fmus[version])
    assert result.metrics["controller"] == result.controller


def test_a_renamed_fmu_controller_runs_with_the_name_mapping(tmp_path, test_fmus):
    state = [f"s{i}" for i in range(12)]
    rename = {**dict(zip(STATE_COLUMNS, state)), "thrust_1": "T1", "solver_status": "status"}
    fmu = build_test_controller(tmp_path, rename=rename)
    plain = run_scenario(load_scenario(_fmu_scenario(tmp_path, {"fmu": str(test_fmus[2])}, "plain")))
    table = {"fmu": fmu.name, "state": state, "thrust": ["T1", *[f"thrust_{i}" for i in range(2, 9)]],
             "solver_status": "status"}
    file = _fmu_scenario(tmp_path, table, "mapped")  # a relative fmu is taken from the file's folder
    mapped = load_scenario(file)
    assert mapped.controller.user.fmu == fmu.resolve() and mapped.controller.user.state == tuple(state)
    result = run_scenario(mapped)
    columns = STATE_COLUMNS + CMD_COLUMNS
    np.testing.assert_array_equal(result.trajectory[columns].to_numpy(), plain.trajectory[columns].to_numpy())
    written = tomllib.loads(mapped.to_toml())["controller"]
    assert written["fmu"] == str(fmu.resolve()) and written["state"] == state and "current" not in written


@pytest.mark.parametrize("change, table, field, text", [
    (dict(remove={"thrust_8"}), {}, "controller.thrust", r"has no variable 'thrust_8': the thrust output 'thrust_8' is missing"),
    (dict(rename={"x": "north"}), {}, "controller.state", r"no variable 'x': the state input 'x' is missing"),
    (dict(), {"state": ["n", *STATE_COLUMNS[1:]]}, "controller.state", r"no variable 'n': the state input 'n' \(for x\)"),
    (dict(), {"current": ["current_x", "current_y", "thrust_1"]}, "controller.fmu", r"names the variable 'thrust_1' more than once"),
    (dict(), {"current": ["x", "y"]}, "controller.current", r"must be 3 variable names .*, or \[\] for none"),
    (dict(remove={"solver_status"}), {"solver_status": "solver_status"}, "controller.solver_status",
     r"no variable 'solver_status': the solver status output"),
    (dict(), {"solved_status": ["0"]}, "controller.solved_status", "must be a non-empty array of integers"),
])
def test_an_fmu_that_does_not_fit_its_names_is_refused_at_load(tmp_path, change, table, field, text):
    fmu = build_test_controller(tmp_path, **change)
    with pytest.raises(ScenarioError, match=text) as info:
        load_scenario(_fmu_scenario(tmp_path, {"fmu": str(fmu), **table}))
    assert info.value.field == field


def test_the_plant_fmu_is_no_controller_fmu(tmp_path, fmu_path, capsys):
    file = _fmu_scenario(tmp_path, {"fmu": str(fmu_path)})
    assert _cli("run", file, "--out", tmp_path / "out") == 2
    err = capsys.readouterr().err
    assert "controller.state" in err and "the state input 'x' is not an input (causality='output'" in err
    assert not (tmp_path / "out").exists()


def test_an_fmu_without_optional_outputs_or_current_inputs_runs(tmp_path, test_fmus):
    fmu = build_test_controller(tmp_path, remove={"solver_status", "solve_time", "current_x", "current_y", "current_z"})
    result = run_scenario(load_scenario(_fmu_scenario(tmp_path, {"fmu": str(fmu), "current": []})))
    assert result.error is None and set(result.trajectory["solver_status"]) == {"ok"}
    # without the current input thrust_1 lacks the current's term of the law
    with_current = run_scenario(load_scenario(_fmu_scenario(tmp_path, {"fmu": str(test_fmus[2])}, "with")))
    first = result.trajectory["thrust_cmd_1"].iloc[0] - with_current.trajectory["thrust_cmd_1"].iloc[0]
    assert first == pytest.approx(-0.05)


@pytest.mark.parametrize("version", [2, 3])
def test_fmu_errors_and_non_finite_thrusts_are_faults(tmp_path, capsys, version):
    failing = build_test_controller(tmp_path, fmi_version=version, fail_at=1.0)
    out = tmp_path / "out"
    assert _cli("run", _fmu_scenario(tmp_path, {"fmu": str(failing)}), "--out", out) == 1
    error = json.loads((out / "metrics.json").read_text())["error"]
    call = "fmi2DoStep" if version == 2 else "fmi3DoStep"
    assert error["kind"] == "controller_error" and error["step"] == 100
    assert f"{call} returned Error at t=1: " in error["message"] and "fails on purpose" in error["message"]
    assert len(pd.read_csv(out / "trajectory.csv")) == 101
    nan = build_test_controller(tmp_path, fmi_version=version, nan_at=0.5)
    result = run_scenario(load_scenario(_fmu_scenario(tmp_path, {"fmu": str(nan)}, "nan")))
    assert result.error["step"] == 50 and "non-finite thrust: thrust_3 = nan" in result.error["message"]
    assert "Traceback" not in capsys.readouterr().err


def test_solver_status_counts_failed_solves_unless_declared_solved(tmp_path):
    fmu = build_test_controller(tmp_path, status=3)
    failing = run_scenario(load_scenario(_fmu_scenario(tmp_path, {"fmu": str(fmu)}, "failing")))
    assert failing.error["kind"] == "divergence" and "persistent solver failure" in failing.error["message"]
    assert set(failing.trajectory["solver_status"]) == {"solver_status_3"}
    solved = run_scenario(load_scenario(_fmu_scenario(tmp_path, {"fmu": str(fmu), "solved_status": [0, 3]}, "solved")))
    assert solved.error is None and solved.metrics["solver_failures"] == 0


def test_odin_cosims_own_controller_fmu_statuses():
    from types import SimpleNamespace

    from odin_cosim.fmu.controller_fmu import status_namer

    ours = status_namer(SimpleNamespace(generationTool="odin-cosim 0.1.0 (CasADi)", modelName="ODIN_NMPC"), None)
    assert [ours(c) for c in (0, 1, 2, 3, 4, 5, -1)] == ["ok", "ok", "ok", "fallback_shifted", "fallback_hold",
                                                          "fallback_hold", "solver_status_-1"]
    other = status_namer(SimpleNamespace(generationTool="Simulink", modelName="ODIN_NMPC"), None)
    assert [other(c) for c in (0, 1)] == ["ok", "solver_status_1"]
    assert status_namer(SimpleNamespace(generationTool="x", modelName="y"), (1, 2))(2) == "ok"


# ---------------------------------------------------------------- verify and campaigns
@pytest.mark.slow
def test_verify_falsifies_the_blind_controller_and_its_counterexample_replays(tmp_path, capsys):
    out = tmp_path / "verify"
    config = EXAMPLES / "verify-blind.toml"
    assert _cli("verify", "--config", config, "--max-examples", "3", "--seed", "0", "--out", out) == 1
    printed = capsys.readouterr().out
    assert "controller: python blind:factory (blind.py, sha256" in printed
    doc = json.loads((out / "verification.json").read_text())
    assert doc["controller_identity"] == {"kind": "python", "name": "blind:factory", "module": "blind",
                                          "factory": "factory", "file": str(BLIND), "sha256": file_sha256(BLIND)}
    assert doc["controller"]["python_file"] == str(BLIND) and doc["controller_d_safe_m"] is None
    safety = doc["properties"]["safety"]
    assert safety["held"] is False and safety["worst_margin"] < 0 and safety["replay_reproduced"] is True
    # the replay command works on its own: the counterexample names the module's file
    counterexample = Path(safety["counterexample"])
    assert tomllib.loads(counterexample.read_text())["controller"]["python_file"] == str(BLIND)
    replay_out = tmp_path / "replay"
    assert _cli("run", counterexample, "--out", replay_out) == 0
    assert json.loads((replay_out / "metrics.json").read_text())["min_clearance_m"] < 0.2
    assert "yours (python blind:factory" in (out / "verification.html").read_text()  # no linear analysis of ours


@pytest.mark.slow
def test_the_api_verifies_a_user_controller_named_from_the_working_folder(tmp_path, monkeypatch):
    import odin_cosim

    monkeypatch.chdir(EXAMPLES)
    result = odin_cosim.verify(controller={"python": "blind:factory"}, vehicle="paper", max_examples=1, seed=1,
                               out=tmp_path)
    doc = result.to_dict()
    assert doc["controller"] == {"python": "blind:factory", "python_file": str(BLIND)}
    assert doc["controller_identity"]["file"] == str(BLIND) and result.linear is None
    assert doc["examples_run"] >= 1


@pytest.mark.slow
def test_a_campaign_shows_the_blind_controller_colliding_where_ours_does_not(tmp_path, capsys):
    import shutil

    folder = tmp_path / "campaign"
    folder.mkdir()
    shutil.copy(BLIND, folder / "blind.py")  # the module next to the campaign file
    spec = tomllib.loads((EXAMPLES / "campaign-blind.toml").read_text())
    spec["runs"] = 3
    (folder / "c.toml").write_text(tomli_w.dumps(spec))
    out = tmp_path / "out"
    assert _cli("campaign", folder / "c.toml", "--workers", "2", "--out", out) == 0
    printed = capsys.readouterr().out
    assert "paired ours vs blind on 3 fields: collision only ours 0, only blind 3" in printed
    doc = json.loads((out / "campaign.json").read_text())
    ours, blind = doc["configs"]["ours"], doc["configs"]["blind"]
    assert ours["collisions"] == 0 and blind["collisions"] == 3 and blind["collision_rate_ci"][0] > 0
    paired = doc["paired"][0]["outcomes"]["collision"]
    assert (paired["only_a"], paired["only_b"], paired["both"]) == (0, 3, 0)
    identities = doc["campaign"]["controllers"]
    assert identities["ours"] == {"kind": "nmpc", "name": "NMPC-APF (odin-cosim)"}
    assert identities["blind"]["file"] == str(folder / "blind.py") and identities["blind"]["sha256"] == file_sha256(BLIND)
    import sqlite3

    with sqlite3.connect(out / "campaign.db") as db:
        meta = json.loads(db.execute("SELECT value FROM meta WHERE key = 'campaign'").fetchone()[0])
    assert meta["controllers"] == identities
    assert "python blind:factory (blind.py" in (out / "campaign.html").read_text()
    # the same numbers serially
    again = tmp_path / "again"
    assert _cli("campaign", folder / "c.toml", "--workers", "1", "--out", again) == 0
    other = json.loads((again / "campaign.json").read_text())
    assert other["configs"] == doc["configs"] and other["paired"] == doc["paired"]
    # a changed module is another campaign: resume refuses it
    (folder / "blind.py").write_text(BLIND.read_text() + "\n# changed\n")
    assert _cli("campaign", folder / "c.toml", "--workers", "1", "--out", again, "--resume") == 2
    assert "holds another campaign" in capsys.readouterr().err


@pytest.mark.slow
def test_a_remote_scheduler_ships_the_module_to_its_workers(tmp_path, fmu_path):
    """Through a scheduler's address (as for a remote one) the workers import the shipped bytes, not the path."""
    from distributed import LocalCluster

    from odin_cosim.verify.campaign.executor import run_dask

    client_folder = tmp_path / "client"
    client_folder.mkdir()
    module = write_mirror_module(client_folder, name="remote_mirror")
    scenario = load_scenario(_scenario(client_folder, {"python": "remote_mirror:factory"}, duration=0.5))
    tasks = _campaign_tasks(scenario, client_folder, copies=2)
    files = {str(module): module.read_bytes()}
    module.unlink()  # not on this machine any more: only the shipped bytes can serve
    rows = []
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        seen = run_dask(tasks, rows.append, fmu_bytes=fmu_path.read_bytes(), scheduler=cluster.scheduler_address,
                        user_files=files)
    assert seen == 1 and [r["status"] for r in rows] == ["ok", "ok"], [r.get("error") for r in rows]


def test_the_reference_pose_an_update_records_is_pose_at_bit_for_bit():
    from odin_cosim.control import external

    reference = external.user_reference(load_scenario("paper-3d"))
    for t in np.linspace(-1.0, reference.end_time + 2.0, 1201):
        np.testing.assert_array_equal(external._reference_pose(reference, float(t)), reference.pose_at(float(t)))
