"""The ODIN plant FMU as a Co-Simulation slave for the master loop.

:class:`Plant` is the Co-Simulation interface on an
:class:`~odin_cosim.fmu.instance.FMUInstance` (which loads the FMU through
fmpy, captures its log and checks every status), FMI 2.0
(:class:`~fmpy.fmi2.FMU2Slave`) or 3.0 (:class:`~fmpy.fmi3.FMU3Slave`, with the
call roles filled by :mod:`odin_cosim.fmu._plant3`).  Value references
are looked up once; the per-step path (:meth:`Plant.step`, :attr:`Plant.state`,
:meth:`Plant.set_thrust`) calls the FMU's ``fmi2DoStep``/``fmi2GetReal``/
``fmi2SetReal`` (``fmi3DoStep``/``fmi3GetFloat64``/``fmi3SetFloat64``)
directly through ctypes with pre-built arrays, so the
overhead per communication step stays in microseconds.  Every FMI error
becomes :class:`odin_cosim.errors.FMUError` with the FMU's log text.

Examples
--------
>>> with Plant(params=preset("hydro")) as plant:          # doctest: +SKIP
...     plant.set_current([-0.1, 0.0, 0.0])
...     plant.set_thrust(np.full(8, 2.0))
...     for _ in range(100):
...         plant.step(0.01)
...     x = plant.state
"""

from __future__ import annotations

import ctypes
import functools
import logging
import math
import weakref
from typing import NamedTuple
from pathlib import Path

import numpy as np
from fmpy.fmi2 import fmi2FMUstate

from odin_cosim.caches import helper_cache_root
from odin_cosim.compiler import cached_library, optional_function
from odin_cosim.errors import FMUError, InputError
from odin_cosim.fmu.instance import CO_SIMULATION, Calls, Closable, FMUInstance, closed_call, shared_unzipped
from odin_cosim.fmu.interface import PlantInterface, check_plant_fmu
from odin_cosim.model.dynamics import N_CURRENT, N_STATES, N_THRUSTERS
from odin_cosim.model.parameters import PARAMETER_NAMES, VehicleParameters

__all__ = ["Plant", "PlantInterface", "SavedState", "PeriodCalls"]

_LOG = logging.getLogger(__name__)
_ODIN_TIME_VR = 0  # the ODIN FMU leaves its independent variable implicit; its C code answers vr 0

_Real12 = ctypes.c_double * N_STATES
_Real8 = ctypes.c_double * N_THRUSTERS
_Real3 = ctypes.c_double * N_CURRENT


_LOOP_SOURCE = Path(__file__).with_name("plant_loop.c")
_LOOP_FLAGS = ("-O2", "-fPIC", "-shared", "-std=c99")
_INT_P = ctypes.POINTER(ctypes.c_int)
_DOUBLE_P = ctypes.POINTER(ctypes.c_double)


@functools.lru_cache(maxsize=None)
def _stepping_loop():
    """``odin_plant_advance`` of ``plant_loop.c`` (compiled once into ``OTHERS/plant-loop``), or None where the
    compiler fails: :meth:`Plant.advance` then makes its calls from Python (the same calls, slower)."""
    return optional_function(
        lambda: cached_library(_LOOP_SOURCE, helper_cache_root() / "plant-loop", "odin_plant_loop", _LOOP_FLAGS,
                               what="building the plant's stepping loop"),
        "odin_plant_advance",
        [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, _DOUBLE_P, ctypes.c_double, ctypes.c_int,
         ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p, _INT_P, _INT_P],
        ctypes.c_int, what="the plant's stepping loop in C", instead="the steps are made from Python", log=_LOG)


class PeriodCalls(NamedTuple):
    """What the master's period loop in C needs to make a plant's calls itself (:meth:`Plant.period_calls`)."""

    fmi_version: int
    set_real: int
    """Address of the raw ``fmi2SetReal`` / ``fmi3SetFloat64``."""
    do_step: int
    """Address of the raw ``fmi2DoStep`` / ``fmi3DoStep``."""
    get_real: int
    """Address of the raw ``fmi2GetReal`` / ``fmi3GetFloat64``."""
    instance: object
    """The FMU instance (its component pointer)."""
    advance: int
    """Address of ``odin_plant_advance`` (``plant_loop.c``)."""
    vr_thrust: ctypes.Array
    vr_state: ctypes.Array
    thrust_buf: ctypes.Array
    """The thrust's buffer, which :meth:`Plant.set_thrust` fills too."""
    time_cell: ctypes.c_double
    """The plant's time while the loop steps (:meth:`Plant.lend_time`, :meth:`Plant.take_time`)."""


