"""Thruster allocation: from generalized body forces tau (6) to 8 thruster forces.

``tau = E u`` (paper eq. 11-12).  ODIN is over-actuated (8 thrusters, 6 DOF),
so E has a 2-dimensional null space and a full row rank: the minimum-norm
solution ``u = E^+ tau`` reproduces tau exactly.  With per-thruster limits the
bounded allocation redistributes the demand of saturated thrusters over the
others (redistributed pseudo-inverse), and when tau is out of reach returns
forces within the limits that approach it as closely as that scheme can.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from odin_cosim.model import dynamics
from odin_cosim.model.dynamics import N_PARAMS
from odin_cosim.model.parameters import VehicleParameters

__all__ = ["allocation_matrix", "minimum_norm_allocation", "bounded_allocation", "known_fault_bounds", "Allocator"]

_P = ca.SX.sym("p", N_PARAMS)
_E_FUNCTION = ca.Function("odin_allocation", [_P], [dynamics.allocation_matrix(_P)])


def allocation_matrix(params: VehicleParameters) -> np.ndarray:
    """The numeric 6x8 allocation matrix E of paper eq. 12 (from the symbolic model)."""
    return np.array(_E_FUNCTION(params.to_vector()))


_OVER_LIMIT = 1.0 + 1e-12
"""A thruster counts as over its limit beyond ``limit * _OVER_LIMIT``: a force at the limit in exact arithmetic
(a symmetric pair's second thruster once the first is fixed, say) is not fixed by a round-off above it, so that
allocations summing in another order (numpy's BLAS, the controller FMU's C) take the same passes."""


def minimum_norm_allocation(e_matrix: np.ndarray, tau) -> np.ndarray:
    """Return ``u = E^+ tau``, the smallest thruster forces with ``E u = tau``."""
    return np.linalg.pinv(e_matrix) @ np.asarray(tau, dtype=float)


def bounded_allocation(e_matrix: np.ndarray, tau, limit: float, *, max_iterations: int = 8) -> np.ndarray:
    """Thruster forces within ``+-limit`` that realise ``tau`` when it is reachable.

    Redistributed pseudo-inverse: allocate by minimum norm; fix every thruster
    that exceeds its limit at the limit; allocate the remaining demand over the
    free thrusters; repeat.  The result never exceeds ``limit``.

    Parameters
    ----------
    e_matrix : (6, 8) array
        Allocation matrix E.
    tau : (6,) array
        Demanded generalized forces and moments.
    limit : float
        Magnitude limit of each thruster (N), > 0.
    max_iterations : int
        Bound on the redistribution passes.
    """
    if not limit > 0:
        raise ValueError(f"limit={limit!r} must be > 0")
    tau = np.asarray(tau, dtype=float)
    n = e_matrix.shape[1]
    u = np.zeros(n)
    free = np.ones(n, dtype=bool)
    for _ in range(max_iterations):
        residual = tau - e_matrix[:, ~free] @ u[~free]
        u[free] = np.linalg.pinv(e_matrix[:, free]) @ residual
        over = free & (np.abs(u) > limit * _OVER_LIMIT)
        if not over.any():
            break
        u[over] = np.sign(u[over]) * limit
        free &= ~over
        if not free.any():
            break
    return np.clip(u, -limit, limit)


def known_fault_bounds(faults, limit: float) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) bounds (8 each, N) of the thruster forces with the known ``faults``.

    Each fault has ``thruster`` (1..8), ``effect`` and ``value_n``/``gain``: a
    dead thruster is bounded to 0 N, a stuck one to its force (within the
    limit), a weak one to ``gain`` times the limit; the others keep
    ``-+limit``.  What our controller plans and allocates with, in Python
    (``NMPCController.observe_thrusters``) and in its exported FMU (its
    ``thrust_min_i``/``thrust_max_i`` inputs).
    """
    lo, hi = np.full(8, -float(limit)), np.full(8, float(limit))
    for fault in faults:
        i = int(fault.thruster) - 1
        if fault.effect == "dead":
            lo[i] = hi[i] = 0.0
        elif fault.effect == "stuck":
            lo[i] = hi[i] = float(np.clip(fault.value_n, -limit, limit))
        else:
            lo[i], hi[i] = -float(fault.gain) * limit, float(fault.gain) * limit
    return lo, hi


class Allocator:
    """Allocation for one vehicle, with E and its pseudo-inverse computed once.

    Parameters
    ----------
    params : VehicleParameters
        Supplies E (thruster radii) and the default limit ``thrust_max``.
    limit : float, optional
        Thruster limit to respect (N); defaults to ``params.thrust_max``.
    """

    def __init__(self, params: VehicleParameters, limit: float | None = None) -> None:
        self.e_matrix = allocation_matrix(params)
        self.e_pinv = np.linalg.pinv(self.e_matrix)
        self.limit = float(params.thrust_max if limit is None else limit)
        if not self.limit > 0:
            raise ValueError(f"limit={self.limit!r} must be > 0")

    def minimum_norm(self, tau) -> np.ndarray:
        """``E^+ tau``."""
        return self.e_pinv @ np.asarray(tau, dtype=float)

    def bounded(self, tau) -> np.ndarray:
        """Forces within the limit (see :func:`bounded_allocation`)."""
        u = self.e_pinv @ np.asarray(tau, dtype=float)
        if (np.abs(u) <= self.limit).all():
            return u
        return bounded_allocation(self.e_matrix, tau, self.limit)

    def tau(self, u) -> np.ndarray:
        """``E u``."""
        return self.e_matrix @ np.asarray(u, dtype=float)
