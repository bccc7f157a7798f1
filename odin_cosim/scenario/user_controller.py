"""A user's own controller in the ``[controller]`` table (``python = ...`` or ``fmu = ...``), as plain data.

A scenario runs our controller (``mode = "nmpc"``) or the published one
(``mode = "paper"``) unless its ``[controller]`` table names a controller of
the user's::

    [controller]
    python = "blind:factory"    # module:factory; the module is found next to this file, then on sys.path
    sample_time = 0.1           # the master calls the controller every sample_time

or::

    [controller]
    fmu = "my_controller.fmu"   # a Co-Simulation FMU (FMI 2.0 or 3.0); relative to this file
    # only where its names differ from ours (x y z phi theta psi u v w p q r, current_x/y/z, thrust_1..8):
    state = ["n", "e", "d", "roll", "pitch", "yaw", "u", "v", "w", "p", "q", "r"]
    current = ["vc_n", "vc_e", "vc_d"]      # or [] for an FMU without current inputs
    thrust = ["T1", "T2", "T3", "T4", "T5", "T6", "T7", "T8"]
    solver_status = "status"                # optional outputs: used when present
    solve_time = "cpu_s"
    solved_status = [0]                     # the solver_status values of a solved update (default [0])

The two are exclusive, with each other and with ``mode``; with either, the
keys of our controller have no effect but ``sample_time``, and are refused
(:func:`odin_cosim.scenario.schema.inapplicable_reason`).  This module reads
the keys into a :class:`PythonControllerSpec` or a :class:`FMUControllerSpec`
(the resolved ``scenario.toml`` writes ``python_file``, the file the module was
found in, and the FMU by its absolute path); finding and importing the module
is :mod:`odin_cosim.control.user_module`'s, checking the FMU
:mod:`odin_cosim.fmu.controller_fmu`'s (both called lazily by the loader).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from odin_cosim.errors import ScenarioError
from odin_cosim.model.dynamics import CURRENT_NAMES, STATE_NAMES, THRUSTER_NAMES

__all__ = [
    "USER_CONTROLLER_KEYS",
    "PYTHON_KEYS",
    "FMU_KEYS",
    "USER_MODES",
    "PythonControllerSpec",
    "FMUControllerSpec",
    "UserControllerSpec",
    "split_user_keys",
    "python_spec_from_table",
    "fmu_spec_from_table",
    "base_dir_of",
]

PYTHON_KEYS = ("python", "python_file")
"""Keys of a Python controller: ``module:factory`` and (optional, written resolved) the module's file."""
FMU_KEYS = ("fmu", "state", "current", "thrust", "solver_status", "solve_time", "solved_status")
"""Keys of an FMU controller: the file and the names of its variables where they differ from ours."""
USER_CONTROLLER_KEYS = PYTHON_KEYS + FMU_KEYS
"""The ``[controller]`` keys that name a user's controller (beside the fields of ControllerSettings)."""
USER_MODES = ("python", "fmu")
"""``ControllerSettings.mode`` of a user's controller (set by the ``python`` or ``fmu`` key, never written)."""

_MODULE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*")
_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_NAME_DEFAULTS = {"state": STATE_NAMES, "current": CURRENT_NAMES, "thrust": THRUSTER_NAMES}
_OPTIONAL_OUTPUTS = {"solver_status": "solver_status", "solve_time": "solve_time"}


@dataclass(frozen=True)
class PythonControllerSpec:
    """A controller in a Python module: ``factory(scenario)`` returns an object with ``update(t, state)``."""

    kind: ClassVar[str] = "python"
    module: str
    """The module's dotted name, as written (``"blind"``, ``"mypkg.ctrl"``)."""
    factory: str
    """The name of the factory in the module."""
    file: Path
    """The module's file (absolute): where the module was found, or the ``python_file`` given."""

    @property
    def name(self) -> str:
        """``module:factory``."""
        return f"{self.module}:{self.factory}"

    def to_table(self) -> dict:
        """The keys of the ``[controller]`` table (the file absolute)."""
        return {"python": self.name, "python_file": str(self.file)}


@dataclass(frozen=True)
class FMUControllerSpec:
    """A Co-Simulation controller FMU and the names of its variables (in our order)."""

    kind: ClassVar[str] = "fmu"
    fmu: Path
    """The FMU file (absolute)."""
    state: tuple[str, ...] = STATE_NAMES
    """Its inputs for the 12 states ``x, y, z, phi, theta, psi, u, v, w, p, q, r``."""
    current: tuple[str, ...] = CURRENT_NAMES
    """Its inputs for the current ``current_x, current_y, current_z`` (m/s, inertial); empty: none."""
    thrust: tuple[str, ...] = THRUSTER_NAMES
    """Its outputs for the thrusts ``thrust_1 .. thrust_8`` (N)."""
    solver_status: str | None = None
    """Its solver-status output (0 = solved); None: ``solver_status`` when the FMU has one."""
    solve_time: str | None = None
    """Its solve-time output (s); None: ``solve_time`` when the FMU has one."""
    solved_status: tuple[int, ...] | None = None
    """The ``solver_status`` values of a solved update; None: 0 (odin-cosim's exported FMU: its own codes)."""

    @property
    def name(self) -> str:
        """The FMU's file name."""
        return self.fmu.name

    def output_name(self, key: str) -> tuple[str, bool]:
        """(the name of the optional output ``key``, whether it was given and so is required)."""
        given = getattr(self, key)
        return (given, True) if given is not None else (_OPTIONAL_OUTPUTS[key], False)

    def to_table(self) -> dict:
        """The keys of the ``[controller]`` table (the FMU absolute, names only where they differ)."""
        table: dict = {"fmu": str(self.fmu)}
        for key, default in _NAME_DEFAULTS.items():
            if getattr(self, key) != default:
                table[key] = list(getattr(self, key))
        for key in _OPTIONAL_OUTPUTS:
            if getattr(self, key) is not None:
                table[key] = getattr(self, key)
        if self.solved_status is not None:
            table["solved_status"] = list(self.solved_status)
        return table


