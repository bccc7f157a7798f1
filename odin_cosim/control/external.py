"""A user's controller in the master: a Python object (:class:`PythonController`) or an FMU (:class:`FMUController`).

Both give the master a :class:`~odin_cosim.control.controller.ControlDecision`
at every controller update, like ours, so the master, the properties, verify
and campaigns take them as they are.  :func:`~odin_cosim.control.controller.make_controller`
picks them from ``[controller] python = ...`` / ``fmu = ...``.

The Python interface: ``factory(scenario)`` (called once per run with the
resolved :class:`~odin_cosim.scenario.definition.Scenario`) returns an object
with

* ``update(t, state) -> thrusts``: ``t`` the time (s), ``state`` the 12 states
  ``x y z phi theta psi u v w p q r`` (m, rad, m/s, rad/s; a fresh numpy array
  of floats); it returns the 8 thruster forces ``thrust_1 .. thrust_8`` (N),
  anything ``numpy.asarray`` makes a (8,) float array of;
* optionally ``reset()``, called once before the first update of each run.

A fault of the user's controller ends the run like a fault of ours (the
master keeps the trajectory up to it and records ``error.kind =
"controller_error"`` with the message; ``odin-cosim run`` exits 1): the
factory or an update raising, an update returning something other than 8
finite numbers, an FMU call returning Error.  Each is a
:class:`~odin_cosim.errors.ControllerError` naming the controller, the time,
what happened and (Python) where in the user's file.

The reference the run records for a user's controller (the trajectory's
``ref_*`` columns, tracking RMSE and the tracking property, the reference's end
time) is the path itself at its speed (:func:`user_reference`), since the
user's controller avoids obstacles its own way or not at all; odin-cosim's own
exported FMU is judged against the reference our controller tracks.
"""

from __future__ import annotations

import time

import numpy as np

from odin_cosim.control.decision import ControlDecision
from odin_cosim.control.reference import ReferencePath
from odin_cosim.control.user_module import load_factory, user_frame
from odin_cosim.errors import ControllerError, FMUError, InputError, with_article
from odin_cosim.model.allocation import known_fault_bounds
from odin_cosim.model.dynamics import N_THRUSTERS

__all__ = ["PythonController", "FMUController", "user_reference", "checked_thrust", "FMU_STATUS_OK"]

FMU_STATUS_OK = "ok"
"""The update status of a Python controller's update, and of an FMU's solved one (or of one without
``solver_status``); an FMU's other statuses (:func:`odin_cosim.fmu.controller_fmu.status_namer`) count as
failed solves."""


def _reference_pose(reference: ReferencePath, t: float) -> np.ndarray:
    """``reference.pose_at(t)`` (6,), the same floats in a third of the time: the one-pose horizon, the path
    taken by the controller's hot path (an update records its reference pose)."""
    return reference.horizon(t, 1.0, 1)[0]


def user_reference(scenario) -> ReferencePath:
    """The reference a user's controller is judged against (the run's ``ref_*`` columns).

    The path through the waypoints at its speed, without our detour around the
    obstacles: the task the scenario sets, whatever way the controller avoids
    them (our detour's time law would count a controller that avoids an
    obstacle its own, shorter, way as lagging behind).  odin-cosim's own
    exported controller FMU tracks our reference, so it is judged against it
    (:meth:`~odin_cosim.control.reference.ReferencePath.from_scenario`), as
    the same controller is in Python.
    """
    spec = scenario.controller.user
    if spec is not None and spec.kind == "fmu":
        from odin_cosim.fmu.controller_fmu import exported_by_odin_cosim

        if exported_by_odin_cosim(spec):
            return ReferencePath.from_scenario(scenario)
    return ReferencePath(scenario.path.waypoints, scenario.path.speed)


def checked_thrust(value, who: str, t: float) -> np.ndarray:
    """``value`` as the 8 thrusts (N); a ControllerError saying what is wrong otherwise."""
    if value is None:
        raise ControllerError(f"{who}: update(t={t:.2f} s) returned None, not the {N_THRUSTERS} thrusts (N)")
    try:
        thrust = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ControllerError(f"{who}: update(t={t:.2f} s) returned {type(value).__name__} {value!r:.80}, not "
                              f"{N_THRUSTERS} numbers ({exc})") from None
    if thrust.shape != (N_THRUSTERS,):
        raise ControllerError(f"{who}: update(t={t:.2f} s) returned shape {thrust.shape}, not the {N_THRUSTERS} "
                              f"thrusts thrust_1..thrust_{N_THRUSTERS} (N), shape ({N_THRUSTERS},)")
    bad = np.flatnonzero(~np.isfinite(thrust))
    if bad.size:
        i = int(bad[0])
        raise ControllerError(f"{who}: update(t={t:.2f} s) returned a non-finite thrust: thrust_{i + 1} = "
                              f"{thrust[i]} ({np.array2string(thrust, precision=4, max_line_width=10_000)}); not applied")
    return thrust


