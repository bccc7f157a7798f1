"""The FMI 3.0 ODIN FMU against the FMI 2.0 one and the model: validation, derivatives,
steps, FMU state, call sequence, directional and adjoint derivatives, the Plant and the master."""

from __future__ import annotations

import ctypes
import math
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile

import casadi as ca
import fmpy
import numpy as np
import pandas as pd
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi3 import fmi3Boolean, fmi3Float64, fmi3IntermediateUpdateCallback, fmi3LogMessageCallback
from hypothesis import given, settings
from hypothesis import strategies as st

from fmu_helpers import DERS, ERROR, INPUTS, OK, RawInstance, currents, floats_in, states, thrusts, zip_fmu

from odin_cosim.errors import FMUError, InputError
from odin_cosim.fmu import build
from odin_cosim.fmu.plant import Plant
from odin_cosim.model.dynamics import STATE_NAMES, ode_function
from odin_cosim.model.parameters import PARAMETER_NAMES, PRESETS

SOME = settings(max_examples=40, deadline=None)


@pytest.fixture(scope="session")
def fmu3_path():
    """The FMI 3.0 FMU at the default path, built first if stale."""
    return build.ensure_fmu(3)


# ------------------------------------------------------------------------------------------
# Instances of both FMUs, with every FMI function at hand and the log captured
# ------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def unzipped3(fmu3_path):
    directory = extract(str(fmu3_path))
    yield directory, read_model_description(str(fmu3_path))
    shutil.rmtree(directory, ignore_errors=True)


@pytest.fixture(scope="module")
def unzipped2(fmu_path):
    directory = extract(str(fmu_path))
    yield directory, read_model_description(str(fmu_path))
    shutil.rmtree(directory, ignore_errors=True)


@pytest.fixture(scope="module")
def me3(fmu3_path):
    with RawInstance(fmu3_path, "ME") as inst:
        yield inst


@pytest.fixture(scope="module")
def cs3(fmu3_path):
    with RawInstance(fmu3_path, "CS") as inst:
        yield inst


@pytest.fixture(scope="module")
def me2(fmu_path):
    with RawInstance(fmu_path, "ME", instance_name="test2") as inst:
        yield inst


@pytest.fixture(scope="module")
def cs2(fmu_path):
    with RawInstance(fmu_path, "CS", instance_name="test2") as inst:
        yield inst


# ------------------------------------------------------------------------------------------
# Strategies
# ------------------------------------------------------------------------------------------

presets = st.sampled_from([PRESETS["paper"], PRESETS["hydro"]])
masses = floats_in(5.0, 80.0)


def _me3_at(me3: RawInstance, params, x, u, v_c) -> None:
    me3.reset()
    me3.initialize(params)
    assert me3.dll.fmi3EnterContinuousTimeMode(me3.c) == OK, me3.log
    assert me3.dll.fmi3SetTime(me3.c, 1.5) == OK
    assert me3.dll.fmi3SetContinuousStates(me3.c, (ctypes.c_double * 12)(*x), 12) == OK, me3.log
    assert me3.set(INPUTS, np.concatenate([u, v_c])) == OK, me3.log


def _me2_at(me2: RawInstance, params, x, u, v_c) -> None:
    me2.reset()
    me2.initialize(params)
    assert me2.dll.fmi2EnterContinuousTimeMode(me2.c) == OK, me2.log
    assert me2.dll.fmi2SetContinuousStates(me2.c, (ctypes.c_double * 12)(*x), 12) == OK, me2.log
    assert me2.set(INPUTS, np.concatenate([u, v_c])) == OK, me2.log


# ------------------------------------------------------------------------------------------
# The FMU file
# ------------------------------------------------------------------------------------------


def test_fmi3_fmu_is_valid_for_fmpy(fmu3_path):
    assert build.validate_fmu_file(fmu3_path) == []
    md = read_model_description(str(fmu3_path), validate=True)
    assert md.fmiVersion == "3.0"
    with zipfile.ZipFile(fmu3_path) as zf:
        names = set(zf.namelist())
    assert {"modelDescription.xml", "binaries/x86_64-linux/ODIN.so", "sources/buildDescription.xml",
            "sources/fmi3Functions.h", "sources/odin_casadi_adj.c"} <= names
    assert "sources/fmi2.c" not in names  # only the FMI 3.0 glue


