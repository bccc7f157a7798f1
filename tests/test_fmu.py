"""The ODIN FMU against the model: derivatives, Jacobians, RK4 steps, FMI behaviour, robustness."""

from __future__ import annotations

import ctypes
import dataclasses
import math
import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import casadi as ca
import fmpy
import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import fmi2CallbackFunctions, fmi2EventInfo, fmi2FMUstate
from hypothesis import given, settings
from hypothesis import strategies as st

from fmu_helpers import (
    DERS,
    ERROR,
    INPUTS,
    OK,
    RawInstance,
    currents,
    floats_in,
    fmi2_callbacks,
    states,
    thrusts,
    zip_fmu,
)

from odin_cosim.compiler import CompilerError, run_compiler
from odin_cosim.errors import FMUError, InputError
from odin_cosim.fmu import build
from odin_cosim.fmu import _codegen
from odin_cosim.model.dynamics import CURRENT_NAMES, STATE_NAMES, THRUSTER_NAMES, ode_function
from odin_cosim.model.parameters import PARAMETER_NAMES, PRESETS, VehicleParameters

SOME = settings(max_examples=100, deadline=None)

# ------------------------------------------------------------------------------------------
# An independent numpy re-derivation of the equations (paper eq. 1-12, Fossen 2011),
# written from the formulas, not from odin_cosim.model.dynamics.
# ------------------------------------------------------------------------------------------


def _skew(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def numpy_xdot(x, u, v_c, p: VehicleParameters) -> np.ndarray:
    phi, theta, psi = x[3:6]
    nu1, nu2 = x[6:9], x[9:12]
    cf, sf, ct, st_, cp, sp = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta), math.cos(psi), math.sin(psi)
    r1 = np.array(
        [
            [cp * ct, -sp * cf + cp * st_ * sf, sp * sf + cp * cf * st_],
            [sp * ct, cp * cf + sf * st_ * sp, -cp * sf + st_ * sp * cf],
            [-st_, ct * sf, ct * cf],
        ]
    )
    r2 = np.array([[1.0, sf * st_ / ct, cf * st_ / ct], [0.0, cf, -sf], [0.0, sf / ct, cf / ct]])
    # thrusters: saturation, then paper eq. 12
    f = np.clip(u, -p.thrust_max, p.thrust_max)
    s = 1.0 / math.sqrt(2.0)
    rv, rh = p.thruster_radius_vertical * s, p.thruster_radius_horizontal
    tau = np.array(
        [
            s * (f[0] - f[1] - f[2] + f[3]),
            s * (f[0] + f[1] - f[2] - f[3]),
            -(f[4] + f[5] + f[6] + f[7]),
            rv * (f[4] + f[5] - f[6] - f[7]),
            rv * (f[4] - f[5] - f[6] + f[7]),
            rh * (f[0] - f[1] + f[2] - f[3]),
        ]
    )
    m = p.mass
    rg = np.array([p.cg_x, p.cg_y, p.cg_z])
    ib = np.diag([p.inertia_x, p.inertia_y, p.inertia_z])
    a11 = np.diag([p.added_mass_x, p.added_mass_y, p.added_mass_z])
    a22 = np.diag([p.added_inertia_x, p.added_inertia_y, p.added_inertia_z])
    m_rb = np.block([[m * np.eye(3), -m * _skew(rg)], [m * _skew(rg), ib]])
    m_a = np.block([[a11, np.zeros((3, 3))], [np.zeros((3, 3)), a22]])
    c_rb = np.block(
        [[m * _skew(nu2), -m * _skew(nu2) @ _skew(rg)], [m * _skew(rg) @ _skew(nu2), -_skew(ib @ nu2)]]
    )
    c_a = np.block([[np.zeros((3, 3)), -_skew(a11 @ nu1)], [-_skew(a11 @ nu1), -_skew(a22 @ nu2)]])
    nu = x[6:12]
    d = np.array([p.damping_linear_x, p.damping_linear_y, p.damping_linear_z,
                  p.damping_linear_roll, p.damping_linear_pitch, p.damping_linear_yaw])
    d += np.array([p.damping_quadratic_x, p.damping_quadratic_y, p.damping_quadratic_z,
                   p.damping_quadratic_roll, p.damping_quadratic_pitch, p.damping_quadratic_yaw]) * np.abs(nu)
    # Fossen (2011) eq. 4.6, written out
    w, b = m * p.gravity, p.buoyancy
    xg, yg, zg, xb, yb, zb = p.cg_x, p.cg_y, p.cg_z, p.cb_x, p.cb_y, p.cb_z
    g = np.array(
        [
            (w - b) * st_,
            -(w - b) * ct * sf,
            -(w - b) * ct * cf,
            -(yg * w - yb * b) * ct * cf + (zg * w - zb * b) * ct * sf,
            (zg * w - zb * b) * st_ + (xg * w - xb * b) * ct * cf,
            -(xg * w - xb * b) * ct * sf - (yg * w - yb * b) * st_,
        ]
    )
    nu_dot = np.linalg.solve(m_rb + m_a, tau - (c_rb + c_a) @ nu - d * nu - g)
    return np.concatenate([r1 @ nu1 + v_c, r2 @ nu2, nu_dot])


def numpy_rk4_substeps(h: float, rk4_step: float) -> list[float]:
    """The sub-steps the FMU takes: full rk4_step steps, the last one shortened to land on h."""
    steps, done = [], 0.0
    while True:
        left = h - done
        if left <= rk4_step * (1.0 + 1e-9):
            steps.append(left)
            return steps
        steps.append(rk4_step)
        done += rk4_step


