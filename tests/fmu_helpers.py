"""Raw FMI 2.0 / 3.0 access to the ODIN FMU for the tests that call its C API directly.

The library's :class:`~odin_cosim.fmu.instance.FMUInstance` loads and
instantiates the FMU; :class:`RawInstance` adds what these tests need and the
library keeps to itself on purpose: every message of the FMU in order
(:attr:`RawInstance.log`, so a test can check the last one), setters that
return the status instead of raising (to check what the FMU refuses), and the
FMI functions at hand (:attr:`RawInstance.dll` with :attr:`RawInstance.c`)
for calls out of sequence or with bad arguments.  Beside it, the hypothesis
strategies of the FMU's inputs that the FMI 2.0 and 3.0 tests share.
"""

from __future__ import annotations

import ctypes
import logging
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi2 import defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.fmi3 import fmi3Boolean, fmi3Float64
from hypothesis import strategies as st

from odin_cosim.fmu.instance import CO_SIMULATION, MODEL_EXCHANGE, FMUInstance
from odin_cosim.model.dynamics import CURRENT_NAMES, STATE_NAMES, THRUSTER_NAMES
from odin_cosim.model.parameters import PARAMETER_NAMES, VehicleParameters

__all__ = [
    "OK",
    "ERROR",
    "DERS",
    "INPUTS",
    "RawInstance",
    "fmi2_callbacks",
    "zip_fmu",
    "floats_in",
    "vectors_in",
    "states",
    "thrusts",
    "currents",
]

OK, ERROR = 0, 3
"""``fmi2OK`` / ``fmi3OK`` and ``fmi2Error`` / ``fmi3Error``."""

DERS = [f"der({n})" for n in STATE_NAMES]
"""The state derivatives' variable names."""
INPUTS = list(THRUSTER_NAMES) + list(CURRENT_NAMES)
"""The input variables: the eight thrusts, then the current."""

_INTERFACES = {"CS": CO_SIMULATION, "ME": MODEL_EXCHANGE}


def floats_in(lo, hi):
    """Finite floats in [lo, hi]."""
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def vectors_in(lo, hi, n):
    """Arrays of ``n`` finite floats in [lo, hi]."""
    return st.lists(floats_in(lo, hi), min_size=n, max_size=n).map(np.array)


states = st.tuples(vectors_in(-50, 50, 3), vectors_in(-math.pi, math.pi, 1), vectors_in(-1.3, 1.3, 1),
                   vectors_in(-math.pi, math.pi, 1), vectors_in(-2, 2, 6)).map(np.concatenate)
"""States: positions, Euler angles (pitch away from +-90 deg), velocities."""
thrusts = vectors_in(-60.0, 60.0, 8)
"""Thrusts beyond the hydro limit of 30 N: saturation is exercised."""
currents = vectors_in(-1.0, 1.0, 3)
"""Water currents."""


class _MessageList(logging.Handler):
    """Appends the text of each FMU message (without the library's ``FMU [status]`` prefix) to a list."""

    def __init__(self, messages: list[str]) -> None:
        super().__init__(logging.DEBUG)
        self.messages = messages

    def emit(self, record: logging.LogRecord) -> None:
        args = record.args
        self.messages.append(args[-1] if isinstance(args, tuple) and args else record.getMessage())


def fmi2_callbacks(messages: list[str]) -> fmi2CallbackFunctions:
    """FMI 2.0 callbacks for ``fmi2Instantiate`` called by hand: calloc / free, messages into ``messages``."""
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg: messages.append(msg.decode()))
    callbacks.allocateMemory = defaultCallbacks.allocateMemory
    callbacks.freeMemory = defaultCallbacks.freeMemory
    return callbacks


def zip_fmu(directory: Path, path: Path) -> Path:
    """Pack an unpacked FMU ``directory`` into the ``.fmu`` file ``path``; return ``path``."""
    with zipfile.ZipFile(path, "w") as zf:
        for file in sorted(Path(directory).rglob("*")):
            if file.is_file():
                zf.write(file, file.relative_to(directory).as_posix())
    return path