def test_fmi3_binary_rebuilds_from_its_sources(fmu3_path, tmp_path):
    with zipfile.ZipFile(fmu3_path) as zf:
        zf.extractall(tmp_path / "fmu")
    (config,) = fmpy.model_description.read_build_description(str(fmu3_path), validate=True)
    sources = config.sourceFileSets[0].sourceFiles
    assert "fmi3.c" in sources and "odin_casadi_adj.c" in sources
    src = tmp_path / "fmu" / "sources"
    lib = tmp_path / "fmu" / "binaries" / "x86_64-linux" / "ODIN.so"
    lib.unlink()
    subprocess.run(["cc", "-O1", "-fPIC", "-shared", "-o", str(lib), *[str(src / s) for s in sources], "-lm"],
                   check=True, cwd=src, capture_output=True)
    with RawInstance(zip_fmu(tmp_path / "fmu", tmp_path / "rebuilt.fmu"), "CS") as inst:
        inst.initialize()
        assert inst.set(["thrust_1"], [3.0]) == OK and inst.do_step(0.0, 0.5) == OK, inst.log
        assert inst.get(["x"])[0] > 0.0


def test_model_description_3_has_the_fmi2_variables_units_and_structure(unzipped3, unzipped2):
    _, md3 = unzipped3
    _, md2 = unzipped2
    # the same instantiation-token style as the FMI 2 GUID, but its own value
    assert md3.guid.startswith("{") and md3.guid.endswith("}") and len(md3.guid) == len(md2.guid)
    assert [len(part) for part in md3.guid[1:-1].split("-")] == [8, 4, 4, 4, 12]
    assert md3.guid != md2.guid
    v3 = [(v.name, v.valueReference, v.causality, v.variability, v.initial, v.unit, v.start)
          for v in md3.modelVariables]
    v2 = [(v.name, v.valueReference, v.causality, v.variability, v.initial, v.unit, v.start)
          for v in md2.modelVariables]
    # FMI 3.0 lists the independent variable time (vr 0); the rest is the FMI 2.0 list
    assert v3[0] == ("time", 0, "independent", "continuous", None, "s", None)
    assert [v for v in v3 if v[0] != "time"] == [v for v in v2 if v[0] != "time"] and len(v3) == 70
    assert all(v.type == "Float64" for v in md3.modelVariables)
    def units(md):
        keys = ("kg", "m", "s", "A", "K", "mol", "cd", "rad", "factor", "offset")
        return {u.name: tuple(getattr(u.baseUnit, k) for k in keys) for u in md.unitDefinitions}

    assert units(md3) == units(md2) and {"N", "m/s", "rad/s2"} <= units(md3).keys()
    assert units(md3)["N"][:3] == (1, 1, -2)
    # derivatives point at their states; the structure lists the same dependencies
    assert [d.variable.derivative.name for d in md3.derivatives] == list(STATE_NAMES)
    assert [o.variable.name for o in md3.outputs] == list(STATE_NAMES)

    def deps(unknowns):
        return [(u.variable.name, sorted(d.name for d in u.dependencies)) for u in unknowns]

    assert deps(md3.derivatives) == deps(md2.derivatives)
    assert deps(md3.initialUnknowns) == deps(md2.initialUnknowns)
    root = ET.parse(f"{unzipped3[0]}/modelDescription.xml").getroot()
    for interface in ("ModelExchange", "CoSimulation"):
        flags = root.find(interface).attrib
        assert flags["modelIdentifier"] == "ODIN"
        for flag in ("providesDirectionalDerivatives", "providesAdjointDerivatives", "canGetAndSetFMUState",
                     "canSerializeFMUState"):
            assert flags[flag] == "true", (interface, flag)
    assert root.find("CoSimulation").get("hasEventMode") == "false"
    assert root.find("ModelVariables/Float64[@name='time']").get("start") is None


@pytest.mark.parametrize("fmi_type", ["ModelExchange", "CoSimulation"])
def test_fmpy_simulates_fmi3_like_fmi2(fmu3_path, fmu_path, fmi_type):
    kwargs = dict(fmi_type=fmi_type, stop_time=2.0, output_interval=0.05, relative_tolerance=1e-8,
                  start_values={"thrust_1": 5.0, "thrust_5": -3.0, "current_x": -0.1, "r": 0.3},
                  output=["x", "y", "z", "psi", "u"])
    r3 = fmpy.simulate_fmu(str(fmu3_path), **kwargs)
    r2 = fmpy.simulate_fmu(str(fmu_path), **kwargs)
    assert r3["time"][-1] == pytest.approx(2.0) and len(r3) == len(r2)
    for name in ("time", "x", "y", "z", "psi", "u"):
        np.testing.assert_array_equal(r3[name], r2[name], err_msg=name)
    assert abs(r3["psi"][-1]) > 0.1  # the vehicle did turn: not a trivially equal rest state


# ------------------------------------------------------------------------------------------
# FMI 3 = FMI 2 = the model
# ------------------------------------------------------------------------------------------


