"""An extended Kalman filter on the ODIN model, with a constant generalized-force disturbance.

The filter's state is the vehicle's 12 states and a generalized body force
``tau_d`` (6: forces and moments the prediction model does not have, e.g. a
weight that differs from the buoyancy, a thrust loss), modelled as a random
walk.  Its input is what the controller commanded (the 8 thrusts, held over the
controller period); its model is the prediction model's
(:func:`odin_cosim.model.dynamics.ode_disturbed_function`, the mean current),
discretized with RK4 over the controller period, and its Jacobian comes from
CasADi, so the equations are written once (:mod:`odin_cosim.model`).

Where the controller gets the exact state (no ``[navigation]``), the
disturbance alone is estimated, by :class:`DisturbanceObserver`: the model
predicts the body velocity over a period, and a fraction of the mismatch,
turned into a force through the mass matrix, corrects the estimate.

With :attr:`EstimatorSettings.estimate_current` the filter also carries the
current's deviation from its assumed mean (3 inertial components, a
Gauss-Markov process of the filter's own tuning), added to the mean in the
position kinematics.  A water-track DVL reads the velocity through the water,
so without these states a current that drifts moves the vehicle with nothing
but the position fixes showing it, and the filter, trusting its dead reckoning,
held errors of several of its own standard deviations.  A bottom-tracking DVL's
reading (over ground, ``nu + R^T current``) is fused through that model by
:meth:`ExtendedKalmanFilter.update_ground_velocity`.

Measurements are any subset of the states (the navigation sensors, or the
whole exact state), each with its own standard deviation; angle innovations
are wrapped to (-pi, pi].  The offset-free NMPC predicts with ``tau_d``'s
estimate (:attr:`ExtendedKalmanFilter.disturbance`).

Example
-------
>>> from odin_cosim.model.parameters import PRESETS
>>> f = ExtendedKalmanFilter(PRESETS["hydro"], sample_time=0.1, x0=np.zeros(12))
>>> f.state.shape, f.disturbance.shape
((12,), (6,))
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from odin_cosim.control.native import ObserverStep, controller_library
from odin_cosim.model.dynamics import (
    N_CURRENT,
    N_PARAMS,
    N_STATES,
    N_THRUSTERS,
    mass_matrix_value,
    ode_disturbed_function,
    rk4_function,
    rotation_linear,
)

__all__ = ["EstimatorSettings", "ExtendedKalmanFilter", "DisturbanceObserver", "N_DISTURBANCE", "ANGLE_STATES", "prepare_observer",
           "observer_gain_matrix", "observer_step_function"]

N_DISTURBANCE = 6
"""Generalized body force disturbance components (3 forces N, 3 moments N m)."""
ANGLE_STATES = (3, 4, 5)
"""State indices whose innovations are wrapped (phi, theta, psi)."""


@dataclass(frozen=True)
class EstimatorSettings:
    """The filter's tuning: process noise per controller period and the initial uncertainty."""

    position_noise_m: float = 0.002
    """Process noise of x, y, z per controller period (m, 1 sigma)."""
    angle_noise_rad: float = 0.002
    """Process noise of phi, theta, psi per controller period (rad, 1 sigma)."""
    velocity_noise_mps: float = 0.01
    """Process noise of u, v, w per controller period (m/s, 1 sigma)."""
    rate_noise_rad_s: float = 0.01
    """Process noise of p, q, r per controller period (rad/s, 1 sigma)."""
    force_walk_n: float = 1.0
    """Random walk of each disturbance force per controller period (N, 1 sigma)."""
    moment_walk_nm: float = 0.1
    """Random walk of each disturbance moment per controller period (N m, 1 sigma)."""
    initial_position_m: float = 1.0
    """Initial uncertainty of the position (m, 1 sigma) about the prior (the scenario's start)."""
    initial_angle_rad: float = 0.1
    """Initial uncertainty of the attitude (rad, 1 sigma)."""
    initial_velocity_mps: float = 0.1
    """Initial uncertainty of the body velocity (m/s, rad/s, 1 sigma)."""
    initial_force_n: float = 30.0
    """Initial uncertainty of each disturbance force (N, 1 sigma; the prior is zero)."""
    initial_moment_nm: float = 3.0
    """Initial uncertainty of each disturbance moment (N m, 1 sigma)."""
    measurement_floor: float = 1e-3
    """Smallest measurement standard deviation the filter uses (an exact reading is weighed as this)."""
    rk4_substeps: int = 1
    """RK4 steps per controller period in the filter's model."""
    observer_gain: float = 0.3
    """Exact state (:class:`DisturbanceObserver`): the fraction of the disturbance's error corrected per period, in (0, 1]."""
    estimate_current: bool = False
    """Carry the current's deviation from its mean (3 inertial components, m/s) as filter states.

    A water-track DVL reads the body velocity through the water (the model's ``nu``), so a
    current that differs from the assumed mean moves the vehicle over ground
    without any reading but the position fixes showing it, and ``tau_d`` (a
    force) cannot take it up.  With this on, the filter models the deviation as
    a first-order Gauss-Markov process (:attr:`current_sigma_mps`,
    :attr:`current_time_constant_s`: the filter's belief, not the scenario's
    ``[disturbance]``) that adds to the mean in the position kinematics.
    """
    current_sigma_mps: float = 0.1
    """The filter's stationary standard deviation of each current component's deviation (m/s, 1 sigma)."""
    current_time_constant_s: float = 20.0
    """The filter's time constant of the current's deviation (s), > 0."""

    @property
    def n_states(self) -> int:
        """The filter's state size: 12 vehicle states, 6 disturbance components, 3 current components if estimated."""
        return N_STATES + N_DISTURBANCE + (N_CURRENT if self.estimate_current else 0)

    def current_decay(self, period: float) -> float:
        """The current deviation's factor over one period, ``exp(-period / current_time_constant_s)``."""
        return math.exp(-float(period) / float(self.current_time_constant_s))

    def process_noise(self, period: float | None = None) -> np.ndarray:
        """The diagonal process noise covariance per controller period (18x18, or 21x21 with the current).

        ``period`` (s) is needed only with :attr:`estimate_current`: the current's
        exact Gauss-Markov discretization, ``sigma^2 (1 - a^2)``.
        """
        sig = ([self.position_noise_m] * 3 + [self.angle_noise_rad] * 3 + [self.velocity_noise_mps] * 3
               + [self.rate_noise_rad_s] * 3 + [self.force_walk_n] * 3 + [self.moment_walk_nm] * 3)
        if self.estimate_current:
            a = self.current_decay(period)
            sig += [self.current_sigma_mps * math.sqrt(1.0 - a * a)] * 3
        return np.diag(np.square(sig))

    def initial_covariance(self) -> np.ndarray:
        """The diagonal covariance of the prior (18x18, or 21x21 with the current: its stationary sigma)."""
        sig = ([self.initial_position_m] * 3 + [self.initial_angle_rad] * 3 + [self.initial_velocity_mps] * 6
               + [self.initial_force_n] * 3 + [self.initial_moment_nm] * 3)
        if self.estimate_current:
            sig += [self.current_sigma_mps] * 3
        return np.diag(np.square(sig))

    def check(self) -> None:
        """Refuse settings the filter cannot use (:class:`ValueError` naming the field)."""
        if self.estimate_current:
            if not (math.isfinite(self.current_sigma_mps) and self.current_sigma_mps > 0):
                raise ValueError(f"current_sigma_mps={self.current_sigma_mps!r} must be > 0")
            if not (math.isfinite(self.current_time_constant_s) and self.current_time_constant_s > 0):
                raise ValueError(f"current_time_constant_s={self.current_time_constant_s!r} must be > 0")


