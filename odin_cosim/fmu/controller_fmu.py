"""A controller FMU (``[controller] fmu = ...``): its check against the names, and its instance for the master.

A controller FMU is a Co-Simulation FMU (FMI 2.0 or 3.0) with

===============  ==========  ===================================================  ============================
role             causality   our names (in our order)                             type
===============  ==========  ===================================================  ============================
state            input       ``x y z phi theta psi u v w p q r``                  Real / Float64
current          input       ``current_x current_y current_z`` (or none)          Real / Float64
thrust           output      ``thrust_1 .. thrust_8`` (N)                         Real / Float64
solver_status    output      ``solver_status`` (0 = solved), optional             Integer / Int32 / Real / Float64
solve_time       output      ``solve_time`` (s), optional                         Real / Float64
===============  ==========  ===================================================  ============================

:func:`check_controller_spec` reads its ``modelDescription.xml`` (no binary is
loaded) when the scenario is loaded; :class:`ControllerFMU` drives it: at each
controller update the master sets the state and the current at ``t``, calls
``doStep(t, sample_time)`` and reads the thrusts (and the optional outputs).
:func:`controller_fmu_identity` is what the identity record of a run says of
the FMU (its FMI version, GUID or instantiation token, model name).
"""

from __future__ import annotations

import ctypes
import logging
from pathlib import Path

import numpy as np

from odin_cosim.errors import FMUError, InputError, ScenarioError
from odin_cosim.files import local_copy
from odin_cosim.fmu.instance import model_description, shared_unzipped
from odin_cosim.model.dynamics import CURRENT_NAMES, N_STATES, N_THRUSTERS, STATE_NAMES, THRUSTER_NAMES
from odin_cosim.scenario import user_files
from odin_cosim.scenario.user_controller import FMUControllerSpec

__all__ = [
    "ODIN_NMPC_STATUSES",
    "exported_by_odin_cosim",
    "status_namer",
    "ControllerFMUMismatch",
    "check_controller_fmu",
    "check_controller_spec",
    "controller_fmu_identity",
    "ControllerFMU",
]

_LOG = logging.getLogger(__name__)
_REAL = {"2.0": ("Real",), "3.0": ("Float64",)}
_STATUS_TYPES = {"2.0": ("Integer", "Real"), "3.0": ("Int32", "Float64")}


ODIN_NMPC_STATUSES = {0: "ok", 1: "ok", 2: "ok", 3: "fallback_shifted", 4: "fallback_hold", 5: "fallback_hold"}
"""The ``solver_status`` of odin-cosim's exported controller FMU (``fmus/odin_nmpc/controller.h``: 0 converged,
1 iteration limit, 2 robust retry, 3 shifted plan, 4 LQR hold, 5 hover) as our controller's update statuses."""


def _is_odin_nmpc(md) -> bool:
    return (md.generationTool or "").startswith("odin-cosim") and md.modelName == "ODIN_NMPC"


def exported_by_odin_cosim(spec: FMUControllerSpec) -> bool:
    """Whether the FMU of ``spec`` is odin-cosim's own exported controller (``ODIN_NMPC`` by odin-cosim)."""
    try:
        return _is_odin_nmpc(_read(local_copy(spec.fmu)))
    except ControllerFMUMismatch:
        return False


def status_namer(md, solved: tuple[int, ...] | None):
    """``code -> update status`` of an FMU's ``solver_status``: ``"ok"`` when solved, else a failure's name.

    ``solved`` (the ``solved_status`` key) lists the codes of a solved update;
    without it, 0 is (odin-cosim's own FMU: :data:`ODIN_NMPC_STATUSES`).
    Every other code is ``"solver_status_<code>"``, a failed solve.
    """
    if solved is None and _is_odin_nmpc(md):
        return lambda code: ODIN_NMPC_STATUSES.get(code, f"solver_status_{code:g}")
    ok = set(solved if solved is not None else (0,))
    return lambda code: "ok" if code in ok else f"solver_status_{code:g}"