@SOME
@given(base=presets, mass=masses, x=states, u=thrusts, v_c=currents)
def test_model_exchange_derivatives_equal_fmi2(me3, me2, base, mass, x, u, v_c):
    params = base.replace(mass=mass)
    _me3_at(me3, params, x, u, v_c)
    _me2_at(me2, params, x, u, v_c)
    d3, d2 = (ctypes.c_double * 12)(), (ctypes.c_double * 12)()
    assert me3.dll.fmi3GetContinuousStateDerivatives(me3.c, d3, 12) == OK, me3.log
    assert me2.dll.fmi2GetDerivatives(me2.c, d2, 12) == OK, me2.log
    np.testing.assert_array_equal(np.array(d3), np.array(d2))
    np.testing.assert_array_equal(me3.get(DERS), np.array(d3))
    expected = np.array(ode_function()(x, u, v_c, params.to_vector())).ravel()
    np.testing.assert_allclose(np.array(d3), expected, rtol=1e-10, atol=1e-10)


@SOME
@given(base=presets, x=states, u=thrusts, v_c=currents, h=floats_in(0.001, 0.08), rk4_step=floats_in(0.002, 0.02))
def test_cosimulation_step_equals_fmi2(cs3, cs2, base, x, u, v_c, h, rk4_step):
    cs3.reset()
    cs3.initialize(base, x0=x, rk4_step=rk4_step)
    cs2.reset()
    cs2.initialize(base, x0=x, rk4_step=rk4_step)
    assert cs3.set(INPUTS, np.concatenate([u, v_c])) == OK, cs3.log
    assert cs2.set(INPUTS, np.concatenate([u, v_c])) == OK, cs2.log
    assert cs3.do_step(0.0, h) == OK, cs3.log
    assert cs2.dll.fmi2DoStep(cs2.c, 0.0, h, 1) == OK, cs2.log
    np.testing.assert_array_equal(cs3.get(["time", *STATE_NAMES]), cs2.get(["time", *STATE_NAMES]))
    assert not np.array_equal(cs3.get(STATE_NAMES), x) or not np.any(x[6:]) and not np.any(u)


_X, _U, _VC, _PP = ca.SX.sym("x", 12), ca.SX.sym("u", 8), ca.SX.sym("v_c", 3), ca.SX.sym("p", len(PARAMETER_NAMES))
_JAC = ca.Function("odin_jacobian", [_X, _U, _VC, _PP],
                   [ca.jacobian(ode_function()(_X, _U, _VC, _PP), ca.vertcat(_X, _U, _VC, _PP))])
KNOWNS = list(STATE_NAMES) + INPUTS + list(PARAMETER_NAMES)
UNKNOWNS = DERS + list(STATE_NAMES)


def _jacobian_fmi3(inst: RawInstance, function: str) -> np.ndarray:
    """The Jacobian d UNKNOWNS / d KNOWNS by unit seeds: columns (directional) or rows (adjoint)."""
    n_k, n_u = len(KNOWNS), len(UNKNOWNS)
    vk = (ctypes.c_uint * n_k)(*[inst.vr[k] for k in KNOWNS])
    vu = (ctypes.c_uint * n_u)(*[inst.vr[k] for k in UNKNOWNS])
    f = getattr(inst.dll, function)
    jac = np.empty((n_u, n_k))
    n_seed, n_out = (n_k, n_u) if function == "fmi3GetDirectionalDerivative" else (n_u, n_k)
    for j in range(n_seed):
        seed = np.zeros(n_seed)
        seed[j] = 1.0
        out = (ctypes.c_double * n_out)()
        assert f(inst.c, vu, n_u, vk, n_k, (ctypes.c_double * n_seed)(*seed), n_seed, out, n_out) == OK, inst.log
        if n_seed == n_k:
            jac[:, j] = out
        else:
            jac[j, :] = out
    return jac


def _jacobian_fmi2(inst: RawInstance) -> np.ndarray:
    n_k, n_u = len(KNOWNS), len(UNKNOWNS)
    vk = (ctypes.c_uint * n_k)(*[inst.vr[k] for k in KNOWNS])
    vu = (ctypes.c_uint * n_u)(*[inst.vr[k] for k in UNKNOWNS])
    jac = np.empty((n_u, n_k))
    for j in range(n_k):
        seed = np.zeros(n_k)
        seed[j] = 1.0
        out = (ctypes.c_double * n_u)()
        status = inst.dll.fmi2GetDirectionalDerivative(inst.c, vu, n_u, vk, n_k, (ctypes.c_double * n_k)(*seed), out)
        assert status == OK, inst.log
        jac[:, j] = out
    return jac