@lru_cache(maxsize=8)
def _compiled_transition(substeps: int, current: bool = False) -> ca.Function:
    """:func:`_transition` (or :func:`_transition_current`) compiled to C once per machine (the solver cache,
    :mod:`~odin_cosim.control.codegen_cache`).

    About 4x faster per call than CasADi's virtual machine; where no C compiler
    works, the SX function itself (the same numbers up to rounding).
    """
    from odin_cosim.control.codegen_cache import CompileError, load_or_build

    fn = _transition_current(substeps) if current else _transition(substeps)
    try:
        return load_or_build([fn], name="odin_ekf_current" if current else "odin_ekf").functions[fn.name()]
    except CompileError:
        return fn


@lru_cache(maxsize=4)
def _transition(substeps: int) -> ca.Function:
    """``F([z (18); u (8); v_c (3); p; T]) -> (z_next[18], dz_next/dz[18x18])``: RK4 over ``T`` in ``substeps``.

    One packed input: a CasADi call from Python costs about 20 us per argument.
    """
    n = N_STATES + N_DISTURBANCE
    z = ca.SX.sym("z", n)
    u = ca.SX.sym("u", N_THRUSTERS)
    v_c = ca.SX.sym("v_c", N_CURRENT)
    p = ca.SX.sym("p", N_PARAMS)
    period = ca.SX.sym("T")
    ode = ode_disturbed_function(saturate=True)
    x, d = z[0:N_STATES], z[N_STATES:]
    w = ca.vertcat(u, d)
    x = _rk4_steps(ode, x, w, v_c, p, period, substeps)
    z_next = ca.vertcat(x, d)
    packed = ca.vertcat(z, u, v_c, p, period)
    return ca.Function("odin_ekf_transition", [packed], [z_next, ca.jacobian(z_next, z)], ["zuvpT"], ["z_next", "F"])


