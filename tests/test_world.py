"""The world of issue 27: [navigation] (sensors, EKF), [disturbance] (current drift), offset-free NMPC, campaigns."""

from __future__ import annotations

import json
import pickle
import sqlite3
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from campaign_helpers import TINY_FIELDS
from odin_cosim.cli import main
from odin_cosim.cosim.master import run_scenario
from odin_cosim.errors import ScenarioError
from odin_cosim.scenario.definition import builtin_path, load_scenario, scenario_from_dict
from odin_cosim.scenario.disturbance import DisturbanceSettings
from odin_cosim.scenario.navigation import NAVIGATION_PRESETS, navigation_from_table
from odin_cosim.verify.campaign.spec import campaign_from_dict
from odin_cosim.world import CurrentDrift, build_world, scenario_seed, sensors_for

DATA = Path(__file__).parent / "data"
BUOYANCY = DATA / "buoyancy-offset.toml"


def _paper_3d(**tables) -> dict:
    data = tomllib.loads(builtin_path("paper-3d").read_text())
    data.update(tables)
    return data


# ---------------------------------------------------------------- the [navigation] table
def test_presets_and_overrides():
    typical = navigation_from_table({}, "f.toml")
    assert typical == NAVIGATION_PRESETS["typical"]
    assert (typical.dvl_sigma_mps, typical.dvl_rate_hz, typical.attitude_sigma_rad, typical.gyro_sigma_rad_s,
            typical.depth_sigma_m, typical.fix_sigma_m, typical.fix_period_s) == (0.026, 10.0, 0.005, 0.00123,
                                                                                   0.02, 0.15, 1.0)
    poor = navigation_from_table({"preset": "poor", "fix_period_s": 2}, "f.toml")
    assert poor.fix_period_s == 2.0 and poor.fix_sigma_m == NAVIGATION_PRESETS["poor"].fix_sigma_m
    assert poor.dvl_sigma_mps > typical.dvl_sigma_mps and poor.fix_sigma_m > typical.fix_sigma_m
    assert NAVIGATION_PRESETS["perfect"].exact and not typical.exact
    s = scenario_from_dict(_paper_3d(navigation={"preset": "poor", "dvl_sigma_mps": 0.04}), "f.toml")
    assert s.navigation.dvl_sigma_mps == 0.04 and s.navigation.preset == "poor"
    again = scenario_from_dict(tomllib.loads(s.to_toml()), "again.toml")
    assert again == s  # written out, loads back equal (replayable)


@pytest.mark.parametrize(("table", "field"), [
    ({"navigation": {"dvl_sigma": 0.1}}, "navigation.dvl_sigma"),
    ({"navigation": {"preset": "great"}}, "navigation.preset"),
    ({"navigation": {"fix_sigma_m": -0.1}}, "navigation.fix_sigma_m"),
    ({"navigation": {"dvl_rate_hz": 0}}, "navigation.dvl_rate_hz"),
    ({"navigation": {"seed": -1}}, "navigation.seed"),
    ({"disturbance": {"current_time_constant_s": 0}}, "disturbance.current_time_constant_s"),
    ({"disturbance": {"sigma": 0.1}}, "disturbance.sigma"),
    ({"controller": {"mode": "paper", "offset_free": True}}, "controller.offset_free"),
], ids=lambda v: v if isinstance(v, str) else "")
def test_bad_world_keys_exit_2_naming_file_and_field(tmp_path, capsys, table, field):
    path = tmp_path / "bad.toml"
    path.write_text(tomli_w.dumps(_paper_3d(**table)))
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and field in err and "Traceback" not in err, err
    assert not out.exists()


# ---------------------------------------------------------------- seeded noise
def _readings(seed: int, nav=NAVIGATION_PRESETS["typical"], names=None) -> dict:
    x = np.linspace(0.1, 1.2, 12)
    out = {}
    for sensor in sensors_for(nav, seed):
        if names is None or sensor.name in names:
            out[sensor.name] = np.concatenate([sensor.read(0.1 * k, x).values for k in range(5)])
    return out


def test_noise_is_seeded_per_sensor():
    a, b, other = _readings(3), _readings(3), _readings(4)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name])
        assert not np.allclose(a[name], other[name]), name
    # a sensor's stream is its own: another sensor's figures do not change it
    changed = NAVIGATION_PRESETS["typical"].replace(dvl_sigma_mps=0.3, depth_sigma_m=0.5)
    np.testing.assert_array_equal(_readings(3, changed)["fix"], a["fix"])
    assert not np.allclose(_readings(3, changed)["dvl"], a["dvl"])


def test_default_seed_is_a_hash_of_the_scenario_not_of_its_controller():
    s = load_scenario(_paper_3d(navigation={}))
    assert scenario_seed(s) == scenario_seed(load_scenario(_paper_3d(navigation={})))
    assert scenario_seed(s) == scenario_seed(s.replace(name="other", controller=s.controller.replace(d_safe=0.3)))
    assert scenario_seed(s) != scenario_seed(s.replace(current=(0.0, 0.1, 0.0)))
    assert scenario_seed(s) == scenario_seed(s.replace(navigation=s.navigation.replace(seed=5)))