@settings(max_examples=15, deadline=None)
@given(base=presets, x=states, u=thrusts, v_c=currents)
def test_directional_and_adjoint_derivatives_equal_fmi2_and_casadi(me3, me2, base, x, u, v_c):
    _me3_at(me3, base, x, u, v_c)
    _me2_at(me2, base, x, u, v_c)
    forward = _jacobian_fmi3(me3, "fmi3GetDirectionalDerivative")
    np.testing.assert_array_equal(forward, _jacobian_fmi2(me2))
    jac = np.array(_JAC(x, u, v_c, base.to_vector()))
    scale = np.maximum(1.0, np.abs(jac))
    np.testing.assert_allclose(forward[:12] / scale, jac / scale, atol=1e-10)
    np.testing.assert_array_equal(forward[12:], np.eye(12, len(KNOWNS)))  # outputs are the states
    # reverse mode: the same matrix, row by row
    adjoint = _jacobian_fmi3(me3, "fmi3GetAdjointDerivative")
    np.testing.assert_allclose(adjoint[:12] / scale, jac / scale, atol=1e-10)
    np.testing.assert_array_equal(adjoint[12:], np.eye(12, len(KNOWNS)))
    # a combined adjoint seed is the weighted sum of rows
    w = np.random.default_rng(1).normal(size=len(UNKNOWNS))
    vk = (ctypes.c_uint * len(KNOWNS))(*[me3.vr[k] for k in KNOWNS])
    vu = (ctypes.c_uint * len(UNKNOWNS))(*[me3.vr[k] for k in UNKNOWNS])
    out = (ctypes.c_double * len(KNOWNS))()
    assert me3.dll.fmi3GetAdjointDerivative(me3.c, vu, len(UNKNOWNS), vk, len(KNOWNS),
                                            (ctypes.c_double * len(w))(*w), len(w), out, len(KNOWNS)) == OK
    np.testing.assert_allclose(np.array(out), w @ forward, rtol=1e-9, atol=1e-9)


# ------------------------------------------------------------------------------------------
# FMU state
# ------------------------------------------------------------------------------------------


def _step_n(inst: RawInstance, t0: float, n: int, h: float = 0.01) -> float:
    t = t0
    for _ in range(n):
        assert inst.do_step(t, h) == OK, inst.log
        t += h
    return t


def test_fmu_state_restore_and_serialization_are_bit_exact(cs3, cs2):
    cs3.reset()
    cs3.initialize(PRESETS["hydro"], x0=np.r_[np.zeros(6), 0.3, 0.1, 0.0, 0.5, 0.0, -0.4])
    assert cs3.set(INPUTS, np.r_[np.linspace(-20, 20, 8), -0.1, 0.0, 0.05]) == OK
    t = _step_n(cs3, 0.0, 10)
    state = ctypes.c_void_p()
    assert cs3.dll.fmi3GetFMUState(cs3.c, ctypes.byref(state)) == OK
    t1 = _step_n(cs3, t, 37, h=0.013)
    x1 = cs3.get(["time", *STATE_NAMES])
    assert cs3.dll.fmi3SetFMUState(cs3.c, state) == OK, cs3.log
    assert cs3.get(["time"])[0] == t
    assert _step_n(cs3, t, 37, h=0.013) == t1
    np.testing.assert_array_equal(cs3.get(["time", *STATE_NAMES]), x1)
    size = ctypes.c_size_t()
    assert cs3.dll.fmi3SerializedFMUStateSize(cs3.c, state, ctypes.byref(size)) == OK
    blob = (ctypes.c_uint8 * size.value)()
    assert cs3.dll.fmi3SerializeFMUState(cs3.c, state, blob, size) == OK
    assert cs3.dll.fmi3FreeFMUState(cs3.c, ctypes.byref(state)) == OK and not state.value
    with RawInstance(cs3.path, "CS") as other:
        other.initialize()
        restored = ctypes.c_void_p()
        assert other.dll.fmi3DeserializeFMUState(other.c, blob, size, ctypes.byref(restored)) == OK, other.log
        assert other.dll.fmi3SetFMUState(other.c, restored) == OK, other.log
        assert _step_n(other, t, 37, h=0.013) == t1
        np.testing.assert_array_equal(other.get(["time", *STATE_NAMES]), x1)
        np.testing.assert_array_equal(other.get(PARAMETER_NAMES), PRESETS["hydro"].to_vector())
        # damaged or foreign bytes are refused with a reason
        assert other.dll.fmi3DeserializeFMUState(other.c, blob, size.value - 8, ctypes.byref(restored)) == ERROR
        assert "size" in other.log[-1] and "expected" in other.log[-1]
        fmi2_state = ctypes.c_void_p()
        cs2.reset()
        cs2.initialize()
        assert cs2.dll.fmi2GetFMUstate(cs2.c, ctypes.byref(fmi2_state)) == OK
        size2 = ctypes.c_size_t()
        assert cs2.dll.fmi2SerializedFMUstateSize(cs2.c, fmi2_state, ctypes.byref(size2)) == OK
        blob2 = ctypes.create_string_buffer(size2.value)
        assert cs2.dll.fmi2SerializeFMUstate(cs2.c, fmi2_state, blob2, size2) == OK
        assert cs2.dll.fmi2FreeFMUstate(cs2.c, ctypes.byref(fmi2_state)) == OK
        padded = (ctypes.c_uint8 * size.value)(*blob2.raw.ljust(size.value, b"\0"))
        assert other.dll.fmi3DeserializeFMUState(other.c, padded, size, ctypes.byref(restored)) == ERROR
        assert "not a serialized ODIN FMI 3.0 FMU state" in other.log[-1]
        assert other.dll.fmi3FreeFMUState(other.c, ctypes.byref(restored)) == OK


