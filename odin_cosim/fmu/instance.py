"""One FMI 2.0 or 3.0 instance of an FMU file: the layer under the Plant and the linearizer.

:class:`FMUInstance` reads ``modelDescription.xml``, unpacks the FMU, loads its
binary through fmpy (FMI 2.0: :class:`~fmpy.fmi2.FMU2Slave` for Co-Simulation,
:class:`~fmpy.fmi2.FMU2Model` for Model Exchange; FMI 3.0:
:class:`~fmpy.fmi3.FMU3Slave`, :class:`~fmpy.fmi3.FMU3Model`: they give every
FMI function its ctypes argument types) and instantiates it with this module's
own logger callback.  It has the one log capture (:class:`LogSink`: the FMU's
recent messages, forwarded to :mod:`logging`) and the one status check
(:meth:`FMUInstance.check`: a status above ``Warning`` becomes
:class:`~odin_cosim.errors.FMUError` quoting the log).  The FMI functions are
called directly on :attr:`FMUInstance.dll` with :attr:`FMUInstance.component`,
so a hot loop pays no wrapper; :attr:`FMUInstance.calls` is the same functions
by role (:class:`Calls`: ``set_real``, ``do_step`` ...), named as the FMU's
FMI version names them.

Like fmpy's ``_FMU2`` / ``FMU2Model`` / ``FMU2Slave`` split, what is common
lives here and the users add their interface: :class:`~odin_cosim.fmu.plant.Plant`
(Co-Simulation stepping, FMU states, FMI 2.0 and 3.0; for 3.0
:mod:`odin_cosim.fmu._plant3` puts the FMI 3.0 functions of :attr:`FMUInstance.calls`
behind the FMI 2.0 signatures) and
:class:`~odin_cosim.verify.linear.FMULinearizer` (Model Exchange Jacobians, FMI 2.0).
"""

from __future__ import annotations

import atexit
import ctypes
import logging
import os
import shutil
import weakref
from pathlib import Path

from fmpy import calloc as _libc_calloc
from fmpy import extract, read_model_description
from fmpy import free as _libc_free
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    fmi2StepFinishedTYPE,
)
from fmpy.fmi3 import FMU3Model, FMU3Slave, fmi3IntermediateUpdateCallback, fmi3LogMessageCallback

from odin_cosim.errors import FMUError, InputError

__all__ = [
    "CO_SIMULATION",
    "MODEL_EXCHANGE",
    "STATUS_NAMES",
    "FMI2_NAMES",
    "FMI3_NAMES",
    "Calls",
    "LogSink",
    "FMUInstance",
    "model_description",
    "shared_unzipped",
    "Closable",
    "closed_call",
]

CO_SIMULATION = "CoSimulation"
MODEL_EXCHANGE = "ModelExchange"
STATUS_NAMES = ("OK", "Warning", "Discard", "Error", "Fatal", "Pending")
"""``fmi2Status`` / ``fmi3Status`` names by value."""

FMI2_NAMES = {
    "free_instance": "fmi2FreeInstance",
    "reset": "fmi2Reset",
    "set_real": "fmi2SetReal",
    "get_real": "fmi2GetReal",
    "do_step": "fmi2DoStep",
    "get_state": "fmi2GetFMUstate",
    "set_state": "fmi2SetFMUstate",
    "free_state": "fmi2FreeFMUstate",
    "state_size": "fmi2SerializedFMUstateSize",
    "serialize": "fmi2SerializeFMUstate",
    "deserialize": "fmi2DeSerializeFMUstate",
}
"""The FMI 2.0 function behind each role of :class:`Calls`."""

FMI3_NAMES = {
    "free_instance": "fmi3FreeInstance",
    "reset": "fmi3Reset",
    "set_real": "fmi3SetFloat64",
    "get_real": "fmi3GetFloat64",
    "do_step": "fmi3DoStep",
    "get_state": "fmi3GetFMUState",
    "set_state": "fmi3SetFMUState",
    "free_state": "fmi3FreeFMUState",
    "state_size": "fmi3SerializedFMUStateSize",
    "serialize": "fmi3SerializeFMUState",
    "deserialize": "fmi3DeserializeFMUState",
}
"""The FMI 3.0 function behind each role of :class:`Calls`."""

