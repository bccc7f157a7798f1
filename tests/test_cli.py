"""The command line: bad input gives exit code 2, a message naming file and field, and no output."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from odin_cosim.cli import main

VALID = """
name = "cli-check"
duration = 2.0
vehicle = "paper"
[path]
waypoints = [[0, 0, 0], [1, 0, 0], [2, 1, 0]]
speed = 0.5
[[obstacles]]
center = [1.0, 1.0, 0.0]
radius = 0.3
"""

BAD_CASES = [
    ("radius", VALID.replace("radius = 0.3", "radius = -0.3"), ["obstacles[0].radius", "-0.3"]),
    ("waypoints", VALID.replace("[[0, 0, 0], [1, 0, 0], [2, 1, 0]]", "[[0, 0, 0]]"), ["path.waypoints"]),
    ("repeat", VALID.replace("[[0, 0, 0], [1, 0, 0], [2, 1, 0]]", "[[0, 0, 0], [0, 0, 0], [2, 1, 0]]"), ["waypoints"]),
    ("nan", VALID.replace("speed = 0.5", "speed = nan"), ["path.speed"]),
    ("start-inside", VALID.replace("center = [1.0, 1.0, 0.0]", "center = [0.1, 0.0, 0.0]"), ["obstacles[0]"]),
    ("goal-inside", VALID.replace("center = [1.0, 1.0, 0.0]", "center = [2.0, 1.1, 0.0]"), ["obstacles[0]"]),
    ("sample-time", VALID + "[controller]\nsample_time = 0.015\n", ["controller.sample_time", "0.015"]),
    ("horizon", VALID + "[controller]\nhorizon = 5\ncontrol_horizon = 8\n", ["control_horizon"]),
    ("control-horizon", VALID + "[controller]\ncontrol_horizon = 0\n", ["control_horizon"]),
    ("malformed", VALID.replace("speed = 0.5", "speed = = 0.5"), ["line"]),
    ("unknown-key", VALID.replace("speed = 0.5", "speed = 0.5\nspeeed = 1"), ["speeed"]),
]


@pytest.mark.parametrize("label,text,needles", BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_scenario_exits_2_names_field_and_writes_nothing(tmp_path, capsys, label, text, needles):
    path = tmp_path / f"{label}.toml"
    path.write_text(textwrap.dedent(text))
    out = tmp_path / "out"
    code = main(["run", str(path), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert path.name in err
    for needle in needles:
        assert needle in err, f"{needle!r} not in {err!r}"
    assert "Traceback" not in err
    assert not out.exists()


def test_missing_file_and_unknown_builtin_exit_2(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")]) == 2
    assert "nope.toml" in capsys.readouterr().err
    assert main(["run", "no-such-builtin", "--out", str(tmp_path / "o")]) == 2
    assert "no-such-builtin" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_console_script_reports_without_traceback(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(VALID.replace("radius = 0.3", "radius = 0"))
    proc = subprocess.run(
        [sys.executable, "-m", "odin_cosim.cli", "run", str(path), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 2
    assert "obstacles[0].radius" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_scenarios_lists_the_builtins(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    for name in ("paper-3d", "paper-xy", "paper-climb"):
        assert name in out


# ---------------------------------------------------------------- runs through the FMU (short)
import json  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

import odin_cosim.control.controller as controller_module  # noqa: E402
from odin_cosim.cosim import master  # noqa: E402
from odin_cosim.cosim.master import DivergenceLimits, run_scenario  # noqa: E402
from odin_cosim.cosim.metrics import time_to_goal  # noqa: E402
from odin_cosim.cosim.results import THRUST_CMD_COLUMNS, THRUST_COLUMNS  # noqa: E402
from odin_cosim.scenario.definition import load_scenario, scenario_from_dict  # noqa: E402
from odin_cosim.errors import FMUError  # noqa: E402
from odin_cosim.fmu.plant import Plant  # noqa: E402
from odin_cosim.model.allocation import allocation_matrix  # noqa: E402

SHORT = """
name = "short"
duration = 1.0
vehicle = "paper"
[path]
waypoints = [[0.5, 0.3, -0.2], [2, 1, 0], [3, 2, 0.5]]
speed = 0.5
[[obstacles]]
center = [2.0, 2.0, 0.0]
radius = 0.3
"""

FOUR_FILES = {"trajectory.csv", "metrics.json", "scenario.toml", "report.html"}


def _run(tmp_path, text, *extra):
    path = tmp_path / "scenario.toml"
    path.write_text(textwrap.dedent(text))
    out = tmp_path / "out"
    code = main(["run", str(path), "--out", str(out), "--no-progress", *extra])
    return code, out


def _metrics(out):
    return json.loads((out / "metrics.json").read_text())


def test_start_row_equals_the_start_table(tmp_path, fmu_path, capsys):
    text = SHORT + "[start]\nposition = [0.6, 0.2, -0.3]\nattitude = [0.05, -0.02, 0.3]\nvelocity = [0.1, 0, 0, 0, 0, 0.05]\n"
    code, out = _run(tmp_path, text)
    assert code == 0, capsys.readouterr().err
    row0 = pd.read_csv(out / "trajectory.csv").iloc[0]
    expected = [0.6, 0.2, -0.3, 0.05, -0.02, 0.3, 0.1, 0, 0, 0, 0, 0.05]
    names = ["x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r"]
    np.testing.assert_allclose(row0[names].to_numpy(dtype=float), expected, atol=1e-12)
    resolved = (out / "scenario.toml").read_text()
    assert "[start]" in resolved and "position = [0.6, 0.2, -0.3]" in resolved


def test_default_start_is_the_first_waypoint_at_rest(tmp_path, fmu_path):
    code, out = _run(tmp_path, SHORT)
    assert code == 0
    row0 = pd.read_csv(out / "trajectory.csv").iloc[0]
    assert [row0["x"], row0["y"], row0["z"]] == [0.5, 0.3, -0.2]
    assert float(np.abs(row0[["phi", "theta", "psi", "u", "v", "w", "p", "q", "r"]].to_numpy(dtype=float)).max()) == 0.0


@pytest.mark.parametrize(
    "start,needle",
    [("[1.9, 1.8, 0.0]", "inside obstacles[0]"), ("[2.0, 1.35, 0.0]", "within controller.d_safe")],
    ids=["inside", "within-d-safe"],
)
def test_start_inside_an_obstacle_or_its_d_safe_exits_2(tmp_path, capsys, start, needle):
    code, out = _run(tmp_path, SHORT + f"[start]\nposition = {start}\n")
    err = capsys.readouterr().err
    assert code == 2 and "start.position" in err and needle in err and "scenario.toml" in err
    assert not out.exists()


class _FaultyPlant(Plant):
    """A Plant whose ``method`` raises FMUError on its ``at``-th call (1-based)."""

    method = "step"
    at = 1
    thrusts: list = []

    def __init__(self, *args, **kwargs):
        self._fault_counts = {}
        if self.method == "instantiate":
            raise FMUError("fmi2Instantiate failed: injected")
        super().__init__(*args, **kwargs)

    def _count(self, name):
        self._fault_counts[name] = self._fault_counts.get(name, 0) + 1
        if name == self.method and self._fault_counts[name] >= self.at:
            raise FMUError(f"fmi2 {name} returned Error: injected")

    def set_thrust(self, u):
        type(self).thrusts.append(np.array(u, dtype=float))
        self._count("set_thrust")
        super().set_thrust(u)

    def step(self, h):
        self._count("step")
        super().step(h)

    @property
    def state(self):
        self._count("state")
        return Plant.state.fget(self)


@pytest.mark.parametrize(
    "method,at,rows",
    [("instantiate", 1, 0), ("set_thrust", 3, 21), ("step", 25, 25), ("state", 40, 39)],
    ids=["instantiate", "set", "doStep", "get"],
)
def test_an_fmu_fault_ends_the_run_and_keeps_all_four_files(tmp_path, fmu_path, monkeypatch, capsys, method, at, rows):
    faulty = type("Faulty", (_FaultyPlant,), {"method": method, "at": at})
    monkeypatch.setattr(master, "Plant", faulty)
    code, out = _run(tmp_path, SHORT)
    err = capsys.readouterr().err
    assert code == 1
    assert {p.name for p in out.iterdir()} == FOUR_FILES
    frame = pd.read_csv(out / "trajectory.csv")
    assert len(frame) == rows
    error = _metrics(out)["error"]
    assert error["kind"] == "fmu_error" and "injected" in error["message"]
    assert "injected" in err and "Traceback" not in err
    assert "injected" in (out / "report.html").read_text()


class _WrappedController:
    """Wraps a real controller; ``change(k, decision)`` may alter or raise on the k-th update."""

    def __init__(self, inner, change):
        self._inner, self._change, self._k = inner, change, 0
        self.reference, self.params = inner.reference, inner.params
        self.limit = getattr(inner, "limit", inner.params.thrust_max)

    def update(self, t, x):
        decision = self._inner.update(t, x)
        self._k += 1
        return self._change(self._k, decision)


def _wrap_controller(monkeypatch, change):
    real = controller_module.make_controller
    monkeypatch.setattr(controller_module, "make_controller", lambda sc: _WrappedController(real(sc), change))


def test_a_controller_exception_ends_the_run_and_keeps_all_four_files(tmp_path, fmu_path, monkeypatch, capsys):
    def change(k, decision):
        if k == 4:
            raise ZeroDivisionError("injected in the controller")
        return decision

    _wrap_controller(monkeypatch, change)
    code, out = _run(tmp_path, SHORT)
    assert code == 1 and {p.name for p in out.iterdir()} == FOUR_FILES
    error = _metrics(out)["error"]
    assert error["kind"] == "controller_error" and error["step"] == 30 and abs(error["time"] - 0.3) < 1e-12
    assert "ZeroDivisionError" in error["message"]
    assert len(pd.read_csv(out / "trajectory.csv")) == 31  # rows 0..30: up to the fault
    assert "injected in the controller" in capsys.readouterr().err


def test_a_nan_control_never_reaches_set_thrust(tmp_path, fmu_path, monkeypatch):
    def change(k, decision):
        if k >= 3:
            decision.thrust = decision.thrust.copy()
            decision.thrust[2] = np.nan
        return decision

    _wrap_controller(monkeypatch, change)
    recorder = type("Recorder", (_FaultyPlant,), {"method": "none", "thrusts": []})
    monkeypatch.setattr(master, "Plant", recorder)
    code, out = _run(tmp_path, SHORT)
    assert code == 1
    assert len(recorder.thrusts) == 2 and all(np.all(np.isfinite(u)) for u in recorder.thrusts)
    error = _metrics(out)["error"]
    assert error["kind"] == "controller_error" and "non-finite thrust" in error["message"]
    assert {p.name for p in out.iterdir()} == FOUR_FILES


def test_too_many_failed_solves_exit_1_and_say_so(tmp_path, fmu_path, monkeypatch, capsys):
    def change(k, decision):
        if k % 5 == 0:  # 20 % of the updates
            decision.status = "fallback_hold"
        return decision

    _wrap_controller(monkeypatch, change)
    code, out = _run(tmp_path, SHORT)
    assert code == 1
    m = _metrics(out)
    assert m["error"] is None and m["failed_solve_fraction_exceeded"] and m["solver_failures"] == 2
    assert "control updates failed" in capsys.readouterr().err


def test_persistent_solver_failure_ends_the_run(tmp_path, fmu_path, monkeypatch):
    def change(k, decision):
        decision.status = "fallback_hold"
        return decision

    _wrap_controller(monkeypatch, change)
    scenario = scenario_from_dict(__import__("tomllib").loads(SHORT.replace("duration = 1.0", "duration = 5.0")))
    result = run_scenario(scenario, divergence=DivergenceLimits(consecutive_failed_updates=7))
    assert result.error["kind"] == "divergence" and "7 control updates in a row" in result.error["message"]
    assert result.error["step"] == 60 and len(result.trajectory) == 61
    assert result.failures()


@pytest.mark.parametrize(
    "limits,start,needle",
    [
        (DivergenceLimits(speed_mps=0.05), "velocity = [0.1, 0, 0, 0, 0, 0]", "body speed"),
        (DivergenceLimits(angular_rate_rad_s=0.5), "velocity = [0, 0, 0, 0, 0, 0.8]", "angular rate"),
        (DivergenceLimits(position_beyond_path_m=0.01), "velocity = [-1, 0, 0, 0, 0, 0]", "bounding box"),
    ],
    ids=["speed", "rate", "position"],
)
def test_an_absurd_state_ends_the_run_and_says_why(fmu_path, limits, start, needle):
    scenario = scenario_from_dict(__import__("tomllib").loads(SHORT + f"[start]\n{start}\n"))
    result = run_scenario(scenario, divergence=limits)
    assert result.error["kind"] == "divergence" and needle in result.error["message"]
    assert len(result.trajectory) >= 1 and result.failures()


def test_recorded_thrust_is_what_the_plant_applied(tmp_path, fmu_path, capsys):
    # a hydro plant whose thrusters give 2 N at most, a controller that believes in 30 N
    text = SHORT.replace('vehicle = "paper"', 'vehicle = "hydro"') + "[vehicle_parameters]\nthrust_max = 2.0\n"
    code, out = _run(tmp_path, text)
    assert code == 0
    frame = pd.read_csv(out / "trajectory.csv")
    applied, commanded = frame[THRUST_COLUMNS].to_numpy(), frame[THRUST_CMD_COLUMNS].to_numpy()
    assert np.abs(applied).max() <= 2.0 and np.abs(commanded).max() > 2.0
    np.testing.assert_array_equal(applied, np.clip(commanded, -2.0, 2.0))
    scenario = load_scenario(out / "scenario.toml")
    tau = frame[["tau_x", "tau_y", "tau_z", "tau_roll", "tau_pitch", "tau_yaw"]].to_numpy()
    np.testing.assert_allclose(tau, applied @ allocation_matrix(scenario.plant_parameters()).T, atol=1e-9)
    m = _metrics(out)
    assert m["max_thrust_n"] <= 2.0 < m["max_thrust_cmd_n"] and m["saturated_steps"] > 0
    assert "commands above the plant's thrust_max = 2 N" in capsys.readouterr().out
    # the plant applies exactly the clipped force: stepping with the command or the clipped value is the same
    k = int(np.argmax(np.abs(commanded).max(axis=1)))
    states = []
    for u in (commanded[k], applied[k]):
        with Plant(fmu_path, scenario.plant_parameters()) as plant:
            plant.set_thrust(u)
            plant.step(0.01)
            states.append(plant.state)
    np.testing.assert_array_equal(states[0], states[1])


@pytest.mark.parametrize(
    "text,key,needle",
    [
        (VALID + "[controller]\nmode = 'paper'\nthrust_limit = 2.0\n", "controller.thrust_limit", "mode = 'paper'"),
        (VALID + "[controller]\nmode = 'nmpc'\ntau_limit = 1.0\n", "controller.tau_limit", "only mode = 'paper'"),
        (VALID + "[controller]\nmode = 'paper'\nsolver = 'fast'\n", "controller.solver", "IPOPT"),
        (VALID + "[controller]\napf = false\nk_rep = 2.0\n", "controller.k_rep", "apf = false"),
        (VALID + "[controller]\nobstacle_constraints = false\nd_safe = 0.3\n", "controller.d_safe", "obstacle_constraints"),
        (VALID.replace('"paper"', '"hydro"') + "[controller]\nthrust_limit = 50.0\n", "controller.thrust_limit", "cannot honour"),
    ],
    ids=["paper-thrust-limit", "nmpc-tau-limit", "paper-solver", "no-apf-k-rep", "no-constraints-d-safe", "above-plant"],
)
def test_a_key_without_effect_is_refused(tmp_path, capsys, monkeypatch, text, key, needle):
    monkeypatch.setattr(master, "run_scenario", _never_run)
    code, out = _run(tmp_path, text)
    err = capsys.readouterr().err
    assert code == 2 and key in err and needle in err, err
    assert not out.exists()


def _never_run(*args, **kwargs):
    raise AssertionError("the run started although its input was bad")


@pytest.mark.parametrize("where", ["file", "file/sub", "unwritable"])
def test_bad_output_folder_exits_2_before_the_run(tmp_path, capsys, monkeypatch, where):
    monkeypatch.setattr(master, "run_scenario", _never_run)
    path = tmp_path / "s.toml"
    path.write_text(VALID)
    (tmp_path / "file").write_text("not a folder")
    out = "/proc/odin-cosim-out/run" if where == "unwritable" else str(tmp_path / where)
    code = main(["run", str(path), "--out", out, "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and "--out" in err and out in err and err.count("\n") == 1 and "Traceback" not in err
    assert (tmp_path / "file").read_text() == "not a folder"


def test_time_to_goal_is_the_first_arrival_after_leaving(tmp_path, fmu_path):
    t = np.arange(6.0)
    d = np.array([0.1, 0.5, 2.0, 0.5, 0.2, 0.1])
    assert time_to_goal(t, d, 0.3, None) == 4.0
    assert time_to_goal(t, np.full(6, 0.1), 0.3, 3.0) == 3.0  # never left: once the reference has ended
    assert time_to_goal(t, d + 1.0, 0.3, 0.0) is None
    text = """
    name = "loop"
    duration = 25.0
    vehicle = "paper"
    [path]
    waypoints = [[0, 0, 0], [3, 0, 0], [3, 2, 0], [0, 0.1, 0]]
    speed = 0.5
    """
    code, out = _run(tmp_path, text)
    m = _metrics(out)
    assert code == 0 and m["goal_reached"]
    assert m["time_to_goal_s"] > 10.0


def test_summary_states_net_weight_and_the_duration_run(tmp_path, fmu_path, capsys):
    text = SHORT.replace("duration = 1.0", "duration = 0.205") + "[vehicle_parameters]\nmass = 36.0\n"
    code, out = _run(tmp_path, text)
    printed = capsys.readouterr().out
    ran = len(pd.read_csv(out / "trajectory.csv")) - 1
    assert code == 0 and f"{ran * 0.01:g} s simulated" in printed and ran in (20, 21)
    from odin_cosim.model.parameters import PRESETS

    paper = PRESETS["paper"]
    assert f"net weight W - B = {36.0 * paper.gravity - paper.buoyancy:+.3g} N" in printed and "sinks" in printed
    assert "net weight" in (out / "report.html").read_text()


def test_requirements_judge_the_run_not_d_safe(tmp_path, fmu_path):
    code, out = _run(tmp_path, SHORT + "[requirements]\nmin_clearance_m = 50.0\ngoal_tolerance_m = 9.0\n")
    m = _metrics(out)
    assert code == 0
    assert m["safety_violations"] == len(pd.read_csv(out / "trajectory.csv"))  # every step below 50 m
    assert m["min_clearance_required_m"] == 50.0 and m["d_safe_m"] == 0.2 and m["goal_tolerance_m"] == 9.0
    assert m["goal_reached"]  # 9 m tolerance
    resolved = (out / "scenario.toml").read_text()
    assert "[requirements]" in resolved and "min_clearance_m = 50.0" in resolved
    page = (out / "report.html").read_text()
    assert "Required clearance" in page and "d_safe (design)" in page and "required 50 m" in page


@pytest.mark.parametrize(
    "extra,needle",
    [
        ("[requirements]\nmin_clearance_m = -1.0\n", "requirements.min_clearance_m = -1.0 must be > 0"),
        ("[requirements]\nclearance = 1.0\n", "requirements.clearance"),
        ("goal_tolerance = 0.4\n[requirements]\ngoal_tolerance_m = 0.5\n", "goal_tolerance"),
    ],
    ids=["negative", "unknown", "both-tolerances"],
)
def test_bad_requirements_exit_2(tmp_path, capsys, extra, needle):
    top, _, table = extra.partition("[requirements]")
    text = top + VALID + "[requirements]" + table
    code, out = _run(tmp_path, text)
    err = capsys.readouterr().err
    assert code == 2 and needle in err and "scenario.toml" in err, err
    assert not out.exists()


def test_python_api_at_the_package_top(tmp_path, fmu_path):
    import odin_cosim

    data = __import__("tomllib").loads(SHORT)
    scenario = odin_cosim.load_scenario(data)
    result = odin_cosim.run_scenario(scenario)
    assert isinstance(result, odin_cosim.RunResult) and isinstance(result.trajectory, pd.DataFrame)
    assert result.metrics["goal_reached"] in (True, False) and result.faults() == []
    written = result.write(tmp_path / "api")
    assert set(written) == {"trajectory.csv", "metrics.json", "scenario.toml"}
    assert set(odin_cosim.write_run_outputs(result, tmp_path / "api2")) == FOUR_FILES


def test_import_odin_cosim_is_cheap():
    code = "import sys, odin_cosim; print(sorted(m for m in ('casadi', 'pandas', 'fmpy', 'plotly') if m in sys.modules))"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == "[]"


def test_a_non_finite_state_ends_the_run(tmp_path, fmu_path, monkeypatch):
    class NaNPlant(Plant):
        calls = 0

        @property
        def state(self):
            NaNPlant.calls += 1
            x = Plant.state.fget(self)
            if NaNPlant.calls > 15:
                x[4] = np.nan
            return x

    monkeypatch.setattr(master, "Plant", NaNPlant)
    code, out = _run(tmp_path, SHORT)
    assert code == 1 and {p.name for p in out.iterdir()} == FOUR_FILES
    error = _metrics(out)["error"]
    assert error["kind"] == "divergence" and "non-finite" in error["message"] and error["step"] == 20


def test_notices_go_to_the_stderr_of_the_moment(monkeypatch):
    import io
    import logging

    from odin_cosim.cli import _show_notices

    _show_notices()
    first, second = io.StringIO(), io.StringIO()
    monkeypatch.setattr("sys.stderr", first)
    logging.getLogger("odin_cosim.notice").info("one")
    first.close()  # as a test's capture closes the stderr it swapped in
    monkeypatch.setattr("sys.stderr", second)
    logging.getLogger("odin_cosim.notice").info("two")
    assert second.getvalue() == "odin-cosim: two\n"
