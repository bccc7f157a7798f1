"""Physical parameters of the ODIN vehicle and the two presets.

Every coefficient of the equations of motion is a field of
:class:`VehicleParameters`.  The order of :data:`PARAMETER_NAMES` is the order
of the parameter vector ``p`` that the symbolic model, the generated FMU code
and the NMPC prediction model all take, so that plant and controller can be
handed different values (model mismatch).

Presets
-------
``paper``
    What the published MATLAB simulation uses (see ``docs/published-method.md``):
    rigid body only, W = B, no added mass, no damping, no restoring moment,
    thrusters never saturate.
``hydro``
    The ``paper`` body plus sphere added mass, sphere drag, a restoring moment
    (centre of gravity below the centre of buoyancy) and a thruster limit.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields

import numpy as np

__all__ = [
    "VehicleParameters",
    "PARAMETER_NAMES",
    "PARAMETER_UNITS",
    "PARAMETER_SOURCES",
    "HYDRO_SOURCES",
    "PRESETS",
    "preset",
    "WATER_DENSITY",
    "GRAVITY",
    "HULL_RADIUS",
]

WATER_DENSITY = 1025.0
"""Sea water density (kg/m3), as in the published simulation."""
GRAVITY = 9.81
"""Gravitational acceleration (m/s2)."""
HULL_RADIUS = 0.2
"""Radius of ODIN's spherical hull (m), paper Table 1."""

_HULL_VOLUME = 4.0 / 3.0 * math.pi * HULL_RADIUS**3
_MASS = WATER_DENSITY * _HULL_VOLUME  # 34.35 kg: neutrally buoyant sphere


def _p(default: float, unit: str, source: str, *, positive: bool = False, nonnegative: bool = False):
    return dataclasses.field(
        default=default,
        metadata={"unit": unit, "source": source, "positive": positive, "nonnegative": nonnegative},
    )


