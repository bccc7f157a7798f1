"""The controller FMU (``odin-cosim controller export``): valid, free of Python, and the Python controller's twin.

One export of paper-3d per FMI version is shared by the module (the compiled
library is cached, so only the first run of the module compiles).  The
commands are compared update by update: the Python master runs paper-3d with
our controller (the fast solver) and every update's time, state and decision
is kept; the FMU, driven through fmpy, gets the same states at the same times.
"""

from __future__ import annotations

import ctypes
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from odin_cosim.errors import FMUError, ScenarioError
from odin_cosim.fmu.build import validate_fmu_file
from odin_cosim.exchange.controller_bench import compare_updates, record_python_updates, replay_in_fmu
from odin_cosim.exchange.controller_export import export_controller
from odin_cosim.model.dynamics import STATE_NAMES, THRUSTER_NAMES
from odin_cosim.scenario import load_scenario
from tests.fmu_helpers import OK, RawInstance, zip_fmu

THRUST_TOLERANCE_N = 1e-9


@pytest.fixture(scope="module")
def scenario():
    return load_scenario("paper-3d")


@pytest.fixture(scope="module")
def fmu2(scenario, tmp_path_factory):
    return export_controller(scenario, tmp_path_factory.mktemp("nmpc2"), fmi_version=2)


@pytest.fixture(scope="module")
def fmu3(scenario, tmp_path_factory):
    return export_controller(scenario, tmp_path_factory.mktemp("nmpc3"), fmi_version=3)


@pytest.fixture(scope="module")
def python_updates(scenario):
    updates, result = record_python_updates(scenario)
    assert result.error is None
    assert len(updates) == result.metrics["control_updates"] > 100  # every update, none made past the recorder
    return updates


def _unpacked(fmu: Path, into: Path) -> Path:
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(into)
    return into


def _library(fmu: Path, tmp_path: Path) -> Path:
    root = _unpacked(fmu, tmp_path / "unpacked")
    return next((root / "binaries").glob("*/ODIN_NMPC.so"))


# --------------------------------------------------------------------------- validity


@pytest.mark.parametrize("which", ["fmu2", "fmu3"])
def test_fmpy_finds_nothing_to_object_to(which, request):
    assert validate_fmu_file(request.getfixturevalue(which)) == []


def test_the_library_needs_no_python(fmu2, tmp_path):
    library = _library(fmu2, tmp_path)
    dynamic = subprocess.run(["readelf", "-d", str(library)], capture_output=True, text=True, check=True).stdout
    needed = [line.split("[")[1].rstrip("]") for line in dynamic.splitlines() if "(NEEDED)" in line]
    assert not [n for n in needed if "python" in n.lower()]
    assert not [n for n in needed if "casadi" in n.lower()]
    # no HPIPM: the FMU loads its solver library at instantiation, after the BLASFEO for the CPU (solver_loader.h)
    assert set(needed) <= {"libdl.so.2", "libpthread.so.0", "libm.so.6", "libc.so.6"}
    symbols = subprocess.run(["nm", "-D", str(library)], capture_output=True, text=True, check=True).stdout
    assert not [s for s in symbols.split() if s.startswith("Py")]
    exported = [line.split()[-1] for line in symbols.splitlines() if " T " in line]
    assert exported and all(name.startswith("fmi2") for name in exported)
    solver = library.with_name("libodin_nmpc_solver.so")
    dynamic = subprocess.run(["readelf", "-d", str(solver)], capture_output=True, text=True, check=True).stdout
    needed = [line.split("[")[1].rstrip("]") for line in dynamic.splitlines() if "(NEEDED)" in line]
    assert "libhpipm.so" in needed and set(needed) <= {"libhpipm.so", "libm.so.6", "libc.so.6"}
    assert "$ORIGIN" in next(line for line in dynamic.splitlines() if "RUNPATH" in line)
    symbols = subprocess.run(["nm", "-D", "--defined-only", str(solver)], capture_output=True, text=True, check=True)
    exported = [line.split()[-1] for line in symbols.stdout.splitlines() if " T " in line]
    assert "odin_sqp_solve" in exported and all(name.startswith("odin_sqp_") for name in exported)


