"""The fmpy wrapper Plant used by the co-simulation master."""

from __future__ import annotations

import gc
import logging
import math
import os
import re
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from odin_cosim.errors import FMUError, InputError
from odin_cosim.fmu import Plant, SavedState
from odin_cosim.model.dynamics import ode_function, rk4_function
from odin_cosim.model.parameters import PRESETS, VehicleParameters

HYDRO = PRESETS["hydro"]
X0 = np.array([1.0, -2.0, 0.5, 0.1, -0.05, 0.3, 0.2, 0.0, -0.1, 0.0, 0.1, -0.2])
U = np.array([12.0, -8.0, 5.0, 3.0, -40.0, 6.0, -2.0, 9.0])  # thrust_5 beyond the hydro limit
V_C = np.array([-0.1, 0.02, 0.0])

_RK4 = rk4_function(ode_function(), 8)


def casadi_trajectory(params: VehicleParameters, x0, u, v_c, h: float, n: int) -> np.ndarray:
    x = ca.DM(x0)
    p = params.to_vector()
    for _ in range(n):
        x = _RK4(x, u, v_c, p, h)
    return np.array(x).ravel()


@pytest.fixture()
def plant(fmu_path):
    with Plant(fmu_path, HYDRO, initial_state=X0) as p:
        yield p


def test_plant_follows_the_casadi_rk4(plant):
    plant.set_current(V_C)
    plant.set_thrust(U)
    for _ in range(50):
        plant.step(0.01)
    expected = casadi_trajectory(HYDRO, X0, U, V_C, 0.01, 50)
    np.testing.assert_allclose(plant.state, expected, rtol=1e-10, atol=1e-12)
    assert plant.time == pytest.approx(0.5, abs=1e-15)


def test_thrust_is_saturated_in_the_plant(plant):
    plant.set_thrust(U)
    plant.step(0.1)
    saturated = plant.state
    plant.reset()
    plant.set_thrust(np.clip(U, -HYDRO.thrust_max, HYDRO.thrust_max))
    plant.step(0.1)
    np.testing.assert_array_equal(plant.state, saturated)


def test_state_is_a_fresh_copy_and_time_is_exact(plant):
    s = plant.state
    s[:] = 99.0
    np.testing.assert_array_equal(plant.state, X0)
    t = 0.0
    for h in (0.01, 0.003, 0.05, 0.0171):
        plant.step(h)
        t += h
        assert plant.time == t
    assert plant.state.shape == (12,) and plant.state.dtype == np.float64


def test_reset_reinitializes(plant):
    plant.set_thrust(U)
    for _ in range(20):
        plant.step(0.01)
    first = plant.state
    plant.reset()
    assert plant.time == 0.0
    np.testing.assert_array_equal(plant.state, X0)
    plant.set_thrust(U)
    for _ in range(20):
        plant.step(0.01)
    np.testing.assert_array_equal(plant.state, first)
    # new state and new parameters
    x1 = np.zeros(12)
    x1[6] = 0.5
    plant.reset(x1, PRESETS["paper"])
    assert plant.params == PRESETS["paper"]
    np.testing.assert_array_equal(plant.state, x1)
    plant.step(1.0)  # paper: no damping, so surge speed is kept
    assert plant.state[6] == pytest.approx(0.5, abs=1e-15)
    assert plant.state[0] == pytest.approx(0.5, abs=1e-12)


def test_save_and_restore_state_bit_exactly(plant):
    plant.set_current(V_C)
    plant.set_thrust(U)
    for _ in range(7):
        plant.step(0.01)
    token = plant.save_state()
    assert isinstance(token, SavedState) and token.time == plant.time
    for _ in range(30):
        plant.step(0.013)
    after, t_after = plant.state, plant.time
    plant.restore_state(token)
    assert plant.time == token.time
    for _ in range(30):
        plant.step(0.013)
    np.testing.assert_array_equal(plant.state, after)
    assert plant.time == t_after
    plant.discard_state(token)
    with pytest.raises(InputError, match="not a live saved state"):
        plant.restore_state(token)


