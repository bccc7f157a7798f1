"""The APF: exact gradient, influence and sensor range, frames, the published version."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from odin_cosim.control.apf import (
    DEFAULT_FORCE_AT_REFERENCE,
    DEFAULT_INFLUENCE,
    DEFAULT_K_REP,
    PAPER_MIN_CENTRE_DISTANCE,
    RepulsiveField,
    force_magnitude,
    paper_apf_force,
    rotation_body_to_inertial,
)
from odin_cosim.scenario.definition import load_scenario
from odin_cosim.model.dynamics import rotation_linear
from odin_cosim.model.parameters import HULL_RADIUS

CENTERS = np.array([[0.0, 0.0, 0.0], [1.5, 0.4, -0.3]])
RADII = np.array([0.3, 0.5])
FIELD = RepulsiveField(CENTERS, RADII, k_rep=0.01, influence=1.0, sensor_range=5.0)

_coord = st.floats(-2.5, 3.5, allow_nan=False, allow_infinity=False)
_angle = st.floats(-np.pi, np.pi, allow_nan=False)


def _clearances(p):
    return np.linalg.norm(p - CENTERS, axis=1) - RADII - HULL_RADIUS


@st.composite
def _near_positions(draw):
    """Positions at a clearance in [0.05, 1.2] m from one of the obstacles, any direction."""
    i = draw(st.integers(0, len(RADII) - 1))
    v = np.array(draw(st.tuples(_coord, _coord, _coord)))
    assume(np.linalg.norm(v) > 1e-3)
    c = draw(st.floats(0.05, 1.2))
    return tuple(CENTERS[i] + v / np.linalg.norm(v) * (RADII[i] + HULL_RADIUS + c))


@settings(max_examples=300, deadline=None)
@given(st.one_of(st.tuples(_coord, _coord, _coord), _near_positions()))
def test_gradient_matches_finite_differences(p):
    p = np.array(p)
    assume(np.all(_clearances(p) > 0.05))
    h = 1e-6
    fd = np.array([(FIELD.potential(p + h * e) - FIELD.potential(p - h * e)) / (2 * h) for e in np.eye(3)])
    grad = FIELD.gradient(p)
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-6 * max(1.0, np.abs(grad).max()))
    np.testing.assert_allclose(FIELD.force(p), -grad)


def test_exact_gradient_formula():
    field = RepulsiveField([[0, 0, 0]], [0.3], k_rep=2.0, influence=1.2)
    c = 0.4
    p = np.array([0.0, 0.3 + HULL_RADIUS + c, 0.0])
    d, rho = 0.5 * 1.2**2, 0.5 * c**2
    assert field.potential(p) == pytest.approx(0.5 * 2.0 * (d / rho - 1) ** 2)
    # dU/drho = -k d (d - rho) / rho^3 (with the factor d that eq. 21 drops), drho/dp = c * unit
    expected = -2.0 * d * (d - rho) / rho**3 * c * np.array([0, 1, 0])
    np.testing.assert_allclose(field.gradient(p), expected)
    assert np.linalg.norm(field.force(p)) == pytest.approx(force_magnitude(c, 1.2, 2.0))


def test_zero_beyond_influence():
    field = RepulsiveField([[0, 0, 0]], [0.3], k_rep=1.0, influence=1.0)
    offset = 0.3 + HULL_RADIUS
    outside = np.array([offset + 1.0001, 0, 0])
    inside = np.array([offset + 0.999, 0, 0])
    assert field.potential(outside) == 0.0 and not field.gradient(outside).any()
    assert field.potential(inside) > 0 and field.force(inside)[0] > 0
    # C^1 at the boundary: the force tends to 0
    edge = np.array([offset + 1.0 - 1e-7, 0, 0])
    assert np.linalg.norm(field.force(edge)) < 1e-5


def test_zero_beyond_sensor_range():
    field = RepulsiveField([[0, 0, 0]], [0.3], k_rep=1.0, influence=2.0, sensor_range=1.0)
    seen = np.array([0.0, 0.99, 0.0])
    unseen = np.array([0.0, 1.01, 0.0])  # clearance 0.51 < influence, but the centre is out of range
    assert np.linalg.norm(field.force(seen)) > 0
    assert field.potential(unseen) == 0.0 and not field.force(unseen).any()
    assert field.nearest_clearance(unseen) == pytest.approx(1.01 - 0.5)


@settings(max_examples=200, deadline=None)
@given(st.tuples(_coord, _coord, _coord))
def test_force_points_away_from_the_obstacle(p):
    field = RepulsiveField([[0.5, 0.5, 0.5]], [0.4], k_rep=1.0, influence=1.5)
    p = np.array(p)
    away = p - np.array([0.5, 0.5, 0.5])
    assume(np.linalg.norm(away) > 1e-6)
    f = field.force(p)
    if not f.any():
        assert field.nearest_clearance(p) >= 1.5
        return
    np.testing.assert_allclose(np.cross(f, away), 0, atol=1e-9 * np.linalg.norm(f) * np.linalg.norm(away))
    assert f @ away > 0


def test_penetration_is_finite_and_pushes_out():
    field = RepulsiveField([[0, 0, 0]], [0.5])
    inside = np.array([0.0, 0.0, 0.3])
    f = field.force(inside)
    assert np.all(np.isfinite(f)) and f[2] > 0 and f[0] == 0 and f[1] == 0
    assert field.nearest_clearance(inside) == pytest.approx(0.3 - 0.5 - HULL_RADIUS)
    assert np.all(np.isfinite(field.force([0.0, 0.0, 0.0])))  # at the centre itself


def test_default_gain_is_five_newtons_at_d_safe():
    field = RepulsiveField([[0, 0, 0]], [0.5])
    assert field.k_rep == DEFAULT_K_REP == pytest.approx(1 / 1200)
    p = np.array([0.5 + HULL_RADIUS + 0.2, 0, 0])
    assert np.linalg.norm(field.force(p)) == pytest.approx(5.0)


def test_sum_over_two_obstacles():
    a = RepulsiveField(CENTERS[:1], RADII[:1], k_rep=0.01)
    b = RepulsiveField(CENTERS[1:], RADII[1:], k_rep=0.01)
    p = np.array([0.8, 0.2, -0.1])
    assert np.all(_clearances(p) < 1.0)  # both are active
    np.testing.assert_allclose(FIELD.gradient(p), a.gradient(p) + b.gradient(p))
    assert FIELD.potential(p) == pytest.approx(a.potential(p) + b.potential(p))
    empty = RepulsiveField(np.zeros((0, 3)), [])
    assert empty.potential(p) == 0.0 and not empty.force(p).any() and empty.nearest_clearance(p) == np.inf


@settings(max_examples=100, deadline=None)
@given(_angle, st.floats(-1.5, 1.5), _angle)
def test_rotation_matches_the_model(phi, theta, psi):
    r = rotation_body_to_inertial(phi, theta, psi)
    np.testing.assert_allclose(r, np.array(ca.DM(rotation_linear(phi, theta, psi))), atol=1e-12)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(_angle, st.floats(-1.5, 1.5), _angle)
def test_body_force_is_rotated(phi, theta, psi):
    p = np.array([0.6, 0.3, 0.1])
    eta = np.r_[p, phi, theta, psi]
    f = FIELD.force(p)
    assert np.linalg.norm(f) > 0
    np.testing.assert_allclose(FIELD.body_force(eta), rotation_body_to_inertial(phi, theta, psi).T @ f)
    np.testing.assert_allclose(FIELD.body_force(np.r_[eta, np.zeros(6)]), FIELD.body_force(eta))  # 12 states


def test_body_force_skip_is_the_full_evaluation():
    """Along a path in and out of the obstacles' reach, the field that skips where none can act gives the
    numbers (signs of zero included) of a fresh field at every position; the skip is taken far away."""
    walker = RepulsiveField(CENTERS, RADII, k_rep=0.01, influence=1.0, sensor_range=5.0)
    skipped = 0
    for s in np.linspace(0.0, 1.0, 400):
        eta = np.array([9.0 - 12.0 * s, 0.2 + 0.5 * s, -0.1, 0.1, -0.2, 3.0 * s])
        skipped += walker._quiet is not None and walker._quiet[1] > 0.05
        got = walker.body_force(eta)
        fresh = RepulsiveField(CENTERS, RADII, k_rep=0.01, influence=1.0, sensor_range=5.0).body_force(eta)
        assert got.tobytes() == fresh.tobytes(), eta
    assert skipped > 50
    assert walker.body_force(np.r_[np.nan, 0.0, 0.0, 0.0, 0.0, 0.0]).tobytes() == (-np.zeros(3)).tobytes()


def test_body_force_at_identity_attitude():
    p = np.array([0.6, 0.3, 0.1])
    np.testing.assert_allclose(FIELD.body_force(np.r_[p, 0, 0, 0]), FIELD.force(p))
    yawed = FIELD.body_force(np.r_[p, 0, 0, np.pi / 2])
    f = FIELD.force(p)
    np.testing.assert_allclose(yawed, [f[1], -f[0], f[2]], atol=1e-12)


def test_paper_force_attracts_beyond_d():
    """Flaw 1: for rho > d the published term, subtracted from tau, pulls toward the obstacle."""
    c = np.array([[1.0, 2.0, 3.0]])
    far = c[0] + np.array([2.0, 0.0, 0.0])  # rho = 2 > d = 1
    dv = paper_apf_force(far, c)
    applied = -dv  # tau[0:3] -= dV
    assert applied @ (c[0] - far) > 0  # toward the centre
    np.testing.assert_allclose(dv, 1.0 * (2.0 - 1.0) / 2.0**3 * (far - c[0]))
    near = c[0] + np.array([0.0, 1.0, 0.0])  # rho = 0.5 < d
    assert -paper_apf_force(near, c) @ (near - c[0]) > 0  # repels
    np.testing.assert_allclose(paper_apf_force(c[0] + [np.sqrt(2.0), 0, 0], c), 0, atol=1e-12)  # rho = d


def test_paper_force_nearest_obstacle_only_and_centre_distance():
    centers = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]])
    p = np.array([1.0, 0.5, 0.0])
    np.testing.assert_allclose(paper_apf_force(p, centers), paper_apf_force(p, centers[:1]))
    # scaled by k, missing the factor d of the exact gradient (flaw 2)
    rho = 0.5 * (p @ p)
    np.testing.assert_allclose(paper_apf_force(p, centers, k_rep=3.0, d=2.0), 3.0 * (rho - 2.0) / rho**3 * p)
    assert not paper_apf_force(p, np.zeros((0, 3))).any()
    assert np.all(np.isfinite(paper_apf_force(np.zeros(3), centers)))


def test_for_obstacles_uses_mode_defaults():
    s = load_scenario("paper-3d")
    field = RepulsiveField.for_obstacles(s.obstacles, s.controller)
    assert field.k_rep == pytest.approx(DEFAULT_K_REP) and field.influence == 1.0 and field.sensor_range == 5.0
    assert len(field.radii) == 3


def test_default_gain_is_the_force_at_the_reference_clearance():
    """The default gain (defined with the controller's settings) gives 5 N at 0.2 m with 1.0 m influence, exactly."""
    assert DEFAULT_K_REP == DEFAULT_FORCE_AT_REFERENCE / force_magnitude(0.2, DEFAULT_INFLUENCE)


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"k_rep": -1.0}, "k_rep=-1.0 must be > 0"),
        ({"influence": 0.0}, "influence=0.0 must be > 0"),
        ({"sensor_range": float("nan")}, "sensor_range=nan must be > 0"),
        ({"radii": [0.3, -0.1]}, "radii=[0.3, -0.1] must all be > 0"),
        ({"centers": [[0, 0]], "radii": [0.3]}, "must have shape (n, 3)"),
        ({"radii": [0.3]}, "radii has 1 entries but centers has 2 rows"),
    ],
)
def test_invalid_arguments(kwargs, words):
    args = {"centers": CENTERS, "radii": RADII, **kwargs}
    with pytest.raises(ValueError) as info:
        RepulsiveField(args.pop("centers"), args.pop("radii"), **args)
    assert words in str(info.value)


