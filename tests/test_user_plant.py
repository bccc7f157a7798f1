"""The user's own plant FMU in the master: the ``[plant]`` table, its load-time check, the run."""

from __future__ import annotations

import tomllib
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
import tomli_w

from odin_cosim.cli import main
from odin_cosim.cosim.master import run_scenario
from odin_cosim.scenario.definition import builtin_path, load_scenario, scenario_from_dict
from odin_cosim.errors import InputError, ScenarioError
from odin_cosim.fmu.interface import PlantInterface, check_plant_fmu
from odin_cosim.fmu.plant import Plant
from odin_cosim.model.dynamics import CURRENT_NAMES, STATE_NAMES, THRUSTER_NAMES
from odin_cosim.model.parameters import preset

THRUST = [f"T{i}" for i in range(1, 9)]
CURRENT = ["vc_n", "vc_e", "vc_d"]
STATE = ["n", "e", "d", "roll", "pitch", "yaw", "surge", "sway", "heave", "p_rate", "q_rate", "r_rate"]
COLUMNS = ["time", *STATE_NAMES, *THRUSTER_NAMES]  # (not the solve times: wall clock)
RENAMES = {**dict(zip(THRUSTER_NAMES, THRUST)), **dict(zip(CURRENT_NAMES, CURRENT)), **dict(zip(STATE_NAMES, STATE))}


def repackage(src, dst, *, rename=None, remove=(), retype=None):
    """A copy of the FMU whose modelDescription.xml renames, removes or retypes variables (same binary)."""
    rename, retype = rename or {}, retype or {}
    with zipfile.ZipFile(src) as zf:
        files = {n: zf.read(n) for n in zf.namelist()}
    root = ET.fromstring(files["modelDescription.xml"])
    mv = root.find("ModelVariables")
    svs = list(mv)
    kept = [sv for sv in svs if sv.get("name") not in remove]
    index = {svs.index(sv) + 1: kept.index(sv) + 1 for sv in kept}  # old -> new position
    for sv in svs:
        if sv.get("name") in remove:
            mv.remove(sv)
    for sv in kept:
        name = sv.get("name")
        for child in sv:
            if child.get("derivative"):
                child.set("derivative", str(index[int(child.get("derivative"))]))
        if name in retype:
            child = sv[0]
            sv.remove(child)
            ET.SubElement(sv, retype[name], {"start": "0"})
            sv.set("variability", "discrete")
        if name in rename:
            sv.set("name", rename[name])
    for unknown in root.iter("Unknown"):
        unknown.set("index", str(index[int(unknown.get("index"))]))
        deps = [int(d) for d in unknown.get("dependencies", "").split()]
        kinds = unknown.get("dependenciesKind", "").split()
        pairs = [(index[d], k) for d, k in zip(deps, kinds) if d in index]
        unknown.set("dependencies", " ".join(str(d) for d, _ in pairs))
        unknown.set("dependenciesKind", " ".join(k for _, k in pairs))
    files["modelDescription.xml"] = ET.tostring(root, encoding="utf-8", xml_declaration=True)
    with zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in files.items():
            zf.writestr(name, data)
    return dst


@pytest.fixture(scope="module")
def renamed_fmu(fmu_path, tmp_path_factory):
    return repackage(fmu_path, tmp_path_factory.mktemp("user") / "renamed.fmu", rename=RENAMES)


def _scenario_data(duration: float = 2.0) -> dict:
    data = tomllib.loads(builtin_path("paper-xy").read_text())
    data["duration"] = duration
    data["vehicle_parameters"] = {"mass": 40.0, "inertia_z": 6.0}  # set on the user FMU by name
    return data


def test_a_renamed_fmu_runs_exactly_like_ours(renamed_fmu):
    ours = scenario_from_dict(_scenario_data(), "<ours>")
    data = _scenario_data()
    data["plant"] = {"fmu": renamed_fmu.name, "thrust": THRUST, "current": CURRENT, "state": STATE}
    file = renamed_fmu.with_name("scenario.toml")  # a relative fmu path is taken from the file's folder
    file.write_text(tomli_w.dumps(data))
    theirs = load_scenario(file)
    assert theirs.plant.fmu == renamed_fmu.resolve() and theirs.plant.thrust == tuple(THRUST)
    a = run_scenario(ours)
    b = run_scenario(theirs)
    np.testing.assert_array_equal(a.trajectory[COLUMNS].to_numpy(), b.trajectory[COLUMNS].to_numpy())
    assert np.ptp(a.trajectory["x"].to_numpy()) > 0.01  # it moved
    # the vehicle parameters were applied: without them the run differs
    del data["vehicle_parameters"]
    c = run_scenario(scenario_from_dict(data, str(file)))
    assert not np.array_equal(b.trajectory[COLUMNS].to_numpy(), c.trajectory[COLUMNS].to_numpy())
    # the written scenario names the FMU absolutely and loads back equal from anywhere
    again = scenario_from_dict(tomllib.loads(theirs.to_toml()), "<written>")
    assert again.plant == theirs.plant and again == theirs


