"""The per-update arithmetic of :class:`~odin_cosim.control.controller.NMPCController` in C.

Around its compiled solver the Python controller makes about a hundred numpy
calls per update, each microseconds of interpreter for a few floating-point
operations.  The controller FMU (``fmus/odin_nmpc``) does the same work in C;
this module compiles that C once into the helper cache and calls it through
:mod:`ctypes`, so that the Python controller and the exported FMU compute
alike:

* :class:`ReferenceHorizon` (``planning.c`` over ``ppoly.c``): the reference
  poses of a horizon, from the reference path's own spline tables;
* :class:`SolveInputs` (``planning.c``): what an update computes before its
  solve -- the OCP's parameter vector (the nearest obstacles in its slots, the
  terminal target), the shifted warm start and the clearance rows in reach;
* :class:`Actuation` (``actuation.c``): what it computes after -- the
  saturation, the APF's body force and the thruster allocation;
* :class:`UpdateStep` (``planning.c``): all of these and the fast solver's
  driver call in one, for the update where nothing goes wrong;
* :class:`ObserverStep` (``observer.c``): the disturbance observer of
  offset-free control, around its generated prediction.

The C follows the Python operation by operation; where numpy's matrix
products sum in another order (BLAS) the commands differ by round-off
(``tests/test_controller_native.py`` bounds it).  Where no compiler works, the
controller keeps its numpy code, with one warning.
"""

from __future__ import annotations

import ctypes
import functools
import logging
from pathlib import Path
from typing import NamedTuple

import numpy as np

from odin_cosim.caches import helper_cache_root
from odin_cosim.compiler import CompilerError, cached_library

__all__ = ["nmpc_sources_dir", "controller_library", "controller_library_path", "ReferenceHorizon", "SolveInputs",
           "Actuation", "UpdateStep", "UpdateEntry", "ObserverStep", "UPDATE_ACCEPTED", "UPDATE_BAD_INPUT", "UPDATE_NOT_SOLVED", "UPDATE_NON_FINITE_CONTROL",
           "UPDATE_DRIVER_ERROR"]

LOG = logging.getLogger(__name__)

_PACKAGE_DIR = Path(__file__).resolve().parents[1]
SOURCE_CANDIDATES = (_PACKAGE_DIR.parent / "fmus" / "odin_nmpc", _PACKAGE_DIR / "exchange" / "csrc_nmpc")
"""Where the controller FMU's hand-written C is: the checkout's ``fmus/odin_nmpc``, else the wheel's copy."""

_FLAGS = ("-O2", "-fPIC", "-shared", "-std=c99", "-ffp-contract=off")


def nmpc_sources_dir() -> Path | None:
    """The folder of the controller FMU's hand-written C (:data:`SOURCE_CANDIDATES`), None when neither has it."""
    return next((d for d in SOURCE_CANDIDATES if (d / "controller.c").is_file()), None)


class _Apf(ctypes.Structure):
    _fields_ = [("k_rep", ctypes.c_double), ("d", ctypes.c_double), ("sensor_range", ctypes.c_double),
                ("hull_radius", ctypes.c_double), ("min_clearance", ctypes.c_double)]


class _Actuation(ctypes.Structure):
    """``NmpcActuation`` of ``actuation.h``."""

    _fields_ = [("e", ctypes.c_void_p), ("e_pinv", ctypes.c_void_p), ("lo", ctypes.c_void_p),
                ("hi", ctypes.c_void_p), ("limit", ctypes.c_double), ("known_faults", ctypes.c_int),
                ("apf_on", ctypes.c_int), ("apf", _Apf), ("centers", ctypes.c_void_p), ("radii", ctypes.c_void_p),
                ("n_obstacles", ctypes.c_int)]


