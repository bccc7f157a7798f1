"""The master's controller periods in C, where a period is only our NMPC's update, its observer and the plant's steps.

In the common world (our NMPC with the fast solver in full over the ODIN
FMU; no navigation sensors, no drifting current, no sonar, no faults, no
delay) a period of :func:`odin_cosim.cosim.master._closed_loop` is a handful
of C calls -- the disturbance observer's correction, the update in one call
(:class:`~odin_cosim.control.native.UpdateStep`), the thrust set on the FMU,
the plant's steps (``plant_loop.c``) -- with about a hundred microseconds of
interpreter around them.  ``period_loop.c`` makes the same calls in the same
order on the same arrays, period after period, and hands the period back to
the Python loop where anything else happens (an update not accepted, an FMU
call that does not return OK, the goal or a state out of bounds): the rows
are the Python loop's, bit for bit (``tests/test_period_loop.py``).

:meth:`PeriodLoop.of` says whether a run can use it; where the library
cannot be compiled the Python loop runs every period (one warning).
"""

from __future__ import annotations

import ctypes
import functools
import logging
from pathlib import Path

import numpy as np

from odin_cosim.caches import helper_cache_root
from odin_cosim.compiler import cached_library, optional_function

__all__ = ["PeriodLoop", "PERIODS_DONE", "PERIODS_CHECK", "PERIODS_PENDING", "PERIODS_THRUST", "PERIODS_PLANT",
           "period_library_path"]

LOG = logging.getLogger(__name__)

PERIODS_DONE, PERIODS_CHECK, PERIODS_PENDING, PERIODS_THRUST, PERIODS_PLANT = range(5)
"""Why :meth:`PeriodLoop.run` returned (``ODIN_PERIODS_*`` of ``period_loop.c``): the run's end or the periods asked
for; the goal or the state's bounds to decide; an update not accepted; the thrust's status; the plant's status."""

_SOURCE = Path(__file__).with_name("period_loop.c")
_FLAGS = ("-O2", "-fPIC", "-shared", "-std=c99", "-ffp-contract=off")
_P = ctypes.c_void_p


class _Periods(ctypes.Structure):
    """``OdinPeriods`` of ``period_loop.c``."""

    _fields_ = [
        ("n_steps", ctypes.c_int), ("ratio", ctypes.c_int), ("h", ctypes.c_double), ("lo", _P), ("hi", _P),
        ("stop_at_goal", ctypes.c_int), ("goal", ctypes.c_double * 3), ("tolerance", ctypes.c_double),
        ("reference_end", ctypes.c_double),
        ("states", _P), ("commands", _P), ("refs", _P), ("estimates", _P), ("nav_error", _P), ("solve_ms", _P),
        ("status_index", _P), ("ok_code", ctypes.c_short), ("after", _P),
        ("update", _P), ("update_call", _P), ("in_x", _P), ("in_u_ref", _P), ("in_u_prev", _P), ("in_tau_d", _P),
        ("in_w_prev", _P), ("run", _P), ("w", _P), ("thrust", _P), ("u_applied", _P), ("ref", _P),
        ("max_iter", ctypes.c_double), ("n_w", ctypes.c_int), ("u_ref", _P), ("u_prev", _P), ("tau_d", _P),
        ("observer", _P), ("measured", _P), ("commanded", _P), ("observer_d", _P), ("offset_free", ctypes.c_int),
        ("reference", _P), ("e_pinv", _P), ("u_hover", _P),
        ("fmi_version", ctypes.c_int), ("set_real", _P), ("do_step", _P), ("get_real", _P), ("instance", _P),
        ("advance", _P), ("vr_thrust", _P), ("vr_state", _P), ("n_vr", ctypes.c_int), ("thrust_buf", _P),
        ("time", _P),
        ("k", ctypes.c_int), ("periods", ctypes.c_int), ("accepted", ctypes.c_int), ("last_k", ctypes.c_int),
        ("made", ctypes.c_int),
        ("status", ctypes.c_int), ("failed_call", ctypes.c_int), ("update_code", ctypes.c_int),
        ("controller_s", ctypes.c_double), ("update_ms", ctypes.c_double),
    ]


def period_library_path() -> Path:
    """``period_loop.c`` compiled once into ``OTHERS/period-loop`` (or copied from
    :func:`~odin_cosim.control.codegen_cache.prebuilt_helpers_dir`); raises CompilerError as the compiler does."""
    from odin_cosim.control.codegen_cache import prebuilt_helpers_dir

    return cached_library(_SOURCE, helper_cache_root() / "period-loop", "odin_period_loop", _FLAGS,
                          what="building the master's period loop", prebuilt=prebuilt_helpers_dir())


