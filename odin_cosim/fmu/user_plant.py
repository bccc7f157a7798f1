"""A user's own plant FMU (a scenario's ``[plant]`` table): checking it against its names, and opening it.

The table itself is plain scenario data
(:class:`~odin_cosim.scenario.plant.PlantSpec`, read by
:func:`~odin_cosim.scenario.plant.plant_spec_from_table`).  Here the FMU is
checked when the scenario is loaded (:func:`check_plant_spec`, by
:func:`~odin_cosim.fmu.interface.check_plant_fmu`): a missing or mistyped
variable is a :class:`~odin_cosim.errors.ScenarioError` naming the scenario
file, the FMU and the variable (exit code 2).  ``[vehicle_parameters]`` are set
on the user FMU by name (each must be one of its parameters); the ``vehicle``
preset does not apply to it (it still picks the prediction model's default).
"""

from __future__ import annotations

from odin_cosim.errors import InputError, ScenarioError
from odin_cosim.fmu.interface import PlantInterface, check_plant_fmu
from odin_cosim.scenario import user_files
from odin_cosim.scenario.plant import PLANT_KEYS, PlantSpec

__all__ = ["PLANT_KEYS", "PlantSpec", "plant_interface", "check_plant_spec", "open_plant"]


def plant_interface(spec: PlantSpec, parameters=()) -> PlantInterface:
    """The :class:`PlantInterface` of ``spec`` with ``parameters`` (name, value) set by name."""
    return PlantInterface(spec.thrust, spec.current, spec.state, tuple(parameters))


def check_plant_spec(spec: PlantSpec, source: str, vehicle_parameters=()) -> None:
    """Check that the FMU of ``spec`` fits its names and takes ``vehicle_parameters``.

    Parameters
    ----------
    spec : PlantSpec
        The ``[plant]`` table as read.
    source : str
        The scenario file or a label, for messages.
    vehicle_parameters : iterable of (str, float)
        The scenario's ``[vehicle_parameters]``: each must be a parameter of the FMU.

    Raises
    ------
    ScenarioError
        An FMU that does not fit the table (naming the FMU and the variable).
    """
    try:
        check_plant_fmu(spec.fmu, plant_interface(spec, vehicle_parameters))
    except InputError as exc:
        raise ScenarioError(source, "plant", str(exc).removeprefix("plant ")) from None


def open_plant(spec: PlantSpec, vehicle_parameters=(), **kwargs):
    """The user's plant FMU of ``spec``, ``vehicle_parameters`` (name, value) set on it by name.

    ``kwargs`` go to :class:`~odin_cosim.fmu.plant.Plant` (e.g. ``initial_state``).
    """
    from odin_cosim.fmu.plant import Plant

    return Plant(spec.fmu, interface=plant_interface(spec, vehicle_parameters), **kwargs)


user_files.register(user_files.PLANT_FMU, check_plant_spec)
