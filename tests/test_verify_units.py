"""Strategies generate valid, meaningful fields; properties compute the right verdicts."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings

from odin_cosim.scenario.requirements import Requirements
from odin_cosim.cosim.results import TRAJECTORY_COLUMNS, RunResult
from odin_cosim.scenario.definition import scenario_from_dict
from odin_cosim.model.allocation import allocation_matrix
from odin_cosim.model.parameters import HULL_RADIUS
from odin_cosim.cosim.properties import (
    check_actuators,
    check_safety,
    check_solver_health,
    check_tracking,
)
from odin_cosim.model.parameters import preset
from odin_cosim.verify.currents import current_bound, holdable_current, max_horizontal_force
from odin_cosim.verify.search import _no_local_constants
from odin_cosim.verify.strategies import SCENARIO_HAS_START, FieldSettings, scenarios


@settings(max_examples=60, deadline=None)
@given(scenarios())
def test_generated_fields_are_valid_and_near_the_path(scenario):
    cfg = FieldSettings()
    obstacles = scenario.obstacles
    assert len(obstacles) <= cfg.max_obstacles
    assert scenario.vehicle in cfg.vehicles and scenario.controller.model == scenario.vehicle
    start, goal = np.array(scenario.path.waypoints[0]), np.array(scenario.path.waypoints[-1])
    ends = [start, goal]
    start_state = getattr(scenario, "start_state", None)
    if start_state is not None:
        ends.append(np.asarray(start_state, dtype=float)[:3])
    # the current stays within what the thrusters hold while the vehicle makes its path speed
    bound = current_bound(preset(scenario.vehicle), path_speed=scenario.path.speed,
                          force_fraction=cfg.current_force_fraction)
    assert np.linalg.norm(scenario.current) <= bound + 1e-3
    for i, o in enumerate(obstacles):
        c = np.array(o.center)
        assert cfg.min_radius_m <= o.radius <= cfg.max_radius_m
        for end in ends:
            assert np.linalg.norm(c - end) - o.radius - HULL_RADIUS >= cfg.endpoint_clearance_m - 1e-3
        for other in obstacles[i + 1 :]:
            gap = np.linalg.norm(c - np.array(other.center)) - o.radius - other.radius
            assert gap >= cfg.passage_m - 1e-3
        # near the path: within radius + hull + 0.3 m of the waypoint polyline
        wp = np.array(scenario.path.waypoints)
        dists = []
        for a, b in zip(wp[:-1], wp[1:]):
            t = np.clip(np.dot(c - a, b - a) / np.dot(b - a, b - a), 0, 1)
            dists.append(np.linalg.norm(a + t * (b - a) - c))
        assert min(dists) <= o.radius + HULL_RADIUS + 0.3 + 1e-3


@pytest.mark.slow  # draws hundreds of fields
def test_search_space_covers_what_users_run():
    # both presets, starts away from the origin, strong currents and crowded fields all occur
    seen = {"vehicles": set(), "start_far": False, "strong_current": False, "obstacles": 0}

    @settings(max_examples=150, deadline=None, database=None, derandomize=True)
    @given(scenarios())
    def collect(scenario):
        seen["vehicles"].add(scenario.vehicle)
        seen["start_far"] |= bool(np.linalg.norm(scenario.path.waypoints[0]) > 2.0)
        bound = current_bound(preset(scenario.vehicle), path_speed=scenario.path.speed)
        seen["strong_current"] |= bool(np.linalg.norm(scenario.current) > 0.5 * bound > 0.3)
        seen["obstacles"] = max(seen["obstacles"], len(scenario.obstacles))

    # as in a search: the examples must not depend on the modules imported before this test
    with _no_local_constants():
        collect()
    assert seen["vehicles"] == {"paper", "hydro"}
    assert seen["strong_current"]
    assert seen["start_far"] == SCENARIO_HAS_START  # away from the origin where the vehicle can start there
    assert seen["obstacles"] >= 6


def test_strategies_are_deterministic_for_a_seed():
    from hypothesis import seed

    def draw_all(seed_value):
        out = []

        @settings(max_examples=10, deadline=None, database=None, derandomize=False)
        @seed(seed_value)
        @given(scenarios())
        def collect(scenario):
            out.append(scenario.to_toml())

        with _no_local_constants():
            collect()
        return out

    first = draw_all(3)
    assert first == draw_all(3)
    assert first != draw_all(4)


def test_holdable_current_balances_drag_against_the_thrusters():
    hydro = preset("hydro")
    force = max_horizontal_force(hydro)
    # along the weakest direction the force is below the surge one (two thrusters pairs at 45 degrees)
    assert 0 < force <= 4 * hydro.thrust_max
    for fraction in (1.0, 0.5):
        v = holdable_current(hydro, force_fraction=fraction)
        drag = hydro.damping_linear_x * v + hydro.damping_quadratic_x * v**2
        assert abs(drag - fraction * force) < 1e-9 * force
    # a tighter thrust limit holds a weaker current; a drag-free plant holds any current
    assert holdable_current(hydro, 10.0) < holdable_current(hydro)
    assert holdable_current(preset("paper")) == float("inf")
    # ... so the paper plant's fields use the real ODIN's bound, less the path speed
    assert abs(current_bound(preset("paper"), path_speed=0.5) - (holdable_current(hydro, force_fraction=0.8) - 0.5)) < 1e-12


def _result(clearance, thrust_scale=1.0, ref_offset=0.0, statuses=None, limit=25.0, d_safe=0.2, obstacles=True):
    scenario = scenario_from_dict(
        {
            "name": "unit",
            "duration": 1.0,
            "vehicle": "hydro",
            "path": {"waypoints": [[0, 0, 0], [1, 0, 0]]},
            "obstacles": [{"center": [0.5, 2.0, 0.0], "radius": 0.3}] if obstacles else [],
            "controller": {"d_safe": d_safe},
        }
    )
    n = len(clearance)
    frame = pd.DataFrame(0.0, index=range(n), columns=TRAJECTORY_COLUMNS)
    frame["time"] = np.arange(n) * 0.01
    frame["x"] = np.linspace(0, 1, n)
    frame["ref_x"] = frame["x"] + ref_offset
    thrust = np.tile(np.linspace(-1, 1, 8) * thrust_scale, (n, 1))
    frame[[f"thrust_{i}" for i in range(1, 9)]] = thrust
    frame[["tau_x", "tau_y", "tau_z", "tau_roll", "tau_pitch", "tau_yaw"]] = thrust @ allocation_matrix(
        scenario.plant_parameters()
    ).T
    frame["clearance_m"] = clearance
    frame["solver_status"] = "ok"
    statuses = statuses or ["ok"] * 10
    metrics = {
        "thrust_limit_n": limit,
        "control_updates": len(statuses),
        "solver_failures": sum(s != "ok" for s in statuses),
    }
    return RunResult(scenario, frame, metrics, np.zeros((2, 3)))


def test_safety_margin_is_min_clearance_minus_the_requirement():
    ok = check_safety(_result(np.array([1.0, 0.5, 0.25, 0.6])))
    assert ok.held and abs(ok.margin - 0.05) < 1e-12
    bad = check_safety(_result(np.array([1.0, 0.15, 0.6])))
    assert not bad.held and abs(bad.margin + 0.05) < 1e-12
    assert bad.details["violating_steps"] == 1
    strict = check_safety(_result(np.array([1.0, 0.5, 0.25, 0.6])), Requirements(min_clearance_m=0.3))
    assert not strict.held and abs(strict.margin + 0.05) < 1e-12


def test_zero_margin_controller_is_judged_against_the_requirement_not_its_d_safe():
    # the controller plans with d_safe = 0 and passes 0.136 m from an obstacle: the 0.2 m requirement fails
    run = _result(np.array([1.0, 0.136, 0.6]), d_safe=0.0)
    verdict = check_safety(run)
    assert not verdict.held and abs(verdict.margin - (0.136 - 0.2)) < 1e-12
    assert verdict.details["required_clearance_m"] == 0.2
    assert verdict.details["controller_d_safe_m"] == 0.0
    # a cautious controller (d_safe 0.5) does not raise the pass mark either
    cautious = check_safety(_result(np.array([1.0, 0.3, 0.6]), d_safe=0.5))
    assert cautious.held and abs(cautious.margin - 0.1) < 1e-12


def test_safety_without_obstacles_has_no_margin():
    verdict = check_safety(_result(np.full(5, np.nan), obstacles=False))
    assert verdict.held and verdict.margin is None and verdict.note == "no obstacles"


def test_tracking_fails_on_offset_and_missed_goal():
    assert check_tracking(_result(np.full(50, 5.0))).held
    tight_goal = check_tracking(_result(np.full(50, 5.0), ref_offset=0.1), Requirements(tracking_rmse_m=0.05))
    assert not tight_goal.held and tight_goal.details["required_rmse_m"] == 0.05
    far = check_tracking(_result(np.full(50, 5.0), ref_offset=0.8), Requirements(tracking_rmse_m=0.5))
    assert not far.held and abs(far.margin - (0.5 - 0.8)) < 1e-9


def test_tracking_excuses_error_near_obstacles():
    near = check_tracking(_result(np.full(50, 0.5), ref_offset=0.8), Requirements(influence_m=1.0))
    assert near.details["free_steps"] == 0
    assert near.held  # final position is still the goal


def test_actuators_detect_an_exceeded_limit():
    assert check_actuators(_result(np.full(5, 5.0), thrust_scale=20.0)).held
    over = check_actuators(_result(np.full(5, 5.0), thrust_scale=30.0))
    assert not over.held and abs(over.margin - (25.0 - 30.0)) < 1e-6


def test_solver_health_counts_failures_and_nan():
    assert check_solver_health(_result(np.full(5, 5.0))).held
    many = check_solver_health(_result(np.full(5, 5.0), statuses=["ok"] * 8 + ["fallback_hold"] * 2))
    assert not many.held
    nan_result = _result(np.full(5, 5.0))
    nan_result.trajectory.loc[2, "x"] = np.nan
    assert not check_solver_health(nan_result).held


def test_requirements_file_is_read(tmp_path):
    from odin_cosim.verify.verification import load_requirements

    path = tmp_path / "needs.toml"
    path.write_text("[requirements]\nmin_clearance_m = 0.35\ntracking_rmse_m = 0.4\n")
    req = load_requirements(path)
    assert req.min_clearance_m == 0.35 and req.tracking_rmse_m == 0.4
    assert req.goal_tolerance_m == Requirements().goal_tolerance_m
    assert load_requirements(None) == Requirements()


def test_a_search_without_obstacles_prints_no_placeholder_margin():
    from odin_cosim.cli.verify import margin_text as _margin_text
    from odin_cosim.verify.verification import margin_value as _margin_json
    from odin_cosim.verify.search import PropertyOutcome

    outcome = PropertyOutcome("safety", unit="m", not_applicable=3, note="no obstacles")
    assert _margin_text(outcome) == "no obstacles"
    assert _margin_json(outcome) is None
    measured = PropertyOutcome("safety", worst_margin=0.25, unit="m", worst=object())
    assert _margin_text(measured) == "0.25 m" and _margin_json(measured) == 0.25


def _fake_runner(clearance: float):
    """A closed loop stand-in: the vehicle sits on its reference, ``clearance`` m from the obstacles."""

    def run(scenario):
        n = 20
        frame = pd.DataFrame(0.0, index=range(n), columns=TRAJECTORY_COLUMNS)
        frame["time"] = np.arange(n) * 0.01
        goal = np.asarray(scenario.path.waypoints[-1], dtype=float)
        frame[["x", "y", "z"]] = goal
        frame[["ref_x", "ref_y", "ref_z"]] = goal
        frame["clearance_m"] = clearance if scenario.obstacles else np.nan
        frame["centre_distance_m"] = np.nan
        frame["solver_status"] = "ok"
        metrics = {"thrust_limit_n": 30.0, "control_updates": 2, "solver_failures": 0}
        return RunResult(scenario, frame, metrics, np.zeros((2, 3)))

    return run


@pytest.mark.slow  # property searches over closed loops
def test_search_judges_against_the_requirement_and_reports_d_safe_apart(tmp_path):
    from odin_cosim.verify.search import search

    # a controller planning with d_safe = 0 that passes 0.15 m from obstacles: falsified against 0.2 m
    report = search(_fake_runner(0.15), controller={"d_safe": 0.0}, max_examples=12, seed_value=1, out_dir=tmp_path)
    safety = report.outcomes["safety"]
    assert not safety.held and abs(safety.worst_margin - (0.15 - 0.2)) < 1e-12
    assert report.controller_d_safe_m == 0.0 and report.requirements.min_clearance_m == 0.2
    header = safety.counterexample_path.read_text().splitlines()[:3]
    assert "min_clearance_m = 0.2" in header[1] and "'controller_d_safe_m': 0.0" in header[2]
    # the same runs against a 0.1 m requirement hold
    relaxed = search(_fake_runner(0.15), controller={"d_safe": 0.0}, max_examples=12, seed_value=1,
                     requirements=Requirements(min_clearance_m=0.1))
    assert relaxed.outcomes["safety"].held
    assert abs(relaxed.outcomes["safety"].worst_margin - 0.05) < 1e-12


def test_search_without_obstacles_reports_no_safety_margin():
    from odin_cosim.verify.search import search

    report = search(_fake_runner(0.15), max_examples=5, seed_value=0, field_settings=FieldSettings(max_obstacles=0))
    safety = report.outcomes["safety"]
    assert safety.held and not safety.measured
    assert safety.note == "no obstacles" and safety.not_applicable == report.examples_run >= 1


@pytest.mark.slow
def test_a_shrunk_counterexample_that_does_not_replay_gives_way_to_the_first_failure(tmp_path, monkeypatch):
    from odin_cosim.verify import replay as replay_module
    from odin_cosim.verify.verification import replay_counterexamples as _replay_counterexamples
    from odin_cosim.verify.replay import ReplayOutcome
    from odin_cosim.verify.search import search

    report = search(_fake_runner(0.15), controller={"d_safe": 0.0}, max_examples=12, seed_value=1, out_dir=tmp_path)
    safety = report.outcomes["safety"]
    first, shrunk_path = safety.first_counterexample, safety.counterexample_path
    assert first is not None and first is not safety.counterexample
    calls = []

    def fake_replay(path, prop, requirements, **kwargs):
        calls.append(Path(path))
        if Path(path) == shrunk_path:  # as if it had only failed because of earlier runs in the process
            return ReplayOutcome(False, 0.05, "NOT reproduced in a fresh process (margin 0.05 m)")
        return ReplayOutcome(True, -0.05, "reproduced in a fresh process (margin -0.05 m)")

    monkeypatch.setattr(replay_module, "replay_in_fresh_process", fake_replay)
    _replay_counterexamples(report, tmp_path)
    assert calls[0] == shrunk_path and len(calls) == 2  # only safety is falsified: the shrunk file, then the first
    assert safety.counterexample is first and safety.counterexample_path != shrunk_path
    assert not shrunk_path.exists()  # the file that does not fail on its own is not left behind
    assert safety.replay.reproduced and "first falsifying run" in safety.replay.message
    assert "first falsifying run, unshrunk" in safety.counterexample_path.read_text().splitlines()[3]


@pytest.mark.slow
def test_search_examples_do_not_depend_on_the_modules_loaded_before(tmp_path, monkeypatch):
    # hypothesis draws some numbers from the literals of the local modules in sys.modules: a module
    # imported between two searches (e.g. the linear analysis and the report after a first verify)
    # changed the examples of the same seed, so a weakened controller's search held after the default one
    import importlib
    import sys

    from odin_cosim.verify.search import search

    def recording(seen):
        fake = _fake_runner(0.15)

        def run(scenario):
            seen.append(scenario.to_toml())
            return fake(scenario)

        return run

    first: list[str] = []
    search(recording(first), max_examples=12, seed_value=0, profile="quick")
    numbers = [round(-9.0 + 0.0573 * k, 4) for k in range(300)] + [k * 7 + 3 for k in range(100)]  # < 1024 literals
    name = "odin_cosim_extra_literals"
    (tmp_path / f"{name}.py").write_text(f"LITERALS = {numbers!r}\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.import_module(name)
    try:
        second: list[str] = []
        search(recording(second), max_examples=12, seed_value=0, profile="quick")
    finally:
        sys.modules.pop(name, None)
    assert second == first
