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
   (None: unchanged, without ``[disturbance]``);
4. ``world.plant_steps(t, h, states)`` after the period's plant steps: a sensor
   faster than the controller reads the states between the updates (the filter
   predicts from reading to reading).

Other parts of the world (the sonar, the actuator path) fit beside these calls.
"""

from __future__ import annotations

import numpy as np

from odin_cosim.scenario.seeds import content_seed
from odin_cosim.control.estimator import DisturbanceObserver, EstimatorSettings, ExtendedKalmanFilter
from odin_cosim.world.drift import CurrentDrift
from odin_cosim.world.sensors import sensors_for

__all__ = ["World", "build_world", "scenario_seed", "estimator_settings"]

_FAST_TOLERANCE = 1e-9
"""Relative slack of "a sensor's period is shorter than the controller's" (a sensor at the controller's rate is not)."""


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
    period_s : float, optional
        The controller period (s): a sensor with a shorter period also reads the plant's states between two
        updates (:meth:`plant_steps`); None: every sensor is read at the updates only.
    water : array_like, optional
        The current at t = 0 (m/s, inertial; the ``[current]`` mean): a bottom-tracking DVL reads it.
    """

    def __init__(self, sensors, estimator, drift, feed, period_s: float | None = None, water=None) -> None:
        self.sensors = list(sensors)
        self.estimator = estimator
        self.drift = drift
        self.feed = feed
        self._filters = isinstance(estimator, ExtendedKalmanFilter)
        self._fast = [] if period_s is None or not self._filters else [
            s for s in self.sensors if s.period_s is not None and s.period_s < period_s * (1.0 - _FAST_TOLERANCE)]
        self._between: list[tuple[float, np.ndarray]] = []
        self._water = None if water is None else np.asarray(water, dtype=float)
        """The current the plant meets now (m/s, inertial): what a bottom-tracking DVL adds."""
        self._period_start = 0.0

    @property
    def estimates(self) -> bool:
        """The controller gets an estimate (not the true state)."""
        return self._filters

    def observe(self, t: float, x_true: np.ndarray) -> np.ndarray:
        """What the controller gets at ``t`` of the true state ``x_true``."""
        est = self.estimator
        if self._filters:
            self._predict_through_period(t)
            readings = [sensor.read(t, x_true, self._water) for sensor in self.sensors if sensor.due(t)]
            if readings:  # fused at once: one gain for every reading of the update
                self._fuse(readings)
            x_c = est.state
        else:
            x_c = x_true
            if est is not None:
                est.measured(x_true)
        if self.feed is not None:
            self.feed(est.disturbance)
        return x_c

    def plant_steps(self, t0: float, h: float, states: np.ndarray) -> None:
        """The plant's states after each step ``h`` of the period that began at ``t0`` (the last one is the
        next update's, which :meth:`observe` reads): where a sensor is faster than the controller, they are
        kept for its readings between the updates."""
        self._period_start = float(t0)
        if self._fast:
            self._between = [(t0 + (i + 1) * h, np.array(states[i], dtype=float)) for i in range(len(states) - 1)]

    def _predict_through_period(self, t: float) -> None:
        """The filter's prediction up to ``t``: over the whole period in one step, or from reading to reading
        where a sensor faster than the controller read the plant between the updates."""
        est = self.estimator
        pending, self._between = self._between, []
        start = self._period_start
        fused = False
        for t_s, x_s in pending:
            readings = [sensor.read(t_s, x_s, self._water) for sensor in self._fast if sensor.due(t_s)]
            if not readings:
                continue
            est.predict(t_s - start)
            self._fuse(readings)
            start, fused = t_s, True
        if fused:
            est.predict(t - start)
        else:
            est.predict()

    def _fuse(self, readings) -> None:
        """One update of the filter with every reading of one instant (a bottom-track DVL's after the rest)."""
        states = [r for r in readings if not r.ground]
        if states:
            self._fuse_states(states)
        for r in readings:
            if r.ground:
                self.estimator.update_ground_velocity(r.values, r.sigma)

    def _fuse_states(self, readings) -> None:
        """One update with readings of the states themselves (``indices``)."""
        self.estimator.update(np.concatenate([r.indices for r in readings]), np.concatenate([r.values for r in readings]),
                              np.concatenate([np.full(len(r.indices), r.sigma) for r in readings]))

    def commanded(self, thrust: np.ndarray) -> None:
        """The command of the update just made (the estimator's input over the coming period)."""
        if self.estimator is not None:
            self.estimator.commanded(thrust)

    def current(self) -> np.ndarray | None:
        """The current (m/s, inertial) the plant meets over the coming period; None: unchanged."""
        if self.drift is None:
            return None
        self._water = self.drift.next()
        return self._water


def estimator_settings(scenario) -> EstimatorSettings:
    """The filter's tuning for ``scenario``: :class:`EstimatorSettings`' defaults, with the current's deviation
    estimated (:attr:`~EstimatorSettings.estimate_current`) as ``[navigation] estimate_current`` says, and where
    it is left out, where the scenario has a ``[disturbance]`` table.

    The scenario says only that the water drifts; how much and how fast is the
    filter's own belief (``current_sigma_mps``, ``current_time_constant_s``), never
    the ``[disturbance]`` figures.  Without ``[disturbance]`` the filter is the one
    of before (18 states: the same numbers).
    """
    chosen = scenario.navigation.estimate_current if scenario.navigation is not None else None
    return EstimatorSettings(estimate_current=scenario.disturbance is not None if chosen is None else chosen)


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
    return World(sensors, estimator, drift, feed, period, scenario.current)
