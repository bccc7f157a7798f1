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
