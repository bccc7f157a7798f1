"""The fault and delay events of a run are in metrics.json (``events``), not only on the report's timeline."""

from __future__ import annotations

import json

from odin_cosim.cosim.master import run_scenario
from odin_cosim.scenario.definition import load_scenario
from odin_cosim.scenario.faults import ThrusterFault


def test_fault_and_delay_events_are_metrics(fmu_path):
    s = load_scenario("paper-3d")
    faults = (ThrusterFault(1, 1.0, "dead", known_after_s=0.5), ThrusterFault(2, 9.0, "stuck", value_n=3.0))
    s = s.replace(duration=2.0, faults=faults, controller=s.controller.replace(delay_s=0.05))
    events = json.loads(json.dumps(run_scenario(s, fmu_path=fmu_path).metrics))["events"]
    assert [(e["t_s"], e["kind"], e["thruster"]) for e in events] == [
        (0.0, "command_delay", None), (1.0, "thruster_fault", 1), (1.5, "fault_known", 1)]  # 9 s: after the run
    assert events[1]["detail"] == "thruster 1 dead (0 N)"
    assert "0.05 s" in events[0]["detail"]


def test_a_run_without_faults_or_delay_has_no_events(fmu_path):
    assert run_scenario(load_scenario("paper-3d").replace(duration=0.3), fmu_path=fmu_path).metrics["events"] == []


def test_the_summary_has_no_navigation_error_without_navigation():
    from odin_cosim.cli.run import format_summary

    metrics = {"nav_error_rms_m": 0.0, "nav_error_max_m": 0.0}
    assert "navigation error" not in format_summary(metrics, navigation=False)
    assert "navigation error rms" in format_summary({**metrics, "nav_error_rms_m": 0.1})


def test_run_without_navigation_prints_no_navigation_error(tmp_path, capsys, fmu_path):
    from odin_cosim.cli import main

    scenario = tmp_path / "short.toml"
    scenario.write_text('name = "short"\nduration = 0.3\n[path]\nwaypoints = [[0, 0, 0], [2, 0, 0]]\n')
    assert main(["run", str(scenario), "--out", str(tmp_path / "out"), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "navigation error" not in out and "goal reached" in out
