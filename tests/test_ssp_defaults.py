"""The exported closed loop runs the scenario with an engine's defaults, from a start away from the path.

libcosim (``CosimExecution.from_ssp_file``, nothing else) and Ecos
(``EcosSimulation(ssp_path=...).init()`` without a parameter set) must run
the scenario's start state and current: the plant FMU's copies in the
archive carry them as start values (``resources/start_values.txt``, see
:mod:`odin_cosim.exchange.ssp`).  A short paper-3d variant starting 0.707 m off the
first waypoint, against our master's run of the same scenario.
"""

from __future__ import annotations

import io
import os
import json
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from odin_cosim.cosim.master import run_scenario
from odin_cosim.exchange import ssp
from odin_cosim.model import CURRENT_NAMES, STATE_NAMES
from odin_cosim.scenario import load_scenario
from odin_cosim.scenario.definition import StartState

OFFSET = (0.5, 0.5, 0.0)  # m from the first waypoint: 0.707 m off the path
DURATION = 4.0  # s
PATH_TOLERANCE = 0.01  # m between an engine's plant path and our master's (one step of lag)

_LIBCOSIM = """
import json, sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver

job = json.load(open(sys.argv[1]))
log_output_level(CosimLogLevel.WARNING)
execution = CosimExecution.from_ssp_file(ssp_path=job["path"])  # the defaults: nothing else set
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
current = observer.last_real_values(plant, [vr[n] for n in job["currents"]])
json.dump({"positions": positions, "current": current}, open(sys.argv[2], "w"))
"""

_ECOS = """
import json, sys
from odin_cosim.exchange.ecos import load_ecospy

load_ecospy()  # the tbb wheel's libtbb.so.12 first: Ecos from pip alone
from ecospy.EcosSimulation import EcosSimulation
from ecospy.lib import EcosLib

job = json.load(open(sys.argv[1]))
EcosLib.set_log_level("warn")
with EcosSimulation(ssp_path=job["path"], step_size=job["step"]) as sim:
    sim.init()  # the defaults: no parameter set named
    positions = []
    for _ in range(job["steps"]):
        sim.step(1)
        positions.append([sim.get_real(f"plant::{name}") for name in job["states"][0:3]])
    current = [sim.get_real(f"plant::{name}") for name in job["currents"]]
    sim.terminate()
json.dump({"positions": positions, "current": current}, open(sys.argv[2], "w"))
"""


def _scenario():
    base = load_scenario("paper-3d")
    first = base.path.waypoints[0]
    return base.replace(duration=DURATION, start=StartState(position=tuple(a + b for a, b in zip(first, OFFSET))))


def _steps() -> int:
    scenario = _scenario()
    return int(round(scenario.duration / scenario.communication_step))


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """``controller export`` of the off-path scenario (FMI 2): the folder with the SSP, the OSP file and the FMUs."""
    from odin_cosim.cli.controller import write_controller_outputs

    out = tmp_path_factory.mktemp("off_path_loop")
    write_controller_outputs(_scenario(), out, fmi_version=2, obstacle_slots=None)
    return out


@pytest.fixture(scope="module")
def master_positions():
    """Our master's plant positions at the end of each communication step."""
    result = run_scenario(_scenario())
    assert result.error is None
    return result.trajectory[list(STATE_NAMES)].to_numpy()[1:, 0:3]

CHILD_ENV = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
"""The engines' child processes import this checkout's odin_cosim (its ecos loader)."""


def _run_engine(script: str, job: dict, tmp_path) -> tuple[dict, str]:
    job_file, result = tmp_path / "job.json", tmp_path / "result.json"
    job_file.write_text(json.dumps(job))
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(script), str(job_file), str(result)],
                          capture_output=True, text=True, timeout=600, cwd=tmp_path,
                          env={**CHILD_ENV, "TMPDIR": str(tmp_path)})  # Ecos unpacks each SSP into TMPDIR and keeps it
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log
    return json.loads(result.read_text()), log


def _assert_follows_master(positions: np.ndarray, master: np.ndarray) -> None:
    start = np.asarray(_scenario().start_state[0:3])
    # at t = 0.01 s the plant is still at the start, not at the first waypoint (0.707 m away)
    assert np.linalg.norm(positions[0] - start) < 0.01
    n = min(len(positions), len(master))
    assert n >= _steps() - 1
    gap = np.linalg.norm(positions[:n] - master[:n], axis=1)
    assert gap.max() <= PATH_TOLERANCE, f"largest gap {gap.max():.4f} m at step {int(gap.argmax())}"