def test_current_drift_is_seeded_gauss_markov():
    settings = DisturbanceSettings(current_sigma_mps=0.05, current_time_constant_s=5.0)
    draws = [CurrentDrift((0.1, 0.0, 0.0), settings, 0.1, seed=9) for _ in range(2)]
    a = np.array([draws[0].next() for _ in range(20000)])
    b = np.array([draws[1].next() for _ in range(20000)])
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a[0], [0.1, 0.0, 0.0])  # starts at the mean
    deviation = a - [0.1, 0.0, 0.0]
    assert np.allclose(deviation.std(axis=0), 0.05, rtol=0.25)
    lag = int(5.0 / 0.1)  # correlation exp(-1) one time constant apart
    corr = np.corrcoef(deviation[:-lag, 0], deviation[lag:, 0])[0, 1]
    assert 0.2 < corr < 0.55


def test_the_plant_meets_the_drifting_current_and_the_run_replays():
    data = _paper_3d(duration=6.0, disturbance={"current_sigma_mps": 0.2, "current_time_constant_s": 2.0})
    drifting = run_scenario(load_scenario(data))
    again = run_scenario(load_scenario(data))
    still = run_scenario(load_scenario(_paper_3d(duration=6.0)))
    assert drifting.error is None
    position = ["x", "y", "z"]
    np.testing.assert_array_equal(drifting.trajectory[position].to_numpy(), again.trajectory[position].to_numpy())
    assert np.abs(drifting.trajectory[position].to_numpy() - still.trajectory[position].to_numpy()).max() > 1e-3


