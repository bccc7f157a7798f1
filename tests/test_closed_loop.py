"""Closed loop through the FMU: the published scenarios in paper mode and with our controller."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from odin_cosim.cli import main
from odin_cosim.cosim.master import run_scenario
from odin_cosim.cosim.compare import PAPER_TAU_LIMIT
from odin_cosim.scenario.definition import load_scenario, with_mode

pytestmark = pytest.mark.slow

BUILTINS = ("paper-3d", "paper-xy", "paper-climb")


@pytest.fixture(scope="session")
def ours(fmu_path):
    return {name: run_scenario(load_scenario(name)) for name in BUILTINS}


@pytest.fixture(scope="session")
def paper_xy(fmu_path):
    base = load_scenario("paper-xy")
    return run_scenario(with_mode(base, "paper", tau_limit=PAPER_TAU_LIMIT["paper-xy"]))


def test_paper_mode_reproduces_the_published_xy_distance(paper_xy):
    # published: the centre distance to the nearest obstacle centre falls to about 0.78 m
    assert abs(paper_xy.metrics["min_centre_distance_m"] - 0.78) <= 0.15
    # and the vehicle gets to the end of the path
    assert paper_xy.metrics["time_to_goal_s"] is not None
    # the published controller gives no clearance guarantee: below d_safe somewhere
    assert paper_xy.metrics["safety_violations"] > 0


@pytest.mark.parametrize("name", BUILTINS)
def test_our_controller_keeps_clearance_reaches_goal_within_limits(ours, name):
    result = ours[name]
    frame = result.trajectory
    d_safe = result.scenario.controller.d_safe
    assert len(frame) == round(result.scenario.duration / result.scenario.communication_step) + 1
    assert np.all(frame["clearance_m"].to_numpy() >= d_safe), frame["clearance_m"].min()
    assert result.metrics["goal_reached"]
    limit = result.metrics["thrust_limit_n"]
    thrust = frame[[f"thrust_{i}" for i in range(1, 9)]].to_numpy()
    assert np.max(np.abs(thrust)) <= limit + 1e-9
    assert result.metrics["solver_failures"] == 0
    assert result.fmu_error is None


def test_our_controller_tracks_better_than_paper_mode(ours, paper_xy):
    assert ours["paper-xy"].metrics["tracking_rmse_m"] < paper_xy.metrics["tracking_rmse_m"]


def test_replay_of_resolved_scenario_gives_identical_trajectory(tmp_path, fmu_path):
    first = tmp_path / "first"
    second = tmp_path / "second"
    spec = tmp_path / "short.toml"
    text = load_scenario("paper-xy").replace(duration=6.0).to_toml()
    spec.write_text(text)
    assert main(["run", str(spec), "--out", str(first), "--no-progress"]) == 0
    assert main(["run", str(first / "scenario.toml"), "--out", str(second), "--no-progress"]) == 0
    # every column is identical to the last digit but solve_ms, which is a wall-clock measurement
    a = pd.read_csv(first / "trajectory.csv", dtype=str)
    b = pd.read_csv(second / "trajectory.csv", dtype=str)
    assert list(a.columns) == list(b.columns)
    pd.testing.assert_frame_equal(a.drop(columns="solve_ms"), b.drop(columns="solve_ms"))
    assert a["solve_ms"].isna().equals(b["solve_ms"].isna())
    assert (first / "scenario.toml").read_text() == (second / "scenario.toml").read_text()
    for name in ("metrics.json", "report.html"):
        assert (second / name).stat().st_size > 0


def test_metrics_count_the_controllers_success_statuses_as_resolved():
    from odin_cosim.control.controller import SUCCESS_STATUSES
    from odin_cosim.cosim.metrics import RESOLVED_STATUSES

    assert tuple(RESOLVED_STATUSES) == tuple(SUCCESS_STATUSES)


@pytest.mark.parametrize("name", BUILTINS)
def test_reported_clearance_is_the_whole_vehicles(ours, name):
    """min_clearance_m agrees with a step-by-step computation of hull and pods from eq. 12's moment arms."""
    from odin_cosim.control.apf import rotation_body_to_inertial
    from odin_cosim.model.allocation import allocation_matrix

    result = ours[name]
    params = result.scenario.plant_parameters()
    e = allocation_matrix(params)
    pods = []
    for i in range(8):  # the pod centre: the foot of the perpendicular to the line of force, from r x f = moment
        f, moment = e[:3, i], e[3:, i]
        pods.append(np.cross(f, moment) / float(f @ f))
    frame = result.trajectory
    worst = np.inf
    for row in frame.itertuples():
        p = np.array([row.x, row.y, row.z])
        rot = rotation_body_to_inertial(row.phi, row.theta, row.psi)
        for o in result.scenario.obstacles:
            c = np.asarray(o.center)
            worst = min(worst, np.linalg.norm(p - c) - o.radius - 0.2)
            worst = min(worst, min(np.linalg.norm(p + rot @ b - c) for b in pods) - o.radius - 0.052)
    assert abs(result.metrics["min_clearance_m"] - worst) <= 5e-3
    assert result.metrics["min_clearance_m"] >= 0.2 and result.metrics["min_hull_clearance_m"] > result.metrics["min_clearance_m"]