def numpy_step(x, u, v_c, p, h: float, rk4_step: float, substeps=None) -> np.ndarray:
    x = np.array(x, dtype=float)
    for dt in numpy_rk4_substeps(h, rk4_step) if substeps is None else substeps:
        k1 = numpy_xdot(x, u, v_c, p)
        k2 = numpy_xdot(x + 0.5 * dt * k1, u, v_c, p)
        k3 = numpy_xdot(x + 0.5 * dt * k2, u, v_c, p)
        k4 = numpy_xdot(x + dt * k3, u, v_c, p)
        x = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x


# ------------------------------------------------------------------------------------------
# FMU instances with a capturing logger
# ------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def unzipped(fmu_path):
    directory = extract(str(fmu_path))
    yield directory, read_model_description(str(fmu_path))
    shutil.rmtree(directory, ignore_errors=True)


@pytest.fixture(scope="module")
def me(fmu_path):
    with RawInstance(fmu_path, "ME") as inst:
        yield inst


@pytest.fixture(scope="module")
def cs(fmu_path):
    with RawInstance(fmu_path, "CS") as inst:
        yield inst


# ------------------------------------------------------------------------------------------
# Strategies
# ------------------------------------------------------------------------------------------



@st.composite
def vehicle_params(draw) -> VehicleParameters:
    base = draw(st.sampled_from([PRESETS["paper"], PRESETS["hydro"]]))
    changes = {
        "mass": draw(floats_in(5.0, 80.0)),
        "inertia_x": draw(floats_in(1.0, 10.0)),
        "inertia_y": draw(floats_in(1.0, 10.0)),
        "inertia_z": draw(floats_in(1.0, 10.0)),
        "cg_x": draw(floats_in(-0.05, 0.05)),
        "cg_y": draw(floats_in(-0.05, 0.05)),
        "cg_z": draw(floats_in(-0.05, 0.05)),
        "cb_z": draw(floats_in(-0.05, 0.05)),
        "buoyancy": draw(floats_in(0.0, 700.0)),
        "added_mass_y": draw(floats_in(0.0, 30.0)),
        "added_inertia_z": draw(floats_in(0.0, 2.0)),
        "damping_quadratic_x": draw(floats_in(0.0, 40.0)),
        "damping_linear_pitch": draw(floats_in(0.0, 5.0)),
        "thruster_radius_vertical": draw(floats_in(0.1, 0.5)),
        "thrust_max": draw(floats_in(1.0, 100.0)),
    }
    return base.replace(**changes)


_F = ode_function()
_X, _U, _VC, _PP = ca.SX.sym("x", 12), ca.SX.sym("u", 8), ca.SX.sym("v_c", 3), ca.SX.sym("p", len(PARAMETER_NAMES))
_JAC = ca.Function("odin_jacobian", [_X, _U, _VC, _PP], [ca.jacobian(_F(_X, _U, _VC, _PP), ca.vertcat(_X, _U, _VC, _PP))])



def _me_at(me: RawInstance, params, x, u, v_c) -> None:
    me.reset()
    me.initialize(params)
    assert me.dll.fmi2EnterContinuousTimeMode(me.c) == OK, me.log
    assert me.dll.fmi2SetTime(me.c, 1.5) == OK
    assert me.dll.fmi2SetContinuousStates(me.c, (ctypes.c_double * 12)(*x), 12) == OK, me.log
    assert me.set(INPUTS, np.concatenate([u, v_c])) == OK, me.log


# ------------------------------------------------------------------------------------------
# FMU = model
# ------------------------------------------------------------------------------------------


@SOME
@given(params=vehicle_params(), x=states, u=thrusts, v_c=currents)
def test_model_exchange_derivatives_equal_casadi(me, params, x, u, v_c):
    _me_at(me, params, x, u, v_c)
    dx = (ctypes.c_double * 12)()
    assert me.dll.fmi2GetDerivatives(me.c, dx, 12) == OK, me.log
    expected = np.array(_F(x, u, v_c, params.to_vector())).ravel()
    np.testing.assert_allclose(np.array(dx), expected, rtol=1e-10, atol=1e-10)
    # der(...) through fmi2GetReal is the same evaluation
    np.testing.assert_array_equal(me.get(DERS), np.array(dx))
    # and the independent numpy model agrees
    np.testing.assert_allclose(np.array(dx), numpy_xdot(x, u, v_c, params), rtol=1e-9, atol=1e-9)