# ---------------------------------------------------------------- the estimate the controller gets
def test_without_navigation_the_controller_gets_the_true_state():
    result = run_scenario(load_scenario(_paper_3d(duration=2.0)))
    frame = result.trajectory
    updates = frame["solve_ms"].notna().to_numpy()
    est = frame[[f"est_{c}" for c in ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")]]
    true = frame[["x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r"]]
    np.testing.assert_array_equal(est.to_numpy()[updates], true.to_numpy()[updates])
    assert result.metrics["nav_error_rms_m"] == 0.0 and result.metrics["nav_error_max_m"] == 0.0


def test_the_ekf_tracks_the_true_state_on_a_short_run():
    data = _paper_3d(duration=8.0, navigation={"preset": "typical", "seed": 1})
    data["requirements"] = {"stl": {"navigation_bounded": "always (nav_error <= 0.5)"}}
    result = run_scenario(load_scenario(data))
    m = result.metrics
    assert result.error is None
    assert 0.0 < m["nav_error_rms_m"] < 0.25 and m["nav_error_max_m"] < 0.5, m  # fixes of 0.15 m per axis, 1 Hz
    assert m["stl"]["navigation_bounded"]["holds"]
    frame = result.trajectory
    assert np.abs(frame["est_x"] - frame["x"]).max() > 0  # an estimate, not the true state
    same = run_scenario(load_scenario(data)).trajectory
    np.testing.assert_array_equal(frame[["est_x", "est_y", "est_z"]].to_numpy(),
                                  same[["est_x", "est_y", "est_z"]].to_numpy())
    other = dict(data, navigation={"preset": "typical", "seed": 2})
    assert run_scenario(load_scenario(other)).metrics["nav_error_rms_m"] != m["nav_error_rms_m"]


# ---------------------------------------------------------------- offset-free control
def test_offset_free_is_the_default_of_nmpc_only():
    ours = load_scenario("paper-3d")
    assert ours.controller.resolved_offset_free()
    assert load_scenario(_paper_3d(controller={"mode": "paper"})).controller.resolved_offset_free() is False
    plain = load_scenario(_paper_3d(controller={"offset_free": False, "thrust_limit": 25.0}))
    assert build_world(plain, object()) is None  # today's run exactly: no world at all


@pytest.mark.slow
def test_offset_free_nmpc_reaches_the_goal_with_a_heavy_plant():
    """Issue 27's buoyancy case: W - B = +55.4 N unknown to the model, a cross current, a start off the path."""
    scenario = load_scenario(BUOYANCY)
    assert scenario.plant_parameters().mass == 40.0 and scenario.model_parameters_resolved().mass < 35.0
    result = run_scenario(scenario)
    m = result.metrics
    assert result.error is None and m["goal_reached"], m
    assert m["final_error_m"] <= 0.05, m["final_error_m"]
    assert m["collisions"] == 0 and m["min_clearance_m"] >= 0.2
    without = run_scenario(scenario.replace(controller=scenario.controller.replace(offset_free=False)))
    assert without.metrics["final_error_m"] > 0.3  # the offset it removes


@pytest.mark.slow
def test_paper_3d_with_typical_navigation_keeps_clear_and_reaches_the_goal():
    result = run_scenario(load_scenario(_paper_3d(navigation={"preset": "typical"})))
    m = result.metrics
    assert result.error is None and m["goal_reached"], m
    assert m["min_clearance_m"] >= 0.2 and m["collisions"] == 0, m
    assert 0.0 < m["nav_error_rms_m"] < 0.15, m


# ---------------------------------------------------------------- campaigns
def _campaign(**extra) -> dict:
    data = {"name": "world", "seed": 5, "runs": 4, "fields": tomllib.loads(TINY_FIELDS)["fields"],
            "configs": [{"name": "ours"}]}
    data.update(extra)
    return data


def test_campaign_world_tables_apply_to_every_field_and_figures_are_sampled():
    data = _campaign(navigation={"preset": "poor"}, disturbance={"current_sigma_mps": 0.02})
    data["fields"]["navigation.dvl_sigma_mps"] = [0.01, 0.05]
    spec = campaign_from_dict(data, "c.toml")
    plain = campaign_from_dict(_campaign(), "c.toml")
    values = []
    for i in range(4):
        scenario = spec.scenario(spec.configs[0], i)
        assert scenario.navigation.preset == "poor" and scenario.disturbance.current_sigma_mps == 0.02
        assert 0.01 <= scenario.navigation.dvl_sigma_mps <= 0.05
        values.append(scenario.navigation.dvl_sigma_mps)
        assert scenario.obstacles == plain.scenario(plain.configs[0], i).obstacles  # the fields stay as drawn
    assert len(set(values)) == 4
    unpacked = pickle.loads(pickle.dumps(spec))  # as a worker gets it
    assert [unpacked.scenario(unpacked.configs[0], i).navigation.dvl_sigma_mps for i in range(4)] == values
    assert spec.fingerprint() != plain.fingerprint()


def test_campaign_random_faults_are_drawn_per_field():
    spec = campaign_from_dict(_campaign(), "c.toml")
    from odin_cosim.verify.campaign.world_fields import WorldSampling

    world = WorldSampling(fault_probability=0.5, fault_window_s=(2.0, 4.0))
    drawn = [world.apply({}, 5, i).get("faults") for i in range(40)]
    hits = [f for f in drawn if f]
    assert 5 < len(hits) < 35
    assert all(1 <= f[0]["thruster"] <= 8 and 2.0 <= f[0]["at_s"] <= 4.0 for f in hits)
    assert drawn == [world.apply({}, 5, i).get("faults") for i in range(40)]
    assert spec.world.empty


@pytest.mark.parametrize(("change", "field"), [
    ({"navigation": {"dvl_sigma": 0.1}}, "navigation"),
    ({"fields": {"navigation.dvl_sigm": [0.1, 0.2]}}, "fields.navigation.dvl_sigm"),
    ({"fields": {"navigation.dvl_sigma_mps": [0.2, 0.1]}}, "fields.navigation.dvl_sigma_mps"),
    ({"fields": {"navigation.dvl_sigma_mps": [-0.2, 0.1]}}, "fields.navigation.dvl_sigma_mps"),
    ({"fields": {"controller.d_safe": [0.1, 0.2]}}, "fields.controller.d_safe"),
    ({"fields": {"fault_probability": 0.2}}, "fields.fault_probability"),
], ids=lambda v: v if isinstance(v, str) else "")
def test_bad_campaign_world_keys_exit_2(tmp_path, capsys, change, field):
    data = _campaign()
    for key, value in change.items():
        data[key] = {**data.get(key, {}), **value} if key == "fields" else value
    path = tmp_path / "bad.toml"
    path.write_text(tomli_w.dumps(data))
    out = tmp_path / "out"
    assert main(["campaign", str(path), "--out", str(out), "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and field in err and "Traceback" not in err, err
    assert not out.exists()


@pytest.mark.slow
def test_campaign_with_navigation_gives_the_same_rows_on_1_and_2_workers(tmp_path, capsys):
    data = _campaign(runs=2, navigation={"preset": "typical"})
    data["fields"]["navigation.fix_sigma_m"] = [0.1, 0.3]
    path = tmp_path / "nav.toml"
    path.write_text(tomli_w.dumps(data))
    rows = []
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        assert main(["campaign", str(path), "--out", str(out), "--workers", str(workers), "--no-progress"]) in (0, 1)
        with sqlite3.connect(out / "campaign.db") as db:
            rows.append(db.execute("SELECT idx, status, min_clearance_m, final_error_m, nav_error_rms_m, "
                                   "nav_error_max_m FROM runs ORDER BY idx").fetchall())
        assert json.loads((out / "campaign.json").read_text())["configs"]["ours"]["completed"] == 2
    assert rows[0] == rows[1]
    assert all(r[1] == "ok" and r[4] > 0 for r in rows[0]), rows[0]
    capsys.readouterr()
