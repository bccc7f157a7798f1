"""The real-time iteration (``[controller] solver = "rti"``): safety on the published scenarios, fallbacks."""

from __future__ import annotations

import numpy as np
import pytest

from odin_cosim.control.controller import STATUS_OK, STATUS_RESCUED, make_controller
from odin_cosim.control.solver_base import SolveOutput
from odin_cosim.cosim.master import run_scenario
from odin_cosim.scenario.definition import load_scenario


def _rti(name: str, **changes):
    s = load_scenario(name)
    return s.replace(controller=s.controller.replace(solver="rti"), **changes)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper-3d", "paper-xy", "paper-climb"])
def test_rti_keeps_the_whole_vehicle_clear_on_the_published_scenarios(fmu_path, name):
    result = run_scenario(_rti(name), fmu_path=fmu_path)
    m = result.metrics
    assert m["min_clearance_m"] >= 0.2 and m["safety_violations"] == 0
    assert m["goal_reached"] and m["solver_failures"] == 0


def _stepped(controller, x, steps):
    decisions = []
    for k in range(steps):
        decisions.append(controller.update(k * controller.sample_time, x))
    return decisions


def test_every_update_after_the_first_is_a_feedback_with_its_preparation_timed():
    controller = make_controller(_rti("paper-3d"))
    fed = []
    feedback = controller.solver.feedback
    controller.solver.feedback = lambda x: fed.append(1) or feedback(x)
    decisions = _stepped(controller, np.zeros(12), 5)
    assert len(fed) == 4  # the first update solves in full, every later one is the prepared QP's feedback
    assert all(d.status == STATUS_OK for d in decisions)
    assert all(d.prep_ms > 0.0 for d in decisions)
    assert all(np.isfinite(d.thrust).all() for d in decisions)


def test_the_preparations_are_metrics_apart_from_the_solve_times(fmu_path):
    rti = run_scenario(_rti("paper-3d", duration=1.0), fmu_path=fmu_path).metrics
    assert 0.0 < rti["prep_ms_median"] <= rti["prep_ms_max"]
    s = load_scenario("paper-3d").replace(duration=0.3)
    fast = run_scenario(s, fmu_path=fmu_path).metrics
    assert fast["prep_ms_median"] is None and fast["prep_ms_max"] is None


def test_a_failed_feedback_falls_back_to_ipopt_as_a_failed_solve_does():
    controller = make_controller(_rti("paper-3d"))
    _stepped(controller, np.zeros(12), 2)
    pr = controller.problem
    controller.solver.feedback = lambda x: SolveOutput(np.zeros(pr.n_w), np.zeros(pr.n_w), np.zeros(pr.lbg.size),
                                                        False, "qp_failed:max_iter", 0.1, 1)
    decision = controller.update(2 * controller.sample_time, np.zeros(12))
    assert decision.status == STATUS_RESCUED
    assert decision.solver_status.startswith("qp_failed:max_iter; ipopt:")
    assert np.isfinite(decision.thrust).all()


def test_a_scenario_may_choose_rti_and_nothing_unknown(tmp_path, capsys):
    from odin_cosim.cli import main

    path = tmp_path / "s.toml"
    path.write_text('name = "x"\nduration = 0.3\n[path]\nwaypoints = [[0, 0, 0], [2, 2, 3]]\nspeed = 0.5\n'
                    '[controller]\nmode = "nmpc"\nsolver = "rtii"\n')
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "solver" in err and "rti" in err and not (tmp_path / "out").exists()