@settings(max_examples=20, deadline=None)
@given(x=states, u=thrusts)
def test_model_exchange_states_set_by_value_are_continuous_states(me, x, u):
    """fmi2SetReal on the states in Event / Continuous-Time Mode acts as fmi2SetContinuousStates (CasADi does it)."""
    me.reset()
    me.initialize()
    assert me.set(STATE_NAMES, np.zeros(12) + 0.5) == OK, me.log  # Event Mode
    np.testing.assert_array_equal(me.get(STATE_NAMES), np.full(12, 0.5))
    assert me.dll.fmi2EnterContinuousTimeMode(me.c) == OK, me.log
    assert me.set([*STATE_NAMES, *THRUSTER_NAMES], np.concatenate([x, u])) == OK, me.log
    by_value = me.get(DERS)
    got = (ctypes.c_double * 12)()
    assert me.dll.fmi2GetContinuousStates(me.c, got, 12) == OK
    np.testing.assert_array_equal(np.array(got), x)
    assert me.dll.fmi2SetContinuousStates(me.c, (ctypes.c_double * 12)(*x), 12) == OK, me.log
    np.testing.assert_array_equal(me.get(DERS), by_value)
    np.testing.assert_allclose(by_value, numpy_xdot(x, u, np.zeros(3), PRESETS["paper"]), rtol=1e-9, atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(params=vehicle_params(), x=states, u=thrusts, v_c=currents)
def test_directional_derivatives_equal_casadi_jacobian(me, params, x, u, v_c):
    _me_at(me, params, x, u, v_c)
    knowns = list(STATE_NAMES) + INPUTS + list(PARAMETER_NAMES)
    unknowns = DERS + list(STATE_NAMES)
    n_k, n_u = len(knowns), len(unknowns)
    vk = (ctypes.c_uint * n_k)(*[me.vr[k] for k in knowns])
    vu = (ctypes.c_uint * n_u)(*[me.vr[k] for k in unknowns])
    fmu_jac = np.empty((n_u, n_k))
    for j in range(n_k):
        seed = np.zeros(n_k)
        seed[j] = 1.0
        out = (ctypes.c_double * n_u)()
        status = me.dll.fmi2GetDirectionalDerivative(me.c, vu, n_u, vk, n_k, (ctypes.c_double * n_k)(*seed), out)
        assert status == OK, me.log
        fmu_jac[:, j] = out
    jac = np.array(_JAC(x, u, v_c, params.to_vector()))
    scale = np.maximum(1.0, np.abs(jac))
    np.testing.assert_allclose(fmu_jac[:12] / scale, jac / scale, atol=1e-10)
    # outputs are the states: identity wrt the states, zero wrt everything else
    np.testing.assert_array_equal(fmu_jac[12:], np.eye(12, n_k))
    # a combined seed is the sum of columns
    seed = np.random.default_rng(0).normal(size=n_k)
    out = (ctypes.c_double * n_u)()
    assert me.dll.fmi2GetDirectionalDerivative(me.c, vu, n_u, vk, n_k, (ctypes.c_double * n_k)(*seed), out) == OK
    np.testing.assert_allclose(np.array(out)[:12], jac @ seed, rtol=1e-9, atol=1e-9)


@SOME
@given(params=vehicle_params(), x=states, u=thrusts, v_c=currents,
       h=floats_in(0.001, 0.08), rk4_step=floats_in(0.002, 0.02))
def test_cosimulation_step_equals_numpy_rk4(cs, params, x, u, v_c, h, rk4_step):
    cs.reset()
    cs.initialize(params, x0=x, rk4_step=rk4_step)
    assert cs.set(INPUTS, np.concatenate([u, v_c])) == OK, cs.log
    assert cs.dll.fmi2DoStep(cs.c, 0.0, h, 1) == OK, cs.log
    expected = numpy_step(x, u, v_c, params, h, rk4_step)
    np.testing.assert_allclose(cs.get(STATE_NAMES), expected, rtol=1e-10, atol=1e-11)
    assert cs.get(["time"])[0] == 0.0 + h


def test_last_substep_is_shortened_and_variable_steps_land_exactly(cs):
    params = PRESETS["hydro"]
    x0 = np.array([0.0, 0.0, 0.0, 0.3, -0.2, 0.1, 0.5, -0.4, 0.3, 1.5, -1.2, 2.0])
    u = np.array([30.0, -20.0, 10.0, 5.0, -8.0, 12.0, -3.0, 7.0])
    v_c = np.array([-0.1, 0.05, 0.0])
    cs.reset()
    cs.initialize(params, x0=x0, rk4_step=0.01)
    assert cs.set(INPUTS, np.concatenate([u, v_c])) == OK
    x_ref, t = x0, 0.0
    for h in (0.025, 0.013, 0.007, 0.05, 0.0301):
        assert cs.dll.fmi2DoStep(cs.c, t, h, 1) == OK, cs.log
        x_ref = numpy_step(x_ref, u, v_c, params, h, 0.01)
        t = t + h
        assert cs.get(["time"])[0] == t
    x_fmu = cs.get(STATE_NAMES)
    match = np.max(np.abs(x_fmu - x_ref))
    assert match < 1e-11
    # the comparison can tell sub-step schemes apart: equal sub-steps of the same count differ
    x_equal, t = x0, 0.0
    for h in (0.025, 0.013, 0.007, 0.05, 0.0301):
        n = len(numpy_rk4_substeps(h, 0.01))
        x_equal = numpy_step(x_equal, u, v_c, params, h, 0.01, substeps=[h / n] * n)
    assert np.max(np.abs(x_fmu - x_equal)) > 100 * max(match, 1e-14)


# ------------------------------------------------------------------------------------------
# FMI tooling: validation, simulation, FMU state
# ------------------------------------------------------------------------------------------


def test_fmpy_validation_reports_nothing(fmu_path):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu_path)) == []
    assert build.validate_fmu_file(fmu_path) == []


def test_validate_fmu_file_names_a_bad_file(tmp_path):
    missing = tmp_path / "nope.fmu"
    assert build.validate_fmu_file(missing) == [f"{missing}: no such file"]
    junk = tmp_path / "junk.fmu"
    junk.write_text("not a zip")
    (msg,) = build.validate_fmu_file(junk)
    assert str(junk) in msg and "ZIP" in msg
    empty_zip = tmp_path / "empty.fmu"
    with zipfile.ZipFile(empty_zip, "w"):
        pass
    assert build.validate_fmu_file(empty_zip)  # fmpy complains, without a traceback