def test_serialize_into_another_plant(plant, fmu_path):
    plant.set_current(V_C)
    plant.set_thrust(U)
    for _ in range(9):
        plant.step(0.01)
    blob = plant.serialize_state()
    assert isinstance(blob, bytes) and len(blob) > 100
    t = plant.time
    for _ in range(25):
        plant.step(0.01)
    with Plant(fmu_path) as other:  # paper parameters: the blob brings hydro's along
        other.deserialize_state(blob)
        assert other.time == t
        for _ in range(25):
            other.step(0.01)
        np.testing.assert_array_equal(other.state, plant.state)
        with pytest.raises(FMUError, match="fmi2DeSerializeFMUstate.*size = 10 bytes"):
            other.deserialize_state(blob[:10])


def test_nan_thrust_is_an_fmu_error_naming_the_thruster(plant):
    u = U.copy()
    u[3] = math.nan
    with pytest.raises(FMUError, match=r'variable "thrust_4" \(vr=28\) = nan is not finite'):
        plant.set_thrust(u)
    plant.step(0.01)  # rejected values change nothing: the plant goes on
    with pytest.raises(InputError, match="8 entries"):
        plant.set_thrust(np.zeros(7))
    with pytest.raises(FMUError, match='"current_z"'):
        plant.set_current([0.0, 0.0, math.inf])


def test_invalid_parameters_are_reported_by_the_fmu(fmu_path):
    params = VehicleParameters()
    object.__setattr__(params, "mass", -1.0)  # forged past the dataclass validation
    with pytest.raises(FMUError, match=r'fmi2SetReal: variable "mass" \(vr=36\) = -1 must be > 0'):
        Plant(fmu_path, params)
    with pytest.raises(InputError, match="rk4_step"):
        Plant(fmu_path, rk4_step=0.0)
    with pytest.raises(InputError, match="initial_state"):
        Plant(fmu_path, initial_state=np.zeros(11))


def test_bad_step_sizes(plant):
    for h in (0.0, -0.01, math.nan, math.inf):
        with pytest.raises(InputError, match="step size"):
            plant.step(h)


def test_divergence_is_an_fmu_error_and_recoverable(fmu_path, caplog):
    x0 = np.zeros(12)
    x0[6] = 1e200  # quadratic damping overflows
    with Plant(fmu_path, HYDRO, initial_state=x0) as plant:
        token = plant.save_state()
        with caplog.at_level(logging.ERROR, logger="odin_cosim.fmu.plant"):
            with pytest.raises(FMUError, match=r"fmi2DoStep returned Error at t=0\.0: fmi2DoStep: .* is not finite"):
                plant.step(0.01)
        assert any("is not finite" in r.getMessage() for r in caplog.records)
        with pytest.raises(FMUError, match="not allowed in state Error"):
            plant.step(0.01)
        plant.restore_state(token)
        plant.reset(np.zeros(12))
        plant.step(0.01)
        np.testing.assert_array_equal(plant.state, np.zeros(12))


def test_close_is_idempotent_and_final(fmu_path):
    plant = Plant(fmu_path)
    token = plant.save_state()
    plant.close()
    plant.close()
    assert plant.closed
    with pytest.raises(FMUError, match="closed"):
        plant.step(0.01)
    with pytest.raises(FMUError, match="closed"):
        plant.reset()
    del token


def test_default_fmu_path_and_logger(fmu_path):
    log = logging.getLogger("test-plant")
    with Plant(logger=log) as plant:
        assert plant.fmu_path == fmu_path
        plant.step(0.01)
    with pytest.raises(InputError, match="logger"):
        Plant(fmu_path, logger=print)


def test_unclosed_plant_is_released_when_collected(fmu_path):
    plant = Plant(fmu_path)
    resources = plant._instance._resources
    unzipped = Path(resources.unzipdir)
    assert unzipped.is_dir() and not resources.owns_unzipdir  # the process's one extraction of this FMU
    del plant
    gc.collect()
    assert resources.component is None  # the instance was freed
    with Plant(fmu_path) as again:  # the next plant of the same file loads from the same folder
        assert Path(again._instance._resources.unzipdir) == unzipped


def test_the_fmus_extraction_and_model_description_are_made_once_per_file_version(fmu_path, tmp_path):
    import shutil

    from odin_cosim.fmu.instance import model_description, shared_unzipped

    copy = tmp_path / "ODIN.fmu"
    shutil.copyfile(fmu_path, copy)
    first, md = shared_unzipped(copy), model_description(copy)
    assert shared_unzipped(copy) == first and model_description(copy) is md
    shutil.rmtree(first)  # a folder removed by hand is extracted again
    assert shared_unzipped(copy).is_dir()
    os.utime(copy, ns=(1, 1))  # another version of the file: read and extracted anew
    assert model_description(copy) is not md and shared_unzipped(copy) != first


