"""The closed loop as SSP 1.0 and OSP system structure, run in libcosim and in Ecos.

``odin-cosim controller export`` writes ``closed_loop.ssp`` (the ODIN plant and
our controller FMU) and ``OspSystemStructure.xml``.  Each engine runs the
scenario's whole duration in a child process (their C++ loggers write to the
process's own streams); the plant's path there stays within 0.05 m of our
master's run of the same scenario.  The SSP loop lags our master by one
communication step (see :mod:`odin_cosim.exchange.ssp`), which is what keeps it
from matching to rounding.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path
import zipfile
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from odin_cosim.cosim.master import run_scenario
from odin_cosim.exchange import ssp
from odin_cosim.model import STATE_NAMES, THRUSTER_NAMES
from odin_cosim.scenario import load_scenario

SCENARIO = "paper-3d"
PATH_TOLERANCE = 0.05  # m, the bound between an engine's plant path and our master's

_LIBCOSIM = """
import json, sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver

job = json.load(open(sys.argv[1]))
log_output_level(CosimLogLevel.WARNING)
if job["kind"] == "ssp":
    execution = CosimExecution.from_ssp_file(ssp_path=job["path"])
else:
    execution = CosimExecution.from_osp_config_file(osp_path=job["path"])
observer = CosimObserver.create_last_value()
execution.add_observer(observer)
index = {s.name.decode(): s.index for s in execution.slave_infos()}
plant = index["plant"]
vr = {v.name.decode(): v.reference for v in execution.slave_variables(plant)}
state_vr = [vr[n] for n in job["states"]]
positions = []
for _ in range(job["steps"]):
    assert execution.step(1)
    positions.append(observer.last_real_values(plant, state_vr)[0:3])
json.dump({"positions": positions}, open(sys.argv[2], "w"))
"""

CHILD_ENV = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
"""The environment of the engines' child Pythons: they import this checkout's odin_cosim."""

_ECOS = """
import json, sys
from odin_cosim.exchange.ecos import load_ecospy

load_ecospy()  # the tbb wheel's libtbb.so.12 first: Ecos from pip alone
from ecospy.EcosSimulation import EcosSimulation
from ecospy.lib import EcosLib

job = json.load(open(sys.argv[1]))
EcosLib.set_log_level("warn")
with EcosSimulation(ssp_path=job["path"], step_size=job["step"]) as sim:
    sim.init(parameter_set=job["parameter_set"])
    positions = []
    for _ in range(job["steps"]):
        sim.step(1)
        positions.append([sim.get_real(f"plant::{name}") for name in job["states"][0:3]])
    sim.terminate()
json.dump({"positions": positions}, open(sys.argv[2], "w"))
"""


@pytest.fixture(scope="module")
def closed_loop(tmp_path_factory):
    """``controller export`` of paper-3d (FMI 2): the folder with the SSP, the OSP file and the FMUs."""
    from odin_cosim.cli import main

    out = tmp_path_factory.mktemp("closed_loop")
    assert main(["controller", "export", SCENARIO, "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def master_positions():
    """Our master's plant positions at the end of each communication step (Python controller)."""
    result = run_scenario(load_scenario(SCENARIO))
    assert result.error is None
    states = result.trajectory[list(STATE_NAMES)].to_numpy()
    return states[1:, 0:3]  # the state after step k is the row k + 1


def _run_engine(script: str, job: dict, tmp_path) -> tuple[np.ndarray, str]:
    job_file, result = tmp_path / "job.json", tmp_path / "result.json"
    job_file.write_text(json.dumps(job))
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(script), str(job_file), str(result)],
                          capture_output=True, text=True, timeout=600, cwd=tmp_path,
                          env={**CHILD_ENV, "TMPDIR": str(tmp_path)})  # Ecos unpacks each SSP into TMPDIR and keeps it
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log
    return np.array(json.loads(result.read_text())["positions"]), log


def _steps() -> int:
    scenario = load_scenario(SCENARIO)
    return int(round(scenario.duration / scenario.communication_step))