def test_paper_force_singularity_guarded_and_formula_kept_above_the_floor():
    """1/rho^3 at rho -> 0: the centre distance is floored at the hull radius; the formula holds above it."""
    c = np.array([[1.0, -2.0, 0.5]])
    at_floor = paper_apf_force(c[0] + [PAPER_MIN_CENTRE_DISTANCE, 0, 0], c)
    for offset in (0.1, 1e-3, 1e-9, 1e-200, 0.0):
        dv = paper_apf_force(c[0] + [offset, 0, 0], c)
        assert np.all(np.isfinite(dv))
        np.testing.assert_allclose(dv, at_floor, rtol=1e-12)  # held at the floor's value, pointing away (+x)
    assert -at_floor[0] > 0  # applied as tau -= dV: pushes away from the centre
    for dist in (PAPER_MIN_CENTRE_DISTANCE, 0.5, 0.78, 3.0):  # the published formula, unchanged
        p = c[0] + dist * np.array([0.6, 0.0, 0.8])
        rho = 0.5 * dist**2
        np.testing.assert_allclose(paper_apf_force(p, c), (rho - 1.0) / rho**3 * (p - c[0]), rtol=1e-12)


def test_paper_force_refuses_a_non_finite_position():
    with pytest.raises(ValueError, match="must be finite"):
        paper_apf_force([np.nan, 0.0, 0.0], np.zeros((1, 3)))
