"""Our controller exported as an FMU, driven by the master: the same trajectory and the same verdicts as in Python.

Issue 20, item 3: with the exported FMU (:func:`odin_cosim.exchange.controller_export.export_controller`
for paper-3d, FMI 2.0 and 3.0) as ``[controller] fmu``, paper-3d's trajectory
equals the Python controller's within 1e-4 m; item 5: a campaign over a few
fields with the FMU controller gives the same verdicts as the Python
controller.  The fields vary what the exported FMU takes as inputs or does not
see (the start, the current, the plant's mass), since its path and obstacles
are its own (``resources/``).

The export is imported inside the tests (it comes with the controller-export
work); where it is missing they are skipped.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from odin_cosim.cli import main
from odin_cosim.cosim.master import run_scenario
from odin_cosim.files import file_sha256
from odin_cosim.scenario.definition import apply_controller_overrides, load_scenario

pytestmark = pytest.mark.slow

BUOYANCY = Path(__file__).parent / "data" / "buoyancy-offset.toml"
FAULTS = Path(__file__).parent / "data" / "thruster-faults.toml"
POSITION_TOLERANCE_M = 1e-4
"""Issue 20's criterion: the FMU-driven and the Python-driven positions agree within it."""


def _export(tmp_path, fmi_version: int):
    export = pytest.importorskip("odin_cosim.exchange.controller_export")
    return export.export_controller(load_scenario("paper-3d"), tmp_path / f"fmi{fmi_version}", fmi_version=fmi_version)


@pytest.mark.parametrize("fmi_version", [2, 3])
def test_paper_3d_driven_by_the_exported_fmu_follows_the_python_controller(tmp_path, fmi_version):
    fmu = _export(tmp_path, fmi_version)
    ours = load_scenario("paper-3d")  # offset-free: the master's observer feeds ours, the FMU runs its own
    theirs = apply_controller_overrides(ours, {"fmu": str(fmu)}, "<test>")
    python = run_scenario(ours)
    driven = run_scenario(theirs)
    assert driven.error is None and python.error is None
    assert len(driven.trajectory) == len(python.trajectory)
    gap = np.abs(driven.trajectory[["x", "y", "z"]].to_numpy() - python.trajectory[["x", "y", "z"]].to_numpy())
    assert gap.max() <= POSITION_TOLERANCE_M, f"largest position difference {gap.max():.3g} m"
    assert driven.metrics["collisions"] == python.metrics["collisions"] == 0
    # judged against the same reference: the same tracking figures and verdicts
    assert driven.metrics["tracking_rmse_m"] == pytest.approx(python.metrics["tracking_rmse_m"], abs=POSITION_TOLERANCE_M)
    assert {k: v.held for k, v in driven.verdicts().items()} == {k: v.held for k, v in python.verdicts().items()}
    assert driven.metrics["goal_reached"] and python.metrics["goal_reached"]
    identity = driven.metrics["controller"]
    assert identity["kind"] == "fmu" and identity["name"] == "ODIN_NMPC" and identity["sha256"] == file_sha256(fmu)
    assert identity["fmi_version"] == f"{fmi_version}.0"
    assert identity["guid" if fmi_version == 2 else "instantiation_token"]


def test_the_exported_fmu_removes_an_unknown_buoyancy_offset_as_the_python_controller_does(tmp_path):
    """W - B = +55 N that the prediction model does not know: the FMU's own disturbance observer finds it."""
    export = pytest.importorskip("odin_cosim.exchange.controller_export")
    ours = load_scenario(BUOYANCY)
    fmu = export.export_controller(ours, tmp_path / "fmu")
    driven = run_scenario(apply_controller_overrides(ours, {"fmu": str(fmu)}, "<test>"))
    python = run_scenario(ours)
    assert driven.error is None and driven.metrics["goal_reached"], driven.metrics
    assert driven.metrics["final_error_m"] <= 0.05  # without offset-free control the offset is over 0.3 m
    gap = np.abs(driven.trajectory[["x", "y", "z"]].to_numpy() - python.trajectory[["x", "y", "z"]].to_numpy())
    # (an FMU without the observer ends 0.645 m from the goal: far outside this tolerance of the Python run)
    assert len(driven.trajectory) == len(python.trajectory) and gap.max() <= POSITION_TOLERANCE_M, gap.max()


