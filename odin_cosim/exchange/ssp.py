"""The closed loop as a system structure: an SSP 1.0 archive and an OSP system structure file.

:func:`write_closed_loop` puts the ODIN plant FMU and a controller FMU (our
exported NMPC-APF controller, :mod:`odin_cosim.exchange.controller_export`) into

* ``closed_loop.ssp``: an SSP 1.0 archive (a zip) holding
  ``SystemStructure.ssd``, both FMUs under ``resources/`` and one parameter
  set per component (``resources/plant.ssv``, ``resources/controller.ssv``);
  libcosim (``CosimExecution.from_ssp_file``) and Ecos
  (``EcosSimulation(ssp_path=...)``) run it;
* ``OspSystemStructure.xml``: the same system in the Open Simulation
  Platform's own format, next to copies of both FMUs, for libcosim's
  ``CosimExecution.from_osp_config_file`` and the ``cosim`` command line.

The connections are the plant's 12 state outputs to the controller's state
inputs and the controller's 8 thrust outputs to the plant's thrust inputs.
The plant and the controller both step at the scenario's communication step
(0.01 s, the base step of the fixed-step algorithm, ``osp:StepSizeHint`` of
each component); the controller computes a new command at each multiple of
its ``sample_time`` and holds it between.

Transfer semantics (both engines step every component over ``[t, t + h]``
from the values transferred at ``t``, then transfer the outputs): the
command the controller computes from the plant's state at ``t_k = k Ts``
reaches the plant at ``t_k + h`` and drives it over
``[t_k + h, t_{k+1} + h)``.  Our master (``[controller] fmu``) calls the
controller before the plant, so there it drives ``[t_k, t_{k+1})``: the
SSP's loop lags ours by one communication step (10 ms).

The scenario's values travel in two ways, so that an engine's default set-up
runs the scenario:

* the copies of the plant FMU (in the archive and next to the OSP file)
  carry the scenario's start state, current and vehicle parameters as their
  start values: ``modelDescription.xml``'s ``start`` attributes are
  rewritten and ``resources/start_values.txt`` holds the same values, which
  the plant FMU applies when it is instantiated.  Neither engine sets start
  values itself (libcosim sets no outputs, so no start state, from a
  parameter set; Ecos applies a parameter set only when ``init()`` names
  it), so without this Ecos's ``init()`` ran without the current and
  libcosim from the SSP started at rest at the origin;
* each component's parameter set ``scenario`` (the current and the vehicle
  parameters: the same values), for a tool that edits or applies sets.

Our controller FMU is exported for the scenario: its start values (the
current among them) are the scenario's already.

libcosim (``libcosimpy``) loads FMI 2.0 only and counts time in integer
nanoseconds: ``CosimExecution.from_step_size(step_size=10_000_000)`` for
0.01 s (``0.01`` would be truncated to 0).  For FMI 3.0 FMUs no
``OspSystemStructure.xml`` is written (libcosim cannot load it); the SSP
runs in Ecos.
"""

from __future__ import annotations

import io
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
from fmpy import read_model_description

from odin_cosim.errors import InputError
from odin_cosim.files import atomic_write_bytes, atomic_write_text
from odin_cosim.model import CURRENT_NAMES, PARAMETER_NAMES, STATE_NAMES, THRUSTER_NAMES

__all__ = [
    "SSP_NAME",
    "OSP_NAME",
    "PLANT_ELEMENT",
    "CONTROLLER_ELEMENT",
    "PARAMETER_SET",
    "START_VALUES_FILE",
    "ClosedLoopFiles",
    "closed_loop_connections",
    "with_start_values",
    "write_closed_loop",
]

SSP_NAME = "closed_loop.ssp"
"""File name of the SSP archive."""
OSP_NAME = "OspSystemStructure.xml"
"""File name of the OSP system structure (libcosim looks for this name in a folder)."""
PLANT_ELEMENT = "plant"
"""Component name of the ODIN plant in both files."""
CONTROLLER_ELEMENT = "controller"
"""Component name of the controller in both files."""
START_VALUES_FILE = "start_values.txt"
"""The plant FMU's resource file of start values (``resources/start_values.txt``): one ``name value`` a line,
applied when the FMU is instantiated (see fmus/odin/cosimulation.c)."""
PARAMETER_SET = "scenario"
"""Name of both components' parameter sets: libcosim applies it by default (each component's
first set); Ecos applies a set only when named: ``EcosSimulation.init(parameter_set="scenario")``."""

_NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
_OSP_CONFIG_NS = "http://opensimulationplatform.com/MSMI/OSPSystemStructure"
_FMU_TYPE = "application/x-fmu-sharedlibrary"
_OSP_ANNOTATION = "com.opensimulationplatform"
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)  # fixed timestamps: the same inputs give the same archive
_SSP_KINDS = ("input", "output", "parameter", "calculatedParameter")
_SSC_TYPES = {"Real": "Real", "Float64": "Real", "Float32": "Real", "Integer": "Integer", "Int32": "Integer",
              "Boolean": "Boolean", "String": "String"}


def _q(prefixed: str) -> str:
    prefix, name = prefixed.split(":")
    return f"{{{_NS[prefix]}}}{name}"


for _prefix, _uri in _NS.items():
    ET.register_namespace(_prefix, _uri)


@dataclass(frozen=True)
class ClosedLoopFiles:
    """What :func:`write_closed_loop` wrote."""

    ssp: Path
    """The SSP 1.0 archive."""
    osp: Path | None
    """The OSP system structure file; None for FMI 3.0 FMUs (libcosim loads FMI 2.0 only)."""
    fmus: tuple[Path, ...]
    """The FMU copies written next to the OSP file (an FMU already there is not copied)."""
    notes: tuple[str, ...] = field(default=())
    """What a user should know about this system (e.g. no OSP file for FMI 3.0 FMUs)."""


@dataclass(frozen=True)
class _Variable:
    name: str
    type: str
    causality: str
    unit: str | None
    start: str | None


def _read(fmu: Path):
    try:
        md = read_model_description(str(fmu))
    except Exception as exc:  # noqa: BLE001 - fmpy raises many kinds for a bad archive
        raise InputError(f"{fmu}: not a readable FMU ({type(exc).__name__}: {exc})") from None
    if md.coSimulation is None:
        raise InputError(f"{fmu}: the FMU has no Co-Simulation interface")
    return md


def _variables(md) -> dict[str, _Variable]:
    return {v.name: _Variable(v.name, _SSC_TYPES.get(v.type, v.type), v.causality, v.unit,
                              None if v.start is None else str(v.start))
            for v in md.modelVariables}


def _set_starts(description: bytes, values: dict[str, str]) -> bytes:
    """``modelDescription.xml`` with the ``start`` attribute of each named variable set (FMI 2.0 and 3.0)."""
    root = ET.fromstring(description)
    variables = root.find("ModelVariables")
    if variables is None:
        raise InputError("modelDescription.xml has no ModelVariables")
    missing = dict(values)
    for var in variables:
        name = var.get("name")
        if name not in missing:
            continue
        # FMI 2.0: <ScalarVariable name=...><Real start=.../>; FMI 3.0: <Float64 name=... start=.../>
        target = var[0] if var.tag == "ScalarVariable" and len(var) else var
        target.set("start", missing.pop(name))
    if missing:
        raise InputError(f"modelDescription.xml has no variable {sorted(missing)[0]!r}")
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"


def with_start_values(fmu_bytes: bytes, values: list[tuple[str, str]]) -> bytes:
    """A copy of an FMU archive that carries ``values`` as its start values.

    The copy's ``modelDescription.xml`` states them as ``start`` attributes
    and ``resources/start_values.txt`` (:data:`START_VALUES_FILE`) holds
    them for the FMU to apply when it is instantiated (the ODIN plant FMU
    does; any other member is copied unchanged).

    Parameters
    ----------
    fmu_bytes : bytes
        The FMU archive.
    values : list of (str, str)
        ``(variable name, value as text)`` pairs.

    Returns
    -------
    bytes
        The new archive (fixed timestamps: the same input gives the same bytes).

    Raises
    ------
    InputError
        The archive has no ``modelDescription.xml`` or no variable of that name.
    """
    text = "".join(f"{name} {value}\n" for name, value in values)
    header = "# start values of this copy (odin-cosim closed loop): name value\n"
    members = []
    with zipfile.ZipFile(io.BytesIO(fmu_bytes)) as zf:
        names = zf.namelist()
        if "modelDescription.xml" not in names:
            raise InputError("the FMU archive has no modelDescription.xml")
        for name in names:
            if name == f"resources/{START_VALUES_FILE}":
                continue
            data = zf.read(name)
            if name == "modelDescription.xml":
                data = _set_starts(data, dict(values))
            members.append((name, data))
    members.append((f"resources/{START_VALUES_FILE}", (header + text).encode("utf-8")))
    return _zip_bytes(members)


