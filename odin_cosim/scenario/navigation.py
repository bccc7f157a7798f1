"""The ``[navigation]`` table: the sensors whose readings the controller's state estimate is made of.

Plain data, validated with messages that name the file, the field and the
problem.  A preset (``perfect | typical | poor``) gives every figure; any figure
given in the table overrides the preset's.  The sensors are sampled on the
plant's true state by :mod:`odin_cosim.world.sensors`; the estimator
(:mod:`odin_cosim.control.estimator`) turns their readings into the state the
controller gets.

Each sensor has a white noise (``*_sigma_*``, per axis), a constant bias
(``*_bias_*``: a standard deviation; each axis's bias is drawn once per run from
the noise seed, so the filter cannot know it) and, for the DVL and the position
fixes, a rate.  The AHRS, the gyro and the depth sensor are read at every
controller update.

Example
-------
>>> NAVIGATION_PRESETS["typical"].dvl_sigma_mps
0.026
>>> navigation_from_table({"preset": "poor", "fix_period_s": 2.0}, "f.toml").fix_period_s
2.0
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass

from odin_cosim.errors import ScenarioError

__all__ = [
    "NavigationSettings",
    "NAVIGATION_PRESETS",
    "NAVIGATION_KEYS",
    "NAVIGATION_FIGURES",
    "navigation_from_table",
    "check_navigation",
]


@dataclass(frozen=True)
class NavigationSettings:
    """What the vehicle's navigation sensors give (the ``[navigation]`` table, resolved on a preset)."""

    preset: str = "typical"
    """The preset the figures start from: ``"perfect"``, ``"typical"`` or ``"poor"``."""
    seed: int | None = None
    """Seed of the sensor noise and biases, >= 0; None: derived from the scenario's content (a SHA-256)."""
    dvl_sigma_mps: float = 0.026
    """DVL body velocity u, v, w: white noise per axis (m/s, 1 sigma)."""
    dvl_bias_mps: float = 0.002
    """DVL: constant bias per axis, drawn once per run (m/s, 1 sigma)."""
    dvl_rate_hz: float = 10.0
    """DVL ping rate (Hz); faster than the controller, it is read between the updates too (at the plant's steps)."""
    attitude_sigma_rad: float = 0.005
    """AHRS roll, pitch, yaw: white noise per angle (rad, 1 sigma)."""
    attitude_bias_rad: float = 0.002
    """AHRS: constant bias per angle, drawn once per run (rad, 1 sigma)."""
    gyro_sigma_rad_s: float = 0.00123
    """Gyro p, q, r: white noise per axis (rad/s, 1 sigma)."""
    gyro_bias_rad_s: float = 0.0001
    """Gyro: constant bias per axis, drawn once per run (rad/s, 1 sigma)."""
    depth_sigma_m: float = 0.02
    """Pressure depth z: white noise (m, 1 sigma)."""
    depth_bias_m: float = 0.01
    """Depth: constant bias, drawn once per run (m, 1 sigma)."""
    fix_sigma_m: float = 0.15
    """Position fixes x, y, z (acoustic, e.g. USBL/LBL): white noise per axis (m, 1 sigma)."""
    fix_period_s: float = 1.0
    """Time between position fixes (s), > 0; the first at t = 0."""
    dvl_reference: str = "water"
    """What the DVL's velocity is relative to: ``"water"`` (water track: the body velocity through the water,
    the model's ``u, v, w``) or ``"ground"`` (bottom track: over ground, ``nu + R^T current``; the filter then
    sees the current in every ping)."""
    estimate_current: bool | None = None
    """Whether the filter estimates the current's deviation from its mean (3 more states, its own belief of how
    much and how fast the water drifts: :class:`~odin_cosim.control.estimator.EstimatorSettings`).  None (the
    key left out): where the scenario declares a drifting current (``[disturbance]``); ``true``/``false``: always,
    never (in still water the extra states cost accuracy: see docs/world.md)."""

    def replace(self, **changes) -> "NavigationSettings":
        """A copy with some fields changed."""
        return dataclasses.replace(self, **changes)

    @property
    def exact(self) -> bool:
        """Every noise and bias is zero: the readings are the true state."""
        return all(getattr(self, name) == 0.0 for name in _NOISE_FIGURES)

    def to_table(self) -> dict:
        """The table as a scenario file writes it: every figure (the seed when given)."""
        out = {"preset": self.preset}
        if self.seed is not None:
            out["seed"] = self.seed
        out.update({name: getattr(self, name) for name in NAVIGATION_FIGURES})
        if self.dvl_reference != "water":  # the default is left out: the files (and default seeds) of before
            out["dvl_reference"] = self.dvl_reference
        if self.estimate_current is not None:
            out["estimate_current"] = self.estimate_current
        return out


_CHOICES = {"dvl_reference": ("water", "ground")}
"""The table's keys that are a choice, not a figure, and their values (the first: the default of every preset)."""
NAVIGATION_FIGURES = tuple(f.name for f in dataclasses.fields(NavigationSettings)
                           if f.name not in ("preset", "seed", "estimate_current") and f.name not in _CHOICES)