def _as_vector(values, n: int, what: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.shape != (n,):
        raise InputError(f"{what} must have {n} entries, got shape {arr.shape}: {values!r}")
    return arr


class SavedState:
    """A saved FMU state of a :class:`Plant` (``fmi2GetFMUstate`` / ``fmi3GetFMUState``).

    Made by :meth:`Plant.save_state`, used by :meth:`Plant.restore_state`; its
    FMU memory is freed by :meth:`Plant.discard_state`, when it is garbage
    collected, or when the plant closes.
    """

    __slots__ = ("_pointer", "time", "_finalizer", "__weakref__")

    def __init__(self, pointer: fmi2FMUstate, time: float) -> None:
        self._pointer = pointer
        self.time = time
        """Simulation time at which the state was saved (s)."""
        self._finalizer = None

    def __repr__(self) -> str:
        alive = self._pointer is not None and bool(self._pointer.value)
        return f"SavedState(time={self.time!r}, {'live' if alive else 'freed'})"


class Plant(Closable):
    """The ODIN vehicle FMU, stepped by a co-simulation master.

    Parameters
    ----------
    fmu_path : Path, optional
        The ``ODIN.fmu`` to load; default: :func:`odin_cosim.fmu.build.ensure_fmu`
        (built on demand).
    params : VehicleParameters, optional
        Physical parameters of the plant; default the ``paper`` preset.
    rk4_step : float
        Internal RK4 sub-step of the FMU (s), > 0.
    initial_state : array_like (12,), optional
        Initial ``[x, y, z, phi, theta, psi, u, v, w, p, q, r]``; default zeros.
    logger : logging.Logger, optional
        Receives the FMU's log messages (errors at ERROR, others at DEBUG);
        default the ``odin_cosim.fmu.plant`` logger.
    interface : PlantInterface, optional
        A user's own Co-Simulation FMU: its names for the thrust, current and
        state variables, and the parameters set on it by name (checked by
        :func:`~odin_cosim.fmu.interface.check_plant_fmu`).  Then ``params``
        must be None and ``rk4_step`` is not set on it.  Default: the ODIN FMU,
        all 33 parameters and ``rk4_step`` set.
    fmi_version : {None, 2, 3}
        The FMI version of the FMU.  Without ``fmu_path`` it picks the built
        FMU (``ODIN.fmu`` for None or 2, ``ODIN3.fmu`` for 3, see
        :func:`odin_cosim.fmu.build.default_fmu_path`); with ``fmu_path``,
        None takes the version of that file and 2 or 3 must match it.

    Raises
    ------
    InputError
        A bad argument (wrong shape, non-finite, ``rk4_step <= 0``), or an
        FMU that does not fit ``interface`` (naming the variable).
    FMUError
        The FMU could not be loaded or rejected the values (message from its log).

    Notes
    -----
    Inputs are held constant over a communication step.  The thrust is
    saturated inside the plant at ``params.thrust_max``.  After an
    :class:`FMUError` from :meth:`step` the FMU is in its error state: call
    :meth:`restore_state` or :meth:`reset` to go on.
    """

    def __init__(
        self,
        fmu_path: Path | None = None,
        params: VehicleParameters | None = None,
        *,
        rk4_step: float = 0.01,
        initial_state=None,
        logger: logging.Logger | None = None,
        interface: PlantInterface | None = None,
        fmi_version: int | None = None,
    ) -> None:
        if fmi_version is not None and (isinstance(fmi_version, bool) or fmi_version not in (2, 3)):
            raise InputError(f"fmi_version={fmi_version!r} must be None, 2 or 3")
        if interface is not None and not isinstance(interface, PlantInterface):
            raise InputError(f"interface must be a PlantInterface, got {type(interface).__name__}")
        if interface is not None and params is not None:
            raise InputError("params (VehicleParameters) apply to the ODIN FMU only; give a user FMU's "
                             "parameters in interface.parameters")
        if params is not None and not isinstance(params, VehicleParameters):
            raise InputError(f"params must be VehicleParameters, got {type(params).__name__}: {params!r}")
        if not (isinstance(rk4_step, (int, float)) and math.isfinite(rk4_step) and rk4_step > 0):
            raise InputError(f"rk4_step={rk4_step!r} must be a finite number > 0")
        if logger is not None and not isinstance(logger, logging.Logger):
            raise InputError(f"logger must be a logging.Logger, got {type(logger).__name__}")
        self._initial_state = (
            np.zeros(N_STATES) if initial_state is None else _as_vector(initial_state, N_STATES, "initial_state")
        )
        if not np.all(np.isfinite(self._initial_state)):
            raise InputError(f"initial_state must be finite, got {self._initial_state.tolist()}")
        if fmu_path is None:
            from odin_cosim.fmu.build import ensure_fmu

            fmu_path = ensure_fmu(2 if fmi_version is None else fmi_version)
        self.fmu_path = Path(fmu_path)
        """The FMU file this plant runs."""
        if not self.fmu_path.is_file():
            raise InputError(f"FMU {str(self.fmu_path)!r} does not exist")
        self.params = None if interface is not None else (params if params is not None else VehicleParameters())
        """The ODIN plant's current physical parameters (None for a user FMU)."""
        self.rk4_step = float(rk4_step)
        """The FMU's internal RK4 step (s)."""
        self.interface = interface
        """The user FMU's variable names (None: the ODIN FMU)."""
        if interface is not None:
            check_plant_fmu(self.fmu_path, interface)
        self._saved: weakref.WeakSet[SavedState] = weakref.WeakSet()
        self._instance: FMUInstance | None = None
        self.fmi_version = fmi_version
        """The FMI version of the FMU: 2 or 3 (read from the file when not given)."""
        self._calls: Calls | None = None
        self._component = None
        self._doStep = self._getReal = self._setReal = closed_call
        self._loop = None
        self._time = 0.0
        self._current = np.zeros(N_CURRENT)
        try:
            self._open(logger if logger is not None else _LOG)
            self.reset()
        except BaseException:
            self.close()
            raise

    # -- set-up -------------------------------------------------------------------------------

    def _open(self, logger: logging.Logger) -> None:
        inst = self._instance = FMUInstance(self.fmu_path, CO_SIMULATION, instance_name="odin_plant",
                                            logger=logger, fmi_version=self.fmi_version,
                                            unzipped=shared_unzipped(self.fmu_path))
        self.fmi_version = inst.fmi_version
        names = self.interface or PlantInterface()
        self._vr_state = (ctypes.c_uint * N_STATES)(*inst.value_references(names.state, "state output"))
        self._vr_thrust = (ctypes.c_uint * N_THRUSTERS)(*inst.value_references(names.thrust, "thrust input"))
        self._vr_current = (ctypes.c_uint * N_CURRENT)(*inst.value_references(names.current, "current input"))
        parameters = (*PARAMETER_NAMES, "rk4_step") if self.interface is None else [n for n, _ in names.parameters]
        self._vr_params = (ctypes.c_uint * len(parameters))(*inst.value_references(parameters, "parameter"))
        self._vr_time = self._time_reference(inst)
        self._state_buf = _Real12()
        self._state_view = np.ctypeslib.as_array(self._state_buf)
        self._thrust_buf = _Real8()
        self._thrust_view = np.ctypeslib.as_array(self._thrust_buf)
        self._current_buf = _Real3()
        self._time_buf = (ctypes.c_double * 1)()
        if inst.fmi_version == 3:
            from odin_cosim.fmu._plant3 import Calls3

            self._calls = Calls3(inst.dll)  # the FMI 3.0 functions behind the FMI 2.0 signatures
        else:
            self._calls = inst.calls
        self._component = inst.component
        calls = self._calls  # the hot path calls the ctypes functions directly (FMI 3.0: one adapter)
        self._doStep = calls.do_step
        self._getReal = calls.get_real
        self._setReal = calls.set_real
        self._loop = self._stepping_loop_arguments(inst, calls)

    def _stepping_loop_arguments(self, inst: FMUInstance, calls: Calls):
        """What :meth:`advance`'s loop in C needs of this instance (its raw FMI functions, the time cell, the
        status cells), or None: no compiled loop, or no ``do_step``/``get_real`` in the binary."""
        loop = _stepping_loop()
        do_step = getattr(inst.dll, calls.names["do_step"], None)
        get_real = getattr(inst.dll, calls.names["get_real"], None)
        if loop is None or do_step is None or get_real is None:
            return None
        return (loop, int(inst.fmi_version), ctypes.cast(do_step, ctypes.c_void_p), ctypes.cast(get_real, ctypes.c_void_p),
                ctypes.c_double(), ctypes.c_int(), ctypes.c_int())

    @staticmethod
    def _time_reference(inst: FMUInstance):
        """The value reference that answers the FMU's time: its independent variable, or ODIN's vr 0."""
        for v in inst.model_description.modelVariables:
            if v.causality == "independent":
                return (ctypes.c_uint * 1)(v.valueReference)
        if (inst.model_description.generationTool or "").startswith("odin-cosim"):
            return (ctypes.c_uint * 1)(_ODIN_TIME_VR)
        return None

    def _check(self, function: str, status: int) -> None:
        if self._instance is None or self._component is None:
            raise FMUError(f"{function}: the plant is closed")
        self._instance.check(function, status, where=f" at t={self._time!r}")

    def _require_open(self) -> None:
        if self._component is None:
            raise FMUError("the plant is closed")

    # -- lifecycle --------------------------------------------------------------------------

    def reset(self, state=None, params: VehicleParameters | None = None) -> None:
        """Re-initialize the FMU at t = 0.

        Parameters
        ----------
        state : array_like (12,), optional
            New initial state; default the ``initial_state`` given at construction.
        params : VehicleParameters, optional
            New physical parameters; default the current :attr:`params`.

        Notes
        -----
        The thrust is zeroed; the current keeps the value last set (it belongs
        to the environment, not to the vehicle).
        """
        self._require_open()
        x0 = self._initial_state if state is None else _as_vector(state, N_STATES, "state")
        if not np.all(np.isfinite(x0)):
            raise InputError(f"state must be finite, got {x0.tolist()}")
        if params is not None and not isinstance(params, VehicleParameters):
            raise InputError(f"params must be VehicleParameters, got {type(params).__name__}: {params!r}")
        if params is not None and self.interface is not None:
            raise InputError("params (VehicleParameters) apply to the ODIN FMU only, not to a user FMU")
        p = self.params if params is None else params
        c = self._component
        calls = self._calls
        set_real = calls.names["set_real"]
        self._check(calls.names["reset"], calls.reset(c))
        if self.interface is None:
            values = (ctypes.c_double * len(self._vr_params))(*p.to_vector(), self.rk4_step)
        else:
            values = (ctypes.c_double * len(self._vr_params))(*[v for _, v in self.interface.parameters])
        if len(values):
            self._check(f"{set_real}(parameters)", self._setReal(c, self._vr_params, len(values), values))
        x_buf = _Real12(*x0)
        self._check(f"{set_real}(states)", self._setReal(c, self._vr_state, N_STATES, x_buf))
        self._thrust_view[:] = 0.0
        self._check(f"{set_real}(thrust)", self._setReal(c, self._vr_thrust, N_THRUSTERS, self._thrust_buf))
        self._current_buf[:] = self._current.tolist()
        self._check(f"{set_real}(current)", self._setReal(c, self._vr_current, N_CURRENT, self._current_buf))
        for name, call in calls.initialization(c):
            self._check(name, call())
        self.params = p
        self._time = 0.0

    def close(self) -> None:
        """Free the FMU instance and its saved states (idempotent); the FMU's unpacked files are this process's
        one extraction of it (:func:`~odin_cosim.fmu.instance.shared_unzipped`), removed at exit."""
        self._doStep = self._getReal = self._setReal = closed_call
        self._loop = None
        if self._component is not None:
            for token in list(self._saved):
                self._free_token(token)
        self._component = None
        if self._instance is not None:
            self._instance.close()

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self._component is None

    def __repr__(self) -> str:
        return f"Plant({str(self.fmu_path)!r}, t={self._time!r}, {'closed' if self.closed else 'open'})"

    # -- hot path ---------------------------------------------------------------------------

    def set_thrust(self, u) -> None:
        """Set the 8 thruster forces (N); held until the next call.

        Raises
        ------
        InputError
            ``u`` does not have 8 entries.
        FMUError
            A non-finite force (the FMU names the thruster).
        """
        arr = np.asarray(u, dtype=float)
        if arr.shape != (N_THRUSTERS,):
            raise InputError(f"thrust must have {N_THRUSTERS} entries, got shape {arr.shape}: {u!r}")
        self._thrust_view[:] = arr
        status = self._setReal(self._component, self._vr_thrust, N_THRUSTERS, self._thrust_buf)
        if status:
            self._check(f"{self._calls.names['set_real']}(thrust)", status)

    def set_current(self, v_c) -> None:
        """Set the ocean current velocity (m/s, inertial frame, 3 entries)."""
        self._require_open()
        arr = _as_vector(v_c, N_CURRENT, "current")
        self._current_buf[:] = arr.tolist()
        self._check(f"{self._calls.names['set_real']}(current)",
                    self._setReal(self._component, self._vr_current, N_CURRENT, self._current_buf))
        self._current = arr.copy()

    def step(self, h: float) -> None:
        """Advance the plant by the communication step ``h`` (s, > 0).

        Raises
        ------
        InputError
            ``h`` is not a finite number > 0.
        FMUError
            The step failed (e.g. the state became non-finite); the FMU is then
            in its error state, see the class notes.
        """
        if not 0.0 < h < math.inf:
            raise InputError(f"step size h={h!r} must be a finite number > 0")
        status = self._doStep(self._component, self._time, h, 1)
        if status:
            self._check(self._calls.names["do_step"], status)
        self._time += h

    def advance(self, h: float, states: np.ndarray) -> tuple[int, FMUError | None]:
        """Take ``len(states)`` steps of ``h`` (s), writing the state after each into the rows of ``states``.

        :meth:`step` then :attr:`state`, repeated, in one call (the master's
        loop between two control updates).

        Parameters
        ----------
        h : float
            The communication step (s), > 0.
        states : numpy.ndarray
            (n, 12), written in place: row ``i`` is the state after step ``i``.

        Returns
        -------
        (int, FMUError or None)
            The steps made, and the error of the step that failed (None when all ``n`` were made); the
            rows after the last step made are not written.  A KeyboardInterrupt (Ctrl-C) propagates with
            ``steps_made``, the rows written before it.
        """
        if not 0.0 < h < math.inf:
            raise InputError(f"step size h={h!r} must be a finite number > 0")
        try:
            return self._advance(h, states)
        except KeyboardInterrupt as exc:  # Ctrl-C: the caller keeps the rows of the steps made before it
            exc.steps_made = getattr(self, "_steps_made", 0)
            raise

    def _advance(self, h: float, states: np.ndarray) -> tuple[int, FMUError | None]:
        cls = type(self)
        self._steps_made = 0
        if cls.step is not _OWN_STEP or cls.state is not _OWN_STATE:  # a subclass's (or a test's) own step or state
            for i in range(len(states)):
                try:
                    self.step(h)
                    states[i] = self.state
                except FMUError as exc:
                    return i, exc
                self._steps_made = i + 1
            return len(states), None
        if self._loop is not None and states.flags.c_contiguous and states.dtype == np.float64 \
                and states.shape[1:] == (len(self._vr_state),):
            return self._advance_in_c(h, states)
        do_step, get_real, component = self._doStep, self._getReal, self._component
        vr, buf, view = self._vr_state, self._state_buf, self._state_view
        names = self._calls.names
        for i in range(len(states)):
            status = do_step(component, self._time, h, 1)
            if status:
                try:
                    self._check(names["do_step"], status)
                except FMUError as exc:
                    return i, exc
            self._time += h
            status = get_real(component, vr, N_STATES, buf)
            if status:
                try:
                    self._check(f"{names['get_real']}(states)", status)
                except FMUError as exc:
                    return i, exc
            states[i] = view
            self._steps_made = i + 1
        return len(states), None

    def _advance_in_c(self, h: float, states: np.ndarray, made: int = 0,
                      stopped: tuple[int, int] | None = None) -> tuple[int, FMUError | None]:
        """:meth:`_advance`'s loop made by ``plant_loop.c``: the same calls in the same order, one ctypes crossing
        per period; a call that returns other than OK is checked here as the loop in Python checks it.  ``made``
        steps may have been made already, the last call having returned ``stopped`` (status, which call: 1 the
        step, 2 the read of the states; :meth:`advance_from`)."""
        loop, version, do_step, get_real, time_cell, status, failed_call = self._loop
        names = self._calls.names
        n, n_vr, vr, component = len(states), len(self._vr_state), self._vr_state, self._component
        row_bytes = states.strides[0]
        base = states.ctypes.data
        i = made
        self._steps_made = i
        while i < n:
            if stopped is None:
                time_cell.value = self._time
                made = loop(version, do_step, get_real, component, time_cell, h, n - i, vr, n_vr,
                            base + i * row_bytes, status, failed_call)
                self._time = time_cell.value
                i += made
                self._steps_made = i
                if i == n:
                    break
                code, call = status.value, failed_call.value
            else:
                (code, call), stopped = stopped, None
            try:  # a warning is logged and the period goes on; an error ends it
                if call == 1:
                    self._check(names["do_step"], code)
                    self._time += h
                    self._check(f"{names['get_real']}(states)", self._getReal(component, vr, n_vr, self._state_buf))
                    states[i] = self._state_view
                else:
                    self._check(f"{names['get_real']}(states)", code)
            except FMUError as exc:
                return i, exc
            i += 1
            self._steps_made = i
        return n, None

    # -- the master's period loop in C (odin_cosim.cosim.period_loop) -----------------------

    def period_calls(self) -> PeriodCalls | None:
        """What the master's period loop in C needs to make this plant's calls itself; None where :meth:`advance`
        would not use the stepping loop in C (a subclass's own step, state, set_thrust or advance, no compiled
        loop)."""
        cls = type(self)
        if self._loop is None or self._component is None or cls.step is not _OWN_STEP or cls.state is not _OWN_STATE \
                or cls.set_thrust is not _OWN_SET_THRUST or cls.advance is not _OWN_ADVANCE:
            return None
        set_real = getattr(self._instance.dll, self._calls.names["set_real"], None)
        if set_real is None:
            return None
        loop, version, do_step, get_real, time_cell, _, _ = self._loop
        return PeriodCalls(version, ctypes.cast(set_real, ctypes.c_void_p).value, do_step.value, get_real.value,
                           self._component, ctypes.cast(loop, ctypes.c_void_p).value, self._vr_thrust, self._vr_state,
                           self._thrust_buf, time_cell)

    def lend_time(self) -> None:
        """Before the period loop's steps: the plant's time into the cell it advances (:meth:`period_calls`)."""
        self._loop[4].value = self._time

    def take_time(self) -> None:
        """After the period loop's steps: the time its cell holds."""
        self._time = self._loop[4].value

    def check_thrust_status(self, status: int) -> None:
        """The status the period loop's ``set_real`` of the thrust returned, checked as :meth:`set_thrust` checks
        its own (a warning is logged, an error raises FMUError)."""
        self._check(f"{self._calls.names['set_real']}(thrust)", status)

    def advance_from(self, h: float, states: np.ndarray, made: int, status: int, failed_call: int) -> tuple[int, FMUError | None]:
        """The rest of an :meth:`advance` of ``len(states)`` steps whose first ``made`` the period loop made, its
        last call having returned ``status`` (``failed_call`` 1: the step, 2: the read of the states after it)."""
        try:
            return self._advance_in_c(h, states, made, (status, failed_call))
        except KeyboardInterrupt as exc:  # Ctrl-C: the caller keeps the rows of the steps made before it
            exc.steps_made = getattr(self, "_steps_made", 0)
            raise

    @property
    def state(self) -> np.ndarray:
        """The 12 states ``[x, y, z, phi, theta, psi, u, v, w, p, q, r]`` (a fresh array)."""
        status = self._getReal(self._component, self._vr_state, N_STATES, self._state_buf)
        if status:
            self._check(f"{self._calls.names['get_real']}(states)", status)
        return self._state_view.copy()

    @property
    def time(self) -> float:
        """Simulation time of the plant (s)."""
        return self._time

    # -- FMU state --------------------------------------------------------------------------

    def _read_time(self, fallback: float | None = None) -> float:
        if self._vr_time is None:
            if fallback is None:
                raise FMUError(f"{self.fmu_path}: the FMU declares no independent variable, so its time cannot "
                               "be read after restoring a serialized state")
            return fallback
        self._check(f"{self._calls.names['get_real']}(time)",
                    self._getReal(self._component, self._vr_time, 1, self._time_buf))
        return float(self._time_buf[0])

    def save_state(self) -> SavedState:
        """Save the complete FMU state (``fmi2GetFMUstate`` / ``fmi3GetFMUState``) for :meth:`restore_state`."""
        self._require_open()
        pointer = fmi2FMUstate()
        calls = self._calls
        self._check(calls.names["get_state"], calls.get_state(self._component, ctypes.byref(pointer)))
        token = SavedState(pointer, self._time)
        token._finalizer = weakref.finalize(token, Plant._free_pointer, weakref.ref(self), pointer)
        token._finalizer.atexit = False
        self._saved.add(token)
        return token

    def restore_state(self, token: SavedState) -> None:
        """Go back to a state saved by :meth:`save_state` of this plant (also leaves the error state)."""
        self._require_open()
        if not isinstance(token, SavedState) or token not in self._saved or not token._pointer.value:
            raise InputError(f"{token!r} is not a live saved state of this plant")
        self._check(self._calls.names["set_state"], self._calls.set_state(self._component, token._pointer))
        self._time = self._read_time(fallback=token.time)

    def discard_state(self, token: SavedState) -> None:
        """Free the FMU memory of a saved state now (it is freed on garbage collection otherwise)."""
        if isinstance(token, SavedState) and token in self._saved:
            self._free_token(token)

    def _free_token(self, token: SavedState) -> None:
        if token._finalizer is not None:
            token._finalizer.detach()
        self._saved.discard(token)
        Plant._free_pointer(weakref.ref(self), token._pointer)

    @staticmethod
    def _free_pointer(plant_ref, pointer: fmi2FMUstate) -> None:
        plant = plant_ref()
        if plant is None or plant._component is None or not pointer.value:
            return
        plant._calls.free_state(plant._component, ctypes.byref(pointer))

    def serialize_state(self) -> bytes:
        """The complete FMU state as bytes (``fmi2SerializeFMUstate`` / ``fmi3SerializeFMUState``).

        For :meth:`deserialize_state`.
        """
        self._require_open()
        calls = self._calls
        names = calls.names
        c = self._component
        pointer = fmi2FMUstate()
        self._check(names["get_state"], calls.get_state(c, ctypes.byref(pointer)))
        try:
            size = ctypes.c_size_t()
            self._check(names["state_size"], calls.state_size(c, pointer, ctypes.byref(size)))
            buf = ctypes.create_string_buffer(size.value)
            self._check(names["serialize"], calls.serialize(c, pointer, buf, size.value))
            return buf.raw
        finally:
            calls.free_state(c, ctypes.byref(pointer))

    def deserialize_state(self, data: bytes) -> None:
        """Restore a state made by :meth:`serialize_state` (of any plant built from the same FMU)."""
        self._require_open()
        if not isinstance(data, (bytes, bytearray)):
            raise InputError(f"serialized state must be bytes, got {type(data).__name__}")
        calls = self._calls
        names = calls.names
        c = self._component
        pointer = fmi2FMUstate()
        buf = ctypes.create_string_buffer(bytes(data), len(data))
        self._check(names["deserialize"], calls.deserialize(c, buf, len(data), ctypes.byref(pointer)))
        try:
            self._check(names["set_state"], calls.set_state(c, pointer))
        finally:
            calls.free_state(c, ctypes.byref(pointer))
        self._time = self._read_time()


_OWN_STEP = Plant.step
_OWN_STATE = Plant.__dict__["state"]
"""Plant's own :meth:`~Plant.step` and :attr:`~Plant.state`: :meth:`Plant.advance` calls the FMU directly only with these."""
_OWN_SET_THRUST = Plant.set_thrust
_OWN_ADVANCE = Plant.advance
"""And its own :meth:`~Plant.set_thrust` and :meth:`~Plant.advance`: the master's period loop makes their calls only
with these (:meth:`Plant.period_calls`)."""
