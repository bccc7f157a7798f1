"""The ODIN FMU in the importers users have: CasADi's DaeBuilder, libcosim (libcosimpy), Ecos (ecospy).

Each importer must give what fmpy gives, and log nothing at error level.
libcosim and Ecos run in a child process: their C++ loggers write to the
process's stdout/stderr (not through Python), so the child's output is the
log that is checked, and a crash in them cannot take the test run down.
"""

from __future__ import annotations

import ctypes
import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Model, FMU2Slave

from odin_cosim.model.dynamics import CURRENT_NAMES, STATE_NAMES, THRUSTER_NAMES

N_STEPS = 300
STEP = 0.01


def _thrust_sequence(seed: int = 7) -> np.ndarray:
    """Thrusts for every communication step: a slow random walk, some beyond the 30 N hydro limit."""
    rng = np.random.default_rng(seed)
    walk = np.cumsum(rng.normal(0.0, 2.0, size=(N_STEPS, len(THRUSTER_NAMES))), axis=0)
    return np.clip(walk, -40.0, 40.0)


THRUSTS = _thrust_sequence()


@pytest.fixture(scope="module")
def unzipped(fmu_path, tmp_path_factory):
    directory = extract(str(fmu_path), str(tmp_path_factory.mktemp("odin_unzipped")))
    yield directory, read_model_description(str(fmu_path))
    shutil.rmtree(directory, ignore_errors=True)


def fmpy_cosimulation(unzipped, thrusts: np.ndarray) -> np.ndarray:
    """States after each communication step, stepped by fmpy's FMU2Slave (rows: steps 1..N)."""
    directory, md = unzipped
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(directory), modelIdentifier="ODIN", instanceName="fmpy")
    fmu.instantiate()
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        out = np.empty((len(thrusts), len(STATE_NAMES)))
        thrust_vr = [vr[n] for n in THRUSTER_NAMES]
        state_vr = [vr[n] for n in STATE_NAMES]
        for k, u in enumerate(thrusts):
            fmu.setReal(thrust_vr, list(u))
            fmu.doStep(currentCommunicationPoint=k * STEP, communicationStepSize=STEP)
            out[k] = fmu.getReal(state_vr)
        fmu.terminate()
    finally:
        fmu.freeInstance()
        fmu.freeLibrary()
    return out


def _error_lines(log: str, pattern: str) -> list[str]:
    return [line for line in log.splitlines() if re.search(pattern, line, flags=re.IGNORECASE)]


# ------------------------------------------------------------------------------------------
# CasADi DaeBuilder (Model Exchange, in process; its FMU logger prints to stdout)
# ------------------------------------------------------------------------------------------