def test_non_finite_state_after_a_step_is_an_error_and_recoverable(cs3):
    cs3.reset()
    cs3.initialize(PRESETS["hydro"], x0=np.r_[np.zeros(6), 1e200, np.zeros(5)])
    saved = ctypes.c_void_p()
    assert cs3.dll.fmi3GetFMUState(cs3.c, ctypes.byref(saved)) == OK
    assert cs3.do_step(0.0, 0.01) == ERROR
    message = cs3.log[-1]
    assert "fmi3DoStep: " in message and "is not finite" in message and "state Error" in message
    assert cs3.get(["time", "u"]).tolist() == [0.0, 1e200]  # the last valid values are kept
    assert cs3.do_step(0.0, 0.01) == ERROR and "fmi3DoStep: not allowed in state Error" in cs3.log[-1]
    assert cs3.dll.fmi3SetFMUState(cs3.c, saved) == OK
    assert cs3.dll.fmi3FreeFMUState(cs3.c, ctypes.byref(saved)) == OK


# ------------------------------------------------------------------------------------------
# Call sequence and arguments
# ------------------------------------------------------------------------------------------


def _get1(i: RawInstance) -> int:
    return i.dll.fmi3GetFloat64(i.c, (ctypes.c_uint * 1)(1), 1, (ctypes.c_double * 1)(), 1)


@pytest.mark.parametrize(
    "call, expected",
    [
        (lambda i: i.do_step(0.0, 0.01), "fmi3DoStep: not allowed in state Instantiated (allowed in: StepMode)"),
        (lambda i: i.dll.fmi3ExitInitializationMode(i.c),
         "fmi3ExitInitializationMode: not allowed in state Instantiated (allowed in: InitializationMode)"),
        (_get1, "fmi3GetFloat64: not allowed in state Instantiated"),
        (lambda i: i.dll.fmi3Terminate(i.c), "fmi3Terminate: not allowed in state Instantiated"),
        (lambda i: i.dll.fmi3EnterStepMode(i.c), "fmi3EnterStepMode: not allowed in state Instantiated"),
        (lambda i: i.dll.fmi3EnterConfigurationMode(i.c), "this FMU has no structural parameters"),
    ],
)
def test_calls_out_of_sequence_are_rejected(cs3, call, expected):
    cs3.reset()
    assert call(cs3) == ERROR
    assert expected in cs3.log[-1]


def test_variables_are_settable_only_where_fmi3_allows(cs3, me3):
    cs3.reset()
    cs3.initialize()
    assert cs3.set(["mass"], [40.0]) == ERROR
    assert 'fmi3SetFloat64: variable "mass" (vr=36) is a fixed parameter' in cs3.log[-1]
    assert "in state StepMode" in cs3.log[-1]
    assert cs3.set(["x"], [1.0]) == ERROR and '"x" (vr=1) is a state' in cs3.log[-1]
    assert cs3.set(["der(u)"], [1.0]) == ERROR and '"der(u)"' in cs3.log[-1]
    assert cs3.set(["time"], [1.0]) == ERROR and "independent" in cs3.log[-1]
    assert cs3.set(["thrust_1", "thrust_2"], [1.0, math.nan]) == ERROR
    assert '"thrust_2" (vr=26) = nan is not finite' in cs3.log[-1]
    assert cs3.get(["thrust_1"])[0] == 0.0  # a rejected call changes nothing
    assert cs3.set(["thrust_1"], [2.0]) == OK and cs3.get(["thrust_1"])[0] == 2.0
    # Model Exchange: a state set in Event / Continuous-Time Mode is a new continuous state
    me3.reset()
    me3.initialize()
    assert me3.set(["u"], [0.5]) == OK, me3.log
    assert me3.dll.fmi3EnterContinuousTimeMode(me3.c) == OK
    assert me3.set(["v"], [0.25]) == OK
    x = (ctypes.c_double * 12)()
    assert me3.dll.fmi3GetContinuousStates(me3.c, x, 12) == OK and list(x)[6:8] == [0.5, 0.25]


