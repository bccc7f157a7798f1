"""The world the controller meets: what it is told of the state, and the current the plant meets.

:func:`build_world` makes a :class:`World` from a scenario (None when the
scenario asks for nothing of it: the controller then gets the true state, as
before).  The master calls, at every controller update at ``t``:

1. ``x_c = world.observe(t, x_true)``: the sensors due at ``t`` read the true
   state, the estimator fuses them, and ``x_c`` is what the controller gets (the
   true state without ``[navigation]``); an offset-free controller is handed the
   disturbance estimate here too;
2. ``world.commanded(u)`` after the update: the command is the estimator's input
   for the coming period;
3. ``world.current()``: the current the plant meets over the coming period
   (None: unchanged, without ``[disturbance]``).

Other parts of the world (the sonar, the actuator path) fit beside these calls.
"""

from __future__ import annotations

import numpy as np

from odin_cosim.scenario.seeds import content_seed
from odin_cosim.control.estimator import DisturbanceObserver, EstimatorSettings, ExtendedKalmanFilter
from odin_cosim.world.drift import CurrentDrift
from odin_cosim.world.sensors import sensors_for

__all__ = ["World", "build_world", "scenario_seed", "estimator_settings"]


def scenario_seed(scenario) -> int:
    """The default noise seed of a scenario (:func:`odin_cosim.scenario.seeds.content_seed`: one rule for every
    world table)."""
    return content_seed(scenario)


class World:
    """Sensors, estimator and current drift of one run (see the module's notes for the calls).

    Parameters
    ----------
    sensors : list of Sensor
        The navigation sensors (empty: the controller gets the true state).
    estimator : ExtendedKalmanFilter or DisturbanceObserver or None
        Fuses the readings (the filter) or estimates the disturbance from the exact state (the observer).
    drift : CurrentDrift or None
        The current's drift.
    feed : callable or None
        ``feed(tau_d)``: hands the disturbance estimate to an offset-free controller.
    """

    def __init__(self, sensors, estimator, drift, feed) -> None:
        self.sensors = list(sensors)
        self.estimator = estimator
        self.drift = drift
        self.feed = feed
        self._filters = isinstance(estimator, ExtendedKalmanFilter)

    @property
    def estimates(self) -> bool:
        """The controller gets an estimate (not the true state)."""
        return self._filters

    def observe(self, t: float, x_true: np.ndarray) -> np.ndarray:
        """What the controller gets at ``t`` of the true state ``x_true``."""
        est = self.estimator
        if self._filters:
            est.predict()
            readings = [sensor.read(t, x_true) for sensor in self.sensors if sensor.due(t)]
            if readings:  # fused at once: one gain for every reading of the update
                est.update(np.concatenate([r.indices for r in readings]), np.concatenate([r.values for r in readings]),
                           np.concatenate([np.full(len(r.indices), r.sigma) for r in readings]))
            x_c = est.state
        else:
            x_c = x_true
            if est is not None:
                est.measured(x_true)
        if self.feed is not None:
            self.feed(est.disturbance)
        return x_c

    def commanded(self, thrust: np.ndarray) -> None:
        """The command of the update just made (the estimator's input over the coming period)."""
        if self.estimator is not None:
            self.estimator.commanded(thrust)

    def current(self) -> np.ndarray | None:
        """The current (m/s, inertial) the plant meets over the coming period; None: unchanged."""
        return None if self.drift is None else self.drift.next()


def estimator_settings(scenario) -> EstimatorSettings:
    """The filter's tuning for ``scenario``: :class:`EstimatorSettings`' defaults, with the current's deviation
    estimated (:attr:`~EstimatorSettings.estimate_current`) where the scenario has a ``[disturbance]`` table.

    The scenario says only that the water drifts; how much and how fast is the
    filter's own belief (``current_sigma_mps``, ``current_time_constant_s``), never
    the ``[disturbance]`` figures.  Without ``[disturbance]`` the filter is the one
    of before (18 states: the same numbers).
    """
    return EstimatorSettings(estimate_current=scenario.disturbance is not None)


def build_world(scenario, controller) -> World | None:
    """The :class:`World` of ``scenario`` for ``controller``; None when the run needs none.

    A world is made for ``[navigation]`` (an EKF on the prediction model fuses the
    sensors, tuned by :func:`estimator_settings`; ``perfect`` figures give the true state), ``[disturbance]`` (the
    current drifts) and for our offset-free NMPC (the disturbance estimate: the
    filter's, or without navigation a :class:`DisturbanceObserver` on the true state).
    """
    nav, dist, ctrl = scenario.navigation, scenario.disturbance, scenario.controller
    offset_free = ctrl.user is None and ctrl.mode == "nmpc" and ctrl.resolved_offset_free()
    if nav is None and dist is None and not offset_free:
        return None
    seed = None
    model = scenario.model_parameters_resolved()
    period = float(ctrl.sample_time)
    sensors, estimator = [], None
    if nav is not None and not nav.exact:
        seed = nav.seed if nav.seed is not None else scenario_seed(scenario)
        sensors = sensors_for(nav, seed)
        estimator = ExtendedKalmanFilter(model, period, scenario.start_state, scenario.current,
                                         settings=estimator_settings(scenario))
    elif offset_free:
        estimator = DisturbanceObserver(model, period, scenario.current)
    drift = None
    if dist is not None and dist.current_sigma_mps > 0:
        drift_seed = dist.seed if dist.seed is not None else (seed if seed is not None else scenario_seed(scenario))
        drift = CurrentDrift(scenario.current, dist, period, drift_seed)
    feed = getattr(controller, "set_disturbance", None) if offset_free and estimator is not None else None
    return World(sensors, estimator, drift, feed)