UserControllerSpec = PythonControllerSpec | FMUControllerSpec
"""Either kind of a user's controller."""


def base_dir_of(source: str) -> Path:
    """The folder relative names of ``source`` are taken from: the file's folder, else the working folder."""
    path = Path(source)
    return path.resolve().parent if path.is_file() else Path.cwd()


def split_user_keys(table, source: str, prefix: str = "controller.") -> tuple[dict, dict]:
    """(the keys of ours, the keys of a user's controller) of a ``[controller]`` table; checks they go together.

    Raises
    ------
    ScenarioError
        ``python`` and ``fmu`` both given; ``python_file`` without ``python``;
        a name mapping without ``fmu``; ``mode`` beside either.
    """
    ours = {k: v for k, v in table.items() if k not in USER_CONTROLLER_KEYS}
    user = {k: v for k, v in table.items() if k in USER_CONTROLLER_KEYS}
    if "python" in user and "fmu" in user:
        raise ScenarioError(source, f"{prefix}fmu", "and controller.python are both given: a run has one "
                            "controller; give python = \"module:factory\" or fmu = \"file.fmu\"")
    if "python" in user:
        extra = sorted(set(user) - set(PYTHON_KEYS))
        if extra:
            raise ScenarioError(source, f"{prefix}{extra[0]}", "names a variable of a controller FMU; it has no "
                                "effect with python = ..., remove the key")
    elif "fmu" in user:
        if "python_file" in user:
            raise ScenarioError(source, f"{prefix}python_file", "goes with python = \"module:factory\", not with "
                                "fmu = ...; remove the key")
    elif user:
        key = sorted(user)[0]
        needs = "python = \"module:factory\"" if key == "python_file" else "fmu = \"file.fmu\""
        raise ScenarioError(source, f"{prefix}{key}", f"has no effect without {needs}; remove the key")
    if user and "mode" in ours:
        kind = "python" if "python" in user else "fmu"
        raise ScenarioError(source, f"{prefix}mode", f"= {ours['mode']!r} and controller.{kind} are both given: "
                            f"mode picks one of our controllers, {kind} = ... names yours; remove mode")
    return ours, user


def _string(source: str, field: str, value) -> str:
    if not isinstance(value, str) or not value:
        raise ScenarioError(source, field, f"= {value!r} must be a non-empty string")
    return value


def python_spec_from_table(user: dict, source: str, prefix: str = "controller.") -> tuple[str, str, Path | None]:
    """(module, factory, the ``python_file`` given, resolved from the source's folder, or None).

    The module is not looked for here (see :mod:`odin_cosim.control.user_module`).
    """
    text = _string(source, f"{prefix}python", user["python"])
    module, sep, factory = text.partition(":")
    if not sep or not _MODULE.fullmatch(module) or not _IDENTIFIER.fullmatch(factory):
        raise ScenarioError(source, f"{prefix}python", f"= {text!r} must be \"module:factory\" (a module's dotted "
                            "name, a colon and the name of the function that makes the controller)")
    given = user.get("python_file")
    if given is None:
        return module, factory, None
    given = _string(source, f"{prefix}python_file", given)
    path = Path(given) if Path(given).is_absolute() else base_dir_of(source) / given
    if path.suffix != ".py":
        raise ScenarioError(source, f"{prefix}python_file", f"= {given!r} must be the path of a .py file")
    return module, factory, path.resolve()


def fmu_spec_from_table(user: dict, source: str, prefix: str = "controller.") -> FMUControllerSpec:
    """The :class:`FMUControllerSpec` of the keys (the FMU itself is not opened here)."""
    fmu = _string(source, f"{prefix}fmu", user["fmu"])
    if not fmu.endswith(".fmu"):
        raise ScenarioError(source, f"{prefix}fmu", f"= {fmu!r} must be the path of an .fmu file")
    path = Path(fmu) if Path(fmu).is_absolute() else base_dir_of(source) / fmu
    names = {}
    for key, default in _NAME_DEFAULTS.items():
        value = user.get(key, list(default))
        sizes = (len(default), 0) if key == "current" else (len(default),)
        if not (isinstance(value, list) and len(value) in sizes and all(isinstance(v, str) and v for v in value)):
            what = f"{len(default)} variable names (for {', '.join(default)})" + (", or [] for none" if key == "current" else "")
            raise ScenarioError(source, f"{prefix}{key}", f"= {value!r} must be {what}")
        names[key] = tuple(value)
    used = [*names["state"], *names["current"], *names["thrust"]]
    twice = sorted({n for n in used if used.count(n) > 1})
    if twice:
        raise ScenarioError(source, f"{prefix}fmu", f"names the variable {twice[0]!r} more than once "
                            "(state, current and thrust must be different variables)")
    for key in _OPTIONAL_OUTPUTS:
        if key in user:
            names[key] = _string(source, f"{prefix}{key}", user[key])
    if "solved_status" in user:
        value = user["solved_status"]
        if not (isinstance(value, list) and value and all(isinstance(v, int) and not isinstance(v, bool) for v in value)):
            raise ScenarioError(source, f"{prefix}solved_status", f"= {value!r} must be a non-empty array of integers "
                                "(the solver_status values of a solved update)")
        names["solved_status"] = tuple(sorted(set(value)))
    return FMUControllerSpec(path.resolve(), **names)