def test_the_exported_fmu_is_told_the_known_thruster_faults_and_plans_with_them_as_the_python_controller(tmp_path):
    """A dead, a stuck and a weak thruster, each known at its time: the master sets the FMU's thrust_min_i /
    thrust_max_i inputs (told nothing, the FMU's run differs from Python's by 9 cm)."""
    export = pytest.importorskip("odin_cosim.exchange.controller_export")
    from odin_cosim.errors import FMUError
    from odin_cosim.fmu.controller_fmu import ControllerFMU

    ours = load_scenario(FAULTS)
    fmu = export.export_controller(ours, tmp_path / "fmu")
    theirs = apply_controller_overrides(ours, {"fmu": str(fmu)}, "<test>")
    driven, python = run_scenario(theirs), run_scenario(ours)
    assert driven.error is None and python.error is None and len(driven.trajectory) == len(python.trajectory)
    commands = [f"thrust_cmd_{i}" for i in range(1, 9)]
    assert np.abs(driven.trajectory[commands].to_numpy() - python.trajectory[commands].to_numpy()).max() <= 1e-9
    gap = np.abs(driven.trajectory[["x", "y", "z"]].to_numpy() - python.trajectory[["x", "y", "z"]].to_numpy())
    assert gap.max() <= POSITION_TOLERANCE_M
    assert driven.metrics["goal_reached"] and driven.metrics["faults_applied"] == python.metrics["faults_applied"] == 3
    # the inputs refuse a bound beyond the limit (when set) and a minimum above its maximum (at the update)
    controller = ControllerFMU(theirs.controller.user, ours.start_state, ours.current)
    try:
        lo, hi = np.full(8, -25.0), np.full(8, 25.0)
        hi[0] = 99.0
        with pytest.raises(FMUError, match=r'"thrust_max_1" \(vr=\d+\) = 99 is beyond the thruster limit'):
            controller.set_thruster_bounds(lo, hi, 0.0)
        hi[0], lo[2] = 25.0, 3.0
        hi[2] = 1.0
        controller.set_thruster_bounds(lo, hi, 0.0)
        with pytest.raises(FMUError, match="thrust_min_3 = 3 and thrust_max_3 = 1 must be finite, the minimum not above"):
            controller.step(0.0, 0.1, ours.start_state)
    finally:
        controller.close()


def test_a_campaign_of_the_exported_fmu_gives_the_python_controllers_verdicts(tmp_path):
    fmu = _export(tmp_path, 2)
    campaign = {
        "name": "fmu-vs-python",
        "grid": {"base": "paper-3d", "duration": [45.0], "start.position": [[0.0, 0.0, 0.0], [0.4, -0.3, 0.2]],
                 "current.velocity": [[-0.1, 0.0, 0.0], [0.1, 0.1, 0.0]]},
        "requirements": {"min_clearance_m": 0.2},
        "configs": [{"name": "python"}, {"name": "fmu", "fmu": str(fmu)}],
    }
    file = tmp_path / "campaign.toml"
    file.write_text(tomli_w.dumps(campaign))
    out = tmp_path / "out"
    assert main(["campaign", str(file), "--workers", "2", "--out", str(out), "--no-progress"]) in (0, 1)
    doc = json.loads((out / "campaign.json").read_text())
    python, driven = doc["configs"]["python"], doc["configs"]["fmu"]
    assert driven["completed"] == python["completed"] == 4 and driven["failed"] == 0
    for key in ("collisions", "violations", "goal_missed"):
        assert driven[key] == python[key], key
    for outcome in doc["paired"][0]["outcomes"].values():  # not one field where only one of them fails
        assert outcome["only_a"] == outcome["only_b"] == 0
    assert doc["campaign"]["controllers"]["fmu"]["sha256"] == file_sha256(fmu)
    # field by field, the runs' numbers agree too (within the trajectories' 1e-4 m)
    import sqlite3

    with sqlite3.connect(out / "campaign.db") as db:
        rows = {(c, i): (m, f) for c, i, m, f in db.execute("SELECT config, idx, min_clearance_m, final_error_m FROM runs")}
    for idx in range(4):
        np.testing.assert_allclose(rows[("fmu", idx)], rows[("python", idx)], atol=POSITION_TOLERANCE_M)
    assert len({rows[("python", idx)][0] for idx in range(4)}) > 1  # the fields differ
