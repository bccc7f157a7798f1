"""The controller's settings (the ``[controller]`` table): plain data, and the one home of their defaults.

:class:`ControllerSettings` is what a controller is configured with; the
controllers of :mod:`odin_cosim.control` take one (they own their settings,
they do not read a scenario), and the tracking OCP's
:class:`~odin_cosim.control.ocp_settings.OCPSettings` takes the defaults of
the fields the two share from here.  The defaults of the APF
(:mod:`odin_cosim.control.apf`) live here too, because a ``None`` setting
means "the mode's default" and the scenario resolves it.

The thrust-limit rule ("the given ``thrust_limit``, else the prediction
model's ``thrust_max``") is :meth:`ControllerSettings.thrust_limit_for`; every
place that needs the limit in effect calls it.

Example
-------
>>> ControllerSettings().horizon
15
>>> ControllerSettings(k_rep=2.0).resolved_k_rep()
2.0
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from odin_cosim.scenario.user_controller import FMUControllerSpec, PythonControllerSpec

__all__ = [
    "ControllerSettings",
    "CONTROLLER_KEYS",
    "DEFAULT_FORCE_AT_REFERENCE",
    "DEFAULT_INFLUENCE",
    "DEFAULT_K_REP",
    "DEFAULT_SENSOR_RANGE",
    "PAPER_INFLUENCE",
    "PAPER_K_REP",
]

DEFAULT_INFLUENCE = 1.0
"""Default APF influence distance of our mode, as a hull clearance (m)."""
DEFAULT_SENSOR_RANGE = 5.0
"""Default APF sensor range (m, vehicle centre to obstacle centre)."""
DEFAULT_FORCE_AT_REFERENCE = 5.0
"""APF force (N) of the default gain at 0.2 m hull clearance (the default ``d_safe``) and 1.0 m influence."""
PAPER_K_REP = 1.0
"""APF gain of the published simulation."""
PAPER_INFLUENCE = 1.0
"""APF influence distance ``d`` of the published simulation, in rho units (m^2)."""

_REFERENCE_CLEARANCE = 0.2
_RHO, _D = 0.5 * _REFERENCE_CLEARANCE**2, 0.5 * DEFAULT_INFLUENCE**2
DEFAULT_K_REP = DEFAULT_FORCE_AT_REFERENCE / (_D * (_D - _RHO) * _REFERENCE_CLEARANCE / _RHO**3)
"""Default APF gain of our mode (J): 5 N at 0.2 m clearance with 1.0 m influence (= 1/1200 J).