def test_model_description_matches_the_model(unzipped):
    _, md = unzipped
    names = [v.name for v in md.modelVariables]
    # time stays implicit (FMI 2.0 section 2.2.7): FMI Library < 3.0 rejects a declared one without start
    assert names == [*STATE_NAMES, *DERS, *THRUSTER_NAMES, *CURRENT_NAMES, *PARAMETER_NAMES, "rk4_step"]
    assert not any(v.causality == "independent" for v in md.modelVariables)
    assert [v.valueReference for v in md.modelVariables] == list(range(1, len(names) + 1))
    # der(x) points at x; the structure indices are positions in ModelVariables
    assert [v.derivative.name for v in md.modelVariables if v.derivative is not None] == list(STATE_NAMES)
    assert [o.variable.name for o in md.outputs] == list(STATE_NAMES)
    assert [d.variable.name for d in md.derivatives] == DERS
    by_name = {v.name: v for v in md.modelVariables}
    paper = PRESETS["paper"]
    for name in PARAMETER_NAMES:
        v = by_name[name]
        assert (v.causality, v.variability) == ("parameter", "fixed")
        assert float(v.start) == getattr(paper, name)
        assert v.unit
    assert float(by_name["rk4_step"].start) == 0.01
    assert by_name["thrust_1"].unit == "N" and by_name["current_x"].unit == "m/s"
    assert md.modelExchange.providesDirectionalDerivative and md.coSimulation.canHandleVariableCommunicationStepSize
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert len(md.derivatives) == 12 and len(md.outputs) == 12


def test_start_values_are_the_values_after_initialization(cs, unzipped):
    _, md = unzipped
    cs.reset()
    cs.initialize()
    for v in md.modelVariables:
        if v.start is not None:
            assert cs.get([v.name])[0] == float(v.start), v.name


@pytest.mark.parametrize("fmi_type", ["ModelExchange", "CoSimulation"])
def test_simulate_fmu_runs(fmu_path, fmi_type):
    result = fmpy.simulate_fmu(
        str(fmu_path), fmi_type=fmi_type, stop_time=2.0, output_interval=0.05, relative_tolerance=1e-8,
        start_values={"thrust_1": 5.0, "thrust_5": -3.0, "current_x": -0.1, "r": 0.3},
        output=["x", "y", "z", "psi"],
    )
    assert result["time"][-1] == pytest.approx(2.0)
    reference = numpy_step(np.r_[np.zeros(11), 0.3], np.r_[5.0, 0, 0, 0, -3.0, 0, 0, 0], np.r_[-0.1, 0, 0],
                           PRESETS["paper"], 2.0, 0.01)
    final = np.array([result[k][-1] for k in ("x", "y", "z", "psi")])
    # CS: the same RK4 as the reference; ME: fmpy's CVode at rtol 1e-8
    tol = 1e-12 if fmi_type == "CoSimulation" else 1e-6
    np.testing.assert_allclose(final, reference[[0, 1, 2, 5]], rtol=tol, atol=tol)


def _step_n(inst: RawInstance, t0: float, n: int, h: float = 0.01) -> float:
    t = t0
    for _ in range(n):
        assert inst.dll.fmi2DoStep(inst.c, t, h, 0) == OK, inst.log
        t += h
    return t


def test_fmu_state_get_set_reproduces_steps_bit_exactly(cs):
    cs.reset()
    cs.initialize(PRESETS["hydro"], x0=np.r_[np.zeros(6), 0.3, 0.1, 0.0, 0.5, 0.0, -0.4])
    assert cs.set(INPUTS, np.r_[np.linspace(-20, 20, 8), -0.1, 0.0, 0.05]) == OK
    t = _step_n(cs, 0.0, 10)
    state = fmi2FMUstate()
    assert cs.dll.fmi2GetFMUstate(cs.c, ctypes.byref(state)) == OK
    t1 = _step_n(cs, t, 37, h=0.013)
    x1 = cs.get(["time", *STATE_NAMES])
    assert cs.dll.fmi2SetFMUstate(cs.c, state) == OK, cs.log
    assert cs.get(["time"])[0] == t
    assert _step_n(cs, t, 37, h=0.013) == t1
    np.testing.assert_array_equal(cs.get(["time", *STATE_NAMES]), x1)
    # serialize, then deserialize into a different instance
    size = ctypes.c_size_t()
    assert cs.dll.fmi2SerializedFMUstateSize(cs.c, state, ctypes.byref(size)) == OK
    blob = ctypes.create_string_buffer(size.value)
    assert cs.dll.fmi2SerializeFMUstate(cs.c, state, blob, size) == OK
    assert cs.dll.fmi2FreeFMUstate(cs.c, ctypes.byref(state)) == OK and not state.value
    with RawInstance(cs.path, "CS") as other:
        other.initialize()
        restored = fmi2FMUstate()
        assert other.dll.fmi2DeSerializeFMUstate(other.c, blob, size, ctypes.byref(restored)) == OK, other.log
        assert other.dll.fmi2SetFMUstate(other.c, restored) == OK, other.log
        assert _step_n(other, t, 37, h=0.013) == t1
        np.testing.assert_array_equal(other.get(["time", *STATE_NAMES]), x1)
        # the parameters came along too
        np.testing.assert_array_equal(other.get(PARAMETER_NAMES), PRESETS["hydro"].to_vector())
        # damaged bytes are refused with a reason
        bad = ctypes.create_string_buffer(blob.raw[:-8])
        assert other.dll.fmi2DeSerializeFMUstate(other.c, bad, size.value - 8, ctypes.byref(restored)) == ERROR
        assert "size" in other.log[-1] and "expected" in other.log[-1]
        forged = bytearray(blob.raw)
        forged[0:8] = b"NOTODIN!"
        forged_buf = ctypes.create_string_buffer(bytes(forged), len(forged))
        assert other.dll.fmi2DeSerializeFMUstate(other.c, forged_buf, size, ctypes.byref(restored)) == ERROR
        assert other.dll.fmi2FreeFMUstate(other.c, ctypes.byref(restored)) == OK


