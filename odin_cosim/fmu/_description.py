"""``modelDescription.xml`` (FMI 2.0 and 3.0) and ``sources/buildDescription.xml`` of the ODIN FMU.

The XML comes from the template files in ``odin_cosim/fmu/templates/``:
``fmi2_model_description.xml`` and ``fmi3_model_description.xml`` share the
parts both versions have (``common.xml``: model attributes, units, log
categories, default experiment, variable attributes, dependencies).  This
module checks the variables and turns them into what the templates render:
the same variables, units and structure for both versions, referred to by
their 1-based index in ``ModelVariables`` (FMI 2.0, which leaves ``time``
implicit) or by their value reference (FMI 3.0).  Every value is escaped as
an XML attribute.  Private to :mod:`odin_cosim.fmu.build`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cache

import casadi as ca
import jinja2
import markupsafe

from odin_cosim.errors import FMUError
from odin_cosim.fmu._codegen import Variable
from odin_cosim.provenance import VERSION

__all__ = ["MODEL_IDENTIFIER", "UNIT_DEFINITIONS", "model_description", "build_description"]

MODEL_IDENTIFIER = "ODIN"
"""Model identifier: the binary is ``binaries/<platform>/ODIN.so``."""

UNIT_DEFINITIONS: dict[str, dict[str, int]] = {
    "s": {"s": 1},
    "m": {"m": 1},
    "rad": {"rad": 1},
    "kg": {"kg": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "m/s": {"m": 1, "s": -1},
    "rad/s": {"rad": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "rad/s2": {"rad": 1, "s": -2},
    "kg m2": {"kg": 1, "m": 2},
    "N s/m": {"kg": 1, "s": -1},
    "N s2/m2": {"kg": 1, "m": -1},
    "N m s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N m s2/rad2": {"kg": 1, "m": 2, "rad": -2},
}
"""SI base-unit exponents of every unit the FMU uses (FMI ``BaseUnit``)."""

_TEMPLATES = {2: "fmi2_model_description.xml", 3: "fmi3_model_description.xml"}
_ATTRIBUTE_ESCAPES = (("&", "&amp;"), ("<", "&lt;"), (">", "&gt;"), ('"', "&quot;"),
                      ("\r", "&#13;"), ("\n", "&#10;"), ("\t", "&#09;"))


def _escape_attribute(value) -> markupsafe.Markup:
    """``value`` as the text of a double-quoted XML attribute (what :mod:`xml.etree` writes).

    The templates' ``finalize``: a macro's output (already :class:`~markupsafe.Markup`) passes as it is.
    """
    if isinstance(value, markupsafe.Markup):
        return value
    text = str(value)
    for char, entity in _ATTRIBUTE_ESCAPES:
        text = text.replace(char, entity)
    return markupsafe.Markup(text)


@cache
def _environment() -> jinja2.Environment:
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("odin_cosim.fmu", "templates"),
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        undefined=jinja2.StrictUndefined,
        finalize=_escape_attribute,
        autoescape=True,  # every value through finalize; macros' output is not escaped twice
    )
    return env


def _render(template: str, **context) -> str:
    return _environment().get_template(template).render(**context)


def _real(value: float | None) -> str | None:
    return None if value is None else repr(float(value))


@dataclass(frozen=True)
class _Dependency:
    """One ``ModelStructure`` entry: the unknown and what it depends on (references)."""

    ref: int
    deps: list[int]


@dataclass(frozen=True)
class _Row:
    """One variable as the templates write it (references resolved, numbers formatted)."""

    name: str
    vr: int
    description: str
    causality: str
    variability: str
    initial: str | None
    unit: str
    start: str | None
    minimum: str | None
    derivative: int | None


def _check(variables: Sequence[Variable]) -> None:
    unknown_units = sorted({v.unit for v in variables} - UNIT_DEFINITIONS.keys())
    if unknown_units:
        raise FMUError(f"units {unknown_units} have no entry in UNIT_DEFINITIONS (odin_cosim/fmu/_description.py)")
    for expected_vr, v in enumerate(variables):
        if v.vr != expected_vr:
            raise FMUError(f"variable {v.name!r} has vr={v.vr}, expected {expected_vr}: the list must be in vr order")


def _structure(variables: Sequence[Variable], ref: Callable[[int], int], runtime_deps, initial_deps) -> dict:
    by_kind: dict[str, list[Variable]] = {}
    for v in variables:
        by_kind.setdefault(v.kind, []).append(v)
    states = by_kind["state"]
    derivatives = by_kind["derivative"]
    runtime_known = states + by_kind["thruster"] + by_kind["current"]
    initial_known = runtime_known + by_kind["parameter"]
    return {
        "outputs": [_Dependency(ref(s.vr), [ref(s.vr)]) for s in states],
        "derivatives": [_Dependency(ref(d.vr), sorted(ref(runtime_known[c].vr) for c in cols))
                        for d, cols in zip(derivatives, runtime_deps)],
        "initial_unknowns": [_Dependency(ref(d.vr), sorted(ref(initial_known[c].vr) for c in cols))
                             for d, cols in zip(derivatives, initial_deps)],
    }


def model_description(
    fmi_version: int,
    variables: Sequence[Variable],
    token: str,
    runtime_deps: Sequence[Sequence[int]],
    initial_deps: Sequence[Sequence[int]],
    c_sources: Sequence[str] = (),
) -> str:
    """The text of ``modelDescription.xml`` for FMI ``fmi_version`` (2 or 3).

    Parameters
    ----------
    fmi_version : {2, 3}
        The FMI version of the description.
    variables : sequence of Variable
        In value-reference order (see :func:`odin_cosim.fmu._codegen.variables`);
        FMI 2.0 leaves ``time`` out (implicit).
    token : str
        The build's GUID (FMI 2.0) or instantiation token (FMI 3.0), also
        compiled into the binary.
    runtime_deps, initial_deps : sequence of sequence of int
        Per state derivative, 0-based columns of ``[x; u; v_c]`` resp.
        ``[x; u; v_c; p]`` it depends on (see ``structural_dependencies``).
    c_sources : sequence of str
        FMI 2.0: the C files under ``sources/`` to compile (FMI 3.0 lists them
        in ``buildDescription.xml`` only).
    """
    _check(variables)
    if fmi_version == 2:
        # The independent variable stays implicit ("time", unit s; FMI 2.0 section 2.2.7): FMI Library
        # before 3.0 (inside libcosim, PyFMI, OMSimulator) wrongly asks a declared one for a start value.
        declared = [v for v in variables if v.kind != "time"]
        index = {v.vr: i + 1 for i, v in enumerate(declared)}  # 1-based position in ModelVariables
        ref = index.__getitem__
    elif fmi_version == 3:
        declared = list(variables)
        ref = int
    else:
        raise FMUError(f"fmi_version={fmi_version!r} must be 2 or 3")
    rows = [
        _Row(v.name, v.vr, v.description, v.causality, v.variability, v.initial, v.unit, _real(v.start),
             _real(v.minimum), None if v.derivative_of is None else ref(v.derivative_of))
        for v in declared
    ]
    units = [{"name": name, "base": list(UNIT_DEFINITIONS[name].items())} for name in sorted({v.unit for v in variables})]
    model = {
        "model_identifier": MODEL_IDENTIFIER,
        "token_attribute": "guid" if fmi_version == 2 else "instantiationToken",
        "token": token,
        "version": VERSION,
        "casadi_version": ca.__version__,
        "sources": list(c_sources),
        "units": units,
        "variables": rows,
        **_structure(variables, ref, runtime_deps, initial_deps),
    }
    return _render(_TEMPLATES[fmi_version], m=model)


def build_description(c_sources: Sequence[str]) -> str:
    """The text of ``sources/buildDescription.xml`` (FMI 3.0 format, read by fmpy for FMI 2.0 too)."""
    return _render("build_description.xml", model_identifier=MODEL_IDENTIFIER, sources=list(c_sources))
