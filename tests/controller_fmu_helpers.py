"""A small controller FMU for the tests of the master's FMU driving, built from tests/data/controller_fmu/.

:func:`build_test_controller` compiles ``test_controller.c`` (through the
project's one compiler call, :mod:`odin_cosim.compiler`) as an FMI 2.0 or 3.0
Co-Simulation FMU whose law is a linear feedback a Python controller can
mirror exactly (:data:`MIRROR_MODULE`): ``thrust_k = gain * in_k`` for the
first eight states, ``thrust_1 += current_x``.  Variants fail on purpose
(``fail_at``: doStep returns Error; ``nan_at``: a NaN thrust) or report a
``solver_status``.  fmpy binds every function of its FMI version, so those the
tests never call are generated as stubs returning Error.
"""

from __future__ import annotations

import hashlib
import zipfile
from pathlib import Path

from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from odin_cosim.compiler import run_compiler
from odin_cosim.model.dynamics import CURRENT_NAMES, STATE_NAMES, THRUSTER_NAMES

__all__ = ["build_test_controller", "MIRROR_MODULE", "write_mirror_module", "GAIN"]

SOURCE = Path(__file__).parent / "data" / "controller_fmu" / "test_controller.c"
GAIN = -0.5
"""The feedback gain of the default build."""
_IMPLEMENTED = {
    2: {"fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate", "fmi2FreeInstance",
        "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
        "fmi2Reset", "fmi2SetReal", "fmi2GetReal", "fmi2GetInteger", "fmi2DoStep"},
    3: {"fmi3GetVersion", "fmi3SetDebugLogging", "fmi3InstantiateCoSimulation", "fmi3FreeInstance",
        "fmi3EnterInitializationMode", "fmi3ExitInitializationMode", "fmi3Terminate", "fmi3Reset",
        "fmi3SetFloat64", "fmi3GetFloat64", "fmi3GetInt32", "fmi3DoStep"},
}
_PLATFORM = {2: "linux64", 3: "x86_64-linux"}

MIRROR_MODULE = '''"""The test controller FMU's law in Python (tests/controller_fmu_helpers.py)."""
import numpy as np

GAIN = {gain!r}


class Mirror:
    def __init__(self, scenario):
        self.current_x = float(scenario.current[0])

    def update(self, t, state):
        thrust = GAIN * np.asarray(state[0:8], dtype=float)
        thrust[0] += self.current_x
        return thrust


def factory(scenario):
    return Mirror(scenario)
'''
"""A Python module with the same law (format with ``gain``)."""


def write_mirror_module(folder: Path, gain: float = GAIN, name: str = "mirror") -> Path:
    """Write the Python mirror of the FMU's law as ``folder/NAME.py``."""
    path = Path(folder) / f"{name}.py"
    path.write_text(MIRROR_MODULE.format(gain=gain))
    return path


def _stubs(version: int) -> str:
    prefix = f"fmi{version}"
    cls = FMU2Slave if version == 2 else FMU3Slave
    names = sorted(n for n in dir(cls) if n.startswith(prefix) and n not in _IMPLEMENTED[version])
    return "\n".join(f"int {n}(void) {{ return 3; }}" for n in names) + "\n"


def _variables(version: int) -> list[tuple[str, int, str, str]]:
    """(name, value reference, causality, type) of every variable."""
    real = "Real" if version == 2 else "Float64"
    out = [(n, 1 + i, "input", real) for i, n in enumerate(STATE_NAMES + CURRENT_NAMES)]
    out += [(n, 16 + i, "output", real) for i, n in enumerate(THRUSTER_NAMES)]
    out += [("solver_status", 24, "output", "Integer" if version == 2 else "Int32"), ("solve_time", 25, "output", real)]
    return out