class _Layout(ctypes.Structure):
    """``NmpcLayout`` of ``planning.h``."""

    _fields_ = [(name, ctypes.c_int) for name in (
        "n", "nc", "n_w", "n_p", "slots", "w_x", "w_u", "w_s", "n_s", "p_x0", "p_ref", "p_x_terminal", "p_u_ref", "p_u_prev",
        "p_centers", "p_radii", "p_v_c", "p_params", "p_tau_d", "n_params", "constraints")] + [
        (name, ctypes.c_double) for name in (
            "sample_time", "far_away", "d_safe", "clearance_margin", "obstacle_reach", "vehicle_radius")]


class _SolveInputs(ctypes.Structure):
    """``NmpcSolveInputs`` of ``planning.h``."""

    _fields_ = [("x", ctypes.c_void_p), ("ref", ctypes.c_void_p), ("u_ref", ctypes.c_void_p),
                ("u_prev", ctypes.c_void_p), ("centers", ctypes.c_void_p), ("radii", ctypes.c_void_p),
                ("n_obstacles", ctypes.c_int), ("current", ctypes.c_void_p), ("params", ctypes.c_void_p),
                ("tau_d", ctypes.c_void_p), ("w_prev", ctypes.c_void_p)]


_SOURCES = ("actuation.c", "planning.c", "observer.c", "ppoly.c")
_HEADERS = ("actuation.h", "planning.h", "observer.h", "ppoly.h")
MAX_SLOTS = 64
"""The most obstacle slots ``planning.c`` sorts into (its stack tables)."""


def controller_library_path() -> Path:
    """The library of ``actuation.c``, ``planning.c``, ``observer.c`` and ``ppoly.c``, compiled once into
    ``OTHERS/controller-kernels`` (about 0.5 s), or copied from :func:`~odin_cosim.control.codegen_cache.\
prebuilt_helpers_dir` where ``odin-cosim fmu build`` left it.

    Raises
    ------
    odin_cosim.compiler.CompilerError
        The compiler is missing or fails.
    FileNotFoundError
        The C sources are not installed.
    """
    from odin_cosim.control.codegen_cache import prebuilt_helpers_dir

    folder = nmpc_sources_dir()
    if folder is None:
        raise FileNotFoundError(f"the controller's C (controller.c) is in neither of {[str(d) for d in SOURCE_CANDIDATES]}")
    return cached_library([folder / f for f in _SOURCES], helper_cache_root() / "controller-kernels",
                          "odin_controller", _FLAGS, what="building the controller's update in C",
                          depends=[folder / f for f in _HEADERS], prebuilt=prebuilt_helpers_dir())


@functools.lru_cache(maxsize=None)
def controller_library() -> ctypes.CDLL | None:
    """:func:`controller_library_path` loaded, its functions typed; None (logged once) where it cannot be made:
    the controller then computes its update in numpy."""
    try:
        library = ctypes.CDLL(str(controller_library_path()))
        library.nmpc_actuate.argtypes = [ctypes.c_void_p] * 5
        library.nmpc_actuate.restype = ctypes.c_int
        library.nmpc_within_magnitude.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_double]
        library.nmpc_within_magnitude.restype = ctypes.c_int
        library.nmpc_all_finite.argtypes = [ctypes.c_void_p, ctypes.c_int]
        library.nmpc_all_finite.restype = ctypes.c_int
        library.nmpc_solve_inputs.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p,
                                              ctypes.c_void_p]
        library.nmpc_solve_inputs.restype = ctypes.c_int
        library.nmpc_reference_horizon.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p, ctypes.c_int,
                                                   ctypes.c_void_p]
        library.nmpc_reference_horizon.restype = None
        library.nmpc_update.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_int]
        library.nmpc_update.restype = ctypes.c_int
        library.nmpc_offset_free_reference.argtypes = [ctypes.c_void_p] * 4
        library.nmpc_offset_free_reference.restype = None
        for name in ("nmpc_observer_measured", "nmpc_observer_commanded"):
            getattr(library, name).argtypes = [ctypes.c_void_p, ctypes.c_void_p]
            getattr(library, name).restype = None
    except (CompilerError, OSError, AttributeError) as exc:  # FileNotFoundError is an OSError
        LOG.warning("the controller's update in C is not available (%s); it runs in numpy", exc)
        return None
    return library


