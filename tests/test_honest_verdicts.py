"""Verdicts that hide nothing: faults, STL formulas checked at load, one tracking figure, the smaller points.

* A run that a fault ended is never evidence that a property held: every
  property is "falsified by fault" in the API, the console, verification.json,
  JUnit, the page and metrics.json's STL entries (a real Python controller that
  raises), and ``verify`` exits 1.
* STL formulas are refused at load (exit 2, the file, the formula, the
  problem, nothing written) when they are no condition, have a reversed or
  negative window, arithmetic on numbers that fails, or a window that starts
  after the run; a division by a signal that is 0 is defined (does not hold).
* ``tracking_rmse_m`` is the value the tracking requirement judges.
* The smaller points of issue 28: ``verify(controller={...})`` checked first,
  slow controllers warned of, the optimizers' run cap and wall times,
  cross-entropy at small budgets, labelled margins, the factory message,
  "an int", ``ScenarioError.problem`` and the did-you-mean.
"""

from __future__ import annotations

import json
import math
import tempfile
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from odin_cosim.cli import main
from odin_cosim.errors import InputError, ScenarioError
from odin_cosim.scenario.definition import load_scenario

LATE = '''
import numpy as np


class Late:
    def __init__(self, scenario):
        self.scenario = scenario

    def update(self, t, state):
        if t >= 0.3:
            raise RuntimeError("injected at t = 0.3 s")
        return np.zeros(8)


def factory(scenario):
    return Late(scenario)
'''

ZERO = '''
import time

import numpy as np


class Zero:
    def __init__(self, pause):
        self.pause = pause

    def update(self, t, state):
        if self.pause:
            time.sleep(self.pause)
        return np.zeros(8)


def factory(scenario):
    return Zero(0.0)


def slow(scenario):
    return Zero(0.15)
'''

LENIENT = "[requirements]\ntracking_rmse_m = 1000.0\ngoal_tolerance_m = 1000.0\nmin_clearance_m = 0.001\n"
"""Requirements no run of the zero controller misses: its verify runs only as many examples as it may."""


def _cli(*args) -> int:
    return main([*map(str, args), "--no-progress"])


def _scenario(folder: Path, name: str = "s", **extra) -> Path:
    data = {"name": name, "duration": 0.6, "path": {"waypoints": [[0, 0, 0], [2, 0, 0]], "speed": 0.4}, **extra}
    path = folder / f"{name}.toml"
    path.write_text(tomli_w.dumps(data), encoding="utf-8")
    return path


@pytest.fixture()
def users(tmp_path) -> Path:
    """A folder with the modules late.py (raises at t = 0.3 s) and zero.py (zero thrust; slow: 150 ms an update)."""
    (tmp_path / "late.py").write_text(LATE, encoding="utf-8")
    (tmp_path / "zero.py").write_text(ZERO, encoding="utf-8")
    return tmp_path


# ---------------------------------------------------------------- 1. a verdict never hides a fault
def test_every_property_of_a_faulted_run_is_falsified_by_fault(users, fmu_path):
    from odin_cosim.cosim.master import run_scenario
    from odin_cosim.cosim.properties import FALSIFIED_BY_FAULT, evaluate_all

    scenario = load_scenario(_scenario(users, controller={"python": "late:factory"},
                                       obstacles=[{"center": [1.0, 1.5, 0.0], "radius": 0.3}],
                                       requirements={"stl": {"up": "always (t >= 0)"}}))
    result = run_scenario(scenario, fmu_path=fmu_path)
    assert result.error["kind"] == "controller_error"
    verdicts = evaluate_all(result)
    assert set(verdicts) == {"safety", "tracking", "actuators", "solver_health", "stl.up"}
    for name, verdict in verdicts.items():
        assert not verdict.held and "injected at t = 0.3 s" in verdict.fault, name
        assert verdict.details["fault"] == verdict.fault
        assert verdict.outcome == (FALSIFIED_BY_FAULT if name != "tracking" else "falsified"), name  # see below
    assert verdicts["safety"].margin == -math.inf  # its clearance (> 1 m) held until the fault: no evidence
    assert verdicts["safety"].details["min_clearance_m"] > 1.0  # what the steps measured is kept
    failures = result.failures()
    assert failures[0].startswith("controller error at t = 0.30 s")  # the fault, said once; then what failed
    assert failures[1:] == [verdicts["tracking"].missed()] and "final error" in failures[1]  # on its own
    entry = result.metrics["stl"]["up"]
    assert entry["holds"] is False and "injected" in entry["fault"] and entry["robustness"] is not None


