"""The Python controller's update in C (odin_cosim.control.native): the numbers of its numpy code.

The controller FMU's ``planning.c``, ``actuation.c`` and ``observer.c`` do what
``NMPCController.update`` and ``DisturbanceObserver`` did in numpy around the
solver; each is compared here with the numpy code it replaces (still the path
where no compiler works), then the closed loop as a whole.
"""

from __future__ import annotations

import numpy as np
import pytest

from odin_cosim.control import controller as ctl
from odin_cosim.control import estimator as est
from odin_cosim.control import native
from odin_cosim.cosim.master import run_scenario
from odin_cosim.scenario.definition import scenario_from_dict
from odin_cosim.scenario.faults import ThrusterFault


def _scenario(name: str = "native", duration: float = 4.0, **extra):
    return scenario_from_dict(
        {
            "name": name,
            "duration": duration,
            "vehicle": "hydro",
            "path": {"waypoints": [[0, 0, 0], [3, 1, 0.5]], "speed": 0.5},
            "obstacles": [{"center": [1.5, 0.6, 0.2], "radius": 0.3}, {"center": [2.5, 0.6, 0.5], "radius": 0.2},
                          {"center": [1.0, -0.5, 0.0], "radius": 0.25}],
            **extra,
        },
        source=f"<{name}>",
    )


def _numpy_only(controller):
    controller._actuation = controller._solve_inputs = None
    return controller


def test_the_library_is_built_here():
    assert native.controller_library() is not None, "no C compiler: the rest of this file would test nothing"


def test_solve_inputs_in_c_are_the_numpy_ones():
    """p, the shifted guess and the rows in reach: bit for bit, over states along and off the path."""
    c = ctl.make_controller(_scenario())
    assert c._solve_inputs is not None
    ref_c = _numpy_only(ctl.make_controller(_scenario()))
    rng = np.random.default_rng(4)
    pr = c.problem
    counted = set()
    for k in range(60):
        t = 0.07 * k
        x = np.concatenate([rng.uniform([-3.0, -2.0, -1.0], [6.0, 3.0, 2.0]), rng.normal(0.0, 0.2, 9)])
        w = c._initial_guess(x) + rng.normal(0.0, 0.1, pr.n_w)
        if k == 7:
            x[1] = np.nan  # a non-finite position: its entry counts as 0 and every row is needed
        u_prev, tau_d = rng.normal(0.0, 5.0, 8), rng.normal(0.0, 2.0, 6)
        for ctrl in (c, ref_c):
            ctrl._u_prev, ctrl._tau_d = u_prev, tau_d
        p_np, ref = ref_c._parameters(t, x)
        w0_np = pr.shifted(w)
        w0_np[ref_c._x0_rows] = x
        rows_np = ref_c._rows_in_reach(x, w0_np, p_np)
        p, w0, rows = c._solve_inputs(x, ref, c._u_ref, u_prev, tau_d, w_prev=w)
        assert np.array_equal(p, p_np, equal_nan=True), (k, np.flatnonzero(p != p_np))
        assert np.array_equal(w0, w0_np, equal_nan=True), k
        assert rows == rows_np, k
        counted.add(rows)
        if k == 7:
            assert rows is None
    assert len(counted) >= 3, counted  # none, some and more slots in reach were met
    p, w0, _ = c._solve_inputs(x, ref, c._u_ref, u_prev, tau_d, w0=w)  # a guess given, not shifted
    assert np.array_equal(w0[c._x0_rows], x) and np.array_equal(np.delete(w0, c._x0_rows), np.delete(w, c._x0_rows))


@pytest.mark.parametrize("faults", [None, [ThrusterFault(2, 0.0, "dead"), ThrusterFault(5, 0.0, "stuck", value_n=12.0),
                                            ThrusterFault(7, 0.0, "weak", gain=0.5)]])
def test_the_actuation_in_c_is_the_numpy_one(faults):
    """Saturation, APF and allocation (the redistributed pseudo-inverse, the known faults): within 1e-12 N."""
    c = ctl.make_controller(_scenario())
    ref_c = _numpy_only(ctl.make_controller(_scenario()))
    if faults is not None:
        c.observe_thrusters(faults)
        ref_c.observe_thrusters(faults)
    rng = np.random.default_rng(9)
    worst, saturated, repelled = 0.0, 0, 0
    for k in range(300):
        x = np.concatenate([rng.uniform([-0.5, -1.0, -0.5], [3.5, 1.5, 1.0]), rng.normal(0.0, 0.3, 3), np.zeros(6)])
        u = rng.normal(0.0, 25.0, 8)
        thrust, applied = c._apply(x, u)
        thrust_np, applied_np = ref_c._apply(x, u)
        assert np.array_equal(applied, applied_np), k
        worst = max(worst, float(np.abs(thrust - thrust_np).max()))
        saturated += bool(np.any(np.abs(u) > c.limit))
        repelled += bool(np.any(ref_c.apf.body_force(x) != 0))
    assert worst <= 1e-12, worst
    assert saturated > 100 and repelled > 20  # the cases that take the long paths were met