def _assert_close_to_master(positions: np.ndarray, master: np.ndarray) -> float:
    n = min(len(positions), len(master))
    assert n >= _steps() - 1
    gap = np.linalg.norm(positions[:n] - master[:n], axis=1)
    assert np.ptp(positions[:, 2]) > 10.0  # the vehicle did climb the path (z 0 -> 12 m)
    assert gap.max() <= PATH_TOLERANCE, f"largest gap {gap.max():.4f} m at step {int(gap.argmax())}"
    return float(gap.max())


def test_the_ssp_archive_holds_the_system_both_fmus_and_the_parameter_sets(closed_loop):
    with zipfile.ZipFile(closed_loop / ssp.SSP_NAME) as zf:
        names = set(zf.namelist())
        assert {"SystemStructure.ssd", "resources/ODIN.fmu", "resources/ODIN_NMPC.fmu",
                "resources/plant.ssv", "resources/controller.ssv"} <= names
        ssd = ET.fromstring(zf.read("SystemStructure.ssd"))
        plant_ssv = ET.fromstring(zf.read("resources/plant.ssv"))
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
    assert ssd.get("version") == "1.0"
    connections = {(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
                   for c in ssd.iterfind("ssd:System/ssd:Connections/ssd:Connection", ns)}
    assert connections == set(ssp.closed_loop_connections())
    assert len(connections) == len(STATE_NAMES) + len(THRUSTER_NAMES)
    experiment = ssd.find("ssd:DefaultExperiment", ns)
    assert float(experiment.get("stopTime")) == load_scenario(SCENARIO).duration
    values = {p.get("name"): float(p[0].get("value")) for p in plant_ssv.iterfind("ssv:Parameters/ssv:Parameter", ns)}
    assert values["current_x"] == -0.1
    assert values["mass"] == load_scenario(SCENARIO).plant_parameters().mass


def test_libcosim_runs_the_ssp_within_5_cm_of_our_master(closed_loop, master_positions, tmp_path):
    pytest.importorskip("libcosimpy")
    job = {"kind": "ssp", "path": str(closed_loop / ssp.SSP_NAME), "steps": _steps(), "states": list(STATE_NAMES)}
    positions, log = _run_engine(_LIBCOSIM, job, tmp_path)
    assert "[error]" not in log and "[fatal]" not in log, log
    _assert_close_to_master(positions, master_positions)


def test_libcosim_runs_the_osp_system_structure_like_the_ssp(closed_loop, master_positions, tmp_path):
    pytest.importorskip("libcosimpy")
    job = {"kind": "osp", "path": str(closed_loop), "steps": _steps(), "states": list(STATE_NAMES)}
    positions, log = _run_engine(_LIBCOSIM, job, tmp_path)
    assert "[error]" not in log and "[fatal]" not in log, log
    _assert_close_to_master(positions, master_positions)


def test_ecos_runs_the_ssp_within_5_cm_of_our_master(closed_loop, master_positions, tmp_path, ecospy):
    del ecospy  # the fixture only checks that Ecos loads here; the run is in a child process
    job = {"path": str(closed_loop / ssp.SSP_NAME), "step": load_scenario(SCENARIO).communication_step,
           "parameter_set": ssp.PARAMETER_SET,
           "steps": _steps(), "states": list(STATE_NAMES)}
    positions, log = _run_engine(_ECOS, job, tmp_path)
    assert "[error]" not in log and "[critical]" not in log, log
    _assert_close_to_master(positions, master_positions)


def test_a_controller_fmu_without_the_loop_s_names_is_refused(fmu_path, tmp_path):
    from odin_cosim.errors import InputError

    with pytest.raises(InputError, match="variable 'x' has causality 'output'; the closed loop needs 'input'"):
        ssp.write_closed_loop(tmp_path, load_scenario(SCENARIO), plant_fmu=fmu_path, controller_fmu=fmu_path)
    assert not (tmp_path / ssp.SSP_NAME).exists()
