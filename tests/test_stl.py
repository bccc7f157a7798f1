"""STL requirements (``[requirements.stl]``) and JUnit XML verdicts.

One formula violated and one held in ``run``, in ``verify`` (a falsified formula's counterexample
replays in a fresh process) and in a small campaign; a bad formula, an unknown signal and a time
bound between samples exit 2 naming the formula; the built-in requirements written as formulas
give the built-in properties' verdicts and margins on paper-3d (ours and paper mode); the JUnit
XML of both commands has the structure of the JUnit schema.
"""

from __future__ import annotations

import json
import math
import sqlite3
import textwrap
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from odin_cosim.cli import main
from odin_cosim.cosim.properties import evaluate_all
from odin_cosim.cosim.results import RunResult
from odin_cosim.report.junit import campaign_junit
from odin_cosim.scenario.definition import load_scenario, with_mode
from odin_cosim.scenario.requirements import Requirements, RequirementsError
from odin_cosim.verify.campaign.verdicts import clopper_pearson
from campaign_helpers import TINY_FIELDS

HELD, VIOLATED = "always (max_thrust <= 1000)", "eventually[0:1] (goal_distance <= 0.01)"

SHORT = """
name = "stl-short"
duration = 4.0
vehicle = "hydro"
[path]
waypoints = [[0, 0, 0], [2, 0, 0]]
speed = 0.4
[[obstacles]]
center = [1.0, 1.2, 0.0]
radius = 0.3
[requirements.stl]
{formulas}
"""


def _scenario(folder: Path, formulas: str, name: str = "short.toml") -> Path:
    path = folder / name
    path.write_text(SHORT.format(formulas=formulas), encoding="utf-8")
    return path


# ---------------------------------------------------------------- checked when loaded
@pytest.mark.parametrize(
    ("formula", "said"),
    [
        ("always (clearnce >= 0.2)", "reads the unknown signal 'clearnce'; the signals are t, clearance"),
        ("always (clearance >= ", "has a syntax error at character 21"),
        ("always[0:0.005] (clearance >= 0.2)", "not a whole multiple of the communication step 0.01 s"),
        ("", "must be a formula"),
    ],
)
def test_a_bad_formula_exits_2_naming_the_formula(tmp_path, capsys, formula, said):
    path = _scenario(tmp_path, f"keep_clear = {json.dumps(formula)}")
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert f"requirements.stl.keep_clear = {formula!r} " in err and said in err, err
    assert not (tmp_path / "out").exists()