class RawInstance:
    """An instance (``"CS"`` or ``"ME"``) of an FMI 2.0 or 3.0 FMU with every FMI function at hand.

    Parameters
    ----------
    fmu_path : path
        The ``.fmu`` file.
    kind : {"CS", "ME"}
        Co-Simulation or Model Exchange.
    instance_name : str
        The instance name given to the FMU.
    """

    def __init__(self, fmu_path, kind: str, *, instance_name: str = "test") -> None:
        self.log: list[str] = []
        """Every message of the FMU, oldest first (cleared by :meth:`reset`)."""
        logger = logging.Logger(f"odin-test-fmu.{instance_name}", logging.DEBUG)
        logger.propagate = False
        logger.addHandler(_MessageList(self.log))
        self.kind = kind
        """``"CS"`` or ``"ME"``."""
        self.fmu = FMUInstance(fmu_path, _INTERFACES[kind], instance_name=instance_name, logger=logger)
        """The library's instance underneath."""
        self.fmi_version = self.fmu.fmi_version
        """2 or 3."""
        self.md = self.fmu.model_description
        """The FMU's model description (fmpy)."""
        self.dll = self.fmu.dll
        """The loaded binary."""
        self.c = self.fmu.component
        """The ``fmi2Component`` / ``fmi3Instance``."""
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        """Value references by name; ``time`` is vr 0 (FMI 2.0 leaves it implicit, the C code answers it)."""
        self.vr.setdefault("time", 0)
        self.callbacks = fmi2_callbacks(self.log) if self.fmi_version == 2 else None
        """FMI 2.0 callbacks that log into :attr:`log`, for instances made by hand with ``fmi2Instantiate``."""

    def _vrs(self, names) -> ctypes.Array:
        return (ctypes.c_uint * len(names))(*[self.vr[k] for k in names])

    def set(self, names, values) -> int:
        """Set Real / Float64 variables; return the FMI status."""
        n = len(names)
        vals = (ctypes.c_double * n)(*values)
        if self.fmi_version == 3:
            return self.dll.fmi3SetFloat64(self.c, self._vrs(names), n, vals, n)
        return self.dll.fmi2SetReal(self.c, self._vrs(names), n, vals)

    def get(self, names) -> np.ndarray:
        """The values of Real / Float64 variables (the call must succeed)."""
        n = len(names)
        out = (ctypes.c_double * n)()
        if self.fmi_version == 3:
            status = self.dll.fmi3GetFloat64(self.c, self._vrs(names), n, out, n)
        else:
            status = self.dll.fmi2GetReal(self.c, self._vrs(names), n, out)
        assert status == OK, self.log
        return np.array(out)

    def initialize(self, params: VehicleParameters | None = None, x0=None, rk4_step: float | None = None) -> None:
        """Set the given start values, then go through initialization at t = 0 (every call must succeed)."""
        if params is not None:
            assert self.set(PARAMETER_NAMES, params.to_vector()) == OK, self.log
        if x0 is not None:
            assert self.set(STATE_NAMES, x0) == OK, self.log
        if rk4_step is not None:
            assert self.set(["rk4_step"], [rk4_step]) == OK, self.log
        if self.fmi_version == 3:
            assert self.dll.fmi3EnterInitializationMode(self.c, False, 0.0, 0.0, False, 0.0) == OK, self.log
            assert self.dll.fmi3ExitInitializationMode(self.c) == OK, self.log
            return
        assert self.dll.fmi2SetupExperiment(self.c, 0, 0.0, 0.0, 0, 0.0) == OK, self.log
        assert self.dll.fmi2EnterInitializationMode(self.c) == OK, self.log
        assert self.dll.fmi2ExitInitializationMode(self.c) == OK, self.log

    def do_step(self, t: float, h: float) -> int:
        """One FMI 3.0 ``fmi3DoStep`` from ``t`` by ``h``; return the status.

        A step that succeeds must raise none of the early-return / event flags
        and end exactly at ``t + h``.
        """
        flags = [fmi3Boolean() for _ in range(3)]
        last = fmi3Float64()
        status = self.dll.fmi3DoStep(self.c, t, h, False, *[ctypes.byref(f) for f in flags], ctypes.byref(last))
        if status == OK:
            assert not any(f.value for f in flags) and last.value == pytest.approx(t + h, abs=0, rel=0)
        return status

    def reset(self) -> None:
        """Reset the instance (the call must succeed) and forget its messages."""
        reset = self.dll.fmi3Reset if self.fmi_version == 3 else self.dll.fmi2Reset
        assert reset(self.c) == OK, self.log
        self.log.clear()

    @property
    def path(self) -> Path:
        """The FMU file."""
        return self.fmu.path

    def close(self) -> None:
        """Free the instance and unload the binary."""
        self.fmu.close()

    def __enter__(self) -> "RawInstance":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()
