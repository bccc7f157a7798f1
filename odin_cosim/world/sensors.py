"""The navigation sensors: each samples the plant's true state at its own rate, with seeded noise and bias.

A :class:`Sensor` reads some of the 12 states (the DVL ``u, v, w``, the AHRS
``phi, theta, psi``, the gyro ``p, q, r``, the depth ``z``, the position fixes
``x, y, z``), adds a constant bias (drawn once per run) and white noise, and is
due every ``period_s`` from t = 0.  The world offers it the true state at every
controller update and, where it is faster than the controller, at the plant's
steps between the updates (:meth:`odin_cosim.world.World.plant_steps`).

Each sensor draws from its own stream: ``SeedSequence(seed, spawn_key=(k,))``
with ``k`` the sensor's fixed index in :data:`SENSOR_INDEX`, so that adding or
changing a sensor never changes another's numbers, on any worker count.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from odin_cosim.control.apf import rotation_body_to_inertial

__all__ = ["Sensor", "SENSOR_INDEX", "sensors_for", "Reading", "ground_offset"]

SENSOR_INDEX = {"dvl": 0, "ahrs": 1, "gyro": 2, "depth": 3, "fix": 4}
"""The fixed stream index of each sensor (never reorder: it would change every run's noise)."""
_DUE_TOLERANCE = 1e-9
"""Relative slack of "a sample time has come" (s per s of period)."""


@dataclass(frozen=True)
class Reading:
    """One sensor's reading: the states it measures, their values and the filter's noise figure."""

    indices: tuple[int, ...]
    """Which of the 12 states (0-based)."""
    values: np.ndarray
    """The measured values (true + bias + noise)."""
    sigma: float
    """The white noise's standard deviation (what the estimator weighs the reading with)."""
    ground: bool = False
    """A DVL reading over ground (bottom track): ``nu + R^T current``, not the states ``indices`` themselves."""


@dataclass
class Sensor:
    """A sensor on some states of the true state."""

    name: str
    """``"dvl"``, ``"ahrs"``, ``"gyro"``, ``"depth"`` or ``"fix"``."""
    indices: tuple[int, ...]
    """The states it reads."""
    sigma: float
    """White noise per axis (1 sigma)."""
    bias_sigma: float
    """Standard deviation of the constant bias per axis, drawn once."""
    period_s: float | None
    """Time between readings (s); None: one reading per controller update."""
    seed: int
    """The run's noise seed."""
    wrap: bool = False
    """Angles: the reading is wrapped to (-pi, pi]."""
    ground: bool = False
    """The DVL in bottom track: it reads the velocity over ground, ``nu + R(eta)^T current`` (body frame)."""
    bias: np.ndarray = field(init=False)
    """The drawn bias (per axis)."""
    _rng: np.random.Generator = field(init=False, repr=False)
    _next: int = field(default=0, init=False, repr=False)

    def __post_init__(self) -> None:
        stream = np.random.SeedSequence(self.seed, spawn_key=(SENSOR_INDEX[self.name],))
        self._rng = np.random.default_rng(stream)
        n = len(self.indices)
        self.bias = self.bias_sigma * self._rng.standard_normal(n) if self.bias_sigma > 0 else np.zeros(n)

    def due(self, t: float) -> bool:
        """A reading is due at ``t`` (its next sample time has come)."""
        if self.period_s is None:
            return True
        return t >= self._next * self.period_s * (1.0 - _DUE_TOLERANCE) - _DUE_TOLERANCE

    def read(self, t: float, x_true: np.ndarray, current=None) -> Reading:
        """The reading of the true state ``x_true`` at ``t`` (advances its schedule and its stream); ``current``
        (m/s, inertial): the water's velocity then, which a bottom-tracking DVL adds (None: still water)."""
        if self.period_s is not None:
            self._next = int(np.floor(t / self.period_s * (1.0 + _DUE_TOLERANCE) + _DUE_TOLERANCE)) + 1
        idx = self.indices
        values = np.asarray(x_true, dtype=float)[list(idx)] + self.bias
        if self.ground and current is not None:
            values = values + ground_offset(x_true, current)
        if self.sigma > 0:
            values = values + self.sigma * self._rng.standard_normal(len(idx))
        if self.wrap:
            values = (values + np.pi) % (2.0 * np.pi) - np.pi
        return Reading(idx, values, self.sigma, self.ground)


def ground_offset(x, current) -> np.ndarray:
    """``R(eta)^T current``: what the water's motion adds to the body velocity over ground (body frame, m/s)."""
    x = np.asarray(x, dtype=float)
    rotation = rotation_body_to_inertial(float(x[3]), float(x[4]), float(x[5]))  # R1 in floats: rotation_linear's
    return rotation.T @ np.asarray(current, dtype=float)


def sensors_for(navigation, seed: int) -> list[Sensor]:
    """The five sensors of a :class:`~odin_cosim.scenario.navigation.NavigationSettings`, seeded with ``seed``."""
    nav = navigation
    return [
        Sensor("dvl", (6, 7, 8), nav.dvl_sigma_mps, nav.dvl_bias_mps, 1.0 / nav.dvl_rate_hz, seed,
               ground=nav.dvl_reference == "ground"),
        Sensor("ahrs", (3, 4, 5), nav.attitude_sigma_rad, nav.attitude_bias_rad, None, seed, wrap=True),
        Sensor("gyro", (9, 10, 11), nav.gyro_sigma_rad_s, nav.gyro_bias_rad_s, None, seed),
        Sensor("depth", (2,), nav.depth_sigma_m, nav.depth_bias_m, None, seed),
        Sensor("fix", (0, 1, 2), nav.fix_sigma_m, 0.0, nav.fix_period_s, seed),
    ]