@pytest.mark.slow
def test_verify_with_a_controller_that_always_faults_falsifies_every_property_everywhere(users, tmp_path, capsys,
                                                                                         fmu_path):
    config = users / "config.toml"
    config.write_text('[controller]\npython = "late:factory"\n', encoding="utf-8")
    out, junit = tmp_path / "v", tmp_path / "v.xml"
    assert _cli("verify", "--config", config, "--max-examples", 1, "--out", out, "--junit", junit) == 1
    captured = capsys.readouterr()
    by_fault = ("safety", "actuators", "solver_health")  # held until the fault: falsified by it alone
    lines = captured.out.splitlines()
    for name in by_fault:
        assert any(line.split()[:4] == [name, "FALSIFIED", "BY", "FAULT"] for line in lines), name
    assert any(line.split()[:2] == ["tracking", "FALSIFIED"] for line in lines)  # 2 m from the goal: on its own too
    assert "fault: controller error at t = 0.30 s" in captured.out and "held" not in captured.out.split("property")[1]
    assert "ended in a fault: no property can hold on them (exit 1)" in captured.err
    doc = json.loads((out / "verification.json").read_text())
    assert doc["all_held"] is False and doc["faulted_runs"] == doc["runs"] >= 1
    for name, entry in doc["properties"].items():
        assert entry["held"] is False and "injected at t = 0.3 s" in entry["fault"], name
        assert entry["verdict"] == ("falsified by fault" if name in by_fault else "falsified"), name
    assert doc["properties"]["safety"]["worst_margin"] is None  # no number pretends to be a margin
    cases = {c.get("name"): c for c in ET.parse(junit).getroot().iter("testcase")}
    for name in ("safety", "tracking", "actuators", "solver_health"):
        error = cases[name].find("error")
        lead = f"{name} falsified by fault" if name in by_fault else f"{name} falsified, then the run faulted"
        assert error is not None and error.get("message").startswith(lead), name
        assert "injected at t = 0.3 s" in error.get("message")
    page = (out / "verification.html").read_text(encoding="utf-8")
    assert "injected at t = 0.3 s" in page and "all 4 properties held" not in page


def test_a_campaign_with_a_faulted_run_counts_it_failed_and_is_rejected():
    from odin_cosim.verify.campaign.verdicts import campaign_verdicts

    ok = {"config": "c", "idx": 0, "status": "ok", "min_clearance_m": 0.5, "collisions": 0, "safety_violations": 0,
          "goal_reached": 1, "final_error_m": 0.1, "solver_failures": 0}
    failed = {"config": "c", "idx": 1, "status": "failed", "error": "controller error at t = 0.30 s: injected"}
    doc = campaign_verdicts([ok, failed], ["c"], 2, {"max_collision_rate": 0.5})
    assert doc["configs"]["c"]["failed"] == 1 and doc["configs"]["c"]["completed"] == 1
    assert doc["accepted"] is False and any("failed" in r for r in doc["reasons"])