def _rk4_steps(ode: ca.Function, x, w, water, p, period, substeps: int):
    """``x`` after ``substeps`` classical RK4 steps of ``ode(x, w, water, p)`` over ``period`` (symbolic)."""
    h = period / substeps
    for _ in range(substeps):
        k1 = ode(x, w, water, p)
        k2 = ode(x + h / 2 * k1, w, water, p)
        k3 = ode(x + h / 2 * k2, w, water, p)
        k4 = ode(x + h * k3, w, water, p)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


@lru_cache(maxsize=4)
def _transition_current(substeps: int) -> ca.Function:
    """``F([z (21); u (8); v_c (3); p; T; a]) -> (z_next[21], dz_next/dz[21x21])``: :func:`_transition` with the
    current's deviation ``c`` (the last 3 states) added to the mean ``v_c`` in the kinematics and decaying by ``a``.
    """
    n = N_STATES + N_DISTURBANCE + N_CURRENT
    z = ca.SX.sym("z", n)
    u = ca.SX.sym("u", N_THRUSTERS)
    v_c = ca.SX.sym("v_c", N_CURRENT)
    p = ca.SX.sym("p", N_PARAMS)
    period = ca.SX.sym("T")
    decay = ca.SX.sym("a")
    ode = ode_disturbed_function(saturate=True)
    x, d, c = z[0:N_STATES], z[N_STATES : N_STATES + N_DISTURBANCE], z[N_STATES + N_DISTURBANCE :]
    w = ca.vertcat(u, d)
    water = v_c + c  # held over the period: the deviation moves slowly against it
    x = _rk4_steps(ode, x, w, water, p, period, substeps)
    z_next = ca.vertcat(x, d, decay * c)
    packed = ca.vertcat(z, u, v_c, p, period, decay)
    return ca.Function("odin_ekf_transition_current", [packed], [z_next, ca.jacobian(z_next, z)], ["zuvpTa"],
                       ["z_next", "F"])


@lru_cache(maxsize=4)
def _ground_velocity(current: bool) -> ca.Function:
    """``G([z; v_c]) -> (h[3], dh/dz[3 x n])``: the body velocity over ground a bottom-tracking DVL reads,
    ``nu + R(eta)^T (v_c + c)`` (``c`` the estimated deviation, with ``current``)."""
    n = N_STATES + N_DISTURBANCE + (N_CURRENT if current else 0)
    z = ca.SX.sym("z", n)
    v_c = ca.SX.sym("v_c", N_CURRENT)
    water = v_c + z[N_STATES + N_DISTURBANCE :] if current else v_c
    h = z[6:9] + rotation_linear(z[3], z[4], z[5]).T @ water
    return ca.Function("odin_ekf_ground_velocity", [ca.vertcat(z, v_c)], [h, ca.jacobian(h, z)], ["zv"], ["h", "H"])


_IS_ANGLE = np.isin(np.arange(N_STATES + N_DISTURBANCE + N_CURRENT), ANGLE_STATES)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


