"""The vehicle's shape: pods where eq. 12's moment arms put them, clearance of hull and pods."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from odin_cosim.control.apf import rotation_body_to_inertial
from odin_cosim.model import allocation
from odin_cosim.model.geometry import POD_RADIUS, VehicleShape, hull_clearance, pod_positions_body, vehicle_clearance
from odin_cosim.model.parameters import PRESETS, VehicleParameters


def _obstacle(center, radius):
    return SimpleNamespace(center=tuple(center), radius=radius)


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_pods_reproduce_the_moment_arms_of_the_allocation_matrix(preset):
    """r_i x f_i of every pod is column i of E's moment rows (eq. 12), and f_i its force rows."""
    params = PRESETS[preset]
    e = allocation.allocation_matrix(params)
    pods = pod_positions_body(params)
    for i in range(8):
        force = e[:3, i]
        assert np.allclose(np.cross(pods[i], force), e[3:, i], atol=1e-12), i
        # the pod sits on the perpendicular from the centre to its line of force
        assert abs(float(pods[i] @ force)) < 1e-12


def test_pods_reach_0_408_m():
    shape = VehicleShape.of()
    assert shape.bounding_radius == pytest.approx(0.356 + 0.052)
    assert np.linalg.norm(shape.pod_centres[:4], axis=1) == pytest.approx([0.356] * 4)
    assert np.linalg.norm(shape.pod_centres[4:], axis=1) == pytest.approx([0.252] * 4)
    assert np.all(shape.pod_centres[:, 2] == 0.0)


def test_clearance_on_thruster_1_diagonal():
    """An obstacle on body azimuth -45 deg faces thruster 1's pod first."""
    d, r = 1.0, 0.3
    a = math.radians(-45.0)
    obstacle = _obstacle((d * math.cos(a), d * math.sin(a), 0.0), r)
    got = vehicle_clearance([[0, 0, 0]], [[0, 0, 0]], [obstacle])
    assert got[0] == pytest.approx(d - 0.356 - POD_RADIUS - r, abs=1e-12)
    assert hull_clearance([[0, 0, 0]], [obstacle])[0] == pytest.approx(d - 0.2 - r)
    # yawed by 45 deg, the diagonal faces no pod: the nearest pods are 45 deg away
    yawed = vehicle_clearance([[0, 0, 0]], [[0, 0, math.radians(45.0)]], [obstacle])[0]
    assert yawed > got[0] + 0.05


def test_matches_a_step_by_step_computation():
    rng = np.random.default_rng(3)
    n = 40
    positions = rng.uniform(-1, 1, (n, 3))
    attitudes = rng.uniform(-math.pi, math.pi, (n, 3))
    obstacles = [_obstacle(rng.uniform(-1.5, 1.5, 3), rng.uniform(0.1, 0.5)) for _ in range(4)]
    params = VehicleParameters()
    body = pod_positions_body(params)
    want = []
    for p, eta in zip(positions, attitudes):
        rot = rotation_body_to_inertial(*eta)
        best = math.inf
        for o in obstacles:
            c = np.asarray(o.center)
            best = min(best, np.linalg.norm(p - c) - 0.2 - o.radius)
            for b in body:
                best = min(best, np.linalg.norm(p + rot @ b - c) - POD_RADIUS - o.radius)
        want.append(best)
    assert vehicle_clearance(positions, attitudes, obstacles) == pytest.approx(want, abs=1e-12)
    assert np.all(vehicle_clearance(positions, attitudes, obstacles) <= hull_clearance(positions, obstacles))


def test_no_obstacles_is_nan_and_mismatched_lengths_refused():
    assert np.isnan(vehicle_clearance([[0, 0, 0]] * 3, [[0, 0, 0]] * 3, [])).all()
    with pytest.raises(ValueError, match="2 positions but 1 attitudes"):
        vehicle_clearance([[0, 0, 0]] * 2, [[0, 0, 0]], [_obstacle((1, 1, 1), 0.1)])


def test_the_run_distances_in_c_are_the_numpy_ones(monkeypatch):
    """metrics.obstacle_distances in one C pass (clearance.c): the numpy code's numbers, NaN where it has NaN."""
    from types import SimpleNamespace

    from odin_cosim.cosim import metrics

    rng = np.random.default_rng(3)
    obstacles = [SimpleNamespace(center=list(rng.uniform(-3, 3, 3)), radius=float(rng.uniform(0.2, 1.0)))
                 for _ in range(12)]
    states = np.concatenate([rng.uniform(-4, 4, (3000, 3)), rng.normal(0, 0.5, (3000, 3)), np.zeros((3000, 6))], 1)
    states[17, 4] = np.nan
    states[40, 0] = np.inf
    assert metrics._distances_in_c() is not None
    in_c = metrics.obstacle_distances(states, obstacles)
    monkeypatch.setattr(metrics, "_distances_in_c", lambda: None)
    in_numpy = metrics.obstacle_distances(states, obstacles)
    for c_values, np_values in zip(in_c, in_numpy):
        finite = np.isfinite(np_values)
        assert np.array_equal(np.isnan(c_values), np.isnan(np_values)) and np.array_equal(np.isfinite(c_values), finite)
        assert np.array_equal(c_values[~finite & ~np.isnan(np_values)], np_values[~finite & ~np.isnan(np_values)])
        assert np.abs(c_values[finite] - np_values[finite]).max() <= 1e-12
    assert np.isnan(in_c[0][17]) and not np.isnan(in_c[1][17]) and (in_c[0] < 0).any()