def test_a_bad_formula_in_a_requirements_file_or_a_campaign_exits_2(tmp_path, capsys):
    req = tmp_path / "needs.toml"
    req.write_text('[requirements.stl]\nfast = "always (sped <= 1)"\n', encoding="utf-8")
    assert main(["verify", "--requirements", str(req), "--out", str(tmp_path / "v"), "--no-progress"]) == 2
    assert "needs.toml: requirements.stl.fast = 'always (sped <= 1)' reads the unknown signal 'sped'" in capsys.readouterr().err
    camp = tmp_path / "camp.toml"
    camp.write_text(textwrap.dedent("""
        name = "c"
        runs = 1
        [fields]
        [requirements.stl]
        late = "eventually[0:2.005] (goal_distance <= 0.3)"
        [[configs]]
        name = "ours"
    """), encoding="utf-8")
    assert main(["campaign", str(camp), "--out", str(tmp_path / "c"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "camp.toml: requirements.stl.late" in err and "not a whole multiple of the communication step" in err
    from odin_cosim.errors import ScenarioError
    from odin_cosim.verify.campaign.spec import load_campaign

    camp.write_text(camp.read_text().replace("eventually[0:2.005]", "eventually[0:2]")
                    .replace("[[configs]]", "[acceptance]\nmax_stl_violation_rate = 0.1\n[[configs]]"), encoding="utf-8")
    assert load_campaign(camp).acceptance.max_stl_violation_rate == 0.1
    camp.write_text(camp.read_text().replace('late = "eventually[0:2] (goal_distance <= 0.3)"\n', ""), encoding="utf-8")
    with pytest.raises(ScenarioError, match="acceptance.max_stl_violation_rate bounds the STL formulas"):
        load_campaign(camp)


def test_requirements_without_formulas_write_what_they_always_did():
    assert "stl" not in Requirements().to_dict()
    assert "stl" not in load_scenario("paper-3d").to_toml()
    req = Requirements.from_dict({"stl": {"b": "always\n (x >= 0)", "a": "always (y <= 1)"}})
    assert req.formulas() == {"b": "always (x >= 0)", "a": "always (y <= 1)"}  # one line, the table's order
    assert Requirements.from_dict(req.to_dict()) == req
    with pytest.raises(RequirementsError, match="stl.a b is not a name"):
        Requirements(stl={"a b": "always (x >= 0)"})


# ---------------------------------------------------------------- run
@pytest.mark.slow  # a closed loop of 4 s
def test_run_holds_one_formula_and_violates_the_other(tmp_path, capsys, fmu_path):
    path = _scenario(tmp_path, f"bounded = {json.dumps(HELD)}\nquick = {json.dumps(VIOLATED)}")
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--no-progress"]) == 0  # a missed requirement is no fault
    printed = capsys.readouterr().out
    assert "stl.bounded" in printed and "holds" in printed and "VIOLATED" in printed
    assert "requirement missed: stl.quick: robustness" in printed
    stl = json.loads((out / "metrics.json").read_text())["stl"]
    assert stl["bounded"]["holds"] and stl["bounded"]["robustness"] > 900
    assert not stl["quick"]["holds"] and stl["quick"]["robustness"] < 0
    assert stl["quick"]["decided_at_s"] == pytest.approx(1.0)  # closest to the goal in [0, 1] s: the window's end
    result = RunResult.read(out)
    verdicts = evaluate_all(result)
    assert verdicts["stl.bounded"].held and not verdicts["stl.quick"].held
    assert verdicts["stl.quick"].margin == pytest.approx(stl["quick"]["robustness"])
    assert verdicts["stl.quick"].unit == "m" and verdicts["stl.bounded"].unit == "N"
    html = (out / "report.html").read_text()
    assert 'id="stl"' in html and "eventually[0:1] (goal_distance &lt;= 0.01)" in html and "1 of 2 STL formulas violated" in html


# ---------------------------------------------------------------- the built-in requirements as formulas
def _equivalents(result, req: Requirements) -> dict[str, str]:
    """The formula of each built-in property: T the last sample's time, L the controller's thrust limit."""
    end = f"{float(result.trajectory['time'].iloc[-1]):.10g}"
    limit = float(result.metrics["thrust_limit_n"]) + req.thrust_tolerance_n
    return {
        "safety": f"always (clearance >= {req.min_clearance_m!r})",
        "tracking": f"eventually[{end}:{end}] ((tracking_rmse <= {req.tracking_rmse_m!r}) and "
                    f"(goal_distance <= {req.goal_tolerance_m!r}))",
        "actuators": f"always (max_thrust <= {limit!r})",
        "solver_health": f"eventually[{end}:{end}] (failed_solve_fraction <= {req.max_failed_solve_fraction!r})",
        "tau": f"always (tau_mismatch <= {req.tau_tolerance!r})",
    }


@pytest.mark.slow  # paper-3d closed loop twice (ours and paper mode)
@pytest.mark.parametrize("mode", ["nmpc", "paper"])
def test_built_in_requirements_as_formulas_give_the_same_verdicts_and_margins(mode, fmu_path):
    from odin_cosim.cosim.master import run_scenario

    scenario = load_scenario("paper-3d")
    scenario = with_mode(scenario, "paper") if mode == "paper" else scenario
    result = run_scenario(scenario)
    req = scenario.requirements.replace(stl=_equivalents(result, scenario.requirements))
    verdicts = evaluate_all(result, req)
    for name in ("safety", "tracking", "actuators", "solver_health"):
        built_in, formula = verdicts[name], verdicts[f"stl.{name}"]
        assert formula.held == built_in.held, name
        # the RMS is summed in another order (running sum): equal to rounding
        assert formula.margin == pytest.approx(built_in.margin, rel=0, abs=1e-12), name
    assert verdicts["stl.safety"].margin == verdicts["safety"].margin  # bit for bit
    assert verdicts["stl.safety"].details["decided_at_s"] == verdicts["safety"].details["at_time_s"]
    tau = verdicts["stl.tau"]
    assert tau.held and tau.margin == pytest.approx(req.tau_tolerance - verdicts["actuators"].details["tau_mismatch"])
    if mode == "paper":  # the published method passes the first obstacle closer than 0.2 m
        assert not verdicts["safety"].held and not verdicts["stl.safety"].held


# ---------------------------------------------------------------- verify
def _check_junit(path: Path) -> ET.Element:
    """The structure the JUnit schema (Jenkins xunit junit-10.xsd) requires; returns the one test suite."""
    root = ET.parse(path).getroot()
    assert root.tag == "testsuites"
    suites = list(root)
    assert len(suites) == 1 and suites[0].tag == "testsuite"
    suite = suites[0]
    for key in ("name", "tests", "failures", "errors"):
        assert key in suite.attrib, key
    cases = suite.findall("testcase")
    assert len(list(suite)) == len(cases) and int(suite.get("tests")) == len(cases)
    counts = {kind: sum(c.find(kind) is not None for c in cases) for kind in ("failure", "error", "skipped")}
    assert int(suite.get("failures")) == counts["failure"] and int(suite.get("errors")) == counts["error"]
    assert int(suite.get("skipped")) == counts["skipped"]
    for case in cases:
        assert case.get("name") and case.get("classname")
        float(case.get("time"))
        assert {child.tag for child in case} <= {"failure", "error", "skipped", "system-out", "system-err"}
    return suite


@pytest.mark.slow  # a search of 2 examples per property, shrinking and a fresh-process replay
def test_verify_falsifies_a_formula_whose_counterexample_replays(tmp_path, capsys, fmu_path):
    req = tmp_path / "needs.toml"
    req.write_text('[requirements.stl]\nslow = "always (speed <= 0.3)"\nbounded = "always (max_thrust <= 1000)"\n',
                   encoding="utf-8")
    out, junit = tmp_path / "v", tmp_path / "ci" / "verify.xml"
    code = main(["verify", "--requirements", str(req), "--max-examples", "2", "--out", str(out),
                 "--junit", str(junit), "--no-progress"])
    assert code == 1
    assert "stl.slow       FALSIFIED" in capsys.readouterr().out
    doc = json.loads((out / "verification.json").read_text())
    slow, bounded = doc["properties"]["stl.slow"], doc["properties"]["stl.bounded"]
    assert not slow["held"] and slow["worst_margin"] < 0 and slow["unit"] == "m/s"
    assert slow["replay_reproduced"] is True and slow["replay_margin"] < 0
    assert slow["formula"] == "always (speed <= 0.3)" and slow["decided_at_s"] is not None
    assert Path(slow["counterexample"]).name == "stl-slow-1.toml"
    assert bounded["held"] and bounded["worst_margin"] > 900
    assert doc["requirements"]["stl"] == {"slow": "always (speed <= 0.3)", "bounded": "always (max_thrust <= 1000)"}

    suite = _check_junit(junit)
    cases = {c.get("name"): c for c in suite.findall("testcase")}
    assert list(cases) == ["safety", "tracking", "actuators", "solver_health", "stl.slow", "stl.bounded"]
    failure = cases["stl.slow"].find("failure")
    assert failure is not None and cases["stl.bounded"].find("failure") is None
    assert f"margin {slow['replay_margin']:.6g} m/s" in failure.get("message")
    assert f"replay: {slow['replay']}" in failure.get("message")
    assert "reproduced in a fresh process" in failure.text


# ---------------------------------------------------------------- campaign
CAMPAIGN = """
name = "stl-tiny"
seed = 11
runs = 3
""" + TINY_FIELDS + """[requirements.stl]
bounded = "always (max_thrust <= 1000)"
quick = "eventually[0:1] (goal_distance <= 0.01)"
[acceptance]
max_collision_rate = 0.99
max_stl_violation_rate = 0.75
[[configs]]
name = "ours"
"""


@pytest.mark.slow  # 3 closed loops of 3 s
def test_a_campaign_counts_the_runs_violating_each_formula(tmp_path, capsys, fmu_path):
    camp = tmp_path / "camp.toml"
    camp.write_text(CAMPAIGN, encoding="utf-8")
    out, junit = tmp_path / "out", tmp_path / "campaign.xml"
    assert main(["campaign", str(camp), "--workers", "1", "--out", str(out), "--junit", str(junit), "--no-progress"]) == 1
    captured = capsys.readouterr()
    assert "stl.quick on ours: 3 of 3 runs violate it" in captured.out
    assert "stl.quick violation rate upper bound 1 > max_stl_violation_rate = 0.75" in captured.err
    doc = json.loads((out / "campaign.json").read_text())
    stl = doc["configs"]["ours"]["stl"]
    assert stl["quick"]["violations"] == 3 and stl["quick"]["violation_rate_ci"] == pytest.approx(clopper_pearson(3, 3))
    assert stl["bounded"]["violations"] == 0 and stl["bounded"]["gate"] is True and stl["quick"]["gate"] is False
    with sqlite3.connect(out / "campaign.db") as con:
        rows = con.execute("SELECT config, idx, name, holds FROM stl ORDER BY idx, name").fetchall()
    assert rows == [("ours", i, n, int(n == "bounded")) for i in range(3) for n in ("bounded", "quick")]
    assert sorted(p.name for p in (out / "failing").iterdir()) == [f"ours-{i:05d}.toml" for i in range(3)]
    assert "stl.quick" in (out / "campaign.html").read_text()

    suite = _check_junit(junit)
    cases = {c.get("name"): c for c in suite.findall("testcase")}
    assert list(cases) == ["gate max_collision_rate", "runs", "stl.bounded", "stl.quick"]
    message = cases["stl.quick"].find("failure").get("message")
    assert "3 of 3 runs violate it" in message and "replay: odin-cosim run " in message and "failing/ours-0000" in message
    assert cases["stl.bounded"].find("failure") is None and cases["runs"].find("error") is None

    # resumed: nothing to run, the same counts from the stored stl table
    assert main(["campaign", str(camp), "--workers", "1", "--out", str(out), "--resume", "--no-progress"]) == 1
    assert json.loads((out / "campaign.json").read_text())["configs"]["ours"]["stl"] == stl
    # a campaign file without the formulas is another campaign: its database is refused
    camp.write_text(CAMPAIGN.replace('quick = "eventually[0:1] (goal_distance <= 0.01)"\n', ""), encoding="utf-8")
    assert main(["campaign", str(camp), "--workers", "1", "--out", str(out), "--resume", "--no-progress"]) == 2
    assert "holds another campaign" in capsys.readouterr().err


def test_campaign_junit_of_a_rejected_campaign_without_formulas():
    """Failed runs are errors, an exceeded bound a failure with its replay command, an ungated campaign skipped."""
    config = {"runs": 4, "stored": 4, "completed": 3, "failed": 1, "failed_ci": clopper_pearson(1, 4),
              "collisions": 2, "collision_rate_ci": clopper_pearson(2, 3), "violations": 2,
              "violation_rate_ci": clopper_pearson(2, 3), "goal_missed": 0, "goal_missed_ci": clopper_pearson(0, 3)}
    failing = [{"config": "ours", "idx": 1, "why": ["collision", "violation"], "file": "out/failing/ours-00001.toml"},
               {"config": "ours", "idx": 2, "why": ["failed"], "file": "out/failing/ours-00002.toml",
                "error": "FMU error: non-finite state \x1b[0m"}]
    doc = {"name": "c", "seed": 1, "wall_s": 2.0, "configs": {"ours": config},
           "campaign": {"acceptance": {"max_collision_rate": 0.1}, "requirements": {}}}
    root = ET.fromstring(campaign_junit(doc, failing))
    suite = root.find("testsuite")
    cases = {c.get("name"): c for c in suite.findall("testcase")}
    gate = cases["gate max_collision_rate"].find("failure")
    assert "collision_rate upper bound" in gate.get("message") and "replay: odin-cosim run out/failing/ours-00001.toml" in gate.get("message")
    error = cases["runs"].find("error")
    assert "1 of 4 runs failed: FMU error: non-finite state ?[0m" in error.get("message")
    assert suite.get("failures") == "1" and suite.get("errors") == "1"
    doc["campaign"]["acceptance"] = {}
    skipped = ET.fromstring(campaign_junit(doc, failing)).find("testsuite/testcase[@name='acceptance']/skipped")
    assert skipped is not None and "no acceptance gate set" in skipped.get("message")


def test_junit_path_is_checked_before_any_work(tmp_path, capsys):
    (tmp_path / "folder.xml").mkdir()
    assert main(["verify", "--junit", str(tmp_path / "folder.xml"), "--out", str(tmp_path / "v"), "--no-progress"]) == 2
    assert "--junit" in capsys.readouterr().err and not (tmp_path / "v").exists()


def test_an_infinite_robustness_has_no_margin():
    """A formula on clearance in a field without obstacles: held, margin None (like safety's "no obstacles")."""
    import numpy as np
    import pandas as pd

    from odin_cosim.cosim.properties import check_stl
    from odin_cosim.cosim.results import TRAJECTORY_COLUMNS

    scenario = load_scenario("paper-3d").replace(obstacles=(), requirements=Requirements(
        stl={"clear": "always (clearance >= 0.2)", "late": "always[0:1] (x >= 0) and eventually[5:5] (x >= 0)"}))
    n = 11
    frame = pd.DataFrame({c: np.zeros(n) for c in TRAJECTORY_COLUMNS})
    frame["time"] = np.arange(n) * 0.01
    frame["clearance_m"] = frame["hull_clearance_m"] = np.nan
    frame["solver_status"] = "ok"
    result = RunResult(scenario, frame, {"thrust_limit_n": 25.0}, np.zeros((0, 3)))
    clear = check_stl(result, None, "clear")
    assert clear.held and clear.margin is None and "nothing to measure" in clear.note
    late = check_stl(result, None, "late")  # a window wholly beyond the end of a 0.1 s run
    assert not late.held and late.margin == -math.inf and late.details["decided_at_s"] is None


def test_verify_junit_marks_a_counterexample_that_faulted_as_an_error():
    """A falsified property whose counterexample's run ended in a fault is an <error>, the others <failure> or passed."""
    from types import SimpleNamespace

    from odin_cosim.cosim.properties import Verdict
    from odin_cosim.report.junit import verification_junit
    from odin_cosim.verify.search import PropertyOutcome, SearchReport

    faulted = SimpleNamespace(error={"kind": "fmu_error", "message": "non-finite state x"})
    health = Verdict("solver_health", False, -1.0, "fraction", {"nan_or_fmu_error": True})
    outcomes = {
        "safety": PropertyOutcome("safety", True, 0.12, "m", worst=object(), examples_run=3),
        "solver_health": PropertyOutcome("solver_health", False, -1.0, "fraction", worst=faulted, counterexample=faulted,
                                         counterexample_verdict=health, replay_command="odin-cosim run cx.toml",
                                         examples_run=3),
    }
    report = SearchReport(outcomes=outcomes, examples_run=3, runs=4, seed=0, profile="quick", wall_s=1.0, interrupted=True)
    suite = ET.fromstring(verification_junit(SimpleNamespace(search=report))).find("testsuite")
    cases = {c.get("name"): c for c in suite.findall("testcase")}
    assert cases["safety"].find("failure") is None and "worst margin 0.12 m" in cases["safety"].find("system-out").text
    error = cases["solver_health"].find("error")
    assert error.get("type") == "fmu_error" and "non-finite state x" in error.get("message")
    assert "margin -1 fraction; replay: odin-cosim run cx.toml" in error.get("message")
    assert cases["search"].find("error").get("type") == "interrupted"
    assert suite.get("errors") == "2" and suite.get("failures") == "0" and suite.get("tests") == "3"