_STANDALONE = """
import json, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
md = read_model_description(sys.argv[1])
fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(sys.argv[1]), modelIdentifier="ODIN_NMPC", instanceName="c")
fmu.instantiate(loggingOn=True)
fmu.setupExperiment(startTime=0.0)
fmu.enterInitializationMode()
fmu.exitInitializationMode()
vr = {v.name: v.valueReference for v in md.modelVariables}
fmu.setReal([vr[n] for n in json.loads(sys.argv[2])], json.loads(sys.argv[3]))
thrusts = []
for k in range(30):
    fmu.doStep(currentCommunicationPoint=0.1 * k, communicationStepSize=0.1)
    thrusts.append(fmu.getReal([vr[f"thrust_{i}"] for i in range(1, 9)]))
maps = open("/proc/self/maps").read()
print("RESULT " + json.dumps({"haswell_mapped": "libblasfeo-haswell.so" in maps, "casadi": "casadi" in sys.modules,
                              "thrusts": thrusts}))
"""


def test_the_fmu_runs_on_the_blasfeo_for_the_cpu_in_a_process_of_its_own(fmu2, scenario, tmp_path):
    """Issue 29: in a process with no CasADi, the FMU loads the Haswell BLASFEO it ships where the CPU has AVX2 and
    FMA (and says so in its log), CasADi's generic one with ODIN_COSIM_BLASFEO=generic; the commands agree."""
    import json
    import os
    import sys
    from odin_cosim.control import blasfeo

    with zipfile.ZipFile(fmu2) as zf:
        shipped = any(name.endswith("/libblasfeo-haswell.so") for name in zf.namelist())
    state = json.dumps([float(v) for v in scenario.start_state])
    runs = {}
    for choice in ("auto", "generic"):
        env = {**os.environ, blasfeo.BLASFEO_ENV: choice}
        done = subprocess.run([sys.executable, "-c", _STANDALONE, str(fmu2), json.dumps(list(STATE_NAMES)), state],
                              env=env, capture_output=True, text=True, timeout=300, cwd=tmp_path)
        assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
        line = next(line for line in done.stdout.splitlines() if line.startswith("RESULT "))
        runs[choice] = (json.loads(line[len("RESULT "):]), done.stdout)
    auto, auto_log = runs["auto"]
    generic, generic_log = runs["generic"]
    assert not auto["casadi"] and not generic["casadi"]
    assert "BLASFEO generic: ODIN_COSIM_BLASFEO=generic" in generic_log and not generic["haswell_mapped"]
    cpu = all(flag in blasfeo.cpu_flags() for flag in blasfeo.BLASFEO_CPU_FLAGS)
    if shipped and cpu:
        assert "BLASFEO haswell: the CPU has avx2 and fma" in auto_log and auto["haswell_mapped"]
    else:
        assert "BLASFEO generic: " in auto_log and not auto["haswell_mapped"]
    # the two builds round differently: the commands agree to rounding
    assert np.max(np.abs(np.array(auto["thrusts"]) - np.array(generic["thrusts"]))) <= THRUST_TOLERANCE_N


