"""NMPCController: runs are independent, and no failure of the solver reaches the plant.

Issue 11 item 0 (a failed run poisoned every later run in the process) and
issue 10 item 2 (a non-finite control reached the FMU).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from odin_cosim.control import controller as ctl
from odin_cosim.control import fast_solver
from odin_cosim.control.fast_solver import FastSolver
from odin_cosim.control.solver_base import SolveOutput
from odin_cosim.cosim.master import run_scenario
from odin_cosim.scenario.definition import scenario_from_dict


def _scenario(name: str, duration: float, vehicle: str = "hydro"):
    return scenario_from_dict(
        {
            "name": name,
            "duration": duration,
            "vehicle": vehicle,
            "path": {"waypoints": [[0, 0, 0], [3, 1, 0.5]], "speed": 0.5},
            "obstacles": [{"center": [1.5, 0.6, 0.2], "radius": 0.3}, {"center": [2.5, 0.6, 0.5], "radius": 0.2}],
        },
        source=f"<{name}>",
    )


def _numbers(result):
    return result.trajectory.drop(columns=["solve_ms"])  # wall-clock time differs from run to run


def test_a_failing_run_leaves_later_runs_unchanged(fmu_path, monkeypatch):
    """Run B, then a run A in which a QP goes to NaN inside HPIPM, then B again:
    identical trajectories (all columns but the wall-clock solve time).

    A's failure is the solve that poisoned the process in issue 11 item 0
    (``data/hpipm_nan_call.npz``, recorded from a paper-preset run that had
    diverged to 1.8e151 m; before the fix, every later run of the same
    settings failed from its first update on).  It is injected at A's 10th
    update, past the input guard, so A fails there whatever the solver's
    robustness elsewhere; A and B share the OCP (same settings) and so every
    cache: the problem, the compiled library, the IPOPT rescue.  Two things
    keep B clean: every controller owns its solver instance (workspaces
    allocated per instance), and a failed solve re-creates its workspaces.
    """
    recorded = np.load(Path(__file__).parent / "data" / "hpipm_nan_call.npz")
    b = _scenario("field_b", 5.0, vehicle="paper")
    first = _numbers(run_scenario(b))
    original = FastSolver.solve
    seen = []

    def poisoned(self, p, w0, lam_x0=None, lam_g0=None, **options):
        seen.append(self)
        if len(seen) == 10:
            with monkeypatch.context() as m:
                m.setattr(fast_solver, "MAX_MAGNITUDE", np.inf)
                out = original(self, recorded["p"], recorded["w0"])
            assert not out.success and self.last_info["workspace_reset"], out.status
        return original(self, p, w0, lam_x0, lam_g0, **options)

    monkeypatch.setattr(FastSolver, "solve", poisoned)
    # every update through FastSolver.solve (the update in one C call makes the same driver call, not this one)
    monkeypatch.setattr(ctl.NMPCController, "_update_step", lambda self: None)
    failing = run_scenario(_scenario("field_a", 3.0, vehicle="paper"))
    assert len(seen) > 10 and len(failing.trajectory) > 1
    # A itself recovers: its solver starts the next solve from fresh workspaces
    assert (failing.trajectory["solver_status"].iloc[150:] == "ok").all()
    monkeypatch.setattr(FastSolver, "solve", original)
    again = _numbers(run_scenario(b))
    assert list(first.columns) == list(again.columns)
    assert first.equals(again)


class _Stub:
    """A solver that returns a fixed outcome (or raises)."""

    name = "stub"

    def __init__(self, problem, *, value=np.nan, success=True, raises=None):
        self.problem, self.value, self.success, self.raises = problem, value, success, raises
        self.calls = 0

    def solve(self, p, w0, lam_x0=None, lam_g0=None):
        self.calls += 1
        if self.raises is not None:
            raise self.raises
        pr = self.problem
        w = np.full(pr.n_w, self.value) if self.value is not None else w0.copy()
        return SolveOutput(w, np.zeros(pr.n_w), np.zeros(pr.lbg.size), self.success, "stubbed", 0.1, 1)


@pytest.fixture()
def controller():
    c = ctl.make_controller(_scenario("guards", 5.0))
    c._rescue = None  # no IPOPT rescue: the fallbacks themselves are under test
    return c


def _state():
    x = np.zeros(12)
    x[0:3] = [0.05, -0.02, 0.01]
    return x


def test_nan_from_the_solver_never_reaches_the_thrust(controller):
    good = controller.update(0.0, _state())
    assert good.status == "ok" and np.all(np.isfinite(good.thrust))
    controller.solver = _Stub(controller.problem, value=np.nan, success=True)
    shifted = controller.update(0.1, _state())
    assert shifted.status == "fallback_shifted"
    assert "non_finite_control" in shifted.solver_status
    assert np.all(np.isfinite(shifted.thrust)) and np.all(np.abs(shifted.thrust) <= controller.limit)
    for k in range(2, 20):  # the plan runs out: station keeping, still finite
        d = controller.update(0.1 * k, _state())
        assert np.all(np.isfinite(d.thrust))
    assert d.status == "fallback_hold"


def test_inf_from_the_solver_on_the_first_update(controller):
    controller.solver = _Stub(controller.problem, value=np.inf, success=True)
    d = controller.update(0.0, _state())
    assert d.status == "fallback_hold" and "non_finite_control" in d.solver_status
    assert np.all(np.isfinite(d.thrust))


def test_solver_exception_is_a_failed_solve(controller):
    controller.solver = _Stub(controller.problem, raises=RuntimeError("driver exploded"))
    d = controller.update(0.0, _state())
    assert d.status == "fallback_hold"
    assert d.solver_status.startswith("exception:RuntimeError") and "driver exploded" in d.solver_status
    assert np.all(np.isfinite(d.thrust))


def test_non_finite_state_gives_finite_thrust(controller):
    x = _state()
    x[6] = np.nan
    d = controller.update(0.0, x)
    assert d.status == "fallback_hold"
    assert np.all(np.isfinite(d.thrust))


def test_failed_fast_solve_is_rescued_by_ipopt_and_recorded():
    c = ctl.make_controller(_scenario("rescue", 5.0))
    c.solver = _Stub(c.problem, value=None, success=False)
    d = c.update(0.0, _state())
    assert d.status == ctl.STATUS_RESCUED
    assert d.solver_status.startswith("stubbed; ipopt:Solve_Succeeded")
    assert np.all(np.isfinite(d.thrust))
    reference = ctl.make_controller(_scenario("rescue", 5.0).replace(
        controller=_scenario("rescue", 5.0).controller.replace(solver="ipopt")))
    assert np.allclose(d.thrust, reference.update(0.0, _state()).thrust, atol=1e-6)


def test_controller_and_ocp_settings_share_one_set_of_defaults():
    from odin_cosim.control.ocp_settings import SHARED_FIELDS, OCPSettings
    from odin_cosim.scenario.definition import ControllerSettings

    cfg, ocp = ControllerSettings(), OCPSettings()
    for name in SHARED_FIELDS:
        assert getattr(cfg, name) == getattr(ocp, name), name
    changed = cfg.replace(horizon=12, control_horizon=4, d_safe=0.35, input_weight=2e-3)
    copied = OCPSettings.from_controller(changed, thrust_limit=7.0)
    assert (copied.horizon, copied.control_horizon, copied.d_safe, copied.input_weight) == (12, 4, 0.35, 2e-3)
    assert copied.thrust_limit == 7.0 and copied.rate_weight == ocp.rate_weight


def test_obstacle_slots_follow_the_scenario():
    """Clearance rows per stage for the obstacles there are (a power of two, at most 8): an empty slot never binds."""
    from odin_cosim.control.ocp import OCPSettings, build_tracking_ocp
    from odin_cosim.control.ocp_settings import obstacle_slots_for

    assert [obstacle_slots_for(n) for n in (0, 1, 2, 3, 4, 5, 9)] == [8, 1, 2, 4, 4, 8, 8]
    with pytest.raises(ValueError, match="n_obstacles=-1"):
        obstacle_slots_for(-1)

    c = ctl.make_controller(_scenario("slots", 5.0))
    assert c.problem.obstacle_slots == 2
    centers, radii = c._nearest_obstacles(np.array([2.5, 0.6, 0.9]))
    assert radii.tolist() == [0.2, 0.3] and centers[0].tolist() == [2.5, 0.6, 0.5]
    for s in np.linspace(0.0, 1.0, 300):  # kept slots (while no clearance can reorder them) = ranked afresh
        position = np.array([3.0 - 3.2 * s, 0.6 + 0.1 * s, 0.9 - 0.8 * s])
        centers, radii = c._nearest_obstacles(position)
        clearance = np.linalg.norm(c.centers - position, axis=1) - c.radii
        order = np.argsort(clearance, kind="stable")[:2]
        assert centers.tolist() == c.centers[order].tolist() and radii.tolist() == c.radii[order].tolist(), position
    with pytest.raises(ValueError, match="obstacle_slots=0"):
        build_tracking_ocp(OCPSettings(obstacle_slots=0))


def test_first_update_is_warm():
    """The solver is warmed before t = 0: the first update starts from a solution of its own problem."""
    c = ctl.make_controller(_scenario("warm", 5.0))
    assert c._warm is not None and c.warm_up_ms > 0
    calls = []
    solve = c.solver.solve

    def spy(p, w0, lam_x0=None, lam_g0=None, **options):
        out = solve(p, w0, lam_x0, lam_g0, **options)
        calls.append((lam_g0 is not None, out.iterations))
        return out

    c.solver.solve = spy
    in_one_call = ctl.make_controller(_scenario("warm", 5.0))
    c._step = None  # through FastSolver.solve, where the spy sees the call
    d = c.update(0.0, np.zeros(12))
    assert d.status == "ok"
    warm, iterations = calls[0]
    assert warm and iterations <= 2, calls
    assert in_one_call._step is not None  # the update in one C call starts from the same warm-up: the same command
    assert np.array_equal(in_one_call.update(0.0, np.zeros(12)).thrust, d.thrust)
    cold = ctl.make_controller(_scenario("warm", 5.0))
    cold._warm = None
    # both stop once the first move changes by less than the solver's tol; the two
    # moves are then well within it of each other (0.085 N apart at tol = 1 N)
    assert np.allclose(cold.update(0.0, np.zeros(12)).thrust, d.thrust, atol=0.2 * c.solver.tol)