def closed_loop_connections() -> list[tuple[str, str, str, str]]:
    """The connections ``(start element, start connector, end element, end connector)`` of the loop."""
    states = [(PLANT_ELEMENT, name, CONTROLLER_ELEMENT, name) for name in STATE_NAMES]
    thrusts = [(CONTROLLER_ELEMENT, name, PLANT_ELEMENT, name) for name in THRUSTER_NAMES]
    return states + thrusts


def _check_names(fmu: Path, variables: dict[str, _Variable], needs: dict[str, str]) -> None:
    for name, causality in needs.items():
        var = variables.get(name)
        if var is None:
            raise InputError(f"{fmu}: the FMU has no variable {name!r} (needed as {causality})")
        if var.causality != causality:
            raise InputError(f"{fmu}: variable {name!r} has causality {var.causality!r}; the closed loop needs "
                             f"{causality!r}")


def _number(value: float) -> str:
    return repr(float(value))


def _parameter_set(name: str, values: list[tuple[str, str, str]]) -> bytes:
    """An ``.ssv`` parameter set: ``values`` are (variable, SSC type, text value)."""
    root = ET.Element(_q("ssv:ParameterSet"), {"version": "1.0", "name": name})
    params = ET.SubElement(root, _q("ssv:Parameters"))
    for variable, kind, text in values:
        p = ET.SubElement(params, _q("ssv:Parameter"), {"name": variable})
        ET.SubElement(p, _q(f"ssv:{kind}"), {"value": text})
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"


def _component(elements: ET.Element, name: str, source: str, variables: dict[str, _Variable],
               connectors: list[str], step: float, ssv: str) -> None:
    comp = ET.SubElement(elements, _q("ssd:Component"), {"name": name, "type": _FMU_TYPE, "source": source})
    conns = ET.SubElement(comp, _q("ssd:Connectors"))
    for var_name in connectors:
        var = variables[var_name]
        kind = var.causality if var.causality in _SSP_KINDS else "unspecified"
        c = ET.SubElement(conns, _q("ssd:Connector"), {"name": var_name, "kind": kind})
        attrs = {"unit": var.unit} if var.unit and var.type == "Real" else {}
        ET.SubElement(c, _q(f"ssc:{var.type}"), attrs)
    bindings = ET.SubElement(comp, _q("ssd:ParameterBindings"))
    ET.SubElement(bindings, _q("ssd:ParameterBinding"), {"source": ssv})
    notes = ET.SubElement(comp, _q("ssd:Annotations"))
    ann = ET.SubElement(notes, _q("ssc:Annotation"), {"type": _OSP_ANNOTATION})
    ET.SubElement(ann, _q("osp:StepSizeHint"), {"value": _number(step)})