def test_the_observer_in_c_is_the_numpy_one():
    model = _scenario().model_parameters_resolved()
    c_obs = est.DisturbanceObserver(model, 0.1, (0.1, -0.05, 0.0))
    np_obs = est.DisturbanceObserver(model, 0.1, (0.1, -0.05, 0.0))
    np_obs._native = None
    assert c_obs._native is not None
    rng = np.random.default_rng(2)
    x = rng.normal(0.0, 0.3, 12)
    for k in range(40):
        x = x + rng.normal(0.0, 0.05, 12)
        if k == 11:
            x[4] = np.inf  # a non-finite state corrects nothing
        u = rng.normal(0.0, 10.0, 8)
        for obs in (c_obs, np_obs):
            obs.measured(x)
            obs.commanded(u)
        assert np.abs(c_obs.disturbance - np_obs.disturbance).max() <= 1e-12 * (1 + np.abs(np_obs.disturbance).max()), k
    assert np.abs(np_obs.disturbance).max() > 0.1


def test_the_closed_loop_with_the_update_in_c_is_the_numpy_one(fmu_path, monkeypatch):
    """A run with obstacles, the APF and a current: every state within 1e-9 of the numpy update's run."""
    scenario = _scenario("loop", 6.0, current={"velocity": [0.1, 0.05, 0.0]})
    fast = run_scenario(scenario).trajectory
    monkeypatch.setattr(ctl, "controller_library", lambda: None)
    monkeypatch.setattr(est, "controller_library", lambda: None)
    slow = run_scenario(scenario).trajectory
    numbers = [col for col in fast.columns if col not in ("solve_ms", "solver_status")]
    assert (fast["solver_status"] == slow["solver_status"]).all()
    assert fast["clearance_m"].min() < 0.5 and fast["thrust_cmd_1"].abs().max() > 1.0  # the APF and the solver acted
    diff = np.abs(fast[numbers].to_numpy(float) - slow[numbers].to_numpy(float))
    assert np.nanmax(diff) <= 1e-9, np.nanmax(diff)


def test_the_reference_horizon_in_c_is_the_numpy_one():
    """ReferencePath.horizon through planning.c: bit for bit, before, along and after the reference, detoured."""
    from odin_cosim.control.reference import ReferencePath

    rng = np.random.default_rng(0)
    compared = 0
    for _ in range(60):
        waypoints = np.cumsum(rng.normal(0.0, 2.0, (int(rng.integers(2, 6)), 3)), axis=0)
        centers = waypoints[:-1] + rng.normal(0.0, 0.5, (len(waypoints) - 1, 3))
        ref = ReferencePath(waypoints, speed=0.5, centers=centers, radii=rng.uniform(0.2, 0.6, len(centers)),
                            keep_out=0.3)
        assert ref.horizon(0.0, 0.1, 16) is not None and ref._horizon_in_c is not False
        for t0 in rng.uniform(-1.0, ref.end_time + 2.0, 10):
            in_c = ref.horizon(t0, 0.1, 16)
            kernel, ref._horizon_in_c = ref._horizon_in_c, False
            in_numpy = ref.horizon(t0, 0.1, 16)
            ref._horizon_in_c = kernel
            assert np.array_equal(in_c, in_numpy), (t0, np.abs(in_c - in_numpy).max())
            compared += 1
    assert compared == 600


def test_the_update_in_one_call_is_the_update_in_steps():
    """nmpc_update (horizon, inputs, the driver's solve, actuation in one C call) against the same update made call
    by call through FastSolver.solve: the same commands and statuses bit for bit, bad states included."""
    one = ctl.make_controller(_scenario())
    steps = ctl.make_controller(_scenario())
    assert one._step is not None
    steps._step = None
    rng = np.random.default_rng(5)
    x = np.zeros(12)
    seen = set()
    for k in range(80):
        t = 0.1 * k
        x = np.concatenate([one.reference.horizon(t, 0.1, 1)[0] + rng.normal(0.0, 0.05, 6), rng.normal(0.0, 0.05, 6)])
        if k in (30, 31):
            x[2] = np.nan  # bad input: nothing solved, the rescue and the fallback follow
        if k == 50:
            x[0] = 2e8
        a, b = one.update(t, x), steps.update(t, x)
        assert np.array_equal(a.thrust, b.thrust) and np.array_equal(a.reference, b.reference), k
        assert (a.status, a.solver_status) == (b.status, b.solver_status), k
        seen.add(a.status)
    assert {"ok", "fallback_shifted"} <= seen, seen