def _rss_bytes() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def test_instantiate_free_cycles_do_not_leak(cs):
    dll, md = cs.dll, cs.md
    guid = md.guid.encode()
    callbacks = cs.callbacks
    vr = (ctypes.c_uint * 1)(cs.vr["thrust_1"])
    one = (ctypes.c_double * 1)(1.0)

    def cycle(kind: int) -> None:
        c = dll.fmi2Instantiate(b"cycle", kind, guid, b"", ctypes.byref(callbacks), 0, 0)
        assert c
        assert dll.fmi2SetReal(c, vr, 1, one) == OK
        assert dll.fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) == OK
        assert dll.fmi2EnterInitializationMode(c) == OK
        assert dll.fmi2ExitInitializationMode(c) == OK
        if kind == 1:
            assert dll.fmi2DoStep(c, 0.0, 0.05, 1) == OK
        state = fmi2FMUstate()
        assert dll.fmi2GetFMUstate(c, ctypes.byref(state)) == OK
        assert dll.fmi2FreeFMUstate(c, ctypes.byref(state)) == OK
        dll.fmi2FreeInstance(c)

    for i in range(200):
        cycle(i % 2)
    # the exact check first: every block the FMU allocates through the callbacks is freed
    live: dict[int, int] = {}
    allocations = [0]
    libc = ctypes.CDLL(None)
    libc.calloc.restype, libc.calloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t, ctypes.c_size_t]
    libc.free.argtypes = [ctypes.c_void_p]

    def counting_calloc(n, size):
        p = libc.calloc(n, size)
        live[p] = n * size
        allocations[0] += 1
        return p

    def counting_free(p):
        live.pop(p, None)
        libc.free(p)

    counting = fmi2CallbackFunctions()
    counting.logger = cs.callbacks.logger
    counting.allocateMemory = type(cs.callbacks.allocateMemory)(counting_calloc)
    counting.freeMemory = type(cs.callbacks.freeMemory)(counting_free)
    callbacks = counting
    for i in range(50):
        cycle(i % 2)
    assert allocations[0] == 50 * 3  # instance, its name, the FMU state
    assert live == {}, f"{len(live)} blocks never freed"
    callbacks = cs.callbacks
    before = _rss_bytes()
    for i in range(1000):
        cycle(i % 2)
    growth = _rss_bytes() - before
    assert growth < 5 * 2**20, f"RSS grew by {growth / 2**20:.1f} MB over 1000 cycles"
    assert cs.log == []


# ------------------------------------------------------------------------------------------
# Robustness: every bad input is an fmi2Error with the variable named, never a crash
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name, value, expected",
    [
        ("mass", -1.0, 'fmi2SetReal: variable "mass" (vr=36) = -1 must be > 0'),
        ("mass", 0.0, 'variable "mass" (vr=36) = 0 must be > 0'),
        ("inertia_y", 0.0, '"inertia_y"'),
        ("damping_linear_x", -0.5, 'variable "damping_linear_x" (vr=54) = -0.5 must be >= 0'),
        ("damping_quadratic_yaw", -1.0, '"damping_quadratic_yaw"'),
        ("added_mass_z", -2.0, '"added_mass_z"'),
        ("rk4_step", 0.0, 'variable "rk4_step" (vr=69) = 0 must be > 0'),
        ("rk4_step", -0.01, '"rk4_step"'),
        ("thrust_max", 0.0, '"thrust_max"'),
        ("buoyancy", math.nan, 'variable "buoyancy" (vr=47) = nan is not finite'),
        ("cg_z", math.inf, '"cg_z" (vr=42) = inf is not finite'),
        ("theta", math.nan, '"theta"'),
    ],
)
def test_invalid_start_values_are_rejected_with_the_variable_named(cs, name, value, expected):
    cs.reset()
    assert cs.set([name], [value]) == ERROR
    assert any(expected in line for line in cs.log), cs.log
    # the rejected value was not stored: initialization goes through with the default
    cs.initialize()
    default = {v.name: v.start for v in cs.md.modelVariables}[name]
    assert cs.get([name])[0] == float(default)


def test_nan_input_is_rejected_and_the_call_has_no_effect(cs):
    cs.reset()
    cs.initialize()
    assert cs.set(["thrust_1", "thrust_3"], [1.0, math.nan]) == ERROR
    assert 'fmi2SetReal: variable "thrust_3" (vr=27) = nan is not finite' in cs.log[-1]
    assert cs.get(["thrust_1", "thrust_3"]).tolist() == [0.0, 0.0]
    assert cs.set(["current_y"], [-math.inf]) == ERROR and '"current_y"' in cs.log[-1]
    # the instance is still usable
    assert cs.dll.fmi2DoStep(cs.c, 0.0, 0.01, 1) == OK


