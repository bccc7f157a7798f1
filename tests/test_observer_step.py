"""The disturbance observer's RK4 step as generated C through ctypes gives CasADi's numbers bit for bit; a run names
the BLASFEO its fast solver ran on."""

from __future__ import annotations

import numpy as np

from odin_cosim.control import estimator


def test_the_compiled_observer_step_is_bit_identical_to_the_sx_function():
    step = estimator._observer_step()
    assert isinstance(step, estimator._CStep)  # a C compiler is part of the project's environment
    reference = estimator._step()
    rng = np.random.default_rng(29)
    size = reference.nnz_in(0)
    for _ in range(200):
        packed = rng.normal(size=size) * rng.choice([0.1, 1.0, 30.0], size=size)
        packed[-1] = 0.1  # the period
        expected = np.asarray(reference(packed), dtype=float).ravel()
        got = step(packed)
        assert got.shape == (12,) and np.array_equal(got, expected)
    first = step(packed)
    first[:] = np.nan  # each call returns its own array
    assert np.array_equal(step(packed), expected)


def test_a_run_names_its_blasfeo_in_its_metrics(fmu_path):
    """metrics.json's ``blasfeo``: the kernels this process's fast solver loaded; None for IPOPT's runs."""
    from odin_cosim.control.blasfeo import blasfeo_choice
    from odin_cosim.cosim.master import run_scenario
    from odin_cosim.scenario import load_scenario

    scenario = load_scenario("paper-xy")
    short = scenario.replace(duration=1.0)
    assert run_scenario(short).metrics["blasfeo"] == blasfeo_choice().kernel
    ipopt = short.replace(controller=short.controller.replace(solver="ipopt"))
    assert run_scenario(ipopt).metrics["blasfeo"] is None
