"""Loading a scenario with every check of a user's files in place: what the entry points call.

The scenario layer checks a user's controller module, controller FMU and plant FMU through the
checks that the layers using them register (:mod:`odin_cosim.scenario.user_files`).  This module
imports those layers' modules, so that their checks are registered, and hands on the loaders:
:func:`odin_cosim.load_scenario`, the commands, the master, the searches and the campaigns load
through it.  Nothing of CasADi is imported here.
"""

from __future__ import annotations

from odin_cosim.control.user_module import resolve_python_controller
from odin_cosim.fmu.controller_fmu import check_controller_spec
from odin_cosim.fmu.user_plant import check_plant_spec
from odin_cosim.scenario.definition import load_scenario, resolve_controller_table, scenario_from_dict

__all__ = ["USER_FILE_CHECKS", "load_scenario", "scenario_from_dict", "resolve_controller_table"]

USER_FILE_CHECKS = (resolve_python_controller, check_controller_spec, check_plant_spec)
"""The checks of a user's files that the imports above register with the scenario layer."""