@pytest.mark.parametrize(
    "call, expected",
    [
        (lambda i: i.dll.fmi2DoStep(i.c, 0.0, 0.01, 1),
         "fmi2DoStep: not allowed in state Instantiated (allowed in: StepComplete)"),
        (lambda i: i.dll.fmi2ExitInitializationMode(i.c), "fmi2ExitInitializationMode: not allowed in state Instantiated"),
        (lambda i: i.dll.fmi2GetReal(i.c, (ctypes.c_uint * 1)(1), 1, (ctypes.c_double * 1)()),
         "fmi2GetReal: not allowed in state Instantiated"),
        (lambda i: i.dll.fmi2Terminate(i.c), "fmi2Terminate: not allowed in state Instantiated"),
    ],
)
def test_calls_out_of_sequence_are_rejected(cs, call, expected):
    cs.reset()
    assert call(cs) == ERROR
    assert expected in cs.log[-1]


def test_fixed_parameters_cannot_change_after_initialization(cs):
    cs.reset()
    cs.initialize()
    assert cs.set(["mass"], [40.0]) == ERROR
    assert 'fmi2SetReal: variable "mass" (vr=36) is a fixed parameter' in cs.log[-1]
    assert "state StepComplete" in cs.log[-1]
    assert cs.set(["x"], [1.0]) == ERROR and '"x" (vr=1) is a state' in cs.log[-1]
    assert cs.set(["der(u)"], [1.0]) == ERROR and '"der(u)"' in cs.log[-1]
    assert cs.set(["time"], [1.0]) == ERROR and "independent" in cs.log[-1]


def test_bad_arguments_are_rejected(cs, me):
    cs.reset()
    cs.initialize()
    out = (ctypes.c_double * 1)()
    assert cs.dll.fmi2GetReal(cs.c, (ctypes.c_uint * 1)(999), 1, out) == ERROR
    assert "unknown value reference vr=999" in cs.log[-1]
    for h, text in ((0.0, "= 0 must be finite and > 0"), (-0.01, "-0.01"), (math.nan, "nan")):
        assert cs.dll.fmi2DoStep(cs.c, 0.0, h, 1) == ERROR
        assert "fmi2DoStep: communicationStepSize" in cs.log[-1] and text in cs.log[-1]
    assert cs.dll.fmi2DoStep(cs.c, 0.5, 0.01, 1) == ERROR
    assert "currentCommunicationPoint = 0.5 does not match the FMU time 0" in cs.log[-1]
    set_time = cs.dll.fmi2SetTime  # not loaded by FMU2Slave: give the argument types here
    set_time.argtypes, set_time.restype = [ctypes.c_void_p, ctypes.c_double], ctypes.c_int
    assert set_time(cs.c, 1.0) == ERROR and "fmi2SetTime: not allowed in state StepComplete" in cs.log[-1]
    cs.reset()
    assert cs.dll.fmi2EnterInitializationMode(cs.c) == OK
    get_states = cs.dll.fmi2GetContinuousStates
    get_states.argtypes, get_states.restype = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t], ctypes.c_int
    assert get_states(cs.c, (ctypes.c_double * 12)(), 12) == ERROR
    assert "fmi2GetContinuousStates: only available in Model Exchange; this instance is Co-Simulation" in cs.log[-1]
    assert cs.dll.fmi2GetReal(cs.c, None, 1, out) == ERROR and 'argument "vr" is NULL' in cs.log[-1]
    # Model Exchange
    me.reset()
    me.initialize()
    do_step = me.dll.fmi2DoStep  # not loaded by FMU2Model
    do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    assert do_step(me.c, 0.0, 0.01, 1) == ERROR  # ME instance: DoStep is not in its state machine
    assert "fmi2DoStep" in me.log[-1]
    assert me.dll.fmi2SetContinuousStates(me.c, (ctypes.c_double * 12)(), 12) == ERROR
    assert "not allowed in state EventMode" in me.log[-1]
    assert me.set(["w"], [math.nan]) == ERROR and 'variable "w" (vr=9) = nan is not finite' in me.log[-1]
    assert me.dll.fmi2EnterContinuousTimeMode(me.c) == OK
    x = (ctypes.c_double * 12)(*([0.0] * 7 + [math.nan] + [0.0] * 4))
    assert me.dll.fmi2SetContinuousStates(me.c, x, 12) == ERROR
    assert 'state "v" (vr=8) = nan is not finite' in me.log[-1]
    assert me.dll.fmi2GetDerivatives(me.c, (ctypes.c_double * 12)(), 11) == ERROR and "nx = 11" in me.log[-1]
    assert me.dll.fmi2GetEventIndicators(me.c, (ctypes.c_double * 1)(), 1) == ERROR and "ni = 1" in me.log[-1]
    assert me.dll.fmi2GetEventIndicators(me.c, None, 0) == OK
    info = fmi2EventInfo()
    assert me.dll.fmi2EnterEventMode(me.c) == OK and me.dll.fmi2NewDiscreteStates(me.c, ctypes.byref(info)) == OK
    assert not info.newDiscreteStatesNeeded and not info.nextEventTimeDefined


