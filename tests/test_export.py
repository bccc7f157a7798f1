"""``odin-cosim fmu export``: the FMU plus the FMI cross-check files, re-simulated by fmpy."""

from __future__ import annotations

import shutil

import fmpy
import numpy as np
import pytest
from fmpy.cross_check import validate_result
from fmpy.cross_check.validate_vendor_repo import validate_test_fmu
from fmpy.util import read_csv, read_ref_opt_file

from odin_cosim import __version__
from odin_cosim.cli import main
from odin_cosim.exchange import export

FILES = ["ODIN.fmu", "ODIN_in.csv", "ODIN_ref.csv", "ODIN_ref.opt", "README.md"]


@pytest.fixture(scope="module", params=[2, 3], ids=["fmi2", "fmi3"])
def exported(request, tmp_path_factory, fmu_path):
    if request.param not in export.available_fmi_versions():
        pytest.skip(f"no FMI {request.param} build in this tree")
    out = tmp_path_factory.mktemp("export") / "ODIN"
    assert main(["fmu", "export", "--fmi", str(request.param), "--out", str(out)]) == 0
    return out


def test_export_writes_the_cross_check_files_in_their_formats(exported, tmp_path):
    assert sorted(p.name for p in exported.iterdir()) == sorted(FILES)  # no temporary folder left
    opts = read_ref_opt_file(str(exported / "ODIN_ref.opt"))
    assert (opts["StartTime"], opts["StopTime"], opts["StepSize"]) == (export.START_TIME, export.STOP_TIME,
                                                                       export.STEP_SIZE)
    header = (exported / "ODIN_in.csv").read_text().splitlines()[0]
    md = fmpy.read_model_description(str(exported / "ODIN.fmu"))
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    assert header == ",".join(f'"{n}"' for n in ["time", *inputs])  # every input, quoted, time first
    ref = read_csv(str(exported / "ODIN_ref.csv"))
    assert ref.dtype.names == ("time", *export.REFERENCE_VARIABLES)
    assert ref["time"][0] == opts["StartTime"] and ref["time"][-1] == opts["StopTime"]
    # fmpy's checker of the cross-check repository, on the layout it expects
    model_dir = tmp_path / "fmus" / md.fmiVersion / "cs" / "linux64" / "odin-cosim" / __version__ / "ODIN"
    shutil.copytree(exported, model_dir)
    assert validate_test_fmu(str(model_dir)) == []
    assert all((exported / name).stat().st_size < 1e6 for name in FILES if name.endswith(".csv"))


@pytest.mark.filterwarnings("ignore::DeprecationWarning")  # fmpy.cross_check imports scipy.ndimage.filters
def test_fmpy_resimulates_the_reference_from_the_input_file(exported):
    opts = read_ref_opt_file(str(exported / "ODIN_ref.opt"))
    ref = read_csv(str(exported / "ODIN_ref.csv"))
    signals = read_csv(str(exported / "ODIN_in.csv"))
    common = dict(start_time=opts["StartTime"], stop_time=opts["StopTime"], input=signals,
                  output=list(export.REFERENCE_VARIABLES), output_interval=opts["StepSize"])
    cs = fmpy.simulate_fmu(str(exported / "ODIN.fmu"), fmi_type="CoSimulation", step_size=opts["StepSize"], **common)
    assert len(cs) == len(ref)
    np.testing.assert_allclose(cs["time"], ref["time"], rtol=0, atol=1e-9)
    for name in export.REFERENCE_VARIABLES:
        np.testing.assert_allclose(cs[name], ref[name], rtol=1e-12, atol=1e-12, err_msg=name)
    assert validate_result(cs, ref, opts["StartTime"], opts["StopTime"]) is None
    # the vehicle did the manoeuvre: it moved, turned and pitched
    assert np.ptp(ref["x"]) > 0.1 and np.ptp(ref["psi"]) > 0.01 and np.ptp(ref["theta"]) > 1e-4
    # Model Exchange with fmpy's CVode, judged as the cross-check judges an importer
    me = fmpy.simulate_fmu(str(exported / "ODIN.fmu"), fmi_type="ModelExchange", solver="CVode",
                           relative_tolerance=1e-8, **common)
    assert validate_result(me, ref, opts["StartTime"], opts["StopTime"]) is None
    for name in export.REFERENCE_VARIABLES:  # (the ME result has extra rows at the input steps)
        assert me[name][-1] == pytest.approx(ref[name][-1], rel=export.REL_TOL, abs=1e-6), name


def test_export_errors_exit_2_and_write_nothing(tmp_path, capsys):
    out = tmp_path / "three"
    if 3 not in export.available_fmi_versions():
        assert main(["fmu", "export", "--fmi", "3", "--out", str(out)]) == 2
        assert "FMI 3 build not available" in capsys.readouterr().err
        assert not out.exists()
    a_file = tmp_path / "file"
    a_file.write_text("x")
    assert main(["fmu", "export", "--out", str(a_file)]) == 2
    assert "is a file" in capsys.readouterr().err and a_file.read_text() == "x"
    with pytest.raises(SystemExit):
        main(["fmu", "export", "--fmi", "4", "--out", str(out)])