# ---------------------------------------------------------------- 2. STL formulas checked completely at load
@pytest.mark.parametrize(("formula", "said"), [
    ("eventually[30:20] (goal_distance <= 0.3)", "has the reversed time window [30:20]: its start is after its end"),
    ("always[30:20] (clearance >= 0.2)", "has the reversed time window [30:20]"),
    ("always[0:-1] (x >= 0)", "has the time window [0:-1] with a negative bound"),
    ("clearance", "is not a condition: clearance is a value"),
    ("always (speed) and always (x >= 0)", "is not a condition where always needs one: speed is a value"),
    ("always (clearance / 0 >= 1)", "divides by zero: (clearance)/(0.0)"),
    ("always (sqrt(0 - 1) <= x)", "has arithmetic that cannot be computed"),
    ("eventually[1:1] (goal_distance <= 0.3)", "has a time window that starts at t = 1 s, after the end of the run "
                                               "(duration 0.6 s)"),
    ("always[0.4:0.5] (eventually[0.3:0.4] (x >= 0))", "has a time window that starts at t = 0.7 s, after the end"),
])
def test_a_formula_that_cannot_be_judged_exits_2_before_any_work(tmp_path, capsys, formula, said):
    path = _scenario(tmp_path, requirements={"stl": {"f": formula}})
    assert _cli("run", path, "--out", tmp_path / "out") == 2
    err = capsys.readouterr().err
    assert f"{path}: requirements.stl.f = {formula!r} {said}" in err, err
    assert "Traceback" not in err and not (tmp_path / "out").exists()
    with pytest.raises(ScenarioError) as exc:  # the API: the project's error, the problem without the value
        load_scenario(path)
    assert isinstance(exc.value, InputError) and exc.value.field == "requirements.stl.f"
    assert exc.value.value == formula and exc.value.problem.startswith(said.split(":")[0])


def test_a_window_within_the_run_and_one_reaching_past_its_end_are_accepted(tmp_path):
    path = _scenario(tmp_path, requirements={"stl": {"a": "eventually[0:60] (x >= 0)", "b": "always[0.6:0.6] (x >= -1)",
                                                      "c": "always[0.3:0.4] (eventually[0.3:0.3] (x >= -1))"}})
    assert load_scenario(path).requirements.formulas()["a"] == "eventually[0:60] (x >= 0)"


def test_bad_formulas_in_a_requirements_file_and_a_campaign_exit_2(tmp_path, capsys, monkeypatch):
    req = tmp_path / "needs.toml"
    req.write_text('[requirements.stl]\nlate = "eventually[30:20] (goal_distance <= 0.3)"\n', encoding="utf-8")
    assert _cli("verify", "--requirements", req, "--out", tmp_path / "v") == 2
    assert "needs.toml: requirements.stl.late = 'eventually[30:20] (goal_distance <= 0.3)' has the reversed" in (
        capsys.readouterr().err)
    assert not (tmp_path / "v").exists()
    camp = tmp_path / "camp.toml"
    camp.write_text(textwrap.dedent("""
        name = "c"
        runs = 2
        [fields]
        duration_s = 3.0
        [requirements.stl]
        late = "eventually[5:6] (goal_distance <= 0.3)"
        [[configs]]
        name = "ours"
    """), encoding="utf-8")
    assert _cli("campaign", camp, "--out", tmp_path / "c") == 2
    err = capsys.readouterr().err
    assert "camp.toml: requirements.stl.late" in err and "starts at t = 5 s, after the end of the run (duration 3 s)" in err
    import odin_cosim

    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    with pytest.raises(InputError, match="is not a condition"):
        odin_cosim.verify(requirements={"stl": {"f": "clearance"}})
    assert not any(scratch.iterdir())  # refused before a folder was made: nothing left behind


def test_a_division_by_a_signal_that_is_zero_does_not_hold_and_raises_nothing(users, fmu_path):
    from odin_cosim.cosim.master import run_scenario
    from odin_cosim.cosim.stl import evaluate_formula, signal_values
    from odin_cosim.scenario.stl import StlFormulaError

    scenario = load_scenario(_scenario(users, controller={"python": "zero:factory"}, duration=0.3,
                                       requirements={"stl": {"ratio": "always (x / (speed - speed) >= 0)"}}))
    result = run_scenario(scenario, fmu_path=fmu_path)
    assert result.error is None
    outcome = evaluate_formula(result.trajectory, scenario, scenario.requirements, "ratio",
                               scenario.requirements.formulas()["ratio"])
    assert outcome.robustness == -math.inf and not outcome.holds and "arithmetic failed" in outcome.note
    assert result.metrics["stl"]["ratio"]["holds"] is False
    with pytest.raises(StlFormulaError, match="'speeed', which is not a signal"):
        signal_values(result.trajectory, scenario, scenario.requirements, ["speeed"])
    assert issubclass(StlFormulaError, InputError)