def test_inconsistent_mass_matrix_is_rejected_at_initialization(cs):
    cs.reset()
    # a centre of gravity 1 m off-centre needs far more inertia than 1 kg m2
    assert cs.set(["cg_x", "inertia_y", "inertia_z"], [1.0, 1.0, 1.0]) == OK
    assert cs.dll.fmi2SetupExperiment(cs.c, 0, 0.0, 0.0, 0, 0.0) == OK
    assert cs.dll.fmi2EnterInitializationMode(cs.c) == OK
    assert cs.dll.fmi2ExitInitializationMode(cs.c) == ERROR
    assert "mass matrix" in cs.log[-1] and "not positive definite" in cs.log[-1]


def test_non_finite_state_after_a_step_is_an_error_and_recoverable(cs):
    cs.reset()
    # a huge velocity with quadratic damping overflows to inf within the step
    cs.initialize(PRESETS["hydro"], x0=np.r_[np.zeros(6), 1e200, np.zeros(5)])
    saved = fmi2FMUstate()
    assert cs.dll.fmi2GetFMUstate(cs.c, ctypes.byref(saved)) == OK
    assert cs.dll.fmi2DoStep(cs.c, 0.0, 0.01, 1) == ERROR
    message = cs.log[-1]
    assert message.startswith("fmi2DoStep: ") and "is not finite" in message and "state Error" in message
    assert any(f'"{n}"' in message for n in STATE_NAMES)
    # the last valid values are kept, and the instance refuses to go on ...
    assert cs.get(["time", "u"]).tolist() == [0.0, 1e200]
    assert cs.dll.fmi2DoStep(cs.c, 0.0, 0.01, 1) == ERROR
    assert "not allowed in state Error" in cs.log[-1]
    # ... until a valid state is set back
    assert cs.set(["u"], [1.0]) == ERROR
    assert cs.dll.fmi2SetFMUstate(cs.c, saved) == OK
    assert cs.dll.fmi2FreeFMUstate(cs.c, ctypes.byref(saved)) == OK
    assert cs.dll.fmi2Reset(cs.c) == OK


def test_instantiate_refuses_a_wrong_guid_or_type(cs):
    log = []
    callbacks = fmi2_callbacks(log)
    assert not cs.dll.fmi2Instantiate(b"x", 1, b"{wrong}", b"", ctypes.byref(callbacks), 0, 0)
    assert 'GUID "{wrong}" does not match' in log[-1]
    assert not cs.dll.fmi2Instantiate(b"x", 7, cs.md.guid.encode(), b"", ctypes.byref(callbacks), 0, 0)
    assert "fmuType = 7" in log[-1]
    assert not cs.dll.fmi2Instantiate(b"", 1, cs.md.guid.encode(), b"", ctypes.byref(callbacks), 0, 0)
    assert "instanceName" in log[-1]
    assert not cs.dll.fmi2Instantiate(b"x", 1, cs.md.guid.encode(), b"", None, 0, 0)


def test_debug_logging_categories(cs):
    cs.reset()
    cats = (ctypes.c_char_p * 1)(b"logCalls")
    assert cs.dll.fmi2SetDebugLogging(cs.c, 1, 1, cats) == OK
    cs.initialize()
    assert cs.dll.fmi2DoStep(cs.c, 0.0, 0.01, 1) == OK
    assert any(line.startswith("fmi2DoStep: t = 0") for line in cs.log)
    bad = (ctypes.c_char_p * 1)(b"logEverything")
    assert cs.dll.fmi2SetDebugLogging(cs.c, 1, 1, bad) == ERROR
    assert 'unknown log category "logEverything"' in cs.log[-1]
    assert cs.dll.fmi2SetDebugLogging(cs.c, 0, 0, None) == OK


# ------------------------------------------------------------------------------------------
# Build
# ------------------------------------------------------------------------------------------


def test_fmu_contents_and_rebuild_from_sources(fmu_path, tmp_path):
    with zipfile.ZipFile(fmu_path) as zf:
        names = set(zf.namelist())
        zf.extractall(tmp_path / "fmu")
    assert {"modelDescription.xml", "binaries/linux64/ODIN.so", "sources/buildDescription.xml",
            "sources/fmi2Functions.h", "sources/odin_casadi.c", "sources/config.h"} <= names
    (config,) = fmpy.model_description.read_build_description(str(fmu_path), validate=True)
    sources = config.sourceFileSets[0].sourceFiles
    assert set(sources) <= {n.removeprefix("sources/") for n in names}
    # the sources alone are enough to rebuild the binary (what fmpy / OpenModelica do)
    src = tmp_path / "fmu" / "sources"
    lib = tmp_path / "fmu" / "binaries" / "linux64" / "ODIN.so"
    lib.unlink()
    subprocess.run(["cc", "-O1", "-fPIC", "-shared", "-o", str(lib), *[str(src / s) for s in sources], "-lm"],
                   check=True, cwd=src, capture_output=True)
    with RawInstance(zip_fmu(tmp_path / "fmu", tmp_path / "rebuilt.fmu"), "CS") as inst:
        inst.initialize()
        assert inst.dll.fmi2DoStep(inst.c, 0.0, 0.01, 1) == OK