def test_bad_arguments_are_rejected_with_the_reason(cs3, me3):
    cs3.reset()
    cs3.initialize()
    out = (ctypes.c_double * 2)()
    assert cs3.dll.fmi3GetFloat64(cs3.c, (ctypes.c_uint * 1)(999), 1, out, 1) == ERROR
    assert "unknown value reference vr=999" in cs3.log[-1]
    assert cs3.dll.fmi3GetFloat64(cs3.c, (ctypes.c_uint * 1)(1), 1, out, 2) == ERROR
    assert "fmi3GetFloat64: nValues = 2, expected 1" in cs3.log[-1]
    for h, text in ((0.0, "= 0 must be finite and > 0"), (-0.01, "-0.01"), (math.nan, "nan")):
        assert cs3.do_step(0.0, h) == ERROR
        assert "fmi3DoStep: communicationStepSize" in cs3.log[-1] and text in cs3.log[-1]
    assert cs3.do_step(0.5, 0.01) == ERROR
    assert "currentCommunicationPoint = 0.5 does not match the FMU time 0" in cs3.log[-1]
    assert cs3.dll.fmi3EnterEventMode(cs3.c) == ERROR and 'hasEventMode="false"' in cs3.log[-1]
    assert cs3.dll.fmi3GetContinuousStates(cs3.c, (ctypes.c_double * 12)(), 12) == ERROR
    assert "fmi3GetContinuousStates: not allowed in state StepMode (allowed in: InitializationMode" in cs3.log[-1]
    assert cs3.dll.fmi3GetInt32(cs3.c, (ctypes.c_uint * 1)(1), 1, (ctypes.c_int32 * 1)(), 1) == ERROR
    assert "this FMU has no Int32 variables" in cs3.log[-1]
    assert cs3.dll.fmi3GetInt32(cs3.c, None, 0, None, 0) == OK
    assert cs3.dll.fmi3Terminate(cs3.c) == OK
    assert cs3.do_step(0.0, 0.01) == ERROR and "not allowed in state Terminated" in cs3.log[-1]
    cs3.reset()
    assert cs3.dll.fmi3EnterInitializationMode(cs3.c, False, 0.0, 0.0, False, 0.0) == OK
    assert cs3.dll.fmi3GetContinuousStates(cs3.c, (ctypes.c_double * 12)(), 12) == ERROR
    assert cs3.log[-1].endswith(
        "fmi3GetContinuousStates: only available in Model Exchange; this instance is Co-Simulation")
    assert cs3.dll.fmi3GetFloat64(cs3.c, None, 1, out, 1) == ERROR
    assert 'argument "valueReferences" is NULL' in cs3.log[-1]
    # Model Exchange
    me3.reset()
    me3.initialize()
    assert me3.dll.fmi3SetContinuousStates(me3.c, (ctypes.c_double * 12)(), 12) == ERROR
    assert "not allowed in state EventMode (allowed in: ContinuousTimeMode)" in me3.log[-1]
    assert me3.do_step(0.0, 0.01) == ERROR and "fmi3DoStep" in me3.log[-1]
    assert me3.dll.fmi3EnterContinuousTimeMode(me3.c) == OK
    x = (ctypes.c_double * 12)(*([0.0] * 7 + [math.nan] + [0.0] * 4))
    assert me3.dll.fmi3SetContinuousStates(me3.c, x, 12) == ERROR
    assert 'state "v" (vr=8) = nan is not finite' in me3.log[-1]
    assert me3.dll.fmi3GetContinuousStateDerivatives(me3.c, (ctypes.c_double * 12)(), 11) == ERROR
    assert "nContinuousStates = 11" in me3.log[-1]
    n = ctypes.c_size_t()
    assert me3.dll.fmi3GetNumberOfContinuousStates(me3.c, ctypes.byref(n)) == OK and n.value == 12
    assert me3.dll.fmi3EnterEventMode(me3.c) == OK
    flags = [fmi3Boolean() for _ in range(5)]
    next_time = fmi3Float64()
    assert me3.dll.fmi3UpdateDiscreteStates(me3.c, *[ctypes.byref(f) for f in flags], ctypes.byref(next_time)) == OK
    assert not any(f.value for f in flags)
    # derivative arguments: a state derivative is no known, a parameter no unknown
    vk = (ctypes.c_uint * 1)(me3.vr["der(x)"])
    vu = (ctypes.c_uint * 1)(me3.vr["der(u)"])
    assert me3.dll.fmi3GetDirectionalDerivative(me3.c, vu, 1, vk, 1, (ctypes.c_double * 1)(1.0), 1,
                                                (ctypes.c_double * 1)(), 1) == ERROR
    assert 'known "der(x)" (vr=13) must be a state, an input or a vehicle parameter' in me3.log[-1]
    vk = (ctypes.c_uint * 1)(me3.vr["mass"])
    assert me3.dll.fmi3GetAdjointDerivative(me3.c, vu, 1, vk, 1, (ctypes.c_double * 1)(1.0), 2,
                                            (ctypes.c_double * 1)(), 1) == ERROR
    assert "fmi3GetAdjointDerivative: nSeed = 2, expected 1" in me3.log[-1]