class ExtendedKalmanFilter:
    """The EKF of the vehicle's state, a constant generalized-force disturbance and (optionally) the current's drift.

    Parameters
    ----------
    model : VehicleParameters
        The prediction model's parameters (the controller's, not the plant's).
    sample_time : float
        The controller period (s): the filter predicts over it.
    x0 : array_like
        The prior of the 12 states (e.g. the scenario's start).
    current : array_like, optional
        The mean current (m/s, inertial) the model assumes.
    settings : EstimatorSettings, optional
        The tuning.
    """

    def __init__(self, model, sample_time: float, x0, current=(0.0, 0.0, 0.0), settings: EstimatorSettings | None = None):
        self.settings = settings or EstimatorSettings()
        self.settings.check()
        self._params = np.asarray(model.to_vector(), dtype=float)
        self._current = np.asarray(current, dtype=float)
        self._period = float(sample_time)
        with_current = bool(self.settings.estimate_current)
        self._f = _compiled_transition(int(self.settings.rk4_substeps), with_current)
        self._q = self.settings.process_noise(self._period)
        self.z = np.concatenate([np.asarray(x0, dtype=float), np.zeros(self.settings.n_states - N_STATES)])
        """The estimate: 12 states, the 6 disturbance components, then (:attr:`EstimatorSettings.estimate_current`)
        the current's 3 deviation components."""
        self.p = self.settings.initial_covariance()
        """Its covariance (18 x 18, or 21 x 21)."""
        self._u = None
        tail = [self._current, self._params, [self._period]]
        if with_current:
            tail.append([self.settings.current_decay(self._period)])
        self._tail = np.concatenate(tail)

    @property
    def state(self) -> np.ndarray:
        """The estimated 12 states (a copy)."""
        return self.z[0:N_STATES].copy()

    @property
    def disturbance(self) -> np.ndarray:
        """The estimated generalized body force disturbance (6: N, N m; a copy)."""
        return self.z[N_STATES : N_STATES + N_DISTURBANCE].copy()

    @property
    def current_deviation(self) -> np.ndarray:
        """The estimated deviation of the current from its assumed mean (m/s, inertial; zeros when not estimated)."""
        if not self.settings.estimate_current:
            return np.zeros(N_CURRENT)
        return self.z[N_STATES + N_DISTURBANCE :].copy()

    def commanded(self, thrust) -> None:
        """The thrusts commanded for the coming period: the input of the next :meth:`predict`."""
        self._u = np.asarray(thrust, dtype=float).copy()

    def predict(self, duration: float | None = None) -> None:
        """Propagate the estimate with the last command (none yet: nothing) over one controller period, or over
        ``duration`` (s, a part of it: a reading between two updates), with the process noise scaled to it."""
        if self._u is None:
            return
        if duration is None:
            tail, q = self._tail, self._q
        else:
            tail, q = self._tail.copy(), self._part_noise(float(duration))
            if self.settings.estimate_current:
                tail[-2], tail[-1] = duration, self.settings.current_decay(duration)
            else:
                tail[-1] = duration
        z_next, jac = self._f(np.concatenate((self.z, self._u, tail)))
        z_next = np.asarray(z_next, dtype=float).ravel()
        if not np.all(np.isfinite(z_next)):  # a diverged model step: keep the estimate, widen it
            self.p = self.p + q
            return
        jac = np.asarray(jac, dtype=float)
        self.z = z_next
        self.p = jac @ self.p @ jac.T + q

    def _part_noise(self, duration: float) -> np.ndarray:
        """The process noise over ``duration`` (s): the period's, scaled by ``duration / period`` (a random walk),
        the current's from its exact Gauss-Markov discretization."""
        q = self._q * (duration / self._period)
        if self.settings.estimate_current:
            n = N_STATES + N_DISTURBANCE
            q[n:, n:] = self.settings.process_noise(duration)[n:, n:]
        return q

    def update(self, indices, values, sigmas) -> None:
        """Fuse readings of the states ``indices`` (``values``, white noise ``sigmas``)."""
        idx = np.asarray(indices, dtype=int)
        if idx.size == 0:
            return
        floor = self.settings.measurement_floor
        r = np.diag(np.square(np.maximum(np.asarray(sigmas, dtype=float), floor)))
        innovation = np.asarray(values, dtype=float) - self.z[idx]
        angles = _IS_ANGLE[idx]
        if angles.any():
            innovation[angles] = _wrap(innovation[angles])
        p_h = self.p[:, idx]  # P H^T
        s = self.p[np.ix_(idx, idx)] + r
        gain = np.linalg.solve(s, p_h.T).T
        self.z = self.z + gain @ innovation
        n = self.z.size
        i_kh = np.eye(n)
        i_kh[:, idx] -= gain
        self.p = i_kh @ self.p @ i_kh.T + gain @ r @ gain.T  # Joseph form: stays symmetric positive
        self.p = 0.5 * (self.p + self.p.T)

    def update_ground_velocity(self, values, sigma: float) -> None:
        """Fuse a bottom-tracking DVL reading ``values`` (body velocity over ground, white noise ``sigma``):
        ``nu + R(eta)^T (mean current + estimated deviation)``, linearized at the estimate."""
        h, jac = _ground_velocity(bool(self.settings.estimate_current))(np.concatenate((self.z, self._current)))
        h, jac = np.asarray(h, dtype=float).ravel(), np.asarray(jac, dtype=float)
        r = np.eye(3) * max(float(sigma), self.settings.measurement_floor) ** 2
        p_h = self.p @ jac.T
        gain = np.linalg.solve(jac @ p_h + r, p_h.T).T
        self.z = self.z + gain @ (np.asarray(values, dtype=float) - h)
        i_kh = np.eye(self.z.size) - gain @ jac
        self.p = i_kh @ self.p @ i_kh.T + gain @ r @ gain.T
        self.p = 0.5 * (self.p + self.p.T)