def _rss_bytes() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def test_plant_open_close_cycles_do_not_leak(fmu_path):
    def cycle():
        with Plant(fmu_path, HYDRO) as plant:
            plant.set_thrust(U)
            plant.step(0.05)
            plant.save_state()

    for _ in range(20):
        cycle()
    before = _rss_bytes()
    for _ in range(150):
        cycle()
    growth = _rss_bytes() - before
    assert growth < 5 * 2**20, f"RSS grew by {growth / 2**20:.1f} MB over 150 plants"


def test_instance_layer_checks_status_and_quotes_the_log(fmu_path, caplog):
    """The layer under Plant and FMULinearizer: one log capture, one status check, for both interfaces."""
    from odin_cosim.fmu.instance import CO_SIMULATION, MODEL_EXCHANGE, FMUInstance

    log = logging.getLogger("test-instance")
    for interface in (CO_SIMULATION, MODEL_EXCHANGE):
        with FMUInstance(fmu_path, interface, logger=log) as inst:
            assert inst.capabilities.modelIdentifier == "ODIN"
            with caplog.at_level(logging.ERROR, logger="test-instance"):
                with pytest.raises(FMUError, match=r"fmi2ExitInitializationMode returned Error: "
                                                   r"fmi2ExitInitializationMode: not allowed in state Instantiated"):
                    inst.call("fmi2ExitInitializationMode")
            assert any("not allowed in state Instantiated" in r.getMessage() for r in caplog.records)
            assert inst.sink.messages == []  # quoted once, then forgotten
            with pytest.raises(FMUError, match="'thrust_9' is missing"):
                inst.value_references(["thrust_1", "thrust_9"], "thrust input")
        assert inst.closed
        with pytest.raises(FMUError, match="closed"):
            inst.call("fmi2Reset")
    with pytest.raises(InputError, match="interface"):
        FMUInstance(fmu_path, "Scheduled")


def _advanced(path, fmi_version: int, x0, in_c: bool, n: int = 10):
    """(steps made, error text, rows, time) of one ``advance`` over ``n`` steps, made by the loop in C or in Python."""
    with Plant(path, HYDRO, initial_state=x0, fmi_version=fmi_version) as plant:
        assert plant._loop is not None  # the loop in C was built and found the FMU's functions
        if not in_c:
            plant._loop = None
        plant.set_current(V_C)
        plant.set_thrust(np.clip(U, -HYDRO.thrust_max, HYDRO.thrust_max))
        rows = np.full((n, 12), -1.0)
        made, error = plant.advance(0.01, rows)
        return made, None if error is None else str(error), rows, plant.time


@pytest.mark.parametrize("fmi_version", [2, 3])
def test_the_stepping_loop_in_c_makes_the_python_loops_steps(fmu_path, fmi_version):
    from odin_cosim.fmu.build import ensure_fmu

    path = fmu_path if fmi_version == 2 else ensure_fmu(3)
    made, error, rows, time = _advanced(path, fmi_version, X0, in_c=True)
    assert (made, error) == (10, None)
    expected = _advanced(path, fmi_version, X0, in_c=False)
    np.testing.assert_array_equal(rows, expected[2])  # the same calls: the same floats
    assert time == expected[3]


def test_a_step_that_fails_inside_the_loop_in_c_ends_the_period_as_in_python(fmu_path):
    x0 = np.zeros(12)
    x0[6] = 1e3  # quadratic damping: the third step's state is not finite
    made, error, rows, time = _advanced(fmu_path, 2, x0, in_c=True)
    assert made == 2 and time == 0.02
    assert re.match(r'fmi2DoStep returned Error at t=0\.02: fmi2DoStep: "x" \(vr=1\) = -?nan is not finite', error)
    assert (rows[2:] == -1.0).all() and np.isfinite(rows[:2]).all()  # the rows of the steps made, no other
    python = _advanced(fmu_path, 2, x0, in_c=False)
    assert (python[0], python[1], python[3]) == (made, error, time)
    np.testing.assert_array_equal(python[2], rows)