@dataclass(frozen=True)
class VehicleParameters:
    """Coefficients of ODIN's equations of motion (paper eq. 1-12).

    The defaults are the ``paper`` preset.  Frames: body axes at the hull
    centre, inertial axes x, y, z with z along gravity.
    """

    mass: float = _p(_MASS, "kg", "rho * 4/3 pi R^3 with R = 0.2 m (paper Table 1: 34.35 kg)", positive=True)
    """Rigid-body mass m (kg)."""
    inertia_x: float = _p(5.0, "kg m2", "published simulation: I_b = diag(5, 5, 5)", positive=True)
    """Moment of inertia about the body x axis (kg m2)."""
    inertia_y: float = _p(5.0, "kg m2", "published simulation: I_b = diag(5, 5, 5)", positive=True)
    """Moment of inertia about the body y axis (kg m2)."""
    inertia_z: float = _p(5.0, "kg m2", "published simulation: I_b = diag(5, 5, 5)", positive=True)
    """Moment of inertia about the body z axis (kg m2)."""
    cg_x: float = _p(0.0, "m", "published simulation: r_g = 0")
    """Centre of gravity, body x coordinate (m)."""
    cg_y: float = _p(0.0, "m", "published simulation: r_g = 0")
    """Centre of gravity, body y coordinate (m)."""
    cg_z: float = _p(0.0, "m", "published simulation: r_g = 0")
    """Centre of gravity, body z coordinate (m); positive is below the hull centre."""
    cb_x: float = _p(0.0, "m", "sphere: buoyancy acts at the hull centre")
    """Centre of buoyancy, body x coordinate (m)."""
    cb_y: float = _p(0.0, "m", "sphere: buoyancy acts at the hull centre")
    """Centre of buoyancy, body y coordinate (m)."""
    cb_z: float = _p(0.0, "m", "sphere: buoyancy acts at the hull centre")
    """Centre of buoyancy, body z coordinate (m)."""
    gravity: float = _p(GRAVITY, "m/s2", "standard gravity, as in the published simulation", nonnegative=True)
    """Gravitational acceleration g (m/s2); weight W = m g."""
    buoyancy: float = _p(_MASS * GRAVITY, "N", "published simulation: W = B (neutral buoyancy)", nonnegative=True)
    """Buoyancy force B = rho g V (N)."""
    added_mass_x: float = _p(0.0, "kg", "published simulation: no added mass", nonnegative=True)
    """Added mass in surge (kg)."""
    added_mass_y: float = _p(0.0, "kg", "published simulation: no added mass", nonnegative=True)
    """Added mass in sway (kg)."""
    added_mass_z: float = _p(0.0, "kg", "published simulation: no added mass", nonnegative=True)
    """Added mass in heave (kg)."""
    added_inertia_x: float = _p(0.0, "kg m2", "published simulation: no added mass", nonnegative=True)
    """Added moment of inertia in roll (kg m2)."""
    added_inertia_y: float = _p(0.0, "kg m2", "published simulation: no added mass", nonnegative=True)
    """Added moment of inertia in pitch (kg m2)."""
    added_inertia_z: float = _p(0.0, "kg m2", "published simulation: no added mass", nonnegative=True)
    """Added moment of inertia in yaw (kg m2)."""
    damping_linear_x: float = _p(0.0, "N s/m", "published simulation: no damping", nonnegative=True)
    """Linear damping in surge (N s/m)."""
    damping_linear_y: float = _p(0.0, "N s/m", "published simulation: no damping", nonnegative=True)
    """Linear damping in sway (N s/m)."""
    damping_linear_z: float = _p(0.0, "N s/m", "published simulation: no damping", nonnegative=True)
    """Linear damping in heave (N s/m)."""
    damping_linear_roll: float = _p(0.0, "N m s/rad", "published simulation: no damping", nonnegative=True)
    """Linear damping in roll (N m s/rad)."""
    damping_linear_pitch: float = _p(0.0, "N m s/rad", "published simulation: no damping", nonnegative=True)
    """Linear damping in pitch (N m s/rad)."""
    damping_linear_yaw: float = _p(0.0, "N m s/rad", "published simulation: no damping", nonnegative=True)
    """Linear damping in yaw (N m s/rad)."""
    damping_quadratic_x: float = _p(0.0, "N s2/m2", "published simulation: no damping", nonnegative=True)
    """Quadratic damping in surge (N s2/m2)."""
    damping_quadratic_y: float = _p(0.0, "N s2/m2", "published simulation: no damping", nonnegative=True)
    """Quadratic damping in sway (N s2/m2)."""
    damping_quadratic_z: float = _p(0.0, "N s2/m2", "published simulation: no damping", nonnegative=True)
    """Quadratic damping in heave (N s2/m2)."""
    damping_quadratic_roll: float = _p(0.0, "N m s2/rad2", "published simulation: no damping", nonnegative=True)
    """Quadratic damping in roll (N m s2/rad2)."""
    damping_quadratic_pitch: float = _p(0.0, "N m s2/rad2", "published simulation: no damping", nonnegative=True)
    """Quadratic damping in pitch (N m s2/rad2)."""
    damping_quadratic_yaw: float = _p(0.0, "N m s2/rad2", "published simulation: no damping", nonnegative=True)
    """Quadratic damping in yaw (N m s2/rad2)."""
    thruster_radius_vertical: float = _p(0.252, "m", "paper Table 1: R_ver", positive=True)
    """Distance from the hull centre to each vertical thruster, R_ver (m)."""
    thruster_radius_horizontal: float = _p(0.356, "m", "paper Table 1: R_hor", positive=True)
    """Distance from the hull centre to each horizontal thruster, R_hor (m)."""
    thrust_max: float = _p(
        1000.0,
        "N",
        "published simulation never saturates (peak ~28 N); 1000 N never binds",
        positive=True,
    )
    """Magnitude limit of each of the 8 thruster forces (N); the plant saturates at it."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"{f.name}={value!r} must be a finite number")
            if f.metadata["positive"] and value <= 0:
                raise ValueError(f"{f.name}={value!r} must be > 0")
            if f.metadata["nonnegative"] and value < 0:
                raise ValueError(f"{f.name}={value!r} must be >= 0")

    def to_vector(self) -> np.ndarray:
        """Return the parameters as a vector in :data:`PARAMETER_NAMES` order."""
        return np.array([float(getattr(self, n)) for n in PARAMETER_NAMES])

    @classmethod
    def from_vector(cls, vector) -> "VehicleParameters":
        """Build parameters from a vector in :data:`PARAMETER_NAMES` order."""
        values = np.asarray(vector, dtype=float).ravel()
        if values.size != len(PARAMETER_NAMES):
            raise ValueError(f"vector has {values.size} entries, expected {len(PARAMETER_NAMES)}")
        return cls(**{n: float(v) for n, v in zip(PARAMETER_NAMES, values)})

    def replace(self, **changes: float) -> "VehicleParameters":
        """Return a copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        """Return ``{name: value}`` in :data:`PARAMETER_NAMES` order."""
        return {n: float(getattr(self, n)) for n in PARAMETER_NAMES}


