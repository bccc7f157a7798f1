"""Closed loop: the time law costs only the detour, and a head-on obstacle is passed without a stall.

Issue 10 item 3 (time to goal within 1.3 x length / speed where the detour allows
it, clearance held) and issue 11 item 6 (side chosen by the geometry, no stall).
Each run is short (8-14 m at 0.5 m/s, ended at the goal).
"""

from __future__ import annotations

import numpy as np
import pytest

from odin_cosim.control.reference import ReferencePath
from odin_cosim.cosim.master import run_scenario
from odin_cosim.scenario.requirements import Requirements
from odin_cosim.scenario.definition import scenario_from_dict

pytestmark = pytest.mark.slow

SPEED = 0.5
MAX_TIME_RATIO = 1.3
"""Issue 10 item 3: time to goal <= 1.3 x path length / speed."""
STALL_SPEED = 0.05
"""m/s of path progress below which the vehicle counts as stalled."""
MAX_STALL_S = 1.0
"""Issue 11 item 6: no stall above 1 s in front of a head-on obstacle."""


def _scenario(name, waypoints, obstacles, *, duration, seed=0, **extra):
    data = {
        "name": name,
        "duration": duration,
        "seed": seed,
        "path": {"waypoints": waypoints, "speed": SPEED},
        "obstacles": [{"center": list(map(float, c)), "radius": float(r)} for c, r in obstacles],
        **extra,
    }
    return scenario_from_dict(data)


def _detour_field(seed: int):
    """A seeded 3-segment path with 3 spheres close to it (each forces a detour)."""
    rng = np.random.default_rng(seed)
    w = np.cumsum(np.vstack([np.zeros(3), rng.uniform([3, -1.5, -0.8], [4.5, 1.5, 0.8], size=(3, 3))]), axis=0)
    path = ReferencePath(w, SPEED)
    obstacles = []
    for s in (0.3, 0.55, 0.8):
        r = rng.uniform(0.3, 0.5)
        c = path.point(s * path.length) + rng.uniform(-0.4, 0.4, 3)
        obstacles.append((c, r))
    return w.tolist(), obstacles


FIELDS = {
    # issue 10's example: a straight 12 m path, spheres a little off the line (was 37-45 s)
    "offline": ([[0, 0, 0], [12, 0, 0]], [((4, 0.6, 0), 0.4), ((8, -0.7, 0), 0.5)]),
    **{f"field-{seed}": _detour_field(seed) for seed in (1, 2, 3)},
}


@pytest.mark.parametrize("name", sorted(FIELDS))
def test_time_to_goal_within_1_3_of_length_over_speed_and_clearance_held(fmu_path, name):
    waypoints, obstacles = FIELDS[name]
    nominal = ReferencePath(waypoints, SPEED)
    scenario = _scenario(name, waypoints, obstacles, duration=float(np.ceil(nominal.length / SPEED * 1.6)))
    reference = ReferencePath.from_scenario(scenario)
    assert reference.detour.bumps, f"{name}: no detour, the test would not test the time law"
    result = run_scenario(scenario, fmu_path=fmu_path, stop_at_goal=True)
    m = result.metrics
    assert m["time_to_goal_s"] is not None, f"{name}: goal not reached"
    ratio = m["time_to_goal_s"] / (nominal.length / SPEED)
    assert ratio <= MAX_TIME_RATIO, f"{name}: time to goal {m['time_to_goal_s']:.1f} s = {ratio:.2f} x length/speed"
    assert m["min_clearance_m"] >= Requirements().min_clearance_m, f"{name}: clearance {m['min_clearance_m']:.3f} m"
    assert m["solver_failures"] == 0, f"{name}: {m['solver_failures']} failed updates"


def _stall_seconds(result, reference: ReferencePath, center) -> float:
    """Time (s) with path-progress speed below STALL_SPEED while within 2 m of the obstacle centre."""
    frame = result.trajectory.iloc[::10]  # every 0.1 s
    t = frame["time"].to_numpy()
    p = frame[["x", "y", "z"]].to_numpy()
    progress = np.array([reference.closest_s(q) for q in p])
    speed = np.gradient(progress, t)
    near = np.linalg.norm(p - np.asarray(center), axis=1) < 2.0
    return float(np.sum((speed < STALL_SPEED) & near) * (t[1] - t[0]))


@pytest.mark.parametrize(("seed", "offset"), [(0, 0.0), (7, 0.0), (0, 1e-9), (7, -1e-6), (0, 1e-3)])
def test_head_on_obstacle_passed_without_stall_on_a_fixed_side(fmu_path, seed, offset):
    center = (4.0, offset, 0.0)
    scenario = _scenario("head-on", [[0, 0, 0], [8, 0, 0]], [(center, 0.5)], duration=24.0, seed=seed)
    reference = ReferencePath.from_scenario(scenario)
    result = run_scenario(scenario, fmu_path=fmu_path, stop_at_goal=True)
    stall = _stall_seconds(result, reference, center)
    assert stall <= MAX_STALL_S, f"offset {offset}: stalled {stall:.1f} s in front of the obstacle"
    assert result.metrics["time_to_goal_s"] is not None
    assert result.metrics["min_clearance_m"] >= Requirements().min_clearance_m
    # the side: +y by the fixed tie rule below 1e-6 m, away from the centre above it
    y_at_obstacle = float(np.interp(4.0, result.trajectory["x"], result.trajectory["y"]))
    expected = -1.0 if offset >= 1e-6 else 1.0
    assert np.sign(y_at_obstacle) == expected and abs(y_at_obstacle) > 0.5


def test_head_on_same_scenario_same_trajectory(fmu_path):
    scenario = _scenario("head-on", [[0, 0, 0], [8, 0, 0]], [((4.0, 0.0, 0.0), 0.5)], duration=6.0)
    first = run_scenario(scenario, fmu_path=fmu_path).trajectory
    second = run_scenario(scenario, fmu_path=fmu_path).trajectory
    cols = ["x", "y", "z", "ref_x", "ref_y"]
    np.testing.assert_array_equal(first[cols].to_numpy(), second[cols].to_numpy())
