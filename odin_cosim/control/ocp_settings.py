"""Settings of the tracking OCP.

The fields the OCP shares with the scenario's ``[controller]`` table
(:data:`SHARED_FIELDS`) take their defaults from
:class:`~odin_cosim.scenario.controller_settings.ControllerSettings`, their one
home; :meth:`OCPSettings.from_controller` copies every shared field by name.
The settings of the OCP alone (rate weight, clearance margin, slots, slack
weights, ...) are defined here.  Free of CasADi.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from odin_cosim.model.parameters import HULL_RADIUS

from odin_cosim.scenario.controller_settings import ControllerSettings as _Controller

__all__ = ["OCPSettings", "SHARED_FIELDS", "obstacle_slots_for"]


@dataclass(frozen=True)
class OCPSettings:
    """Settings of the tracking OCP; defaults are the documented controller."""

    sample_time: float = _Controller.sample_time
    """Controller period Ts (s); one shooting interval."""
    horizon: int = _Controller.horizon
    """Prediction horizon N (intervals)."""
    control_horizon: int = _Controller.control_horizon
    """Control horizon: inputs after it are held at the last free one."""
    position_weight: float = _Controller.position_weight
    """Stage weight on each position error (1/m2)."""
    angle_weight: float = _Controller.angle_weight
    """Stage weight on each Euler angle error (1/rad2)."""
    input_weight: float = _Controller.input_weight
    """Weight on each thruster force deviation from hover (1/N2)."""
    rate_weight: float = 1e-2
    """Weight on the change of each thruster force between intervals (1/N2)."""
    thrust_limit: float = 30.0
    """Bound on each thruster force (N)."""
    d_safe: float = _Controller.d_safe
    """Required hull clearance to every obstacle surface (m)."""
    vehicle_radius: float = HULL_RADIUS
    """Radius (m) around the centre that the obstacle constraints keep ``d_safe`` (+ margin) from each obstacle."""
    clearance_margin: float = 0.06
    """Added to d_safe in the prediction, covering motion between samples (m)."""
    obstacle_constraints: bool = _Controller.obstacle_constraints
    """Whether the clearance constraints are part of the problem."""
    obstacle_slots: int = 8
    """Obstacles constrained at once (the nearest; a clearance row per slot and stage, unused slots far away).

    The controller sets it from the scenario's obstacle count
    (:func:`obstacle_slots_for`: the next power of two, 1, 2, 4 or 8): a slot
    that never holds an obstacle is a row that can never bind, yet every QP
    carries it (about a fifth of the solve time of paper-3d's three obstacles
    in eight slots).  Powers of two keep the compiled variants few (each is
    compiled once per machine); the fast solver leaves the rows of slots out
    of reach out of the QP anyway.
    """
    slack_l1: float = 1.0e3
    """Exact-penalty weight on the clearance slack (per m)."""
    slack_l2: float = 1.0e2
    """Quadratic weight on the clearance slack (per m2), keeps the Hessian regular."""
    obstacle_reach: float = field(default=1.5, compare=False)
    """Margin (m) of the obstacles whose clearance rows the fast solver's QPs carry at an update.

    A slot's rows go to HPIPM when the obstacle's hull clearance at the update
    is below the required clearance plus the warm start's largest predicted
    travel plus this margin; the others (obstacles the horizon cannot reach)
    can never bind.  Not part of the problem (``compare=False``).
    """
    rk4_substeps: int = 1
    """RK4 steps per shooting interval in the prediction model."""
    offset_free: bool = False
    """The prediction adds a parameter block ``tau_d`` (6), the estimated generalized body force disturbance."""
    terminal_weight: np.ndarray | None = field(default=None, compare=False)
    """12x12 terminal cost matrix (from dlqr); None: the stage weights."""

    @classmethod
    def from_controller(cls, controller, **overrides) -> "OCPSettings":
        """The OCP settings of a ``[controller]`` table: every field of both, by name, then ``overrides``."""
        values = {name: getattr(controller, name) for name in SHARED_FIELDS if hasattr(controller, name)}
        values.update(overrides)
        return cls(**values)


SHARED_FIELDS = (
    "sample_time",
    "horizon",
    "control_horizon",
    "position_weight",
    "angle_weight",
    "input_weight",
    "d_safe",
    "obstacle_constraints",
)
"""Fields that the scenario's ``[controller]`` table sets directly (same name, same default)."""


def obstacle_slots_for(n_obstacles: int, most: int = OCPSettings.obstacle_slots) -> int:
    """Obstacle slots of the OCP for a scenario with ``n_obstacles``: the next power of two, at most ``most``.

    A scenario without obstacles gets ``most`` (its clearance constraints are
    off, and the default problem is the one already compiled).

    >>> [obstacle_slots_for(n) for n in (0, 1, 2, 3, 5, 8, 10)]
    [8, 1, 2, 4, 8, 8, 8]
    """
    if isinstance(n_obstacles, bool) or not isinstance(n_obstacles, int) or n_obstacles < 0:
        raise ValueError(f"n_obstacles={n_obstacles!r} must be an integer >= 0")
    if isinstance(most, bool) or not isinstance(most, int) or most < 1:
        raise ValueError(f"most={most!r} must be an integer >= 1")
    if n_obstacles == 0:
        return most
    slots = 1
    while slots < n_obstacles:
        slots *= 2
    return min(slots, most)
