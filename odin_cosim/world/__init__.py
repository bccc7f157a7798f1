"""The world as the vehicle meets it: navigation sensors and their estimate, the current's drift.

A layer above :mod:`odin_cosim.control` and :mod:`odin_cosim.fmu`, below
:mod:`odin_cosim.cosim`: the master builds a :class:`World` from the scenario
(:func:`build_world`) and calls it at every controller update.
"""

from odin_cosim.world.drift import CurrentDrift
from odin_cosim.world.sensors import Sensor, sensors_for
from odin_cosim.world.world import World, build_world, scenario_seed

__all__ = ["World", "build_world", "scenario_seed", "Sensor", "sensors_for", "CurrentDrift"]
