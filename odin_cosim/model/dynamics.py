"""ODIN's equations of motion, written once in CasADi (paper eq. 1-12).

State ``x = [x, y, z, phi, theta, psi, u, v, w, p, q, r]``: the inertial pose
``eta`` and the body velocity ``nu`` *relative to the water*.  For a constant,
irrotational ocean current ``v_c`` (inertial frame) and the velocity-independent
rigid-body Coriolis parametrization used here, the dynamics are (Fossen 2011,
Property 8.1)::

    eta_dot = J(eta) (nu + [R1(eta)^T v_c; 0])
    M nu_dot + C(nu) nu + D(nu) nu + g(eta) = tau,    tau = E u

with ``M = M_RB + M_A``, ``C = C_RB + C_A``, ``D = D_lin + D_quad |nu|``.  This is
exactly what the published simulation does with the current (it adds the
rotated current in the kinematics only).

Every function takes the parameter vector ``p`` (see
:mod:`odin_cosim.model.parameters`) as an input, so the same compiled code
serves any preset or a mismatched model.

Notes on the paper's typesetting: eq. 7 prints the lower-left block of C_RB as
``m S(nu2) S(r_g)``; the skew-symmetric form (Fossen eq. 3.63) is
``m S(r_g) S(nu2)``, used here.  Eq. 9 prints the restoring vector with roll
and pitch swapped; Fossen eq. 4.6 is used, which for W = B and r_g, r_b on the
z axis gives ``[0, 0, 0, (z_g W - z_b B) c(theta) s(phi), (z_g W - z_b B) s(theta), 0]``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from odin_cosim.model.parameters import PARAMETER_NAMES

__all__ = [
    "N_STATES",
    "N_THRUSTERS",
    "N_CURRENT",
    "N_PARAMS",
    "STATE_NAMES",
    "THRUSTER_NAMES",
    "CURRENT_NAMES",
    "skew",
    "rotation_linear",
    "rotation_angular",
    "allocation_matrix",
    "mass_matrix",
    "mass_matrix_value",
    "coriolis_matrix",
    "damping_matrix",
    "restoring_vector",
    "body_dynamics",
    "thruster_dynamics",
    "ode_function",
    "ode_tau_function",
    "ode_disturbed_function",
    "rk4_function",
    "kinetic_energy_function",
]

N_STATES = 12
N_THRUSTERS = 8
N_CURRENT = 3
N_PARAMS = len(PARAMETER_NAMES)

STATE_NAMES = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")
"""Names of the 12 states, in order."""
THRUSTER_NAMES = tuple(f"thrust_{i}" for i in range(1, N_THRUSTERS + 1))
"""Names of the 8 thruster force inputs, in order (paper eq. 12 column order)."""
CURRENT_NAMES = ("current_x", "current_y", "current_z")
"""Names of the 3 inertial current velocity inputs."""

_S = 2.0**-0.5


def _param(p, name: str):
    return p[PARAMETER_NAMES.index(name)]


def skew(a):
    """Skew-symmetric matrix S(a) with S(a) b = a x b."""
    return ca.vertcat(
        ca.horzcat(0, -a[2], a[1]),
        ca.horzcat(a[2], 0, -a[0]),
        ca.horzcat(-a[1], a[0], 0),
    )


def rotation_linear(phi, theta, psi):
    """R1(eta): body to inertial rotation, Z-Y-X Euler angles (paper eq. 3)."""
    cf, sf = ca.cos(phi), ca.sin(phi)
    ct, st = ca.cos(theta), ca.sin(theta)
    cp, sp = ca.cos(psi), ca.sin(psi)
    return ca.vertcat(
        ca.horzcat(cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf),
        ca.horzcat(sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf),
        ca.horzcat(-st, ct * sf, ct * cf),
    )


def rotation_angular(phi, theta):
    """R2(eta): body angular rates to Euler angle rates (paper eq. 4)."""
    cf, sf = ca.cos(phi), ca.sin(phi)
    ct, tt = ca.cos(theta), ca.tan(theta)
    return ca.vertcat(
        ca.horzcat(1, sf * tt, cf * tt),
        ca.horzcat(0, cf, -sf),
        ca.horzcat(0, sf / ct, cf / ct),
    )


def allocation_matrix(p):
    """The 6x8 thruster allocation matrix E (paper eq. 12), tau = E u."""
    rv = _param(p, "thruster_radius_vertical") * _S
    rh = _param(p, "thruster_radius_horizontal")
    s = _S
    rows = [
        [s, -s, -s, s, 0, 0, 0, 0],
        [s, s, -s, -s, 0, 0, 0, 0],
        [0, 0, 0, 0, -1, -1, -1, -1],
        [0, 0, 0, 0, rv, rv, -rv, -rv],
        [0, 0, 0, 0, rv, -rv, -rv, rv],
        [rh, -rh, rh, -rh, 0, 0, 0, 0],
    ]
    return ca.vertcat(*[ca.horzcat(*row) for row in rows])


def _cg(p):
    return ca.vertcat(_param(p, "cg_x"), _param(p, "cg_y"), _param(p, "cg_z"))


def _cb(p):
    return ca.vertcat(_param(p, "cb_x"), _param(p, "cb_y"), _param(p, "cb_z"))


def _inertia(p):
    return ca.diag(ca.vertcat(_param(p, "inertia_x"), _param(p, "inertia_y"), _param(p, "inertia_z")))


def _added_mass(p):
    names = ("added_mass_x", "added_mass_y", "added_mass_z", "added_inertia_x", "added_inertia_y", "added_inertia_z")
    return ca.vertcat(*[_param(p, n) for n in names])


def mass_matrix(p):
    """M = M_RB + M_A (paper eq. 6-7), with a diagonal added-mass matrix."""
    m = _param(p, "mass")
    s_rg = skew(_cg(p))
    m_rb = ca.vertcat(
        ca.horzcat(m * ca.DM.eye(3), -m * s_rg),
        ca.horzcat(m * s_rg, _inertia(p)),
    )
    return m_rb + ca.diag(_added_mass(p))


_MASS_MATRIX_FUNCTION: ca.Function | None = None


def mass_matrix_value(params) -> np.ndarray:
    """The numeric 6x6 mass matrix M = M_RB + M_A of a :class:`VehicleParameters` (symmetric)."""
    global _MASS_MATRIX_FUNCTION
    if _MASS_MATRIX_FUNCTION is None:
        p = ca.SX.sym("p", N_PARAMS)
        _MASS_MATRIX_FUNCTION = ca.Function("odin_mass_matrix", [p], [mass_matrix(p)])
    return np.array(_MASS_MATRIX_FUNCTION(params.to_vector()))


def coriolis_matrix(nu, p):
    """C(nu) = C_RB(nu) + C_A(nu), both skew-symmetric (paper eq. 6-7)."""
    m = _param(p, "mass")
    nu1, nu2 = nu[0:3], nu[3:6]
    s_rg = skew(_cg(p))
    s_nu2 = skew(nu2)
    c_rb = ca.vertcat(
        ca.horzcat(m * s_nu2, -m * s_nu2 @ s_rg),
        ca.horzcat(m * s_rg @ s_nu2, -skew(_inertia(p) @ nu2)),
    )
    a = _added_mass(p)
    a1 = a[0:3] * nu1
    a2 = a[3:6] * nu2
    c_a = ca.vertcat(
        ca.horzcat(ca.DM.zeros(3, 3), -skew(a1)),
        ca.horzcat(-skew(a1), -skew(a2)),
    )
    return c_rb + c_a


def damping_matrix(nu, p):
    """D(nu) = D_linear + D_quadratic |nu| (paper eq. 8), diagonal."""
    axes = ("x", "y", "z", "roll", "pitch", "yaw")
    d_lin = ca.vertcat(*[_param(p, f"damping_linear_{a}") for a in axes])
    d_quad = ca.vertcat(*[_param(p, f"damping_quadratic_{a}") for a in axes])
    return ca.diag(d_lin + d_quad * ca.fabs(nu))


def restoring_vector(eta, p):
    """g(eta): gravity and buoyancy forces and moments in the body frame (Fossen eq. 4.6)."""
    weight = _param(p, "mass") * _param(p, "gravity")
    buoy = _param(p, "buoyancy")
    r1 = rotation_linear(eta[3], eta[4], eta[5])
    down = ca.DM([0.0, 0.0, 1.0])
    f_g = r1.T @ (weight * down)  # weight in body frame
    f_b = -r1.T @ (buoy * down)  # buoyancy in body frame
    force = f_g + f_b
    moment = ca.cross(_cg(p), f_g) + ca.cross(_cb(p), f_b)
    return -ca.vertcat(force, moment)


def body_dynamics(x, tau, v_c, p):
    """State derivative for generalized body forces ``tau`` (6), current ``v_c`` (3)."""
    eta, nu = x[0:6], x[6:12]
    r1 = rotation_linear(eta[3], eta[4], eta[5])
    r2 = rotation_angular(eta[3], eta[4])
    eta_dot = ca.vertcat(r1 @ nu[0:3] + v_c, r2 @ nu[3:6])  # R1 (nu1 + R1^T v_c) = R1 nu1 + v_c
    rhs = tau - coriolis_matrix(nu, p) @ nu - damping_matrix(nu, p) @ nu - restoring_vector(eta, p)
    nu_dot = ca.solve(mass_matrix(p), rhs)
    return ca.vertcat(eta_dot, nu_dot)


def thruster_dynamics(x, u, v_c, p, *, saturate: bool = True):
    """State derivative for the 8 thruster forces ``u``.

    With ``saturate`` each force is clipped to ``+-thrust_max`` first, as the
    plant does; the NMPC prediction model bounds ``u`` instead.
    """
    if saturate:
        limit = _param(p, "thrust_max")
        u = ca.fmin(ca.fmax(u, -limit), limit)
    return body_dynamics(x, allocation_matrix(p) @ u, v_c, p)


def _symbols():
    return (
        ca.SX.sym("x", N_STATES),
        ca.SX.sym("u", N_THRUSTERS),
        ca.SX.sym("v_c", N_CURRENT),
        ca.SX.sym("p", N_PARAMS),
    )


def ode_function(*, saturate: bool = True) -> ca.Function:
    """``f(x[12], u[8], v_c[3], p[N_PARAMS]) -> xdot[12]`` for thruster inputs."""
    x, u, v_c, p = _symbols()
    return ca.Function(
        "odin_ode",
        [x, u, v_c, p],
        [thruster_dynamics(x, u, v_c, p, saturate=saturate)],
        ["x", "u", "v_c", "p"],
        ["xdot"],
    )


def ode_tau_function() -> ca.Function:
    """``f(x[12], tau[6], v_c[3], p) -> xdot[12]`` for generalized body forces."""
    x, _, v_c, p = _symbols()
    tau = ca.SX.sym("tau", 6)
    return ca.Function(
        "odin_ode_tau", [x, tau, v_c, p], [body_dynamics(x, tau, v_c, p)], ["x", "tau", "v_c", "p"], ["xdot"]
    )


def ode_disturbed_function(*, saturate: bool = True) -> ca.Function:
    """``f(x[12], w[14], v_c[3], p) -> xdot[12]`` with ``w = [u (8 thrusts); tau_d (6)]``: ``tau = E u + tau_d``.

    ``tau_d`` is a generalized body force the equations do not model (a weight or a buoyancy the
    parameters miss, a thrust loss): the offset-free NMPC predicts with its estimate, and the
    estimator (:mod:`odin_cosim.control.estimator`) carries it as a state.
    """
    x, u, v_c, p = _symbols()
    w = ca.SX.sym("w", N_THRUSTERS + 6)
    thrust = w[0:N_THRUSTERS]
    if saturate:
        limit = _param(p, "thrust_max")
        thrust = ca.fmin(ca.fmax(thrust, -limit), limit)
    tau = allocation_matrix(p) @ thrust + w[N_THRUSTERS:]
    return ca.Function("odin_ode_disturbed", [x, w, v_c, p], [body_dynamics(x, tau, v_c, p)],
                       ["x", "w", "v_c", "p"], ["xdot"])


def rk4_function(ode: ca.Function, n_input: int, *, name: str = "odin_rk4") -> ca.Function:
    """One RK4 step of ``ode``: ``F(x, input, v_c, p, h) -> x_next``."""
    x = ca.SX.sym("x", N_STATES)
    w = ca.SX.sym("w", n_input)
    v_c = ca.SX.sym("v_c", N_CURRENT)
    p = ca.SX.sym("p", N_PARAMS)
    h = ca.SX.sym("h")
    k1 = ode(x, w, v_c, p)
    k2 = ode(x + h / 2 * k1, w, v_c, p)
    k3 = ode(x + h / 2 * k2, w, v_c, p)
    k4 = ode(x + h * k3, w, v_c, p)
    x_next = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function(name, [x, w, v_c, p, h], [x_next], ["x", "w", "v_c", "p", "h"], ["x_next"])


def kinetic_energy_function() -> ca.Function:
    """``T(x, p) = 0.5 nu^T M nu``, conserved without damping, restoring and forcing."""
    x, _, _, p = _symbols()
    nu = x[6:12]
    return ca.Function("odin_kinetic_energy", [x, p], [0.5 * nu.T @ mass_matrix(p) @ nu], ["x", "p"], ["T"])