def test_an_fmu_that_lacks_an_input_is_refused_at_load(fmu_path, tmp_path, capsys):
    lacking = repackage(fmu_path, tmp_path / "lacking.fmu", remove={"thrust_8"})
    data = _scenario_data()
    data["plant"] = {"fmu": str(lacking)}
    with pytest.raises(ScenarioError, match=r"lacking\.fmu' has no variable 'thrust_8': the thrust input 'thrust_8' is missing"):
        scenario_from_dict(data, "<test>")
    # through the CLI: exit 2, the scenario file, the FMU and the variable named, no traceback, nothing written
    file = tmp_path / "lacking.toml"
    file.write_text(tomli_w.dumps(data))
    out = tmp_path / "out"
    assert main(["run", str(file), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert str(file) in err and "lacking.fmu" in err and "thrust_8" in err and "Traceback" not in err
    assert not out.exists()


@pytest.mark.parametrize(
    "change, table, expected",
    [
        (dict(retype={"current_y": "Integer"}), {}, r"the current input 'current_y' is a Integer, not a Real"),
        (dict(rename={"thrust_3": "T3"}), {}, r"no variable 'thrust_3'"),
        (dict(rename=RENAMES), {"thrust": THRUST, "current": CURRENT, "state": STATE[:-1] + ["omega"]}, r"no variable 'omega': the state output 'omega' \(for r\)"),
        (dict(rename=RENAMES), {"thrust": ["mass", *THRUST[1:]], "current": CURRENT, "state": STATE},
         r"the thrust input 'mass' \(for thrust_1\) is not an input \(causality='parameter'"),
        (dict(remove={"mass"}), {}, r"no variable 'mass': the parameter 'mass' is missing"),
    ],
)
def test_mistyped_or_missing_variables_name_the_fmu_and_the_variable(fmu_path, tmp_path, change, table, expected):
    fmu = repackage(fmu_path, tmp_path / "user.fmu", **change)
    data = _scenario_data()
    data["plant"] = {"fmu": str(fmu), **table}
    with pytest.raises(ScenarioError, match=expected) as info:
        scenario_from_dict(data, "<test>")
    assert "user.fmu" in str(info.value) and info.value.field == "plant"


def test_plant_table_errors(fmu_path, tmp_path):
    data = _scenario_data()
    for table, field in [({"fmu": 3}, "plant.fmu"), ({}, "plant.fmu"), ({"fmu": "x.fmu", "thrusts": []}, "plant.thrusts"),
                         ({"fmu": str(fmu_path), "current": ["a", "b"]}, "plant.current")]:
        data["plant"] = table
        with pytest.raises(ScenarioError) as info:
            scenario_from_dict(data, "<test>")
        assert info.value.field == field
    data["plant"] = {"fmu": str(fmu_path), "thrust": STATE[:8], "state": STATE}
    with pytest.raises(ScenarioError, match=r"plant interface names \['d', 'e', 'n', .*\] more than once"):
        scenario_from_dict(data, "<test>")
    data["plant"] = {"fmu": str(tmp_path / "missing.fmu")}
    with pytest.raises(ScenarioError, match="missing.fmu' does not exist"):
        scenario_from_dict(data, "<test>")


def test_plant_with_an_interface(renamed_fmu):
    iface = PlantInterface(tuple(THRUST), tuple(CURRENT), tuple(STATE), (("mass", 40.0),))
    check_plant_fmu(renamed_fmu, iface)
    with Plant(renamed_fmu, interface=iface, initial_state=np.r_[1.0, 2.0, np.zeros(10)]) as plant:
        assert plant.params is None and plant.state[:2].tolist() == [1.0, 2.0]
        plant.set_thrust(np.ones(8))
        plant.step(0.1)
        token = plant.save_state()
        plant.step(0.1)
        plant.restore_state(token)
        assert plant.time == pytest.approx(0.1)
        with pytest.raises(InputError, match="ODIN FMU only"):
            plant.reset(params=preset("hydro"))
    with pytest.raises(InputError, match="ODIN FMU only"):
        Plant(renamed_fmu, preset("hydro"), interface=iface)
    with pytest.raises(InputError, match="8 non-empty"):
        PlantInterface(thrust=("a",))
