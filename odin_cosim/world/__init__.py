"""The world as the vehicle meets it: what the controller is told and what reaches the plant.

A layer above :mod:`odin_cosim.control` and :mod:`odin_cosim.fmu`, below
:mod:`odin_cosim.cosim`.  The master calls two objects built from the scenario
at every controller update:

* a :class:`World` (:func:`build_world`): the navigation sensors on the true
  state and the estimate the controller gets (``[navigation]``), the
  disturbance estimate of offset-free control, the current's drift
  (``[disturbance]``);
* a :class:`~odin_cosim.world.loop_hooks.WorldHooks`: the sonar of
  ``[perception]`` (:mod:`odin_cosim.world.perception`) and the path of a
  command to the plant, ``[[faults]]`` and ``[controller] delay_s``
  (:mod:`odin_cosim.world.actuators`).
"""

from odin_cosim.world.drift import CurrentDrift
from odin_cosim.world.sensors import Sensor, sensors_for
from odin_cosim.world.world import World, build_world, scenario_seed

__all__ = ["World", "build_world", "scenario_seed", "Sensor", "sensors_for", "CurrentDrift"]