# ---------------------------------------------------------------- 3. one tracking figure
def test_the_tracking_rmse_shown_and_stored_is_the_one_judged(tmp_path, capsys, fmu_path):
    path = _scenario(tmp_path, duration=8.0, path={"waypoints": [[0, 0, 0], [4, 0, 0]], "speed": 0.5},
                     obstacles=[{"center": [2.0, 0.1, 0.0], "radius": 0.3}], requirements={"tracking_rmse_m": 0.01})
    out = tmp_path / "out"
    assert _cli("run", path, "--out", out) == 0
    printed = capsys.readouterr().out
    metrics = json.loads((out / "metrics.json").read_text())
    from odin_cosim.cosim.properties import check_tracking
    from odin_cosim.cosim.results import RunResult

    judged = check_tracking(RunResult.read(out)).details["rmse_free_m"]
    assert metrics["tracking_rmse_m"] == pytest.approx(judged, rel=1e-9)  # judged on trajectory.csv as written
    assert abs(metrics["tracking_rmse_all_m"] - judged) > 1e-3  # the steps near the obstacle make a difference
    shown = f"{metrics['tracking_rmse_m']:.3f}"
    assert f"tracking RMSE (judged)" in printed and shown in printed
    assert f"RMS error {shown} m > requirements.tracking_rmse_m = 0.01 m" in printed


# ---------------------------------------------------------------- 4. the smaller points
def test_the_api_checks_a_controller_dict_before_the_search(monkeypatch):
    import odin_cosim
    import odin_cosim.verify.search as search_module

    monkeypatch.setattr(search_module, "search", lambda *a, **k: pytest.fail("the search started"))
    with pytest.raises(ScenarioError) as exc:
        odin_cosim.verify(controller={"horizon": -1})
    assert str(exc.value) == "<controller>: controller.horizon = -1 must be >= 1"


def test_a_controller_slower_than_its_sample_time_gets_a_warning(users, fmu_path):
    from odin_cosim.cosim.master import run_scenario
    from odin_cosim.cosim.metrics import summary_notes

    scenario = load_scenario(_scenario(users, controller={"python": "zero:slow"}, duration=0.3))
    metrics = run_scenario(scenario, fmu_path=fmu_path).metrics
    assert metrics["sample_time_s"] == 0.1
    assert metrics["overrun_updates"] == metrics["control_updates"] >= 3  # each update sleeps 150 ms > 100 ms
    (note,) = [n for n in summary_notes(metrics) if n.startswith("warning:")]
    assert f"{metrics['control_updates']} of {metrics['control_updates']} control updates took longer than the " \
           "controller's sample time 100 ms" in note and "cannot run in real time" in note
    fast = run_scenario(load_scenario(_scenario(users, controller={"python": "zero:factory"}, duration=0.3)),
                        fmu_path=fmu_path).metrics
    assert fast["overrun_updates"] == 0 and not [n for n in summary_notes(fast) if n.startswith("warning:")]


@pytest.mark.slow
def test_dual_annealing_makes_at_most_max_examples_runs_and_records_its_times(users, tmp_path, fmu_path):
    import odin_cosim
    from odin_cosim.report.junit import verification_junit

    (users / "config.toml").write_text('[controller]\npython = "zero:factory"\n', encoding="utf-8")
    (users / "req.toml").write_text(LENIENT, encoding="utf-8")
    result = odin_cosim.verify(controller=users / "config.toml", requirements=users / "req.toml",
                               method="dual-annealing", max_examples=4, out=tmp_path / "v")
    assert result.all_held and result.search.runs <= 4 and result.search.examples_run <= 4
    assert all(o.wall_s > 0.0 for o in result.search.outcomes.values())
    times = {c.get("name"): float(c.get("time")) for c in ET.fromstring(verification_junit(result)).iter("testcase")}
    assert times["safety"] > 0.0  # the first property's search made the runs