def _system_structure(scenario, plant_vars, controller_vars, parameter_names, controller_parameters) -> bytes:
    h = float(scenario.communication_step)
    root = ET.Element(_q("ssd:SystemStructureDescription"), {"version": "1.0", "name": f"{scenario.name}-closed-loop"})
    system = ET.SubElement(root, _q("ssd:System"), {
        "name": "closed_loop",
        "description": f"ODIN plant and controller of scenario {scenario.name!r} (odin-cosim)",
    })
    elements = ET.SubElement(system, _q("ssd:Elements"))
    plant_connectors = list(STATE_NAMES) + list(THRUSTER_NAMES) + list(CURRENT_NAMES) + list(parameter_names)
    _component(elements, PLANT_ELEMENT, "resources/ODIN.fmu", plant_vars, plant_connectors, h,
               "resources/plant.ssv")
    controller_connectors = (list(STATE_NAMES) + list(CURRENT_NAMES) + list(THRUSTER_NAMES)
                             + [n for n in ("solver_status", "solve_time") if n in controller_vars]
                             + [name for name, _, _ in controller_parameters])
    _component(elements, CONTROLLER_ELEMENT, "resources/ODIN_NMPC.fmu", controller_vars, controller_connectors, h,
               "resources/controller.ssv")
    connections = ET.SubElement(system, _q("ssd:Connections"))
    for a, ac, b, bc in closed_loop_connections():
        ET.SubElement(connections, _q("ssd:Connection"),
                      {"startElement": a, "startConnector": ac, "endElement": b, "endConnector": bc})
    experiment = ET.SubElement(root, _q("ssd:DefaultExperiment"),
                               {"startTime": "0.0", "stopTime": _number(scenario.duration)})
    notes = ET.SubElement(experiment, _q("ssd:Annotations"))
    ann = ET.SubElement(notes, _q("ssc:Annotation"), {"type": _OSP_ANNOTATION})
    algorithm = ET.SubElement(ann, _q("osp:Algorithm"))
    ET.SubElement(algorithm, _q("osp:FixedStepAlgorithm"), {"baseStepSize": _number(h)})
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True) + b"\n"


def _osp_structure(scenario, plant_values, controller_values, plant_name: str, controller_name: str) -> str:
    h = _number(scenario.communication_step)
    root = ET.Element("OspSystemStructure", {"xmlns": _OSP_CONFIG_NS, "version": "0.1"})
    ET.SubElement(root, "StartTime").text = "0.0"
    ET.SubElement(root, "BaseStepSize").text = h
    ET.SubElement(root, "Algorithm").text = "fixedStep"
    simulators = ET.SubElement(root, "Simulators")
    for name, source, values in ((PLANT_ELEMENT, plant_name, plant_values),
                                 (CONTROLLER_ELEMENT, controller_name, controller_values)):
        sim = ET.SubElement(simulators, "Simulator", {"name": name, "source": source, "stepSize": h})
        initial = ET.SubElement(sim, "InitialValues")
        for variable, kind, text in values:
            iv = ET.SubElement(initial, "InitialValue", {"variable": variable})
            ET.SubElement(iv, kind, {"value": text})
    connections = ET.SubElement(root, "Connections")
    for a, ac, b, bc in closed_loop_connections():
        vc = ET.SubElement(connections, "VariableConnection")
        ET.SubElement(vc, "Variable", {"simulator": a, "name": ac})
        ET.SubElement(vc, "Variable", {"simulator": b, "name": bc})
    ET.indent(root)
    return ET.tostring(root, encoding="unicode", xml_declaration=True) + "\n"


def _controller_parameters(controller_vars: dict[str, _Variable]) -> list[tuple[str, str, str]]:
    """The controller FMU's own parameters at their start values (what the .ssv states)."""
    return [(v.name, v.type, v.start) for v in controller_vars.values()
            if v.causality == "parameter" and v.start is not None and v.type in ("Real", "Integer")]


def _start_state(plant_vars: dict[str, _Variable], x0: np.ndarray) -> list[tuple[str, str, str]]:
    """The start state's entries of the plant's parameter set: the states whose value differs from the FMU's start."""
    out = []
    for name, value in zip(STATE_NAMES, x0):
        start = plant_vars[name].start
        if start is None or float(start) != float(value):
            out.append((name, "Real", _number(value)))
    return out


def _zip_bytes(members: list[tuple[str, bytes]]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in members:
            info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o755 if name.endswith((".so", ".dll", ".dylib")) else 0o644) << 16
            zf.writestr(info, data)
    return buf.getvalue()


def _zip(archive: Path, members: list[tuple[str, bytes]]) -> None:
    atomic_write_bytes(archive, _zip_bytes(members))