_FMI_WARNING = 1
_MAX_LOG_LINES = 50  # messages kept for the next FMUError
_LOG = logging.getLogger(__name__)


_MODEL_DESCRIPTIONS: dict[tuple[str, int, int], object] = {}
_UNZIPPED: dict[tuple[str, int, int], Path] = {}


def _file_version(path) -> tuple[str, int, int]:
    """(resolved path, size, modification time in ns): a file version, as this process's reads are keyed."""
    p = Path(path).resolve()
    stat = p.stat()
    return str(p), stat.st_size, stat.st_mtime_ns


def model_description(path):
    """fmpy's ``read_model_description`` of the FMU at ``path``, read once per process and file version.

    A campaign opens the same plant (and controller) FMU at every run: its
    ``modelDescription.xml`` is parsed once (about 10 ms for the plant's).
    The object is shared; it is read, never changed.  fmpy's errors propagate
    and nothing is kept for them.
    """
    key = _file_version(path)
    md = _MODEL_DESCRIPTIONS.get(key)
    if md is None:
        md = _MODEL_DESCRIPTIONS[key] = read_model_description(key[0])
    return md


def _remove_own(folder: Path, pid: int) -> None:
    if os.getpid() == pid:  # a forked child leaves its parent's folder alone
        shutil.rmtree(folder, ignore_errors=True)


def shared_unzipped(path) -> Path:
    """The folder the FMU at ``path`` is extracted into, once per process and file version (removed at exit).

    Instances opened with it as ``unzipped`` load the binary from there and
    leave it in place; an FMU's files are only read.  A folder that is gone
    (removed by hand) is extracted again.

    Raises
    ------
    FMUError
        The archive cannot be extracted.
    """
    key = _file_version(path)
    folder = _UNZIPPED.get(key)
    if folder is None or not folder.is_dir():
        try:
            folder = _UNZIPPED[key] = Path(extract(key[0]))
        except Exception as exc:  # zipfile and fmpy raise several kinds for a bad archive
            raise FMUError(f"{key[0]}: cannot extract the FMU: {exc}") from exc
        atexit.register(_remove_own, folder, os.getpid())
    return folder


def closed_call(*args) -> int:
    """Stands in for the FMU's functions once the library is unloaded: reports fmi2Error."""
    return 3


class Closable:
    """``with`` support for a class with a ``close()`` method: leaving the block closes the object."""

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()


class LogSink:
    """The FMU's logger callback: keeps recent messages for the next FMUError, forwards to logging.

    Errors go to ``logger`` at ERROR, warnings and discards at WARNING, the
    rest at DEBUG.  Holds no reference to its instance, so that an unclosed
    instance can be collected.
    """

    __slots__ = ("messages", "logger")

    def __init__(self, logger: logging.Logger) -> None:
        self.messages: list[str] = []
        self.logger = logger

    def __call__(self, env, instance_name, status, category, message) -> None:
        text = message.decode("utf-8", "replace") if message else ""
        if len(self.messages) < _MAX_LOG_LINES:
            self.messages.append(text)
        level = logging.ERROR if status >= 3 else (logging.WARNING if status >= 1 else logging.DEBUG)
        label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else status
        self.logger.log(level, "FMU [%s] %s", label, text)

    def take(self) -> str:
        """The kept messages as one ``": a | b"`` suffix (empty when none), and forget them."""
        if not self.messages:
            return ""
        text = ": " + " | ".join(self.messages)
        self.messages.clear()
        return text