class ControllerFMUMismatch(InputError):
    """A controller FMU that does not fit its names; ``key`` is the ``[controller]`` key of the variable's role."""

    def __init__(self, key: str, message: str) -> None:
        self.key = key
        super().__init__(message)


def _read(path: Path):
    try:
        return model_description(path)
    except Exception as exc:  # fmpy raises bare Exception for unreadable FMUs
        raise ControllerFMUMismatch("fmu", f"controller FMU {str(path)!r}: cannot read modelDescription.xml: "
                                    f"{exc}") from None


def check_controller_fmu(path, spec: FMUControllerSpec, md=None) -> dict[str, str | None]:
    """Check that the FMU at ``path`` fits the names of ``spec``; the optional outputs it has (role to name or None).

    ``md`` is its model description when it is read already (fmpy's).

    Raises
    ------
    ControllerFMUMismatch
        Naming the FMU, the variable and what is wrong; ``key`` is the
        ``[controller]`` key of the variable's role.
    """
    p = Path(path)
    if not p.is_file():
        raise ControllerFMUMismatch("fmu", f"controller FMU {str(p)!r} does not exist")
    md = _read(p) if md is None else md
    if md.fmiVersion not in _REAL:
        raise ControllerFMUMismatch("fmu", f"controller FMU {str(p)!r} is FMI {md.fmiVersion}; it must be FMI 2.0 or 3.0")
    if md.coSimulation is None:
        raise ControllerFMUMismatch("fmu", f"controller FMU {str(p)!r} has no Co-Simulation interface "
                                    "(a Model Exchange FMU cannot be a controller: the master steps it)")
    variables = {v.name: v for v in md.modelVariables}

    def check(key: str, role: str, ours: str, name: str, causality: str, types) -> None:
        v = variables.get(name)
        label = f"{role} {name!r}" if name == ours else f"{role} {name!r} (for {ours})"
        if v is None:
            raise ControllerFMUMismatch(key, f"controller FMU {str(p)!r} has no variable {name!r}: the {label} is missing")
        if v.type not in types:
            raise ControllerFMUMismatch(key, f"controller FMU {str(p)!r}: the {label} is a {v.type}, not a "
                                        f"{' or '.join(types)}")
        if v.causality != causality:
            raise ControllerFMUMismatch(key, f"controller FMU {str(p)!r}: the {label} is not an {causality} "
                                        f"(causality={v.causality!r}, variability={v.variability!r})")

    real = _REAL[md.fmiVersion]
    for ours, name in zip(STATE_NAMES, spec.state):
        check("state", "state input", ours, name, "input", real)
    for ours, name in zip(CURRENT_NAMES, spec.current):
        check("current", "current input", ours, name, "input", real)
    for ours, name in zip(THRUSTER_NAMES, spec.thrust):
        check("thrust", "thrust output", ours, name, "output", real)
    present: dict[str, str | None] = {}
    for key, types in (("solver_status", _STATUS_TYPES[md.fmiVersion]), ("solve_time", real)):
        name, required = spec.output_name(key)
        if name in variables or required:
            check(key, f"{key.replace('_', ' ')} output", key, name, "output", types)
            present[key] = name
        else:
            present[key] = None
    return present


def check_controller_spec(spec: FMUControllerSpec, source: str, prefix: str = "controller.") -> None:
    """:func:`check_controller_fmu` for the scenario loader: a mismatch is a ScenarioError naming ``source`` and the key."""
    try:
        check_controller_fmu(local_copy(spec.fmu), spec)
    except ControllerFMUMismatch as exc:
        raise ScenarioError(source, f"{prefix}{exc.key}", str(exc)) from None


user_files.register(user_files.CONTROLLER_FMU, check_controller_spec)


def controller_fmu_identity(path) -> dict:
    """What identifies a controller FMU beside its hash: FMI version, model name, GUID (2.0) or instantiation token (3.0)."""
    md = _read(Path(path))
    token = "guid" if md.fmiVersion == "2.0" else "instantiation_token"
    return {"fmi_version": md.fmiVersion, "model_name": md.modelName, token: md.guid}


