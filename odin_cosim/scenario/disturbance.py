"""The ``[disturbance]`` table: the current drifts around the ``[current]`` mean.

Each inertial component of the current gets a first-order Gauss-Markov
deviation ``d' = -d / T + w`` with stationary standard deviation
``current_sigma_mps`` and time constant ``current_time_constant_s``
(:mod:`odin_cosim.world.drift` draws it, seeded).  The plant meets mean +
deviation, updated at every controller period; the controller's prediction
keeps the mean (it does not know the drift).

Example
-------
>>> disturbance_from_table({"current_sigma_mps": 0.05}, "f.toml").current_time_constant_s
20.0
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

from odin_cosim.errors import ScenarioError
from odin_cosim.scenario.navigation import _fmt, _number

__all__ = ["DisturbanceSettings", "DISTURBANCE_KEYS", "disturbance_from_table"]


@dataclass(frozen=True)
class DisturbanceSettings:
    """How the current drifts (the ``[disturbance]`` table)."""

    current_sigma_mps: float = 0.05
    """Stationary standard deviation of each current component's deviation (m/s), >= 0."""
    current_time_constant_s: float = 20.0
    """Correlation time of the deviation (s), > 0."""
    seed: int | None = None
    """Seed of the drift, >= 0; None: derived from the scenario's content (as the navigation noise's)."""

    def to_table(self) -> dict:
        """The table as a scenario file writes it."""
        out = {"current_sigma_mps": self.current_sigma_mps, "current_time_constant_s": self.current_time_constant_s}
        if self.seed is not None:
            out["seed"] = self.seed
        return out


DISTURBANCE_KEYS = tuple(f.name for f in dataclasses.fields(DisturbanceSettings))
"""Every key of the ``[disturbance]`` table."""


def disturbance_from_table(table, source: str, prefix: str = "disturbance.") -> DisturbanceSettings:
    """The :class:`DisturbanceSettings` of a ``[disturbance]`` table (every key optional).

    Raises
    ------
    ScenarioError
        An unknown key, a sigma < 0, a time constant <= 0, a seed that is not an integer >= 0.
    """
    if not isinstance(table, Mapping):
        raise ScenarioError(source, prefix.rstrip("."), f"= {_fmt(table)} must be a table")
    for key in table:
        if key not in DISTURBANCE_KEYS:
            raise ScenarioError(source, f"{prefix}{key}",
                                f"is not a known key (known keys: {', '.join(DISTURBANCE_KEYS)})")
    values = {}
    if "current_sigma_mps" in table:
        values["current_sigma_mps"] = _number(source, f"{prefix}current_sigma_mps", table["current_sigma_mps"], ge=0)
    if "current_time_constant_s" in table:
        values["current_time_constant_s"] = _number(source, f"{prefix}current_time_constant_s",
                                                    table["current_time_constant_s"], gt=0)
    if "seed" in table:
        seed = table["seed"]
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ScenarioError(source, f"{prefix}seed", f"= {_fmt(seed)} must be an integer >= 0")
        values["seed"] = seed
    return DisturbanceSettings(**values)