def test_cross_entropy_within_its_first_generation_is_random_search_and_says_so():
    from odin_cosim.verify.optimize import CrossEntropySettings, _cross_entropy, _random_search, budget_note

    def samples(method, n):
        seen = []

        def score(u):
            seen.append(np.array(u))
            return float(np.sum(u))

        method(score, 5, n, np.random.default_rng(3), *((CrossEntropySettings(),) if method is _cross_entropy else ()))
        return np.array(seen)

    population = CrossEntropySettings().population
    assert np.array_equal(samples(_cross_entropy, population), samples(_random_search, population))
    assert not np.array_equal(samples(_cross_entropy, population + 2), samples(_random_search, population + 2))
    assert "is random search" in budget_note("cross-entropy", 4)
    assert budget_note("cross-entropy", population + 1) is None and budget_note("random", 4) is None


def test_junit_and_the_console_label_the_worst_and_the_counterexample_margins(capsys):
    from odin_cosim.cli.verify import _print_verdicts
    from odin_cosim.cosim.properties import Verdict
    from odin_cosim.report.junit import _verify_case
    from odin_cosim.verify.search import PropertyOutcome, SearchReport

    worst = Verdict("safety", False, -0.5, "m", {"min_clearance_m": -0.3, "required_clearance_m": 0.2,
                                                 "violating_steps": 9})
    shrunk = Verdict("safety", False, -0.1, "m", {"min_clearance_m": 0.1, "required_clearance_m": 0.2,
                                                  "violating_steps": 2})
    outcome = PropertyOutcome("safety", held=False, worst_margin=-0.5, unit="m", worst=object(), worst_verdict=worst,
                              counterexample=object(), counterexample_verdict=shrunk, examples_run=3)
    case = _verify_case("safety", outcome, -0.5)
    assert "counterexample (shrunk) margin -0.1 m" in case.message and "worst margin -0.5 m seen" in case.message
    _print_verdicts(SearchReport({"safety": outcome}, 3, 5, 0, "quick", 1.0))
    out = capsys.readouterr().out
    assert "worst margin" in out and "-0.5 m" in out
    assert "counterexample margin (shrunk, the run the replay makes): -0.1 m" in out


def test_a_misspelt_factory_lists_eight_callables_and_how_many_more(tmp_path):
    module = "\n".join(f"def f{k}(scenario):\n    return None\n" for k in range(11))
    (tmp_path / "many.py").write_text(module, encoding="utf-8")
    with pytest.raises(ScenarioError) as exc:
        load_scenario(_scenario(tmp_path, controller={"python": "many:factroy"}))
    assert "(its callables: f0, f1, f10, f2, f3, f4, f5, f6, ... and 3 more)" in str(exc.value)
    (tmp_path / "num.py").write_text("factory = 3\n", encoding="utf-8")
    with pytest.raises(ScenarioError, match=r"is not callable \(it is an int\)"):
        load_scenario(_scenario(tmp_path, controller={"python": "num:factory"}))


def test_problems_say_what_is_wrong_and_suggest_the_key_meant(tmp_path):
    with pytest.raises(ScenarioError) as exc:
        load_scenario(_scenario(tmp_path, requirements={"stl": {"f": "always (clearnce >= 0.2)"}}))
    assert exc.value.problem.startswith("reads the unknown signal 'clearnce'") and exc.value.value == (
        "always (clearnce >= 0.2)")
    with pytest.raises(ScenarioError) as exc:
        load_scenario(_scenario(tmp_path, vehicle_parameters={"linear_damping_x": 1.0}))
    assert exc.value.problem == "is not a vehicle parameter; did you mean 'damping_linear_x'?"
    with pytest.raises(ScenarioError, match="did you mean 'min_clearance_m'"):
        load_scenario(_scenario(tmp_path, requirements={"min_clearence_m": 0.3}))
    with pytest.raises(ScenarioError, match="did you mean 'horizon'"):
        load_scenario(_scenario(tmp_path, controller={"horizn": 3}))