PARAMETER_NAMES: tuple[str, ...] = tuple(f.name for f in fields(VehicleParameters))
"""Names of the parameter vector entries, in order."""
PARAMETER_UNITS: dict[str, str] = {f.name: f.metadata["unit"] for f in fields(VehicleParameters)}
"""Unit of each parameter."""
PARAMETER_SOURCES: dict[str, str] = {f.name: f.metadata["source"] for f in fields(VehicleParameters)}
"""One-line source of each parameter's ``paper`` value."""

_SPHERE_ADDED_MASS = 0.5 * WATER_DENSITY * _HULL_VOLUME  # 17.17 kg, potential flow
_SPHERE_DRAG = 0.5 * WATER_DENSITY * 0.47 * math.pi * HULL_RADIUS**2  # 30.3 N s2/m2, C_d = 0.47

HYDRO_SOURCES: dict[str, str] = {
    "added_mass_*": "sphere in potential flow: 0.5 rho V = 17.17 kg on each translational axis",
    "added_inertia_*": "sphere: rotation displaces no fluid, 0",
    "damping_quadratic_x/y/z": "sphere drag 0.5 rho C_d pi R^2 with C_d = 0.47: 30.3 N s2/m2",
    "damping_linear_x/y/z": "assumed skin friction at low speed: 2 N s/m",
    "damping_linear_roll/pitch/yaw": "assumed: 1 N m s/rad",
    "damping_quadratic_roll/pitch/yaw": "assumed: 0.5 N m s2/rad2",
    "cg_z": "assumed trim: centre of gravity 2 cm below the centre of buoyancy",
    "thrust_max": "assumed ODIN-class thruster limit: 30 N (the published 3D run peaks at 28 N)",
}
"""Source of each value the ``hydro`` preset changes."""

_TRANSLATION = ("x", "y", "z")
_ROTATION = ("roll", "pitch", "yaw")


def _on_axes(quantity: str, value: float, axes: tuple[str, ...]) -> dict[str, float]:
    """``{"<quantity>_<axis>": value}`` for every axis: one coefficient, the same on each axis."""
    return {f"{quantity}_{axis}": value for axis in axes}


PRESETS: dict[str, VehicleParameters] = {
    "paper": VehicleParameters(),
    "hydro": VehicleParameters(
        cg_z=0.02,
        **_on_axes("added_mass", _SPHERE_ADDED_MASS, _TRANSLATION),
        **_on_axes("damping_linear", 2.0, _TRANSLATION),
        **_on_axes("damping_linear", 1.0, _ROTATION),
        **_on_axes("damping_quadratic", _SPHERE_DRAG, _TRANSLATION),
        **_on_axes("damping_quadratic", 0.5, _ROTATION),
        thrust_max=30.0,
    ),
}
"""The named parameter sets: ``paper`` and ``hydro``."""


def preset(name: str) -> VehicleParameters:
    """Return the preset called ``name`` (``"paper"`` or ``"hydro"``)."""
    if name not in PRESETS:
        raise ValueError(f"vehicle preset {name!r} is unknown; choose one of {sorted(PRESETS)}")
    return PRESETS[name]