def test_the_sources_build_into_one_library_that_gives_the_same_commands(fmu2, scenario, tmp_path):
    """What an importer compiles from sources/ (buildDescription.xml's files and options, one library, linked
    against the shipped HPIPM) has the solver linked in and gives the binary's commands."""
    import xml.etree.ElementTree as ET
    from odin_cosim.compiler import run_compiler

    root = _unpacked(fmu2, tmp_path / "rebuilt")
    binaries = next((root / "binaries").iterdir())
    for name in ("ODIN_NMPC.so", "libodin_nmpc_solver.so", "libblasfeo-haswell.so"):
        (binaries / name).unlink(missing_ok=True)
    files = ET.parse(root / "sources" / "buildDescription.xml").getroot().find("BuildConfiguration/SourceFileSet")
    options = files.get("compilerOptions").split()
    sources = [str(root / "sources" / f.get("name")) for f in files.findall("SourceFile")]
    run_compiler([*options, "-fPIC", "-shared", "-I", str(root / "sources"), "-o", str(binaries / "ODIN_NMPC.so"),
                  *sources, "-L", str(binaries), "-lhpipm", "-Wl,-rpath,$ORIGIN", "-lm"], what="building from sources")
    rebuilt = zip_fmu(root, tmp_path / "rebuilt.fmu")
    x = scenario.start_state
    assert np.max(np.abs(_first_command(rebuilt, x) - _first_command(fmu2, x))) <= THRUST_TOLERANCE_N


def test_the_library_loads_in_a_clean_environment(fmu2, tmp_path):
    """A C program that dlopen()s the FMU's library with no environment at all: no LD_LIBRARY_PATH, no Python."""
    from odin_cosim.compiler import run_compiler

    library = _library(fmu2, tmp_path)
    source = tmp_path / "load.c"
    source.write_text(
        '#include <dlfcn.h>\n#include <stdio.h>\n'
        'int main(int argc, char **argv) {\n'
        '  void *h = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);\n'
        '  const char *(*version)(void);\n'
        '  if (!h) { printf("%s\\n", dlerror()); return 1; }\n'
        '  version = (const char *(*)(void)) dlsym(h, "fmi2GetVersion");\n'
        '  printf("%s\\n", version ? version() : "no fmi2GetVersion");\n'
        '  return version ? 0 : 1;\n}\n')
    run_compiler([str(source), "-o", str(tmp_path / "load"), "-ldl"], what="compiling the loader")
    done = subprocess.run([str(tmp_path / "load"), str(library)], env={}, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    assert done.stdout.strip() == "2.0"


def test_the_fmu_holds_its_sources_resources_and_licenses(fmu3, tmp_path):
    root = _unpacked(fmu3, tmp_path / "u")
    sources = {p.name for p in (root / "sources").iterdir()}
    assert {"buildDescription.xml", "odin_sqp.c", "odin_nmpc_casadi.c", "odin_nmpc_tables.h", "controller.c",
            "fmi3.c", "reference.c", "hpipm_d_ocp_qp_ipm.h", "fmi3Functions.h"} <= sources
    from odin_cosim.control._hpipm_driver import driver_source

    assert (root / "sources" / "odin_sqp.c").read_text() == driver_source()
    assert (root / "resources" / "obstacles.csv").read_text().splitlines() == [
        "x,y,z,radius", "1.5,1.5,1.5,0.3", "4.0,4.5,5.0,0.5", "6.0,4.0,6.3,0.5"]
    licenses = {p.name for p in (root / "documentation" / "licenses").iterdir()}
    assert {"license.txt", "HPIPM-LICENSE.txt", "BLASFEO-LICENSE.txt", "odin-cosim-LICENSE.txt"} <= licenses
    assert "BSD" in (root / "modelDescription.xml").read_text().split('license="')[1].split('"')[0]


# --------------------------------------------------------------------------- the commands


def test_fmi2_and_fmi3_give_bit_identical_commands(fmu2, fmu3, python_updates, scenario):
    updates = python_updates[:150]
    two = replay_in_fmu(fmu2, updates, current=scenario.current)
    three = replay_in_fmu(fmu3, updates, current=scenario.current)
    assert np.array_equal(np.array([u.thrust for u in two]), np.array([u.thrust for u in three]))
    assert [u.status for u in two] == [u.status for u in three]
    assert [u.failure for u in two] == [u.failure for u in three]


def test_commands_equal_the_python_controllers(fmu2, python_updates, scenario):
    fmu = replay_in_fmu(fmu2, python_updates, current=scenario.current)
    cmp = compare_updates(python_updates, fmu)
    assert cmp.rescues == []  # no IPOPT rescue on paper-3d: every update is compared
    assert cmp.compared == len(python_updates)
    assert cmp.status_mismatches == []
    assert cmp.max_thrust_difference <= THRUST_TOLERANCE_N


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["fast", "rti"])
def test_commands_equal_the_python_controllers_on_a_random_field(tmp_path, solver):
    from odin_cosim.scenario.definition import scenario_from_dict
    from odin_cosim.verify.campaign.fields import random_field

    field = scenario_from_dict(random_field(7, 0, name="field-00"))  # hydro, 6 obstacles, a current
    field = field.replace(controller=field.controller.replace(solver=solver))
    assert len(field.obstacles) >= 5
    updates, result = record_python_updates(field)
    assert result.error is None and len(updates) == result.metrics["control_updates"]
    fmu = export_controller(field, tmp_path)
    cmp = compare_updates(updates, replay_in_fmu(fmu, updates, current=field.current))
    assert cmp.rescues == [] and cmp.compared == len(updates)
    assert cmp.status_mismatches == []
    assert cmp.max_thrust_difference <= THRUST_TOLERANCE_N