class ControllerFMU:
    """An instance of a controller FMU, initialized, for :meth:`step` at every controller update.

    Parameters
    ----------
    spec : FMUControllerSpec
        The FMU and its names (checked again here).
    start_state : array_like (12,)
        The state set on the FMU's inputs in its initialization mode.
    current : array_like (3,)
        The current set on its current inputs (when it has them).
    logger : logging.Logger, optional
        Receives the FMU's log messages.

    Raises
    ------
    FMUError
        The FMU cannot be loaded, instantiated or initialized (its log quoted).
    """

    def __init__(self, spec: FMUControllerSpec, start_state, current, *, logger: logging.Logger | None = None) -> None:
        from odin_cosim.fmu.instance import CO_SIMULATION, FMUInstance

        path = local_copy(spec.fmu)
        try:
            md = _read(path) if Path(path).is_file() else None
            optional = check_controller_fmu(path, spec, md)
        except ControllerFMUMismatch as exc:
            raise FMUError(str(exc)) from None
        self.spec = spec
        self.status_name = lambda code: "ok"
        """``solver_status`` code to the update status (:func:`status_namer`)."""
        self.time = 0.0
        """The FMU's time (s): the end of its last step."""
        inst = self._instance = FMUInstance(path, CO_SIMULATION, instance_name="odin_controller",
                                            logger=logger if logger is not None else _LOG,
                                            unzipped=shared_unzipped(path))
        try:
            self.status_name = status_namer(inst.model_description, spec.solved_status)
            self._bind(inst, optional)
            self._initialize(np.asarray(start_state, dtype=float), np.asarray(current, dtype=float))
        except BaseException:
            inst.close()
            raise

    def _bind(self, inst, optional: dict) -> None:
        v3 = inst.fmi_version == 3
        dll = inst.dll
        vrs = lambda names: (ctypes.c_uint * len(names))(*[inst.variables[n].valueReference for n in names])  # noqa: E731
        self._vr_state, self._vr_thrust = vrs(self.spec.state), vrs(self.spec.thrust)
        self._vr_current = vrs(self.spec.current)
        self._n_current = len(self.spec.current)
        self._state_buf = (ctypes.c_double * N_STATES)()
        self._current_buf = (ctypes.c_double * max(self._n_current, 1))()
        self._thrust_buf = (ctypes.c_double * N_THRUSTERS)()
        self._thrust_view = np.ctypeslib.as_array(self._thrust_buf)
        if v3:
            get64, set64 = dll.fmi3GetFloat64, dll.fmi3SetFloat64
            self._get = lambda c, vr, n, buf: get64(c, vr, n, buf, n)
            self._set = lambda c, vr, n, buf: set64(c, vr, n, buf, n)
            outs = (ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double())
            refs = [ctypes.byref(o) for o in outs]
            self._step_outputs = outs
            self._do_step = lambda c, t, h: dll.fmi3DoStep(c, t, h, True, *refs)
        else:
            self._get, self._set = dll.fmi2GetReal, dll.fmi2SetReal
            self._do_step = lambda c, t, h: dll.fmi2DoStep(c, t, h, 1)
        self._status = None
        name = optional.get("solver_status")
        if name is not None:
            v = inst.variables[name]
            vr = (ctypes.c_uint * 1)(v.valueReference)
            if v.type in ("Integer", "Int32"):
                buf = (ctypes.c_int32 * 1)()
                get = (lambda c, r, n, b: dll.fmi3GetInt32(c, r, n, b, n)) if v3 else dll.fmi2GetInteger
                function = "fmi3GetInt32" if v3 else "fmi2GetInteger"
            else:
                buf, get = (ctypes.c_double * 1)(), self._get
                function = "fmi3GetFloat64" if v3 else "fmi2GetReal"
            self._status = (vr, buf, get, f"{function}({name})")
        name = optional.get("solve_time")
        self._solve_time = None if name is None else ((ctypes.c_uint * 1)(inst.variables[name].valueReference),
                                                      (ctypes.c_double * 1)())
        bounds = [f"thrust_{side}_{i}" for side in ("min", "max") for i in range(1, N_THRUSTERS + 1)]
        real = "Float64" if v3 else "Real"
        found = [inst.variables.get(n) for n in bounds]
        self._bounds = None
        if all(v is not None and v.causality == "input" and v.type == real for v in found):
            self._bounds = (vrs(bounds), (ctypes.c_double * len(bounds))())
        self._names = {"get": "fmi3GetFloat64" if v3 else "fmi2GetReal",
                       "set": "fmi3SetFloat64" if v3 else "fmi2SetReal",
                       "step": "fmi3DoStep" if v3 else "fmi2DoStep"}

    def _check(self, function: str, status: int, t: float | None = None) -> None:
        self._instance.check(function, status, where="" if t is None else f" at t={t:.6g}")

    def _set_inputs(self, state: np.ndarray, current: np.ndarray | None, t: float | None) -> None:
        c = self._instance.component
        self._state_buf[:] = state.tolist()
        self._check(f"{self._names['set']}(state)", self._set(c, self._vr_state, N_STATES, self._state_buf), t)
        if current is not None and self._n_current:
            self._current_buf[:] = current.tolist()
            self._check(f"{self._names['set']}(current)",
                        self._set(c, self._vr_current, self._n_current, self._current_buf), t)

    def _initialize(self, start_state: np.ndarray, current: np.ndarray) -> None:
        """Through initialization mode, the start state and the current set in it."""
        *enter, (leave_name, leave) = self._instance.calls.initialization(self._instance.component)
        for name, call in enter:
            self._check(name, call())
        self._current = current.copy()
        self._set_inputs(start_state, current, None)
        self._check(leave_name, leave())

    def step(self, t: float, sample_time: float, state: np.ndarray) -> tuple[np.ndarray, int | None, float | None]:
        """Set the state at ``t``, step the FMU over ``[t, t + sample_time]``; (thrust, solver status, solve time s).

        The status and the solve time are None where the FMU has no such output.

        Raises
        ------
        FMUError
            A call returned Error or worse (the FMU's log quoted).
        """
        inst = self._instance
        inst.require_open()
        c = inst.component
        self._set_inputs(np.asarray(state, dtype=float), self._current, t)
        self._check(self._names["step"], self._do_step(c, t, sample_time), t)
        self.time = t + sample_time
        self._check(f"{self._names['get']}(thrust)", self._get(c, self._vr_thrust, N_THRUSTERS, self._thrust_buf), t)
        status = None
        if self._status is not None:
            vr, buf, get, function = self._status
            self._check(function, get(c, vr, 1, buf), t)
            status = int(buf[0]) if float(buf[0]).is_integer() else float(buf[0])
        solve_time = None
        if self._solve_time is not None:
            vr, buf = self._solve_time
            self._check(f"{self._names['get']}(solve_time)", self._get(c, vr, 1, buf), t)
            solve_time = float(buf[0])
        return self._thrust_view.copy(), status, solve_time

    @property
    def takes_thruster_bounds(self) -> bool:
        """Whether the FMU has the inputs ``thrust_min_1 .. 8`` and ``thrust_max_1 .. 8`` (our exported
        controller's: the bounds of each thruster's force, as a known fault sets them)."""
        return self._bounds is not None

    def set_thruster_bounds(self, lo, hi, t: float) -> None:
        """Set the FMU's thruster bounds (8 lower, 8 upper, N) for its next updates.

        Raises
        ------
        FMUError
            The FMU has no such inputs, or refused the values (its log quoted).
        """
        if self._bounds is None:
            raise FMUError(f"{self.spec.fmu}: the controller FMU has no inputs thrust_min_1 .. 8, thrust_max_1 .. 8")
        vr, buf = self._bounds
        buf[:] = [*map(float, lo), *map(float, hi)]
        self._check(f"{self._names['set']}(thruster bounds)",
                    self._set(self._instance.component, vr, len(buf), buf), t)

    def close(self) -> None:
        """Free the instance and its unpacked files (idempotent)."""
        self._instance.close()