def test_instantiate_refuses_a_wrong_token_and_unsupported_interfaces(cs3):
    log = []
    logger = fmi3LogMessageCallback(lambda env, status, cat, msg: log.append(msg.decode()))
    token = cs3.md.guid.encode()
    assert not cs3.dll.fmi3InstantiateCoSimulation(b"x", b"{wrong}", None, False, False, False, False, None, 0,
                                                    None, logger, fmi3IntermediateUpdateCallback())
    assert 'instantiationToken "{wrong}" does not match' in log[-1]
    assert not cs3.dll.fmi3InstantiateModelExchange(b"", token, None, False, False, None, logger)
    assert "instanceName" in log[-1]
    assert not cs3.dll.fmi3InstantiateCoSimulation(b"x", token, None, False, False, False, False,
                                                    (ctypes.c_uint * 1)(1), 1, None, logger,
                                                    fmi3IntermediateUpdateCallback())
    assert "providesIntermediateUpdate" in log[-1]


def test_debug_logging_categories(cs3):
    cs3.reset()
    cats = (ctypes.c_char_p * 1)(b"logCalls")
    assert cs3.dll.fmi3SetDebugLogging(cs3.c, True, 1, cats) == OK
    cs3.initialize()
    assert cs3.do_step(0.0, 0.01) == OK
    assert any("fmi3DoStep: t = 0" in line for line in cs3.log)
    assert cs3.dll.fmi3SetDebugLogging(cs3.c, True, 1, (ctypes.c_char_p * 1)(b"logEverything")) == ERROR
    assert 'unknown log category "logEverything"' in cs3.log[-1]
    assert cs3.dll.fmi3SetDebugLogging(cs3.c, False, 0, None) == OK


# ------------------------------------------------------------------------------------------
# Build, Plant, master
# ------------------------------------------------------------------------------------------


@pytest.mark.slow  # two FMU builds
def test_build_fmi_versions_do_not_take_each_other_for_up_to_date(tmp_path):
    out = tmp_path / "X.fmu"
    build.build_fmu(out, fmi_version=3)
    assert read_model_description(str(out)).fmiVersion == "3.0"
    build.build_fmu(out, fmi_version=2)  # same path, other version: rebuilt
    assert read_model_description(str(out)).fmiVersion == "2.0"
    with pytest.raises(InputError, match="fmi_version=4 must be 2 or 3"):
        build.build_fmu(out, fmi_version=4)
    assert build.default_fmu_path(3).name == "ODIN3.fmu" and build.default_fmu_path().name == "ODIN.fmu"