class Calls:
    """The FMI functions of an instance by role (``set_real``, ``do_step`` ...), and their names.

    Every role in ``names`` (:data:`FMI2_NAMES` or :data:`FMI3_NAMES`) is the
    ctypes function of that name in ``dll``, with the signature of its FMI
    version (a role the binary does not export, such as ``do_step`` of a
    Model Exchange FMU, is :func:`closed_call`); ``names[role]`` is the name
    for messages.  :mod:`odin_cosim.fmu._plant3` subclasses it to put FMI 3.0
    functions behind the FMI 2.0 signatures.
    """

    def __init__(self, dll, names: dict[str, str], fmi_version: int) -> None:
        self.dll = dll
        self.names = dict(names)
        self.fmi_version = fmi_version
        for role, name in names.items():
            setattr(self, role, getattr(dll, name, closed_call))

    def initialization(self, component) -> list[tuple[str, object]]:
        """(name, call) pairs that take a reset instance at t = 0 through initialization."""
        dll = self.dll
        if self.fmi_version == 3:
            return [
                ("fmi3EnterInitializationMode",
                 lambda: dll.fmi3EnterInitializationMode(component, False, 0.0, 0.0, False, 0.0)),
                ("fmi3ExitInitializationMode", lambda: dll.fmi3ExitInitializationMode(component)),
            ]
        return [
            ("fmi2SetupExperiment", lambda: dll.fmi2SetupExperiment(component, 0, 0.0, 0.0, 0, 0.0)),
            ("fmi2EnterInitializationMode", lambda: dll.fmi2EnterInitializationMode(component)),
            ("fmi2ExitInitializationMode", lambda: dll.fmi2ExitInitializationMode(component)),
        ]


class _Resources:
    """What an instance must release: the component, the loaded library, the unpacked FMU."""

    __slots__ = ("fmu", "component", "unzipdir", "owns_unzipdir", "callbacks", "log_callback", "free_instance")

    def __init__(self) -> None:
        self.fmu = None
        self.component = None
        self.unzipdir = None
        self.owns_unzipdir = True
        self.callbacks = None
        self.log_callback = None
        self.free_instance = None

    def release(self) -> None:
        try:
            if self.component:
                self.free_instance(self.component)
            if self.fmu is not None:
                self.fmu.freeLibrary()
        finally:
            self.component = None
            self.fmu = None
            if self.unzipdir is not None:
                if self.owns_unzipdir:
                    shutil.rmtree(self.unzipdir, ignore_errors=True)
                self.unzipdir = None