# --------------------------------------------------------------------------- transfer semantics


def _initialized(fmu: Path) -> RawInstance:
    inst = RawInstance(fmu, "CS")
    dll, c = inst.dll, inst.c
    assert dll.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) == OK, inst.log
    assert dll.fmi2EnterInitializationMode(c) == OK, inst.log
    assert dll.fmi2ExitInitializationMode(c) == OK, inst.log
    return inst


def _status(inst: RawInstance) -> int:
    vr = (ctypes.c_uint * 1)(inst.vr["solver_status"])
    out = (ctypes.c_int * 1)()
    assert inst.dll.fmi2GetInteger(inst.c, vr, 1, out) == OK, inst.log
    return out[0]


def test_a_command_is_computed_at_each_multiple_of_the_sample_time_and_held_between(fmu2, scenario):
    with _initialized(fmu2) as inst:
        assert _status(inst) == -1  # no update yet: the hover thrust
        x = scenario.start_state
        commands = []
        for k in range(20):  # 0.01 s steps: an update at k = 0 and k = 10
            x = x + np.r_[0.001, 0.0, 0.0, np.zeros(9)]
            assert inst.set(STATE_NAMES, x) == OK, inst.log
            assert inst.dll.fmi2DoStep(inst.c, k * 0.01, 0.01, 1) == OK, inst.log
            commands.append(inst.get(THRUSTER_NAMES))
        assert _status(inst) == 0
        assert all(np.array_equal(commands[0], c) for c in commands[1:10])
        assert all(np.array_equal(commands[10], c) for c in commands[11:20])
        assert not np.array_equal(commands[0], commands[10])


def test_a_step_that_passes_an_update_time_is_refused(fmu2):
    with _initialized(fmu2) as inst:
        assert inst.dll.fmi2DoStep(inst.c, 0.0, 0.05, 1) == OK, inst.log
        assert inst.dll.fmi2DoStep(inst.c, 0.05, 0.1, 1) != OK
        assert "passes the control update at t = 0.10000000000000001" in inst.log[-1]


# --------------------------------------------------------------------------- resources and parameters


def _with_resource(fmu: Path, tmp_path: Path, name: str, text: str) -> Path:
    root = _unpacked(fmu, tmp_path / "edited")
    (root / "resources" / name).write_text(text)
    return zip_fmu(root, tmp_path / "edited.fmu")


def _first_command(fmu: Path, x: np.ndarray) -> np.ndarray:
    with _initialized(fmu) as inst:
        assert inst.set(STATE_NAMES, x) == OK, inst.log
        assert inst.dll.fmi2DoStep(inst.c, 0.0, 0.1, 1) == OK, inst.log
        return inst.get(THRUSTER_NAMES)


