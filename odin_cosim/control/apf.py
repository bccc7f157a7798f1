"""Artificial potential field: the repulsive term of paper eq. 19-22.

Two versions live here.

:class:`RepulsiveField` (our ``nmpc`` mode) fixes flaws 1-4 of the published
implementation (``docs/published-method.md``): the distance is the *hull clearance*
``c_i = |p - c_i| - r_i - R_hull`` (obstacle and vehicle radius included), the
barrier is ``rho_i = c_i^2 / 2``, the potential of eq. 19 is exactly zero for
``rho_i > d``, its gradient is the exact one,
``dU/drho = -k d (d - rho) / rho^3`` (eq. 21 drops the factor ``d``), the terms
of every obstacle within sensor range are summed, and :meth:`RepulsiveField.body_force`
rotates the inertial force into the body frame with ``R1(eta)^T``.

:func:`paper_apf_force` reproduces the published version, flaws included, for
the ``paper`` mode.

Default gain of our mode
------------------------
:data:`DEFAULT_K_REP` (defined with the controller's settings,
:mod:`odin_cosim.scenario.controller_settings`, like every APF default) is chosen so that the force is :data:`DEFAULT_FORCE_AT_REFERENCE`
= 5 N at a hull clearance of 0.2 m (the default ``d_safe``) with the default
influence clearance of 1.0 m: ``|F| = k d (d - rho) c / rho^3`` with
``c = 0.2``, ``rho = 0.02``, ``d = 0.5`` gives ``|F| = 6000 k``, so
``k = 5 / 6000 = 8.33e-4`` J.  The force grows like ``c^-5`` below that
(165 N at 0.1 m), so allocation and saturation bound what the plant sees.
"""

from __future__ import annotations

import math

import numpy as np

from odin_cosim.model.parameters import HULL_RADIUS
from odin_cosim.scenario.controller_settings import (  # the defaults' one home: the controller's settings
    DEFAULT_FORCE_AT_REFERENCE,
    DEFAULT_INFLUENCE,
    DEFAULT_K_REP,
    DEFAULT_SENSOR_RANGE,
    PAPER_INFLUENCE,
    PAPER_K_REP,
)

__all__ = [
    "RepulsiveField",
    "paper_apf_force",
    "rotation_body_to_inertial",
    "force_magnitude",
    "DEFAULT_K_REP",
    "DEFAULT_INFLUENCE",
    "DEFAULT_SENSOR_RANGE",
    "DEFAULT_FORCE_AT_REFERENCE",
    "MIN_CLEARANCE",
    "PAPER_K_REP",
    "PAPER_INFLUENCE",
    "PAPER_MIN_CENTRE_DISTANCE",
]

MIN_CLEARANCE = 1e-3
"""Floor of the hull clearance in the barrier (m), so that rho never vanishes."""
PAPER_MIN_CENTRE_DISTANCE = HULL_RADIUS
"""Floor (m) of the centre distance in the published APF term (its singularity guard)."""


def _positive(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ValueError(f"{name}={value!r} must be a number")
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name}={value!r} must be > 0")
    return value


def force_magnitude(clearance: float, influence: float, k_rep: float = 1.0) -> float:
    """Magnitude of the repulsive force of one obstacle at a given hull clearance.

    Parameters
    ----------
    clearance : float
        Hull clearance ``c`` (m), > 0.
    influence : float
        Influence clearance (m), > 0; ``d = influence^2 / 2``.
    k_rep : float, optional
        Gain (J).

    Returns
    -------
    float
        ``k d (d - rho) c / rho^3`` for ``rho = c^2 / 2 <= d``, else 0 (N).
    """
    if not (math.isfinite(clearance) and clearance > 0):
        raise ValueError(f"clearance={clearance!r} must be > 0")
    if not (math.isfinite(influence) and influence > 0):
        raise ValueError(f"influence={influence!r} must be > 0")
    k_rep = _positive("k_rep", k_rep)
    rho = 0.5 * clearance**2
    d = 0.5 * influence**2
    if rho > d:
        return 0.0
    return k_rep * d * (d - rho) * clearance / rho**3



_QUIET_MARGIN = 1e-6
"""Distance (m) added to where an obstacle could act, against rounding, in :meth:`RepulsiveField.body_force`'s skip."""