class FMUInstance(Closable):
    """An instantiated FMI 2.0 or 3.0 FMU (Co-Simulation or Model Exchange).

    Parameters
    ----------
    fmu_path : path
        The ``.fmu`` file.
    interface : {"CoSimulation", "ModelExchange"}
        Which interface to instantiate.
    instance_name : str
        The instance name passed to ``fmi2Instantiate`` / ``fmi3Instantiate...``.
    logger : logging.Logger, optional
        Receives the FMU's log messages; default this module's logger.
    fmi_version : {None, 2, 3}
        The FMI version the caller needs; None takes the version of the file.
    unzipped : path, optional
        A folder the FMU is already extracted into, loaded from instead of a
        fresh extraction and left in place on :meth:`close` (its owner removes
        it): a controller FMU opened for every run of a campaign is unpacked once.

    Raises
    ------
    InputError
        ``fmu_path`` is not a file, or a bad argument.
    FMUError
        The FMU cannot be read, is of another FMI version than ``fmi_version``,
        lacks the interface, or fails to load or instantiate.

    Notes
    -----
    The instance is freed by :meth:`close`, or when it is garbage collected,
    or at interpreter exit.
    """

    def __init__(self, fmu_path, interface: str, *, instance_name: str = "odin",
                 logger: logging.Logger | None = None, fmi_version: int | None = None, unzipped=None) -> None:
        if fmi_version is not None and (isinstance(fmi_version, bool) or fmi_version not in (2, 3)):
            raise InputError(f"fmi_version={fmi_version!r} must be None, 2 or 3")
        if interface not in (CO_SIMULATION, MODEL_EXCHANGE):
            raise InputError(f"interface={interface!r} must be {CO_SIMULATION!r} or {MODEL_EXCHANGE!r}")
        if logger is not None and not isinstance(logger, logging.Logger):
            raise InputError(f"logger must be a logging.Logger, got {type(logger).__name__}")
        self.path = Path(fmu_path)
        """The FMU file."""
        if not self.path.is_file():
            raise InputError(f"FMU {str(self.path)!r} does not exist")
        self.interface = interface
        """``"CoSimulation"`` or ``"ModelExchange"``."""
        self.sink = LogSink(logger if logger is not None else _LOG)
        """The log capture (the FMU's recent messages)."""
        self._resources = _Resources()
        self._finalizer = weakref.finalize(self, self._resources.release)
        self.dll = None
        """The loaded binary (ctypes functions with their argument types); None once closed."""
        self.component = None
        """The ``fmi2Component`` / ``fmi3Instance``; None once closed."""
        self.fmi_version = fmi_version
        """The FMI version of the FMU: 2 or 3 (read from the file when not given)."""
        self.calls: Calls | None = None
        """The FMI functions by role (:class:`Calls`)."""
        self._unzipped = None if unzipped is None else Path(unzipped)
        try:
            self._open(instance_name)
        except BaseException:
            self.close()
            raise

    def _open(self, instance_name: str) -> None:
        try:
            md = model_description(self.path)
        except Exception as exc:  # fmpy raises bare Exception for unreadable FMUs
            raise FMUError(f"{self.path}: cannot read modelDescription.xml: {exc}") from exc
        version = {"2.0": 2, "3.0": 3}.get(md.fmiVersion)
        if version is None:
            raise FMUError(f"{self.path}: an FMI {md.fmiVersion} FMU; this needs FMI 2.0 or 3.0")
        if self.fmi_version is not None and version != self.fmi_version:
            raise FMUError(f"{self.path}: the FMU is FMI {md.fmiVersion}, but fmi_version={self.fmi_version} "
                           "was asked for")
        self.fmi_version = version
        kind = md.coSimulation if self.interface == CO_SIMULATION else md.modelExchange
        if kind is None:
            raise FMUError(f"{self.path}: the FMU has no {self.interface} interface")
        self.model_description = md
        """The FMU's model description (fmpy)."""
        self.variables = {v.name: v for v in md.modelVariables}
        """Its variables by name."""
        self.capabilities = kind
        """The ``<CoSimulation>`` or ``<ModelExchange>`` element (fmpy)."""
        self.real_type = "Real" if version == 2 else "Float64"
        """The type name of the variables :meth:`value_references` accepts (``Real`` / ``Float64``)."""
        res = self._resources
        cosim = self.interface == CO_SIMULATION
        cls = (FMU2Slave if cosim else FMU2Model) if version == 2 else (FMU3Slave if cosim else FMU3Model)
        try:
            if self._unzipped is not None:
                res.unzipdir, res.owns_unzipdir = str(self._unzipped), False
            else:
                res.unzipdir = extract(str(self.path))
            res.fmu = cls(guid=md.guid, unzipDirectory=res.unzipdir, modelIdentifier=kind.modelIdentifier,
                          instanceName=instance_name)
        except Exception as exc:  # fmpy: bare Exception / OSError when the binary cannot be loaded
            raise FMUError(f"{self.path}: cannot load the FMU binary: {exc}") from exc
        self.dll = res.fmu.dll
        self.calls = Calls(self.dll, FMI2_NAMES if version == 2 else FMI3_NAMES, version)
        res.free_instance = self.calls.free_instance
        if version == 3:
            self._instantiate3(instance_name, md, res)
            return
        # a ctypes logger per instance (fmpy's varargs proxy has one global target, so it is not
        # used; the messages then arrive unformatted from FMUs that use printf-style arguments)
        res.log_callback = fmi2CallbackLoggerTYPE(self.sink)
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = res.log_callback
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(_libc_calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(_libc_free)
        callbacks.stepFinished = fmi2StepFinishedTYPE()
        callbacks.componentEnvironment = None
        res.callbacks = callbacks
        res.fmu.callbacks = callbacks
        resources = Path(res.unzipdir, "resources").as_uri().encode()
        fmu_type = 1 if self.interface == CO_SIMULATION else 0
        component = self.dll.fmi2Instantiate(instance_name.encode(), fmu_type, md.guid.encode(), resources,
                                             ctypes.byref(callbacks), 0, 0)
        if not component:
            raise FMUError(f"{self.path}: fmi2Instantiate failed{self.sink.take()}")
        self.component = res.component = component
        res.fmu.component = component

    def _instantiate3(self, instance_name: str, md, res) -> None:
        # FMI 3.0 passes no instance name to the logger; the FMU puts it in the message
        sink = self.sink
        res.log_callback = fmi3LogMessageCallback(lambda env, status, category, message:
                                                  sink(env, None, status, category, message))
        resources = Path(res.unzipdir, "resources")
        resource_path = (str(resources) + os.sep).encode() if resources.is_dir() else None
        if self.interface == CO_SIMULATION:
            component = self.dll.fmi3InstantiateCoSimulation(
                instance_name.encode(),
                md.guid.encode(),  # the instantiationToken
                resource_path,
                False,  # visible
                False,  # loggingOn
                False,  # eventModeUsed
                False,  # earlyReturnAllowed
                None,
                0,
                None,
                res.log_callback,
                fmi3IntermediateUpdateCallback(),  # NULL: no intermediate updates asked for
            )
            function = "fmi3InstantiateCoSimulation"
        else:
            component = self.dll.fmi3InstantiateModelExchange(
                instance_name.encode(), md.guid.encode(), resource_path, False, False, None, res.log_callback)
            function = "fmi3InstantiateModelExchange"
        if not component:
            raise FMUError(f"{self.path}: {function} failed{self.sink.take()}")
        self.component = res.component = component
        res.fmu.component = component

    # -- status -----------------------------------------------------------------------------

    def check(self, function: str, status: int, *, where: str = "") -> None:
        """Raise :class:`FMUError` when ``status`` is above ``Warning``, quoting the FMU's log.

        ``where`` is added after the status (e.g. ``" at t=1.5"``).
        """
        if status > _FMI_WARNING:
            if self.component is None:
                raise FMUError(f"{function}: the FMU instance is closed")
            label = STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)
            raise FMUError(f"{function} returned {label}{where}{self.sink.take()}")
        if self.sink.messages:
            self.sink.messages.clear()

    def call(self, function: str, *args, where: str = "") -> None:
        """Call the FMI function ``function`` on the component with ``args``, then :meth:`check` it."""
        self.require_open()
        self.check(function, getattr(self.dll, function)(self.component, *args), where=where)

    def require_open(self) -> None:
        """Raise :class:`FMUError` when the instance is closed."""
        if self.component is None:
            raise FMUError(f"{self.path}: the FMU instance is closed")

    # -- variables --------------------------------------------------------------------------

    def value_references(self, names, what: str = "variable") -> list[int]:
        """Value references of ``names`` (Real variables: FMI 3.0 ``Float64``).

        Raises
        ------
        FMUError
            A name is missing from ``modelDescription.xml`` or is not a Real / Float64.
        """
        out = []
        for name in names:
            v = self.variables.get(name)
            if v is None:
                raise FMUError(f"{self.path}: {what} {name!r} is missing from modelDescription.xml")
            if v.type != self.real_type:
                raise FMUError(f"{self.path}: {what} {name!r} is a {v.type}, not a {self.real_type}")
            out.append(v.valueReference)
        return out

    # -- lifecycle --------------------------------------------------------------------------

    def close(self) -> None:
        """Free the instance, unload the binary and delete the unpacked files (idempotent)."""
        self.component = None
        self.dll = None
        self.calls = None
        self._finalizer()

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` was called."""
        return self.component is None

    def __repr__(self) -> str:
        return (f"FMUInstance({str(self.path)!r}, {self.interface}, FMI {self.fmi_version}, "
                f"{'closed' if self.closed else 'open'})")