def test_editing_the_obstacles_changes_the_command_where_it_should(fmu2, scenario, tmp_path):
    start = scenario.start_state
    header_and_three = "x,y,z,radius\n1.5,1.5,1.5,0.3\n4.0,4.5,5.0,0.5\n6.0,4.0,6.3,0.5\n"
    ahead = _with_resource(fmu2, tmp_path / "ahead", "obstacles.csv", header_and_three + "0.5,0.4,0.6,0.2\n")
    far = _with_resource(fmu2, tmp_path / "far", "obstacles.csv", header_and_three + "-20.0,-20.0,-20.0,0.5\n")
    as_exported = _first_command(fmu2, start)
    # an obstacle 0.8 m ahead on the path: the reference detours, the OCP and the APF avoid it
    assert np.max(np.abs(_first_command(ahead, start) - as_exported)) > 0.1
    # one 35 m away, beyond the horizon's reach and the sensor range: the same command, but for the
    # interior point's barrier on its rows in the first (warm-up) solve, which gets every row
    assert np.max(np.abs(_first_command(far, start) - as_exported)) <= THRUST_TOLERANCE_N


@pytest.mark.parametrize(("text", "message"), [
    ("x,y,z,radius\n1,2,3,0.5\n4,5,6,-0.5\n",
     "resources/obstacles.csv, line 3, column 4 (radius): -0.5 must be > 0"),
    ("x,y,z,radius\n1,2,oops,0.5\n", "resources/obstacles.csv, line 2, column 3 (z): \"oops\" is not a number"),
    ("x,y,z\n1,2,3\n", "resources/obstacles.csv, line 1: the header has 3 columns, expected the 4 of \"x,y,z,radius\""),
    ("x,y,z,radius\n1,2,3\n", "resources/obstacles.csv, line 2: 3 fields, expected 4 (x,y,z,radius)"),
])
def test_a_malformed_obstacle_file_is_an_error_naming_file_line_and_column(fmu2, tmp_path, text, message):
    bad = _with_resource(fmu2, tmp_path, "obstacles.csv", text)
    with pytest.raises(FMUError, match="fmi2Instantiate failed") as info:
        RawInstance(bad, "CS")
    assert message in str(info.value)


def test_a_malformed_path_file_is_an_error_naming_the_line(fmu2, tmp_path):
    bad = _with_resource(fmu2, tmp_path, "path.csv", "x,y,z\n0,0,0\n1,1,1\n1,1,1\n")
    with pytest.raises(FMUError) as info:
        RawInstance(bad, "CS")
    assert "resources/path.csv, line 4: the waypoint equals the one before it (line 3)" in str(info.value)


@pytest.mark.parametrize("which", ["fmu2", "fmu3"])
def test_a_compiled_parameter_keeps_its_value_and_says_to_re_export(which, request):
    with RawInstance(request.getfixturevalue(which), "CS") as inst:
        assert inst.set(["d_safe"], [0.2]) == OK  # its own value is accepted
        assert inst.set(["d_safe"], [0.3]) != OK
        assert 'variable "d_safe" (vr=30) = 0.29999999999999999 differs from 0.20000000000000001' in inst.log[-1]
        assert "re-export the controller" in inst.log[-1]
        enter = inst.dll.fmi3EnterInitializationMode if inst.fmi_version == 3 else inst.dll.fmi2EnterInitializationMode
        assert (enter(inst.c, 0, 0.0, 0.0, 0, 0.0) if inst.fmi_version == 3 else enter(inst.c)) == OK
        assert inst.get(["d_safe"])[0] == 0.2