class PythonController:
    """A user's controller in Python (``[controller] python = "module:factory"``).

    Parameters
    ----------
    scenario : Scenario
        Its ``controller.user`` is the :class:`~odin_cosim.scenario.user_controller.PythonControllerSpec`;
        the whole scenario is handed to the factory.

    Raises
    ------
    ControllerError
        The module cannot be imported, the factory raises or returns an
        object without ``update``, or ``reset()`` raises.
    """

    def __init__(self, scenario) -> None:
        spec = self.spec = scenario.controller.user
        self.who = f"python controller {spec.name!r}"
        self.sample_time = float(scenario.controller.sample_time)
        self.reference = user_reference(scenario)
        try:
            factory = load_factory(spec)
        except InputError as exc:
            raise ControllerError(f"{self.who}: {exc}") from None
        try:
            self.controller = factory(scenario)
        except Exception as exc:  # noqa: BLE001 - the user's factory may raise anything: a recorded fault
            raise ControllerError(f"{self.who}: {spec.factory}(scenario) raised {type(exc).__name__}: {exc}"
                                  f"{user_frame(exc, spec.file)}") from None
        update = getattr(self.controller, "update", None)
        if not callable(update):
            raise ControllerError(f"{self.who}: {spec.factory}(scenario) returned "
                                  f"{with_article(type(self.controller).__name__)} "
                                  "without an update(t, state) method")
        self._update = update
        reset = getattr(self.controller, "reset", None)
        if callable(reset):
            try:
                reset()
            except Exception as exc:  # noqa: BLE001 - a recorded fault
                raise ControllerError(f"{self.who}: reset() raised {type(exc).__name__}: {exc}"
                                      f"{user_frame(exc, spec.file)}") from None

    def observe_obstacles(self, obstacles, t: float = 0.0) -> None:
        """The user's ``observe_obstacles(obstacles)``, if it has one: the obstacles the sonar has seen so far."""
        self._tell("observe_obstacles", obstacles, t)

    def observe_thrusters(self, faults, t: float = 0.0) -> None:
        """The user's ``observe_thrusters(faults)``, if it has one: the thruster faults the controller is told of."""
        self._tell("observe_thrusters", faults, t)

    def _tell(self, name: str, what, t: float) -> None:
        method = getattr(self.controller, name, None)
        if not callable(method):
            return
        try:
            method(what)
        except Exception as exc:  # noqa: BLE001 - the user's method may raise anything: a recorded fault
            raise ControllerError(f"{self.who}: {name}(...) at t={t:.2f} s raised {type(exc).__name__}: {exc}"
                                  f"{user_frame(exc, self.spec.file)}") from None

    def update(self, t: float, x: np.ndarray) -> ControlDecision:
        """The user's ``update(t, state)``, its thrust checked; the decision with the path's pose at ``t``."""
        state = np.array(x, dtype=float)
        tick = time.perf_counter()
        try:
            out = self._update(float(t), state)
        except Exception as exc:  # noqa: BLE001 - the user's update may raise anything: a recorded fault
            raise ControllerError(f"{self.who}: update(t={t:.2f} s) raised {type(exc).__name__}: {exc}"
                                  f"{user_frame(exc, self.spec.file)}") from None
        solve_ms = (time.perf_counter() - tick) * 1e3
        thrust = checked_thrust(out, self.who, t)
        return ControlDecision(thrust, _reference_pose(self.reference, t), FMU_STATUS_OK, "python", solve_ms)


class FMUController:
    """A user's Co-Simulation controller FMU (``[controller] fmu = "file.fmu"``), stepped at the sample time.

    At each update: the state (and the current) are set at ``t``,
    ``doStep(t, sample_time)`` is called, and the thrusts are read (with
    ``solver_status`` and ``solve_time`` where the FMU has them; without
    ``solve_time`` the decision's time is the wall time of the three calls).

    Parameters
    ----------
    scenario : Scenario
        Its ``controller.user`` is the :class:`~odin_cosim.scenario.user_controller.FMUControllerSpec`;
        the FMU's inputs get its start state and current in initialization mode.

    Raises
    ------
    ControllerError
        The FMU cannot be loaded, instantiated or initialized.
    """

    def __init__(self, scenario) -> None:
        from odin_cosim.fmu.controller_fmu import ControllerFMU

        spec = self.spec = scenario.controller.user
        self.who = f"controller FMU {spec.name!r}"
        self.sample_time = float(scenario.controller.sample_time)
        self.reference = user_reference(scenario)
        try:
            self.fmu = ControllerFMU(spec, scenario.start_state, scenario.current)
        except (FMUError, InputError) as exc:
            raise ControllerError(f"{self.who}: {exc}") from None
        self.limit = float(scenario.controller.thrust_limit_for(scenario.model_parameters_resolved()))
        """The thruster limit the known faults' bounds are made with (the scenario's, as our controller's)."""

    def observe_thrusters(self, faults, t: float = 0.0) -> None:
        """The known thruster ``faults``, as bounds on the FMU's inputs ``thrust_min_i``/``thrust_max_i``
        (:func:`~odin_cosim.model.allocation.known_fault_bounds`) where it has them, as our exported controller
        does; an FMU without them is not told."""
        if not self.fmu.takes_thruster_bounds:
            return
        lo, hi = known_fault_bounds(faults, self.limit)
        try:
            self.fmu.set_thruster_bounds(lo, hi, t)
        except FMUError as exc:
            raise ControllerError(f"{self.who}: {exc}") from None

    def update(self, t: float, x: np.ndarray) -> ControlDecision:
        """One step of the FMU from state ``x`` at ``t``; its thrust checked."""
        tick = time.perf_counter()
        try:
            thrust, status, solve_s = self.fmu.step(float(t), self.sample_time, x)
        except FMUError as exc:
            raise ControllerError(f"{self.who}: {exc}") from None
        wall_ms = (time.perf_counter() - tick) * 1e3
        thrust = checked_thrust(thrust, self.who, t)
        solve_ms = wall_ms if solve_s is None else solve_s * 1e3
        if status is None:
            return ControlDecision(thrust, _reference_pose(self.reference, t), FMU_STATUS_OK, "fmu", solve_ms)
        return ControlDecision(thrust, _reference_pose(self.reference, t), self.fmu.status_name(status),
                               f"solver_status={status:g}", solve_ms)

    def close(self) -> None:
        """Free the FMU instance (idempotent)."""
        self.fmu.close()