``|F| = k d (d - rho) c / rho^3`` (:func:`odin_cosim.control.apf.force_magnitude`)
with ``c = 0.2``, ``rho = c^2 / 2``, ``d = influence^2 / 2`` is ``6000 k``.
"""


@dataclass(frozen=True)
class ControllerSettings:
    """Settings of the controller (the ``[controller]`` table); every field has a default."""

    mode: str = "nmpc"
    """``"nmpc"`` (ours) or ``"paper"`` (the published algorithm, flaws included); ``"python"`` or ``"fmu"``
    for a user's controller (set by the ``python`` / ``fmu`` key, never written as ``mode``)."""
    sample_time: float = 0.1
    """Controller period Ts (s); an integer multiple of the communication step."""
    horizon: int = 15
    """Prediction horizon (steps), >= control_horizon."""
    control_horizon: int = 10
    """Control horizon (steps), >= 1; inputs are held after it."""
    d_safe: float = 0.2
    """Safety distance (m), hull to obstacle surface, >= 0."""
    apf: bool = True
    """Whether the APF repulsive term is added."""
    obstacle_constraints: bool = True
    """Whether the NMPC has the (soft) obstacle constraints of eq. 15."""
    solver: str = "fast"
    """``"fast"`` (real-time SQP), ``"ipopt"`` (fully converged) or ``"rti"`` (the fast solver's real-time
    iteration: one QP per update, linearized before the state arrives; docs/real-time-iteration.md)."""
    model: str | None = None
    """Preset of the prediction model; None means the vehicle's preset (resolved on load)."""
    thrust_limit: float | None = None
    """Limit (N) of each thruster force the controller respects; None: the model's ``thrust_max``."""
    tau_limit: float | None = None
    """Paper mode: bound on each tau component (N, N m); None: unbounded."""
    k_rep: float | None = None
    """APF gain; None: the mode default (paper :data:`PAPER_K_REP`, nmpc :data:`DEFAULT_K_REP`)."""
    apf_influence: float | None = None
    """APF influence distance: paper mode d in rho units (default 1.0); nmpc mode a hull clearance (m, default 1.0)."""
    sensor_range: float = DEFAULT_SENSOR_RANGE
    """Obstacles whose centre is farther (m) are not seen by the APF."""
    position_weight: float = 5.0
    """Tracking weight of x, y, z."""
    angle_weight: float = 1.0
    """Tracking weight of phi, theta, psi."""
    input_weight: float = 1e-3
    """Weight of the inputs."""
    offset_free: bool | None = None
    """Offset-free NMPC: a constant generalized-force disturbance is estimated and predicted with; None:
    the mode's default (``nmpc``: true; ``paper``, the published algorithm, has none: true is refused)."""
    delay_s: float = 0.0
    """Time (s) from the measurement a command is computed from to the plant applying it, a whole number of
    communication steps, >= 0; 0: applied at once (every controller, ours or a user's)."""
    user: PythonControllerSpec | FMUControllerSpec | None = None
    """A user's controller (``python = ...`` or ``fmu = ...``, :mod:`odin_cosim.scenario.user_controller`);
    None: ours (``mode``).  With one, only ``sample_time`` of the other fields takes effect."""

    def replace(self, **changes) -> "ControllerSettings":
        """A copy with some fields changed, validated again."""
        return dataclasses.replace(self, **changes)

    def resolved_k_rep(self) -> float:
        """The APF gain in use: ``k_rep`` or the mode default."""
        if self.k_rep is not None:
            return self.k_rep
        return PAPER_K_REP if self.mode == "paper" else DEFAULT_K_REP

    def resolved_apf_influence(self) -> float:
        """The APF influence distance in use: ``apf_influence`` or the mode default."""
        if self.apf_influence is not None:
            return self.apf_influence
        return PAPER_INFLUENCE if self.mode == "paper" else DEFAULT_INFLUENCE

    def resolved_offset_free(self) -> bool:
        """Whether the controller predicts with an estimated disturbance: ``offset_free`` or the mode default."""
        if self.offset_free is not None:
            return bool(self.offset_free)
        return self.mode == "nmpc"

    def thrust_limit_for(self, model) -> float:
        """The thruster limit (N) in effect with the prediction model ``model``: ``thrust_limit``, else its ``thrust_max``.

        Parameters
        ----------
        model : odin_cosim.model.parameters.VehicleParameters
            The prediction model's parameters.
        """
        return float(self.thrust_limit if self.thrust_limit is not None else model.thrust_max)

    def keep_clear_radius_for(self, model) -> float:
        """The radius (m) around the vehicle centre that the controller keeps ``d_safe`` from every obstacle.

        ``nmpc``: the bounding sphere of the whole vehicle, the hull and its
        eight thruster pods (0.408 m with the paper's geometry,
        :attr:`odin_cosim.model.geometry.VehicleShape.bounding_radius` of the
        prediction model ``model``), so that the planned clearance holds for the
        pods at any attitude.  ``paper``: the hull sphere, as published.
        """
        from odin_cosim.model.geometry import VehicleShape
        from odin_cosim.model.parameters import HULL_RADIUS

        return HULL_RADIUS if self.mode == "paper" else VehicleShape.of(model).bounding_radius


CONTROLLER_KEYS = tuple(f.name for f in dataclasses.fields(ControllerSettings) if f.name != "user")
"""Keys of the ``[controller]`` table that configure our controllers, in order (a user's controller has
its own keys, :data:`odin_cosim.scenario.user_controller.USER_CONTROLLER_KEYS`)."""
