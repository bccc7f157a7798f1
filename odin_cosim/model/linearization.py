"""Linearization of the CasADi model about an operating point.

Used by the NMPC (terminal LQR cost at hover) and by the verification layer's
linear analysis.  The Jacobians are exact (algorithmic differentiation).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from odin_cosim.model.dynamics import N_CURRENT, N_PARAMS, N_STATES, N_THRUSTERS, ode_function, rk4_function
from odin_cosim.model.parameters import VehicleParameters

__all__ = ["LinearModel", "linearize", "discretize", "hover_point"]


@dataclass(frozen=True)
class LinearModel:
    """``x_dot = A (x - x0) + B (u - u0)`` (continuous) or the discrete analogue.

    Attributes
    ----------
    a, b : numpy.ndarray
        State (12x12) and input (12x8) matrices.
    x0, u0 : numpy.ndarray
        Operating point.
    dt : float or None
        Sample time for a discrete model, None for continuous.
    """

    a: np.ndarray
    b: np.ndarray
    x0: np.ndarray
    u0: np.ndarray
    dt: float | None = None


@lru_cache(maxsize=4)
def _jacobian_functions(saturate: bool, discrete: bool) -> ca.Function:
    x = ca.SX.sym("x", N_STATES)
    u = ca.SX.sym("u", N_THRUSTERS)
    v_c = ca.SX.sym("v_c", N_CURRENT)
    p = ca.SX.sym("p", N_PARAMS)
    h = ca.SX.sym("h")
    ode = ode_function(saturate=saturate)
    if discrete:
        out = rk4_function(ode, N_THRUSTERS)(x, u, v_c, p, h)
    else:
        out = ode(x, u, v_c, p)
    return ca.Function("odin_jac", [x, u, v_c, p, h], [ca.jacobian(out, x), ca.jacobian(out, u)])


def hover_point(params: VehicleParameters) -> tuple[np.ndarray, np.ndarray]:
    """Rest at the origin, level attitude, thrust that cancels net weight (W - B)."""
    from odin_cosim.model.allocation import Allocator

    x0 = np.zeros(N_STATES)
    net = params.mass * params.gravity - params.buoyancy
    u0 = Allocator(params).minimum_norm(np.array([0.0, 0.0, net, 0.0, 0.0, 0.0]))
    return x0, u0


def linearize(
    params: VehicleParameters,
    x0=None,
    u0=None,
    current=(0.0, 0.0, 0.0),
    *,
    saturate: bool = False,
) -> LinearModel:
    """Continuous-time Jacobians of the ODIN model at ``(x0, u0)``.

    Parameters
    ----------
    params : VehicleParameters
    x0 : (12,) array, optional
        Operating state; defaults to hover.
    u0 : (8,) array, optional
        Operating thrust; defaults to the hover thrust.
    current : (3,) array
        Inertial current velocity (m/s).
    saturate : bool
        Include thruster saturation (its Jacobian is 0 beyond the limit).
    """
    hx, hu = hover_point(params)
    x0 = hx if x0 is None else np.asarray(x0, dtype=float)
    u0 = hu if u0 is None else np.asarray(u0, dtype=float)
    if x0.shape != (N_STATES,):
        raise ValueError(f"x0 has shape {x0.shape}, expected ({N_STATES},)")
    if u0.shape != (N_THRUSTERS,):
        raise ValueError(f"u0 has shape {u0.shape}, expected ({N_THRUSTERS},)")
    a, b = _jacobian_functions(saturate, False)(x0, u0, current, params.to_vector(), 0.0)
    return LinearModel(np.array(a), np.array(b), x0, u0, None)


def discretize(
    params: VehicleParameters,
    dt: float,
    x0=None,
    u0=None,
    current=(0.0, 0.0, 0.0),
) -> LinearModel:
    """Jacobians of one RK4 step of length ``dt`` (the NMPC's own discretization)."""
    if not dt > 0:
        raise ValueError(f"dt={dt!r} must be > 0")
    hx, hu = hover_point(params)
    x0 = hx if x0 is None else np.asarray(x0, dtype=float)
    u0 = hu if u0 is None else np.asarray(u0, dtype=float)
    a, b = _jacobian_functions(False, True)(x0, u0, current, params.to_vector(), dt)
    return LinearModel(np.array(a), np.array(b), x0, u0, float(dt))