def _pointer(a: np.ndarray) -> int:
    return a.ctypes.data


class Actuation:
    """``NMPCController._apply`` in one C call: saturation, the APF's body force, the bounded allocation.

    Parameters
    ----------
    library : ctypes.CDLL
        :func:`controller_library`.
    e_matrix, e_pinv : numpy.ndarray
        The allocation matrix E (6 x 8) and its pseudo-inverse (8 x 6).
    limit : float
        The thrust limit (N).

    Notes
    -----
    :meth:`set_apf` and :meth:`set_bounds` give the obstacles and the known
    faults' bounds (none and +-limit at first); the instance keeps every array
    the C reads.  Not thread-safe (one set of buffers).
    """

    def __init__(self, library: ctypes.CDLL, e_matrix: np.ndarray, e_pinv: np.ndarray, limit: float) -> None:
        self._function = library.nmpc_actuate
        self._e = np.ascontiguousarray(e_matrix, dtype=float).copy()
        self._e_pinv = np.ascontiguousarray(e_pinv, dtype=float).copy()
        if self._e.shape != (6, 8) or self._e_pinv.shape != (8, 6):
            raise ValueError(f"the allocation matrices are {self._e.shape} and {self._e_pinv.shape}, not (6, 8) "
                             "and (8, 6)")
        self._limit = float(limit)
        self._x = np.zeros(12)
        self._u = np.zeros(8)
        self._thrust = np.zeros(8)
        self._applied = np.zeros(8)
        self._s = _Actuation(e=_pointer(self._e), e_pinv=_pointer(self._e_pinv), limit=self._limit)
        self._args = (ctypes.addressof(self._s), _pointer(self._x), _pointer(self._u), _pointer(self._thrust),
                      _pointer(self._applied))
        self.finite = True
        """Whether the move and the thrust of the last call were finite (the saturation would hide an inf)."""
        self._reference = library.nmpc_offset_free_reference
        self._hover, self._tau_d = np.zeros(8), np.zeros(6)
        self.set_bounds(None, None)
        self.set_apf(None)

    def reference_entry(self) -> tuple[int, int]:
        """(the address of ``nmpc_offset_free_reference``, of the pseudo-inverse it takes): for a caller in C."""
        return ctypes.cast(self._reference, ctypes.c_void_p).value, _pointer(self._e_pinv)

    def offset_free_reference(self, u_hover, tau_d) -> np.ndarray:
        """``u_hover - E^+ tau_d`` (a new array; ``nmpc_offset_free_reference``): offset-free control's input
        reference, the thrust that holds the vehicle against the disturbance ``tau_d``."""
        self._hover[:] = u_hover
        self._tau_d[:] = tau_d
        u_ref = np.empty(8)
        self._reference(_pointer(self._e_pinv), _pointer(self._hover), _pointer(self._tau_d), _pointer(u_ref))
        return u_ref

    def set_bounds(self, lo, hi) -> None:
        """Each thruster's bounds (N) of a known fault; ``None``: +-limit (no fault)."""
        if lo is None:
            self._lo, self._hi, faults = np.full(8, -self._limit), np.full(8, self._limit), 0
        else:
            self._lo, self._hi, faults = (np.array(lo, dtype=float), np.array(hi, dtype=float), 1)
        self._s.lo, self._s.hi, self._s.known_faults = _pointer(self._lo), _pointer(self._hi), faults

    def set_apf(self, apf) -> None:
        """The APF (a :class:`~odin_cosim.control.apf.RepulsiveField`), or None: no APF term."""
        s = self._s
        if apf is None:
            self._centers, self._radii = np.zeros(3), np.zeros(1)
            s.apf_on, s.n_obstacles = 0, 0
        else:
            self._centers = np.ascontiguousarray(apf.centers, dtype=float).copy()
            self._radii = np.ascontiguousarray(apf.radii, dtype=float).copy()
            s.apf = _Apf(apf.k_rep, apf.d, apf.sensor_range, apf.hull_radius, apf.min_clearance)
            s.apf_on, s.n_obstacles = 1, len(self._radii)
        s.centers, s.radii = _pointer(self._centers), _pointer(self._radii)

    def __call__(self, x: np.ndarray, u_nmpc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(thrust to apply, saturated move) of the move ``u_nmpc`` (8) at the state ``x`` (12); new arrays."""
        self._x[:] = x
        self._u[:] = u_nmpc
        self.finite = bool(self._function(*self._args))
        return self._thrust.copy(), self._applied.copy()


class SolveInputs:
    """What ``NMPCController.update`` computes before its solve, in one C call (``nmpc_solve_inputs``).

    Parameters
    ----------
    library : ctypes.CDLL
        :func:`controller_library`.
    problem : odin_cosim.control.ocp.NLPProblem
        The tracking OCP (its layout of ``w`` and ``p``).
    settings : odin_cosim.control.ocp_settings.OCPSettings
        Its settings (the clearance the rows in reach are counted against).
    sample_time : float
        The controller period (s).
    params : numpy.ndarray
        The prediction model's parameter vector.
    current : array_like
        The current the controller predicts with (3, m/s).
    count_rows : bool
        True: count the clearance rows in reach (the fast solver with obstacle rows); False: every call returns
        None for them.
    far_away : float
        The empty slots' centre coordinate (m).

    Notes
    -----
    :meth:`set_obstacles` gives the obstacles known (none at first).  The
    arrays :meth:`__call__` returns are the instance's own, overwritten by the
    next call.  Not thread-safe.
    """

    def __init__(self, library: ctypes.CDLL, problem, settings, sample_time: float, params, current,
                 count_rows: bool, far_away: float) -> None:
        lay_w, lay_p = problem.layout["w"], problem.layout["p"]
        if problem.obstacle_slots > MAX_SLOTS:
            raise ValueError(f"the OCP has {problem.obstacle_slots} obstacle slots; planning.c sorts {MAX_SLOTS} at most")
        self._function = library.nmpc_solve_inputs
        s = lay_w.get("S")
        tau_d = lay_p.get("tau_d")
        self._params = np.array(params, dtype=float)
        self._layout = _Layout(
            n=problem.n_intervals, nc=problem.n_controls, n_w=problem.n_w, n_p=problem.n_p,
            slots=problem.obstacle_slots,
            w_x=lay_w["X"].start, w_u=lay_w["U"].start, w_s=0 if s is None else s.start,
            n_s=0 if s is None else s.stop - s.start, p_tau_d=-1 if tau_d is None else tau_d.start,
            n_params=self._params.size, constraints=int(bool(count_rows)), sample_time=float(sample_time),
            far_away=float(far_away), d_safe=settings.d_safe, clearance_margin=settings.clearance_margin,
            obstacle_reach=settings.obstacle_reach, vehicle_radius=settings.vehicle_radius,
            **{f"p_{name}": lay_p[name].start for name in
               ("x0", "ref", "x_terminal", "u_ref", "u_prev", "centers", "radii", "v_c", "params")})
        if lay_p["params"].stop - lay_p["params"].start != self._params.size:
            raise ValueError(f"the model has {self._params.size} parameters, the OCP's block {lay_p['params']}")
        self._count_rows = bool(count_rows)
        self._x = np.zeros(12)
        self._ref = np.zeros((problem.n_intervals + 1, 6))
        self._u_ref = np.zeros(8)
        self._u_prev = np.zeros(8)
        self._tau_d = np.zeros(6)
        self._current = np.array(current, dtype=float).reshape(3)
        self._w_prev = np.zeros(problem.n_w)
        self.p = np.zeros(problem.n_p)
        """The parameter vector of the last call."""
        self.w0 = np.zeros(problem.n_w)
        """The guess of the last call."""
        self._in = _SolveInputs(x=_pointer(self._x), ref=_pointer(self._ref), u_ref=_pointer(self._u_ref),
                                u_prev=_pointer(self._u_prev), current=_pointer(self._current),
                                params=_pointer(self._params), tau_d=_pointer(self._tau_d),
                                w_prev=_pointer(self._w_prev))
        self._layout_address = ctypes.addressof(self._layout)
        self._in_address = ctypes.addressof(self._in)
        self._p_address, self._w0_address = _pointer(self.p), _pointer(self.w0)
        self.set_obstacles(np.zeros((0, 3)), np.zeros(0))

    def set_obstacles(self, centers, radii) -> None:
        """The obstacles known from now on (n x 3 centres, n radii)."""
        self._centers = np.ascontiguousarray(centers, dtype=float).reshape(-1, 3).copy()
        self._radii = np.ascontiguousarray(radii, dtype=float).reshape(-1).copy()
        self._in.centers, self._in.radii = _pointer(self._centers), _pointer(self._radii)
        self._in.n_obstacles = len(self._radii)

    def __call__(self, x, ref, u_ref, u_prev, tau_d, w_prev=None, w0=None) -> tuple[np.ndarray, np.ndarray, int | None]:
        """(p, w0, rows in reach) of the update from ``x`` with the reference horizon ``ref``.

        The guess is ``w_prev`` shifted one interval, else ``w0`` (one of the
        two is given), with ``x`` as its first state; the rows are None when
        not counted or when every row is needed.
        """
        self._ref[:] = ref
        shift = self.take(x, u_ref, u_prev, tau_d, w_prev, w0)
        rows = self._function(self._layout_address, self._in_address, shift, self._p_address, self._w0_address)
        return self.p, self.w0, (rows if rows >= 0 and self._count_rows else None)

    def take(self, x, u_ref, u_prev, tau_d, w_prev=None, w0=None) -> int:
        """Copy an update's inputs into the C's arrays; 1: ``w_prev`` is to be shifted, 0: ``w0`` is the guess."""
        self._x[:] = x
        self._u_ref[:] = u_ref
        self._u_prev[:] = u_prev
        self._tau_d[:] = tau_d
        if w_prev is not None:
            self._w_prev[:] = w_prev
            return 1
        self.w0[:] = w0
        return 0


MAX_OBSERVER_PARAMS = 128
"""``NMPC_OBSERVER_MAX_PARAMS`` of ``observer.h``."""


class _Observer(ctypes.Structure):
    """``NmpcObserver`` of ``observer.h``."""

    _fields_ = [("step", ctypes.c_void_p), ("arg", ctypes.c_void_p), ("res", ctypes.c_void_p), ("iw", ctypes.c_void_p),
                ("w", ctypes.c_void_p), ("gain", ctypes.c_void_p), ("current", ctypes.c_void_p),
                ("params", ctypes.c_void_p), ("n_params", ctypes.c_int), ("period", ctypes.c_double),
                ("d", ctypes.c_double * 6), ("x", ctypes.c_double * 12), ("u", ctypes.c_double * 8),
                ("have_x", ctypes.c_int), ("have_u", ctypes.c_int)]


class ObserverStep:
    """``DisturbanceObserver.measured`` and ``.commanded`` in one C call each (``observer.c``).

    Parameters
    ----------
    library : ctypes.CDLL
        :func:`controller_library`.
    step_library : ctypes.CDLL
        The compiled ``odin_observer_step`` (CasADi's generated C) the prediction calls.
    gain : numpy.ndarray
        ``gain M / T`` (6 x 6).
    current : array_like
        The current the model predicts with (3, m/s).
    params : numpy.ndarray
        The model's parameter vector.
    period : float
        The controller period (s).

    Notes
    -----
    :attr:`disturbance` is a view of the C state (copy it to keep it).  Not thread-safe.
    """

    def __init__(self, library: ctypes.CDLL, step_library: ctypes.CDLL, gain, current, params, period: float) -> None:
        self._params = np.array(params, dtype=float).ravel()
        if self._params.size > MAX_OBSERVER_PARAMS:
            raise ValueError(f"the model has {self._params.size} parameters; observer.c takes {MAX_OBSERVER_PARAMS}")
        self._gain = np.ascontiguousarray(gain, dtype=float).reshape(6, 6).copy()
        self._current = np.array(current, dtype=float).reshape(3)
        sizes = [ctypes.c_longlong() for _ in range(4)]
        work = step_library.odin_observer_step_work
        work.argtypes = [ctypes.POINTER(ctypes.c_longlong)] * 4
        if work(*[ctypes.byref(size) for size in sizes]) != 0:
            raise RuntimeError("odin_observer_step_work failed")
        self._arg = (ctypes.c_void_p * (sizes[0].value + 1))()
        self._res = (ctypes.c_void_p * (sizes[1].value + 1))()
        self._iw = (ctypes.c_longlong * (sizes[2].value + 1))()
        self._w = (ctypes.c_double * (sizes[3].value + 1))()
        self._s = _Observer(
            step=ctypes.cast(step_library.odin_observer_step, ctypes.c_void_p).value,
            arg=ctypes.addressof(self._arg), res=ctypes.addressof(self._res), iw=ctypes.addressof(self._iw),
            w=ctypes.addressof(self._w), gain=_pointer(self._gain), current=_pointer(self._current),
            params=_pointer(self._params), n_params=self._params.size, period=float(period))
        self._measured, self._commanded = library.nmpc_observer_measured, library.nmpc_observer_commanded
        self._address = ctypes.addressof(self._s)
        self._x = np.zeros(12)
        self._u = np.zeros(8)
        self._x_address, self._u_address = _pointer(self._x), _pointer(self._u)
        self.disturbance = np.ctypeslib.as_array(self._s.d)
        """The estimate (6: N, N m), a view of the C state."""

    def entry(self) -> tuple[int, int, int, int]:
        """What a caller that makes this observer's calls from C needs: the addresses of its ``NmpcObserver``,
        of ``nmpc_observer_measured`` and ``nmpc_observer_commanded``, and of the estimate (6 doubles)."""
        return (self._address, ctypes.cast(self._measured, ctypes.c_void_p).value,
                ctypes.cast(self._commanded, ctypes.c_void_p).value, self._address + _Observer.d.offset)

    def measured(self, x) -> None:
        """The state at the start of a period (12)."""
        self._x[:] = x
        self._measured(self._address, self._x_address)

    def commanded(self, thrust) -> None:
        """The thrusts of the coming period (8)."""
        self._u[:] = thrust
        self._commanded(self._address, self._u_address)


class _PPoly(ctypes.Structure):
    """``ppoly`` of ``ppoly.h``."""

    _fields_ = [("x", ctypes.c_void_p), ("c", ctypes.c_void_p), ("nx", ctypes.c_int), ("order", ctypes.c_int),
                ("dim", ctypes.c_int), ("periodic", ctypes.c_int)]


class _Horizon(ctypes.Structure):
    """``NmpcHorizon`` of ``planning.h``."""

    _fields_ = [("time_law", _PPoly), ("points", _PPoly), ("s_grid", ctypes.c_void_p), ("yaw", ctypes.c_void_p),
                ("n_grid", ctypes.c_int), ("end_time", ctypes.c_double), ("length", ctypes.c_double)]


class ReferenceHorizon:
    """``ReferencePath.horizon`` in one C call (``nmpc_reference_horizon``), from the path's own tables.

    Parameters
    ----------
    library : ctypes.CDLL
        :func:`controller_library`.
    time_law, points : scipy.interpolate.PPoly
        The time law ``s(t)`` (1-D) and the detoured reference ``points(s)`` (3-D), extrapolated.
    s_grid, yaw : numpy.ndarray
        The yaw's grid and values (``numpy.interp``).
    end_time, length : float
        Where ``t`` and ``s`` are clipped.

    Raises
    ------
    ValueError
        A spline is not extrapolated, or its shape is not a cubic's of that dimension.
    """

    def __init__(self, library: ctypes.CDLL, time_law, points, s_grid, yaw, end_time: float, length: float) -> None:
        self._function = library.nmpc_reference_horizon
        self._keep = []
        pieces = []
        for spline, dim in ((time_law, 1), (points, 3)):
            c = np.ascontiguousarray(spline.c, dtype=float).reshape(spline.c.shape[0], spline.c.shape[1], -1)
            x = np.ascontiguousarray(spline.x, dtype=float)
            if spline.extrapolate is not True or c.shape[2] != dim or c.shape[1] != x.size - 1:
                raise ValueError(f"a spline of the reference is not an extrapolated {dim}-D piecewise polynomial")
            self._keep += [c, x]
            pieces.append(_PPoly(x=_pointer(x), c=_pointer(c), nx=x.size, order=c.shape[0], dim=dim, periodic=0))
        self._s_grid = np.ascontiguousarray(s_grid, dtype=float).copy()
        self._yaw = np.ascontiguousarray(yaw, dtype=float).copy()
        if self._s_grid.shape != self._yaw.shape or self._s_grid.size < 2:
            raise ValueError(f"the yaw grid has {self._s_grid.size} points and {self._yaw.size} values")
        self._h = _Horizon(time_law=pieces[0], points=pieces[1], s_grid=_pointer(self._s_grid),
                           yaw=_pointer(self._yaw), n_grid=self._s_grid.size, end_time=float(end_time),
                           length=float(length))
        self._address = ctypes.addressof(self._h)
        self._offsets = None
        self._out = None

    def __call__(self, t0: float, offsets: np.ndarray) -> np.ndarray:
        """The poses (n x 6, a new array) at ``t0 + offsets`` (the same array from call to call is the fast case)."""
        if offsets is not self._offsets:
            self._offsets = offsets
            self._offsets_c = np.ascontiguousarray(offsets, dtype=float)
            self._out = np.empty((self._offsets_c.size, 6))
            self._args = (_pointer(self._offsets_c), self._offsets_c.size, _pointer(self._out))
        pointer, n, out = self._args
        self._function(self._address, t0, pointer, n, out)
        return self._out.copy()


UPDATE_ACCEPTED, UPDATE_BAD_INPUT, UPDATE_NOT_SOLVED, UPDATE_NON_FINITE_CONTROL, UPDATE_DRIVER_ERROR = range(5)
"""What :class:`UpdateStep` returns (``NMPC_UPDATE_*`` of ``planning.h``)."""


class _Update(ctypes.Structure):
    """``NmpcUpdate`` of ``planning.h``."""

    _fields_ = [(name, ctypes.c_void_p) for name in (
        "layout", "horizon", "offsets", "inputs", "ref", "p", "w0", "solve", "handle", "run", "w", "lam_x", "lam_g",
        "info")] + [("max_magnitude", ctypes.c_double), ("count_rows", ctypes.c_int), ("actuation", ctypes.c_void_p),
                    ("thrust", ctypes.c_void_p), ("u_applied", ctypes.c_void_p), ("driver_code", ctypes.c_int)]


class UpdateEntry(NamedTuple):
    """:meth:`UpdateStep.entry`: the call and the arrays it reads (``x`` .. ``w_prev``, the solution to shift) and
    writes (the driver's ``run`` budget and solution ``w``, the command ``thrust`` and ``u_applied``, the horizon
    ``ref``)."""

    call: int
    """Address of ``nmpc_update``."""
    update: int
    """Address of the step's ``NmpcUpdate``."""
    x: np.ndarray
    u_ref: np.ndarray
    u_prev: np.ndarray
    tau_d: np.ndarray
    w_prev: np.ndarray
    run: np.ndarray
    w: np.ndarray
    thrust: np.ndarray
    u_applied: np.ndarray
    ref: np.ndarray


class UpdateStep:
    """``NMPCController.update`` with the fast solver in one C call (``nmpc_update``), for the update where nothing
    goes wrong: the reference horizon, the solve's inputs, the driver's solve and the actuation of its first move.

    Parameters
    ----------
    library : ctypes.CDLL
        :func:`controller_library`.
    horizon : ReferenceHorizon
        The reference's horizon in C.
    offsets : numpy.ndarray
        ``sample_time * k``, k = 0 .. N (the horizon's times after ``t``).
    inputs : SolveInputs
        The parameter vector's and the guess's C (its arrays are this step's).
    actuation : Actuation
        The saturation, APF and allocation of the first move.
    driver : tuple
        :meth:`odin_cosim.control.fast_solver.FastSolver.driver_entry` of the solver.
    max_magnitude : float
        The solver's bad-input bound.

    Notes
    -----
    The driver gets the clearance rows in reach where ``inputs`` counts them, else every row.
    After a call, :attr:`ref`, :attr:`p`, :attr:`w0` hold the horizon, the
    parameters and the guess, and on :data:`UPDATE_ACCEPTED` :attr:`thrust`
    and :attr:`u_applied` the command; the driver's own buffers hold its
    solution as after :meth:`FastSolver.solve`'s call.  Not thread-safe.
    """

    def __init__(self, library: ctypes.CDLL, horizon: ReferenceHorizon, offsets, inputs: SolveInputs,
                 actuation: Actuation, driver: tuple, max_magnitude: float) -> None:
        self._function = library.nmpc_update
        self._inputs, self._horizon, self._actuation = inputs, horizon, actuation  # kept alive: the C reads them
        self._offsets = np.ascontiguousarray(offsets, dtype=float).copy()
        self.ref = inputs._ref
        """The reference horizon of the last call ((N + 1) x 6; the C's array)."""
        self.p, self.w0 = inputs.p, inputs.w0
        self.thrust = np.zeros(8)
        self.u_applied = np.zeros(8)
        address, handle, run, w, lam_x, lam_g, info = driver
        self._driver_buffers = (run, w, lam_x, lam_g, info)
        self._u = _Update(
            layout=ctypes.addressof(inputs._layout), horizon=horizon._address, offsets=_pointer(self._offsets),
            inputs=ctypes.addressof(inputs._in), ref=_pointer(self.ref), p=_pointer(self.p), w0=_pointer(self.w0),
            solve=address, handle=handle, run=_pointer(run), w=_pointer(w), lam_x=_pointer(lam_x),
            lam_g=_pointer(lam_g), info=_pointer(info), max_magnitude=float(max_magnitude),
            count_rows=int(inputs._count_rows), actuation=ctypes.addressof(actuation._s),
            thrust=_pointer(self.thrust), u_applied=_pointer(self.u_applied))
        if self._offsets.size != self.ref.shape[0]:
            raise ValueError(f"{self._offsets.size} horizon times for a reference of {self.ref.shape[0]} poses")
        self._address = ctypes.addressof(self._u)

    def entry(self) -> UpdateEntry:
        """What a caller that makes this step's call from C needs (the arrays are this step's own)."""
        inputs, (run, w, _, _, _) = self._inputs, self._driver_buffers
        return UpdateEntry(ctypes.cast(self._function, ctypes.c_void_p).value, self._address, inputs._x,
                           inputs._u_ref, inputs._u_prev, inputs._tau_d, inputs._w_prev, run, w, self.thrust,
                           self.u_applied, self.ref)

    @property
    def driver_code(self) -> int:
        """The driver's return value of the last call (0 unless :data:`UPDATE_DRIVER_ERROR`)."""
        return int(self._u.driver_code)

    def __call__(self, t: float, x, u_ref, u_prev, tau_d, w_prev=None, w0=None) -> int:
        """One update at ``t`` from ``x`` (the guess ``w_prev`` shifted, else ``w0``): an ``UPDATE_*`` code."""
        shift = self._inputs.take(x, u_ref, u_prev, tau_d, w_prev, w0)
        return self._function(self._address, t, shift)