@functools.lru_cache(maxsize=None)
def _periods_function():
    """``odin_periods`` of :func:`period_library_path`, typed; None (logged once) where it cannot be made."""
    return optional_function(period_library_path, "odin_periods", [_P, _P, ctypes.c_int], ctypes.c_int,
                             what="the master's period loop in C", instead="every period runs in Python", log=LOG)


def _address(a: np.ndarray) -> int:
    return a.ctypes.data


def _observer_of(world, controller):
    """(the world's observer step or None, offset-free) when the world is one the period loop makes (no sensors,
    no drift, at most our disturbance observer in C feeding the controller); None when it is another."""
    from odin_cosim.control.estimator import DisturbanceObserver
    from odin_cosim.world.world import World

    if world is None:
        return None, False
    if type(world) is not World or world.sensors or world.estimates or world.drift is not None:
        return None
    estimator = world.estimator
    if estimator is None:
        return (None, False) if world.feed is None else None
    if type(estimator) is not DisturbanceObserver or estimator.native is None:
        return None
    feed = world.feed
    if feed is None:
        return estimator.native, False
    if getattr(feed, "__self__", None) is not controller or getattr(feed, "__func__", None) is not \
            type(controller).set_disturbance:  # which runs_own_update says is NMPCController's
        return None
    return estimator.native, bool(controller.offset_free)