def test_casadi_daebuilder_derivatives_equal_fmpy(fmu_path, unzipped, capfd, tmp_path):
    casadi = pytest.importorskip("casadi")
    directory, md = unzipped
    # CasADi gets its own copy: two importers sharing one loaded ODIN.so crash when the first unloads it
    dae = casadi.DaeBuilder("odin", str(extract(str(fmu_path), str(tmp_path / "casadi"))))
    assert dae.x() == list(STATE_NAMES)
    assert dae.u() == [*THRUSTER_NAMES, *CURRENT_NAMES]
    f = dae.create("f", ["x", "u"], ["ode"])
    jac = dae.create("J", ["x", "u"], ["jac_ode_x", "jac_ode_u"])

    vr = {v.name: v.valueReference for v in md.modelVariables}
    me = FMU2Model(guid=md.guid, unzipDirectory=str(directory), modelIdentifier="ODIN", instanceName="fmpy_me")
    me.instantiate()
    rng = np.random.default_rng(11)
    try:
        me.setupExperiment(startTime=0.0)
        me.enterInitializationMode()
        me.exitInitializationMode()
        me.enterContinuousTimeMode()
        input_vr = [vr[n] for n in (*THRUSTER_NAMES, *CURRENT_NAMES)]
        der_vr = [vr[f"der({n})"] for n in STATE_NAMES]
        for _ in range(25):
            x = np.r_[rng.uniform(-20, 20, 3), rng.uniform(-1.2, 1.2, 3), rng.uniform(-1.5, 1.5, 6)]
            u = np.r_[rng.uniform(-40, 40, 8), rng.uniform(-0.5, 0.5, 3)]
            expected = np.array(f(x, u)).ravel()
            me.setContinuousStates((ctypes.c_double * 12)(*x), 12)
            me.setReal(input_vr, list(u))
            dx = (ctypes.c_double * 12)()
            me.getDerivatives(dx, 12)
            np.testing.assert_array_equal(expected, np.array(dx))
            a_dae, b_dae = (np.array(m) for m in jac(x, u))
            a = np.column_stack([me.getDirectionalDerivative(der_vr, [vr[n]], [1.0]) for n in STATE_NAMES])
            b = np.column_stack([me.getDirectionalDerivative(der_vr, [r], [1.0]) for r in input_vr])
            np.testing.assert_allclose(a_dae, a, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(b_dae, b, rtol=1e-12, atol=1e-12)
    finally:
        me.terminate()
        me.freeInstance()
        me.freeLibrary()
    out = capfd.readouterr()
    log = out.out + out.err
    assert not _error_lines(log, r"logStatusError|\berror\b"), log


# ------------------------------------------------------------------------------------------
# libcosim and Ecos (Co-Simulation, in a child process)
# ------------------------------------------------------------------------------------------

_LIBCOSIM = """
import json, sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimManipulator import CosimManipulator
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave

job = json.load(open(sys.argv[1]))
log_output_level(CosimLogLevel.INFO)
execution = CosimExecution.from_step_size(step_size=int(round(job["step"] * 1e9)))  # nanoseconds
slave = execution.add_local_slave(CosimLocalSlave(fmu_path=job["fmu"], instance_name="odin"))
observer = CosimObserver.create_last_value()
execution.add_observer(observer)
override = CosimManipulator.create_override()
execution.add_manipulator(override)
vr = {v.name.decode(): v.reference for v in execution.slave_variables(slave)}
thrust_vr = [vr[n] for n in job["thrusters"]]
state_vr = [vr[n] for n in job["states"]]
states = []
for u in job["thrusts"]:
    override.slave_real_values(slave, thrust_vr, u)
    assert execution.step(1)
    states.append(observer.last_real_values(slave, state_vr))
json.dump({"states": states}, open(sys.argv[2], "w"))
"""

CHILD_ENV = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
"""The environment of the engines' child Pythons: they import this checkout's odin_cosim."""

_ECOS = """
import json, sys
from odin_cosim.exchange.ecos import load_ecospy

load_ecospy()  # the tbb wheel's libtbb.so.12 first: Ecos from pip alone
from ecospy.EcosSimulation import EcosSimulation
from ecospy.EcosSimulationStructure import EcosSimulationStructure
from ecospy.lib import EcosLib

job = json.load(open(sys.argv[1]))
EcosLib.set_log_level("info")
with EcosSimulationStructure() as structure:
    structure.add_model("odin", job["fmu"])
    with EcosSimulation(structure=structure, step_size=job["step"]) as sim:
        sim.init()
        states = []
        for u in job["thrusts"]:
            for name, value in zip(job["thrusters"], u):
                sim.set_real(f"odin::{name}", value)
            sim.step(1)
            states.append([sim.get_real(f"odin::{name}") for name in job["states"]])
        sim.terminate()
json.dump({"states": states}, open(sys.argv[2], "w"))
"""


def run_importer(script: str, fmu_path, tmp_path) -> tuple[np.ndarray, str]:
    """Run ``script`` in a child Python on the FMU with :data:`THRUSTS`; return (states, its whole output)."""
    job = tmp_path / "job.json"
    result = tmp_path / "result.json"
    job.write_text(json.dumps({"fmu": str(fmu_path), "step": STEP, "thrusts": THRUSTS.tolist(),
                               "thrusters": list(THRUSTER_NAMES), "states": list(STATE_NAMES)}))
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(script), str(job), str(result)],
                          capture_output=True, text=True, timeout=300, cwd=tmp_path, env=CHILD_ENV)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log
    return np.array(json.loads(result.read_text())["states"]), log


def test_libcosim_runs_the_fmu_like_fmpy_and_fmi_library_parses_it_clean(fmu_path, unzipped, tmp_path):
    pytest.importorskip("libcosimpy")
    states, log = run_importer(_LIBCOSIM, fmu_path, tmp_path)
    # libcosim (FMI Library inside) logs "[error]" / "[fatal]" in brackets
    assert not _error_lines(log, r"\[(error|fatal)\]"), log
    assert "Start attribute is required" not in log
    reference = fmpy_cosimulation(unzipped, THRUSTS)
    assert states.shape == reference.shape == (N_STEPS, 12)
    # libcosim counts time in nanoseconds, so its step sizes differ from 0.01 in the last bits
    np.testing.assert_allclose(states, reference, rtol=1e-10, atol=1e-12)
    assert np.ptp(reference[:, 0]) > 0.1  # the vehicle did move


def test_ecos_runs_the_fmu_like_fmpy(fmu_path, unzipped, tmp_path, ecospy):
    del ecospy  # the fixture only checks that Ecos loads here; the run is in a child process
    states, log = run_importer(_ECOS, fmu_path, tmp_path)
    assert not _error_lines(log, r"\[(error|critical)\]"), log
    reference = fmpy_cosimulation(unzipped, THRUSTS)
    assert states.shape == reference.shape == (N_STEPS, 12)
    np.testing.assert_allclose(states, reference, rtol=1e-10, atol=1e-12)
    assert np.ptp(reference[:, 0]) > 0.1