@pytest.mark.slow  # an FMU build
def test_build_is_cached_and_atomic(tmp_path, monkeypatch):
    out = tmp_path / "sub" / "ODIN.fmu"
    path = build.build_fmu(out)
    assert path == out.resolve() and out.is_file()
    stamp = out.with_name("ODIN.fmu.stamp")
    assert stamp.read_text().strip() == build.sources_digest()
    mtime = out.stat().st_mtime_ns
    assert build.build_fmu(out) == path and out.stat().st_mtime_ns == mtime  # up to date: no rebuild
    # a failing build leaves the previous FMU and no temporary files behind
    monkeypatch.setenv("CC", "definitely-not-a-compiler")
    with pytest.raises(FMUError, match="no C compiler"):
        build.build_fmu(out, force=True)
    assert out.stat().st_mtime_ns == mtime
    assert sorted(p.name for p in out.parent.iterdir()) == ["ODIN.fmu", "ODIN.fmu.stamp"]
    with pytest.raises(InputError, match="must end in .fmu"):
        build.build_fmu(tmp_path / "ODIN.zip")


def test_a_failing_compiler_is_named_and_its_stderr_quoted(tmp_path, monkeypatch):
    """$CC is split as shell words; a failing compiler's exit code and standard error reach the FMUError."""
    cc = tmp_path / "broken-cc"
    cc.write_text("#!/bin/sh\necho \"broken-cc: refusing $1\" >&2\nexit 3\n")
    cc.chmod(0o755)
    monkeypatch.setenv("CC", f"{cc} -O1")
    with pytest.raises(FMUError, match=r"(?s)the C compiler '.*broken-cc' failed with exit code 3 compiling the FMU "
                                       r"\(.*broken-cc -O1 -O2 .*\):\nbroken-cc: refusing -O1"):
        build.build_fmu(tmp_path / "ODIN.fmu", force=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken-cc"]  # nothing left behind


def test_a_compiler_that_hangs_is_stopped_and_named(monkeypatch):
    monkeypatch.setenv("CC", "sleep")
    with pytest.raises(CompilerError, match=r"the C compiler 'sleep' did not finish compiling a probe within 0.2 s"):
        run_compiler(["5"], what="compiling a probe", timeout=0.2)


def test_generated_config_h_matches_the_model(tmp_path):
    """config.h is written from the Python model: compiled, its enum and check table agree with it."""
    _codegen.generate_config(tmp_path)
    probe = tmp_path / "probe.c"
    probe.write_text(
        "#include <stdio.h>\n#include \"config.h\"\n"
        "#define POSITIVE 1\n#define NONNEGATIVE 2\n#define ANY 0\n"
        "int main(void) {\n"
        "#define ODIN_X(name) printf(\"%s %d\\n\", #name, (int)vr_##name);\n"
        "    ODIN_STATES(ODIN_X) ODIN_THRUSTERS(ODIN_X) ODIN_CURRENTS(ODIN_X)\n"
        "#undef ODIN_X\n"
        "#define ODIN_X(name, check) printf(\"%s %d %d\\n\", #name, (int)vr_##name, check);\n"
        "    ODIN_PARAMETERS(ODIN_X)\n"
        "#undef ODIN_X\n"
        "    printf(\"rk4_step %d\\nn %d\\n\", (int)vr_rk4_step, (int)ODIN_N_VARIABLES);\n"
        "    return 0;\n}\n"
    )
    exe = tmp_path / "probe"
    subprocess.run(["cc", "-std=c99", "-o", str(exe), str(probe)], check=True, cwd=tmp_path, capture_output=True)
    rows = [line.split() for line in subprocess.run([str(exe)], check=True, capture_output=True, text=True).stdout.splitlines()]
    by_vr = {v.name: v for v in _codegen.variables()}
    checks = {"POSITIVE": 1, "NONNEGATIVE": 2, "ANY": 0}
    printed = [r[0] for r in rows[:-1]]
    assert printed == [*STATE_NAMES, *THRUSTER_NAMES, *CURRENT_NAMES, *PARAMETER_NAMES, "rk4_step"]
    for row in rows[:-1]:
        assert int(row[1]) == by_vr[row[0]].vr, row
    for row in rows[len(STATE_NAMES) + len(THRUSTER_NAMES) + len(CURRENT_NAMES):-2]:
        meta = {f.name: f.metadata for f in dataclasses.fields(VehicleParameters)}[row[0]]
        expected = "POSITIVE" if meta["positive"] else "NONNEGATIVE" if meta["nonnegative"] else "ANY"
        assert int(row[2]) == checks[expected], row
    assert rows[-1] == ["n", str(len(by_vr))]


def test_sources_and_default_path_of_a_checkout_and_of_an_installed_package(tmp_path, monkeypatch):
    checkout = build.sources_dir()
    assert checkout == build._CHECKOUT_SOURCES and build.default_fmu_path() == build._REPO_ROOT / "build/fmu/ODIN.fmu"
    digest = build.sources_digest()
    # an installed wheel: the same files as package data, the FMU in the user cache
    installed = tmp_path / "site-packages" / "odin_cosim" / "fmu" / "csrc"
    shutil.copytree(checkout, installed)
    monkeypatch.setattr(build, "_CHECKOUT_SOURCES", tmp_path / "no-checkout")
    monkeypatch.setattr(build, "_INSTALLED_SOURCES", installed)
    assert build.sources_dir() == installed
    assert build.sources_digest() == digest  # where the package lives does not change the GUID
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    assert build.default_fmu_path() == tmp_path / "cache" / "odin-cosim" / "ODIN.fmu"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/cache")  # not absolute: ignored, as the XDG spec says
    assert build.default_fmu_path() == Path.home() / ".cache" / "odin-cosim" / "ODIN.fmu"
    monkeypatch.setattr(build, "_INSTALLED_SOURCES", tmp_path / "nothing")
    with pytest.raises(FMUError, match="C sources are missing"):
        build.sources_dir()