"""The figures of the table (each overrides its preset's)."""
NAVIGATION_KEYS = ("preset", "seed") + NAVIGATION_FIGURES + tuple(_CHOICES) + ("estimate_current",)
"""Every key of the ``[navigation]`` table."""
_NOISE_FIGURES = tuple(n for n in NAVIGATION_FIGURES if "_sigma_" in n or "_bias_" in n)
_RATES = ("dvl_rate_hz", "fix_period_s")

_PERFECT = {name: 0.0 for name in _NOISE_FIGURES}
NAVIGATION_PRESETS = {
    "perfect": NavigationSettings(preset="perfect", **_PERFECT),
    "typical": NavigationSettings(),
    # A low-cost AUV's suite: a small DVL near its range limit (5 cm/s, 1 cm/s bias, 5 Hz), a MEMS AHRS
    # (about 1 degree, 0.3 degree bias), a MEMS gyro (0.005 rad/s, 0.001 rad/s bias), a cheap pressure
    # sensor (5 cm, 5 cm bias) and USBL fixes of 0.5 m every 3 s (a few percent of slant range).
    "poor": NavigationSettings(
        preset="poor",
        dvl_sigma_mps=0.05, dvl_bias_mps=0.01, dvl_rate_hz=5.0,
        attitude_sigma_rad=0.0175, attitude_bias_rad=0.005,
        gyro_sigma_rad_s=0.005, gyro_bias_rad_s=0.001,
        depth_sigma_m=0.05, depth_bias_m=0.05,
        fix_sigma_m=0.5, fix_period_s=3.0,
    ),  # fmt: skip
}
"""The presets: ``perfect`` (no noise, no bias), ``typical`` (issue 27's figures), ``poor``."""


def _fmt(value) -> str:
    return repr(list(value)) if isinstance(value, tuple) else repr(value)


def _number(source: str, field: str, value, *, gt: float | None = None, ge: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(source, field, f"= {_fmt(value)} must be a number")
    if not math.isfinite(value):
        raise ScenarioError(source, field, f"= {_fmt(value)} must be a finite number")
    if gt is not None and not value > gt:
        raise ScenarioError(source, field, f"= {_fmt(value)} must be > {gt:g}")
    if ge is not None and not value >= ge:
        raise ScenarioError(source, field, f"= {_fmt(value)} must be >= {ge:g}")
    return float(value)


def check_navigation(settings: NavigationSettings, source: str, prefix: str = "navigation.") -> None:
    """Check every field of ``settings``; a problem raises :class:`ScenarioError` naming ``prefix + field``."""
    if settings.preset not in NAVIGATION_PRESETS:
        raise ScenarioError(source, f"{prefix}preset", f"= {_fmt(settings.preset)} must be one of "
                            f"{', '.join(map(repr, NAVIGATION_PRESETS))}")
    seed = settings.seed
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise ScenarioError(source, f"{prefix}seed", f"= {_fmt(seed)} must be an integer >= 0")
    for name in _NOISE_FIGURES:
        _number(source, f"{prefix}{name}", getattr(settings, name), ge=0)
    for name in _RATES:
        _number(source, f"{prefix}{name}", getattr(settings, name), gt=0)
    if settings.estimate_current is not None and not isinstance(settings.estimate_current, bool):
        raise ScenarioError(source, f"{prefix}estimate_current",
                            f"= {_fmt(settings.estimate_current)} must be true or false (or left out)")
    for name, choices in _CHOICES.items():
        value = getattr(settings, name)
        if not isinstance(value, str) or value not in choices:
            raise ScenarioError(source, f"{prefix}{name}", f"= {_fmt(value)} must be one of "
                                f"{', '.join(map(repr, choices))}")


def navigation_from_table(table, source: str, prefix: str = "navigation.") -> NavigationSettings:
    """The :class:`NavigationSettings` of a ``[navigation]`` table: its preset, then the figures it gives.

    Raises
    ------
    ScenarioError
        An unknown key, a preset that does not exist, a figure that is not a
        number >= 0 (a rate or a period: > 0), a seed that is not an integer >= 0.
    """
    if not isinstance(table, Mapping):
        raise ScenarioError(source, prefix.rstrip("."), f"= {_fmt(table)} must be a table")
    for key in table:
        if key not in NAVIGATION_KEYS:
            close = difflib.get_close_matches(str(key), NAVIGATION_KEYS, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ScenarioError(source, f"{prefix}{key}",
                                f"is not a known key{hint} (known keys: {', '.join(NAVIGATION_KEYS)})")
    preset = table.get("preset", NavigationSettings.preset)
    if not isinstance(preset, str) or preset not in NAVIGATION_PRESETS:
        raise ScenarioError(source, f"{prefix}preset", f"= {_fmt(preset)} must be one of "
                            f"{', '.join(map(repr, NAVIGATION_PRESETS))}")
    changes = {k: v for k, v in table.items() if k != "preset"}
    for name in NAVIGATION_FIGURES:
        if name in changes:
            changes[name] = _number(source, f"{prefix}{name}", changes[name])
    settings = dataclasses.replace(NAVIGATION_PRESETS[preset], **changes)
    check_navigation(settings, source, prefix)
    return settings