def write_closed_loop(out_dir, scenario, *, plant_fmu, controller_fmu) -> ClosedLoopFiles:
    """Write the closed loop of ``scenario`` with these two FMUs as SSP and OSP files in ``out_dir``.

    Parameters
    ----------
    out_dir : path-like
        The folder (made if missing).  ``closed_loop.ssp``,
        ``OspSystemStructure.xml`` (FMI 2.0 only) and copies of both FMUs
        (``ODIN.fmu``, ``ODIN_NMPC.fmu``) go into it.  The plant's copies
        (there and in the archive) carry the scenario's start state, current
        and vehicle parameters as start values (:func:`with_start_values`).
    scenario : odin_cosim.scenario.Scenario
        Its duration, communication step, current, start state and plant
        parameters configure the system.
    plant_fmu, controller_fmu : path-like
        The ODIN plant FMU (:func:`odin_cosim.fmu.build.ensure_fmu`) and the
        controller FMU, both Co-Simulation, of the same FMI version.

    Returns
    -------
    ClosedLoopFiles

    Raises
    ------
    InputError
        An FMU that cannot be read, has no Co-Simulation interface, lacks a
        variable of the loop, or FMUs of two FMI versions.
    """
    out = Path(out_dir)
    plant_fmu, controller_fmu = Path(plant_fmu), Path(controller_fmu)
    plant_md, controller_md = _read(plant_fmu), _read(controller_fmu)
    if plant_md.fmiVersion != controller_md.fmiVersion:
        raise InputError(f"{controller_fmu}: FMI {controller_md.fmiVersion}, but the plant {plant_fmu} is FMI "
                         f"{plant_md.fmiVersion}: the closed loop needs one FMI version")
    fmi2 = plant_md.fmiVersion.startswith("2")
    plant_vars, controller_vars = _variables(plant_md), _variables(controller_md)
    _check_names(plant_fmu, plant_vars, {**{n: "output" for n in STATE_NAMES}, **{n: "input" for n in THRUSTER_NAMES},
                                         **{n: "input" for n in CURRENT_NAMES}})
    _check_names(controller_fmu, controller_vars, {**{n: "input" for n in STATE_NAMES},
                                                   **{n: "input" for n in CURRENT_NAMES},
                                                   **{n: "output" for n in THRUSTER_NAMES}})
    params = scenario.plant_parameters().to_vector()
    parameter_names = [n for n in PARAMETER_NAMES if n in plant_vars]
    current = [_number(c) for c in scenario.current]
    x0 = np.asarray(scenario.start_state, dtype=float)
    plant_set = ([(n, "Real", c) for n, c in zip(CURRENT_NAMES, current)]
                 + [(n, "Real", _number(v)) for n, v in zip(PARAMETER_NAMES, params) if n in plant_vars])
    plant_starts = ([(n, text) for n, _, text in plant_set]
                    + [(n, _number(v)) for n, v in zip(STATE_NAMES, x0)])
    plant_copy = with_start_values(plant_fmu.read_bytes(), plant_starts)
    controller_parameters = _controller_parameters(controller_vars)
    controller_values = [(n, "Real", c) for n, c in zip(CURRENT_NAMES, current)] + controller_parameters
    ssd = _system_structure(scenario, plant_vars, controller_vars, parameter_names, controller_parameters)
    out.mkdir(parents=True, exist_ok=True)
    ssp = out / SSP_NAME
    _zip(ssp, [
        ("SystemStructure.ssd", ssd),
        ("resources/ODIN.fmu", plant_copy),
        ("resources/ODIN_NMPC.fmu", controller_fmu.read_bytes()),
        ("resources/plant.ssv", _parameter_set(PARAMETER_SET, plant_set)),
        ("resources/controller.ssv", _parameter_set(PARAMETER_SET, controller_values)),
    ])
    copies = []
    for data, source, name in ((plant_copy, plant_fmu, "ODIN.fmu"), (None, controller_fmu, "ODIN_NMPC.fmu")):
        target = out / name
        if data is not None or source.resolve() != target.resolve():
            atomic_write_bytes(target, data if data is not None else source.read_bytes())
            copies.append(target)
    notes = []
    osp = None
    if fmi2:
        osp = out / OSP_NAME
        atomic_write_text(osp, _osp_structure(scenario, plant_set + _start_state(plant_vars, x0), controller_values,
                                              "ODIN.fmu", "ODIN_NMPC.fmu"))
    else:
        stale = out / OSP_NAME
        if stale.is_file():
            stale.unlink()
        notes.append(f"FMI {plant_md.fmiVersion}: no {OSP_NAME} written (libcosim loads FMI 2.0 FMUs only); "
                     f"run {SSP_NAME} in Ecos")
    return ClosedLoopFiles(ssp, osp, tuple(copies), tuple(notes))