def test_the_plant_copy_carries_the_scenario_as_start_values(exported, tmp_path):
    scenario = _scenario()
    with zipfile.ZipFile(exported / ssp.SSP_NAME) as zf:
        (tmp_path / "plant.fmu").write_bytes(zf.read("resources/ODIN.fmu"))
    md = read_model_description(str(tmp_path / "plant.fmu"))
    starts = {v.name: float(v.start) for v in md.modelVariables if v.start is not None}
    assert [starts[n] for n in STATE_NAMES] == list(scenario.start_state)
    assert [starts[n] for n in CURRENT_NAMES] == list(scenario.current)
    # the FMU itself starts there: fmpy sets nothing and reads the start state back
    directory = extract(str(tmp_path / "plant.fmu"), str(tmp_path / "unzipped"))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=directory, modelIdentifier="ODIN", instanceName="copy")
    fmu.instantiate()
    try:
        vr = {v.name: v.valueReference for v in md.modelVariables}
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        assert fmu.getReal([vr[n] for n in STATE_NAMES]) == list(scenario.start_state)
        assert fmu.getReal([vr[n] for n in CURRENT_NAMES]) == list(scenario.current)
    finally:
        fmu.freeInstance()
        fmu.freeLibrary()
    # the copy next to the OSP file is the same
    assert (exported / "ODIN.fmu").read_bytes() == (tmp_path / "plant.fmu").read_bytes()


def test_a_bad_start_values_file_fails_instantiation_with_its_line(exported, tmp_path, capfd):
    bad = ssp.with_start_values((exported / "ODIN.fmu").read_bytes(), [("x", "1.0")])
    with zipfile.ZipFile(io.BytesIO(bad)) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    members[f"resources/{ssp.START_VALUES_FILE}"] = b"x 1.0\nno_such_variable 2.0\n"
    with zipfile.ZipFile(tmp_path / "bad.fmu", "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    md = read_model_description(str(tmp_path / "bad.fmu"))
    directory = extract(str(tmp_path / "bad.fmu"), str(tmp_path / "bad"))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=directory, modelIdentifier="ODIN", instanceName="bad")
    with pytest.raises(Exception, match="(?i)instantiate"):  # fmpy's own exception for a NULL instance
        fmu.instantiate()
    fmu.freeLibrary()
    text = capfd.readouterr().out  # fmpy's default logger prints the FMU's messages
    assert "line 2: names no variable of this FMU" in text, text


def test_the_parameter_sets_hold_no_outputs(exported):
    ns = {"ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
    with zipfile.ZipFile(exported / ssp.SSP_NAME) as zf:
        plant_ssv = ET.fromstring(zf.read("resources/plant.ssv"))
    names = {p.get("name") for p in plant_ssv.iterfind("ssv:Parameters/ssv:Parameter", ns)}
    assert set(CURRENT_NAMES) <= names
    assert not names & set(STATE_NAMES)  # libcosim sets no output from a set: the FMU copy carries them


def test_libcosim_runs_the_ssp_from_the_off_path_start_with_its_defaults(exported, master_positions, tmp_path):
    pytest.importorskip("libcosimpy")
    job = {"path": str(exported / ssp.SSP_NAME), "steps": _steps(), "states": list(STATE_NAMES),
           "currents": list(CURRENT_NAMES)}
    result, log = _run_engine(_LIBCOSIM, job, tmp_path)
    assert "[error]" not in log and "[fatal]" not in log, log
    assert result["current"] == list(_scenario().current)
    _assert_follows_master(np.array(result["positions"]), master_positions)


def test_ecos_runs_the_ssp_from_the_off_path_start_with_its_defaults(exported, master_positions, tmp_path, ecospy):
    del ecospy  # the fixture only checks that Ecos loads here; the run is in a child process
    job = {"path": str(exported / ssp.SSP_NAME), "step": _scenario().communication_step, "steps": _steps(),
           "states": list(STATE_NAMES), "currents": list(CURRENT_NAMES)}
    result, log = _run_engine(_ECOS, job, tmp_path)
    assert "[error]" not in log and "[critical]" not in log, log
    assert result["current"] == list(_scenario().current)
    _assert_follows_master(np.array(result["positions"]), master_positions)


@pytest.mark.slow
def test_an_fmi3_export_writes_no_osp_file_and_runs_in_ecos_with_its_defaults(tmp_path, caplog, master_positions,
                                                                              ecospy):
    del ecospy  # the fixture only checks that Ecos loads here; the run is in a child process
    from odin_cosim.cli.controller import write_controller_outputs

    (tmp_path / ssp.OSP_NAME).write_text("<OspSystemStructure/>")  # left from an FMI 2 export into the folder
    paths = write_controller_outputs(_scenario(), tmp_path, fmi_version=3, obstacle_slots=None)
    assert not (tmp_path / ssp.OSP_NAME).exists()
    assert all(p.name != ssp.OSP_NAME for p in paths)
    assert "libcosim loads FMI 2.0 FMUs only" in caplog.text
    md = read_model_description(str(tmp_path / "ODIN.fmu"))
    assert md.fmiVersion.startswith("3")
    starts = {v.name: float(v.start) for v in md.modelVariables if v.start is not None}
    assert [starts[n] for n in STATE_NAMES] == list(_scenario().start_state)
    # the FMI 3 archive runs in Ecos with its defaults, from the off-path start
    job = {"path": str(tmp_path / ssp.SSP_NAME), "step": _scenario().communication_step, "steps": _steps(),
           "states": list(STATE_NAMES), "currents": list(CURRENT_NAMES)}
    (tmp_path / "ecos").mkdir()
    result, log = _run_engine(_ECOS, job, tmp_path / "ecos")
    assert "[error]" not in log and "[critical]" not in log, log
    assert result["current"] == list(_scenario().current)
    _assert_follows_master(np.array(result["positions"]), master_positions)
