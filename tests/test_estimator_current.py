"""The EKF estimates the current's drift when the scenario's water drifts (the DVL reads through the water).

Without the current as states the filter trusted its own dead reckoning, which lacks the drift: with poor
navigation under a drifting current its position error reached 1.9 m (seed 2 below) while its covariance said
0.15-0.2 m.
"""

from __future__ import annotations

import numpy as np
import pytest

from odin_cosim.control.estimator import EstimatorSettings, ExtendedKalmanFilter
from odin_cosim.cosim.master import run_scenario
from odin_cosim.model.parameters import PRESETS
from odin_cosim.scenario.definition import load_scenario
from odin_cosim.world import build_world
from odin_cosim.world.world import estimator_settings


def _drifting(seed: int, sigma: float = 0.1, duration: float = 20.0) -> dict:
    return {
        "name": "short-drift", "duration": duration,
        "path": {"waypoints": [[0, 0, 0], [6, 0, 0]], "speed": 0.3},
        "current": {"velocity": [0.0, -0.1, 0.0]},
        "navigation": {"preset": "poor", "seed": seed},
        "disturbance": {"current_sigma_mps": sigma, "current_time_constant_s": 20.0, "seed": seed},
    }  # fmt: skip


def test_the_current_states_are_there_only_when_asked_for():
    plain = ExtendedKalmanFilter(PRESETS["paper"], 0.1, np.zeros(12))
    assert plain.z.shape == (18,) and plain.p.shape == (18, 18)
    assert np.array_equal(plain.current_deviation, np.zeros(3))
    assert np.array_equal(EstimatorSettings().process_noise(), EstimatorSettings().process_noise(0.1))
    settings = EstimatorSettings(estimate_current=True, current_sigma_mps=0.1, current_time_constant_s=20.0)
    drifting = ExtendedKalmanFilter(PRESETS["paper"], 0.1, np.zeros(12), settings=settings)
    assert drifting.z.shape == (21,) and drifting.p.shape == (21, 21)
    a = np.exp(-0.1 / 20.0)
    assert np.allclose(np.diag(settings.process_noise(0.1))[18:], 0.01 * (1 - a * a))
    assert np.allclose(np.diag(drifting.p)[18:], 0.01)
    # Still in the water (the DVL reads 0) while the fixes move sideways at 0.1 m/s: a current the model lacks.
    for f in (plain, drifting):
        f.commanded(np.zeros(8))
        for k in range(1, 301):
            f.predict()
            f.update([6, 7, 8], [0.0, 0.0, 0.0], [0.02] * 3)
            if k % 10 == 0:
                f.update([0, 1, 2], [0.0, -0.01 * k, 0.0], [0.1] * 3)
    assert drifting.current_deviation[1] == pytest.approx(-0.1, abs=0.02)
    assert abs(drifting.state[1] + 3.0) < 0.15
    assert abs(plain.state[1] + 3.0) > 0.3  # the old filter lags: it believes its dead reckoning


@pytest.mark.parametrize("change", [{"current_sigma_mps": 0.0}, {"current_time_constant_s": -1.0}])
def test_bad_current_tuning_is_refused(change):
    with pytest.raises(ValueError, match=next(iter(change))):
        ExtendedKalmanFilter(PRESETS["paper"], 0.1, np.zeros(12),
                             settings=EstimatorSettings(estimate_current=True, **change))


def test_the_filter_knows_that_the_water_drifts_but_not_how_much():
    strong, weak = load_scenario(_drifting(1, sigma=0.3)), load_scenario(_drifting(1, sigma=0.01))
    assert estimator_settings(strong) == estimator_settings(weak) == EstimatorSettings(estimate_current=True)
    calm = _drifting(1)
    del calm["disturbance"]
    assert estimator_settings(load_scenario(calm)) == EstimatorSettings()
    world = build_world(strong, None)
    assert world.estimator.z.shape == (21,)


def test_estimate_current_said_outright_overrides_the_disturbance_table():
    drifting = _drifting(1)
    drifting["navigation"]["estimate_current"] = False
    assert estimator_settings(load_scenario(drifting)) == EstimatorSettings(estimate_current=False)
    calm = _drifting(1)
    del calm["disturbance"]
    calm["navigation"]["estimate_current"] = True
    scenario = load_scenario(calm)
    assert estimator_settings(scenario) == EstimatorSettings(estimate_current=True)
    assert scenario.navigation.to_table()["estimate_current"] is True
    assert "estimate_current" not in load_scenario(_drifting(1)).navigation.to_table()


def test_estimate_current_must_be_a_boolean():
    from odin_cosim.errors import ScenarioError

    bad = _drifting(1)
    bad["navigation"]["estimate_current"] = "yes"
    with pytest.raises(ScenarioError, match=r"navigation\.estimate_current.*true or false"):
        load_scenario(bad)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_poor_navigation_under_a_drifting_current_stays_within_bounds(seed):
    metrics = run_scenario(load_scenario(_drifting(seed))).metrics
    # the old filter: rms / max 0.61 / 1.07, 1.04 / 1.91, 0.44 / 0.83 m; this one 0.61 / 0.79, 0.63 / 1.14, 0.36 / 0.72
    assert metrics["nav_error_max_m"] < 1.3
    assert metrics["nav_error_rms_m"] < 0.7


def test_a_bottom_tracking_dvl_reads_the_velocity_over_ground():
    from odin_cosim.world.sensors import Sensor

    dvl = Sensor("dvl", (6, 7, 8), 0.0, 0.0, 0.1, 1, ground=True)
    x = np.zeros(12)
    x[5], x[6] = np.pi / 2, 0.2  # heading north (+y), 0.2 m/s through the water
    reading = dvl.read(0.0, x, current=[0.1, 0.0, 0.0])  # the water moves east: to the vehicle's right
    assert reading.ground and np.allclose(reading.values, [0.2, -0.1, 0.0])
    water = Sensor("dvl", (6, 7, 8), 0.0, 0.0, 0.1, 1)
    assert np.allclose(water.read(0.0, x, current=[0.1, 0.0, 0.0]).values, [0.2, 0.0, 0.0])


def test_dvl_reference_is_checked_and_its_default_changes_no_file_or_seed():
    from odin_cosim.errors import ScenarioError
    from odin_cosim.world import scenario_seed

    calm = _drifting(1)
    del calm["navigation"]["seed"]
    explicit = {**calm, "navigation": {**calm["navigation"], "dvl_reference": "water"}}
    assert scenario_seed(load_scenario(calm)) == scenario_seed(load_scenario(explicit))
    assert "dvl_reference" not in load_scenario(explicit).navigation.to_table()
    ground = {**calm, "navigation": {**calm["navigation"], "dvl_reference": "ground"}}
    assert load_scenario(ground).navigation.to_table()["dvl_reference"] == "ground"
    with pytest.raises(ScenarioError, match="navigation.dvl_reference"):
        load_scenario({**calm, "navigation": {"dvl_reference": "bottom"}})


@pytest.mark.slow
def test_a_bottom_tracking_dvl_sees_the_drift():
    water = run_scenario(load_scenario(_drifting(2))).metrics
    data = _drifting(2)
    data["navigation"]["dvl_reference"] = "ground"
    ground = run_scenario(load_scenario(data)).metrics
    assert ground["nav_error_max_m"] < 0.6 < water["nav_error_max_m"]