_OBSERVER_FLAGS = ("-O0", "-fPIC", "-shared")
"""Compiler flags of the observer's step: unoptimized C compiles in about a third of ``-O2``'s time (a first run
waits less) and runs 25 us a call against 14 us, against 300 us in CasADi's virtual machine."""


class _CStep:
    """:func:`_step`'s generated C called through :mod:`ctypes`: 14-25 us a call (``-O2``, ``-O0``) against 300 us
    in CasADi's virtual machine (3,200 instructions) and 180 us through :func:`casadi.external`, the same numbers
    bit for bit (the generated C does the same double operations in the same order)."""

    def __init__(self, library, name: str) -> None:
        self._fn = getattr(library, name)
        self._fn.restype = ctypes.c_int
        sizes = [ctypes.c_longlong() for _ in range(4)]
        work = getattr(library, f"{name}_work")
        work.argtypes = [ctypes.POINTER(ctypes.c_longlong)] * 4
        if work(*[ctypes.byref(size) for size in sizes]) != 0:
            raise RuntimeError(f"{name}_work failed")
        self._iw = (ctypes.c_longlong * max(sizes[2].value, 1))()
        self._w = np.zeros(max(sizes[3].value, 1))
        self._in = np.zeros(N_STATES + N_THRUSTERS + N_DISTURBANCE + N_CURRENT + N_PARAMS + 1)
        self._out = np.zeros(N_STATES)
        pointer = ctypes.POINTER(ctypes.c_double)
        self._args = (pointer * 1)(self._in.ctypes.data_as(pointer))
        self._res = (pointer * 1)(self._out.ctypes.data_as(pointer))
        self._wp = self._w.ctypes.data_as(pointer)

    def __call__(self, packed: np.ndarray) -> np.ndarray:
        """``x_next`` (12, a new array) of the packed input."""
        self._in[:] = packed
        if self._fn(self._args, self._res, self._iw, self._wp, 0) != 0:
            return np.full(N_STATES, np.nan)
        return self._out.copy()


@lru_cache(maxsize=1)
def _step_library():
    """The compiled library of :func:`_step` (the solver cache, as :func:`_compiled_transition`), or None
    where no C compiler works."""
    from odin_cosim.control.codegen_cache import CompileError, load_or_build

    try:
        return load_or_build([_step()], name="odin_observer", flags=_OBSERVER_FLAGS).library
    except CompileError:
        return None


def prepare_observer() -> bool:
    """Compile (or find in the cache) the disturbance observer's step, as ``odin-cosim fmu build`` does for the
    solvers, so that a first run does not wait for the compiler; False where no C compiler works."""
    return _step_library() is not None


def _observer_step():
    """A callable ``packed -> x_next`` of :func:`_step`: its C through ctypes, or the SX function without a compiler."""
    library = _step_library()
    return _CStep(library, _step().name()) if library is not None else _step()


