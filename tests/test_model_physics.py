"""Physical properties of the CasADi model (odin_cosim.model)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from odin_cosim.model import dynamics
from odin_cosim.model.allocation import Allocator, allocation_matrix, bounded_allocation, minimum_norm_allocation
from odin_cosim.model.dynamics import N_PARAMS, ode_function, rk4_function
from odin_cosim.model.parameters import PRESETS, VehicleParameters

FAST = settings(max_examples=40, deadline=None)

_ODE = ode_function()
_RK4 = rk4_function(_ODE, 8)
_ENERGY = dynamics.kinetic_energy_function()
_NU = ca.SX.sym("nu", 6)
_P = ca.SX.sym("p", N_PARAMS)
_CORIOLIS = ca.Function("C", [_NU, _P], [dynamics.coriolis_matrix(_NU, _P)])
_ANG = ca.SX.sym("a", 3)
_R1 = ca.Function("R1", [_ANG], [dynamics.rotation_linear(_ANG[0], _ANG[1], _ANG[2])])

finite = dict(allow_nan=False, allow_infinity=False)
velocity6 = st.lists(st.floats(-3.0, 3.0, **finite), min_size=6, max_size=6).map(np.array)


def _free_body(**extra) -> VehicleParameters:
    """No damping, no restoring (W = B, r_g = r_b = 0), anisotropic inertia and added mass on."""
    base = PRESETS["paper"]
    return base.replace(
        inertia_x=4.0,
        inertia_y=5.5,
        inertia_z=7.0,
        added_mass_x=10.0,
        added_mass_y=17.0,
        added_mass_z=25.0,
        added_inertia_x=0.5,
        added_inertia_y=1.0,
        added_inertia_z=1.5,
        buoyancy=base.mass * base.gravity,
        **extra,
    )


def _simulate(params: VehicleParameters, x0, h: float, t_end: float, u=None, v_c=None) -> np.ndarray:
    p = params.to_vector()
    u = np.zeros(8) if u is None else np.asarray(u, float)
    v_c = np.zeros(3) if v_c is None else np.asarray(v_c, float)
    n = int(round(t_end / h))
    xs = np.empty((n + 1, 12))
    xs[0] = x0
    x = ca.DM(x0)
    for k in range(n):
        x = _RK4(x, u, v_c, p, h)
        xs[k + 1] = np.array(x).ravel()
    return xs


def _energy(params: VehicleParameters, xs: np.ndarray) -> np.ndarray:
    p = params.to_vector()
    return np.array([float(_ENERGY(x, p)) for x in xs])


def test_kinetic_energy_is_conserved_in_a_free_tumble():
    params = _free_body()
    x0 = np.array([0, 0, 0, 0.1, -0.2, 0.3, 0.4, -0.3, 0.2, 1.2, -0.8, 1.5])
    t_end = 4.0
    e_coarse = _energy(params, _simulate(params, x0, 0.02, t_end))
    e_fine = _energy(params, _simulate(params, x0, 0.01, t_end))
    e0 = e_coarse[0]
    drift_coarse = np.max(np.abs(e_coarse - e0))
    drift_fine = np.max(np.abs(e_fine - e0))
    # the motion is a real tumble: the body rates change a lot
    assert e0 > 1.0
    # any drift is RK4 truncation error: it is small and shrinks ~16x when h halves
    # (down to a rounding floor); a model that does not conserve energy drifts at O(h^0)
    floor = 1e-12 * e0
    assert drift_coarse < 1e-6 * e0
    assert drift_fine <= drift_coarse / 8 + floor


def test_energy_drift_check_detects_a_non_conservative_term():
    # the same check with a little damping must fail: shows the test above can fail
    params = _free_body(damping_linear_roll=0.01)
    x0 = np.array([0, 0, 0, 0.1, -0.2, 0.3, 0.4, -0.3, 0.2, 1.2, -0.8, 1.5])
    e = _energy(params, _simulate(params, x0, 0.02, 4.0))
    assert np.max(np.abs(e - e[0])) > 1e-6 * e[0]


params_strategy = st.builds(
    lambda m, ix, iy, iz, g, a: PRESETS["paper"].replace(
        mass=m, inertia_x=ix, inertia_y=iy, inertia_z=iz,
        cg_x=g[0], cg_y=g[1], cg_z=g[2],
        added_mass_x=a[0], added_mass_y=a[1], added_mass_z=a[2],
        added_inertia_x=a[3], added_inertia_y=a[4], added_inertia_z=a[5],
    ),
    st.floats(1.0, 100.0),
    st.floats(0.5, 20.0),
    st.floats(0.5, 20.0),
    st.floats(0.5, 20.0),
    st.lists(st.floats(-0.1, 0.1), min_size=3, max_size=3),
    st.lists(st.floats(0.0, 50.0), min_size=6, max_size=6),
)


@FAST
@given(nu=velocity6, params=params_strategy)
def test_coriolis_does_no_work(nu, params):
    c = np.array(_CORIOLIS(nu, params.to_vector()))
    scale = max(1.0, np.abs(c).max()) * max(1.0, float(nu @ nu))
    assert abs(nu @ c @ nu) <= 1e-12 * scale
    np.testing.assert_allclose(c + c.T, 0.0, atol=1e-12 * max(1.0, np.abs(c).max()))


@settings(max_examples=15, deadline=None)
@given(nu=velocity6.filter(lambda v: np.linalg.norm(v) > 0.1))
def test_damping_dissipates_energy_monotonically(nu):
    hydro = PRESETS["hydro"]
    params = hydro.replace(cg_z=0.0, buoyancy=hydro.mass * hydro.gravity)
    x0 = np.concatenate([np.zeros(3), [0.1, 0.2, -0.3], nu])
    e = _energy(params, _simulate(params, x0, 0.01, 1.0))
    assert np.all(np.diff(e) < 0.0)
    assert e[-1] < e[0]


@FAST
@given(angles=st.lists(st.floats(-np.pi, np.pi), min_size=3, max_size=3))
def test_rotation_is_orthonormal(angles):
    r = np.array(_R1(angles))
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-14)
    assert np.linalg.det(r) == pytest.approx(1.0, abs=1e-14)


@FAST
@given(
    position=st.lists(st.floats(-100.0, 100.0), min_size=3, max_size=3),
    phi=st.floats(-1.5, 1.5),
    theta=st.floats(-1.4, 1.4),
    psi=st.floats(-np.pi, np.pi),
)
def test_vehicle_at_rest_with_w_equal_b_stays_at_rest(position, phi, theta, psi):
    # paper preset: W = B and r_g = r_b = 0, so every attitude is an equilibrium
    x = np.concatenate([position, [phi, theta, psi], np.zeros(6)])
    xdot = np.array(_ODE(x, np.zeros(8), np.zeros(3), PRESETS["paper"].to_vector())).ravel()
    np.testing.assert_array_equal(xdot, 0.0)
    # hydro: W = B with the centre of gravity below the centre of buoyancy: upright is an equilibrium
    x_up = np.concatenate([position, [0.0, 0.0, psi], np.zeros(6)])
    xdot = np.array(_ODE(x_up, np.zeros(8), np.zeros(3), PRESETS["hydro"].to_vector())).ravel()
    np.testing.assert_allclose(xdot, 0.0, atol=1e-15)
    trajectory = _simulate(PRESETS["paper"], x, 0.05, 0.5)
    np.testing.assert_array_equal(trajectory[-1], x)


def test_restoring_moment_rights_the_hydro_vehicle():
    # z_g > z_b (gravity below buoyancy): a roll or pitch tilt gives an opposing angular acceleration
    p = PRESETS["hydro"].to_vector()
    for index, rate in ((3, 9), (4, 10)):
        for tilt in (0.2, -0.2):
            x = np.zeros(12)
            x[index] = tilt
            xdot = np.array(_ODE(x, np.zeros(8), np.zeros(3), p)).ravel()
            assert np.sign(xdot[rate]) == -np.sign(tilt)


tau_strategy = st.lists(st.floats(-50.0, 50.0, **finite), min_size=6, max_size=6).map(np.array)


@FAST
@given(tau=tau_strategy)
def test_minimum_norm_allocation_reproduces_tau(tau):
    e = allocation_matrix(PRESETS["paper"])
    u = minimum_norm_allocation(e, tau)
    np.testing.assert_allclose(e @ u, tau, atol=1e-10 * max(1.0, np.abs(tau).max()))
    # and it is the smallest: no null-space component
    null = np.linalg.svd(e)[2][6:]
    np.testing.assert_allclose(null @ u, 0.0, atol=1e-10 * max(1.0, np.abs(tau).max()))


@FAST
@given(tau=tau_strategy.map(lambda t: 5.0 * t), limit=st.floats(0.5, 40.0))
def test_bounded_allocation_never_exceeds_the_limit(tau, limit):
    params = PRESETS["hydro"]
    e = allocation_matrix(params)
    u = bounded_allocation(e, tau, limit)
    assert np.all(np.abs(u) <= limit)
    u2 = Allocator(params, limit=limit).bounded(tau)
    assert np.all(np.abs(u2) <= limit)
    # reachable demands are met exactly
    u_min = minimum_norm_allocation(e, tau)
    if np.all(np.abs(u_min) <= limit):
        np.testing.assert_allclose(e @ u, tau, atol=1e-9 * max(1.0, np.abs(tau).max()))
