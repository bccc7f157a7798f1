"""The scenario: what one closed-loop run is, as plain data (the ground floor above the model).

A :class:`Scenario` holds the path, the obstacles, the current, the start, the
requirements the run is judged against, and the controller and plant
specifications; :func:`load_scenario` reads one from a built-in name, a
``.toml`` file or a table.  Nothing here runs anything: the controller, the
plant and the master take from a scenario what they need.

Modules: :mod:`~odin_cosim.scenario.definition` (the dataclasses and loading),
:mod:`~odin_cosim.scenario.controller_settings` (the ``[controller]`` table,
the one home of the controller's defaults and of the thrust-limit rule),
:mod:`~odin_cosim.scenario.plant` (the ``[plant]`` table),
:mod:`~odin_cosim.scenario.user_controller` (a user's controller in the ``[controller]`` table),
:mod:`~odin_cosim.scenario.schema` (validation helpers, messages naming file,
field and problem), :mod:`~odin_cosim.scenario.requirements` (the requirements
table), :mod:`~odin_cosim.scenario.navigation` and :mod:`~odin_cosim.scenario.disturbance`
(the ``[navigation]`` and ``[disturbance]`` tables, docs/world.md), ``builtin/`` (the built-in scenario files).
"""

from odin_cosim.scenario.definition import (
    ControllerSettings,
    Obstacle,
    PathSpec,
    Scenario,
    StartState,
    apply_controller_overrides,
    builtin_names,
    builtin_path,
    load_scenario,
    scenario_from_dict,
    with_mode,
)
from odin_cosim.scenario.disturbance import DisturbanceSettings
from odin_cosim.scenario.navigation import NAVIGATION_PRESETS, NavigationSettings
from odin_cosim.scenario.plant import PlantSpec
from odin_cosim.scenario.user_controller import FMUControllerSpec, PythonControllerSpec
from odin_cosim.scenario.requirements import Requirements, RequirementsError

__all__ = [
    "ControllerSettings",
    "DisturbanceSettings",
    "NavigationSettings",
    "NAVIGATION_PRESETS",
    "Obstacle",
    "PathSpec",
    "PlantSpec",
    "PythonControllerSpec",
    "FMUControllerSpec",
    "Scenario",
    "StartState",
    "Requirements",
    "RequirementsError",
    "apply_controller_overrides",
    "builtin_names",
    "builtin_path",
    "load_scenario",
    "scenario_from_dict",
    "with_mode",
]
