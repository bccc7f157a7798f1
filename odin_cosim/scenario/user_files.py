"""The checks of a user's files that a scenario names: declared here, given by the layers that use the files.

A scenario may name three files of the user's: a controller module (``[controller] python``), a
controller FMU (``[controller] fmu``) and a plant FMU (``[plant] fmu``).  Whether such a file fits
is known only to the layer that uses it, which stands above this one: ``control/`` imports the
module (:func:`odin_cosim.control.user_module.resolve_python_controller`), ``fmu/`` reads the FMUs
(:func:`odin_cosim.fmu.controller_fmu.check_controller_spec`,
:func:`odin_cosim.fmu.user_plant.check_plant_spec`).  Each of those modules gives its check to
:func:`register` when it is imported, and the scenario loader calls it through :func:`checker`: a
file that does not fit is a :class:`~odin_cosim.errors.ScenarioError` naming the scenario file and
the key (exit code 2), before any work.

The entry points load scenarios through :mod:`odin_cosim.cosim.loading`, which imports the three:
:func:`odin_cosim.load_scenario`, every command, :func:`odin_cosim.cosim.master.run_scenario`, the
searches and the campaigns.  A loader that comes here first (``odin_cosim.scenario.load_scenario``
itself) finds the check by the name of the module that gives it (:data:`_GIVERS`, imported on first
need, as a plug-in is found by its entry point); a check that still is not registered then is
refused with a message that names the module: a user's file is never taken unchecked.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

from odin_cosim.errors import OdinCosimError

__all__ = ["PYTHON_CONTROLLER", "CONTROLLER_FMU", "PLANT_FMU", "CheckNotRegistered", "register", "checker"]

PYTHON_CONTROLLER = "python controller"
"""``resolve(module, factory, given, base_dir, source, prefix) -> PythonControllerSpec``: find, import, check."""
CONTROLLER_FMU = "controller FMU"
"""``check(spec: FMUControllerSpec, source, prefix) -> None``: its model description against its names."""
PLANT_FMU = "plant FMU"
"""``check(spec: PlantSpec, source, vehicle_parameters) -> None``: the FMU against its names and parameters."""

_GIVERS = {
    PYTHON_CONTROLLER: "odin_cosim.control.user_module",
    CONTROLLER_FMU: "odin_cosim.fmu.controller_fmu",
    PLANT_FMU: "odin_cosim.fmu.user_plant",
}
"""Each kind of check and the module that registers it."""

_CHECKS: dict[str, Callable] = {}
"""The registered checks, by kind."""


class CheckNotRegistered(OdinCosimError, RuntimeError):
    """A scenario names a user's file whose check no imported module has registered (a program error, not bad input)."""


def register(kind: str, check: Callable) -> None:
    """Give the check of one kind of user's file (the same check again changes nothing).

    Raises
    ------
    ValueError
        ``kind`` is not one of :data:`PYTHON_CONTROLLER`, :data:`CONTROLLER_FMU`, :data:`PLANT_FMU`.
    """
    if kind not in _GIVERS:
        raise ValueError(f"kind={kind!r} is not a kind of user's file; choose one of {list(_GIVERS)}")
    _CHECKS[kind] = check


def checker(kind: str) -> Callable:
    """The registered check of ``kind``, importing the module that gives it if no one has yet.

    Raises
    ------
    CheckNotRegistered
        When that module, once imported, registered none: the message names it.
    """
    if kind not in _CHECKS and kind in _GIVERS:
        importlib.import_module(_GIVERS[kind])
    try:
        return _CHECKS[kind]
    except KeyError:
        raise CheckNotRegistered(
            f"a scenario names a user's {kind}, whose check {_GIVERS[kind]} gives: load scenarios with "
            "odin_cosim.load_scenario (or import odin_cosim.cosim.loading first)") from None