class PeriodLoop:
    """The periods of one run in C (see the module's notes); made by :meth:`of`.

    Notes
    -----
    Between two calls of :meth:`run` the Python loop may make periods of its
    own; every call takes what the controller holds then (:meth:`NMPCController.held`)
    and the plant's time, and hands them back.  Not thread-safe.
    """

    def __init__(self, function, plan, controller, plant, world, rec, after, observer, offset_free: bool,
                 calls) -> None:
        from odin_cosim.control.controller import STATUS_OK

        self._function = function
        self._controller, self._plant, self._world, self._rec, self._after = controller, plant, world, rec, after
        self._h = plan.h
        self._lo = np.ascontiguousarray(plan.lo, dtype=float).copy()
        self._hi = np.ascontiguousarray(plan.hi, dtype=float).copy()
        self._x = np.zeros(12)
        self._u_ref, self._u_prev, self._tau_d = np.zeros(8), np.zeros(8), np.zeros(6)
        self._u_hover = np.array(controller.u_hover, dtype=float)
        step, solver = controller.update_in_one_call()
        update = step.entry()
        self._in_w_prev, self._thrust, self._ref = update.w_prev, update.thrust, update.ref
        reference_call, e_pinv = controller.offset_free_reference_entry()
        goal = ctypes.c_double * 3
        if STATUS_OK not in rec.status_names:
            rec.status_names.append(STATUS_OK)
        self._keep = (step, observer, calls)  # the C reads their memory
        s = self._s = _Periods(
            n_steps=plan.n_steps, ratio=plan.ratio, h=plan.h, lo=_address(self._lo), hi=_address(self._hi),
            stop_at_goal=int(plan.stop_at_goal), goal=goal(*np.asarray(plan.goal, dtype=float)[:3]),
            tolerance=float(plan.goal_tolerance),
            reference_end=float(plan.reference_end) if plan.reference_end is not None else float("inf"),
            states=_address(rec.states), commands=_address(rec.commands), refs=_address(rec.refs),
            estimates=_address(rec.estimates), nav_error=_address(rec.nav_error) if world is not None else None,
            solve_ms=_address(rec.solve_ms), status_index=_address(rec.status_index),
            ok_code=rec.status_names.index(STATUS_OK), after=_address(after),
            update=update.update, update_call=update.call, in_x=_address(update.x), in_u_ref=_address(update.u_ref),
            in_u_prev=_address(update.u_prev), in_tau_d=_address(update.tau_d), in_w_prev=_address(update.w_prev),
            run=_address(update.run), w=_address(update.w), thrust=_address(update.thrust),
            u_applied=_address(update.u_applied), ref=_address(update.ref), max_iter=float(solver.max_iter),
            n_w=update.w.size, u_ref=_address(self._u_ref), u_prev=_address(self._u_prev), tau_d=_address(self._tau_d),
            offset_free=int(offset_free), reference=reference_call, e_pinv=e_pinv, u_hover=_address(self._u_hover),
            fmi_version=calls.fmi_version, set_real=calls.set_real, do_step=calls.do_step, get_real=calls.get_real,
            instance=calls.instance, advance=calls.advance, vr_thrust=ctypes.addressof(calls.vr_thrust),
            vr_state=ctypes.addressof(calls.vr_state), n_vr=len(calls.vr_state),
            thrust_buf=ctypes.addressof(calls.thrust_buf), time=ctypes.addressof(calls.time_cell))
        if observer is not None:
            s.observer, s.measured, s.commanded, s.observer_d = observer.entry()
        self._address = ctypes.addressof(s)
        self._x_address = _address(self._x)

    @classmethod
    def of(cls, plan, controller, plant, world, hooks, rec, after: np.ndarray) -> PeriodLoop | None:
        """The period loop of a run, or None where its periods are not all the C's to make: ``hooks`` (sonar,
        faults, delay), a world with sensors or drift, another controller than our NMPC with the fast solver's
        update in one call, another plant than the ODIN FMU through :class:`~odin_cosim.fmu.plant.Plant`'s own
        calls, or no compiler."""
        from odin_cosim.control.controller import runs_own_update
        from odin_cosim.fmu.plant import Plant

        if hooks is not None or not isinstance(plant, Plant):
            return None
        if not runs_own_update(controller) or controller.update_in_one_call() is None \
                or controller.offset_free_reference_entry() is None:
            return None
        if not (after.flags.c_contiguous and after.dtype == np.float64 and after.shape == (plan.ratio, 12)):
            return None
        observed = _observer_of(world, controller)
        if observed is None:
            return None
        calls = plant.period_calls()
        if calls is None:
            return None
        function = _periods_function()
        if function is None:
            return None
        return cls(function, plan, controller, plant, world, rec, after, *observed, calls)

    def ready(self) -> bool:
        """Whether the controller's next update is the C's to make (:meth:`NMPCController.next_update_in_c`)."""
        return self._controller.next_update_in_c() is not None

    def run(self, k: int, x: np.ndarray, max_periods: int) -> int:
        """Periods from step ``k`` and the state ``x`` there, at most ``max_periods``; a ``PERIODS_*`` code.

        Afterwards :attr:`k` is the step it stopped at (the first of the period it handed back), :meth:`state`
        the state there, :attr:`accepted` the updates it accepted (their rows are written, their statuses are
        ``ok``), and the controller, the plant's time and the world hold what the Python loop's periods would
        have left.
        """
        s, controller, plant = self._s, self._controller, self._plant
        u_ref, u_prev, tau_d, w = controller.held()
        self._u_ref[:], self._u_prev[:], self._tau_d[:] = u_ref, u_prev, tau_d
        self._in_w_prev[:] = w
        self._x[:] = x
        s.k = k
        plant.lend_time()
        code = self._function(self._address, self._x_address, max_periods)
        plant.take_time()
        accepted = s.accepted
        controller.continue_after_c(self._u_ref, self._u_prev, self._tau_d, accepted > 0)
        if accepted:
            self._rec.statuses.extend([self._rec.status_names[s.ok_code]] * accepted)
            self._rec.prep_ms.extend([0.0] * accepted)
            if self._world is not None and s.periods:  # World.plant_steps of the last whole period
                last = (s.k - 1) // s.ratio * s.ratio
                self._world.plant_steps(last * self._h, self._h, self._after[: s.k - last])
        return code

    @property
    def ok_code(self) -> int:
        """The rows' status code of an accepted update (``ok``)."""
        return int(self._s.ok_code)

    @property
    def last_update_step(self) -> int:
        """The step of the last update the last :meth:`run` accepted."""
        return int(self._s.last_k)

    @property
    def k(self) -> int:
        """The step the last :meth:`run` stopped at."""
        return int(self._s.k)

    @property
    def accepted(self) -> int:
        """The updates the last :meth:`run` made and accepted."""
        return int(self._s.accepted)

    @property
    def periods(self) -> int:
        """The whole periods (update, thrust, rows and steps) the last :meth:`run` made."""
        return int(self._s.periods)

    @property
    def controller_s(self) -> float:
        """Wall time (s) of the last :meth:`run` in the observer and the updates (the Python loop's ``controller_s``)."""
        return float(self._s.controller_s)

    @property
    def update_ms(self) -> float:
        """Wall time (ms) of the last update's call."""
        return float(self._s.update_ms)

    @property
    def update_code(self) -> int:
        """The ``UPDATE_*`` code of the update not accepted (:data:`PERIODS_PENDING`)."""
        return int(self._s.update_code)

    @property
    def status(self) -> int:
        """The status of the FMU call that stopped it (:data:`PERIODS_THRUST`, :data:`PERIODS_PLANT`)."""
        return int(self._s.status)

    @property
    def failed_call(self) -> int:
        """Which plant call stopped it (:data:`PERIODS_PLANT`): 1 the step, 2 the read of the states."""
        return int(self._s.failed_call)

    @property
    def made(self) -> int:
        """The plant steps made of the period it handed back (:data:`PERIODS_PLANT`)."""
        return int(self._s.made)

    def state(self) -> np.ndarray:
        """The state at :attr:`k` (a copy)."""
        return self._x.copy()

    def thrust(self) -> np.ndarray:
        """The last accepted update's thrust (a copy)."""
        return self._thrust.copy()

    def reference(self) -> np.ndarray:
        """The last accepted update's reference pose (a copy)."""
        return self._ref[0].copy()
