"""The Python API does what a script needs: flexible inputs, verdicts, read-back, verify and campaigns."""

from __future__ import annotations

import json

import pytest

import odin_cosim
from odin_cosim.errors import ScenarioError


def test_dir_shows_only_the_api():
    names = dir(odin_cosim)
    assert names == sorted(odin_cosim.__all__)
    assert "annotations" not in names and "importlib" not in names
    for name in odin_cosim.__all__:
        assert getattr(odin_cosim, name) is not None, name


def test_run_scenario_takes_a_name_a_path_or_a_dict(tmp_path, fmu_path):
    short = {"name": "api", "duration": 3.0, "path": {"waypoints": [[0, 0, 0], [1, 0, 0]], "speed": 0.3}}
    by_dict = odin_cosim.run_scenario(short)
    path = tmp_path / "api.toml"
    path.write_text(odin_cosim.scenario_from_dict(short).to_toml(), encoding="utf-8")
    by_path = odin_cosim.run_scenario(path)
    assert by_dict.trajectory.drop(columns="solve_ms").equals(by_path.trajectory.drop(columns="solve_ms"))
    with pytest.raises(ScenarioError, match="is neither a built-in scenario"):
        odin_cosim.run_scenario("no-such-scenario")
    with pytest.raises(TypeError):
        odin_cosim.run_scenario(42)


def test_a_run_is_judged_against_its_requirements_and_reads_back(tmp_path, fmu_path):
    strict = {
        "name": "strict", "duration": 10.0, "path": {"waypoints": [[0, 0, 0], [2, 0, 0]], "speed": 0.3},
        "obstacles": [{"center": [1.0, 0.7, 0.0], "radius": 0.2}],
        "requirements": {"min_clearance_m": 5.0},
    }
    result = odin_cosim.run_scenario(strict)
    assert result.faults() == []  # nothing went wrong with the run itself ...
    assert not result.passed  # ... but it misses its clearance requirement, and says so by name
    missed = result.failures()
    assert len(missed) == 1 and "requirements.min_clearance_m = 5 m" in missed[0]
    assert odin_cosim.run_scenario({**strict, "requirements": {}}).passed
    result.write(tmp_path / "run")
    back = odin_cosim.RunResult.read(tmp_path / "run")
    assert back.scenario == result.scenario.resolved()
    assert back.failures() == missed
    assert json.loads((tmp_path / "run" / "metrics.json").read_text())["safety_violations"] == back.metrics["safety_violations"]
    with pytest.raises(odin_cosim.InputError, match="not a written run"):
        odin_cosim.RunResult.read(tmp_path)


def test_scenarios_are_changed_by_replace_and_errors_name_file_field_problem(tmp_path):
    s = odin_cosim.load_scenario("paper-xy")
    assert s.replace(duration=10.0).duration == 10.0 and s.duration != 10.0
    assert odin_cosim.scenario_from_dict(s.to_dict()) == s.resolved()
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "b"\nduration = -1\n[path]\nwaypoints = [[0, 0, 0], [1, 0, 0]]\n', encoding="utf-8")
    with pytest.raises(odin_cosim.ScenarioError) as exc:
        odin_cosim.load_scenario(bad)
    assert (exc.value.file, exc.value.field, exc.value.problem) == (str(bad), "duration", "must be > 0")
    assert exc.value.value == -1 and str(exc.value) == f"{bad}: duration = -1 must be > 0"


@pytest.mark.slow
def test_verify_and_run_campaign_return_what_the_commands_write(tmp_path, fmu_path):
    result = odin_cosim.verify(max_examples=2, seed=0, vehicle="paper", out=tmp_path / "v")
    doc = result.to_dict()
    assert doc["seed"] == 0 and set(doc["properties"]) >= {"safety", "tracking"}
    assert result.all_held == doc["all_held"]
    campaign = tmp_path / "c.toml"
    campaign.write_text('name = "api"\nseed = 2\nruns = 2\n[fields]\nmax_obstacles = 2\nduration_s = 4.0\n'
                        '[[configs]]\nname = "ours"\n', encoding="utf-8")
    done = odin_cosim.run_campaign(campaign, out=tmp_path / "c", workers=1)
    assert done.verdict == "no acceptance gate set" and done.accepted is None
    assert len(done.rows) == 2 and done.json_document()["configs"]["ours"]["completed"] + done.json_document()["configs"]["ours"]["failed"] == 2
