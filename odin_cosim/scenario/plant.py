"""The ``[plant]`` table of a scenario: a user's own plant FMU and its variable names, as plain data.

A scenario runs the ODIN FMU unless it has a ``[plant]`` table::

    [plant]
    fmu = "my_vehicle.fmu"      # a Co-Simulation FMU (FMI 2.0); relative to the scenario file
    # only where its names differ from ours (thrust_1..8, current_x/y/z, x y z phi theta psi u v w p q r):
    thrust = ["T1", "T2", "T3", "T4", "T5", "T6", "T7", "T8"]
    current = ["vc_n", "vc_e", "vc_d"]
    state = ["n", "e", "d", "roll", "pitch", "yaw", "u", "v", "w", "p", "q", "r"]

This module reads the table into a :class:`PlantSpec`; checking the FMU
against it and opening it are the FMU layer's
(:mod:`odin_cosim.fmu.user_plant`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from odin_cosim.errors import ScenarioError, did_you_mean
from odin_cosim.model.dynamics import CURRENT_NAMES, STATE_NAMES, THRUSTER_NAMES

__all__ = ["PLANT_KEYS", "PlantSpec", "plant_spec_from_table"]

PLANT_KEYS = ("fmu", "thrust", "current", "state")
"""Keys of the ``[plant]`` table."""

_DEFAULTS = {"thrust": THRUSTER_NAMES, "current": CURRENT_NAMES, "state": STATE_NAMES}


@dataclass(frozen=True)
class PlantSpec:
    """A user's plant FMU and its variable names (our order)."""

    fmu: Path
    """The FMU file (absolute)."""
    thrust: tuple[str, ...] = THRUSTER_NAMES
    """The FMU's names of the thrust inputs ``thrust_1 .. thrust_8`` (N)."""
    current: tuple[str, ...] = CURRENT_NAMES
    """The FMU's names of the current inputs ``current_x, current_y, current_z`` (m/s, inertial)."""
    state: tuple[str, ...] = STATE_NAMES
    """The FMU's names of the state outputs ``x, y, z, phi, theta, psi, u, v, w, p, q, r``."""

    def to_table(self) -> dict:
        """The ``[plant]`` table (the FMU path absolute, the names only where they differ)."""
        table: dict = {"fmu": str(self.fmu)}
        for key, default in _DEFAULTS.items():
            if getattr(self, key) != default:
                table[key] = list(getattr(self, key))
        return table


def _base_dir(source: str) -> Path:
    path = Path(source)
    return path.resolve().parent if path.is_file() else Path.cwd()


def plant_spec_from_table(table, source: str) -> PlantSpec:
    """Read a ``[plant]`` table (the FMU itself is not opened here).

    Parameters
    ----------
    table : Mapping
        The table as parsed from TOML.
    source : str
        The scenario file (a relative ``fmu`` is taken from its folder) or a label.

    Raises
    ------
    ScenarioError
        A bad table (naming the key and the problem).
    """
    if not isinstance(table, dict):
        raise ScenarioError(source, "plant", f"= {table!r} must be a table ([plant])")
    unknown = sorted(set(table) - set(PLANT_KEYS))
    if unknown:
        raise ScenarioError(source, f"plant.{unknown[0]}", f"is not a key of [plant]{did_you_mean(unknown[0], PLANT_KEYS)} (known: {', '.join(PLANT_KEYS)})")
    if "fmu" not in table:
        raise ScenarioError(source, "plant.fmu", "is missing (required: the path of a Co-Simulation .fmu)")
    fmu = table["fmu"]
    if not isinstance(fmu, str) or not fmu.endswith(".fmu"):
        raise ScenarioError(source, "plant.fmu", f"= {fmu!r} must be the path of an .fmu file")
    path = Path(fmu) if Path(fmu).is_absolute() else _base_dir(source) / fmu
    names = {}
    for key, default in _DEFAULTS.items():
        value = table.get(key, list(default))
        if not (isinstance(value, list) and len(value) == len(default) and all(isinstance(v, str) and v for v in value)):
            raise ScenarioError(source, f"plant.{key}", f"= {value!r} must be {len(default)} variable names "
                                f"(for {', '.join(default)})")
        names[key] = tuple(value)
    return PlantSpec(path.resolve(), **names)