@lru_cache(maxsize=4)
def _step() -> ca.Function:
    """``f([x (12); u (8); tau_d (6); v_c (3); p; T]) -> x_next``: one RK4 step of the disturbed model."""
    rk4 = rk4_function(ode_disturbed_function(saturate=True), N_THRUSTERS + N_DISTURBANCE)
    packed = ca.SX.sym("v", N_STATES + N_THRUSTERS + N_DISTURBANCE + N_CURRENT + N_PARAMS + 1)
    x, w = packed[0:N_STATES], packed[N_STATES : N_STATES + N_THRUSTERS + N_DISTURBANCE]
    rest = N_STATES + N_THRUSTERS + N_DISTURBANCE
    v_c, p, period = packed[rest : rest + N_CURRENT], packed[rest + N_CURRENT : -1], packed[-1]
    return ca.Function("odin_observer_step", [packed], [rk4(x, w, v_c, p, period)], ["xudvpT"], ["x_next"])


def observer_step_function() -> ca.Function:
    """The observer's prediction, ``odin_observer_step([x; u; tau_d; v_c; p; T]) -> x_next`` (one RK4 step of the
    disturbed model, the thrust saturated): what :class:`DisturbanceObserver` and the controller FMU's observer
    (``odin_cosim.exchange.controller_export``) evaluate."""
    return _step()


def observer_gain_matrix(model, sample_time: float, settings: EstimatorSettings | None = None) -> np.ndarray:
    """``gain M / T`` (6 x 6): what one period's velocity prediction error adds to :class:`DisturbanceObserver`'s
    estimate (``M`` the model's mass matrix, ``gain`` the settings' ``observer_gain``, ``T`` the period).

    Raises
    ------
    ValueError
        ``observer_gain`` is not in (0, 1].
    """
    gain = float((settings or EstimatorSettings()).observer_gain)
    if not 0.0 < gain <= 1.0:
        raise ValueError(f"observer_gain={gain!r} must be in (0, 1]")
    return gain * mass_matrix_value(model) / float(sample_time)


class DisturbanceObserver:
    """The disturbance of a vehicle whose state is measured exactly (offset-free control without navigation).

    Every period, the prediction model (with the current estimate) predicts the
    body velocity from the last state and command; ``d += gain * M (nu - nu_pred) / T``
    (``M`` the model's mass matrix): a constant disturbance is found within a
    few periods, with no noise to filter.

    Parameters
    ----------
    model, sample_time, current, settings
        As :class:`ExtendedKalmanFilter`'s.
    """

    def __init__(self, model, sample_time: float, current=(0.0, 0.0, 0.0), settings: EstimatorSettings | None = None):
        self.settings = settings or EstimatorSettings()
        self._gain = observer_gain_matrix(model, sample_time, self.settings)
        self._f = _observer_step()
        self._period = float(sample_time)
        self._tail = np.concatenate((np.asarray(current, dtype=float), np.asarray(model.to_vector(), dtype=float),
                                     [self._period]))
        self._d = np.zeros(N_DISTURBANCE)
        self._x = None
        self._u = None
        library, step_library = controller_library(), _step_library()
        self._native = (None if library is None or step_library is None else  # observer.c, as the controller FMU's
                        ObserverStep(library, step_library, self._gain, current, model.to_vector(), self._period))

    @property
    def disturbance(self) -> np.ndarray:
        """The estimated generalized body force disturbance (6: N, N m; a copy)."""
        return (self._d if self._native is None else self._native.disturbance).copy()

    @property
    def native(self) -> ObserverStep | None:
        """The :class:`~odin_cosim.control.native.ObserverStep` that computes the estimate (None: numpy does)."""
        return self._native

    def commanded(self, thrust) -> None:
        """The thrusts commanded for the coming period."""
        if self._native is not None:
            self._native.commanded(thrust)
            return
        self._u = np.asarray(thrust, dtype=float).copy()

    def measured(self, x) -> None:
        """The state at the start of a period: corrects the estimate with the last period's prediction error."""
        if self._native is not None:
            self._native.measured(x)
            return
        x = np.asarray(x, dtype=float)
        if self._x is not None and self._u is not None and np.all(np.isfinite(x)):
            x_pred = np.asarray(self._f(np.concatenate((self._x, self._u, self._d, self._tail))), dtype=float).ravel()
            correction = self._gain @ (x[6:12] - x_pred[6:12])
            if np.all(np.isfinite(correction)):
                self._d = self._d + correction
        self._x = x.copy()
