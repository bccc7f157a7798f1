"""The world as the vehicle meets it: what the controller perceives and what reaches the plant.

:mod:`odin_cosim.world.perception` (the sonar of ``[perception]``) and
:mod:`odin_cosim.world.actuators` (``[[faults]]`` and ``[controller] delay_s``) sit between
the plant and the controller in the master's loop; the scenario layer holds their tables.
"""

__all__: list[str] = []
