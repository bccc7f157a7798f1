"""The ODIN vehicle model: parameters, symbolic dynamics, thruster allocation."""

from odin_cosim.model.allocation import Allocator, allocation_matrix, bounded_allocation, minimum_norm_allocation
from odin_cosim.model.dynamics import (
    CURRENT_NAMES,
    N_CURRENT,
    N_PARAMS,
    N_STATES,
    N_THRUSTERS,
    STATE_NAMES,
    THRUSTER_NAMES,
    ode_function,
    ode_tau_function,
    rk4_function,
)
from odin_cosim.model.parameters import PARAMETER_NAMES, PARAMETER_UNITS, PRESETS, VehicleParameters, preset

__all__ = [
    "Allocator",
    "allocation_matrix",
    "bounded_allocation",
    "minimum_norm_allocation",
    "CURRENT_NAMES",
    "N_CURRENT",
    "N_PARAMS",
    "N_STATES",
    "N_THRUSTERS",
    "STATE_NAMES",
    "THRUSTER_NAMES",
    "ode_function",
    "ode_tau_function",
    "rk4_function",
    "PARAMETER_NAMES",
    "PARAMETER_UNITS",
    "PRESETS",
    "VehicleParameters",
    "preset",
]