@pytest.mark.slow  # an FMU build in a fresh process
def test_cli_fmu_build_fmi3_writes_the_out_path(tmp_path):
    out = tmp_path / "odin3.fmu"
    result = subprocess.run([sys.executable, "-m", "odin_cosim.cli", "fmu", "build", "--no-solvers", "--fmi", "3", "--out", str(out)],
                            capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == str(out.resolve())
    assert read_model_description(str(out)).fmiVersion == "3.0"


def test_plant_fmi3_equals_plant_fmi2(fmu3_path, fmu_path):
    runs = {}
    for version, path in ((2, fmu_path), (3, fmu3_path)):
        with Plant(path, PRESETS["hydro"], fmi_version=version) as plant:
            assert plant.fmi_version == version
            plant.set_current([-0.1, 0.02, 0.0])
            plant.set_thrust(np.linspace(-3.0, 4.0, 8))
            for _ in range(150):
                plant.step(0.01)
            saved = plant.save_state()
            blob = plant.serialize_state()
            for _ in range(30):
                plant.step(0.02)
            end = plant.state
            plant.restore_state(saved)
            plant.deserialize_state(blob)
            for _ in range(30):
                plant.step(0.02)
            np.testing.assert_array_equal(plant.state, end)
            setter = {2: "fmi2SetReal", 3: "fmi3SetFloat64"}[version]
            with pytest.raises(FMUError, match=rf"{setter}\(thrust\) returned Error.*\"thrust_1\" \(vr=25\) = nan"):
                plant.set_thrust([math.nan] * 8)
            runs[version] = (end, plant.time)
    np.testing.assert_array_equal(runs[2][0], runs[3][0])
    assert runs[2][1] == runs[3][1] and np.any(runs[3][0][:3] != 0.0)


def test_plant_refuses_a_version_mismatch(fmu_path, fmu3_path):
    with pytest.raises(InputError, match="fmi_version=1 must be None, 2 or 3"):
        Plant(fmu_path, fmi_version=1)
    with pytest.raises(FMUError, match=r"the FMU is FMI 2\.0, but .*fmi_version=3"):
        Plant(fmu_path, fmi_version=3)
    with pytest.raises(FMUError, match=r"the FMU is FMI 3\.0, but .*fmi_version=2"):
        Plant(fmu3_path, fmi_version=2)
    # without fmi_version the file says which it is
    for path, version in ((fmu_path, 2), (fmu3_path, 3)):
        with Plant(path) as plant:
            assert plant.fmi_version == version


def test_master_gives_the_same_trajectory_with_fmi2_and_fmi3(fmu_path, fmu3_path):
    from odin_cosim.cosim.master import run_scenario
    from odin_cosim.scenario.definition import load_scenario

    scenario = load_scenario("paper-xy").replace(duration=3.0)
    r2 = run_scenario(scenario, fmu_path=fmu_path, fmi_version=2)
    r3 = run_scenario(scenario, fmu_path=fmu3_path, fmi_version=3)
    assert r2.fmu_error is None and r3.fmu_error is None
    t2, t3 = r2.trajectory.drop(columns=["solve_ms"]), r3.trajectory.drop(columns=["solve_ms"])
    assert list(t2.columns) == list(t3.columns) and len(t2) == len(t3) == 301
    # the same C model behind both interfaces: equal to the bit, not only to 1e-12
    pd.testing.assert_frame_equal(t3, t2, check_exact=True)
    assert r2.metrics["min_clearance_m"] == r3.metrics["min_clearance_m"]
    assert np.ptp(t3["x"]) > 0.1  # the vehicle moved


# ------------------------------------------------------------------------------------------
# Other FMI 3.0 importers
# ------------------------------------------------------------------------------------------


@settings(max_examples=10, deadline=None)
@given(x=states, u=thrusts, v_c=currents)
def test_casadi_daebuilder_imports_fmi3_and_matches_fmi2(unzipped3, me2, x, u, v_c):
    f = _daebuilder_ode(unzipped3[0])
    got = np.array(f(x, np.concatenate([u, v_c]))).ravel()
    _me2_at(me2, PRESETS["paper"], x, u, v_c)
    d2 = (ctypes.c_double * 12)()
    assert me2.dll.fmi2GetDerivatives(me2.c, d2, 12) == OK, me2.log
    np.testing.assert_allclose(got, np.array(d2), rtol=1e-12, atol=1e-12)


_DAE_CACHE: dict[str, object] = {}


def _daebuilder_ode(directory):
    """CasADi's FMU import of the unzipped FMI 3.0 FMU: f(x, u) -> ode (paper parameters)."""
    key = str(directory)
    if key not in _DAE_CACHE:
        dae = ca.DaeBuilder("odin3", str(directory))
        assert dae.x() == list(STATE_NAMES) and dae.u() == INPUTS
        _DAE_CACHE[key] = dae.create("f", ["x", "u"], ["ode"])
    return _DAE_CACHE[key]


def test_ecos_runs_the_fmi3_fmu_like_the_plant(fmu3_path, ecospy):
    thrust = [5.0, -3.0, 2.0, 1.0, 0.5, -0.5, 0.0, 0.0]
    structure = ecospy.EcosSimulationStructure()
    structure.add_model("odin", str(fmu3_path))
    with ecospy.EcosSimulation(structure=structure, step_size=0.01) as sim:
        sim.init()
        for i, value in enumerate(thrust):
            sim.set_real(f"odin::thrust_{i + 1}", value)
        sim.set_real("odin::current_x", -0.1)
        sim.step(300)
        ecos_state = np.array([sim.get_real(f"odin::{n}") for n in STATE_NAMES])
    with Plant(fmu3_path, fmi_version=3) as plant:
        plant.set_current([-0.1, 0.0, 0.0])
        plant.set_thrust(thrust)
        for _ in range(300):
            plant.step(0.01)
        np.testing.assert_allclose(ecos_state, plant.state, rtol=1e-12, atol=1e-12)
        assert np.linalg.norm(plant.state[:3]) > 0.1


def test_cli_run_fmi3_writes_the_fmi2_trajectory(tmp_path, fmu_path, fmu3_path, monkeypatch):
    from odin_cosim.cli import main
    from odin_cosim.scenario.definition import load_scenario

    asked: list[int] = []
    original = build.ensure_fmu
    monkeypatch.setattr(build, "ensure_fmu", lambda v=2: asked.append(v) or original(v))
    spec = tmp_path / "short.toml"
    spec.write_text(load_scenario("paper-xy").replace(duration=1.0).to_toml())
    assert main(["run", str(spec), "--out", str(tmp_path / "two"), "--no-progress"]) == 0
    assert main(["run", str(spec), "--out", str(tmp_path / "three"), "--no-progress", "--fmi", "3"]) == 0
    a = pd.read_csv(tmp_path / "two" / "trajectory.csv", dtype=str)
    b = pd.read_csv(tmp_path / "three" / "trajectory.csv", dtype=str)
    assert asked == [2, 3]  # each run loaded the FMU of its version
    assert len(a) == 101
    pd.testing.assert_frame_equal(a.drop(columns="solve_ms"), b.drop(columns="solve_ms"))