def rotation_body_to_inertial(phi: float, theta: float, psi: float) -> np.ndarray:
    """R1(eta): the body-to-inertial rotation of paper eq. 3 (Z-Y-X Euler angles).

    Parameters
    ----------
    phi, theta, psi : float
        Roll, pitch and yaw (rad).

    Returns
    -------
    numpy.ndarray
        The (3, 3) rotation; ``v_inertial = R1 @ v_body``.
    """
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array(
        [
            [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
            [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
            [-st, ct * sf, ct * cf],
        ]
    )


def _centers(centers) -> np.ndarray:
    c = np.asarray(centers, dtype=float)
    if c.size == 0:
        return np.zeros((0, 3))
    if c.ndim != 2 or c.shape[1] != 3:
        raise ValueError(f"centers of shape {c.shape} must have shape (n, 3)")
    if not np.all(np.isfinite(c)):
        raise ValueError(f"centers={c.tolist()!r} must be finite")
    return c


def _unit_vectors(diff: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Rows ``diff / dist``; where ``dist == 0`` the direction +x is used."""
    out = np.zeros_like(diff)
    ok = dist > 0
    out[ok] = diff[ok] / dist[ok, None]
    out[~ok] = (1.0, 0.0, 0.0)
    return out


class RepulsiveField:
    """Repulsive potential of eq. 19 on the hull clearance, summed over the seen obstacles.

    For obstacle ``i`` with centre ``c_i`` and radius ``r_i``::

        c_i   = max(|p - c_i| - r_i - R_hull, MIN_CLEARANCE)     hull clearance (m)
        rho_i = c_i^2 / 2,      d = influence^2 / 2
        U_i   = k/2 (d / rho_i - 1)^2   if rho_i <= d   else 0
        dU_i/dp = -k d (d - rho_i) / rho_i^3 * c_i * (p - c_i) / |p - c_i|

    Only obstacles whose centre is within ``sensor_range`` of ``p`` count.

    Parameters
    ----------
    centers : array_like, shape (n, 3)
        Obstacle centres (m, inertial); ``n`` may be 0.
    radii : array_like, shape (n,)
        Obstacle radii (m), > 0.
    k_rep : float, optional
        Gain (J); default :data:`DEFAULT_K_REP`.
    influence : float, optional
        Influence distance as a hull clearance (m); beyond it the field is 0.
    sensor_range : float, optional
        Obstacles whose centre is farther than this (m) are not seen.
    hull_radius : float, optional
        Vehicle hull radius (m).
    min_clearance : float, optional
        Floor of the clearance (m).  Below it the force is held at its value
        at the floor, pointing away from the centre (not the zero gradient of
        the floored potential), so a penetrating vehicle is still pushed out.

    Notes
    -----
    At ``rho = d`` both ``U`` and its gradient are 0, so the field is C^1.
    At ``p`` equal to an obstacle centre the direction is taken as +x.
    """

    def __init__(
        self,
        centers,
        radii,
        *,
        k_rep: float = DEFAULT_K_REP,
        influence: float = DEFAULT_INFLUENCE,
        sensor_range: float = DEFAULT_SENSOR_RANGE,
        hull_radius: float = HULL_RADIUS,
        min_clearance: float = MIN_CLEARANCE,
    ) -> None:
        self.k_rep = _positive("k_rep", k_rep)
        self.influence = _positive("influence", influence)
        self.sensor_range = _positive("sensor_range", sensor_range)
        self.min_clearance = _positive("min_clearance", min_clearance)
        if isinstance(hull_radius, bool) or not math.isfinite(float(hull_radius)) or float(hull_radius) < 0:
            raise ValueError(f"hull_radius={hull_radius!r} must be >= 0")
        self.hull_radius = float(hull_radius)
        self.centers = _centers(centers)
        r = np.asarray(radii, dtype=float).reshape(-1)
        if r.shape[0] != self.centers.shape[0]:
            raise ValueError(f"radii has {r.shape[0]} entries but centers has {self.centers.shape[0]} rows")
        if not np.all(np.isfinite(r) & (r > 0)):
            raise ValueError(f"radii={r.tolist()!r} must all be > 0")
        self.radii = r
        self.d = 0.5 * self.influence**2
        """Influence distance in rho units (m^2)."""
        self._offset = self.radii + self.hull_radius
        # beyond these centre distances (m) an obstacle is certainly not active: rho > d or out of sensor range
        self._inactive_beyond = np.minimum(self._offset + self.influence, self.sensor_range) + _QUIET_MARGIN
        self._quiet: tuple[list, float] | None = None  # (position, radius): no obstacle active within it

    @classmethod
    def for_obstacles(cls, obstacles, settings, *, hull_radius: float = HULL_RADIUS) -> "RepulsiveField":
        """The field (``nmpc`` mode) around ``obstacles`` with the APF settings of ``settings``.

        Parameters
        ----------
        obstacles : sequence of Obstacle
            Each with ``center`` (m) and ``radius`` (m).
        settings : odin_cosim.scenario.controller_settings.ControllerSettings
            Supplies the gain, the influence distance (the mode defaults where
            not set) and the sensor range.
        hull_radius : float
            The radius around the centre whose clearance the field acts on (the
            controller's keep-clear radius: the whole vehicle's bounding sphere).
        """
        return cls(
            [o.center for o in obstacles],
            [o.radius for o in obstacles],
            k_rep=settings.resolved_k_rep(),
            influence=settings.resolved_apf_influence(),
            sensor_range=settings.sensor_range,
            hull_radius=hull_radius,
        )

    def __repr__(self) -> str:
        return (
            f"RepulsiveField(n={len(self.radii)}, k_rep={self.k_rep:g}, influence={self.influence:g}, "
            f"sensor_range={self.sensor_range:g})"
        )

    def _terms(self, p):
        """Per-obstacle quantities at position ``p`` (3,)."""
        p = np.asarray(p, dtype=float).reshape(3)
        diff = p - self.centers
        dist = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        clearance = np.maximum(dist - self._offset, self.min_clearance)
        rho = 0.5 * clearance**2
        active = (rho <= self.d) & (dist <= self.sensor_range)
        return diff, dist, clearance, rho, active

    def potential(self, p) -> float:
        """Total repulsive potential ``sum_i U_i(p)`` (J) at position ``p`` (3,)."""
        _, _, _, rho, active = self._terms(p)
        if not active.any():
            return 0.0
        r = rho[active]
        return float(0.5 * self.k_rep * np.sum((self.d / r - 1.0) ** 2))

    def gradient(self, p) -> np.ndarray:
        """Exact gradient ``dU/dp`` (N, inertial frame) at position ``p`` (3,)."""
        diff, dist, clearance, rho, active = self._terms(p)
        if not active.any():
            return np.zeros(3)
        r = rho[active]
        du_drho = -self.k_rep * self.d * (self.d - r) / r**3
        drho_dp = clearance[active, None] * _unit_vectors(diff[active], dist[active])
        return du_drho @ drho_dp

    def force(self, p) -> np.ndarray:
        """Repulsive force ``-dU/dp`` (N, inertial frame) at position ``p`` (3,)."""
        return -self.gradient(p)

    def body_force(self, eta) -> np.ndarray:
        """The force rotated into the body frame, ``R1(eta)^T force(p)`` (N).

        Parameters
        ----------
        eta : array_like
            The pose ``[x, y, z, phi, theta, psi]`` (a full 12-state vector is
            accepted; only its first 6 entries are used).

        Notes
        -----
        The controller calls this at every update: it is :meth:`force` and
        :meth:`_terms` inlined (the same operations, so the same numbers), and
        without an obstacle in reach it returns ``force``'s ``-0.0`` at once.
        An evaluation without an active obstacle also keeps the radius around
        its position within which none can become active (the smallest margin
        of a centre distance over where its obstacle could act, less
        :data:`_QUIET_MARGIN`); a later call within it returns ``-0.0`` without
        computing the distances.
        """
        eta = np.asarray(eta, dtype=float).ravel()
        if eta.size < 6:
            raise ValueError(f"eta of size {eta.size} must have at least 6 entries")
        quiet = self._quiet
        if quiet is not None and math.dist(quiet[0], eta[:3].tolist()) < quiet[1]:
            return -np.zeros(3)  # every obstacle is still farther than where it could act (triangle inequality)
        diff = eta[:3] - self.centers
        dist = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        clearance = np.maximum(dist - self._offset, self.min_clearance)
        rho = 0.5 * clearance**2
        active = (rho <= self.d) & (dist <= self.sensor_range)
        if not active.any():
            slack = float(np.min(dist - self._inactive_beyond))
            self._quiet = (eta[:3].tolist(), slack) if slack > 0 else None
            return -np.zeros(3)  # what force() returns without an active obstacle
        r = rho[active]
        du_drho = -self.k_rep * self.d * (self.d - r) / r**3
        dist_a = dist[active]
        if dist_a.all():  # dist >= 0, not NaN where active: all > 0  # _unit_vectors without its masks (no centre at the vehicle's position)
            unit = diff[active] / dist_a[:, None]
        else:
            unit = _unit_vectors(diff[active], dist_a)
        f = -(du_drho @ (clearance[active, None] * unit))
        if not f.any():
            return f
        return rotation_body_to_inertial(eta[3], eta[4], eta[5]).T @ f

    def nearest_clearance(self, p) -> float:
        """Smallest hull clearance (m) to any obstacle (seen or not); inf without obstacles.

        Negative when the hull overlaps an obstacle (no floor applied).
        """
        if self.radii.size == 0:
            return math.inf
        p = np.asarray(p, dtype=float).reshape(3)
        dist = np.linalg.norm(p - self.centers, axis=1)
        return float(np.min(dist - self._offset))


def paper_apf_force(p, centers, k_rep: float = PAPER_K_REP, d: float = PAPER_INFLUENCE) -> np.ndarray:
    """The published repulsive term (eq. 20-21 as implemented), flaws included, its singularity guarded.

    Only the obstacle with the smallest ``rho = |p - c|^2 / 2`` (distance to the
    CENTRE; radii ignored) is used, and ``dV = k (rho - d) / rho^3 (p - c)`` is
    returned for every ``rho``, also ``rho > d`` where it makes the term
    attract (flaw 1); the factor ``d`` of the exact gradient is missing (flaw 2).

    Singularity guard: ``1/rho^3`` has no bound as the vehicle centre nears an
    obstacle centre (at 1 mm it is 1e16 N, enough to overflow the plant state
    to inf/NaN).  The centre distance is therefore floored at
    :data:`PAPER_MIN_CENTRE_DISTANCE` (the hull radius: an obstacle centre that
    close is inside the hull, a collision whatever the obstacle's radius); below
    the floor the term keeps its value at the floor, pointing away from the
    centre (+x at the centre itself).  Above the floor, i.e. in every run without
    a collision, the published formula is unchanged.

    Parameters
    ----------
    p : array_like, shape (3,)
        Vehicle position (m), finite.
    centers : array_like, shape (n, 3)
        Obstacle centres (m); with none, zeros are returned.
    k_rep : float, optional
        Gain (published: 1).
    d : float, optional
        Influence distance in rho units (published: 1).

    Returns
    -------
    numpy.ndarray
        ``dV`` (3,), finite: the vector the published code SUBTRACTS from
        ``tau[0:3]`` without rotating it (flaw 3).
    """
    k_rep = _positive("k_rep", k_rep)
    d = _positive("d", d)
    c = _centers(centers)
    p = np.asarray(p, dtype=float).reshape(3)
    if not np.all(np.isfinite(p)):
        raise ValueError(f"p={p.tolist()!r} must be finite")
    if c.shape[0] == 0:
        return np.zeros(3)
    diff = p - c
    dist_all = np.sqrt(np.einsum("ij,ij->i", diff, diff))
    i = int(np.argmin(dist_all))
    dist = dist_all[i]
    if dist >= PAPER_MIN_CENTRE_DISTANCE:
        rho = 0.5 * dist * dist
        return k_rep * (rho - d) / rho**3 * diff[i]
    rho = 0.5 * PAPER_MIN_CENTRE_DISTANCE**2
    direction = _unit_vectors(diff[i : i + 1], dist_all[i : i + 1])[0]
    return k_rep * (rho - d) / rho**3 * PAPER_MIN_CENTRE_DISTANCE * direction