def _description(version: int, name: str, guid: str, rename: dict, remove: set) -> str:
    variables = [(rename.get(n, n), vr, c, t) for n, vr, c, t in _variables(version) if n not in remove]
    if version == 2:
        rows, outputs = [], []
        for i, (n, vr, causality, kind) in enumerate(variables, start=1):
            extra = ' variability="discrete" initial="exact"' if causality == "output" else ""
            rows.append(f'    <ScalarVariable name="{n}" valueReference="{vr}" causality="{causality}"{extra}>'
                        f'<{kind} start="0"/></ScalarVariable>')
            if causality == "output":
                outputs.append(f'      <Unknown index="{i}"/>')
        return (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="2.0" modelName="{name}" '
                f'guid="{guid}" generationTool="odin-cosim tests" numberOfEventIndicators="0">\n'
                f'  <CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize="true"/>\n'
                '  <ModelVariables>\n' + "\n".join(rows) + '\n  </ModelVariables>\n  <ModelStructure>\n'
                '    <Outputs>\n' + "\n".join(outputs) + '\n    </Outputs>\n  </ModelStructure>\n'
                '</fmiModelDescription>\n')
    rows = ['    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>']
    outputs = []
    for n, vr, causality, kind in variables:
        extra = ' variability="discrete" initial="exact"' if causality == "output" else ""
        rows.append(f'    <{kind} name="{n}" valueReference="{vr}" causality="{causality}"{extra} start="0"/>')
        if causality == "output":
            outputs.append(f'    <Output valueReference="{vr}"/>')
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="3.0" modelName="{name}" '
            f'instantiationToken="{guid}" generationTool="odin-cosim tests">\n'
            f'  <CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize="true"/>\n'
            '  <ModelVariables>\n' + "\n".join(rows) + '\n  </ModelVariables>\n  <ModelStructure>\n'
            + "\n".join(outputs) + '\n  </ModelStructure>\n</fmiModelDescription>\n')


def build_test_controller(folder, *, fmi_version: int = 2, gain: float = GAIN, fail_at: float = -1.0,
                          nan_at: float = -1.0, status: int = 0, rename: dict | None = None,
                          remove=(), file_name: str | None = None) -> Path:
    """Build the test controller FMU into ``folder``; returns the ``.fmu``.

    Parameters
    ----------
    fmi_version : {2, 3}
    gain : float
        The feedback gain.
    fail_at, nan_at : float
        From this time on doStep returns Error / thrust_3 is NaN (negative: never).
    status : int
        The ``solver_status`` it reports.
    rename, remove
        Variables renamed (ours to its) or left out of ``modelDescription.xml`` (the binary is the same).
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    name = "TestController"
    options = dict(gain=gain, fail_at=fail_at, nan_at=nan_at, status=status, rename=sorted((rename or {}).items()),
                   remove=sorted(remove), fmi=fmi_version)
    tag = hashlib.sha256(repr(options).encode()).hexdigest()[:8]
    work = folder / f"build-{tag}"
    (work / "binaries" / _PLATFORM[fmi_version]).mkdir(parents=True, exist_ok=True)
    stubs = work / "stubs.c"
    stubs.write_text(_stubs(fmi_version))
    library = work / "binaries" / _PLATFORM[fmi_version] / f"{name}.so"
    defines = [f"-DGAIN=({gain!r})", f"-DFAIL_AT=({fail_at!r})", f"-DNAN_AT=({nan_at!r})", f"-DSTATUS_VALUE={int(status)}"]
    if fmi_version == 3:
        defines.append("-DFMI3")
    run_compiler(["-shared", "-fPIC", "-O1", *defines, str(SOURCE), str(stubs), "-o", str(library), "-lm"],
                 what="compiling the test controller FMU")
    guid = "{" + hashlib.sha256(f"{tag}".encode()).hexdigest()[:32] + "}"
    text = _description(fmi_version, name, guid, dict(rename or {}), set(remove))
    archive = folder / (file_name or f"test-controller-{tag}.fmu")
    with zipfile.ZipFile(archive, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("modelDescription.xml", text)
        zf.write(library, f"binaries/{_PLATFORM[fmi_version]}/{name}.so")
    return archive
