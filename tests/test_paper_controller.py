"""PaperController: a non-finite control never reaches the plant (issue 10 item 2, paper side) and MATLAB weights."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import odin_cosim.control.controller as controller_module
from odin_cosim.control.controller import STATUS_OK, PaperController, make_controller, matlab_cost_weights
from odin_cosim.cosim.master import run_scenario
from odin_cosim.scenario.definition import scenario_from_dict
from odin_cosim.fmu.plant import Plant


def _scenario(duration: float = 1.0):
    return scenario_from_dict(
        {
            "name": "paper-nan",
            "duration": duration,
            "path": {"waypoints": [[0, 0, 0], [4, 0, 0]], "speed": 0.5},
            "obstacles": [{"center": [2.0, 0.4, 0.0], "radius": 0.3}],
            "controller": {"mode": "paper", "tau_limit": 10.0},
        }
    )


class _NaNSolver:
    """A solver that 'succeeds' with NaN in its solution on the given calls (1-based)."""

    def __init__(self, inner, bad_calls) -> None:
        self.inner, self.bad_calls, self.calls = inner, set(bad_calls), 0

    def solve(self, p, w0, *args):
        self.calls += 1
        out = self.inner.solve(p, w0, *args)
        if self.calls in self.bad_calls:
            w = out.w.copy()
            w[:] = np.nan
            return dataclasses.replace(out, w=w, success=True)
        return out


@pytest.fixture(scope="module")
def paper():
    return make_controller(_scenario())


def test_matlab_weights_are_squared():
    q, r = matlab_cost_weights([5, 5, 5, 1, 1, 1])
    assert q == [25.0, 25.0, 25.0, 1.0, 1.0, 1.0] and r == pytest.approx(0.01)
    with pytest.raises(ValueError, match="output_weights"):
        matlab_cost_weights([5, 5, 5])
    with pytest.raises(ValueError, match="rate_weight=-1"):
        matlab_cost_weights([1] * 6, -1)


def test_non_finite_solution_counts_as_failed_solve(paper):
    paper.progress.reset()
    x = np.zeros(12)
    good = paper.update(0.0, x)
    assert good.status == STATUS_OK and np.all(np.isfinite(good.thrust))
    inner = paper.solver
    paper.solver = _NaNSolver(inner, {1})
    try:
        bad = paper.update(0.1, x)
    finally:
        paper.solver = inner
    assert bad.status != STATUS_OK
    assert bad.solver_status.startswith("non_finite_control")
    assert np.all(np.isfinite(bad.thrust))
    # the fallback: the previous nominal tau (with the APF term at x)
    expected = paper._fallback(bad.reference, "x", 0.0, x).thrust
    np.testing.assert_allclose(bad.thrust, expected)


def test_non_finite_apf_term_counts_as_failed_solve(paper, monkeypatch):
    paper.progress.reset()
    monkeypatch.setattr(controller_module, "paper_apf_force", lambda *a, **k: np.full(3, np.nan))
    decision = paper.update(0.0, np.zeros(12))
    assert decision.status != STATUS_OK
    assert "APF" in decision.solver_status
    assert np.all(np.isfinite(decision.thrust))


def test_non_finite_state_gives_a_finite_fallback(paper):
    paper.progress.reset()
    x = np.zeros(12)
    x[6] = np.inf
    decision = paper.update(0.0, x)
    assert decision.status != STATUS_OK and "state is not finite" in decision.solver_status
    assert np.all(np.isfinite(decision.thrust))


def test_nan_never_reaches_the_plant_and_is_recorded(fmu_path, monkeypatch):
    sent = []
    original = Plant.set_thrust

    def recording(self, u):
        sent.append(np.array(u, dtype=float))
        return original(self, u)

    monkeypatch.setattr(Plant, "set_thrust", recording)
    real_init = PaperController.__init__

    def init_with_nan_solver(self, *args, **kwargs):
        real_init(self, *args, **kwargs)
        self.solver = _NaNSolver(self.solver, {3, 4, 7})

    monkeypatch.setattr(PaperController, "__init__", init_with_nan_solver)
    result = run_scenario(_scenario(1.0), fmu_path=fmu_path)
    assert len(sent) == 10 and all(np.all(np.isfinite(u)) for u in sent)
    assert result.metrics["solver_failures"] == 3
    assert result.fmu_error is None
    failures = [e for e in result.events if e["kind"] == "solver_failure"]
    assert [round(e["time"], 2) for e in failures] == [0.2, 0.3, 0.6]
    assert all("non_finite_control" in e["message"] for e in failures)
    assert np.all(np.isfinite(result.trajectory.select_dtypes("number").drop(columns="solve_ms").to_numpy()))