def test_a_tunable_parameter_takes_effect(fmu2, scenario):
    x = scenario.start_state
    with _initialized(fmu2) as inst:
        assert inst.set(STATE_NAMES, x) == OK
        assert inst.dll.fmi2DoStep(inst.c, 0.0, 0.1, 1) == OK
        slow = inst.get(THRUSTER_NAMES)
    inst = RawInstance(fmu2, "CS")
    try:
        assert inst.set(["speed"], [1.1]) == OK, inst.log
        assert inst.dll.fmi2SetupExperiment(inst.c, 0, 0.0, 0.0, 0, 0.0) == OK
        assert inst.dll.fmi2EnterInitializationMode(inst.c) == OK
        assert inst.dll.fmi2ExitInitializationMode(inst.c) == OK, inst.log
        assert inst.set(STATE_NAMES, x) == OK
        assert inst.dll.fmi2DoStep(inst.c, 0.0, 0.1, 1) == OK
        fast = inst.get(THRUSTER_NAMES)
    finally:
        inst.close()
    assert not np.allclose(slow, fast)


# --------------------------------------------------------------------------- what cannot be exported


@pytest.mark.parametrize(("changes", "key"), [
    ({"mode": "paper"}, "controller.mode"),
    ({"solver": "ipopt"}, "controller.solver"),
])
def test_what_the_fmu_cannot_be_is_refused_naming_the_key(scenario, tmp_path, changes, key):
    from odin_cosim.scenario.definition import with_mode

    sc = with_mode(scenario, "paper") if "mode" in changes else scenario.replace(
        controller=scenario.controller.replace(**changes))
    with pytest.raises(ScenarioError) as info:
        export_controller(sc, tmp_path)
    assert info.value.field == key
    assert not list(tmp_path.iterdir())


def test_the_cli_refuses_bad_input_with_exit_2(tmp_path, capsys):
    from odin_cosim.cli import main

    scenario = tmp_path / "paper.toml"
    scenario.write_text('name = "p"\nduration = 5.0\n[path]\nwaypoints = [[0, 0, 0], [1, 1, 1]]\n'
                        '[controller]\nmode = "paper"\n')
    assert main(["controller", "export", str(scenario), "--out", str(tmp_path / "out")]) == 2
    assert "controller.mode" in capsys.readouterr().err
    a_file = tmp_path / "file"
    a_file.write_text("")
    assert main(["controller", "export", "paper-3d", "--out", str(a_file)]) == 2
    assert "is a file, not a folder" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_the_cli_writes_the_fmu_and_the_closed_loop_and_says_so(tmp_path, capsys):
    from odin_cosim.cli import main

    assert main(["controller", "export", "paper-3d", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    written = ["ODIN_NMPC.fmu", "closed_loop.ssp", "OspSystemStructure.xml", "ODIN.fmu"]
    for name in written:
        assert f"wrote {tmp_path / name}" in out
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(written)


def test_the_interface_table_of_the_docs_lists_every_variable_in_order():
    from odin_cosim.exchange._controller_design import VARIABLES

    text = (Path(__file__).resolve().parents[1] / "docs" / "controller-fmu.md").read_text()
    rows = [line.split("|")[1].strip().strip("`") for line in text.splitlines() if line.startswith("| `")]
    table = [r for r in rows if r in {v.name for v in VARIABLES}]
    assert table == [v.name for v in VARIABLES]


# --------------------------------------------------------------------------- the real-time iteration


def test_the_real_time_iteration_fmu_gives_the_python_controllers_commands(scenario, tmp_path):
    """solver = "rti": the FMU prepares after each command and feeds back at the next update, as Python does."""
    rti = scenario.replace(duration=20.0, controller=scenario.controller.replace(solver="rti"))
    updates, result = record_python_updates(rti)
    assert result.error is None
    fmu = replay_in_fmu(export_controller(rti, tmp_path), updates, current=rti.current)
    cmp = compare_updates(updates, fmu)
    assert cmp.rescues == [] and cmp.compared == len(updates)
    assert cmp.status_mismatches == []
    assert cmp.max_thrust_difference <= THRUST_TOLERANCE_N
    # the first update solves in full (converged), the feedbacks take one step each (the iteration limit's status)
    assert fmu[0].status == 0
    assert sum(u.status == 1 for u in fmu) >= len(fmu) - 5
