"""The vehicle's shape: the hull sphere and its eight thruster pods.

ODIN is not a sphere: paper Table 1 gives the hull radius R = 0.2 m, and the
thrusters stand outside it, the horizontal ones with their centres at
R_hor = 0.356 m from the hull centre, the vertical ones at R_ver = 0.252 m,
each a pod of radius 0.052 m.  The moment arms of the allocation matrix (paper
eq. 12, :func:`odin_cosim.model.dynamics.allocation_matrix`) put all eight in
the body x-y plane on the diagonals:

========  =========  ==========  ==========================================
thruster  kind       azimuth     force direction (body)
========  =========  ==========  ==========================================
1         horizontal  -45 deg    (+s, +s, 0), s = 1/sqrt(2)
2         horizontal -135 deg    (-s, +s, 0)
3         horizontal  135 deg    (-s, -s, 0)
4         horizontal   45 deg    (+s, -s, 0)
5         vertical    -45 deg    (0, 0, -1)
6         vertical   -135 deg    (0, 0, -1)
7         vertical    135 deg    (0, 0, -1)
8         vertical     45 deg    (0, 0, -1)
========  =========  ==========  ==========================================

(each horizontal thruster's position is the foot of the perpendicular from the
centre to its line of force, at distance R_hor, on the side that gives the yaw
arm of eq. 12; each vertical one at the (x, y) = (pitch arm, -roll arm) of
eq. 12).  The pods reach R_hor + 0.052 = 0.408 m from the centre.

:func:`vehicle_clearance` is the clearance of the whole vehicle (the smallest
surface-to-surface distance from the hull or any pod to any obstacle) along a
trajectory, with the vehicle's attitude applied; :func:`hull_clearance` the
hull sphere's alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from odin_cosim.model.parameters import HULL_RADIUS, VehicleParameters

__all__ = [
    "POD_RADIUS",
    "THRUSTER_AZIMUTHS_DEG",
    "VehicleShape",
    "pod_positions_body",
    "hull_clearance",
    "pod_clearance",
    "vehicle_clearance",
]

POD_RADIUS = 0.052
"""Radius of each thruster pod (m), paper Table 1."""

THRUSTER_AZIMUTHS_DEG = (-45.0, -135.0, 135.0, 45.0, -45.0, -135.0, 135.0, 45.0)
"""Azimuth of thrusters 1-8 in the body x-y plane (deg, from body x towards body y)."""


@dataclass(frozen=True)
class VehicleShape:
    """The spheres that make up the vehicle, in the body frame.

    Attributes
    ----------
    hull_radius : float
        Radius of the hull sphere (m), centred on the body origin.
    pod_centres : (8, 3) numpy.ndarray
        Centres of the thruster pods in the body frame (m).
    pod_radius : float
        Radius of each pod (m).
    """

    hull_radius: float
    pod_centres: np.ndarray
    pod_radius: float

    @classmethod
    def of(cls, params: VehicleParameters | None = None, *, pod_radius: float = POD_RADIUS) -> "VehicleShape":
        """The shape from the model parameters (the paper's when ``params`` is None)."""
        params = VehicleParameters() if params is None else params
        return cls(HULL_RADIUS, pod_positions_body(params), float(pod_radius))

    def spheres(self, position, attitude) -> tuple[np.ndarray, np.ndarray]:
        """The hull and the eight pods placed at one pose, in the inertial frame.

        Parameters
        ----------
        position : 3 floats
            Hull centre (m).
        attitude : 3 floats
            Euler angles phi, theta, psi (rad), applied as in :func:`vehicle_clearance`.

        Returns
        -------
        centres : (9, 3) numpy.ndarray
            The hull centre, then the pod centres of thrusters 1-8 (m).
        radii : (9,) numpy.ndarray
            The hull radius, then the pod radius eight times (m).
        """
        p = np.asarray(position, dtype=float).reshape(3)
        rot = _rotations(np.asarray(attitude, dtype=float).reshape(1, 3))[0]
        centres = np.vstack([p, p + self.pod_centres @ rot.T])
        radii = np.array([self.hull_radius] + [self.pod_radius] * len(self.pod_centres))
        return centres, radii

    @property
    def bounding_radius(self) -> float:
        """Radius of the smallest centred sphere holding the hull and every pod (m)."""
        reach = float(np.linalg.norm(self.pod_centres, axis=1).max()) + self.pod_radius
        return max(self.hull_radius, reach)


def pod_positions_body(params: VehicleParameters) -> np.ndarray:
    """Centres of the eight thruster pods in the body frame, (8, 3) in m (see the module table)."""
    radii = [params.thruster_radius_horizontal] * 4 + [params.thruster_radius_vertical] * 4
    out = np.zeros((8, 3))
    for i, (radius, azimuth) in enumerate(zip(radii, THRUSTER_AZIMUTHS_DEG)):
        a = math.radians(azimuth)
        out[i, 0] = radius * math.cos(a)
        out[i, 1] = radius * math.sin(a)
    return out


def _rotations(attitudes: np.ndarray) -> np.ndarray:
    """Body-to-inertial rotations R1(eta) (paper eq. 3, Z-Y-X), (n, 3, 3) for (n, 3) attitudes."""
    phi, theta, psi = attitudes[:, 0], attitudes[:, 1], attitudes[:, 2]
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(theta), np.sin(theta)
    cp, sp = np.cos(psi), np.sin(psi)
    rot = np.empty((len(attitudes), 3, 3))
    rot[:, 0, 0] = cp * ct
    rot[:, 0, 1] = cp * st * sf - sp * cf
    rot[:, 0, 2] = cp * st * cf + sp * sf
    rot[:, 1, 0] = sp * ct
    rot[:, 1, 1] = sp * st * sf + cp * cf
    rot[:, 1, 2] = sp * st * cf - cp * sf
    rot[:, 2, 0] = -st
    rot[:, 2, 1] = ct * sf
    rot[:, 2, 2] = ct * cf
    return rot


def _obstacle_arrays(obstacles) -> tuple[np.ndarray, np.ndarray]:
    centres = np.array([o.center for o in obstacles], dtype=float).reshape(-1, 3)
    radii = np.array([o.radius for o in obstacles], dtype=float)
    return centres, radii


def hull_clearance(positions, obstacles, hull_radius: float = HULL_RADIUS) -> np.ndarray:
    """Hull-sphere clearance to the nearest obstacle surface at each position, (n,) in m.

    NaN at every step when there is no obstacle.
    """
    positions = np.asarray(positions, dtype=float).reshape(-1, 3)
    if not obstacles:
        return np.full(len(positions), np.nan)
    centres, radii = _obstacle_arrays(obstacles)
    dist = np.linalg.norm(positions[:, None, :] - centres[None, :, :], axis=2)
    return (dist - radii[None, :] - hull_radius).min(axis=1)


def vehicle_clearance(positions, attitudes, obstacles, shape: VehicleShape | None = None) -> np.ndarray:
    """Whole-vehicle clearance (hull and pods) to the nearest obstacle surface, (n,) in m.

    Parameters
    ----------
    positions : (n, 3) array_like
        Hull centre, inertial frame (m).
    attitudes : (n, 3) array_like
        Euler angles phi, theta, psi (rad).
    obstacles : sequence of objects with ``center`` and ``radius``
    shape : VehicleShape, optional
        The vehicle (default: the paper's, :meth:`VehicleShape.of`).

    Returns
    -------
    numpy.ndarray
        The smallest surface-to-surface distance from the hull or any pod to any
        obstacle at each step; negative when they overlap; NaN at every step
        when there is no obstacle.
    """
    shape = VehicleShape.of() if shape is None else shape
    hull = hull_clearance(positions, obstacles, shape.hull_radius)
    return np.minimum(hull, pod_clearance(positions, attitudes, obstacles, shape))


def pod_clearance(positions, attitudes, obstacles, shape: VehicleShape | None = None) -> np.ndarray:
    """Clearance of the nearest thruster pod to the nearest obstacle surface, (n,) in m (NaN without obstacles).

    Parameters as :func:`vehicle_clearance`, whose value is the smaller of this and the hull's.
    """
    shape = VehicleShape.of() if shape is None else shape
    positions = np.asarray(positions, dtype=float).reshape(-1, 3)
    attitudes = np.asarray(attitudes, dtype=float).reshape(-1, 3)
    if len(attitudes) != len(positions):
        raise ValueError(f"{len(positions)} positions but {len(attitudes)} attitudes")
    if not obstacles:
        return np.full(len(positions), np.nan)
    centres, radii = _obstacle_arrays(obstacles)
    pods = positions[:, None, :] + np.einsum("nij,kj->nki", _rotations(attitudes), shape.pod_centres)
    out = np.empty(len(positions))
    for start in range(0, len(positions), _ROWS_PER_BLOCK):  # blocks that stay in cache: the same numbers, faster
        d = pods[start : start + _ROWS_PER_BLOCK, :, None, :] - centres[None, None, :, :]
        dist = np.sqrt(np.add.reduce(d * d, axis=3))  # np.linalg.norm(d, axis=3), its own operations
        out[start : start + _ROWS_PER_BLOCK] = (dist - radii[None, None, :] - shape.pod_radius).min(axis=(1, 2))
    return out


_ROWS_PER_BLOCK = 512
"""Steps per block of :func:`pod_clearance` (8 pods x obstacles x 3 coordinates each)."""
